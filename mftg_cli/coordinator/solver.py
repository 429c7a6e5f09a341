"""The dynamic program of the coordinator game over reachable sets.

Paper: "Value Functions of the Coordinator Game", "Reachable Sets", "Equivalent Form of Value
Functions". On the product grid (``G_mu`` Blue points, ``G_nu`` Red points):

    J_T = r_T
    lower_t(mu, nu) = r_t + max_{mu' in C_mu} min_{nu' in C_nu} lower_{t+1}(mu', nu')
    upper_t(mu, nu) = r_t + min_{nu' in C_nu} max_{mu' in C_mu} upper_{t+1}(mu', nu')

where a team's candidates ``C`` are the grid points inside its reachable set together with the
set's vertices, and values off the grid are the tensor product of the two teams' Kuhn
interpolations (:mod:`mftg_cli.coordinator.simplex`). Tables: ``lower, upper: (T+1, G_mu, G_nu)``.

When a team's kernel ignores the other team's mean field its reachable set depends only on its
own mean field, so its sets are computed once per own grid point and shared.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import numpy as np

from ..arrays import FloatArray, IntArray
from ..errors import ResourceError
from ..game.compiled import CompiledGame, Team, TeamResolution
from ..memory import format_bytes, memory_limit, release_freed_memory
from . import product
from .blocks import (
    BLOCK,
    MIN_BLOCKS,
    POLICY_MODES,
    Engine,
    LocalEngine,
    ProgressFn,
    _grids,
    _side,
    _tables,
    block_bounds,
    discounted,
    new_solution,
    side_policy,
    solver_resolutions,
)
from .dpkernel import Packed, maxmin, prepare
from .simplex import grid_size
from .solution import POLICY_NAMES, PolicyTable, Solution


# ----------------------------------------------------------------------------- sizes
def _n_rows(n_states: int, resolution: int) -> int:
    """``row_layout(n_states, resolution)[0].size`` without enumerating the grid."""
    return 1 if n_states <= 2 else grid_size(n_states - 1, resolution)


def _n_pure(team: Team) -> int:
    """``len(team.pure_policies)`` without enumerating them."""
    return math.prod(int(c) for c in team.available.sum(axis=1))


def _n_pure_factors(team: Team) -> list[int]:
    """Each sub-population's number of pure local policies (counted)."""
    return [math.prod(int(c) for c in team.population_available(k).sum(axis=1))
            for k in range(len(team.populations))]  # fmt: skip


def _team_terms(team: Team, R: TeamResolution) -> tuple[int, int, int]:
    """``(G, rows, extra)`` of a team for the estimates: its grid size, the rows of runs of one
    set, and the bytes of one product set's slots beyond them (0 for one population). A product
    set has a run per grid tuple of the first factors and run of the last, and a slot per
    other tuple with a stencil of ``S_1 ... S_P`` entries (each factor counted with its whole
    grid and at most ``min(K_p, 8 S_p)`` vertices, 2 for two states: an upper bound of what the
    solve holds)."""
    if not team.is_product:
        assert isinstance(R, int)
        return grid_size(team.n_states, R), _n_rows(team.n_states, R), 0
    Rs = product.resolutions(team, R)
    sizes = product.factor_sizes(team, Rs)
    pops = team.populations
    rows = math.prod(sizes[:-1]) * _n_rows(pops[-1].n_states, Rs[-1])
    # a set of one state is a point, of two an interval: at most 1 and 2 vertices
    nv = [min(k, 8 * p.n_states if p.n_states > 2 else p.n_states)
          for k, p in zip(_n_pure_factors(team), pops, strict=True)]  # fmt: skip
    slots = math.prod(g + v for g, v in zip(sizes, nv, strict=True)) - math.prod(sizes)
    stencil_size = math.prod(p.n_states for p in pops)
    extra = 16 * slots * stencil_size + 16 * slots + 8 * len(pops)
    return math.prod(sizes), rows, extra


#: memory of a thread that computes blocks, beyond its blocks' arrays (its stack pages and its
#: malloc arena; 1.2 to 2.1 MB measured per thread added on three shipped games)
THREAD_BYTES = 3 * 1024**2


