"""The stationary solve of a discounted infinite-horizon game: a fixed-point iteration of the
coordinator's one-step operator with a certified stop (paper, Conclusion: future work).

On the finite-horizon solver's grids, candidate sets, interpolation and tie rule
(:mod:`mftg_cli.coordinator.solver`):

    lower = r + gamma max_{mu' in C_mu} min_{nu' in C_nu} lower(mu', nu')
    upper = r + gamma min_{nu' in C_nu} max_{mu' in C_mu} upper(mu', nu')

Tables ``lower, upper: (G_mu, G_nu)``, no ``t`` axis. Kernels and reward are stationary, so the
reachable sets do not change between iterations: the engine computes them on the first sweep
and keeps them.

**The certified stop.** The operator ``T`` is a ``gamma``-contraction in the sup norm
(interpolation weights are convex, max and min are non-expansive), so for any table ``J`` the
sweep ``J' = T(J)`` with change ``delta = |J' - J|`` satisfies
``|J' - J*| <= gamma |J - J*| <= gamma (delta + |J' - J*|)``, i.e.
``|J' - J*| <= (gamma delta + eps) / (1 - gamma)``, where ``eps`` bounds the floating-point
rounding of one sweep (:func:`rounding`) and ``J*`` is the exact fixed point of the grid operator.
The iteration stops after the first full sweep whose bound is at most the tolerance; the tables
stored are that sweep's output. From ``J_0 = r`` the ``k``-th plain sweep is exactly the value
``J_0`` of the finite game with horizon ``k`` and ``discount: gamma`` (the same operator applied
``k`` times to ``J_T = r``), which is how the two kinds are tested against each other.

**Acceleration** (only the work depends on it; the bound is always that of a full sweep):

- every full sweep starts each point's max-min from the previous sweep's winner there (the
  kernel's warm start: the same choices, fewer candidates looked at);
- when two consecutive full sweeps make the same choices at all but :data:`SETTLED` of the
  points, *evaluation sweeps* follow: the choices held fixed, ``J <- r + gamma Jhat(choice)``
  at the cost of an interpolation per point, until they change the table by at most a tenth of
  what the tolerance needs; then a full sweep again (it certifies the result, or brings new
  choices). An evaluation round that leaves the next full sweep's change larger than the
  previous one turns them off for the rest of the solve (plain value iteration converges).

Policies: after the stop, one more max-min pass on the stored tables gives the four coordination
policies, so they are those :func:`~mftg_cli.coordinator.solver.one_step` gives at grid points.
"""

from __future__ import annotations

import math
import time
from typing import NoReturn

import numpy as np
from numba import njit

from ..arrays import FloatArray, IntArray
from ..errors import UserError, echo_number
from ..game.compiled import CompiledGame
from ..game.kind import DEFAULT_TOLERANCE
from ..memory import release_freed_memory
from .blocks import (
    BLOCK,
    POLICY_MODES,
    Engine,
    LocalEngine,
    ProgressFn,
    SweepBlock,
    _grids,
    block_bounds,
    discounted,
    new_solution,
    solver_resolutions,
)
from .solution import POLICY_NAMES, Convergence, PolicyTable, Solution

#: evaluation rounds start once at most this share of the choices changed in the last full sweep
#: (near-ties flip at a few points for many sweeps; the next full sweep corrects what they cost)
SETTLED = 0.01
#: evaluation sweeps stop once their change is at most this share of the change a full sweep
#: may have for the bound to meet the tolerance
EVAL_SHARE = 0.1


def rounding(game: CompiledGame, scale: float) -> float:
    """A bound on the floating-point error of one sweep at values of magnitude ``scale``:
    an interpolated value sums ``S_A S_B`` products (``S`` the stencil entries of each side:
    its states, or the product of its sub-populations' states), weights that sum to 1 within
    ``X`` roundings (``X`` its states), each a product of ``P`` factors' weights (``P - 1``
    more roundings per product, ``P`` its sub-populations), then ``r + gamma v``; each step
    errs by at most ``2**-52`` relative. Twice that count, for margin."""
    X, Y = game.blue.n_states, game.red.n_states
    SA, SB = (math.prod(p.n_states for p in t.populations) for t in (game.blue, game.red))
    PA, PB = len(game.blue.populations), len(game.red.populations)
    ops = SA * SB + (PA - 1 + PB - 1) * SA * SB + X + Y + 4
    return float(2 * ops * 2.0**-52 * max(1.0, scale))


