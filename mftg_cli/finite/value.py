"""The finite-population game's own value, by dynamic programming over joint count states.

Paper, "Performance Guarantees": the coordinator strategy's loss is measured against the finite
game's optimal value ``J^{N*}`` (max over Blue team strategies of min over Red's). With ``N1``
Blue and ``N2`` Red agents the game is a dynamic program over joint count states ``(m, n)``
(``m: (X,)`` Blue counts summing to ``N1``, ``n: (Y,)`` Red counts summing to ``N2``). At each
step each team chooses an *allocation*, how many of its agents in each state take each
available action (``a: (X, U)``, ``a >= 0``, ``sum_u a[x, u] = m[x]``; Red's ``b: (Y, V)``);
agents with deterministic non-identical strategies implement allocations. The next counts are
independent: Blue's ``M' = sum_{x,u} Multinomial(a[x, u], F_t(.|x, u, m/N1, n/N2))`` and Red's
likewise under ``G_t``; the reward is ``r_t(m/N1, n/N2)`` (as in ``mftg evaluate --exact``).

The stage game at ``(t, m, n)`` is the matrix ``M[a, b] = r_t + gamma P_A[a] J_{t+1} P_B[b]^T``
with ``P_A: (nA, C1)`` the next-Blue-count laws of Blue's allocations, ``P_B: (nB, C2)`` Red's,
``J_{t+1}: (C1, C2)`` and ``gamma`` the game's discount (1: the paper's game): two matrix
products, not an enumeration of outcome pairs. Three values, each by its own recursion
(``J_T = r_T``):

- ``pure_lower``: ``max_a min_b M`` (Red replies to the allocation it knows): the max-min over
  deterministic team strategies;
- ``value``: the matrix-game value over mixed allocations (a team randomizing jointly), one LP per
  state (scipy's HiGHS) unless the stage matrix has a pure saddle point;
- ``pure_upper``: ``min_b max_a M``.

A finite horizon is a backward induction over ``t``. The discounted infinite horizon (stationary
kernels and reward) iterates the same three operators to their fixed points ``J = r + gamma
max-min / val / min-max (P_A J P_B^T)`` (for ``value`` this is Shapley's value iteration, one
matrix game per count state per iteration) with the certified stop of
:func:`mftg_cli.finite.engine.value_iteration`; the laws ``P_A, P_B`` of every state are built
once, pure saddles need no LP, and the matrix games are warm-started from the previous
iteration's optimal supports with a certified error
(:func:`mftg_cli.finite.matrixgame.certified_game`), which the stop's bound includes.

``pure_lower <= value <= pure_upper`` at every state (by induction: the max-min of a matrix is at
most its value, at most its min-max, and each is monotone in the continuation table), and the
paper's ``J^{N*}`` (each agent randomizing on its own) lies in ``[pure_lower, value]``.

Assumption behind that bracket: every allocation can be implemented by agents with deterministic
non-identical strategies, which holds when each agent knows which team-mates share its state.
With two agents a team or fewer, its own state and the counts tell it (tested by brute force);
with more, agents that see only their own state and the counts cannot implement every allocation
(three agents, two of them at ``x1``, exactly one to switch: no fixed rule per agent does it for
every pair), and the three values are those of the game between centralized count-allocating
teams.

This is the count-space engine (:mod:`mftg_cli.finite.engine`) with the both-optimizing stage
operator (:class:`~mftg_cli.finite.operators.GameOperator`). How it is fast: only the joint count
states reachable from the initial counts are visited and stored (supports by Gale's transport
condition). Actions whose kernel rows coincide at a state are merged (their split cannot
matter), and allocations with identical next-count laws are merged after the laws are computed
(duplicate rows or columns do not change any of the three values); the first allocation in order
represents its class. Laws come from the probability generating function on the count lattice
``{0..N}^(S-1)``: the PGF of an allocation is ``prod_{s,a} phi_{s,a}^{a[s,a]}`` and one FFT gives
the law (exact up to rounding, about 1e-16). The LP is skipped where ``max_a min_b M == min_b
max_a M`` (a pure saddle: the value is that number), and rows (columns) that cannot be in an
optimal support are dropped before it.

Tie rule (deterministic): allocations are ordered per state by :func:`grid_counts` of their
(merged) action counts, states in C order (the order of :mod:`.best_response`); Blue's
first allocation is the first attaining the max-min, Red's the first attaining the min-max.

Shapes: ``C1 = C(N1 + X - 1, X - 1)``, ``C2 = C(N2 + Y - 1, Y - 1)`` count vectors in
:func:`mftg_cli.coordinator.simplex.grid_counts` order; tables over reachable states
(:attr:`FiniteValue.tables`) and their dense view ``values: (3, T + 1, C1, C2)``
(``pure_lower, value, pure_upper``; one ``t`` for the infinite horizon) with NaN where
unreachable.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..arrays import FloatArray, IntArray
from ..coordinator.solution import Solution
from ..errors import ResourceError, UserError
from ..game.compiled import CompiledGame
from ..game.kind import DEFAULT_TOLERANCE
from ..memory import format_bytes, memory_limit
from .best_response import _initial_counts, best_response, estimate_size
from .engine import CountSpace, Limits, Solved, solve, solved
from .laws import (
    LAW_DECIMALS,
    Lattice,
    allocation_laws,
    distinct_rows,
    n_allocations_batch,
)
from .matrixgame import SADDLE_TOL, MatrixGame, matrix_game
from .operators import (
    KINDS,
    GameDetail,
    GameOperator,
    Stage,
    _GameStage,
    stage_matrices,
    stage_memory,
)
from .teamspace import Agents, TeamSpace

__all__ = [
    "DEFAULT_MAX_STATES", "DEFAULT_MAX_WORK", "KINDS", "MAX_LATTICE", "SADDLE_TOL", "FiniteSize",
    "FiniteValue", "MatrixGame", "Stage", "allocation_laws", "blue_suboptimality",
    "coordinator_worst", "estimate", "finite_value", "matrix_game", "red_suboptimality",
    "stage_game", "stage_memory",
]  # fmt: skip

#: Default cap on the joint count states reachable at one decision time ``t < T`` (or in the
#: closed set of an infinite horizon).
DEFAULT_MAX_STATES = 20_000
#: Default cap on the work: stage-matrix entries ``nA * nB`` plus law entries ``nA * M1 + nB * M2``
#: (``M`` lattice points), summed over reachable states and ``t < T``, with equal actions merged,
#: plus :attr:`GameOperator.overhead` per state and step. An infinite horizon counts the laws
#: once and ``3 nA nB`` per state per iteration, over the expected iterations.
DEFAULT_MAX_WORK = 3e7
#: Most points of a team's count lattice ``(N + 1)^(S - 1)``: every allocation's law is computed
#: on it (a 12-state team of 4 agents has 5^11 = 48,828,125, about 4.4 GiB for its phases alone).
MAX_LATTICE = 10_000_000
_LAW_DECIMALS = LAW_DECIMALS
_distinct_rows = distinct_rows
_n_allocs = n_allocations_batch

#: ``progress(t, horizon)`` after each backward step (``t`` counts down to 0); infinite
#: horizon: ``(iteration, max_iterations)``.
Progress = Callable[[int, int], None]


# --------------------------------------------------------------------------- sizes
@dataclass(frozen=True)
class FiniteSize:
    """The size of the finite game before pruning to reachable states.

    ``joint_states = C1 * C2``; ``blue_allocations`` / ``red_allocations``: the most allocations
    at one count vector (before merging equal actions); ``pairs = steps * joint_states *
    blue_allocations * red_allocations`` bounds the stage-matrix entries (``steps``: ``T``, or 1
    for one iteration of an infinite horizon); ``memory``: the value tables (three, every ``t``
    or one stationary, at most ``min(joint_states, max_states)`` reachable states each) and both
    count lattices.
    """

    n1: int
    n2: int
    joint_states: int
    blue_allocations: int
    red_allocations: int
    pairs: float
    memory: int
    steps: int = 0

    def describe(self) -> str:
        return (
            f"{self.joint_states:,} joint count states x up to {self.blue_allocations:,} x "
            f"{self.red_allocations:,} allocation pairs ({self.pairs:.3g} in all)"
        )


def estimate(
    game: CompiledGame, n1: Agents, n2: Agents, max_states: int = DEFAULT_MAX_STATES
) -> FiniteSize:
    """Sizes of the finite game with ``n1`` Blue and ``n2`` Red agents (split by the shares, or
    sizes per sub-population; nothing allocated). A team of sub-populations has the product of
    their count vectors, allocations and lattices."""
    space = CountSpace.of(game, n1, n2)
    blue = estimate_size(game, "blue", n1, n2)
    red = estimate_size(game, "red", n1, n2)
    c1, c2 = blue.own_states, blue.opp_states
    a, b = blue.max_allocations, red.max_allocations
    if game.horizon is None:  # one table; pairs of one iteration
        steps, tables = 1, 0
    else:
        steps = tables = game.horizon
    reach = min(c1 * c2, max_states)
    memory = 8 * 3 * (tables + 1) * reach
    memory += space.teams[0].lattice_bytes + space.teams[1].lattice_bytes
    return FiniteSize(space.n1, space.n2, c1 * c2, a, b, float(steps) * c1 * c2 * a * b, memory,
                      steps)  # fmt: skip


# --------------------------------------------------------------------------- one stage
def stage_game(
    game: CompiledGame,
    t: int,
    blue_counts: IntArray,
    red_counts: IntArray,
    J_next: FloatArray,
    lattices: tuple[Lattice, Lattice] | None = None,
) -> Stage:
    """The stage game at ``(t, m, n)`` for continuation tables ``J_next: (K, C1, C2)`` (``t``
    ignored by a stationary game).

    NaN entries of ``J_next`` (unreachable states) must have zero probability; they are read as 0.
    """
    m = np.asarray(blue_counts, dtype=np.int64)
    n = np.asarray(red_counts, dtype=np.int64)
    sb, sr = TeamSpace.of_counts(game.blue, m), TeamSpace.of_counts(game.red, n)
    L1, L2 = lattices if lattices is not None else (sb.lattice, sr.lattice)
    mu, nu = sb.mean_field(m)[None], sr.mean_field(n)[None]
    F = game.kernel(game.blue, t, mu, nu)
    G = game.kernel(game.red, t, mu, nu)
    r = float(game.reward(t, mu, nu)[0])
    st, _, _ = stage_matrices(game, m, n, F[0], G[0], r, game.discount, J_next, L1, L2)
    return st


# --------------------------------------------------------------------------- the DP
@dataclass
class FiniteValue(Solved):
    """The finite game's three values at the initial counts, and the tables behind them.

    ``n1``, ``n2``: agents; ``blue0: (X,)``, ``red0: (Y,)``: the initial counts; ``pure_lower
    <= value <= pure_upper``: the three values; ``seconds``; ``estimate``: the sizes estimated
    before the work.

    ``blue_first: (X, U)``: Blue's first allocation in the max-min (``pure_lower``) and
    ``red_first: (Y, V)`` Red's in the min-max (``pure_upper``) (stationary ones for an infinite
    horizon); ``blue_mixed`` / ``red_mixed``: the optimal mixtures over first allocations in the
    matrix game (``value``), as ``(probability, allocation)`` with probability > 1e-9.
    ``tables``: the three tables over the reachable states per ``t``
    (:class:`~mftg_cli.finite.engine.Tables`, one stationary table for an infinite horizon);
    ``values: (3, T + 1, C1, C2)`` (:data:`KINDS` order; ``(3, 1, C1, C2)`` when stationary) their
    dense view, NaN where unreachable; ``reachable[t]`` joint count states per ``t`` (the closed
    set's size for an infinite horizon); ``pairs``: allocation pairs (merged actions) over all
    stage matrices (of one iteration for an infinite horizon), ``work`` the measure limited by
    ``max_work`` (:data:`DEFAULT_MAX_WORK`); ``lps``: stage matrices that needed an LP (over all
    iterations). Infinite horizon: ``iterations``, ``residual`` (the last sup-norm change) and
    ``error_bound`` (certified ``|J - J*|``), each the largest over the three tables and per table
    in ``error_bounds``; None for a finite horizon. ``horizon`` (``T``, None for infinite) and
    ``discount``; ``space``: the engine's joint count space
    (:class:`~mftg_cli.finite.engine.CountSpace`).
    """

    n1: int
    n2: int
    blue0: IntArray
    red0: IntArray
    pure_lower: float
    value: float
    pure_upper: float
    blue_first: IntArray
    red_first: IntArray
    blue_mixed: list[tuple[float, IntArray]]
    red_mixed: list[tuple[float, IntArray]]
    reachable: list[int]
    pairs: float
    work: float
    lps: int
    seconds: float
    estimate: FiniteSize
    error_bounds: dict[str, float] | None = None

    def __repr__(self) -> str:
        return (f"<FiniteValue N1={self.n1} N2={self.n2}: pure_lower {self.pure_lower:.6f}, "
                f"value {self.value:.6f}, pure_upper {self.pure_upper:.6f}>")  # fmt: skip

    @property
    def states(self) -> int:
        """Joint count states visited (all ``t``)."""
        return int(sum(self.reachable))

    @property
    def values(self) -> FloatArray:
        """``(3, T + 1, C1, C2)`` (``(3, 1, C1, C2)`` when stationary), built on each access."""
        sp = self.space
        n_t = len(self.tables.sets)
        out = np.full((3, n_t, sp.joint), np.nan)
        for t, (s, v) in enumerate(zip(self.tables.sets, self.tables.values, strict=True)):
            out[:, t, s.keys] = v
        return out.reshape(3, n_t, sp.C1, sp.C2)

    def value_at(self, kind: str, t: int, blue_counts: IntArray, red_counts: IntArray) -> float:
        """``kind``'s ``J_t`` at a joint count state (NaN if not reachable from the start; any
        ``t`` for a stationary game)."""
        i = 0 if self.stationary else t
        if not 0 <= i < len(self.tables.sets):
            return float("nan")
        pos = self.tables.sets[i].position(self.space.key(blue_counts, red_counts))
        return float("nan") if pos < 0 else float(self.tables.values[i][KINDS.index(kind), pos])


def _check_sizes(game: CompiledGame, n1: Agents, n2: Agents, limit: int,
                 max_states: int) -> FiniteSize:  # fmt: skip
    """Refuse, before anything is allocated, a game whose count lattices or tables are too
    large (:class:`ResourceError` with the estimate)."""
    if isinstance(n1, int) and isinstance(n2, int) and (n1 < 1 or n2 < 1):
        raise UserError(f"finite game: both teams need agents (N1={n1}, N2={n2})")
    space = CountSpace.of(game, n1, n2)
    label = f"finite game ({space.label()})"
    for team, ts in zip((game.blue, game.red), space.teams, strict=True):
        m = ts.lattice_size
        if m > MAX_LATTICE:
            raise ResourceError(
                f"{label}: the {team.name} count lattice {ts.lattice_text()} has "
                f"{m:,} points (about {format_bytes(ts.lattice_bytes)}), above "
                f"{MAX_LATTICE:,}: every allocation's law is computed on it; use fewer agents "
                "or states"
            )
    space.check(label)
    est = estimate(game, space.teams[0].sizes, space.teams[1].sizes, max_states)
    if est.memory > limit:
        raise ResourceError(
            f"{label}: its value tables need about {format_bytes(est.memory)} "
            f"({est.describe()}), over the limit of {format_bytes(limit)} (--max-memory)"
        )
    return est


def finite_value(
    game: CompiledGame,
    n1: Agents,
    n2: Agents,
    blue0: IntArray | None = None,
    red0: IntArray | None = None,
    *,
    max_memory: int | None = None,
    max_states: int = DEFAULT_MAX_STATES,
    max_work: float = DEFAULT_MAX_WORK,
    progress: Progress | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    max_iterations: int | None = None,
) -> FiniteValue:
    """The finite game's ``pure_lower``, ``value`` and ``pure_upper`` (see the module docstring).

    ``n1``, ``n2``: each team's agents, split into its sub-populations by the largest remainder
    of ``share * N`` (ties to the first written), or its sizes per sub-population (a sequence
    in the order written or ``{name: agents}``): a team of several is one team over the union
    of their states whose count space is the product of theirs
    (:mod:`mftg_cli.finite.teamspace`). ``blue0: (X,)``, ``red0: (Y,)``: initial counts
    (default: the game's initial mean fields rounded by largest remainder, within each
    sub-population's block, as in ``mftg evaluate``). Raises :class:`ResourceError`, with
    the estimate, when a count lattice exceeds :data:`MAX_LATTICE` points or the value tables
    (:func:`estimate`) or the largest stage (:func:`stage_memory`) would exceed ``max_memory``
    bytes (default 80% of the free memory), when more than ``max_states`` joint count states are
    reachable at some ``t < T`` (in the closed set of an infinite horizon), or when the work
    (:data:`DEFAULT_MAX_WORK`) exceeds ``max_work``. The sizes are checked before anything is
    allocated and the forward pass (reachable states, kernels, allocation counts) checks the rest
    before any stage game is built. An infinite horizon iterates to the certified ``tolerance``
    within ``max_iterations`` (default from the tolerance and the discount), else a
    :class:`UserError` with the bound reached.
    """
    start_time = time.perf_counter()
    limit = memory_limit(max_memory)
    est = _check_sizes(game, n1, n2, limit, max_states)
    space = CountSpace.of(game, n1, n2)
    blue_c = _initial_counts(game.blue, space.teams[0], blue0)
    red_c = _initial_counts(game.red, space.teams[1], red0)
    op = GameOperator(game, f"finite game ({space.label()})", est.describe())
    limits = Limits(max_states, max_work, limit)
    start = space.key(blue_c, red_c)
    tables, fp = solve(game, space, op, start, limits, tolerance=tolerance,
                       max_iterations=max_iterations, progress=progress, keep_choices=False)
    bounds = None
    if fp is not None:
        i0 = fp.states.position(start)
        assert isinstance(fp.stage, _GameStage)
        detail: GameDetail | None = op.stationary_detail(
            fp.stage, i0, float(fp.rewards[i0]), game.discount, fp.values
        )
        bounds = dict(zip(KINDS, map(float, fp.error_bound), strict=True))
    else:
        i0 = 0
        detail = op.detail if game.horizon is not None and game.horizon > 0 else None
    reachable = [s.size for s in tables.sets]
    vals = tables.values[0][:, i0]
    X, U, Y, V = (game.blue.n_states, game.blue.n_actions, game.red.n_states,
                  game.red.n_actions)  # fmt: skip
    if detail is None:  # T == 0: no decision
        blue_first, red_first = np.zeros((X, U), np.int64), np.zeros((Y, V), np.int64)
        blue_mixed: list[tuple[float, IntArray]] = []
        red_mixed: list[tuple[float, IntArray]] = []
    else:
        st = detail.stage
        blue_first, red_first = st.blue_alloc[detail.i_lo], st.red_alloc[detail.j_up]
        mg = detail.game
        blue_mixed = [(float(p), st.blue_alloc[k]) for k, p in enumerate(mg.x) if p > 1e-9]
        red_mixed = [(float(p), st.red_alloc[k]) for k, p in enumerate(mg.y) if p > 1e-9]
    return FiniteValue(
        n1=space.n1,
        n2=space.n2,
        blue0=blue_c,
        red0=red_c,
        pure_lower=float(vals[0]),
        value=float(vals[1]),
        pure_upper=float(vals[2]),
        blue_first=blue_first,
        red_first=red_first,
        blue_mixed=blue_mixed,
        red_mixed=red_mixed,
        reachable=reachable,
        pairs=op.pairs,
        work=op.work_done,
        lps=op.lps,
        seconds=time.perf_counter() - start_time,
        estimate=est,
        error_bounds=bounds,
        **solved(game, space, tables, fp),
    )


#: Brackets: differences from the finite values below this (relative) are rounding (the finite
#: value and the best responses compute the same expectations by different roundings, ~1e-16).
ROUNDING = 1e-12


def _snap(x: float, scale: float) -> float:
    return 0.0 if abs(x) <= ROUNDING * (1.0 + abs(scale)) else x


def blue_suboptimality(fv: FiniteValue, blue_worst: float) -> tuple[float, float]:
    """``[pure_lower - worst, value - worst]``: the bracket of ``J^{N*} - worst`` for Blue (a
    difference below :data:`ROUNDING` is 0)."""
    return _snap(fv.pure_lower - blue_worst, fv.value), _snap(fv.value - blue_worst, fv.value)


def red_suboptimality(fv: FiniteValue, red_worst: float) -> tuple[float, float]:
    """``[worst - pure_upper, worst - value]``: Red's optimal value lies in ``[value,
    pure_upper]`` (the mirror of Blue's), so its shortfall ``worst - J^{N*}_Red`` lies here (a
    difference below :data:`ROUNDING` is 0)."""
    return _snap(red_worst - fv.pure_upper, fv.value), _snap(red_worst - fv.value, fv.value)


def coordinator_worst(
    game: CompiledGame,
    solution: Solution,
    fv: FiniteValue,
    max_states: int = DEFAULT_MAX_STATES,
    max_memory: int | None = None,
) -> tuple[float, float]:
    """The deployed coordinator strategies' worst values from ``fv``'s initial counts.

    ``(blue_worst, red_worst)``: Blue's ``maxmin`` against Red's exact best response, and Red's
    ``minmax`` against Blue's (:func:`~.best_response.best_response`, centralized count
    allocations: a certified worst case). Raises :class:`ResourceError` when a best response is
    too large.
    """
    args = (fv.space.teams[0].sizes, fv.space.teams[1].sizes, fv.blue0, fv.red0, max_states)
    blue_worst = best_response(game, solution, "red", *args, max_memory=max_memory).value
    red_worst = best_response(game, solution, "blue", *args, max_memory=max_memory).value
    return blue_worst, red_worst
