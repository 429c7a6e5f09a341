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
    J_t(m, n) = r_t + gamma opt_k  E[ J_{t+1}(M', N') ],   M' ~ deployed law,  N' ~ law under k

where ``opt`` is ``min`` when Red responds and ``max`` when Blue does and ``gamma`` the game's
discount (1: the paper's game). Given ``(m, n)``, ``M'`` and ``N'`` are independent; ``M'`` is a
sum over states of ``Multinomial(m_s, q[s])`` with ``q[s, s'] = sum_a pi[s, a] f(s'|s, a)``, and
``N'`` a sum over ``(s, a)`` of ``Multinomial(k[s, a], g(.|s, a))``. For the discounted infinite
horizon (stationary kernels, reward and deployed strategy) the same operator is iterated to its
fixed point ``J = r + gamma opt_k E[J(M', N')]`` with the certified stop of
:func:`mftg_cli.finite.engine.value_iteration`; the allocations are then stationary.

This is the count-space engine (:mod:`mftg_cli.finite.engine`) with the one-side-optimizing stage
operator (:class:`~mftg_cli.finite.operators.ResponseOperator`). How it is fast: the deployed
team's law ``p`` is contracted with ``J'`` in the count domain, ``w(n') = sum_m' p(m')
J'(m', n')``, and ``E_k[w(N')]`` for every allocation ``k`` at once in the Fourier domain of the
responding team's count lattice ``{0..N}^(S-1)``: the generating function of a sum of independent
multinomials is the product of ``(sum_s' P[s'] z_s')^k`` per (state, action), so with ``w^``, the
FFT of ``w`` over the lattice, ``E[w(N')] = Re sum_l w^(l) prod_{s,a} phi_{s,a}(l)^{k[s,a]} / M``
(``M`` lattice points; exact up to rounding, no aliasing since counts never exceed ``N``). Per own
state ``s`` the factor ``A_s[k_s, l]`` is tabulated once for all allocations ``k_s`` of the ``c_s``
agents there, and the allocations of different states combine by a product and one contraction
over ``l`` (a batched matrix product for two states). Actions whose kernel rows coincide at a pair
are merged (their split cannot matter), the deployed policy is evaluated once per ``(t, joint
count state)`` (once per state for the infinite horizon), and only the joint count states reachable
from the start are visited (supports by Gale's transport condition) and stored.

Cost per reachable joint state and step: about ``M_own * (M_opp + prod_s C(c_s + A_s - 1,
A_s - 1))`` complex multiply-adds. Example 1 at ``N = 40`` (24 Blue, 16 Red agents, 2 states and
2 actions each): 425 joint states, at most 81 allocations each; milliseconds.

Shapes: ``C_own, C_opp`` count vectors of each team
(:func:`mftg_cli.coordinator.simplex.grid_counts` order), value tables ``(C_opp, C_own)`` with NaN
where unreachable, allocations ``(C_opp, C_own, S, A)`` (:attr:`BestResponseResult.values`,
``.allocations``: dense views of the tables over reachable states kept in ``.tables``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from math import comb
from typing import Any, Protocol

import numpy as np

from ..arrays import BoolArray, FloatArray, IntArray
from ..coordinator.simplex import grid_counts
from ..coordinator.solution import Solution
from ..errors import ResourceError, UserError
from ..game.compiled import CompiledGame, Team
from ..game.kind import DEFAULT_TOLERANCE
from ..memory import format_bytes, memory_limit
from .engine import (
    CountSpace,
    Limits,
    Solved,
    expected_iterations,
    solve,
    solved,
)
from .laws import (
    BLOCK,
    Lattice,
    allocation_matrix,
    classes,
    expectations,
    lattice,
    lattice_size,
    merge_actions,
    n_allocations,
    powers,
    support,
)
from .operators import ResponseOperator, response_work
from .strategies import Strategy, StrategyContext, make_strategy, register_strategy
from .teamspace import Agents, TeamSpace

# The count-lattice primitives under their old names (tests and other modules use them).
_Lattice = Lattice
_lattice = lattice
_powers = powers
_support = support
_merge_actions = merge_actions
_classes = classes
_n_allocations = n_allocations
_expectations = expectations
_work = response_work

SIDES = ("blue", "red")
#: Default cap on the joint count states reachable at one decision time ``t < T`` (or in the
#: closed set of an infinite horizon): the deployed strategy is evaluated at each (one
#: ``solver.one_step`` per state for coordinator strategies).
DEFAULT_MAX_STATES = 20_000
#: Cap on the points of the responding team's count lattice (its FFT is taken per state).
MAX_LATTICE = 10_000_000
#: Default cap on the estimated complex multiply-adds of the allocation search.
DEFAULT_MAX_WORK = 4e10
#: Elements per temporary block (complex) when batching joint states.
_BLOCK = BLOCK

#: ``progress(t, horizon)`` after each backward step (``t`` counts down to 0); infinite horizon:
#: ``(iteration, max_iterations)``.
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
    ``steps * C_opp * M_own * (allocations + C_own * M_opp)``, ``steps`` the horizon ``T`` or, for
    an infinite horizon, the expected iterations of the certified stop.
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
    return lattice_size(n, s)


def _steps(game: CompiledGame, t0: int = 0) -> int:
    """Backups a run does: ``T - t0``, or the expected iterations of an infinite horizon."""
    if game.horizon is None:
        return expected_iterations(game, DEFAULT_TOLERANCE)
    return max(game.horizon - t0, 0)


def _allocations(available: BoolArray, n: int) -> tuple[int, int]:
    """One sub-population of ``n`` agents with ``available: (S, A)``: allocations summed over
    its count vectors, ``C(n + K - 1, K - 1)`` for ``K`` available (state, action) pairs, and
    the most at one count vector (agents spread to maximize ``prod_s C(c_s + A_s - 1, A_s -
    1)``; when there are too many count vectors to scan, the smaller of the sum and ``prod_s
    C(n + A_s - 1, A_s - 1)``, each factor at its largest: 1 for one action per state)."""
    S = available.shape[0]
    k = int(available.sum())
    allocs = comb(n + k - 1, k - 1)
    per_state = [int(a) for a in available.sum(axis=1)]
    best = 0
    if S <= 3 and n <= 400:
        for c in grid_counts(S, n):
            p = 1
            for s, cs in enumerate(c):
                p *= comb(int(cs) + per_state[s] - 1, per_state[s] - 1)
            best = max(best, p)
    else:
        best = min(allocs, math.prod(comb(n + a - 1, a - 1) for a in per_state))
    return allocs, best


def estimate_size(game: CompiledGame, side: str, n1: Agents, n2: Agents) -> SizeEstimate:
    """Count states and allocations of the best response of ``side`` with ``n1``/``n2`` agents
    (split by the shares, or sizes per sub-population). A team of sub-populations allocates
    each on its own: its allocations are the products of theirs."""
    own = _team(game, side)
    space = CountSpace.of(game, n1, n2)
    s_own, s_opp = space.team(side), space.team(_other(side))
    c_own, c_opp = s_own.size, s_opp.size
    allocs = best = 1
    for k, n in enumerate(s_own.sizes):
        a, b = _allocations(own.population_available(k), n)
        allocs, best = allocs * a, best * b
    m_own, m_opp = s_own.lattice_size, s_opp.lattice_size
    work = float(_steps(game)) * c_opp * m_own * (allocs + c_own * m_opp)
    return SizeEstimate(c_own, c_opp, c_own * c_opp, allocs, best, work)


def memory_estimate(
    game: CompiledGame, side: str, n1: Agents, n2: Agents, t0: int = 0,
    max_states: int = DEFAULT_MAX_STATES,
) -> int:  # fmt: skip
    """Bytes a best response holds at its peak, before knowing which states are reachable: at
    most ``min(C_own C_opp, max_states)`` joint states per step (``T - t0`` steps, one for the
    infinite horizon), each with its value, allocation ``(S, A)``, kernel, and supports and law
    on both teams' count vectors; the responding team's lattice and a spectrum per state; one
    block of temporaries."""
    own = _team(game, side)
    space = CountSpace.of(game, n1, n2)
    s_own, s_opp = space.team(side), space.team(_other(side))
    c_own, c_opp = s_own.size, s_opp.size
    states = min(c_own * c_opp, max_states)
    steps = 1 if game.horizon is None else max(game.horizon - t0, 0)
    S, A = own.n_states, own.n_actions
    per_state = 8 * (2 + S * A * (1 + S) + 2 * (c_own + c_opp))
    m_own = s_own.lattice_size
    block = min(_BLOCK, 4 * states * m_own)
    return int(states * per_state * (steps + 1) + s_own.lattice_bytes
               + 16 * states * m_own + 3 * 16 * block)  # fmt: skip


# --------------------------------------------------------------------------- result
@dataclass
class BestResponseResult(Solved):
    """The exact best response of ``side`` and its value.

    ``value``: ``J_{t0}`` at the start (``J`` for an infinite horizon). ``tables``: the value
    tables and optimal allocations over the reachable joint count states, one per ``t = t0..T``
    (:class:`~mftg_cli.finite.engine.Tables`; one stationary table for the infinite horizon).
    Dense views: ``values[t]: (C_opp, C_own)`` with NaN where unreachable and
    ``allocations[t]: (C_opp, C_own, S, A)`` (-1 there), ``t = t0..T-1`` (one entry each when
    ``stationary``). ``reachable[t]``: joint count states reachable at each ``t`` (the closed
    set's size for the infinite horizon). Infinite horizon: ``iterations``, ``residual`` (the last
    sup-norm change) and ``error_bound`` (certified ``|J - J*|``); None for a finite horizon.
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

    def _orient(self, a: np.ndarray) -> np.ndarray:
        """``(C1, C2, ...)`` in Blue-Red order -> ``(C_opp, C_own, ...)``."""
        return np.swapaxes(a, 0, 1) if self.side == "blue" else a

    @property
    def values(self) -> list[FloatArray]:
        """``values[t - t0]: (C_opp, C_own)``, NaN where unreachable (built on each access)."""
        return [self._orient(self.tables.dense(self.space, t + self.tables.t0))
                for t in range(len(self.tables.sets))]  # fmt: skip

    @property
    def allocations(self) -> list[IntArray]:
        """``allocations[t - t0]: (C_opp, C_own, S, A)``, -1 where unreachable."""
        out = []
        sp = self.space
        for s, ch in zip(self.tables.sets, self.tables.choices, strict=True):
            if ch is None:
                continue
            a = np.full((sp.joint, *ch.shape[1:]), -1, dtype=np.int64)
            a[s.keys] = ch
            out.append(self._orient(a.reshape(sp.C1, sp.C2, *ch.shape[1:])))
        return out

    def _find(self, t: int, blue_counts: IntArray, red_counts: IntArray) -> tuple[int, int]:
        """``(table index, position)`` of a joint count state at ``t``, position -1 if not
        reachable (table index -1 if ``t`` is outside the tables)."""
        i = 0 if self.stationary else t - self.t0
        if not 0 <= i < len(self.tables.sets) or (self.stationary and t < 0):
            return -1, -1
        key = self.space.key(blue_counts, red_counts)
        return i, self.tables.sets[i].position(key)

    def value_at(self, t: int, blue_counts: IntArray, red_counts: IntArray) -> float:
        """``J_t`` at a joint count state (NaN if not reachable from the start)."""
        i, pos = self._find(t, blue_counts, red_counts)
        return float("nan") if pos < 0 else float(self.tables.values[i][0, pos])

    def allocation(self, t: int, blue_counts: IntArray, red_counts: IntArray) -> IntArray | None:
        """``(S, A)`` action counts of the responding team at ``t``, or None if unreachable
        (any ``t >= 0`` for a stationary best response)."""
        i, pos = self._find(t, blue_counts, red_counts)
        if pos < 0:
            return None
        ch = self.tables.choices[i]
        return None if ch is None else np.array(ch[pos])


# --------------------------------------------------------------------------- the DP
def _opponent_policy(opponent: Any, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
    if hasattr(opponent, "batch"):
        return np.asarray(opponent.batch(t, mu, nu), dtype=np.float64)
    if hasattr(opponent, "local"):
        return np.stack([np.asarray(opponent.local(t, m, n)) for m, n in zip(mu, nu, strict=True)])
    raise TypeError("opponent must have batch(t, mu, nu) or local(t, mu, nu)")


class _Policy:
    """An opponent given by ``batch(t, mu, nu)`` or ``local(t, mu, nu)``, as a strategy."""

    allocation = False

    def __init__(self, opponent: Any) -> None:
        self.opponent = opponent

    def batch(self, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        return _opponent_policy(self.opponent, t, mu, nu)


def _ignores_t(strategy: Any) -> bool:
    """The strategy is known not to depend on ``t`` (:meth:`Strategy.ignores_t`)."""
    fn = getattr(strategy, "ignores_t", None)
    return bool(fn()) if callable(fn) else False


def _deployed(solution: Solution, game: CompiledGame, side: str) -> Strategy:
    """The coordination strategy the other team deploys: Blue's maxmin or Red's minmax."""
    spec = "maxmin" if side == "red" else "minmax"
    return make_strategy(spec, _other(side), game, solution)


def best_response(
    game: CompiledGame,
    opponent: Solution | Strategy | LocalPolicyFn,
    side: str,
    n1: Agents,
    n2: Agents,
    blue0: IntArray | None = None,
    red0: IntArray | None = None,
    max_states: int = DEFAULT_MAX_STATES,
    *,
    max_work: float = DEFAULT_MAX_WORK,
    t0: int = 0,
    progress: Progress | None = None,
    max_memory: int | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    max_iterations: int | None = None,
) -> BestResponseResult:
    """Best response of team ``side`` (``"blue"`` maximizes, ``"red"`` minimizes) to ``opponent``.

    ``opponent``: the other team's identical strategy (anything with ``batch(t, mu, nu)``), or a
    :class:`Solution` (then Blue deploys ``maxmin`` against a Red response, Red ``minmax``).
    ``n1, n2``: Blue and Red agents (split by the shares, or sizes per sub-population: a team
    of several allocates each sub-population's agents, and its count space is the product of
    theirs, :mod:`mftg_cli.finite.teamspace`). ``blue0: (X,)``, ``red0: (Y,)``: counts at
    ``t0`` (default: the teams' initial mean fields rounded by largest remainder, within each
    sub-population's block). Raises :class:`ResourceError`
    when more than ``max_states`` joint count states are reachable at some decision time
    ``t < T`` (in the closed set of an infinite horizon), when the estimated work exceeds
    ``max_work`` complex multiply-adds, when the responding team's count lattice exceeds
    :data:`MAX_LATTICE` points, or when :func:`memory_estimate` exceeds ``max_memory`` bytes
    (default: 80% of the free memory). These checks come before the deployed strategy is
    evaluated at a step, so a refusal costs little. An infinite horizon iterates to the certified
    ``tolerance`` within ``max_iterations`` (default from the tolerance and the discount), else a
    :class:`UserError` with the bound reached.
    """
    t_start = time.perf_counter()
    if side not in SIDES:
        raise ValueError(f"side must be blue or red, not {side!r}")
    if isinstance(n1, int) and isinstance(n2, int) and (n1 < 1 or n2 < 1):
        raise UserError(f"best response: both teams need agents (N1={n1}, N2={n2})")
    space = CountSpace.of(game, n1, n2)
    if isinstance(opponent, Solution):
        opponent = _deployed(opponent, game, side)
    if getattr(opponent, "allocation", False):
        raise UserError(
            f"--{side} best-response: the other team plays count allocations (a best response "
            "itself); it must play an identical strategy"
        )
    if not isinstance(opponent, Strategy):
        opponent = _Policy(opponent)
    if game.horizon is None and not _ignores_t(opponent):
        # The fixed point below evaluates the opponent once per state (at t = 0): the best
        # response to a strategy that changes with t is not stationary, and computing it
        # against the t = 0 policies would report the value against another strategy.
        name = getattr(opponent, "name", type(opponent).__name__)
        raise UserError(
            f"--{side} best-response: the other team's strategy {name} may depend on t, and "
            f"{game.name} has horizon: infinite, where the exact best response is stationary "
            "(computed against one policy per state); give the other team a stationary "
            "strategy (a policy file or mapping, uniform, or the coordinator's)"
        )
    own = _team(game, side)
    sizes = space.teams[0].sizes, space.teams[1].sizes
    blue_c = _initial_counts(game.blue, space.teams[0], blue0)
    red_c = _initial_counts(game.red, space.teams[1], red0)
    est = estimate_size(game, side, *sizes)
    label = f"best response ({side}, {space.label()})"
    m_own = space.team(side).lattice_size
    if m_own > MAX_LATTICE:
        raise ResourceError(
            f"{label}: the {own.name} count lattice has {m_own:,} points, above "
            f"{MAX_LATTICE:,} (memory)"
        )
    need = memory_estimate(game, side, *sizes, t0, max_states)
    limit = memory_limit(max_memory)
    if need > limit:
        raise ResourceError(
            f"{label}: needs about {format_bytes(need)} of memory "
            f"({est.joint_states:,} joint count states), over the limit of {format_bytes(limit)} "
            "(--max-memory)"
        )
    op = ResponseOperator(game, side, opponent, label, block=_BLOCK)
    limits = Limits(max_states, max_work, limit)
    start = space.key(blue_c, red_c)
    tables, fp = solve(game, space, op, start, limits, t0=t0, tolerance=tolerance,
                       max_iterations=max_iterations, progress=progress)  # fmt: skip
    value = float(tables.values[0][0, 0 if fp is None else fp.states.position(start)])
    reachable = [s.size for s in tables.sets]
    return BestResponseResult(
        value=value,
        side=side,
        n1=space.n1,
        n2=space.n2,
        blue0=blue_c,
        red0=red_c,
        t0=t0,
        reachable=reachable,
        evaluated=op.evaluated,
        work=op.work_done * (1 if fp is None else fp.iterations),
        seconds=time.perf_counter() - t_start,
        estimate=est,
        **solved(game, space, tables, fp),
    )


def _initial_counts(team: Team, n: Agents | TeamSpace, given: IntArray | None) -> IntArray:
    """``(S,)`` counts of ``team`` at the start: ``given`` (checked: non-negative, summing to
    each sub-population's size), or its initial mean field rounded within each block."""
    ts = n if isinstance(n, TeamSpace) else TeamSpace.of(team, n)
    if given is not None:
        c = np.asarray(given, dtype=np.int64).reshape(-1)
        if not ts.contains(c):
            what = (f"summing to {ts.n}" if not ts.is_product else "summing to "
                    + ", ".join(f"{k}={v}" for k, v in zip(ts.names, ts.sizes, strict=True))
                    + " on the sub-populations' states")  # fmt: skip
            raise UserError(
                f"best response: initial {team.name} counts {c.tolist()} must be "
                f"{team.n_states} non-negative integers {what}"
            )
        return c
    if team.initial is None:
        raise UserError(f"best response: the game has no initial {team.name} mean field")
    return np.asarray(ts.round(team.initial), dtype=np.int64)


def _allocation_matrix(
    k: IntArray, cls: list[IntArray], comps: list[IntArray], team: Team
) -> IntArray:
    """``(B, S, A)`` action counts from flat allocation indices ``k: (B,)``."""
    return allocation_matrix(k, cls, comps, team.n_states, team.n_actions)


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
        n1: Agents,
        n2: Agents,
        max_states: int = DEFAULT_MAX_STATES,
        max_work: float = DEFAULT_MAX_WORK,
    ) -> None:
        self.game, self.opponent, self.side = game, opponent, side
        self.n1, self.n2 = n1, n2
        self.space = CountSpace.of(game, n1, n2)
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
            t0=0 if self.game.horizon is None else t,
        )
        self.results.append(res)
        a = res.allocation(t, blue, red)
        assert a is not None
        return a

    def ignores_t(self) -> bool:
        """An infinite horizon's best response is stationary (its opponent is, or it is
        refused)."""
        return self.game.horizon is None

    def allocate(self, t: int, blue_counts: IntArray, red_counts: IntArray) -> IntArray:
        """``(S, A)`` action counts of the responding team at a joint count state."""
        return self._lookup(t, np.asarray(blue_counts), np.asarray(red_counts))

    def allocate_batch(self, t: int, blue_counts: IntArray, red_counts: IntArray) -> IntArray:
        """``blue_counts: (B, X)``, ``red_counts: (B, Y)`` -> ``(B, S, A)`` action counts."""
        return np.stack(
            [self.allocate(t, b, r) for b, r in zip(blue_counts, red_counts, strict=True)]
        )

    def batch(self, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        # counts from the block mean fields: m^p = N_p mu^p on each sub-population's block
        blue = np.rint(np.asarray(mu) * self.space.teams[0].divisor).astype(np.int64)
        red = np.rint(np.asarray(nu) * self.space.teams[1].divisor).astype(np.int64)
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
