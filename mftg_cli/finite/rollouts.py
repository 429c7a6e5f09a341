"""Finite-population rollouts of team strategies, simulated by counts, and their exact expectation.

A finite game has ``N1`` Blue and ``N2`` Red agents; under identical team strategies a team is
its count vector (:mod:`mftg_cli.finite.counts`): Blue counts ``k: (X,)`` with ``mu^N = k / N1``,
Red counts ``l: (Y,)`` with ``nu^N = l / N2``. The return of an episode is
``sum_{t=0..T} r_t(mu^N_t, nu^N_t)``; :func:`evaluate` estimates its expectation
``J^{N, phi, psi}`` by Monte Carlo, or computes it exactly.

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

Exact mode propagates the law of ``(k_t, l_t)`` over the ``C(N1+|X|-1, |X|-1) *
C(N2+|Y|-1, |Y|-1)`` joint count vectors; it refuses (:class:`ResourceError`) above
``max_states`` joint count vectors (default :data:`DEFAULT_MAX_STATES`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..coordinator.solution import Solution
from ..errors import ResourceError, UserError
from ..game.compiled import CompiledGame, Team
from ..memory import format_bytes, memory_limit
from .counts import (
    count_index,
    enumerate_counts,
    n_count_states,
    next_state_probs,
    round_to_counts,
    sample_sum_multinomials,
    sum_multinomials_pmf,
)
from .strategies import StepCache, StepFn, Strategy, make_strategy

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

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
#: per-step work; at most 20000 states and T = 2 make 8e8): beyond, hours of work.
MAX_EXACT_WORK = 10**12
#: Support rows per matrix product in exact mode (bounds memory).
_EXACT_CHUNK = 2048
#: Most agents per team: counts stay exact integers and ``k / N`` keeps full float precision.
MAX_AGENTS = 10**12
#: Strategy names that respond to the other team (built after it, see ``_strategies``).
RESPONDERS = ("best-response",)
#: Most simulated team steps of one Monte Carlo run, ``episodes * T`` (minutes to an hour at
#: the measured 0.3 to 1 million episode-steps per second): a larger run is refused up front.
MAX_EPISODE_STEPS = 10**9
#: Bytes per episode (the returns) and per seeded block (its SeedSequence) of a Monte Carlo run.
_EPISODE_BYTES, _BLOCK_BYTES = 8, 1024
#: z for the two-sided 95% normal confidence interval.
Z95 = 1.959963984540054

#: ``progress(done, total)``: episodes simulated (Monte Carlo) or steps propagated (exact).
Progress = Callable[[int, int], None]


@dataclass
class EvalResult:
    """What :func:`evaluate` measured. ``ci95 = (lo, hi)``; exact mode has ``stderr = 0``.

    ``n1``, ``n2``: agents; ``episodes`` (None in exact mode), ``seed``; ``blue``, ``red``: the
    strategies' names; ``mean``, ``stderr``, ``ci95``, ``exact``; ``mu0: (X,)``, ``nu0: (Y,)``
    are the initial empirical distributions used (``mu0_counts / n1``, ...; ``mu0_counts:
    (X,)``, ``nu0_counts: (Y,)``); ``lower_value``, ``upper_value`` are the coordinator values
    ``one_step(t=0).value`` at them (None without a solution); ``blue_states``,
    ``red_states``: the state names; ``seconds``; ``one_step_calls``; ``exact_support``: exact
    mode's largest number of joint count vectors with positive probability at a ``t``;
    ``extras``.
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
    exact_support: int = 0
    extras: dict[str, object] = field(default_factory=dict)

    @property
    def gap(self) -> float | None:
        """``mean - lower_value``."""
        return None if self.lower_value is None else self.mean - self.lower_value

    def to_json(self) -> dict[str, object]:
        return {
            "n1": self.n1,
            "n2": self.n2,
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
            "seconds": self.seconds,
        }


# --------------------------------------------------------------------------- inputs
def split_population(rho: float, n: int) -> tuple[int, int]:
    """``N1 = round(rho N)`` (halves up), ``N2 = N - N1``; both must be >= 1."""
    if n <= 0:
        raise UserError(f"--n: must be a positive number of agents, not {n}")
    if n > 2 * MAX_AGENTS:
        raise UserError(f"--n: {n} agents is too many (at most {MAX_AGENTS:,} per team)")
    n1 = math.floor(rho * n + 0.5 + 1e-9)
    n2 = n - n1
    if n1 < 1 or n2 < 1:
        raise UserError(
            f"--n {n}: gives N1={n1}, N2={n2} at rho={rho:g}; both teams need at least one agent "
            "(use a larger --n, or --n1 and --n2)"
        )
    return n1, n2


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
    if abs(p.sum() - 1.0) > 1e-9:
        raise UserError(f"{option}: probabilities sum to {p.sum():.12g}, not 1")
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
    if p.shape != (team.n_states,) or np.any(p < 0) or abs(p.sum() - 1) > 1e-9:
        raise UserError(f"{opt}: not a probability vector over {team.n_states} states: {p}")
    return p


