"""Finite-population rollouts of team strategies, simulated by counts, and their exact expectation.

A finite game has ``N1`` Blue and ``N2`` Red agents; under identical team strategies a team is
its count vector (:mod:`mftg_cli.finite.counts`): Blue counts ``k: (X,)`` with ``mu^N = k / N1``,
Red counts ``l: (Y,)`` with ``nu^N = l / N2``. The return of an episode is
``sum_{t=0..T} gamma^t r_t(mu^N_t, nu^N_t)`` (``gamma`` the game's discount, 1 for the paper's
game); :func:`evaluate` estimates its expectation ``J^{N, phi, psi}`` by Monte Carlo, or computes
it exactly.

Monte Carlo. Episodes run in blocks of :data:`BLOCK` (fixed), block ``b`` drawing from
``Generator(PCG64(SeedSequence(seed).spawn(n_blocks)[b]))``. A step samples, for each state,
a multinomial of where its agents land, so its cost does not depend on ``N``; the strategies and
kernels are evaluated once per distinct ``(k, l)`` of a batch of :data:`BATCH_BLOCKS` blocks
(and the coordinator strategies once per ``(t, k, l)`` of the whole run, see
:class:`mftg_cli.finite.strategies.StepCache`). The numbers depend only on ``(game, strategies, N1,
N2, initial counts, episodes, seed)``: the seeding block's size is fixed, each block draws from
its own generator in the same order however blocks are batched, and strategies and kernels are
evaluated row by row. ``spawn`` children are indexed, so the complete blocks of a run with more
episodes repeat those of a run with fewer.

The discounted infinite horizon (``horizon: infinite``; stationary kernels, reward and
strategies) cuts episodes at ``H = game.kind.truncation(R)`` steps (rewards at ``t = 0..H-1``),
``R`` a bound on ``|r|`` over the count pairs the game can visit (:func:`reward_bound`); the
rewards left out add at most ``gamma^H R / (1 - gamma)``, reported as the bias bound (it is at
most ``1e-9 max(1, R)``).

Exact mode is the count-space engine (:mod:`mftg_cli.finite.engine`) with the fixed-policy stage
operator (:class:`~mftg_cli.finite.operators.EvaluationOperator`). A finite horizon propagates the
law of ``(k_t, l_t)`` forward over the ``C(N1+|X|-1, |X|-1) * C(N2+|Y|-1, |Y|-1)`` joint count
vectors (the adjoint of the backward induction ``J_t = r_t + gamma E[J_{t+1}]``: the same value,
one ``t`` held at a time); an infinite horizon solves the linear system ``(I - gamma P) J = r``
on the joint count states reachable from the start (a closed set), with a certified error bound.
It refuses (:class:`ResourceError`) above ``max_states`` joint count vectors (default
:data:`DEFAULT_MAX_STATES`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from ..arrays import FloatArray, IntArray
from ..coordinator.solution import Solution
from ..errors import ResourceError, UserError
from ..game.compiled import CompiledGame, Team
from ..game.kind import DEFAULT_TOLERANCE
from ..learned.solution import LearnedSolution
from ..memory import format_bytes, memory_limit
from .counts import (
    sample_sum_multinomials,
)
from .engine import ROUNDING, CountSpace, Limits, closed_set, propagate, rewards, solve_linear
from .laws import grouped_pmf
from .operators import EvaluationOperator, strategy_moves
from .strategies import StepCache, StepFn, Strategy, make_strategy
from .teamspace import (
    MAX_AGENTS,
    Agents,
    TeamSpace,
    block_sums_problem,
    empirical,
    populations_json,
)

#: Episodes per seeded block (fixed, so results do not depend on any batching).
BLOCK = 4096
#: Seeded blocks simulated together (speed and memory only: the numbers do not depend on it).
BATCH_BLOCKS = 4
DEFAULT_EPISODES = 10_000
DEFAULT_SEED = 0
#: Largest number of joint count vectors exact mode accepts; a step then costs about
#: ``states * (C_blue + C_red)`` transition terms and up to ``states**2`` multiply-adds.
DEFAULT_MAX_STATES = 20_000
#: Most multiply-adds of one exact run over all its steps (``T`` times :func:`exact_cost`'s
#: per-step work, each step counted at least :data:`EXACT_STEP_COST`; at most 20000 states and
#: T = 2 make 8e8; an infinite horizon's linear solve ``n^3 / 3`` for ``n`` states): beyond,
#: hours of work.
MAX_EXACT_WORK = 10**12
#: The fixed cost of one exact step in multiply-adds (its Python work: strategies, kernels and
#: laws called per step, about a millisecond), so that a long horizon over few states counts.
EXACT_STEP_COST = 10**6
#: Support rows per matrix product in exact mode (bounds memory).
_EXACT_CHUNK = 2048
#: Strategy names that respond to the other team (built after it, see ``_strategies``).
RESPONDERS = ("best-response",)
#: Most simulated team steps of one Monte Carlo run, ``episodes * T`` (minutes to an hour at
#: the measured 0.3 to 1 million episode-steps per second): a larger run is refused up front.
MAX_EPISODE_STEPS = 10**9
#: The fixed work of one simulated step (distinct pairs, kernels, strategies and one sampling
#: call per block: about 1.5 to 6 ms, measured on 2 shared cores), in episode-steps (1.5 to
#: 4 us each): a run counts ``T * max(episodes, STEP_EPISODES)``, so few episodes of a long
#: horizon (or of a discount near 1, cut late) are bounded as honestly as many short ones.
STEP_EPISODES = 2048
#: Bytes per episode (the returns) and per seeded block (its SeedSequence) of a Monte Carlo run.
_EPISODE_BYTES, _BLOCK_BYTES = 8, 1024
#: z for the two-sided 95% normal confidence interval.
Z95 = 1.959963984540054
#: :func:`reward_bound` evaluates the reward at every joint count pair up to this many of them.
REWARD_PAIRS = 1_000_000

#: ``progress(done, total)``: episodes simulated (Monte Carlo) or steps propagated (exact).
Progress = Callable[[int, int], None]


@dataclass
class EvalResult:
    """What :func:`evaluate` measured. ``ci95 = (lo, hi)``; exact mode has ``stderr = 0``.

    ``n1``, ``n2``: agents (each team's total); ``populations``: for the teams written with
    sub-populations, their sizes (``{team: [{name, share, states, agents}]}``, empty
    otherwise); ``episodes`` (None in exact mode), ``seed``; ``blue``, ``red``: the
    strategies' names; ``mean``, ``stderr``, ``ci95``, ``exact``; ``mu0: (X,)``, ``nu0: (Y,)``
    are the initial empirical distributions used (``mu0_counts / n1``, ...; ``mu0_counts:
    (X,)``, ``nu0_counts: (Y,)``); ``lower_value``, ``upper_value`` are the coordinator values
    ``one_step(t=0).value`` at them (None without a solution); ``blue_states``,
    ``red_states``: the state names; ``seconds``; ``one_step_calls``; ``exact_support``: exact
    mode's largest number of joint count vectors with positive probability at a ``t``;
    ``extras``; ``horizon`` (``T``, None for an infinite horizon) and ``discount``; for an
    infinite horizon by Monte Carlo, ``truncation`` (the steps an episode is cut at),
    ``bias_bound`` (what the cut leaves out at most), ``reward_bound`` (``max|r|`` behind both)
    and ``reward_bound_exact`` (over every joint count pair, or estimated over a grid); in exact
    mode, the linear solve's ``iterations``, ``residual`` and ``error_bound`` (an infinite
    horizon whose strategies may depend on ``t`` is propagated over ``truncation`` steps
    instead: ``bias_bound`` and ``reward_bound`` as for Monte Carlo, ``error_bound`` the bias
    bound plus rounding, no ``iterations``).
    """

    def __repr__(self) -> str:
        how = "exact" if self.exact else f"± {self.stderr:.2g} ({self.episodes} episodes)"
        return f"<EvalResult {self.blue} vs {self.red}, N1={self.n1} N2={self.n2}: mean " \
               f"{self.mean:.6f} {how}>"

    n1: int
    n2: int
    episodes: int | None
    seed: int
    blue: str
    red: str
    mean: float
    stderr: float
    ci95: tuple[float, float]
    exact: bool
    lower_value: float | None
    upper_value: float | None
    mu0: FloatArray
    nu0: FloatArray
    mu0_counts: IntArray
    nu0_counts: IntArray
    blue_states: tuple[str, ...] = ()
    red_states: tuple[str, ...] = ()
    seconds: float = 0.0
    one_step_calls: int = 0
    #: exact mode: the largest number of joint count vectors with positive probability at a t
    #: (the closed set's size for an infinite horizon)
    exact_support: int = 0
    extras: dict[str, object] = field(default_factory=dict)
    #: the game's horizon ``T`` (None: infinite) and discount ``gamma``
    horizon: int | None = None
    discount: float = 1.0
    #: infinite horizon, Monte Carlo: episodes cut at ``truncation`` steps, which leaves out at
    #: most ``bias_bound`` of the return; ``reward_bound`` the ``max|r|`` behind both, exact
    #: (``reward_bound_exact``: over every joint count pair) or an estimate (over a grid)
    truncation: int | None = None
    bias_bound: float | None = None
    reward_bound: float | None = None
    reward_bound_exact: bool | None = None
    #: infinite horizon, exact: the linear solve's iterations, residual and certified bound
    iterations: int | None = None
    residual: float | None = None
    error_bound: float | None = None
    #: the sizes of the teams written with sub-populations: ``{team: [{name, share, states,
    #: agents}]}`` (empty for plain teams)
    populations: dict[str, list[dict[str, object]]] = field(default_factory=dict)

    @property
    def gap(self) -> float | None:
        """``mean - lower_value``."""
        return None if self.lower_value is None else self.mean - self.lower_value

    def to_json(self) -> dict[str, object]:
        sizes: dict[str, object] = {"populations": self.populations} if self.populations else {}
        return {
            "n1": self.n1,
            "n2": self.n2,
            **sizes,
            "episodes": self.episodes,
            "seed": self.seed,
            "blue": self.blue,
            "red": self.red,
            "mean": self.mean,
            "stderr": self.stderr,
            "ci95": [self.ci95[0], self.ci95[1]],
            "exact": self.exact,
            "lower_value": self.lower_value,
            "upper_value": self.upper_value,
            "mean_minus_lower": self.gap,
            "mu0": dict(zip(self.blue_states, map(float, self.mu0), strict=True)),
            "nu0": dict(zip(self.red_states, map(float, self.nu0), strict=True)),
            "mu0_counts": dict(zip(self.blue_states, map(int, self.mu0_counts), strict=True)),
            "nu0_counts": dict(zip(self.red_states, map(int, self.nu0_counts), strict=True)),
            "horizon": "infinite" if self.horizon is None else self.horizon,
            "discount": self.discount,
            "truncation": self.truncation,
            "bias_bound": self.bias_bound,
            "reward_bound": self.reward_bound,
            "reward_bound_exact": self.reward_bound_exact,
            "iterations": self.iterations,
            "residual": self.residual,
            "error_bound": self.error_bound,
            "seconds": self.seconds,
        }


# --------------------------------------------------------------------------- inputs
def parse_distribution(text: str, team: Team, option: str) -> FloatArray:
    """Parse ``"x1=0.3,x2=0.7"`` into a mean field ``(S,)``; unnamed states get 0.

    Raises :class:`UserError` (one line starting with ``option``) on unknown states, repeated
    states, non-numbers, negative entries or a sum other than 1 (tolerance 1e-9).
    """
    p = np.zeros(team.n_states)
    seen: set[str] = set()
    parts = [s.strip() for s in text.split(",") if s.strip()]
    if not parts:
        raise UserError(f"{option}: expected STATE=P,... (e.g. {team.states[0]}=1)")
    for part in parts:
        name, eq, val = part.partition("=")
        name = name.strip()
        if not eq:
            raise UserError(f"{option}: {part!r}: expected STATE=P (e.g. {team.states[0]}=1)")
        if name not in team.states:
            raise UserError(
                f"{option}: {name!r} is not a {team.name} state (states: {', '.join(team.states)})"
            )
        if name in seen:
            raise UserError(f"{option}: {name} given twice")
        seen.add(name)
        try:
            v = float(val)
        except ValueError:
            raise UserError(f"{option}: {name}={val.strip()!r} is not a number") from None
        if not math.isfinite(v) or v < 0:
            raise UserError(f"{option}: {name}={val.strip()} must be a number >= 0")
        p[team.index_of_state(name)] = v
    problem = block_sums_problem(team, p)
    if problem is not None:
        raise UserError(f"{option}: {problem}")
    return p


def _initial(team: Team, given: FloatArray | Mapping[str, float] | None, opt: str) -> FloatArray:
    if given is None:
        if team.initial is None:
            raise UserError(f"{opt}: the game has no {team.name}.initial; give {opt} STATE=P,...")
        return np.asarray(team.initial, dtype=np.float64)
    if isinstance(given, Mapping):
        text = ",".join(f"{k}={v}" for k, v in given.items())
        return parse_distribution(text, team, opt)
    p = np.asarray(given, dtype=np.float64)
    if p.shape != (team.n_states,) or np.any(p < 0) or block_sums_problem(team, p) is not None:
        what = "probability vector" if not team.is_product else "block mean field (each " \
            "sub-population's block sums to 1)"
        raise UserError(f"{opt}: not a {what} over {team.n_states} states: {p}")
    return p


def initial_counts(team: Team, p: FloatArray, n_agents: Agents) -> IntArray:
    """``(S,)`` counts: largest-remainder rounding of ``p: (S,)`` (``counts.round_to_counts``),
    within each sub-population's block for a team of several (``n_agents``: the team's agents,
    split by the shares, or its sizes per sub-population)."""
    return TeamSpace.of(team, n_agents).round(p)


# --------------------------------------------------------------------------- Monte Carlo
def _movers(
    game: CompiledGame,
    blue: Strategy,
    red: Strategy,
    t: int,
    K: IntArray,
    L: IntArray,
) -> tuple[IntArray, FloatArray, IntArray, FloatArray]:
    """How the agents of each team move at distinct count pairs ``K: (P, X)``, ``L: (P, Y)``.

    Returns ``(sizes_b, probs_b, sizes_r, probs_r)``: the next Blue counts are
    ``sum_m Multinomial(sizes_b[:, m], probs_b[:, m])``, ``sizes_b: (P, M)``,
    ``probs_b: (P, M, X')``; for an identical local policy ``pi`` the terms are the states
    (``M = X``, ``sizes = K``, ``probs = q = pi . F``), for an allocation strategy the
    (state, action) pairs (``M = X U``, ``sizes = k[s, a]``, ``probs = F[s, a]``)
    (:func:`~mftg_cli.finite.operators.strategy_moves`).
    """
    mu, nu = empirical(game.blue, K), empirical(game.red, L)  # block mean fields
    tk = 0 if game.horizon is None else t  # stationary kernels: read at t = 0
    F, G = game.blue_kernel(tk, mu, nu), game.red_kernel(tk, mu, nu)  # (P, X, U, X'), (P, Y, V, Y')
    # the strategies at the true step t, also in an infinite horizon: a callable may use it
    sb, pb = strategy_moves(blue, t, K, L, K, F, mu, nu)
    sr, pr = strategy_moves(red, t, K, L, L, G, mu, nu)
    return sb, pb, sr, pr


def _distinct_pairs(K: IntArray, L: IntArray) -> tuple[IntArray, IntArray]:
    """Distinct rows of ``[K | L]: (E, X + Y)`` and each episode's row: ``(P, X + Y)``, ``(E,)``.

    Rows are coded as one integer (mixed radix ``N + 1`` over all but the last count of each
    team) when that fits in int64, which is much faster than ``np.unique(axis=0)``.
    """
    n1, n2 = int(K[0].sum()), int(L[0].sum())
    radices = [n1 + 1] * (K.shape[1] - 1) + [n2 + 1] * (L.shape[1] - 1)
    if not radices:  # both teams have one state: every episode is at the one pair
        return np.concatenate([K, L], axis=1)[:1], np.zeros(K.shape[0], dtype=np.int64)
    if math.prod(radices) < 2**62:
        cols = np.concatenate([K[:, :-1], L[:, :-1]], axis=1)
        weights = np.cumprod([1, *radices[:-1]], dtype=np.int64)
        codes = cols @ weights
        _, first, inv = np.unique(codes, return_index=True, return_inverse=True)
        return np.concatenate([K, L], axis=1)[first], inv.reshape(-1)
    uniq, inv = np.unique(np.concatenate([K, L], axis=1), axis=0, return_inverse=True)
    return uniq, inv.reshape(-1)


def simulate_blocks(
    game: CompiledGame,
    blue: Strategy,
    red: Strategy,
    k0: IntArray,
    l0: IntArray,
    sizes: list[int],
    rngs: list[np.random.Generator],
    steps: int | None = None,
) -> FloatArray:
    """Several seeded blocks at once: ``(sum(sizes),)``, block ``j`` of ``sizes[j]`` episodes
    drawing from ``rngs[j]`` exactly as if simulated alone. The blocks share the
    strategy and kernel evaluation at their distinct count pairs (row by row, so a pair's values
    do not depend on which other pairs are evaluated with it): the numbers do not depend on how
    blocks are grouped. Returns ``sum_t gamma^t r_t`` over ``t = 0..T`` (finite horizon) or
    ``t = 0..steps-1`` (an infinite horizon cut at ``steps``; kernels and rewards are then
    stationary and evaluated at ``t = 0``, the strategies at the true step ``t``, so a callable
    that reads ``t`` is played as written). Agents stay in their sub-population: the
    multinomials of a sub-population's terms land in its own states, so the draws need nothing
    of their own; the mean fields are the block vectors."""
    nx = k0.shape[0]
    cuts = np.cumsum([0, *sizes])
    episodes = int(cuts[-1])
    K = np.broadcast_to(k0, (episodes, nx)).copy()  # (E, X) Blue counts
    L = np.broadcast_to(l0, (episodes, l0.shape[0])).copy()  # (E, Y) Red counts
    gamma = game.discount
    stationary = game.horizon is None
    if stationary:
        assert steps is not None and steps >= 1
        n_moves = steps - 1  # rewards at t = 0..steps-1
    else:
        n_moves = game.finite_horizon("simulate")
    total = game.reward(0, empirical(game.blue, K), empirical(game.red, L))
    for t in range(n_moves):
        uniq, inv = _distinct_pairs(K, L)  # (P, X + Y), episode -> distinct pair
        sb, pb, sr, pr = _movers(game, blue, red, t, uniq[:, :nx], uniq[:, nx:])
        K, L = np.empty_like(K), np.empty_like(L)
        for j, rng in enumerate(rngs):
            sl = slice(int(cuts[j]), int(cuts[j + 1]))
            rows = inv[sl]
            K[sl] = sample_sum_multinomials(rng, sb[rows], pb[rows])
            L[sl] = sample_sum_multinomials(rng, sr[rows], pr[rows])
        # gamma = 1: 1.0 * r is r, so undiscounted returns are unchanged bit for bit
        total = total + gamma ** (t + 1) * game.reward(0 if stationary else t + 1,
                                                       empirical(game.blue, K),
                                                       empirical(game.red, L))  # fmt: skip
    return total


def simulate(
    game: CompiledGame,
    blue: Strategy,
    red: Strategy,
    k0: IntArray,
    l0: IntArray,
    episodes: int,
    seed: int,
    progress: Progress | None = None,
    batch_blocks: int | None = None,
    steps: int | None = None,
) -> FloatArray:
    """Returns ``(episodes,)``, seeded per block of :data:`BLOCK` episodes (module docstring).

    ``batch_blocks`` (default :data:`BATCH_BLOCKS`) blocks are simulated together; it changes
    speed and memory only, never the numbers. ``steps``: an infinite horizon's truncation.
    """
    per = BATCH_BLOCKS if batch_blocks is None else batch_blocks
    if per < 1:
        raise ValueError(f"batch_blocks must be >= 1, not {per}")
    n_blocks = -(-episodes // BLOCK)
    seqs = np.random.SeedSequence(seed).spawn(n_blocks)
    out = np.empty(episodes)
    for b0 in range(0, n_blocks, per):
        group = range(b0, min(n_blocks, b0 + per))
        sizes = [min(episodes, (b + 1) * BLOCK) - b * BLOCK for b in group]
        rngs = [np.random.default_rng(seqs[b]) for b in group]
        lo, hi = b0 * BLOCK, b0 * BLOCK + sum(sizes)
        out[lo:hi] = simulate_blocks(game, blue, red, k0, l0, sizes, rngs, steps)
        if progress is not None:
            progress(hi, episodes)
    return out


# --------------------------------------------------------------------------- exact
def _sizes(game: CompiledGame, n1: Agents, n2: Agents) -> tuple[int, int]:
    """``(C_blue, C_red)``: each team's count vectors (the product of its sub-populations')."""
    return TeamSpace.of(game.blue, n1, "--n1").size, TeamSpace.of(game.red, n2, "--n2").size


def _label(game: CompiledGame, n1: Agents, n2: Agents) -> str:
    """``N1=4, N2=3`` (sizes per sub-population for a team written with them)."""
    return CountSpace.of(game, n1, n2).label()


def exact_cost(game: CompiledGame, n1: Agents, n2: Agents) -> tuple[int, int]:
    """``(states, work)``: joint count vectors ``C_blue * C_red`` and an estimate of the
    multiply-adds of one exact step at full support (``states * (C_blue + C_red) +
    states * C_blue * C_red``). ``n1``, ``n2``: agents, split by the shares, or sizes per
    sub-population: a team's count vectors are the product of its sub-populations'."""
    cb, cr = _sizes(game, n1, n2)
    states = cb * cr
    return states, states * (cb + cr) + states * cb * cr


def exact_memory(game: CompiledGame, n1: Agents, n2: Agents, steps: int | None = None) -> int:
    """Bytes exact mode holds at its peak. A finite horizon: the dense next-step law ``(C_blue,
    C_red)``, the support's indices, counts and reward temporaries, one step's laws on their
    supports and the enumerated count vectors. An infinite horizon: the sparse transition matrix
    over the closed set (at most ``states^2`` entries, 16 bytes each) and, up to
    :data:`~mftg_cli.finite.engine.DENSE_SOLVE` states, its dense LU. ``steps``: an infinite
    horizon propagated over that many steps (strategies that may depend on ``t``) holds what a
    finite horizon does."""
    X, Y = game.blue.n_states, game.red.n_states
    cb, cr = _sizes(game, n1, n2)
    states = cb * cr
    chunk = min(states, _EXACT_CHUNK)
    base = states * (40 + 32 * (X + Y)) + 24 * chunk * (cb + cr) + 8 * (cb * X + cr * Y)
    if game.horizon is not None or steps is not None:
        return base + 16 * states * (cb + cr)
    from .engine import DENSE_SOLVE

    dense = 8 * states * states if states <= DENSE_SOLVE else 0
    return base + 16 * states * states + 2 * dense


def _exact_work(game: CompiledGame, n1: Agents, n2: Agents, steps: int | None = None) -> float:
    """Multiply-adds of an exact run: per step :func:`exact_cost`'s work plus
    :data:`EXACT_STEP_COST`, over ``T`` steps; an infinite horizon: the closed set's steps of
    the search plus the linear solve (``n^3 / 3`` dense, about ``60 nnz`` per GMRES restart
    beyond); ``steps``: an infinite horizon propagated over that many steps instead."""
    states, work = exact_cost(game, n1, n2)
    length = game.horizon if steps is None else steps
    if length is not None:
        return float(work + EXACT_STEP_COST) * length
    from .engine import DENSE_SOLVE

    solve = states**3 / 3 if states <= DENSE_SOLVE else 20 * 60 * float(states) ** 2
    return float(work + EXACT_STEP_COST) + solve


def check_exact_size(
    game: CompiledGame, n1: Agents, n2: Agents, max_states: int, max_memory: int | None = None,
    *, steps: int | None = None, why: str = "",
) -> int:  # fmt: skip
    """Raise :class:`ResourceError` when exact mode would exceed ``max_states`` joint count
    vectors, :data:`MAX_EXACT_WORK` operations or its memory estimate the limit (``max_memory``
    bytes; default 80% of the free memory); else return the number of joint count vectors.
    ``steps``: an infinite horizon propagated over that many steps (``why``: because a strategy
    may depend on ``t``) instead of solved as a linear system."""
    states, work = exact_cost(game, n1, n2)
    cb, cr = _sizes(game, n1, n2)
    sizes = _label(game, n1, n2)
    if states > max_states:
        raise ResourceError(
            f"--exact: {sizes} give {states:,} joint count vectors ({cb:,} Blue x "
            f"{cr:,} Red; about {float(work):.2g} operations per step), above --max-states "
            f"{max_states:,}; use Monte Carlo (drop --exact) or raise --max-states"
        )
    total = _exact_work(game, n1, n2, steps)
    if total > MAX_EXACT_WORK:  # long horizons: each step costs `work`
        if steps is not None:
            over = (f"{steps:,} steps (gamma = {game.discount:g}: the steps whose rewards "
                    f"matter to --tolerance; {why}, so no stationary linear system)")  # fmt: skip
        else:
            over = "the linear system" if game.horizon is None else f"{game.horizon:,} steps"
        raise ResourceError(
            f"--exact: {sizes} over {over} need about {total:.2g} operations, above "
            f"the limit of {float(MAX_EXACT_WORK):.0e}; use Monte Carlo (drop --exact)"
        )
    need = exact_memory(game, n1, n2, steps)
    limit = memory_limit(max_memory)
    if need > limit:
        raise ResourceError(
            f"--exact: {sizes} ({states:,} joint count vectors) need about "
            f"{format_bytes(need)} of memory, over the limit of {format_bytes(limit)} "
            "(--max-memory); use Monte Carlo (drop --exact) or raise --max-memory"
        )
    return states


def monte_carlo_memory(game: CompiledGame, episodes: int) -> int:
    """Bytes a Monte Carlo run holds at its peak: the returns ``(episodes,)``, one SeedSequence
    per block, and one batch of :data:`BATCH_BLOCKS` blocks (counts, draws, temporaries)."""
    X, Y = game.blue.n_states, game.red.n_states
    n_blocks = -(-episodes // BLOCK)
    batch = min(episodes, BATCH_BLOCKS * BLOCK)
    return _EPISODE_BYTES * episodes + _BLOCK_BYTES * n_blocks + batch * 8 * (8 * (X + Y) + 16)


def check_episodes(
    game: CompiledGame, episodes: int, max_memory: int | None = None, steps: int | None = None
) -> None:
    """Refuse (:class:`ResourceError`, exit 2) a Monte Carlo run whose work ``T *
    max(episodes, STEP_EPISODES)`` (``steps`` for ``T`` in an infinite horizon cut at ``steps``;
    :data:`STEP_EPISODES` the fixed work of a step) exceeds :data:`MAX_EPISODE_STEPS` or whose
    memory exceeds the limit (``max_memory`` bytes; default 80% of the free memory). Checked
    from the sizes alone, before anything is built."""
    length = steps if game.horizon is None else game.horizon
    assert length is not None, "an infinite horizon needs the truncation"
    total = max(episodes, STEP_EPISODES) * length
    if total > MAX_EPISODE_STEPS:
        above = f"above the limit of {float(MAX_EPISODE_STEPS):.0e} (over an hour of work)"
        if STEP_EPISODES * length > MAX_EPISODE_STEPS:  # even the fewest episodes are too long
            cut = ("episodes of an infinite horizon are cut at" if game.horizon is None
                   else "an episode has")  # fmt: skip
            why = (f" (gamma = {game.discount:g}: where the rewards left out are at most 1e-9 "
                   "max(1, max|r|))" if game.horizon is None else "")  # fmt: skip
            other = ", or a smaller discount" if game.horizon is None else ""
            raise ResourceError(
                f"Monte Carlo: {cut} {length:,} steps{why}, and each step counts at least "
                f"{STEP_EPISODES:,} episode-steps: {float(total):.3g}, {above} whatever the "
                f"episodes; at most {MAX_EPISODE_STEPS // STEP_EPISODES:,} steps an episode "
                f"can be simulated (use --exact for small N{other})"
            )
        raise ResourceError(
            f"--episodes: {episodes:,} episodes of {length:,} steps are {float(total):.3g} "
            f"episode-steps, {above}; use at most {MAX_EPISODE_STEPS // length:,} episodes"
        )
    need, limit = monte_carlo_memory(game, episodes), memory_limit(max_memory)
    if need > limit:
        raise ResourceError(
            f"--episodes: {episodes:,} episodes need about {format_bytes(need)} of memory, over "
            f"the limit of {format_bytes(limit)} (--max-memory); use fewer episodes"
        )


def reward_bound(game: CompiledGame, n1: Agents, n2: Agents, k0: IntArray, l0: IntArray,
                 max_pairs: int = REWARD_PAIRS) -> tuple[float, bool]:  # fmt: skip
    """``(R, exact)``: ``max |r(m / N1, n / N2)|`` over every joint count pair ``(m, n)``, which
    are all the pairs the finite game can visit (``exact``, an honest bound), when there are at
    most ``max_pairs`` (default :data:`REWARD_PAIRS`) of them; beyond, the largest ``|r|``
    over the start and the pairs of the coarser count grids ``(R1, R2)`` with at most that
    many pairs (an estimate: exact for rewards whose extremes are on those grids, e.g. linear
    ones). Stationary games: ``t = 0``. A team of sub-populations: its count vectors are the
    product of theirs, mean fields block vectors, and a coarser grid has three quarters of the
    agents in each sub-population."""
    sb, sr = TeamSpace.of(game.blue, n1), TeamSpace.of(game.red, n2)
    exact = sb.size * sr.size <= max_pairs
    while sb.size * sr.size > max_pairs:
        if sb.n >= sr.n and max(sb.sizes) > 1:
            sb = sb.coarser()
        elif max(sr.sizes) > 1:
            sr = sr.coarser()
        else:
            break
    mu, nu = sb.mean_field(sb.counts), sr.mean_field(sr.counts)
    best = float(np.max(np.abs(game.reward(0, empirical(game.blue, k0[None]),
                                           empirical(game.red, l0[None])))))  # fmt: skip
    step = max(1, REWARD_PAIRS // 16 // max(1, nu.shape[0]))
    for lo in range(0, mu.shape[0], step):
        m = mu[lo : lo + step]
        pairs_mu = np.repeat(m, nu.shape[0], axis=0)
        pairs_nu = np.tile(nu, (m.shape[0], 1))
        best = max(best, float(np.max(np.abs(game.reward(0, pairs_mu, pairs_nu)))))
    return best, exact


_grouped_pmf = grouped_pmf


@dataclass
class ExactValue:
    """What exact mode computed: ``value`` ``J^{N, blue, red}`` from the start; ``support`` the
    most joint count states with positive probability at one ``t`` (the closed set's size for an
    infinite horizon); for an infinite horizon ``iterations``, ``residual`` and ``error_bound``
    of the linear solve (:class:`~mftg_cli.finite.engine.LinearSolution`)."""

    value: float
    support: int
    iterations: int | None = None
    residual: float | None = None
    error_bound: float | None = None
    #: an infinite horizon with a strategy that may depend on ``t``: the law propagated over
    #: rewards at ``t = 0..truncation-1``, ``tail`` what the rest adds at most, ``reward_bound``
    #: the exact ``max|r|`` behind it (``error_bound`` is ``tail`` plus rounding)
    truncation: int | None = None
    tail: float | None = None
    reward_bound: float | None = None


def exact_evaluation(
    game: CompiledGame,
    blue: Strategy,
    red: Strategy,
    k0: IntArray,
    l0: IntArray,
    progress: Progress | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    max_states: int = DEFAULT_MAX_STATES,
    max_memory: int | None = None,
) -> ExactValue:
    """The exact expected (discounted) return from counts ``k0, l0`` (module docstring).

    A finite horizon propagates the law of ``(k_t, l_t)`` on its support: index arrays ``ib,
    ir`` into ``enumerate_counts(N1, X)`` and ``enumerate_counts(N2, Y)`` with probabilities
    ``p``. Given ``(k_t, l_t)`` the teams move independently, so the next joint law is
    ``sum_i p_i PB_i (x) PR_i``, i.e. ``PB^T diag(p) PR``: ``(C_blue, C_red)``. An infinite
    horizon solves ``(I - gamma P) J = r`` on the closed set of joint states reachable from the
    start (strategies evaluated once per state, at ``t = 0``) when both strategies are known
    not to depend on ``t`` (:meth:`~mftg_cli.finite.strategies.Strategy.ignores_t`). Otherwise
    (a Python callable, which may read ``t``) a fixed point would evaluate another strategy, so
    the law is propagated forward as for a finite horizon, the strategies called at every true
    ``t``, over the rewards at ``t = 0..H-1``: ``H`` is the smallest with ``gamma^H R / (1 -
    gamma) <= tolerance / 2`` (``R = max|r|`` over every joint count pair, exact), which bounds
    the rewards left out; ``error_bound`` adds the linear solve's rounding allowance. The work
    of the ``H`` steps is checked first (:func:`check_exact_size`).
    """
    space = CountSpace((TeamSpace.of_counts(game.blue, k0), TeamSpace.of_counts(game.red, l0)))
    op = EvaluationOperator(game, blue, red, chunk=_EXACT_CHUNK)
    start = space.key(k0, l0)
    if game.horizon is None and not (blue.ignores_t() and red.ignores_t()):
        return _exact_in_time(game, space, op, start, k0, l0, progress, tolerance, max_states,
                              max_memory, blue, red)  # fmt: skip
    if game.horizon is None:
        limits = Limits(max_states, float("inf"), memory_limit(max_memory))
        states, exp = closed_set(space, op, start, limits)
        P = op.matrix(op.prepare(0, exp, states))
        sol = solve_linear(P, rewards(game, space, 0, states), game.discount, tolerance,
                           "--exact")  # fmt: skip
        if progress is not None:
            progress(1, 1)
        return ExactValue(float(sol.J[states.position(start)]), states.size, sol.iterations,
                          sol.residual, sol.error_bound)  # fmt: skip
    value, support = propagate(game, space, op, start, chunk=_EXACT_CHUNK, progress=progress)
    return ExactValue(value, support)


def _exact_in_time(
    game: CompiledGame, space: CountSpace, op: EvaluationOperator, start: int, k0: IntArray,
    l0: IntArray, progress: Progress | None, tolerance: float, max_states: int,
    max_memory: int | None, blue: Strategy, red: Strategy,
) -> ExactValue:  # fmt: skip
    """:func:`exact_evaluation` of an infinite horizon whose strategies may depend on ``t``: the
    law propagated over ``H`` steps (its docstring)."""
    sizes = space.teams[0].sizes, space.teams[1].sizes
    # every joint count pair: exact mode holds at most max_states of them (checked by callers)
    R, exact = reward_bound(game, *sizes, k0, l0, max_pairs=max(REWARD_PAIRS, space.joint))
    assert exact
    kind = game.kind
    H = kind.truncation(R, rel=0.5 * tolerance / max(1.0, R))
    who = [s.name for s in (blue, red) if not s.ignores_t()]
    check_exact_size(game, *sizes, max_states, max_memory, steps=H,
                     why=f"{' and '.join(who)} may depend on t")  # fmt: skip
    value, support = propagate(game, space, op, start, chunk=_EXACT_CHUNK, progress=progress,
                               steps=H - 1)  # rewards at t = 0..H-1  # fmt: skip
    tail = kind.tail_bound(R, H)
    g = game.discount
    bound = tail + ROUNDING * max(1.0, R / (1.0 - g))  # solve_linear's allowance at max|J|
    return ExactValue(value, support, error_bound=bound, truncation=H, tail=tail,
                      reward_bound=R)  # fmt: skip


def exact_expectation(
    game: CompiledGame,
    blue: Strategy,
    red: Strategy,
    k0: IntArray,
    l0: IntArray,
    progress: Progress | None = None,
) -> tuple[float, int]:
    """``(J, support)``: the exact expected return from counts ``k0, l0`` and the largest number
    of joint count vectors with positive probability at any ``t`` (:func:`exact_evaluation`)."""
    ev = exact_evaluation(game, blue, red, k0, l0, progress)
    return ev.value, ev.support


# --------------------------------------------------------------------------- evaluate
def _std(x: FloatArray) -> float:
    """Sample standard deviation (ddof 1) of ``x: (E,)``, without overflow: returns up to
    ``(T + 1) * REWARD_BOUND`` would overflow when squared, so large ones are scaled first
    (ordinary returns take the plain formula, bit for bit as before)."""
    scale = float(np.max(np.abs(x))) if x.size else 0.0
    if scale < 1e150:
        return float(x.std(ddof=1))
    return float((x / scale).std(ddof=1)) * scale


def _check_finite(values: Mapping[str, float | None]) -> None:
    """No result is ever inf or nan: bounded rewards make every one finite, so a non-finite
    value is refused rather than printed."""
    bad = [k for k, v in values.items() if v is not None and not math.isfinite(v)]
    if bad:
        raise UserError(
            f"evaluate: the {', '.join(bad)} is not finite (rewards too large for float64?)"
        )


def _strategies(
    game: CompiledGame,
    solution: Solution | LearnedSolution | None,
    blue: str | Strategy,
    red: str | Strategy,
    cache: StepCache | None,
    n1: Agents,
    n2: Agents,
) -> tuple[Strategy, Strategy]:
    """Build both teams' strategies; a team's opponent is built first when the team responds
    to it (``best-response``), so the factory can be handed the opponent."""

    def build(spec: str | Strategy, side: str, opponent: Strategy | None) -> Strategy:
        if isinstance(spec, Strategy):
            return spec
        return make_strategy(
            spec, side, game, solution, cache=cache, n1=n1, n2=n2, opponent=opponent
        )

    if isinstance(blue, str) and blue.partition(":")[0] in RESPONDERS:
        rs = build(red, "red", None)
        return build(blue, "blue", rs), rs
    bs = build(blue, "blue", None)
    return bs, build(red, "red", bs)


def evaluate(
    game: CompiledGame,
    solution: Solution | LearnedSolution | None,
    n1: Agents,
    n2: Agents,
    blue: str | Strategy = "maxmin",
    red: str | Strategy = "minmax",
    episodes: int = DEFAULT_EPISODES,
    seed: int = DEFAULT_SEED,
    exact: bool = False,
    mu0: FloatArray | Mapping[str, float] | None = None,
    nu0: FloatArray | Mapping[str, float] | None = None,
    max_states: int = DEFAULT_MAX_STATES,
    progress: Progress | None = None,
    step_fn: StepFn | None = None,
    max_memory: int | None = None,
) -> EvalResult:
    """Expected return ``J^{N, blue, red}`` of the finite game with ``n1`` Blue, ``n2`` Red agents.

    ``n1``, ``n2``: a team's agents, split into its sub-populations by the largest remainder of
    ``share * N`` (ties to the first written), or its sizes per sub-population (a sequence in
    the order written or ``{name: agents}``); each sub-population needs an agent.
    ``blue``/``red`` are strategy specs (see :mod:`mftg_cli.finite.strategies`) or Strategy objects.
    Initial counts: largest-remainder rounding of ``mu0``/``nu0`` (default: the game's initial
    mean fields) to ``n1``/``n2`` agents, ties to the state listed first (within each
    sub-population's block for a team of several). ``step_fn`` replaces
    ``solver.one_step`` (tests). Raises :class:`UserError` for bad inputs and
    :class:`ResourceError` when ``exact`` would exceed ``max_states`` joint count vectors or
    its memory estimate ``max_memory`` bytes (default: 80% of the free memory).

    ``solution``: a grid solution (``lower_value``/``upper_value`` its coordinator values at the
    initial pair), a :class:`~mftg_cli.learned.solution.LearnedSolution` (``maxmin``/``minmax``
    are its networks; no value tables, so no :class:`StepCache` and ``lower_value`` /
    ``upper_value`` None) or None.
    """
    start = time.perf_counter()
    if isinstance(n1, int) and isinstance(n2, int) and (n1 < 1 or n2 < 1):
        raise UserError(f"--n1/--n2: both teams need at least one agent (got N1={n1}, N2={n2})")
    sb, sr = TeamSpace.of(game.blue, n1, "--n1"), TeamSpace.of(game.red, n2, "--n2")
    n1, n2 = sb.n, sr.n
    if n1 > MAX_AGENTS or n2 > MAX_AGENTS:
        raise UserError(f"--n1/--n2: at most {MAX_AGENTS:,} agents per team (got N1={n1}, N2={n2})")
    a1, a2 = (sb.sizes if sb.is_product else n1), (sr.sizes if sr.is_product else n2)
    if not exact and episodes < 2:
        raise UserError(f"--episodes: must be at least 2 (got {episodes})")
    if seed < 0:
        raise UserError(f"--seed: must be a non-negative integer, not {seed}")
    if exact:
        check_exact_size(game, a1, a2, max_states, max_memory)
    k0 = sb.round(_initial(game.blue, mu0, "--mu0"))
    l0 = sr.round(_initial(game.red, nu0, "--nu0"))
    kind = game.kind
    steps = bias = bound = None
    bound_exact: bool | None = None
    if not exact:  # Monte Carlo is the fallback of exact values under --max-memory: the free memory
        if kind.infinite:
            bound, bound_exact = reward_bound(game, a1, a2, k0, l0)
            steps = kind.truncation(bound)
            bias = kind.tail_bound(bound, steps)
        check_episodes(game, episodes, steps=steps)
    grid = None if isinstance(solution, LearnedSolution) else solution  # learned: no tables
    cache = StepCache(game, grid, step_fn) if grid is not None else None
    bs, rs = _strategies(game, solution, blue, red, cache, a1, a2)
    mu_e, nu_e = sb.mean_field(k0), sr.mean_field(l0)
    lower = upper = None
    if cache is not None:
        lower = float(cache.get(0, "lower", mu_e, nu_e).value)
        upper = float(cache.get(0, "upper", mu_e, nu_e).value)
    support = 0
    ev: ExactValue | None = None
    if exact:
        ev = exact_evaluation(game, bs, rs, k0, l0, progress, max_states=max_states,
                              max_memory=max_memory)  # fmt: skip
        mean, support = ev.value, ev.support
        stderr, n_ep = 0.0, None
        if ev.truncation is not None:  # propagated over H steps: a strategy may depend on t
            steps, bias, bound, bound_exact = ev.truncation, ev.tail, ev.reward_bound, True
    else:
        returns = simulate(game, bs, rs, k0, l0, episodes, seed, progress, steps=steps)
        mean = float(returns.mean())
        stderr = _std(returns) / math.sqrt(episodes)
        n_ep = episodes
    _check_finite({"mean": mean, "stderr": stderr, "lower value": lower, "upper value": upper})
    return EvalResult(
        n1=n1,
        n2=n2,
        episodes=n_ep,
        seed=seed,
        blue=bs.name,
        red=rs.name,
        mean=mean,
        stderr=stderr,
        ci95=(mean - Z95 * stderr, mean + Z95 * stderr),
        exact=exact,
        lower_value=lower,
        upper_value=upper,
        mu0=mu_e,
        nu0=nu_e,
        mu0_counts=k0,
        nu0_counts=l0,
        blue_states=game.blue.states,
        red_states=game.red.states,
        seconds=time.perf_counter() - start,
        one_step_calls=0 if cache is None else cache.calls,
        exact_support=support,
        horizon=game.horizon,
        discount=game.discount,
        truncation=steps,
        bias_bound=bias,
        reward_bound=bound,
        reward_bound_exact=bound_exact,
        iterations=None if ev is None else ev.iterations,
        residual=None if ev is None else ev.residual,
        error_bound=None if ev is None else ev.error_bound,
        populations=populations_json([(game.blue, sb), (game.red, sr)]),
    )
