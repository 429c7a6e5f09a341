"""The finite-population game's own value, by backward induction over joint count states.

Paper, "Performance Guarantees": the coordinator strategy's loss is measured against the finite
game's optimal value ``J^{N*}`` (max over Blue team strategies of min over Red's). With ``N1``
Blue and ``N2`` Red agents the game is a dynamic program over joint count states ``(m, n)``
(``m: (X,)`` Blue counts summing to ``N1``, ``n: (Y,)`` Red counts summing to ``N2``). At each
``t < T`` each team chooses an *allocation*, how many of its agents in each state take each
available action (``a: (X, U)``, ``a >= 0``, ``sum_u a[x, u] = m[x]``; Red's ``b: (Y, V)``);
agents with deterministic non-identical strategies implement allocations. The next counts are
independent: Blue's ``M' = sum_{x,u} Multinomial(a[x, u], F_t(.|x, u, m/N1, n/N2))`` and Red's
likewise under ``G_t``; the reward is ``r_t(m/N1, n/N2)`` (as in ``mftg evaluate --exact``).

The stage game at ``(t, m, n)`` is the matrix ``M[a, b] = r_t + P_A[a] J_{t+1} P_B[b]^T`` with
``P_A: (nA, C1)`` the next-Blue-count laws of Blue's allocations, ``P_B: (nB, C2)`` Red's and
``J_{t+1}: (C1, C2)``: two matrix products, not an enumeration of outcome pairs. Three values,
each by its own backward induction (``J_T = r_T``):

- ``pure_lower``: ``max_a min_b M`` (Red replies to the allocation it knows): the max-min over
  deterministic team strategies;
- ``value``: the matrix-game value over mixed allocations (a team randomizing jointly), one LP per
  state (scipy's HiGHS) unless the stage matrix has a pure saddle point;
- ``pure_upper``: ``min_b max_a M``.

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

How it is fast. Only the joint count states reachable from the initial counts are visited
(supports by Gale's transport condition, as in :mod:`.best_response`). Actions whose kernel rows
coincide at a state are merged (their split cannot matter), and allocations with identical
next-count laws are merged after the laws are computed (duplicate rows or columns do not change
any of the three values); the first allocation in order represents its class. Laws come from the
probability generating function on the count lattice ``{0..N}^(S-1)``: the PGF of an allocation
is ``prod_{s,a} phi_{s,a}^{a[s,a]}`` and one FFT gives the law (exact up to rounding, about
1e-16). The LP is skipped where ``max_a min_b M == min_b max_a M`` (a pure saddle: the value is
that number), and rows (columns) that cannot be in an optimal support are dropped before it.

Tie rule (deterministic): allocations are ordered per state by :func:`grid_counts` of their
(merged) action counts, states in C order (the order of :mod:`.best_response`); Blue's
first allocation is the first attaining the max-min, Red's the first attaining the min-max.

Shapes: ``C1 = C(N1 + X - 1, X - 1)``, ``C2 = C(N2 + Y - 1, Y - 1)`` count vectors in
:func:`mftg_cli.coordinator.simplex.grid_counts` order; value tables ``(3, T + 1, C1, C2)``
(``pure_lower, value, pure_upper``) with NaN where unreachable.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from math import comb

import numpy as np
from numpy.typing import NDArray

from ..coordinator.simplex import grid_counts, grid_index
from ..coordinator.solution import Solution
from ..errors import ResourceError, UserError
from ..game.compiled import CompiledGame
from ..memory import format_bytes, memory_limit
from .best_response import (
    _classes,
    _initial_counts,
    _Lattice,
    _lattice,
    _merge_actions,
    _powers,
    _support,
    best_response,
    estimate_size,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Default cap on the joint count states reachable at one decision time ``t < T``.
DEFAULT_MAX_STATES = 20_000
#: Default cap on the work: stage-matrix entries ``nA * nB`` plus law entries ``nA * M1 + nB * M2``
#: (``M`` lattice points), summed over reachable states and ``t < T``, with equal actions merged.
DEFAULT_MAX_WORK = 3e7
#: Stage matrices with ``min max - max min`` at most this (relative to ``1 + max |M|``) are
#: treated as having a pure saddle point (no LP).
SADDLE_TOL = 1e-12
#: Laws are rounded to this many decimals to find allocations with identical laws.
_LAW_DECIMALS = 12
KINDS = ("pure_lower", "value", "pure_upper")

#: ``progress(t, horizon)`` after each backward step (``t`` counts down to 0).
Progress = Callable[[int, int], None]


# --------------------------------------------------------------------------- sizes
@dataclass(frozen=True)
class FiniteSize:
    """The size of the finite game before pruning to reachable states.

    ``joint_states = C1 * C2``; ``blue_allocations`` / ``red_allocations``: the most allocations
    at one count vector (before merging equal actions); ``pairs = T * joint_states *
    blue_allocations * red_allocations`` bounds the stage-matrix entries; ``memory``: the value
    tables (three, every ``t``), which are allocated whatever is reachable.
    """

    n1: int
    n2: int
    joint_states: int
    blue_allocations: int
    red_allocations: int
    pairs: float
    memory: int

    def describe(self) -> str:
        return (
            f"{self.joint_states:,} joint count states x up to {self.blue_allocations:,} x "
            f"{self.red_allocations:,} allocation pairs ({self.pairs:.3g} in all)"
        )


def estimate(game: CompiledGame, n1: int, n2: int) -> FiniteSize:
    """Sizes of the finite game with ``n1`` Blue and ``n2`` Red agents (nothing allocated)."""
    blue = estimate_size(game, "blue", n1, n2)
    red = estimate_size(game, "red", n1, n2)
    c1, c2 = blue.own_states, blue.opp_states
    a, b = blue.max_allocations, red.max_allocations
    T = game.horizon
    memory = 8 * 3 * (T + 1) * c1 * c2
    return FiniteSize(n1, n2, c1 * c2, a, b, float(T) * c1 * c2 * a * b, memory)


def stage_memory(n_a: FloatArray, n_b: FloatArray, m1: int, m2: int) -> FloatArray:
    """Peak bytes of one stage: three matrices and an LP copy ``(nA, nB)``, and the complex PGFs,
    their FFT and the laws of each team's allocations ``(nA, M1)``, ``(nB, M2)``."""
    out: FloatArray = 8.0 * 4 * n_a * n_b + 40.0 * (n_a * m1 + n_b * m2)
    return out