def initial_counts(team: Team, p: FloatArray, n_agents: int) -> IntArray:
    """``(S,)`` counts: largest-remainder rounding of ``p: (S,)`` (``counts.round_to_counts``)."""
    return round_to_counts(p, n_agents)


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
    (state, action) pairs (``M = X U``, ``sizes = k[s, a]``, ``probs = F[s, a]``).
    """
    n1, n2 = int(K[0].sum()), int(L[0].sum())
    mu, nu = K / n1, L / n2

    def one(strategy: Strategy, own: IntArray, P: FloatArray) -> tuple[IntArray, FloatArray]:
        nb, ns, na, nz = P.shape
        if strategy.allocation:
            alloc = np.asarray(strategy.allocate_batch(t, K, L), dtype=np.int64)  # (P, S, A)
            return alloc.reshape(nb, ns * na), P.reshape(nb, ns * na, nz)
        pi = strategy.batch(t, mu, nu)  # (P, S, A)
        return own, next_state_probs(pi, P)

    sb, pb = one(blue, K, game.blue_kernel(t, mu, nu))  # F: (P, X, U, X')
    sr, pr = one(red, L, game.red_kernel(t, mu, nu))  # G: (P, Y, V, Y')
    return sb, pb, sr, pr


def _distinct_pairs(K: IntArray, L: IntArray) -> tuple[IntArray, IntArray]:
    """Distinct rows of ``[K | L]: (E, X + Y)`` and each episode's row: ``(P, X + Y)``, ``(E,)``.

    Rows are coded as one integer (mixed radix ``N + 1`` over all but the last count of each
    team) when that fits in int64, which is much faster than ``np.unique(axis=0)``.
    """
    n1, n2 = int(K[0].sum()), int(L[0].sum())
    radices = [n1 + 1] * (K.shape[1] - 1) + [n2 + 1] * (L.shape[1] - 1)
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
) -> FloatArray:
    """Several seeded blocks at once: ``(sum(sizes),)``, block ``j`` of ``sizes[j]`` episodes
    drawing from ``rngs[j]`` exactly as if simulated alone. The blocks share the
    strategy and kernel evaluation at their distinct count pairs (row by row, so a pair's values
    do not depend on which other pairs are evaluated with it): the numbers do not depend on how
    blocks are grouped."""
    n1, n2 = int(k0.sum()), int(l0.sum())
    nx = k0.shape[0]
    cuts = np.cumsum([0, *sizes])
    episodes = int(cuts[-1])
    K = np.broadcast_to(k0, (episodes, nx)).copy()  # (E, X) Blue counts
    L = np.broadcast_to(l0, (episodes, l0.shape[0])).copy()  # (E, Y) Red counts
    total = game.reward(0, K / n1, L / n2)
    for t in range(game.horizon):
        uniq, inv = _distinct_pairs(K, L)  # (P, X + Y), episode -> distinct pair
        sb, pb, sr, pr = _movers(game, blue, red, t, uniq[:, :nx], uniq[:, nx:])
        K, L = np.empty_like(K), np.empty_like(L)
        for j, rng in enumerate(rngs):
            sl = slice(int(cuts[j]), int(cuts[j + 1]))
            rows = inv[sl]
            K[sl] = sample_sum_multinomials(rng, sb[rows], pb[rows])
            L[sl] = sample_sum_multinomials(rng, sr[rows], pr[rows])
        total = total + game.reward(t + 1, K / n1, L / n2)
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
) -> FloatArray:
    """Returns ``(episodes,)``, seeded per block of :data:`BLOCK` episodes (module docstring).

    ``batch_blocks`` (default :data:`BATCH_BLOCKS`) blocks are simulated together; it changes
    speed and memory only, never the numbers.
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
        out[lo:hi] = simulate_blocks(game, blue, red, k0, l0, sizes, rngs)
        if progress is not None:
            progress(hi, episodes)
    return out


