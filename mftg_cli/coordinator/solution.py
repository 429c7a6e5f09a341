"""The solver's result object: grids, value tables and coordination policies.

Shapes, in the paper's symbols (``G_mu``/``G_nu`` grid points per team, ``T`` the horizon):

- ``grid_blue: (G_mu, X)``, ``grid_red: (G_nu, Y)``: simplex grids in lexicographic order
- ``lower, upper: (T+1, G_mu, G_nu)``: lower (max-min) and upper (min-max) values
- ``policies[name].target: (T, G_mu, G_nu, S)`` and ``.local: (T, G_mu, G_nu, S, A)`` for
  ``name`` in ``blue_maxmin, red_maxmin_reply, red_minmax, blue_minmax_reply`` (S, A: that team's)
  -- ``policies`` is empty for a solve with ``--policies none``, and ``.local`` is None for
  ``--policies targets``

:mod:`mftg_cli.runtime.results_file` writes and reads it as HDF5.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

POLICY_NAMES = ("blue_maxmin", "red_maxmin_reply", "red_minmax", "blue_minmax_reply")


@dataclass
class PolicyTable:
    """A coordination policy on the grid: the target next mean field and the local policy."""

    target: FloatArray  # (T, G_mu, G_nu, S)
    local: FloatArray | None  # (T, G_mu, G_nu, S, A); None when solved with --policies targets


@dataclass
class Solution:
    """Everything ``mftg solve`` computes; see the module docstring for shapes."""

    game_yaml: str
    resolution_blue: int
    resolution_red: int
    grid_blue: FloatArray
    grid_red: FloatArray
    lower: FloatArray
    upper: FloatArray
    policies: dict[str, PolicyTable]
    solve_seconds: float = 0.0
    #: free-form provenance: options, timings, versions (stored as root attributes)
    meta: dict[str, object] = field(default_factory=dict)
    #: derived lookup tables (not stored): see solver.one_step
    cache: dict[str, object] = field(default_factory=dict, repr=False, compare=False)