# --------------------------------------------------------------------------- one stage
@dataclass
class Stage:
    """The stage game at one joint count state.

    ``blue_alloc: (nA, X, U)``, ``red_alloc: (nB, Y, V)``: one representative allocation per
    distinct next-count law, in allocation order; ``P_A: (nA, C1)``, ``P_B: (nB, C2)`` their laws;
    ``M: (K, nA, nB)`` the stage matrices ``r_t + P_A J_{t+1}[k] P_B^T`` for the ``K`` given
    continuation tables.
    """

    blue_alloc: IntArray
    red_alloc: IntArray
    P_A: FloatArray
    P_B: FloatArray
    M: FloatArray


def allocation_laws(
    K: FloatArray, counts: IntArray, rep: IntArray, lat: _Lattice, support: BoolArray | None = None
) -> tuple[IntArray, FloatArray]:
    """Every allocation of one team at one count vector and the law of its next counts.

    ``K: (S, A, S')`` the team's kernel at this state, ``counts: (S,)``, ``rep: (S, A)`` from
    :func:`~.best_response._merge_actions` (actions mapped to the first with the same row),
    ``lat`` the team's count lattice, ``support: (C,)`` where next counts can fall (entries
    elsewhere are rounding noise and set to 0). Returns ``alloc: (nA, S, A)`` and ``P: (nA, C)``
    with allocations with equal laws merged (the first in order kept).
    """
    S, A = K.shape[0], K.shape[1]
    classes = _classes(rep)
    comps = [grid_counts(len(cl), int(counts[s])) for s, cl in enumerate(classes)]
    m_lat = lat.size
    pgf = np.ones((1, m_lat), dtype=np.complex128)
    for s, cl in enumerate(classes):
        phi = K[s, cl, :].astype(np.complex128) @ lat.phase.T  # (A', M)
        c_s = int(counts[s])
        pw = _powers(phi, c_s)  # (A', c_s + 1, M)
        a_s = np.ones((comps[s].shape[0], m_lat), dtype=np.complex128)
        for j in range(len(cl)):
            a_s *= pw[j, comps[s][:, j], :]
        pgf = (pgf[:, None, :] * a_s[None, :, :]).reshape(-1, m_lat)
    # PGF(l) = sum_c P(c) w^(l.c) with w = exp(2 pi i / (N + 1)), so P = FFT(PGF) / M.
    if lat.n_states == 1:
        law = pgf.real.copy()
    else:
        axes = tuple(range(1, lat.n_states))
        spec = np.fft.fftn(pgf.reshape(-1, *lat.shape), axes=axes).reshape(-1, m_lat)
        law = spec.real[:, lat.index] / m_lat
    if support is not None:
        law[:, ~support] = 0.0
    np.clip(law, 0.0, None, out=law)
    keep = _distinct_rows(law)
    sizes = [x.shape[0] for x in comps]
    parts = np.unravel_index(keep, sizes)
    alloc = np.zeros((keep.size, S, A), dtype=np.int64)
    for s, cl in enumerate(classes):
        alloc[:, s, cl] = comps[s][parts[s]]
    return alloc, law[keep]


