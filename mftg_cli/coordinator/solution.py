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
    """A coordination policy on the grid: ``target: (T, G_mu, G_nu, S)`` the target next mean
    field and ``local: (T, G_mu, G_nu, S, A)`` the local policy reaching it (None when solved
    with ``--policies targets``)."""

    def __repr__(self) -> str:
        return f"<PolicyTable target {self.target.shape}, local " \
               f"{None if self.local is None else self.local.shape}>"

    target: FloatArray  # (T, G_mu, G_nu, S)
    local: FloatArray | None  # (T, G_mu, G_nu, S, A); None when solved with --policies targets


@dataclass
class Solution:
    """Everything ``mftg solve`` computes.

    ``game_yaml``: the game file's text it was solved from; ``resolution_blue``,
    ``resolution_red``: ``R1``, ``R2``; ``grid_blue: (G_mu, X)``, ``grid_red: (G_nu, Y)``: the
    simplex grids (``k / R``, lexicographic); ``lower``, ``upper: (T+1, G_mu, G_nu)``: the lower
    (max-min) and upper (min-max) values; ``policies[name]``: a :class:`PolicyTable` per name of
    :data:`POLICY_NAMES` (empty when solved with ``--policies none``); ``solve_seconds``;
    ``meta``: provenance (options, timings, versions); ``cache``: derived lookup tables.
    """

    def __repr__(self) -> str:
        import re

        name = self.meta.get("game_name") or getattr(self.cache.get("game"), "name", None)
        if name is None:  # the name from the embedded text (no YAML parse for a repr)
            m = re.search(r"^name:\s*['\"]?([A-Za-z0-9_.-]+)", self.game_yaml, re.M)
            name = m.group(1) if m else "?"
        full = all(p.local is not None for p in self.policies.values())
        kept = "none" if not self.policies else "full" if full else "targets"
        return (f"<Solution {name} R={self.resolution_blue}x{self.resolution_red} "
                f"T={self.lower.shape[0] - 1} lower/upper, policies {kept}>")  # fmt: skip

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
