"""Exact finite-population best response, by dynamic programming over count vectors.

The *deployed* team plays an identical strategy (each of its agents samples its action from the
local policy ``pi_t(mu^N_t, nu^N_t): (S_d, A_d)`` of a
:class:`~mftg_cli.finite.strategies.Strategy`). The *responding* team (``side``) is played by a
centralized controller that sees everything and at each step chooses an *allocation* ``k: (S, A)``:
how many of its ``c_s`` agents at each state ``s`` take each action ``a``. Such a controller can do
whatever any team of non-identical agents under mean-field sharing can (it may imitate each agent's
rule), so its value is a certified worst case for the deployed strategy (paper, "Performance
Guarantees": ``min over psi^{N_2}`` of ``J^{N, alpha*, psi^{N_2}}``). Agents are exchangeable and
the dynamics and rewards depend on the empirical distributions only, so the controller's problem is
an MDP on the joint count vector ``(m, n)`` (opponent counts, own counts) and deterministic
allocations are optimal::

    J_T(m, n) = r_T(m / N_d, n / N_r)
    J_t(m, n) = r_t + opt_k  E[ J_{t+1}(M', N') ],   M' ~ deployed law,  N' ~ law under k

where ``opt`` is ``min`` when Red responds and ``max`` when Blue does. Given ``(m, n)``, ``M'`` and
``N'`` are independent; ``M'`` is a sum over states of ``Multinomial(m_s, q[s])`` with
``q[s, s'] = sum_a pi[s, a] f(s'|s, a)``, and ``N'`` a sum over ``(s, a)`` of
``Multinomial(k[s, a], g(.|s, a))``.

How it is fast. Expectations are taken in the Fourier domain of the count lattice
``{0..N}^(S-1)`` (the first ``S - 1`` counts fix the last): the probability generating function of
a sum of independent multinomials is the product of ``(sum_s' P[s'] z_s')^k`` per (state, action),
so with ``W^(l)``, the FFT of the continuation value over the lattice,
``E[W(N')] = Re sum_l W^(l) prod_{s,a} phi_{s,a}(l)^{k[s,a]} / M`` (``M`` lattice points; exact
up to rounding, no aliasing since counts never exceed ``N``). Per own state ``s`` the factor
``A_s[k_s, l]`` is tabulated once for all allocations ``k_s`` of the ``c_s`` agents there, and the
allocations of different states combine by a product and one contraction over ``l`` (a batched
matrix product for two states). Actions whose kernel rows coincide at a pair are merged (their split
cannot matter), the deployed policy is evaluated once per ``(t, joint count state)``, and only the
joint count states reachable from the start are visited (supports by Gale's transport condition).

Cost per reachable joint state at ``t < T``: about ``M_own * (M_opp + prod_s C(c_s + A_s - 1,
A_s - 1))`` complex multiply-adds. Example 1 at ``N = 40`` (24 Blue, 16 Red agents, 2 states and
2 actions each): 425 joint states, at most 81 allocations each; milliseconds.

Shapes: ``C_own, C_opp`` count vectors of each team
(:func:`mftg_cli.coordinator.simplex.grid_counts` order), value tables ``(C_opp, C_own)`` with NaN
where unreachable, allocations ``(C_opp, C_own, S, A)``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from math import comb
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..coordinator.simplex import grid_counts, grid_index
from ..coordinator.solution import Solution
from ..errors import ResourceError, UserError
from ..game.compiled import CompiledGame, Team
from ..memory import format_bytes, memory_limit
from .strategies import Strategy, StrategyContext, make_strategy, register_strategy

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]
ComplexArray = NDArray[np.complex128]

SIDES = ("blue", "red")
#: Default cap on the joint count states reachable at one decision time ``t < T``: the deployed
#: strategy is evaluated at each (one ``solver.one_step`` per state for coordinator strategies).
DEFAULT_MAX_STATES = 20_000
#: Cap on the points of the joint count lattice (value tables and their FFT are that large).
MAX_LATTICE = 10_000_000
#: Default cap on the estimated complex multiply-adds of the allocation search.
DEFAULT_MAX_WORK = 4e10
#: Elements per temporary block (complex) when batching joint states.
_BLOCK = 4_000_000

#: ``progress(t, horizon)`` after each backward step (``t`` counts down to 0).
Progress = Callable[[int, int], None]


class LocalPolicyFn(Protocol):
    """Anything with ``batch(t, mu: (B, X), nu: (B, Y)) -> (B, S, A)``, like a Strategy."""

    def batch(self, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray: ...


# --------------------------------------------------------------------------- sizes
@dataclass(frozen=True)
class SizeEstimate:
    """Size of an exact best response before pruning to reachable states.

    ``allocations`` sums over own count vectors the number of allocations ``k: (S, A)`` (without
    merging equal actions): ``C(N + K - 1, K - 1)`` for ``K`` available (state, action) pairs.
    ``work`` bounds the complex multiply-adds:
    ``T * C_opp * M_own * (allocations + C_own * M_opp)``.
    """

    own_states: int
    opp_states: int
    joint_states: int
    allocations: int
    max_allocations: int
    work: float


def _team(game: CompiledGame, side: str) -> Team:
    return game.blue if side == "blue" else game.red


def _other(side: str) -> str:
    return "red" if side == "blue" else "blue"


def _lattice_size(n: int, s: int) -> int:
    return (n + 1) ** (s - 1)


def estimate_size(game: CompiledGame, side: str, n1: int, n2: int) -> SizeEstimate:
    """Count states and allocations of the best response of ``side`` with ``n1``/``n2`` agents."""
    own, opp = _team(game, side), _team(game, _other(side))
    n_own, n_opp = (n1, n2) if side == "blue" else (n2, n1)
    c_own = comb(n_own + own.n_states - 1, own.n_states - 1)
    c_opp = comb(n_opp + opp.n_states - 1, opp.n_states - 1)
    k = int(own.available.sum())
    allocs = comb(n_own + k - 1, k - 1)
    per_state = [int(a) for a in own.available.sum(axis=1)]
    # the most allocations at one count vector: agents spread to maximize prod C(c_s + A_s - 1, ..)
    best = 0
    if own.n_states <= 3 and n_own <= 400:
        for c in grid_counts(own.n_states, n_own):
            p = 1
            for s, cs in enumerate(c):
                p *= comb(int(cs) + per_state[s] - 1, per_state[s] - 1)
            best = max(best, p)
    else:
        best = allocs
    m_own = _lattice_size(n_own, own.n_states)
    m_opp = _lattice_size(n_opp, opp.n_states)
    work = float(game.horizon) * c_opp * m_own * (allocs + c_own * m_opp)
    return SizeEstimate(c_own, c_opp, c_own * c_opp, allocs, best, work)


def memory_estimate(game: CompiledGame, side: str, n1: int, n2: int, t0: int = 0) -> int:
    """Bytes a best response holds at its peak: dense value tables ``(C_opp, C_own)`` for
    ``t = t0..T``, allocation tables ``(C_opp, C_own, S, A)`` for ``t < T``, the FFT of the joint
    count lattice (a few complex copies) and one block of temporaries."""
    own, opp = _team(game, side), _team(game, _other(side))
    n_own, n_opp = (n1, n2) if side == "blue" else (n2, n1)
    joint = comb(n_own + own.n_states - 1, own.n_states - 1) * comb(
        n_opp + opp.n_states - 1, opp.n_states - 1
    )
    steps = max(game.horizon - t0, 0)
    lattice = _lattice_size(n_own, own.n_states) * _lattice_size(n_opp, opp.n_states)
    tables = 8 * joint * ((steps + 1) + steps * own.n_states * own.n_actions)
    block = min(_BLOCK, 4 * joint * _lattice_size(n_own, own.n_states))
    return int(tables + 48 * lattice + 3 * 16 * block)


# --------------------------------------------------------------------------- lattices
@dataclass(frozen=True)
class _Lattice:
    """The count lattice ``{0..N}^(S-1)`` of one team and its Fourier phases.

    ``counts: (C, S)``; ``index: (C,)`` flat lattice index of each count vector;
    ``phase: (M, S)`` with ``phase[l, s'] = exp(2 pi i l_s' / (N + 1))`` and 1 for the last state.
    ``half: (H,)`` the frequencies with last coordinate ``<= (N + 1) // 2`` and ``weight: (H,)``
    (2, or 1 on the self-conjugate slices): for real ``W`` and a real law ``p``,
    ``sum_l W^(l) p^(l) = sum_half weight * Re(W^(l) p^(l))``.
    """

    n: int
    n_states: int
    counts: IntArray
    shape: tuple[int, ...]
    index: IntArray
    phase: ComplexArray
    half: IntArray
    weight: FloatArray

    @property
    def size(self) -> int:
        return int(self.phase.shape[0])


def _lattice(n: int, n_states: int) -> _Lattice:
    counts = grid_counts(n_states, n)
    shape = (n + 1,) * (n_states - 1)
    if n_states == 1:
        index = np.zeros(counts.shape[0], dtype=np.int64)
        phase = np.ones((1, 1), dtype=np.complex128)
        half, weight = np.zeros(1, dtype=np.int64), np.ones(1)
    else:
        index = np.ravel_multi_index(tuple(counts[:, :-1].T), shape).astype(np.int64)
        ls = np.indices(shape).reshape(n_states - 1, -1).T  # (M, S-1)
        phase = np.ones((ls.shape[0], n_states), dtype=np.complex128)
        phase[:, :-1] = np.exp(2j * np.pi * ls / (n + 1))
        last = ls[:, -1]
        half = np.flatnonzero(2 * last <= n + 1)
        self_conj = (last[half] == 0) | (2 * last[half] == n + 1)
        weight = np.where(self_conj, 1.0, 2.0)
    return _Lattice(n, n_states, counts, shape, index, phase, half, weight)


def _cpow(z: ComplexArray, k: IntArray | int) -> ComplexArray:
    """``z ** k`` for integer ``k >= 0`` (broadcast), with ``0 ** 0 = 1``."""
    k_arr = np.asarray(k)
    out: ComplexArray = np.power(np.abs(z), k_arr) * np.exp(1j * k_arr * np.angle(z))
    return out


def _powers(z: ComplexArray, top: int) -> ComplexArray:
    """``z ** 0 .. z ** top``: ``z: (B, M)`` -> ``(B, top + 1, M)`` (repeated products)."""
    table = np.empty((z.shape[0], top + 1, z.shape[1]), dtype=np.complex128)
    table[:, 0] = 1.0
    if top >= 1:
        table[:, 1:] = z[:, None, :]
        np.cumprod(table[:, 1:], axis=1, out=table[:, 1:])
    return table


def _pgf(q: FloatArray, counts: IntArray, lat: _Lattice) -> ComplexArray:
    """PGF at the lattice phases of ``sum_s Multinomial(counts[b, s], q[b, s])``.

    ``q: (B, S, S')``, ``counts: (B, S)`` -> ``(B, M)``.
    """
    z = np.einsum("bsk,mk->bsm", q.astype(np.complex128), lat.phase)  # (B, S, M)
    out: ComplexArray = np.prod(_cpow(z, counts[:, :, None]), axis=1)
    return out


# --------------------------------------------------------------------------- supports
def _subsets(n: int) -> BoolArray:
    """``(2^n - 1, n)``: the non-empty subsets of ``range(n)`` as indicator rows."""
    ids = np.arange(1, 2**n)
    return ((ids[:, None] >> np.arange(n)[None, :]) & 1).astype(bool)


def _support(counts: IntArray, edges: BoolArray, targets: IntArray) -> BoolArray:
    """Which next count vectors have positive probability (Gale's transport condition).

    ``counts: (B, S)`` agents now, ``edges: (B, S, S')`` where an agent may move, ``targets:
    (C, S')`` -> ``(B, C)``. ``n'`` is reachable iff for every set ``U`` of next states,
    ``sum_{U} n' <= sum of c_s over states s with an edge into U``.
    """
    subs = _subsets(targets.shape[1]).astype(np.int64)  # (U, S')
    demand = targets @ subs.T  # (C, U)
    touches = (edges.astype(np.int64) @ subs.T) > 0  # (B, S, U)
    supply = np.einsum("bs,bsu->bu", counts, touches.astype(np.int64))  # (B, U)
    out = np.empty((counts.shape[0], targets.shape[0]), dtype=bool)
    step = max(1, _BLOCK // max(1, demand.size))
    for lo in range(0, counts.shape[0], step):
        hi = lo + step
        out[lo:hi] = np.all(demand[None, :, :] <= supply[lo:hi, None, :], axis=-1)
    return out


# --------------------------------------------------------------------------- result
@dataclass
class BestResponseResult:
    """The exact best response of ``side`` and its value.

    ``values[t]: (C_opp, C_own)``: ``J_t`` at reachable joint count states (NaN elsewhere);
    ``allocations[t]: (C_opp, C_own, S, A)``: the optimal action counts (-1 where unreachable),
    ``t = 0..T-1``. ``reachable[t]``: number of reachable joint count states.
    """

    value: float
    side: str
    n1: int
    n2: int
    blue0: IntArray
    red0: IntArray
    t0: int
    reachable: list[int]
    evaluated: int
    work: float
    seconds: float
    estimate: SizeEstimate
    values: list[FloatArray] = field(repr=False)
    allocations: list[IntArray] = field(repr=False)

    def _index(self, blue_counts: IntArray, red_counts: IntArray) -> tuple[int, int]:
        b = np.asarray(blue_counts, dtype=np.int64)
        r = np.asarray(red_counts, dtype=np.int64)
        ib, ir = int(grid_index(b, self.n1)), int(grid_index(r, self.n2))
        return (ir, ib) if self.side == "blue" else (ib, ir)

    def value_at(self, t: int, blue_counts: IntArray, red_counts: IntArray) -> float:
        """``J_t`` at a joint count state (NaN if not reachable from the start)."""
        i = self._index(blue_counts, red_counts)
        return float(self.values[t - self.t0][i])

    def allocation(self, t: int, blue_counts: IntArray, red_counts: IntArray) -> IntArray | None:
        """``(S, A)`` action counts of the responding team at ``t``, or None if unreachable."""
        if not self.t0 <= t < self.t0 + len(self.allocations):
            return None
        a = self.allocations[t - self.t0][self._index(blue_counts, red_counts)]
        return None if a[0, 0] < 0 else np.array(a)


# --------------------------------------------------------------------------- the DP
def _merge_actions(K: FloatArray, available: BoolArray) -> IntArray:
    """``rep: (B, S, A)``: the first available action with the same kernel row, -1 if unavailable.

    ``K: (B, S, A, S')``.
    """
    B, S, A, _ = K.shape
    rep = np.full((B, S, A), -1, dtype=np.int64)
    for s in range(S):
        for a in np.flatnonzero(available[s]):
            rep[:, s, a] = a
            for a2 in np.flatnonzero(available[s]):
                if a2 >= a:
                    break
                same = np.all(K[:, s, a, :] == K[:, s, a2, :], axis=-1) & (rep[:, s, a] == a)
                rep[same, s, a] = rep[same, s, a2]
    return rep


def _classes(rep_row: IntArray) -> list[IntArray]:
    """Representative actions per state from one ``rep: (S, A)`` row."""
    return [np.unique(r[r >= 0]) for r in rep_row]


def _n_allocations(c: IntArray, classes: list[IntArray]) -> int:
    p = 1
    for s, cl in enumerate(classes):
        p *= comb(int(c[s]) + len(cl) - 1, len(cl) - 1)
    return p


def _opponent_policy(opponent: Any, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
    if hasattr(opponent, "batch"):
        return np.asarray(opponent.batch(t, mu, nu), dtype=np.float64)
    if hasattr(opponent, "local"):
        return np.stack([np.asarray(opponent.local(t, m, n)) for m, n in zip(mu, nu, strict=True)])
    raise TypeError("opponent must have batch(t, mu, nu) or local(t, mu, nu)")


def _deployed(solution: Solution, game: CompiledGame, side: str) -> Strategy:
    """The coordination strategy the other team deploys: Blue's maxmin or Red's minmax."""
    spec = "maxmin" if side == "red" else "minmax"
    return make_strategy(spec, _other(side), game, solution)


def best_response(
    game: CompiledGame,
    opponent: Solution | Strategy | LocalPolicyFn,
    side: str,
    n1: int,
    n2: int,
    blue0: IntArray | None = None,
    red0: IntArray | None = None,
    max_states: int = DEFAULT_MAX_STATES,
    *,
    max_work: float = DEFAULT_MAX_WORK,
    t0: int = 0,
    progress: Progress | None = None,
    max_memory: int | None = None,
) -> BestResponseResult:
    """Best response of team ``side`` (``"blue"`` maximizes, ``"red"`` minimizes) to ``opponent``.

    ``opponent``: the other team's identical strategy (anything with ``batch(t, mu, nu)``), or a
    :class:`Solution` (then Blue deploys ``maxmin`` against a Red response, Red ``minmax``).
    ``n1, n2``: Blue and Red agents. ``blue0: (X,)``, ``red0: (Y,)``: counts at ``t0`` (default:
    the teams' initial mean fields rounded by largest remainder). Raises :class:`ResourceError`
    when more than ``max_states`` joint count states are reachable at some decision time
    ``t < T``, when the estimated work exceeds ``max_work`` complex multiply-adds, or when the
    joint count lattice exceeds :data:`MAX_LATTICE` points, or when :func:`memory_estimate`
    exceeds ``max_memory`` bytes (default: 80% of the free memory). These checks come before the
    deployed strategy is evaluated at a step, so a refusal costs little.
    """
    t_start = time.perf_counter()
    if side not in SIDES:
        raise ValueError(f"side must be blue or red, not {side!r}")
    if n1 < 1 or n2 < 1:
        raise UserError(f"best response: both teams need agents (N1={n1}, N2={n2})")
    if isinstance(opponent, Solution):
        opponent = _deployed(opponent, game, side)
    if getattr(opponent, "allocation", False):
        raise UserError(
            f"--{side} best-response: the other team plays count allocations (a best response "
            "itself); it must play an identical strategy"
        )
    own, opp = _team(game, side), _team(game, _other(side))
    blue_c = _initial_counts(game.blue, n1, blue0)
    red_c = _initial_counts(game.red, n2, red0)
    n_own, n_opp = (n1, n2) if side == "blue" else (n2, n1)
    own0, opp0 = (blue_c, red_c) if side == "blue" else (red_c, blue_c)
    est = estimate_size(game, side, n1, n2)
    lattice = _lattice_size(n_own, own.n_states) * _lattice_size(n_opp, opp.n_states)
    if lattice > MAX_LATTICE:
        raise ResourceError(
            f"best response ({side}, N1={n1}, N2={n2}): the joint count lattice has {lattice:,} "
            f"points, above {MAX_LATTICE:,} (memory)"
        )
    need = memory_estimate(game, side, n1, n2, t0)
    limit = memory_limit(max_memory)
    if need > limit:
        raise ResourceError(
            f"best response ({side}, N1={n1}, N2={n2}): needs about {format_bytes(need)} of memory "
            f"({est.joint_states:,} joint count states), over the limit of {format_bytes(limit)} "
            "(--max-memory)"
        )
    T = game.horizon
    L_own, L_opp = _lattice(n_own, own.n_states), _lattice(n_opp, opp.n_states)
    sign = 1.0 if side == "blue" else -1.0  # optimize sign * E: argmax

    def pairs(i_opp: IntArray, i_own: IntArray) -> tuple[FloatArray, FloatArray]:
        m = L_opp.counts[i_opp] / float(n_opp)
        n = L_own.counts[i_own] / float(n_own)
        return (n, m) if side == "blue" else (m, n)

    # Forward: reachable joint states, the deployed team's per-agent law q and own kernels.
    reach: list[tuple[IntArray, IntArray]] = [
        (
            np.array([int(grid_index(opp0, n_opp))], dtype=np.int64),
            np.array([int(grid_index(own0, n_own))], dtype=np.int64),
        )
    ]
    stage: list[tuple[FloatArray, FloatArray, IntArray]] = []  # (q_opp, K_own, rep) per t
    work = 0.0
    for t in range(t0, T):
        i_opp, i_own = reach[-1]
        if i_opp.size > max_states:
            raise ResourceError(
                f"best response ({side}, N1={n1}, N2={n2}): {i_opp.size:,} joint count states "
                f"reachable at t={t} exceed the limit {max_states:,}"
            )
        mu, nu = pairs(i_opp, i_own)
        K_own = game.kernel(own, t, mu, nu)  # (B, S, A, S)
        rep = _merge_actions(K_own, own.available)
        work += _work(L_own.counts[i_own], rep, L_own.half.size, L_opp.size)
        if work > max_work:
            raise ResourceError(
                f"best response ({side}, N1={n1}, N2={n2}): about {work:.3g} operations "
                f"by t={t} exceed the limit {max_work:.3g}"
            )
        K_opp = game.kernel(opp, t, mu, nu)
        pi = _opponent_policy(opponent, t, mu, nu)  # (B, S_opp, A_opp)
        q = np.clip(np.einsum("bsa,bsaz->bsz", pi, K_opp), 0.0, None)
        tot = q.sum(axis=-1, keepdims=True)
        q = np.divide(q, tot, out=np.zeros_like(q), where=tot > 0)
        stage.append((q, K_own, rep))
        e_own = np.any((K_own > 0) & own.available[None, :, :, None], axis=2)
        sup_opp = _support(L_opp.counts[i_opp], q > 0, L_opp.counts)
        sup_own = _support(L_own.counts[i_own], e_own, L_own.counts)
        nxt = (sup_opp.T.astype(np.float64) @ sup_own.astype(np.float64)) > 0
        reach.append(tuple(np.nonzero(nxt)))  # type: ignore[arg-type]

    # Backward.
    shape = (L_opp.counts.shape[0], L_own.counts.shape[0])
    i_opp, i_own = reach[-1]
    J = np.full(shape, np.nan)
    J[i_opp, i_own] = game.reward(T, *pairs(i_opp, i_own))
    values: list[FloatArray] = [J]
    allocs: list[IntArray] = []
    evaluated = 0
    for t in range(T - 1, t0 - 1, -1):
        q, K_own, rep = stage[t - t0]
        i_opp, i_own = reach[t - t0]
        Jhat = _joint_fft(np.nan_to_num(values[0], nan=0.0), L_opp, L_own)[:, L_own.half]
        pgf_opp = _pgf(q, L_opp.counts[i_opp], L_opp)  # (B, M_opp)
        best = np.empty(i_opp.shape[0])
        alloc = np.full((*shape, own.n_states, own.n_actions), -1, dtype=np.int64)
        # group joint states by own counts and merged-action pattern: same allocation sets
        key = np.concatenate([i_own[:, None], rep.reshape(rep.shape[0], -1)], axis=1)
        _, group = np.unique(key, axis=0, return_inverse=True)
        order = np.argsort(group.reshape(-1), kind="stable")
        cuts = np.flatnonzero(np.diff(group.reshape(-1)[order])) + 1
        for sel in np.split(order, cuts):
            c = L_own.counts[i_own[sel[0]]]
            classes = _classes(rep[sel[0]])
            comps = [grid_counts(len(cl), int(c[s])) for s, cl in enumerate(classes)]
            n_alloc = int(np.prod([x.shape[0] for x in comps]))
            evaluated += n_alloc * sel.size
            per_b = L_own.half.size * (n_alloc + 2 * sum(x.shape[0] for x in comps))
            step = max(1, _BLOCK // max(1, per_b))
            for lo in range(0, sel.size, step):
                b = sel[lo : lo + step]
                what = pgf_opp[b] @ Jhat / L_opp.size  # (Bc, H_own)
                e = _expectations(K_own[b], classes, comps, what, L_own)  # (Bc, n_alloc)
                k = np.argmax(sign * e, axis=1)
                best[b] = e[np.arange(b.size), k]
                alloc[i_opp[b], i_own[b]] = _allocation_matrix(k, classes, comps, own)
        r = game.reward(t, *pairs(i_opp, i_own))
        J = np.full(shape, np.nan)
        J[i_opp, i_own] = r + best
        values.insert(0, J)
        allocs.insert(0, alloc)
        if progress is not None:
            progress(t, T)
    i0 = (int(reach[0][0][0]), int(reach[0][1][0]))
    return BestResponseResult(
        value=float(values[0][i0]),
        side=side,
        n1=n1,
        n2=n2,
        blue0=blue_c,
        red0=red_c,
        t0=t0,
        reachable=[int(r[0].size) for r in reach],
        evaluated=evaluated,
        work=work,
        seconds=time.perf_counter() - t_start,
        estimate=est,
        values=values,
        allocations=allocs,
    )


def _initial_counts(team: Team, n: int, given: IntArray | None) -> IntArray:
    if given is not None:
        c = np.asarray(given, dtype=np.int64).reshape(-1)
        if c.shape[0] != team.n_states or np.any(c < 0) or int(c.sum()) != n:
            raise UserError(
                f"best response: initial {team.name} counts {c.tolist()} must be "
                f"{team.n_states} non-negative integers summing to {n}"
            )
        return c
    if team.initial is None:
        raise UserError(f"best response: the game has no initial {team.name} mean field")
    from .counts import round_to_counts

    return np.asarray(round_to_counts(team.initial, n), dtype=np.int64)


def _work(own_counts: IntArray, rep: IntArray, m_own: int, m_opp: int) -> float:
    """Estimated complex multiply-adds of one backward step over these joint states.

    ``own_counts: (B, S)``, ``rep: (B, S, A)`` from :func:`_merge_actions`.
    """
    key = np.concatenate([own_counts, rep.reshape(rep.shape[0], -1)], axis=1)
    rows, mult = np.unique(key, axis=0, return_counts=True)
    S = own_counts.shape[1]
    total = 0.0
    for row, k in zip(rows, mult, strict=True):
        n_alloc = _n_allocations(row[:S], _classes(row[S:].reshape(rep.shape[1:])))
        total += float(k) * m_own * (n_alloc + m_opp)
    return total


def _joint_fft(J: FloatArray, L_opp: _Lattice, L_own: _Lattice) -> ComplexArray:
    """FFT of ``J: (C_opp, C_own)`` placed on the joint lattice -> ``(M_opp, M_own)``."""
    arr = np.zeros((L_opp.size, L_own.size))
    arr[L_opp.index[:, None], L_own.index[None, :]] = J
    out: ComplexArray = np.fft.fftn(arr.reshape(L_opp.shape + L_own.shape)).reshape(
        L_opp.size, L_own.size
    )
    return out


def _expectations(
    K: FloatArray,
    classes: list[IntArray],
    comps: list[IntArray],
    what: ComplexArray,
    lat: _Lattice,
) -> FloatArray:
    """``E[W(N')]`` for every allocation: ``(B, prod_s N_s)``, allocations in C order over states.

    ``K: (B, S, A, S')`` own kernels, ``comps[s]: (N_s, |classes[s]|)`` action counts at state
    ``s`` over its merged actions (lexicographic), ``what: (B, H)`` the FFT of the continuation
    value on the half spectrum ``lat.half``.
    """
    B = K.shape[0]
    phase = lat.phase[lat.half]  # (H, S')
    acc: ComplexArray = (what * lat.weight)[:, None, :]  # (B, 1, H): running product over states
    for s, cl in enumerate(classes):
        c_s = int(comps[s][0].sum())
        phi = np.einsum("bak,mk->bam", K[:, s, cl, :].astype(np.complex128), phase)  # (B, A', H)
        if len(cl) == 1:
            a_s = _powers(phi[:, 0], c_s)[:, c_s:, :]  # (B, 1, H)
        elif len(cl) == 2:  # comps are (0, c), (1, c - 1), ..., (c, 0)
            a_s = _powers(phi[:, 0], c_s) * _powers(phi[:, 1], c_s)[:, ::-1, :]
        else:
            a_s = np.ones((B, comps[s].shape[0], phase.shape[0]), dtype=np.complex128)
            for j in range(len(cl)):
                a_s *= _powers(phi[:, j], c_s)[:, comps[s][:, j], :]
        if s == len(classes) - 1:
            e = np.matmul(acc, a_s.transpose(0, 2, 1))  # (B, P, N_s)
            return np.asarray(e.real.reshape(B, -1) / lat.size)
        acc = (acc[:, :, None, :] * a_s[:, None, :, :]).reshape(B, -1, phase.shape[0])
    raise AssertionError("a team has at least one state")


def _allocation_matrix(
    k: IntArray, classes: list[IntArray], comps: list[IntArray], team: Team
) -> IntArray:
    """``(B, S, A)`` action counts from flat allocation indices ``k: (B,)``."""
    sizes = [x.shape[0] for x in comps]
    parts = np.unravel_index(k, sizes)
    out = np.zeros((k.shape[0], team.n_states, team.n_actions), dtype=np.int64)
    for s, cl in enumerate(classes):
        out[:, s, cl] = comps[s][parts[s]]
    return out


# --------------------------------------------------------------------------- as a strategy
class BestResponseStrategy(Strategy):
    """The exact best response as a rollout strategy.

    A best response is a *count allocation*, not an identical local policy: use
    :meth:`allocate` (``(S, A)`` action counts at a joint count state) to play it exactly.
    :meth:`batch` returns the allocation's fractions ``k[s, a] / c_s`` (uniform where ``c_s = 0``)
    for callers that only take local policies; sampling from those is *not* the best response.
    The DP runs on first use from the first queried state, and again from any state it missed.
    """

    name = "best-response"
    #: rollouts should call :meth:`allocate_batch` instead of sampling from :meth:`batch`.
    allocation = True

    def __init__(
        self,
        game: CompiledGame,
        opponent: Strategy | LocalPolicyFn,
        side: str,
        n1: int,
        n2: int,
        max_states: int = DEFAULT_MAX_STATES,
        max_work: float = DEFAULT_MAX_WORK,
    ) -> None:
        self.game, self.opponent, self.side = game, opponent, side
        self.n1, self.n2 = n1, n2
        self.max_states, self.max_work = max_states, max_work
        self.results: list[BestResponseResult] = []

    def _lookup(self, t: int, blue: IntArray, red: IntArray) -> IntArray:
        for res in self.results:
            a = res.allocation(t, blue, red)
            if a is not None:
                return a
        res = best_response(
            self.game,
            self.opponent,
            self.side,
            self.n1,
            self.n2,
            blue,
            red,
            self.max_states,
            max_work=self.max_work,
            t0=t,
        )
        self.results.append(res)
        a = res.allocation(t, blue, red)
        assert a is not None
        return a

    def allocate(self, t: int, blue_counts: IntArray, red_counts: IntArray) -> IntArray:
        """``(S, A)`` action counts of the responding team at a joint count state."""
        return self._lookup(t, np.asarray(blue_counts), np.asarray(red_counts))

    def allocate_batch(self, t: int, blue_counts: IntArray, red_counts: IntArray) -> IntArray:
        """``blue_counts: (B, X)``, ``red_counts: (B, Y)`` -> ``(B, S, A)`` action counts."""
        return np.stack(
            [self.allocate(t, b, r) for b, r in zip(blue_counts, red_counts, strict=True)]
        )

    def batch(self, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        blue = np.rint(np.asarray(mu) * self.n1).astype(np.int64)
        red = np.rint(np.asarray(nu) * self.n2).astype(np.int64)
        k = self.allocate_batch(t, blue, red).astype(np.float64)
        team = _team(self.game, self.side)
        c = k.sum(axis=-1, keepdims=True)
        uni = np.broadcast_to(team.uniform_local(), k.shape)
        return np.where(c > 0, k / np.where(c > 0, c, 1.0), uni)


def _factory(arg: str | None, ctx: StrategyContext) -> Strategy:
    opt = f"--{ctx.side}"
    if ctx.n1 is None or ctx.n2 is None:
        raise UserError(f"{opt} best-response: needs the team sizes N1, N2")
    opponent = ctx.opponent
    if opponent is None:
        raise UserError(
            f"{opt} best-response: needs the other team's strategy (only one team can be a "
            "best response)"
        )
    max_states = ctx.extras.get("exact_up_to", DEFAULT_MAX_STATES)
    assert isinstance(max_states, int)
    return BestResponseStrategy(ctx.game, opponent, ctx.side, ctx.n1, ctx.n2, max_states)


register_strategy(
    "best-response",
    _factory,
    help="exact finite-population best response (count allocations) to the other team",
)