def _distinct_rows(P: FloatArray) -> IntArray:
    """Indices of the first row of each distinct row of ``P: (n, C)`` rounded to
    :data:`_LAW_DECIMALS` decimals, ascending.

    Rows are grouped by a fixed random projection (a 1-d sort, much faster than sorting rows) and
    each row is then compared with its group's first; a row that differs (a projection collision)
    is kept as a class of its own, so merged rows are always equal.
    """
    R = np.round(P, _LAW_DECIMALS) + 0.0  # + 0.0: -0.0 == 0.0 in the comparison
    w = np.random.default_rng(12).random(R.shape[1]) + 0.5
    _, first, inv = np.unique(R @ w, return_index=True, return_inverse=True)
    rep = first[inv.reshape(-1)]
    same = np.all(R == R[rep], axis=1)
    keep: IntArray = np.union1d(first, np.flatnonzero(~same))
    return keep


def stage_game(
    game: CompiledGame,
    t: int,
    blue_counts: IntArray,
    red_counts: IntArray,
    J_next: FloatArray,
    lattices: tuple[_Lattice, _Lattice] | None = None,
) -> Stage:
    """The stage game at ``(t, m, n)`` for continuation tables ``J_next: (K, C1, C2)``.

    NaN entries of ``J_next`` (unreachable states) must have zero probability; they are read as 0.
    """
    m = np.asarray(blue_counts, dtype=np.int64)
    n = np.asarray(red_counts, dtype=np.int64)
    n1, n2 = int(m.sum()), int(n.sum())
    L1, L2 = lattices if lattices is not None else (_lattice(n1, m.size), _lattice(n2, n.size))
    mu, nu = (m / n1)[None], (n / n2)[None]
    F = game.kernel(game.blue, t, mu, nu)
    G = game.kernel(game.red, t, mu, nu)
    r = float(game.reward(t, mu, nu)[0])
    return _stage(game, m, n, F[0], G[0], r, J_next, L1, L2)


def _stage(
    game: CompiledGame,
    m: IntArray,
    n: IntArray,
    F: FloatArray,
    G: FloatArray,
    r: float,
    J_next: FloatArray,
    L1: _Lattice,
    L2: _Lattice,
) -> Stage:
    """``F: (X, U, X')``, ``G: (Y, V, Y')`` the kernels at this state, ``r`` the reward."""
    rep_a = _merge_actions(F[None], game.blue.available)[0]
    rep_b = _merge_actions(G[None], game.red.available)[0]
    e_a = np.any((F > 0) & game.blue.available[:, :, None], axis=1)
    e_b = np.any((G > 0) & game.red.available[:, :, None], axis=1)
    sup_a = _support(m[None], e_a[None], L1.counts)[0]
    sup_b = _support(n[None], e_b[None], L2.counts)[0]
    alloc_a, P_A = allocation_laws(F, m, rep_a, L1, sup_a)
    alloc_b, P_B = allocation_laws(G, n, rep_b, L2, sup_b)
    J = np.nan_to_num(J_next[:, sup_a][:, :, sup_b], nan=0.0)  # (K, |sup_a|, |sup_b|)
    M = r + np.matmul(np.matmul(P_A[:, sup_a], J), P_B[:, sup_b].T)  # (K, nA, nB)
    return Stage(alloc_a, alloc_b, P_A, P_B, M)


# --------------------------------------------------------------------------- matrix games
@dataclass
class MatrixGame:
    """The value of a matrix game ``M: (nA, nB)`` (row player maximizes) and optimal mixtures
    ``x: (nA,)``, ``y: (nB,)``; ``lp`` whether an LP was needed (no pure saddle)."""

    value: float
    x: FloatArray
    y: FloatArray
    lp: bool