def least_tolerance(game: CompiledGame, reward_scale: float) -> float:
    """The smallest tolerance a solve accepts: twice the bound's floor ``eps / (1 - gamma)``
    at the largest magnitude a value may have, ``reward_scale / (1 - gamma)``."""
    g = game.discount
    return 2 * rounding(game, reward_scale / (1.0 - g)) / (1.0 - g)


def check_tolerance(game: CompiledGame, tolerance: float, reward_scale: float) -> None:
    """Refuse a tolerance the rounding of float64 cannot reach (or that is not a number > 0)."""
    if not (isinstance(tolerance, float | int) and math.isfinite(tolerance) and tolerance > 0):
        raise UserError(f"--tolerance: must be a number > 0, not {echo_number(tolerance)}")
    g = game.discount
    least = least_tolerance(game, reward_scale)
    if tolerance < least:
        raise UserError(
            f"--tolerance: {echo_number(tolerance)} is below what float64 rounding certifies "
            f"for this game (about {least / 2:.1g} at gamma = {g:g}); use at least "
            f"{_round_up(least)}"
        )


@njit(cache=True, nogil=True, inline="always")
def _evaluate_into(J, Gn, r, gamma, ia, wa, ib, wb, out):  # type: ignore[no-untyped-def]
    """``out[k] = r[k] + gamma sum_i wa[k, i] sum_j wb[k, j] J[ia[k, i] Gn + ib[k, j]]``
    (``J`` flat, row-major with ``Gn`` columns); returns ``max_k |out[k] - J[k]|``."""
    n = r.shape[0]
    SA = ia.shape[1]
    SB = ib.shape[1]
    change = 0.0
    for k in range(n):
        acc = 0.0
        for i in range(SA):
            w = wa[k, i]
            if w == 0.0:
                continue
            row = ia[k, i] * Gn
            part = 0.0
            for j in range(SB):
                part += wb[k, j] * J[row + ib[k, j]]
            acc += w * part
        v = r[k] + gamma * acc
        out[k] = v
        d = abs(v - J[k])
        if d > change:
            change = d
    return change


@njit(cache=True, nogil=True)
def _evaluation_kernel(  # type: ignore[no-untyped-def]
    L, U, Gn, r, gamma, lia, lwa, lib, lwb, uia, uwa, uib, uwb, eps, most
):  # fmt: skip
    """Up to ``most`` evaluation sweeps of both flat tables, in place, until one changes them
    by at most ``eps``; returns the sweeps done. Serial: a sweep is a short, memory-bound pass,
    and a parallel region per sweep costs more than it saves on a busy machine."""
    L2 = np.empty_like(L)
    U2 = np.empty_like(U)
    m = 0
    while m < most:
        c1 = _evaluate_into(L, Gn, r, gamma, lia, lwa, lib, lwb, L2)
        c2 = _evaluate_into(U, Gn, r, gamma, uia, uwa, uib, uwb, U2)
        L[:] = L2
        U[:] = U2
        m += 1
        if max(c1, c2) <= eps:
            break
    return m


def evaluate_sweep(
    J: FloatArray, r: FloatArray, gamma: float,
    stencil: tuple[IntArray, FloatArray, IntArray, FloatArray],
) -> FloatArray:  # fmt: skip
    """One evaluation sweep with fixed choices: ``J: (G_mu, G_nu)`` -> the same shape;
    ``stencil = (ia, wa, ib, wb)`` with ``(P, S_A)`` and ``(P, S_B)`` arrays over the ``P``
    joint points (see :class:`~mftg_cli.coordinator.blocks.SweepBlock`)."""
    out = np.empty(J.size)
    ia, wa, ib, wb = stencil
    flat = np.ascontiguousarray(J).ravel()
    _evaluate_into(flat, J.shape[1], r.ravel(), float(gamma), ia, wa, ib, wb, out)
    return out.reshape(J.shape)