def memory_estimate(
    game: CompiledGame, R_blue: TeamResolution, R_red: TeamResolution, block: int = BLOCK,
    policies: str = "full", threads: int | None = None,
) -> int:  # fmt: skip
    """Bytes the solve will hold at its peak above what the process held before it: the value
    tables, the policy tables ``policies`` keeps, one step's lookup tables, the blocks computed
    at once (``threads`` of them, default the cores, as :class:`LocalEngine` runs them, each of
    :func:`block_bounds`' size) and the enumerated pure local policies with their images.
    Computed from sizes alone, so it is cheap even for a grid or a policy set far too large to
    build. Every term but the blocks' is the arrays' exact size; a block's sets are counted as
    if they spanned their whole grid (the most they can), so the estimate is an upper bound
    that is tight where the blocks are a small part of the peak: within 1.3x of the measured
    peak on the shipped games (tests/test_round4_cli.py)."""
    X, U, Y, V = game.blue.n_states, game.blue.n_actions, game.red.n_states, game.red.n_actions
    (Gm, rows_b, extra_b), (Gn, rows_r, extra_r) = (
        _team_terms(game.blue, R_blue), _team_terms(game.red, R_red)
    )
    P = Gm * Gn
    T = game.horizon
    per_point = {"full": X + X * U + Y + Y * V, "targets": X + Y, "none": 0}[policies]
    if T is None:
        # the stationary solve: two tables, their next sweep, the rewards and a difference;
        # the choices and their stencils (both passes); every block's sets, kept between sweeps
        values = 6 * P * 8 + 4 * P * 8 + 2 * P * 16 * (X + Y)
        policy_bytes = 2 * P * 8 * per_point
        values += _cached_sets(game, R_blue, R_red)
    else:
        values = 2 * (T + 1) * P * 8
        policy_bytes = 2 * T * P * 8 * per_point
    # one step's lookup tables (dpkernel.prepare of J and of -J^T, the latter a copy): each a
    # transpose and, along each axis of K = floor(log2 G) + 1 levels, a range-minimum table
    # (value and int32 index: 12 bytes) and a range-maximum table (8); one more transpose is
    # built inside each table function while it runs
    levels = int(Gm).bit_length() + int(Gn).bit_length()
    tables = P * (8 + 2 * 8 + 8 + 20 * levels)
    # the blocks computed at once: block_bounds' size, one block per thread, and each thread's
    # own memory (its stack and malloc arena: 1.2 to 2.1 MB measured per thread)
    size = min(P, max(1, min(block, max(1024, -(-P // MIN_BLOCKS)))))
    n_threads = min(-(-P // size), max(1, threads or os.cpu_count() or 1))
    at_once = n_threads * size
    rows = max(rows_b, rows_r)
    work = at_once * 8 * (4 * (X * U * X + Y * V * Y) + 8 * rows + 64 + 4 * (X * U + Y * V))
    work += at_once * (extra_b + extra_r) + n_threads * THREAD_BYTES
    # pure policies: Python tuples and the (K, S) table, one-hot (K, S, A), images (K, S, S')
    # (a product team enumerates each sub-population's own)
    pure = sum(
        k * (56 + 16 * p.n_states + 8 * p.n_states * p.n_actions + 8 * p.n_states**2)
        for team in (game.blue, game.red)
        for k, p in zip(_pure_counts(team), team.populations, strict=True)
    )
    return int(values + policy_bytes + tables + work + pure)


def _pure_counts(team: Team) -> list[int]:
    """The pure local policies the solver enumerates: the team's, or each sub-population's."""
    return _n_pure_factors(team) if team.is_product else [_n_pure(team)]


def _cached_sets(game: CompiledGame, R_blue: TeamResolution, R_red: TeamResolution) -> int:
    """Bytes of the sets a stationary solve keeps: per joint point for a team whose kernel sees
    the opponent, per own grid point otherwise; each set its kernel ``(S, A, S)``, own mean field,
    grid runs and vertices with their interpolation (at most ``min(K, 8 S)`` vertices of ``K``
    pure images, the bound of the sets seen in practice; a larger count shows in the measured
    peak, not here; a product team's sets as :func:`_team_terms` counts them)."""
    (Gm, rows_b, extra_b), (Gn, rows_r, extra_r) = (
        _team_terms(game.blue, R_blue), _team_terms(game.red, R_red)
    )
    total = 0
    for team, rows, extra, coupled, own in (
        (game.blue, rows_b, extra_b, game.blue.uses_nu, Gm),
        (game.red, rows_r, extra_r, game.red.uses_mu, Gn),
    ):
        S, A = team.n_states, team.n_actions
        if team.is_product:
            per_set = 8 * (S * A * S + S + 2 * rows + 2) + extra
        else:
            # a set of one state is a point, of two an interval: at most 1 and 2 vertices
            nv = min(_n_pure(team), 8 * S if S > 2 else S)
            per_set = 8 * (S * A * S + S + 2 * rows + 3 * nv * S + 2 + nv)
        total += (Gm * Gn if coupled else own) * per_set + Gm * Gn * 8
    return total


def check_memory(
    game: CompiledGame, R_blue: TeamResolution, R_red: TeamResolution, max_memory: int | None,
    policies: str = "full",
) -> int:  # fmt: skip
    """Refuse (ResourceError, exit 2) when the estimate exceeds the limit; returns the estimate."""
    need = memory_estimate(game, R_blue, R_red, policies=policies)
    limit = memory_limit(max_memory)
    if need > limit:
        many = [
            f"{team.name} has {_n_pure(team):,} pure local policies"
            for team in (game.blue, game.red)
            if _n_pure(team) > 10**6
        ]
        why = f"; {' and '.join(many)} (available actions multiplied over states)" if many else ""
        raise ResourceError(
            f"solve: resolution blue={product.describe(game.blue, R_blue)}, "
            f"red={product.describe(game.red, R_red)} needs about {format_bytes(need)} of "
            f"memory, over the limit of {format_bytes(limit)}{why} (lower the resolution or set "
            "--max-memory" + (", or --policies targets|none)" if policies != "none" else ")")
        )
    return need


def solve(
    game: CompiledGame,
    resolution_blue: TeamResolution,
    resolution_red: TeamResolution,
    progress: ProgressFn | None = None,
    block: int = BLOCK,
    engine: Engine | None = None,
    policies: str = "full",
    tolerance: float | None = None,
    max_iterations: int | None = None,
) -> Solution:
    """Lower and upper value tables and the four coordination policies on the product grid.

    ``policies``: ``"full"`` (targets and local policies), ``"targets"`` (targets only) or
    ``"none"`` (value tables only). ``engine``: where the blocks run (default: in-process on
    every core); every engine gives the same numbers. A finite horizon is a backward
    induction (``J_t = r_t + gamma max-min J_{t+1}``); the infinite horizon a fixed-point
    iteration with a certified stop at ``tolerance`` (default 1e-9) within ``max_iterations``
    (:func:`mftg_cli.coordinator.stationary.solve_stationary`). A team of several
    sub-populations may have one resolution per sub-population (a tuple, in the order
    written); its grid is the product of theirs (:mod:`mftg_cli.coordinator.product`)."""
    if game.kind.infinite:
        from ..game.kind import DEFAULT_TOLERANCE
        from .stationary import solve_stationary

        return solve_stationary(
            game, resolution_blue, resolution_red, progress, block, engine, policies,
            DEFAULT_TOLERANCE if tolerance is None else tolerance, max_iterations,
        )  # fmt: skip
    if policies not in POLICY_MODES:
        raise ValueError(f"policies must be one of {POLICY_MODES}, not {policies!r}")
    t0 = time.perf_counter()
    engine = engine if engine is not None else LocalEngine()
    blue, red = game.blue, game.red
    Rb, Rr = solver_resolutions(game, resolution_blue, resolution_red)
    grid_b, grid_r = _grids(game, Rb, Rr)
    Gm, Gn = grid_b.shape[0], grid_r.shape[0]
    T = game.finite_horizon("solve")
    npts = Gm * Gn
    lower = np.empty((T + 1, Gm, Gn))
    upper = np.empty((T + 1, Gm, Gn))
    pol: dict[str, PolicyTable] = {}
    if policies != "none":
        for name, team in zip(POLICY_NAMES, (blue, red, red, blue), strict=True):
            local = None
            if policies == "full":
                local = np.empty((T, Gm, Gn, team.n_states, team.n_actions))
            pol[name] = PolicyTable(target=np.empty((T, Gm, Gn, team.n_states)), local=local)
    for k0 in range(0, npts, block):
        k1 = min(npts, k0 + block)
        ii, jj = np.divmod(np.arange(k0, k1), Gn)  # a block's indices (not the whole grid's)
        lower[T].flat[k0:k1] = game.reward(T, grid_b[ii], grid_r[jj])
    upper[T] = lower[T]
    blocks = block_bounds(npts, block)
    total = T * npts
    done = 0
    for t in range(T - 1, -1, -1):
        J_lower = np.ascontiguousarray(lower[t + 1])
        J_upper_T = np.ascontiguousarray(-upper[t + 1].T)
        low_t, up_t = lower[t].reshape(-1), upper[t].reshape(-1)  # views: C arrays' rows
        for res in engine.run_step(game, Rb, Rr, t, J_lower, J_upper_T, blocks, policies):
            k0, k1 = res.k0, res.k1
            low_t[k0:k1] = res.lower
            up_t[k0:k1] = res.upper
            for name, tg in res.targets.items():
                pol[name].target[t].reshape(npts, -1)[k0:k1] = tg
            for name, loc in res.locals.items():
                table = pol[name].local
                assert table is not None
                table[t].reshape(npts, *loc.shape[1:])[k0:k1] = loc
            done += k1 - k0
            release_freed_memory()  # the block's temporaries, freed to the C heap
            if progress is not None:
                progress(f"t={t}", done, total)
    seconds = time.perf_counter() - t0
    return new_solution(game, Rb, Rr, (grid_b, grid_r), (lower, upper), pol, seconds,
                        engine.describe(), policies, discount=game.discount)  # fmt: skip


# ----------------------------------------------------------------------------- one step
@dataclass
class StepBatch:
    """One-step results at ``B`` exact mean-field pairs (see :func:`one_step_batch`)."""

    value: FloatArray  # (B,)
    blue_target: FloatArray  # (B, X)
    red_target: FloatArray  # (B, Y)
    blue_local: FloatArray  # (B, X, U)
    red_local: FloatArray  # (B, Y, V)

    def take(self, rows: IntArray) -> StepBatch:
        """The results at ``rows`` (a batch again)."""
        return StepBatch(
            self.value[rows],
            self.blue_target[rows],
            self.red_target[rows],
            self.blue_local[rows],
            self.red_local[rows],
        )

    @staticmethod
    def concat(parts: list[StepBatch]) -> StepBatch:
        """The batches one after another."""
        return StepBatch(
            *(
                np.concatenate([getattr(p, f) for p in parts])
                for f in StepBatch.__dataclass_fields__
            )
        )


@dataclass
class Step:
    """One-step result at one pair ``(mu, nu)``: ``value`` (``r_t(mu, nu)`` plus the max-min for
    ``kind="lower"``, the min-max for ``"upper"``), ``blue_target: (X,)`` and ``red_target: (Y,)``
    (lower: Blue's max-min target and Red's reply; upper: Blue's reply and Red's min-max
    target), ``blue_local: (X, U)`` and ``red_local: (Y, V)`` the local policies reaching them
    from ``mu`` and ``nu``."""

    def __repr__(self) -> str:
        def vec(v: FloatArray) -> str:
            return "[" + ", ".join(f"{x:.4f}" for x in v) + "]"

        return (f"<Step value={self.value:.6f} blue_target={vec(self.blue_target)} "
                f"red_target={vec(self.red_target)}>")  # fmt: skip

    value: float
    blue_target: FloatArray
    red_target: FloatArray
    blue_local: FloatArray
    red_local: FloatArray


#: one-step batches up to this size use lookup tables over the rows their sets need only (the
#: summary of a solve, at one pair per t, then never builds a grid-sized table per t and pass)
SMALL_BATCH = 16


def _maxmin_rows(
    J: FloatArray, negate: bool, ids: IntArray, A: Packed, B: Packed
) -> tuple[FloatArray, IntArray, IntArray]:
    """:func:`maxmin` on ``J`` (``-J`` when ``negate``) restricted to the rows the A sets use
    (their grid runs and their vertices' interpolation points): the same numbers and choices
    (the rows keep their order), with lookup tables over those rows only instead of the grid."""
    runs, nv, vidx, vw = A
    G_A = J.shape[0]
    need = np.zeros(G_A, dtype=bool)
    for lo, hi in runs.reshape(-1, 2):
        if hi >= lo:
            need[lo : hi + 1] = True
    real = np.arange(vidx.shape[1])[None, :] < nv[:, None]
    need[vidx[real].ravel()] = True
    rows = np.flatnonzero(need)
    pos = np.cumsum(need) - 1  # new index of each needed row
    sub = J[rows]
    sub = np.ascontiguousarray(-sub if negate else sub)
    runs2 = np.where(runs[..., 1:] >= runs[..., :1], pos[np.clip(runs, 0, G_A - 1)], runs)
    runs2 = np.ascontiguousarray(np.where(runs[..., 1:] >= runs[..., :1], runs2, runs))
    A2 = (runs2.astype(np.int64), nv, np.ascontiguousarray(pos[vidx]), vw)
    v, ca, cb = maxmin(sub, ids, ids, A2, B, prepare(sub))
    n = rows.size
    ca = np.where(ca < n, rows[np.clip(ca, 0, n - 1)], ca - n + G_A)
    return v, ca, cb


def one_step_batch(
    game: CompiledGame, sol: Solution, t: int, mu: FloatArray, nu: FloatArray, kind: str
) -> StepBatch:
    """The one-step max-min (``kind="lower"``) or min-max (``"upper"``) at exact pairs.

    ``mu: (B, X)``, ``nu: (B, Y)``, ``t in 0..T-1``; uses the stored ``J_{t+1}`` (the stationary
    table, whatever ``t >= 0``, for a stationary solution) and the value is
    ``r_t + gamma * max-min``. Lower: Blue's max-min target and Red's reply; upper: Red's
    min-max target and Blue's reply.
    """
    if kind not in ("lower", "upper"):
        raise ValueError(f"kind must be 'lower' or 'upper', not {kind!r}")
    if sol.stationary != game.kind.stationary:
        raise ValueError("the solution and the game are not of the same kind")
    T = game.horizon
    if t < 0 or (T is not None and t >= T):
        raise ValueError(f"t must be in 0..{'' if T is None else T - 1}, not {t}")
    mu = np.atleast_2d(np.asarray(mu, dtype=np.float64))
    nu = np.atleast_2d(np.asarray(nu, dtype=np.float64))
    B = mu.shape[0]
    Rb, Rr = solver_resolutions(game, sol.team_resolution("blue"), sol.team_resolution("red"))
    sb = _side(game, game.blue, t, mu, nu, Rb)
    sr = _side(game, game.red, t, mu, nu, Rr)
    ids = np.arange(B)
    r = game.reward(t, mu, nu)
    outer, inner = (sb, sr) if kind == "lower" else (sr, sb)
    if B <= SMALL_BATCH:
        J = sol.next_table(kind, t)
        J = J if kind == "lower" else J.T
        v, c_out, c_in = _maxmin_rows(J, kind == "upper", ids, outer.packed(), inner.packed())
    else:
        J, tab = _tables(sol, t, kind)
        v, c_out, c_in = maxmin(J, ids, ids, outer.packed(), inner.packed(), tab)
    g = game.discount
    if kind == "lower":
        ca, cb, value = c_out, c_in, discounted(r, g, v)
    else:
        cb, ca, value = c_out, c_in, discounted(r, g, v, -1.0)
    bt, bl = side_policy(sb, ids, ca, sol.grid_blue, game.blue)
    rt, rl = side_policy(sr, ids, cb, sol.grid_red, game.red)
    return StepBatch(value, bt, rt, bl, rl)


def one_step(
    game: CompiledGame, sol: Solution, t: int, mu: FloatArray, nu: FloatArray, kind: str
) -> Step:
    """:func:`one_step_batch` at one pair ``mu: (X,)``, ``nu: (Y,)``."""
    b = one_step_batch(game, sol, t, np.asarray(mu)[None], np.asarray(nu)[None], kind)
    return Step(
        float(b.value[0]), b.blue_target[0], b.red_target[0], b.blue_local[0], b.red_local[0]
    )


#: steps of a stationary solution's trajectories unless asked (``--steps``)
DEFAULT_STEPS = 10
#: Most steps a stationary trajectory may be asked for (``--steps`` of solve and plot): each is a
#: one-step max-min at an off-grid pair
MAX_STEPS = 10_000


def trajectory(
    game: CompiledGame, sol: Solution, mu0: FloatArray, nu0: FloatArray, kind: str,
    steps: int | None = None,
) -> list[dict[str, object]]:  # fmt: skip
    """The max-min (``"lower"``) or min-max (``"upper"``) trajectory from ``(mu0, nu0)``: each
    step's mean fields and the local policies played there (paper: "Max-min and min-max
    trajectory" figure). A finite horizon gives ``t = 0..T`` (the last step, the terminal
    reward, has no policies); a stationary solution the first ``steps`` decisions
    (default :data:`DEFAULT_STEPS`) and the mean fields they lead to, each step valued by the
    one-step operator on the stationary table."""
    mu, nu = np.asarray(mu0, dtype=np.float64), np.asarray(nu0, dtype=np.float64)
    T = game.horizon
    n = (DEFAULT_STEPS if steps is None else steps) if T is None else T
    out: list[dict[str, object]] = []
    for t in range(n):
        s = one_step(game, sol, t, mu, nu, kind)
        out.append(
            {"t": t, "mu": mu.tolist(), "nu": nu.tolist(), "value": s.value,
             "blue_local": s.blue_local.tolist(), "red_local": s.red_local.tolist()}
        )  # fmt: skip
        mu, nu = s.blue_target, s.red_target
    if T is None:
        last = one_step(game, sol, n, mu, nu, kind).value
    else:
        last = float(game.reward(T, mu[None], nu[None])[0])
    out.append({"t": n, "mu": mu.tolist(), "nu": nu.tolist(), "value": last})
    return out