def matrix_game(M: FloatArray) -> MatrixGame:
    """Value and optimal mixed strategies of the zero-sum matrix game ``M`` (rows maximize).

    A pure saddle point (``max_i min_j == min_j max_i`` within :data:`SADDLE_TOL`) is returned
    without an LP (the first maximin row, the first minimax column). Otherwise rows whose maximum
    is below the max-min and columns whose minimum is above the min-max (never in an optimal
    support) are dropped and HiGHS solves ``max v`` s.t. ``x^T M[:, j] >= v``, ``sum x = 1``,
    ``x >= 0``; Red's mixture is the constraints' dual. The value is clipped to
    ``[max min, min max]`` (LP tolerance, about 1e-9).
    """
    from scipy.optimize import linprog

    rowmin, colmax = M.min(axis=1), M.max(axis=0)
    i, j = int(np.argmax(rowmin)), int(np.argmin(colmax))
    lo, hi = float(rowmin[i]), float(colmax[j])
    nA, nB = M.shape
    if hi - lo <= SADDLE_TOL * (1.0 + float(np.abs(M).max())):
        x, y = np.zeros(nA), np.zeros(nB)
        x[i], y[j] = 1.0, 1.0
        return MatrixGame(lo, x, y, False)
    rows = np.flatnonzero(M.max(axis=1) >= lo)
    cols = np.flatnonzero(M.min(axis=0) <= hi)
    sub = M[np.ix_(rows, cols)]
    a, b = sub.shape
    c = np.zeros(a + 1)
    c[-1] = -1.0  # minimize -v
    A_ub = np.hstack([-sub.T, np.ones((b, 1))])  # v - x^T M[:, j] <= 0
    A_eq = np.zeros((1, a + 1))
    A_eq[0, :a] = 1.0
    bounds = [(0.0, None)] * a + [(None, None)]
    res = linprog(c, A_ub=A_ub, b_ub=np.zeros(b), A_eq=A_eq, b_eq=[1.0], bounds=bounds,
                  method="highs")  # fmt: skip
    if res.status != 0:
        raise RuntimeError(f"matrix game LP failed: {res.message}")
    x, y = np.zeros(nA), np.zeros(nB)
    x[rows] = np.clip(res.x[:a], 0.0, None)
    x /= x.sum()
    dual = np.clip(-np.asarray(res.ineqlin.marginals), 0.0, None)
    y[cols] = dual / dual.sum() if dual.sum() > 0 else 1.0 / b
    return MatrixGame(float(np.clip(-res.fun, lo, hi)), x, y, True)


# --------------------------------------------------------------------------- the DP
@dataclass
class FiniteValue:
    """The finite game's three values at the initial counts, and the tables behind them.

    ``n1``, ``n2``: agents; ``blue0: (X,)``, ``red0: (Y,)``: the initial counts; ``pure_lower
    <= value <= pure_upper``: the three values; ``seconds``; ``estimate``: the sizes estimated
    before the work.

    ``blue_first: (X, U)``: Blue's first allocation in the max-min (``pure_lower``) and
    ``red_first: (Y, V)`` Red's in the min-max (``pure_upper``); ``blue_mixed`` / ``red_mixed``:
    the optimal mixtures over first allocations in the matrix game (``value``), as
    ``(probability, allocation)`` with probability > 1e-9. ``values: (3, T + 1, C1, C2)``
    (:data:`KINDS` order) NaN where unreachable; ``reachable[t]`` joint count states per ``t``;
    ``pairs``: allocation pairs (merged actions) over all stage matrices, ``work`` the measure
    limited by ``max_work`` (:data:`DEFAULT_MAX_WORK`); ``lps``: stage matrices
    that needed an LP.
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
    values: FloatArray = field(repr=False)

    def __repr__(self) -> str:
        return (f"<FiniteValue N1={self.n1} N2={self.n2}: pure_lower {self.pure_lower:.6f}, "
                f"value {self.value:.6f}, pure_upper {self.pure_upper:.6f}>")  # fmt: skip

    @property
    def states(self) -> int:
        """Joint count states visited (all ``t``)."""
        return int(sum(self.reachable))

    def value_at(self, kind: str, t: int, blue_counts: IntArray, red_counts: IntArray) -> float:
        """``kind``'s ``J_t`` at a joint count state (NaN if not reachable from the start)."""
        i = int(grid_index(np.asarray(blue_counts, dtype=np.int64), self.n1))
        j = int(grid_index(np.asarray(red_counts, dtype=np.int64), self.n2))
        return float(self.values[KINDS.index(kind), t, i, j])


