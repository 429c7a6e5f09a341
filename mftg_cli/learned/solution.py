"""A learned solution: both teams' trained networks, how they were trained, and what was
certified about them (numpy only: evaluating a learned strategy never needs JAX)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..arrays import FloatArray
from .policy import Architecture, local_policies

SIDES = ("blue", "red")
#: the training curve's columns (``/training/curve``)
CURVE_COLUMNS = ("iteration", "seconds", "blue_bound", "red_bound", "blue_objective",
                 "red_objective")  # fmt: skip


@dataclass
class LearnedSolution:
    """``params[side]``: the network's weights (:mod:`.policy`), ``arch[side]`` its shape;
    ``available[side]``: ``(S, A)`` the team's available actions; ``stationary``: one weight set
    for every ``t`` (a discounted game); ``horizon`` (``T`` or None), ``discount``; ``curve``:
    ``(n, 6)`` the training curve (:data:`CURVE_COLUMNS`: the search bounds from the initial pair
    that training's inner best responses found, and the batch objectives); ``seed``,
    ``options`` (the training options), ``certificates`` (the final certificates' JSON, when
    certified), ``game_yaml``, ``game_name``, ``seconds``."""

    params: dict[str, dict[str, FloatArray]]
    arch: dict[str, Architecture]
    available: dict[str, np.ndarray]
    horizon: int | None
    discount: float
    curve: FloatArray
    seed: int
    options: dict[str, Any] = field(default_factory=dict)
    certificates: dict[str, Any] = field(default_factory=dict)
    game_yaml: str = ""
    game_name: str = ""
    seconds: float = 0.0

    kind = "learned"

    @property
    def stationary(self) -> bool:
        return self.horizon is None

    def local_policies(self, side: str, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        """``(B, S, A)``: team ``side``'s learned local policies at step ``t`` and the pairs
        ``mu: (B, X)``, ``nu: (B, Y)`` (``t`` ignored by a stationary solution)."""
        mu = np.asarray(mu, dtype=np.float64)
        nu = np.asarray(nu, dtype=np.float64)
        return np.asarray(local_policies(self.params[side], self.arch[side],
                                         self.available[side], 0 if self.stationary else t,
                                         mu, nu, np), dtype=np.float64)  # fmt: skip

    def __repr__(self) -> str:
        h = "infinite" if self.horizon is None else f"T={self.horizon}"
        return (f"<LearnedSolution {self.game_name} {h}, seed {self.seed}, "
                f"{self.curve.shape[0]} curve points>")  # fmt: skip