# --------------------------------------------------------------------------- exact
def exact_cost(game: CompiledGame, n1: int, n2: int) -> tuple[int, int]:
    """``(states, work)``: joint count vectors ``C_blue * C_red`` and an estimate of the
    multiply-adds of one exact step at full support (``states * (C_blue + C_red) +
    states * C_blue * C_red``)."""
    cb = n_count_states(n1, game.blue.n_states)
    cr = n_count_states(n2, game.red.n_states)
    states = cb * cr
    return states, states * (cb + cr) + states * cb * cr


def exact_memory(game: CompiledGame, n1: int, n2: int) -> int:
    """Bytes exact mode holds at its peak: the dense next-step law ``(C_blue, C_red)``, the
    support's indices, counts and reward temporaries, one chunk of transition laws and the
    enumerated count vectors."""
    X, Y = game.blue.n_states, game.red.n_states
    cb, cr = n_count_states(n1, X), n_count_states(n2, Y)
    states = cb * cr
    chunk = min(states, _EXACT_CHUNK)
    return states * (40 + 32 * (X + Y)) + 24 * chunk * (cb + cr) + 8 * (cb * X + cr * Y)


def check_exact_size(
    game: CompiledGame, n1: int, n2: int, max_states: int, max_memory: int | None = None
) -> int:
    """Raise :class:`ResourceError` when exact mode would exceed ``max_states`` joint count
    vectors or its memory estimate the limit (``max_memory`` bytes; default 80% of the free
    memory); else return the number of joint count vectors."""
    states, work = exact_cost(game, n1, n2)
    cb = n_count_states(n1, game.blue.n_states)
    cr = n_count_states(n2, game.red.n_states)
    if states > max_states:
        raise ResourceError(
            f"--exact: N1={n1}, N2={n2} give {states:,} joint count vectors ({cb:,} Blue x "
            f"{cr:,} Red; about {float(work):.2g} operations per step), above --max-states "
            f"{max_states:,}; use Monte Carlo (drop --exact) or raise --max-states"
        )
    if work * game.horizon > MAX_EXACT_WORK:  # long horizons: each step costs `work`
        raise ResourceError(
            f"--exact: N1={n1}, N2={n2} over {game.horizon:,} steps need about "
            f"{float(work * game.horizon):.2g} operations, above the limit of "
            f"{float(MAX_EXACT_WORK):.0e}; use Monte Carlo (drop --exact)"
        )
    need = exact_memory(game, n1, n2)
    limit = memory_limit(max_memory)
    if need > limit:
        raise ResourceError(
            f"--exact: N1={n1}, N2={n2} ({states:,} joint count vectors) need about "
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


def check_episodes(game: CompiledGame, episodes: int, max_memory: int | None = None) -> None:
    """Refuse (:class:`ResourceError`, exit 2) a Monte Carlo run whose work ``episodes * T``
    exceeds :data:`MAX_EPISODE_STEPS` or whose memory exceeds the limit (``max_memory`` bytes;
    default 80% of the free memory). Checked from the sizes alone, before anything is built."""
    steps = episodes * game.horizon
    if steps > MAX_EPISODE_STEPS:
        raise ResourceError(
            f"--episodes: {episodes:,} episodes of {game.horizon} steps are {float(steps):.3g} "
            f"episode-steps, above the limit of {float(MAX_EPISODE_STEPS):.0e} (over an hour "
            "of work); use fewer episodes"
        )
    need, limit = monte_carlo_memory(game, episodes), memory_limit(max_memory)
    if need > limit:
        raise ResourceError(
            f"--episodes: {episodes:,} episodes need about {format_bytes(need)} of memory, over "
            f"the limit of {format_bytes(limit)} (--max-memory); use fewer episodes"
        )


def _grouped_pmf(sizes: IntArray, probs: FloatArray) -> FloatArray:
    """``sizes: (P, M)``, ``probs: (P, M, S')`` -> ``(P, C(N, S'))``: the law of
    ``sum_m Multinomial(sizes[:, m], probs[:, m])``, one convolution per distinct size row."""
    n = int(sizes[0].sum())
    out = np.empty((sizes.shape[0], n_count_states(n, probs.shape[-1])))
    uniq, inv = np.unique(sizes, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    for u in range(uniq.shape[0]):
        rows = np.flatnonzero(inv == u)
        out[rows] = sum_multinomials_pmf(uniq[u], probs[rows])
    return out


def exact_expectation(
    game: CompiledGame,
    blue: Strategy,
    red: Strategy,
    k0: IntArray,
    l0: IntArray,
    progress: Progress | None = None,
) -> tuple[float, int]:
    """``(J, support)``: the exact expected return from counts ``k0, l0`` and the largest number
    of joint count vectors with positive probability at any ``t``.

    The law of ``(k_t, l_t)`` is kept on its support: index arrays ``ib, ir`` into
    ``enumerate_counts(N1, X)`` and ``enumerate_counts(N2, Y)`` with probabilities ``p``. Given
    ``(k_t, l_t)`` the teams move independently, so the next joint law is
    ``sum_i p_i PB_i (x) PR_i``, i.e. ``PB^T diag(p) PR``: ``(C_blue, C_red)``.
    """
    n1, n2 = int(k0.sum()), int(l0.sum())
    cb_all = enumerate_counts(n1, game.blue.n_states)  # (C_blue, X)
    cr_all = enumerate_counts(n2, game.red.n_states)  # (C_red, Y)
    ib = np.array([int(count_index(k0, n1))])
    ir = np.array([int(count_index(l0, n2))])
    p = np.ones(1)
    support = 1
    value = float(p @ game.reward(0, cb_all[ib] / n1, cr_all[ir] / n2))
    for t in range(game.horizon):
        K, L = cb_all[ib], cr_all[ir]  # (P, X), (P, Y)
        nxt = np.zeros((cb_all.shape[0], cr_all.shape[0]))
        for lo in range(0, p.size, _EXACT_CHUNK):
            sl = slice(lo, lo + _EXACT_CHUNK)
            sb, pb, sr, pr = _movers(game, blue, red, t, K[sl], L[sl])
            PB = _grouped_pmf(sb, pb)  # (P, C_blue)
            PR = _grouped_pmf(sr, pr)  # (P, C_red)
            nxt += (PB * p[sl, None]).T @ PR
        ib, ir = np.nonzero(nxt > 0)
        p = nxt[ib, ir]
        p = p / p.sum()  # drop the rounding drift of the products (sum is 1 up to ~1e-15)
        support = max(support, int(p.size))
        value += float(p @ game.reward(t + 1, cb_all[ib] / n1, cr_all[ir] / n2))
        if progress is not None:
            progress(t + 1, game.horizon)
    return value, support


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
    solution: Solution | None,
    blue: str | Strategy,
    red: str | Strategy,
    cache: StepCache | None,
    n1: int,
    n2: int,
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
    solution: Solution | None,
    n1: int,
    n2: int,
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

    ``blue``/``red`` are strategy specs (see :mod:`mftg_cli.finite.strategies`) or Strategy objects.
    Initial counts: largest-remainder rounding of ``mu0``/``nu0`` (default: the game's initial
    mean fields) to ``n1``/``n2`` agents, ties to the state listed first. ``step_fn`` replaces
    ``solver.one_step`` (tests). Raises :class:`UserError` for bad inputs and
    :class:`ResourceError` when ``exact`` would exceed ``max_states`` joint count vectors or
    its memory estimate ``max_memory`` bytes (default: 80% of the free memory).
    """
    start = time.perf_counter()
    if n1 < 1 or n2 < 1:
        raise UserError(f"--n1/--n2: both teams need at least one agent (got N1={n1}, N2={n2})")
    if n1 > MAX_AGENTS or n2 > MAX_AGENTS:
        raise UserError(f"--n1/--n2: at most {MAX_AGENTS:,} agents per team (got N1={n1}, N2={n2})")
    if not exact and episodes < 2:
        raise UserError(f"--episodes: must be at least 2 (got {episodes})")
    if seed < 0:
        raise UserError(f"--seed: must be a non-negative integer, not {seed}")
    if exact:
        check_exact_size(game, n1, n2, max_states, max_memory)
    else:  # Monte Carlo is the fallback of exact values under --max-memory: the free memory
        check_episodes(game, episodes)
    k0 = initial_counts(game.blue, _initial(game.blue, mu0, "--mu0"), n1)
    l0 = initial_counts(game.red, _initial(game.red, nu0, "--nu0"), n2)
    cache = StepCache(game, solution, step_fn) if solution is not None else None
    bs, rs = _strategies(game, solution, blue, red, cache, n1, n2)
    mu_e, nu_e = k0 / n1, l0 / n2
    lower = upper = None
    if cache is not None:
        lower = float(cache.get(0, "lower", mu_e, nu_e).value)
        upper = float(cache.get(0, "upper", mu_e, nu_e).value)
    support = 0
    if exact:
        mean, support = exact_expectation(game, bs, rs, k0, l0, progress)
        stderr, n_ep = 0.0, None
    else:
        returns = simulate(game, bs, rs, k0, l0, episodes, seed, progress)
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
    )