def _check_sizes(game: CompiledGame, n1: int, n2: int, limit: int) -> FiniteSize:
    if n1 < 1 or n2 < 1:
        raise UserError(f"finite game: both teams need agents (N1={n1}, N2={n2})")
    est = estimate(game, n1, n2)
    if est.memory > limit:
        raise ResourceError(
            f"finite game (N1={n1}, N2={n2}): its value tables need about "
            f"{format_bytes(est.memory)} ({est.describe()}), over the limit of "
            f"{format_bytes(limit)} (--max-memory)"
        )
    return est


def finite_value(
    game: CompiledGame,
    n1: int,
    n2: int,
    blue0: IntArray | None = None,
    red0: IntArray | None = None,
    *,
    max_states: int = DEFAULT_MAX_STATES,
    max_work: float = DEFAULT_MAX_WORK,
    max_memory: int | None = None,
    progress: Progress | None = None,
) -> FiniteValue:
    """The finite game's ``pure_lower``, ``value`` and ``pure_upper`` (see the module docstring).

    ``blue0: (X,)``, ``red0: (Y,)``: initial counts (default: the game's initial mean fields
    rounded by largest remainder, as in ``mftg evaluate``). Raises :class:`ResourceError`, with
    the estimate, when the value tables (:func:`estimate`) or the largest stage
    (:func:`stage_memory`) would exceed ``max_memory`` bytes (default 80% of the free memory),
    when more than ``max_states`` joint count states are reachable at some ``t < T``, or when the
    work (:data:`DEFAULT_MAX_WORK`) exceeds ``max_work``. The forward pass (reachable states,
    kernels, allocation counts) checks all of them before any stage game is built.
    """
    start = time.perf_counter()
    limit = memory_limit(max_memory)
    est = _check_sizes(game, n1, n2, limit)
    blue_c = _initial_counts(game.blue, n1, blue0)
    red_c = _initial_counts(game.red, n2, red0)
    T = game.horizon
    L1, L2 = _lattice(n1, game.blue.n_states), _lattice(n2, game.red.n_states)
    C1, C2 = L1.counts.shape[0], L2.counts.shape[0]

    def pairs_of(ib: IntArray, ir: IntArray) -> tuple[FloatArray, FloatArray]:
        return L1.counts[ib] / float(n1), L2.counts[ir] / float(n2)

    # Forward: reachable joint states and the kernels there.
    reach: list[tuple[IntArray, IntArray]] = [
        (np.array([int(grid_index(blue_c, n1))]), np.array([int(grid_index(red_c, n2))]))
    ]
    kernels: list[tuple[FloatArray, FloatArray]] = []
    total_pairs, work = 0.0, 0.0
    for t in range(T):
        ib, ir = reach[-1]
        if ib.size > max_states:
            raise ResourceError(
                f"finite game (N1={n1}, N2={n2}): {ib.size:,} joint count states reachable at "
                f"t={t} exceed the limit {max_states:,} ({est.describe()})"
            )
        mu, nu = pairs_of(ib, ir)
        F = game.kernel(game.blue, t, mu, nu)  # (B, X, U, X')
        G = game.kernel(game.red, t, mu, nu)  # (B, Y, V, Y')
        n_a = _n_allocs(L1.counts[ib], _merge_actions(F, game.blue.available))
        n_b = _n_allocs(L2.counts[ir], _merge_actions(G, game.red.available))
        total_pairs += float(np.sum(n_a * n_b))
        work += float(np.sum(n_a * n_b + n_a * L1.size + n_b * L2.size))
        peak = float(np.max(stage_memory(n_a, n_b, L1.size, L2.size)))
        if work > max_work or peak > limit:
            what = (
                f"about {work:.3g} operations by t={t} exceed the limit {max_work:.3g}"
                if work > max_work
                else f"a stage game at t={t} needs about {format_bytes(int(peak))} of memory, "
                f"over the limit of {format_bytes(limit)} (--max-memory)"
            )
            raise ResourceError(
                f"finite game (N1={n1}, N2={n2}): {what}; {int(np.max(n_a)):,} x "
                f"{int(np.max(n_b)):,} allocations at most per state ({est.describe()})"
            )
        kernels.append((F, G))
        e_a = np.any((F > 0) & game.blue.available[None, :, :, None], axis=2)
        e_b = np.any((G > 0) & game.red.available[None, :, :, None], axis=2)
        sup_a = _support(L1.counts[ib], e_a, L1.counts)
        sup_b = _support(L2.counts[ir], e_b, L2.counts)
        nxt = (sup_a.T.astype(np.float64) @ sup_b.astype(np.float64)) > 0
        reach.append(tuple(np.nonzero(nxt)))  # type: ignore[arg-type]

    # Backward: three tables at once.
    values = np.full((3, T + 1, C1, C2), np.nan)
    ib, ir = reach[T]
    values[:, T, ib, ir] = game.reward(T, *pairs_of(ib, ir))[None, :]
    lps = 0
    first: tuple[Stage, int, int, MatrixGame] | None = None
    for t in range(T - 1, -1, -1):
        ib, ir = reach[t]
        F, G = kernels[t]
        r = game.reward(t, *pairs_of(ib, ir))
        J_next = values[:, t + 1]
        for b in range(ib.size):
            st = _stage(game, L1.counts[ib[b]], L2.counts[ir[b]], F[b], G[b], float(r[b]),
                        J_next, L1, L2)  # fmt: skip
            lo_m, val_m, up_m = st.M[0], st.M[1], st.M[2]
            i_lo = int(np.argmax(lo_m.min(axis=1)))
            j_up = int(np.argmin(up_m.max(axis=0)))
            mg = matrix_game(val_m)
            lps += int(mg.lp)
            values[0, t, ib[b], ir[b]] = lo_m[i_lo].min()
            values[1, t, ib[b], ir[b]] = mg.value
            values[2, t, ib[b], ir[b]] = up_m[:, j_up].max()
            if t == 0:
                first = (st, i_lo, j_up, mg)
        if progress is not None:
            progress(t, T)
    i0, j0 = int(reach[0][0][0]), int(reach[0][1][0])
    if first is None:  # T == 0: no decision
        X, U, Y, V = (game.blue.n_states, game.blue.n_actions, game.red.n_states,
                      game.red.n_actions)  # fmt: skip
        st = Stage(np.zeros((0, X, U), np.int64), np.zeros((0, Y, V), np.int64),
                   np.zeros((0, C1)), np.zeros((0, C2)), np.zeros((3, 0, 0)))  # fmt: skip
        blue_first, red_first = np.zeros((X, U), np.int64), np.zeros((Y, V), np.int64)
        blue_mixed: list[tuple[float, IntArray]] = []
        red_mixed: list[tuple[float, IntArray]] = []
    else:
        st, i_lo, j_up, mg = first
        blue_first, red_first = st.blue_alloc[i_lo], st.red_alloc[j_up]
        blue_mixed = [(float(p), st.blue_alloc[k]) for k, p in enumerate(mg.x) if p > 1e-9]
        red_mixed = [(float(p), st.red_alloc[k]) for k, p in enumerate(mg.y) if p > 1e-9]
    return FiniteValue(
        n1=n1,
        n2=n2,
        blue0=blue_c,
        red0=red_c,
        pure_lower=float(values[0, 0, i0, j0]),
        value=float(values[1, 0, i0, j0]),
        pure_upper=float(values[2, 0, i0, j0]),
        blue_first=blue_first,
        red_first=red_first,
        blue_mixed=blue_mixed,
        red_mixed=red_mixed,
        reachable=[int(x[0].size) for x in reach],
        pairs=total_pairs,
        work=work,
        lps=lps,
        seconds=time.perf_counter() - start,
        estimate=est,
        values=values,
    )


def _n_allocs(counts: IntArray, rep: IntArray) -> FloatArray:
    """Allocations per state after merging equal actions: ``counts: (B, S)``, ``rep: (B, S, A)``
    -> ``(B,)``: ``prod_s C(c_s + A'_s - 1, A'_s - 1)`` with ``A'_s`` distinct representatives."""
    out = np.ones(counts.shape[0])
    for s in range(counts.shape[1]):
        row = rep[:, s, :]
        distinct = np.array([np.unique(x[x >= 0]).size for x in row])
        out *= np.array([comb(int(c) + d - 1, d - 1) for c, d in zip(counts[:, s], distinct,
                                                                       strict=True)])  # fmt: skip
    return out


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
    args = (fv.n1, fv.n2, fv.blue0, fv.red0, max_states)
    blue_worst = best_response(game, solution, "red", *args, max_memory=max_memory).value
    red_worst = best_response(game, solution, "blue", *args, max_memory=max_memory).value
    return blue_worst, red_worst
