"""The solver's result object: grids, value tables and coordination policies.

Shapes, in the paper's symbols (``G_mu``/``G_nu`` grid points per team, ``T`` the horizon):

- ``grid_blue: (G_mu, X)``, ``grid_red: (G_nu, Y)``: simplex grids in lexicographic order (for
  a team of several sub-populations the product of theirs, rows block vectors:
  :mod:`mftg_cli.coordinator.product`; ``resolutions_blue``/``resolutions_red`` then hold one
  resolution per sub-population and ``resolution_blue``/``resolution_red`` the largest)
- ``lower, upper``: lower (max-min) and upper (min-max) values, ``(T+1, G_mu, G_nu)`` for a
  finite horizon (``lower[t]`` is ``J_t``); ``(G_mu, G_nu)``, no ``t`` axis, for the discounted
  infinite horizon (``stationary``: the fixed point ``J = r + gamma max-min J``)
- ``policies[name].target`` and ``.local`` for ``name`` in ``blue_maxmin, red_maxmin_reply,
  red_minmax, blue_minmax_reply`` (S, A: that team's states and actions): ``(T, G_mu, G_nu, S)``
  and ``(T, G_mu, G_nu, S, A)`` for a finite horizon, ``(G_mu, G_nu, S)`` and
  ``(G_mu, G_nu, S, A)`` when stationary -- ``policies`` is empty for a solve with
  ``--policies none``, and ``.local`` is None for ``--policies targets``
- stationary solves also carry ``convergence``: the certified stop of the fixed-point iteration
  (iterations, the last sup-norm change ``residual``, ``error_bound`` on ``|J - J*|``, and the
  per-iteration history)

Use :meth:`Solution.value_table` and :meth:`Solution.next_table` (``J_t`` and ``J_{t+1}``, the
one table when stationary) and :meth:`PolicyTable.at` instead of indexing a ``t`` axis, so code
works for both kinds. :mod:`mftg_cli.runtime.results_file` writes and reads it as HDF5.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..arrays import FloatArray

POLICY_NAMES = ("blue_maxmin", "red_maxmin_reply", "red_minmax", "blue_minmax_reply")


@dataclass
class PolicyTable:
    """A coordination policy on the grid: ``target: (T, G_mu, G_nu, S)`` the target next mean
    field and ``local: (T, G_mu, G_nu, S, A)`` the local policy reaching it (no ``T`` axis when
    stationary; ``local`` is None when solved with ``--policies targets``)."""

    def __repr__(self) -> str:
        return f"<PolicyTable target {self.target.shape}, local " \
               f"{None if self.local is None else self.local.shape}>"

    target: FloatArray
    local: FloatArray | None

    def at(self, t: int, stationary: bool) -> tuple[FloatArray, FloatArray | None]:
        """``(target: (G_mu, G_nu, S), local: (G_mu, G_nu, S, A) or None)`` at ``t``."""
        if stationary:
            return self.target, self.local
        return self.target[t], None if self.local is None else self.local[t]


@dataclass
class Convergence:
    """The certified stop of a stationary solve.

    ``iterations``: full max-min sweeps (the first computes the reachable sets);
    ``evaluations``: cheap sweeps with the selections held fixed between them;
    ``residual``: the sup-norm change ``delta`` of the last full sweep (lower and upper tables
    together); ``error_bound``: ``(gamma delta + eps) / (1 - gamma)`` with ``eps`` the rounding
    allowance, a bound on the distance of the stored tables to the fixed point ``J*`` of the grid
    operator; ``tolerance``, ``max_iterations``: the stop asked for; ``history: (n, 4)``: per full
    sweep ``(sweeps so far, residual, bound, seconds)`` (sweeps count full and evaluation ones);
    ``seconds_first``, ``seconds_later``: the first full sweep's seconds (it computes the sets)
    and the slowest later one's."""

    def __repr__(self) -> str:
        return (f"<Convergence {self.iterations} iterations, {self.evaluations} evaluations, "
                f"error bound {self.error_bound:.2e}>")  # fmt: skip

    iterations: int
    evaluations: int
    residual: float
    error_bound: float
    tolerance: float
    max_iterations: int
    history: FloatArray
    seconds_first: float = 0.0
    seconds_later: float = 0.0


@dataclass
class Solution:
    """Everything ``mftg solve`` computes.

    ``game_yaml``: the game file's text it was solved from; ``resolution_blue``,
    ``resolution_red``: ``R1``, ``R2``; ``grid_blue: (G_mu, X)``, ``grid_red: (G_nu, Y)``: the
    simplex grids (``k / R``, lexicographic); ``lower``, ``upper``: the lower (max-min) and upper
    (min-max) values, ``(T+1, G_mu, G_nu)`` (``t`` axis first) or, when ``stationary``
    (``horizon: infinite``), ``(G_mu, G_nu)``; ``policies[name]``: a :class:`PolicyTable` per
    name of :data:`POLICY_NAMES` (empty when solved with ``--policies none``); ``solve_seconds``;
    ``meta``: provenance (options, timings, versions); ``cache``: derived lookup tables;
    ``stationary``; ``discount``: ``gamma`` (1 undiscounted); ``convergence``: the certified
    stop of a stationary solve (:class:`Convergence`, None otherwise); ``resolutions_blue``,
    ``resolutions_red``: a team of sub-populations' resolution per sub-population (None: the
    team's one resolution for every sub-population).
    """

    def __repr__(self) -> str:
        import re

        name = self.meta.get("game_name") or getattr(self.cache.get("game"), "name", None)
        if name is None:  # the name from the embedded text (no YAML parse for a repr)
            m = re.search(r"^name:\s*['\"]?([A-Za-z0-9_.-]+)", self.game_yaml, re.M)
            name = m.group(1) if m else "?"
        full = all(p.local is not None for p in self.policies.values())
        kept = "none" if not self.policies else "full" if full else "targets"
        kind = (f"stationary gamma={self.discount:g}" if self.stationary
                else f"T={self.lower.shape[0] - 1}")  # fmt: skip
        return (f"<Solution {name} R={self.resolution_blue}x{self.resolution_red} "
                f"{kind} lower/upper, policies {kept}>")  # fmt: skip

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
    stationary: bool = False
    discount: float = 1.0
    convergence: Convergence | None = None
    #: a team of several sub-populations: one resolution each, in the order written (None: the
    #: team's ``resolution_blue``/``resolution_red`` for every sub-population)
    resolutions_blue: tuple[int, ...] | None = None
    resolutions_red: tuple[int, ...] | None = None

    def team_resolution(self, side: str) -> int | tuple[int, ...]:
        """``side``'s resolution for the solver: its sub-populations' tuple when recorded, else
        its one number."""
        per = self.resolutions_blue if side == "blue" else self.resolutions_red
        if per is not None:
            return per
        return self.resolution_blue if side == "blue" else self.resolution_red

    @property
    def horizon(self) -> int | None:
        """``T`` (the tables hold ``t = 0..T``), or None when stationary."""
        return None if self.stationary else int(self.lower.shape[0]) - 1

    def value_table(self, kind: str, t: int = 0) -> FloatArray:
        """``J_t: (G_mu, G_nu)`` of ``kind`` (``"lower"`` or ``"upper"``); the one table when
        stationary (any ``t``)."""
        table = self.lower if kind == "lower" else self.upper
        return table if self.stationary else table[t]

    def next_table(self, kind: str, t: int) -> FloatArray:
        """``J_{t+1}``: what the one-step max-min at ``t`` maximizes over (``J`` itself when
        stationary)."""
        table = self.lower if kind == "lower" else self.upper
        return table if self.stationary else table[t + 1]
