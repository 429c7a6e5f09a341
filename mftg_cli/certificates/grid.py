"""The exact certificate on a grid: a team's strategy fixed, the opponent's best response by a
dynamic program over the joint grid (numpy only, vectorized over grid points).

With the certified team's strategy ``pi`` fixed (say Blue's), its next mean field is a function
of the pair, ``mu' = mu F(pi_t(mu, nu))``, and the opponent's problem is a deterministic control
problem over its reachable sets (paper: "Reachable Sets"), far cheaper than the max-min::

    W_T = r_T,    W_t(mu, nu) = r_t(mu, nu) + gamma min_{nu' in R_nu(t, mu, nu)} W_{t+1}(mu', nu')

(``max`` over ``R_mu`` when Red's strategy is certified and Blue responds); the infinite horizon
iterates ``W = r + gamma min W(mu', nu')`` to a certified tolerance
(``|W_k - W*| <= gamma / (1 - gamma) |W_k - W_{k-1}|``). As in the solver
(:mod:`mftg_cli.coordinator.solver`) the candidates ``nu'`` are the grid points inside the
responder's reachable set and the set's vertices, and ``W_{t+1}`` off the grid is the tensor
product of both teams' Kuhn interpolations (:func:`mftg_cli.coordinator.product.product_kuhn`):
the certified team's ``mu'`` is interpolated between the table rows of its Kuhn stencil. The
first step is taken at the exact initial pair (the strategy asked there, not at a grid point).

At a grid solution's own resolution this reproduces its tables: with Blue's max-min strategy
fixed, ``mu'`` is the max-min target and the minimum over the same candidates is the inner
minimum of the solve, so ``W_t = lower_t`` at every grid point (up to the 1e-9 the local policies
reproduce their targets with, and the tie rule). The interpolation error is not bounded here: it
is measured at a second resolution ``R'`` (:func:`check_resolution`): ``2 |W(R) - W(2R)|``, or
``|W(R) - W(R/2)|`` when the finer DP would cost too much, both the error at ``R`` for a value
converging at first order in ``1/R`` (an estimate, not a bound; example 1's max-min strategy:
``W(40) - W(500) = 5.2e-5`` against the estimate ``7.6e-5``).

Shapes: the table ``W: (G_own, G_opp)`` (own: the certified team), joint points in row-major
order; blocks of joint points keep ``B * S_own * G_opp`` below :data:`BLOCK_ENTRIES`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..arrays import FloatArray, IntArray
from ..coordinator.blocks import block_sets, solver_resolutions
from ..coordinator.product import product_kuhn, team_grid, team_grid_size
from ..errors import ResourceError, UserError
from ..game.compiled import CompiledGame, TeamResolution
from .dynamics import ProgressFn, checked_policies, kernel_time, next_mean_field, other, team_of

#: entries of the gathered ``W_{t+1}`` rows per block (floats): about 32 MB of work space
BLOCK_ENTRIES = 4_000_000
#: largest joint grid the DP takes (points) and largest work per step (points x G_opp)
MAX_POINTS = 2_000_000
MAX_WORK = 2_000_000_000

#: both teams' resolutions ``(R_blue, R_red)``
Pair = tuple[TeamResolution, TeamResolution]


class LocalPolicies(Protocol):
    """What the DP asks of a strategy: ``batch(t, mu: (B, X), nu: (B, Y)) -> (B, S, A)``."""

    def batch(self, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray: ...


@dataclass(frozen=True)
class GridValue:
    """The best response's value against the strategy at the initial pair on one grid.

    ``value``; ``resolution``: both teams' (as the solver passes them); ``points``: joint grid
    points; ``error_bound``: the certified value-iteration error of an infinite horizon (0 for a
    finite one); ``iterations``; ``seconds``."""

    value: float
    resolution: Pair
    points: int
    error_bound: float
    iterations: int
    seconds: float


def grid_work(game: CompiledGame, side: str, R: Pair) -> tuple[int, int]:
    """``(joint points, points x G_opp)`` of the DP at resolutions ``R = (R_blue, R_red)``."""
    Gb, Gr = team_grid_size(game.blue, R[0]), team_grid_size(game.red, R[1])
    G_opp = Gr if side == "blue" else Gb
    return Gb * Gr, Gb * Gr * G_opp


def check_size(game: CompiledGame, side: str, R: Pair) -> None:
    """Refuse (ResourceError, exit 2) a joint grid beyond :data:`MAX_POINTS` or a step beyond
    :data:`MAX_WORK`."""
    points, work = grid_work(game, side, R)
    if points > MAX_POINTS or work > MAX_WORK:
        raise ResourceError(
            f"certify: the joint grid at resolution {R[0]}, {R[1]} has {points:,} points "
            f"({work:.3g} candidate values per step; at most {MAX_POINTS:,} points and "
            f"{MAX_WORK:.0e}); use a smaller --resolution or the search (--method search)"
        )


@dataclass
class _Stage:
    """One block's step data: the certified team's next-mean-field stencils ``idx, w: (n, K)``,
    the responder's candidate sets (``runs: (n, L, 2)``, ``nv: (n,)``, ``vidx, vw: (n, V, S)``)
    and rewards ``r: (n,)``."""

    idx: IntArray
    w: FloatArray
    runs: IntArray
    nv: IntArray
    vidx: IntArray
    vw: FloatArray
    r: FloatArray


def _stage(
    game: CompiledGame, strategy: LocalPolicies, side: str, t: int, mu: FloatArray,
    nu: FloatArray, R: Pair,
    sets: tuple[object, IntArray] | None = None, r: FloatArray | None = None,
) -> _Stage:  # fmt: skip
    own = team_of(game, side)
    n = mu.shape[0]
    pol = checked_policies(own, strategy.batch(t, mu, nu), n, f"--{side} at t={t}")
    nxt = next_mean_field(game, side, t, mu, nu, pol)
    idx, w = product_kuhn(nxt, own, R[0] if side == "blue" else R[1])
    if sets is None:
        # the reachable sets of the responder at these pairs (both teams' sets are built; the
        # certified team's are not used)
        from ..coordinator.blocks import _side_shared

        opp = team_of(game, other(side))
        Ro = R[1] if side == "blue" else R[0]
        sets = _side_shared(game, opp, kernel_time(game, t), mu, nu, Ro)
        r = game.reward(kernel_time(game, t), mu, nu)
    sd, ids = sets
    runs, nv, vidx, vw = sd.packed()  # type: ignore[attr-defined]
    assert r is not None
    return _Stage(np.asarray(idx), np.asarray(w), runs[ids], nv[ids], vidx[ids], vw[ids], r)


def _best(st: _Stage, W: FloatArray, minimize: bool) -> FloatArray:
    """``(n,)``: the responder's best over its candidates of ``W(mu', .)``; ``W: (G_own,
    G_opp)``."""
    n = st.idx.shape[0]
    G = W.shape[1]
    # H[b, g] = sum_k w[b, k] W[idx[b, k], g]: W_{t+1} at the certified team's next mean field,
    # written into a buffer one entry longer (+inf: a run's stop may be the end of the array)
    flat = np.empty(n * G + 1)
    flat[-1] = np.inf
    Hs = flat[:-1].reshape(n, G)
    np.einsum("bk,bkg->bg", st.w, W[st.idx], out=Hs)
    sign = 1.0 if minimize else -1.0
    if not minimize:
        np.negative(Hs, out=Hs)
    best = np.full(n, np.inf)
    lo, hi = st.runs[..., 0], st.runs[..., 1]
    ok = hi >= lo
    if ok.any():
        b, _ = np.nonzero(ok)
        start = b * G + lo[ok]
        stop = b * G + hi[ok] + 1
        seg = np.minimum.reduceat(flat, np.stack([start, stop], axis=1).ravel())[::2]
        np.minimum.at(best, b, seg)
    slots = np.arange(st.vidx.shape[1])[None, :] < st.nv[:, None]
    rows = np.arange(n)[:, None, None]
    vert = np.sum(Hs[rows, st.vidx] * st.vw, axis=-1)  # (n, V): W at the vertices
    best = np.minimum(best, np.where(slots, vert, np.inf).min(axis=1))
    return sign * best


def _blocks(n: int, per: int) -> list[tuple[int, int]]:
    step = max(1, per)
    return [(k0, min(n, k0 + step)) for k0 in range(0, n, step)]


def grid_value(
    game: CompiledGame, strategy: LocalPolicies, side: str,
    resolution: Pair, mu0: FloatArray, nu0: FloatArray, *,
    tolerance: float = 1e-9, max_iterations: int | None = None,
    progress: ProgressFn | None = None,
) -> GridValue:  # fmt: skip
    """The value of the best response to ``strategy`` (team ``side``'s) from ``(mu0, nu0)`` by
    the DP of the module docstring at ``resolution = (R_blue, R_red)``."""
    t_start = time.perf_counter()
    R = solver_resolutions(game, *resolution)
    check_size(game, side, R)
    gb, gr = team_grid(game.blue, R[0]), team_grid(game.red, R[1])
    Gb, Gr = gb.shape[0], gr.shape[0]
    G_own, G_opp = (Gb, Gr) if side == "blue" else (Gr, Gb)
    minimize = side == "blue"  # Blue's strategy certified: Red minimizes
    K = math.prod(p.n_states for p in team_of(game, side).populations)
    blocks = _blocks(Gb * Gr, BLOCK_ENTRIES // max(1, K * G_opp))
    gamma = game.discount

    def orient(v: FloatArray) -> FloatArray:
        """Joint points (Blue-major) -> ``(G_own, G_opp)``."""
        w = v.reshape(Gb, Gr)
        return w if side == "blue" else np.ascontiguousarray(w.T)

    def stages(t: int) -> list[tuple[int, int, _Stage]]:
        out = []
        for k0, k1 in blocks:
            i, j = np.divmod(np.arange(k0, k1), Gr)
            bs = block_sets(game, R[0], R[1], kernel_time(game, t), k0, k1)
            sets = (bs.sr, bs.rid) if side == "blue" else (bs.sb, bs.bid)
            out.append((k0, k1, _stage(game, strategy, side, t, gb[i], gr[j], R, sets, bs.r)))
        return out

    def sweep(sts: list[tuple[int, int, _Stage]], W: FloatArray) -> FloatArray:
        flat = np.empty(Gb * Gr)
        for k0, k1, st in sts:
            flat[k0:k1] = st.r + gamma * _best(st, W, minimize)
        return orient(flat)

    m0, n0 = np.asarray(mu0, dtype=np.float64)[None], np.asarray(nu0, dtype=np.float64)[None]
    T = game.horizon
    error, iterations = 0.0, 0
    if T is not None:
        i, j = np.divmod(np.arange(Gb * Gr), Gr)
        W = orient(game.reward(T, gb[i], gr[j]))
        for t in range(T - 1, 0, -1):
            W = sweep(stages(t), W)
            if progress is not None:
                progress(f"grid DP, t={t}", T - t, T)
        iterations = T
    else:
        if not getattr(strategy, "ignores_t", lambda: False)():
            name = getattr(strategy, "name", "the strategy")
            raise UserError(
                f"--{side}: {name} may depend on t, and {game.name} has horizon: infinite, "
                "where the grid certificate iterates a stationary operator; give a stationary "
                "strategy (a policy, uniform, the coordinator's) or use --method search"
            )
        sts = stages(0)
        W = np.zeros((G_own, G_opp))
        limit = max_iterations or 100_000
        while True:
            W_new = sweep(sts, W)
            iterations += 1
            change = float(np.max(np.abs(W_new - W)))
            W = W_new
            error = gamma / (1.0 - gamma) * change
            if progress is not None:
                progress("grid value iteration", iterations, iterations + 1)
            if error <= tolerance:
                break
            if iterations >= limit:
                raise UserError(
                    f"certify: value iteration stopped after {iterations} iterations with the "
                    f"certified error {error:.3g} above --tolerance {tolerance:g}"
                )
        error *= gamma  # the first step, at the exact initial pair, discounts it once more
    st0 = _stage(game, strategy, side, 0, m0, n0, R)
    value = float(st0.r[0] + gamma * _best(st0, W, minimize)[0]) if (T is None or T > 0) else 0.0
    return GridValue(value, R, Gb * Gr, error, iterations, time.perf_counter() - t_start)


def check_resolution(game: CompiledGame, side: str, R: Pair) -> Pair | None:
    """The second resolution the interpolation error is measured at: twice ``R`` when that DP
    has at most a tenth of :data:`MAX_WORK` (a finer grid: ``|W(R) - W(2R)|`` estimates the
    error at ``R``), else half of it (a coarser grid: the difference then overstates the error
    at ``R`` for a DP converging with the resolution), or None when ``R`` is 1."""

    def scaled(r: TeamResolution, f: float) -> TeamResolution:
        if isinstance(r, int):
            return max(1, int(r * f))
        return tuple(max(1, int(x * f)) for x in r)

    finer = (scaled(R[0], 2), scaled(R[1], 2))
    points, work = grid_work(game, side, finer)
    if points <= MAX_POINTS and work <= MAX_WORK // 10:
        return finer
    coarser = (scaled(R[0], 0.5), scaled(R[1], 0.5))
    return None if coarser == tuple(R) else coarser