def solve_stationary(
    game: CompiledGame,
    resolution_blue: int | tuple[int, ...],
    resolution_red: int | tuple[int, ...],
    progress: ProgressFn | None = None,
    block: int = BLOCK,
    engine: Engine | None = None,
    policies: str = "full",
    tolerance: float = DEFAULT_TOLERANCE,
    max_iterations: int | None = None,
    evaluations: bool = True,
) -> Solution:
    """The stationary lower and upper tables and policies of a discounted infinite-horizon
    game (module docstring). ``max_iterations``: full sweeps allowed (default
    ``game.kind.default_max_iterations(tolerance)``); not converged within them raises
    UserError (exit 2) with the bound reached. ``evaluations=False``: plain value iteration."""
    kind = game.kind
    if kind.horizon is not None:
        raise ValueError("solve_stationary: the game has a finite horizon")
    if policies not in POLICY_MODES:
        raise ValueError(f"policies must be one of {POLICY_MODES}, not {policies!r}")
    start = time.perf_counter()
    engine = engine if engine is not None else LocalEngine()
    gamma = kind.discount
    Rb, Rr = solver_resolutions(game, resolution_blue, resolution_red)
    grid_b, grid_r = _grids(game, Rb, Rr)
    Gm, Gn = grid_b.shape[0], grid_r.shape[0]
    npts = Gm * Gn
    blocks = block_bounds(npts, block)
    r = np.empty((Gm, Gn))
    for k0, k1 in blocks:
        ii, jj = np.divmod(np.arange(k0, k1), Gn)
        r.flat[k0:k1] = game.reward(0, grid_b[ii], grid_r[jj])
    r_scale = float(np.abs(r).max())
    check_tolerance(game, tolerance, r_scale)
    limit = kind.default_max_iterations(tolerance) if max_iterations is None else max_iterations
    if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
        raise UserError(f"--max-iterations: must be a positive integer, not {limit!r}")
    L, U = r.copy(), r.copy()
    sel: dict[int, IntArray] | None = None
    history: list[tuple[float, float, float, float]] = []
    full = evals = 0
    use_eval = evaluations
    prev_delta = math.inf
    seconds_first = 0.0
    later: list[float] = []
    bound = math.inf
    delta = math.inf
    eps_eval = EVAL_SHARE * tolerance * (1.0 - gamma) / gamma
    while True:
        t_sweep = time.perf_counter()
        Ln, Un = np.empty_like(L), np.empty_like(U)
        # flat views (fresh C arrays: a reshape is a view); ``.flat[k0:k1]`` costs 10x more
        Lf, Uf, rf = Ln.reshape(-1), Un.reshape(-1), r.reshape(-1)
        new_sel: dict[int, IntArray] = {}
        stencils = _Stencils(npts)
        done = 0
        for sb in engine.run_sweep(game, Rb, Rr, L, np.ascontiguousarray(-U.T), blocks, sel,
                                   None):  # fmt: skip
            k0, k1, ch = sb.k0, sb.k1, sb.choices
            Lf[k0:k1] = discounted(rf[k0:k1], gamma, ch.v)
            Uf[k0:k1] = discounted(rf[k0:k1], gamma, ch.w, -1.0)
            new_sel[k0] = ch.codes()
            stencils.put(sb)
            done += k1 - k0
            if full == 0:
                release_freed_memory()
                if progress is not None:
                    progress("iteration 1 (reachable sets)", done, npts)
        full += 1
        delta = max(float(np.abs(Ln - L).max()), float(np.abs(Un - U).max()))
        scale = max(float(np.abs(Ln).max()), float(np.abs(Un).max()))
        bound = (gamma * delta + rounding(game, scale)) / (1.0 - gamma)
        changed = (
            1.0 if sel is None
            else sum(int(np.count_nonzero(new_sel[k] != sel[k])) for k in new_sel) / (2 * npts)
        )  # fmt: skip
        L, U, sel = Ln, Un, new_sel
        seconds = time.perf_counter() - t_sweep
        if full == 1:
            seconds_first = seconds
        else:
            later.append(seconds)
        history.append((float(full + evals), delta, bound, seconds))
        if progress is not None:
            need = full + _more(bound, tolerance, gamma)
            progress(f"iteration {full}: error bound {bound:.1e}", full, max(need, full))
        if bound <= tolerance:
            break
        if full >= limit:
            _not_converged(history, full, evals, delta, rounding(game, scale), tolerance, gamma,
                           least_tolerance(game, r_scale))  # fmt: skip
        if use_eval and delta > prev_delta:
            use_eval = False  # the last evaluation round did not help: plain value iteration
        prev_delta = delta
        if use_eval and changed <= SETTLED:
            L, U, m = _evaluation_round(L, U, r, gamma, stencils, eps_eval, delta, limit)
            evals += m
        release_freed_memory()
    pol: dict[str, PolicyTable] = {}
    if policies != "none":
        pol = _final_policies(game, engine, Rb, Rr, L, U, blocks, sel, policies)
    release = getattr(engine, "release", None)
    if release is not None:
        release()
    conv = Convergence(
        iterations=full,
        evaluations=evals,
        residual=delta,
        error_bound=bound,
        tolerance=float(tolerance),
        max_iterations=int(limit),
        history=np.array(history, dtype=np.float64).reshape(-1, 4),
        seconds_first=seconds_first,
        seconds_later=max(later) if later else 0.0,
    )
    return new_solution(game, Rb, Rr, (grid_b, grid_r), (L, U), pol,
                        time.perf_counter() - start, engine.describe(), policies,
                        stationary=True, discount=gamma, convergence=conv)  # fmt: skip


