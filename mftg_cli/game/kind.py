"""What kind of game a file describes: the one place that decides it.

Every layer asks the compiled game's :class:`GameKind` instead of reading file keys:

- **finite horizon** ``T`` (decisions at ``t = 0..T-1``, rewards at ``t = 0..T``), with a
  discount ``gamma`` in ``(0, 1]`` (1: undiscounted, the paper's game): the objective is
  ``sum_{t=0..T} gamma**t r_t(mu_t, nu_t)`` and the value tables are the values-to-go
  ``J_t = r_t + gamma * max-min J_{t+1}``, ``J_T = r_T`` (so ``J_0`` is the objective);
- **discounted infinite horizon** (``horizon: infinite``, ``0 < gamma < 1``; paper, Conclusion:
  future work): stationary kernels and reward, objective ``sum_{t >= 0} gamma**t r(mu_t, nu_t)``,
  one stationary value table ``J = r + gamma * max-min J`` and stationary policies (no ``t``
  axis).

The solver runs a backward induction for the first and a fixed-point iteration of the same
one-step operator for the second; the finite-population layer runs one count-space engine
either way (:mod:`mftg_cli.finite.engine`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: The certified stop of the fixed-point iterations (coordinator and count space): the default
#: bound on ``|J - J*|`` in sup norm (``--tolerance``).
DEFAULT_TOLERANCE = 1e-9


@dataclass(frozen=True)
class GameKind:
    """``horizon``: ``T`` or None (infinite); ``discount``: ``gamma`` in (0, 1]."""

    horizon: int | None
    discount: float = 1.0

    def __post_init__(self) -> None:
        if not (0.0 < self.discount <= 1.0):
            raise ValueError(f"discount must be in (0, 1], not {self.discount}")
        if self.horizon is None and self.discount >= 1.0:
            raise ValueError("an infinite horizon needs a discount below 1")
        if self.horizon is not None and self.horizon < 0:
            raise ValueError(f"horizon must be >= 0, not {self.horizon}")

    @property
    def infinite(self) -> bool:
        """True for the discounted infinite horizon (stationary values and policies)."""
        return self.horizon is None

    @property
    def stationary(self) -> bool:
        """Value tables and policies without a ``t`` axis (the infinite horizon)."""
        return self.horizon is None

    @property
    def discounted(self) -> bool:
        return self.discount < 1.0

    def describe(self) -> str:
        """``"T = 2"``, ``"T = 50, gamma = 0.9"`` or ``"infinite, gamma = 0.9"``."""
        g = f"gamma = {self.discount:g}"
        if self.horizon is None:
            return f"infinite, {g}"
        return f"T = {self.horizon}" + (f", {g}" if self.discounted else "")

    def to_json(self) -> dict[str, object]:
        return {
            "horizon": "infinite" if self.horizon is None else self.horizon,
            "discount": self.discount,
        }

    def default_max_iterations(self, tolerance: float) -> int:
        """Iterations of a fixed-point iteration that reach ``tolerance`` from a start within
        ``2 R / (1 - gamma)`` of the fixed point (``R`` the reward scale, taken as 1 and
        relative to ``max(1, max|r|)``), with a margin of 2x: the contraction by ``gamma`` per
        iteration gives ``log(tolerance (1 - gamma) / 2) / log(gamma)``. Infinite horizons only."""
        g = self.discount
        if self.horizon is not None:
            raise ValueError("a finite horizon has no iterations")
        need = math.log(max(tolerance, 1e-300) * (1.0 - g) / 2.0) / math.log(g)
        return max(10, 2 * math.ceil(need))

    def truncation(self, reward_bound: float, rel: float = 1e-9) -> int:
        """The smallest ``H`` with ``gamma**H max|r| / (1 - gamma) <= rel * max(1, max|r|)``:
        episodes of an infinite game cut at ``H`` steps miss at most that much (the bias bound
        of the Monte Carlo estimate). ``reward_bound``: ``max|r|``. Infinite horizons only."""
        if self.horizon is not None:
            raise ValueError("a finite horizon is not truncated")
        g = self.discount
        m = float(reward_bound)
        if m <= 0.0:
            return 1
        # gamma**H <= rel * max(1, m) * (1 - g) / m
        target = rel * max(1.0, m) * (1.0 - g) / m
        if target >= 1.0:
            return 1
        return max(1, math.ceil(math.log(target) / math.log(g) - 1e-12))

    def tail_bound(self, reward_bound: float, steps: int) -> float:
        """``gamma**steps max|r| / (1 - gamma)``: what the rewards after ``steps`` steps can add."""
        g = self.discount
        return float(g**steps * reward_bound / (1.0 - g))