def _stalled(
    history: list[tuple[float, float, float, float]], delta: float, eps: float, gamma: float
) -> bool:
    """The bound has stalled at the float64 floor: the last full sweep's residual is at
    rounding level and its bound no smaller than an earlier one. Each sweep errs by at most
    ``eps / 2`` (:func:`rounding` counts every rounding twice), so consecutive changes satisfy
    only ``delta' <= gamma delta + eps``, whose fixed point is ``eps / (1 - gamma)``: at or
    below it the iteration can no longer be relied on to decrease the residual, and when the
    bound has indeed stopped decreasing, more iterations will not help."""
    if delta > eps / (1.0 - gamma) or len(history) < 2:
        return False
    return history[-1][2] >= min(h[2] for h in history[:-1])


def _not_converged(
    history: list[tuple[float, float, float, float]], full: int, evals: int, delta: float,
    eps: float, tolerance: float, gamma: float, least: float,
) -> NoReturn:  # fmt: skip
    """Raise the UserError of a solve that stops at ``--max-iterations`` without meeting the
    tolerance: stalled at the float64 floor (:func:`_stalled`: more iterations cannot help;
    a tolerance at least the smallest bound reached, and at least ``least``
    (:func:`least_tolerance`), can be certified), or still converging (more would do)."""
    bound = history[-1][2]
    done = f"after {full} iterations ({evals} evaluation sweeps)"
    if _stalled(history, delta, eps, gamma):
        best = min(h[2] for h in history)
        raise UserError(
            f"solve: not converged {done}: the error bound has stalled at the float64 floor "
            f"({best:.3g} at best, > --tolerance {echo_number(tolerance)}): the residual "
            f"{delta:.3g} is at rounding level, where the iterations can no longer decrease "
            f"it, so more of them will not help; use --tolerance {_round_up(max(best, least))} "
            "or larger (the smallest this solve can certify)"
        )
    more = _more(bound, tolerance, gamma)
    raise UserError(
        f"solve: not converged {done}: error bound {bound:.3g} > --tolerance "
        f"{echo_number(tolerance)}; raise --max-iterations (about {full + more} would do) or "
        "--tolerance"
    )


def _round_up(x: float) -> str:
    """``x > 0`` rounded up to two significant digits, as text (``3.41e-12`` -> ``3.5e-12``):
    a tolerance that is at least ``x``."""
    e = math.floor(math.log10(x)) - 1
    m = math.ceil(x / 10.0**e)
    while float(f"{m}e{e}") < x:  # the division rounded down past an integer
        m += 1
    return f"{float(f'{m}e{e}'):.2g}"


def _more(bound: float, tolerance: float, gamma: float) -> int:
    """Plain sweeps that take ``bound`` to ``tolerance`` at the contraction rate ``gamma``."""
    if bound <= tolerance:
        return 0
    return math.ceil(math.log(tolerance / bound) / math.log(gamma))


class _Stencils:
    """The stencils of one full sweep's choices over all joint points (both passes), kept as
    the blocks returned them (a local sweep's blocks compute theirs only now) and joined into
    whole-grid arrays only when an evaluation round asks for them (most full sweeps are
    followed by none)."""

    def __init__(self, npts: int) -> None:
        self.npts = npts
        self.parts: list[SweepBlock] = []
        self.joined: dict[str, list[np.ndarray]] = {}

    def put(self, sb: SweepBlock) -> None:
        self.parts.append(sb)

    def of(self, which: str) -> tuple[IntArray, FloatArray, IntArray, FloatArray]:
        if which not in self.joined:
            side = 0 if which == "lower" else 1
            arrs: list[np.ndarray] = []
            for sb in self.parts:
                src = sb.stencils()[side]
                if not arrs:
                    arrs = [np.empty((self.npts, *x.shape[1:]), x.dtype) for x in src]
                for dst, x in zip(arrs, src, strict=True):
                    dst[sb.k0 : sb.k1] = x
            self.joined[which] = arrs
        a = self.joined[which]
        return a[0], a[1], a[2], a[3]


def _evaluation_round(
    L: FloatArray, U: FloatArray, r: FloatArray, gamma: float, st: _Stencils, eps: float,
    delta: float, limit: int,
) -> tuple[FloatArray, FloatArray, int]:  # fmt: skip
    """Evaluation sweeps with the choices held fixed until they change the tables by at most
    ``eps`` (at most as many as plain sweeps would need from ``delta``, and ``limit``)."""
    most = min(limit, _more(delta, eps, gamma) + 1)
    low, up = st.of("lower"), st.of("upper")
    Lf, Uf = np.ascontiguousarray(L).ravel().copy(), np.ascontiguousarray(U).ravel().copy()
    m = _evaluation_kernel(Lf, Uf, L.shape[1], r.ravel(), float(gamma), *low, *up, float(eps),
                           int(most))  # fmt: skip
    return Lf.reshape(L.shape), Uf.reshape(U.shape), int(m)


def _final_policies(
    game: CompiledGame, engine: Engine, Rb: int | tuple[int, ...], Rr: int | tuple[int, ...],
    L: FloatArray, U: FloatArray, blocks: list[tuple[int, int]],
    sel: dict[int, IntArray] | None, policies: str,
) -> dict[str, PolicyTable]:  # fmt: skip
    """The four coordination policies of the max-min on the stored tables (one more pass)."""
    grid_b, grid_r = _grids(game, Rb, Rr)
    Gm, Gn = grid_b.shape[0], grid_r.shape[0]
    npts = Gm * Gn
    pol: dict[str, PolicyTable] = {}
    for name, team in zip(POLICY_NAMES, (game.blue, game.red, game.red, game.blue), strict=True):
        local = None
        if policies == "full":
            local = np.empty((Gm, Gn, team.n_states, team.n_actions))
        pol[name] = PolicyTable(target=np.empty((Gm, Gn, team.n_states)), local=local)
    for sb in engine.run_sweep(game, Rb, Rr, L, np.ascontiguousarray(-U.T), blocks, sel,
                               policies):  # fmt: skip
        k0, k1 = sb.k0, sb.k1
        for name, tg in sb.targets.items():
            pol[name].target.reshape(npts, -1)[k0:k1] = tg
        for name, loc in sb.locals.items():
            table = pol[name].local
            assert table is not None
            table.reshape(npts, *loc.shape[1:])[k0:k1] = loc
        release_freed_memory()
    return pol
