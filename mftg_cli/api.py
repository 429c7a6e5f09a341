"""The Python API: what each ``mftg`` command runs, as plain functions for scripts and notebooks.

``import mftg_cli as mftg`` re-exports everything in :data:`__all__` (lazily, so the console
script starts fast). Shapes, in the paper's symbols: ``X``/``Y`` Blue's/Red's states, ``U``/``V``
their actions, ``T`` the horizon, ``G_mu``/``G_nu`` the grid points of each team's simplex grid.
Wherever an array is expected a list is accepted too (``mu=[0.96, 0.04]``), and wherever a mean
field is expected a mapping ``{state: probability}`` too (unnamed states get 0).

Errors: a problem with the input (a game file, an argument out of range or of the wrong type, a
solution paired with another game, a damaged results file) raises
:class:`~mftg_cli.errors.UserError` (the CLI's exit 2) whose ``problems`` are one line each;
work that would not fit the memory limit raises :class:`~mftg_cli.errors.ResourceError`, a
``UserError`` too. Whole numbers (populations, episodes, resolutions, ``t``) must be whole:
``n=2.5`` is refused, not truncated.

Every function that takes a game and a solution checks that the solution was solved from that
game (the sha256 of the game text the solution embeds, and the tables' shapes), so numbers are
never computed from one game's tables and another game's kernels.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeGuard

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .arrays import FloatArray
from .errors import UserError

if TYPE_CHECKING:
    from .certificates import Certificate
    from .coordinator.solution import Solution
    from .coordinator.solver import Step
    from .finite.gap import GapReport
    from .finite.rollouts import EvalResult
    from .finite.strategies import Strategy
    from .finite.value import FiniteValue
    from .game.compiled import CompiledGame, Team
    from .learned.solution import LearnedSolution
    from .linear_quadratic.model import LQGame
    from .linear_quadratic.riccati import LinearStrategy, LQSolution
    from .linear_quadratic.study import LQEvaluation, LQFiniteValue
    from .plots.common import FigureData
    from .runtime.sweep import SweepReport


__all__ = [
    "ReachableSet",
    "certify",
    "compile_game",
    "evaluate",
    "finite_value",
    "gap_study",
    "learn",
    "load_game",
    "local_policy",
    "one_step",
    "plot",
    "plot_data",
    "reachable_set",
    "read_solution",
    "solve",
    "sweep",
    "trajectory",
    "value_at",
    "write_solution",
]

#: a mean field: a probability vector ``(S,)`` or ``{state: probability}``; for a team of
#: sub-populations a block vector (each sub-population's block sums to 1), ``{state: p}`` over
#: all its states, or ``{subpopulation: {state: p}}``
MeanField = ArrayLike | Mapping[str, float] | Mapping[str, Mapping[str, float]]
#: a team's agents: ``N``, or for a team of sub-populations ``{name: agents}`` (or a list in
#: the order written)
Agents = int | Mapping[str, int] | Sequence[int]
#: both teams' agents: ``N`` (``N1 = round(rho N)``, ``N2 = N - N1``) or ``{"blue": Agents,
#: "red": Agents}``
Population = int | Mapping[str, Agents]
#: a team strategy: a spec (``"maxmin"``, ``"policy:FILE"``, ...), a Strategy, a policy as a
#: mapping (the policy file's content: ``{state: {action: p}}`` or per ``t``), or a callable
#: ``(t, mu, nu) -> {state: {action: p}}`` (or an ``(S, A)`` array)
StrategyLike = Any


def load_game(path: str | Path) -> CompiledGame | LQGame:
    """Read, validate and compile a game file (``docs/game-format.md``).

    Returns a :class:`~mftg_cli.game.compiled.CompiledGame`: vectorized kernels
    ``game.blue_kernel(t, mu, nu): (B, X, U, X')``, ``game.red_kernel: (B, Y, V, Y')`` and
    reward ``game.reward(t, mu, nu): (B,)`` for a batch ``mu: (B, X)``, ``nu: (B, Y)``; for a
    game of linear-quadratic teams (a ``linear_quadratic:`` key) an
    :class:`~mftg_cli.linear_quadratic.model.LQGame` (its matrices, per team ``blue``/``red``:
    ``A, A_mean, B, coupling, noise, mean0, cov0, Q, R, QT``; ``M``, ``MT``), which
    :func:`solve`, :func:`evaluate`, :func:`gap_study` and :func:`plot` take too.
    Raises :class:`~mftg_cli.errors.GameError` listing every problem, one line each.
    """
    from .game.compile import compile_game as _compile
    from .game.yamlload import read_text
    from .linear_quadratic.model import is_lq, load_lq

    if not isinstance(path, str | Path):
        raise UserError(f"path: expected the path of a game file (str or Path), not {_what(path)}")
    text = read_text(Path(path), "game file")
    return load_lq(text, str(path)) if is_lq(text) else _compile(text, str(path))


def compile_game(text: str, path: str = "<string>") -> CompiledGame:
    """Compile the text of a game file (``path`` only names it in messages)."""
    from .game.compile import compile_game as _compile

    if not isinstance(text, str):
        raise UserError(f"text: expected the text of a game file (str), not {_what(text)}")
    return _compile(text, path)


def solve(
    game: CompiledGame | LQGame | str | Path,
    resolution: int | Mapping[str, int | Mapping[str, int]] | None = None,
    *,
    blue_resolution: int | Mapping[str, int] | None = None,
    red_resolution: int | Mapping[str, int] | None = None,
    max_memory: int | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    tolerance: float | None = None,
    max_iterations: int | None = None,
) -> Solution | LQSolution:
    """Lower (max-min) and upper (min-max) value tables and the coordination policies.

    ``game``: a compiled game or the path of a game file. ``resolution`` (both teams) or
    ``blue_resolution``/``red_resolution``; default the file's ``solver.resolution``, else 100
    for two states, 20 for three, 8 for four, 4 beyond (as ``mftg solve``). A team of several
    sub-populations takes one resolution per sub-population by name, e.g.
    ``blue_resolution={"A": 10, "B": 20}`` or ``resolution={"blue": {"A": 10, "B": 20},
    "red": 5}`` (one not named: the file's, else the default); its grid is the product of theirs
    and ``sol.resolutions_blue`` lists them. ``max_memory``
    (bytes, default 80% of the free memory): a solve estimated above it raises ResourceError
    before anything large is allocated. ``progress(stage, done, total)`` is called as grid
    points are finished.

    The :class:`~mftg_cli.coordinator.solution.Solution` holds ``grid_blue: (G_mu, X)``,
    ``grid_red: (G_nu, Y)``, ``lower, upper: (T+1, G_mu, G_nu)`` and ``policies[name]`` with
    ``.target: (T, G_mu, G_nu, S)`` and ``.local: (T, G_mu, G_nu, S, A)`` for ``name`` in
    ``blue_maxmin, red_maxmin_reply, red_minmax, blue_minmax_reply``.

    A game with ``horizon: infinite`` (discounted, stationary) gives the same fields without the
    ``t`` axis: ``lower, upper: (G_mu, G_nu)``, ``.target: (G_mu, G_nu, S)``, ``.local:
    (G_mu, G_nu, S, A)``, ``sol.stationary`` True, and ``sol.convergence`` (``iterations``,
    ``residual``, ``error_bound``, ``history``): the fixed point is certified to within
    ``error_bound <= tolerance`` (default 1e-9) in at most ``max_iterations`` full sweeps.
    ``sol.value_table(kind, t)`` reads ``J_t`` of either kind.

    A linear-quadratic game (an :class:`~mftg_cli.linear_quadratic.model.LQGame` or its file)
    is solved in closed form (Riccati equations; no resolution, memory limit, tolerance or
    iterations to give): an :class:`~mftg_cli.linear_quadratic.riccati.LQSolution` with
    ``value`` (= ``lower_value`` = ``upper_value``), the mean-field strategies ``sol.blue``
    (``K: (T, p1, n1)``, ``L: (T, p1, d)``) and ``sol.red`` (``K``: Red's ``G``, ``L``: its
    ``H``), the Riccati matrices ``P: (T+1, d, d)``, ``P1``, ``c1``, ``P2``, ``c2`` (a leading
    axis of 1 for ``horizon: infinite``, with ``residual`` and ``iterations``).
    """
    lq = _lq_game(game)
    if lq is not None:
        from .linear_quadratic.riccati import solve as _lq_solve

        _no_lq_options(resolution=resolution, blue_resolution=blue_resolution,
                       red_resolution=red_resolution, max_memory=max_memory,
                       tolerance=tolerance, max_iterations=max_iterations)  # fmt: skip
        lq_sol = _lq_solve(lq)
        if progress is not None:
            progress("riccati", 1, 1)
        return lq_sol
    from .coordinator.solver import check_memory
    from .coordinator.solver import solve as _solve
    from .runtime.jobs import resolve_team_resolutions, stationary_options

    g = _game(game)
    rb, rr = resolve_team_resolutions(
        g, _resolution_arg(resolution, "resolution"),
        _resolution_arg(blue_resolution, "blue_resolution"),
        _resolution_arg(red_resolution, "red_resolution"),
    )  # fmt: skip
    tol = None if tolerance is None else _float(tolerance, "tolerance")
    tol, limit, _ = stationary_options(
        g, tol, _int_or_none(max_iterations, "max_iterations", 1), None
    )
    check_memory(g, rb, rr, _bytes(max_memory))
    sol = _solve(g, rb, rr, progress=progress, tolerance=tol, max_iterations=limit)
    sol.cache["game"] = g
    return sol


def write_solution(sol: Solution | LQSolution | LearnedSolution, path: str | Path,
                   game: CompiledGame | LQGame | None = None) -> Path:  # fmt: skip
    """Write ``sol`` to an HDF5 results file, atomically (the schema: docs/results-file.md).

    ``game`` defaults to the game the solution was solved from (its text is embedded in
    ``sol.game_yaml``); a ``game`` given must be that game. Returns the path written. An
    :class:`~mftg_cli.linear_quadratic.riccati.LQSolution` gives a file of kind
    ``linear-quadratic``, a :class:`~mftg_cli.learned.solution.LearnedSolution` one of kind
    ``learned``.
    """
    from .linear_quadratic.riccati import LQSolution
    from .runtime.results_file import write_lq_solution
    from .runtime.results_file import write_solution as _write

    if isinstance(sol, LQSolution):
        g_lq = _lq_pair(game, sol)
        return write_lq_solution(sol, g_lq, Path(_path(path, "path")),
                                 {"game_path": g_lq.path})  # fmt: skip
    if _is_learned(sol):
        from .runtime.results_file import write_learned_solution

        g_l = compile_game(sol.game_yaml, "<solution>") if game is None else _game(game)
        _check_pair(g_l, sol)
        return write_learned_solution(sol, g_l, Path(_path(path, "path")))
    grid = _solution(sol)
    if game is None:
        g = _game_of(grid)
    else:
        g = _game(game)
        _check_pair(g, grid)
    options = {
        "resolution_blue": grid.resolution_blue,
        "resolution_red": grid.resolution_red,
        "game_path": g.source_path,
    }
    return _write(grid, g, Path(_path(path, "path")), options=options)


def read_solution(
    path: str | Path,
) -> (
    tuple[Solution, CompiledGame] | tuple[LQSolution, LQGame] | tuple[LearnedSolution, CompiledGame]
):
    """``(solution, game)`` from a results file; the game is compiled from the embedded text
    (a file of kind ``linear-quadratic``: ``(LQSolution, LQGame)``, every table checked against
    the embedded game's solution; of kind ``learned``: ``(LearnedSolution, CompiledGame)``,
    the trained networks of :func:`learn`)."""
    from .runtime.results_file import (
        is_learned_results,
        is_lq_results,
        read_learned_solution,
        read_lq_solution,
    )
    from .runtime.results_file import read_solution as _read

    p = Path(_path(path, "path"))
    if is_lq_results(p):
        return read_lq_solution(p)
    if is_learned_results(p):
        return read_learned_solution(p)
    sol, game = _read(p)
    sol.cache["game"] = game
    return sol, game


def one_step(
    game: CompiledGame,
    sol: Solution,
    t: int,
    mu: MeanField,
    nu: MeanField,
    kind: str = "lower",
) -> Step:
    """The one-step max-min (``kind="lower"``) or min-max (``"upper"``) at an exact pair.

    ``mu: (X,)``, ``nu: (Y,)`` are any points of the simplices (not only grid points),
    ``t in 0..T-1``; the stored ``J_{t+1}`` is interpolated at off-grid candidates. Returns a
    :class:`~mftg_cli.coordinator.solver.Step`: ``value`` (``r_t(mu, nu)`` plus the max-min or
    min-max), ``blue_target: (X,)``, ``red_target: (Y,)``, ``blue_local: (X, U)``,
    ``red_local: (Y, V)``. Lower: Blue's max-min target and Red's reply; upper: Red's min-max
    target and Blue's reply.
    """
    from .coordinator.solver import one_step as _one_step

    g = _game(game)
    _check_pair(g, sol)
    m = _mean_field(mu, g.blue, "mu")
    n = _mean_field(nu, g.red, "nu")
    _kind(kind)
    return _one_step(g, sol, _time(t, g.horizon, decision=True), m, n, kind)


def trajectory(
    game: CompiledGame,
    sol: Solution,
    mu0: MeanField | None = None,
    nu0: MeanField | None = None,
    kind: str = "lower",
    steps: int | None = None,
) -> list[dict[str, object]]:
    """The max-min (``kind="lower"``) or min-max (``"upper"``) trajectory from ``(mu0, nu0)``
    (default the game's initial mean fields): a list of ``{t, mu, nu, value, blue_local,
    red_local}`` for ``t = 0..T`` (the last step has no local policies); for a stationary
    solution the first ``steps`` decisions (default 10) and where they lead."""
    from .coordinator.solver import trajectory as _trajectory

    g = _game(game)
    _check_pair(g, sol)
    _kind(kind)
    m = _initial(mu0, g.blue, "mu0")
    n = _initial(nu0, g.red, "nu0")
    k = _int_or_none(steps, "steps", 1)
    if k is not None and g.horizon is not None:
        raise UserError(f"steps: only for an infinite horizon ({g.name} has T = {g.horizon})")
    return _trajectory(g, sol, m, n, kind, k)


def value_at(
    sol: Solution, t: int, mu: MeanField, nu: MeanField, kind: str = "lower"
) -> float:
    """The ``kind`` (``"lower"`` or ``"upper"``) value table at ``t in 0..T`` (any ``t >= 0``
    for a stationary solution: its one table) and any pair
    ``mu: (X,)``, ``nu: (Y,)``, by the solver's own interpolation: the tensor product of each
    team's barycentric interpolation on the Freudenthal/Kuhn triangulation of its grid (linear
    between neighbouring grid points for two states, so bilinear on the pair; exact at grid
    points). This is how the solver values ``J_{t+1}`` at off-grid candidates."""
    from .coordinator.product import product_kuhn

    _solution(sol)
    _kind(kind)
    game = _game_of(sol)
    m = _mean_field(mu, game.blue, "mu")
    n = _mean_field(nu, game.red, "nu")
    table = sol.value_table(kind, _time(t, sol.horizon))
    # (1, K) grid indices and weights; a team of sub-populations: the tensor product of theirs
    im, wm = product_kuhn(m[None], game.blue, sol.team_resolution("blue"))
    jn, wn = product_kuhn(n[None], game.red, sol.team_resolution("red"))
    # Shape: table[im][:, jn] is (K_mu, K_nu); weights sum to 1 on each side
    return float(wm[0] @ table[np.ix_(im[0], jn[0])] @ wn[0])


@dataclass(frozen=True)
class ReachableSet:
    """A team's reachable set at ``(t, mu, nu)``, as the solver forms it (paper: "Reachable
    Sets": the convex hull of the next mean fields ``mu F(pi)`` of the pure local policies).

    ``team``: ``"blue"`` or ``"red"``; ``t``; ``vertices: (k, S)`` the set's extreme points (the
    solver's order); ``grid_candidates: (K, S)`` the grid points within 1e-9 of the set, in grid
    order, at ``resolution``; ``candidates: (K + k, S)`` both, the order of the tie rule.
    :meth:`contains` tests points. A team of sub-populations: an agent stays in its
    sub-population, so the set is the product of theirs (``factors``: one ReachableSet per
    sub-population, in its own states, ``population`` its name, ``resolution`` its own);
    ``vertices`` and ``grid_candidates`` are then the tuples (block vectors, the first
    sub-population slowest), ``candidates`` every tuple of one candidate each in the solver's
    tie-rule order (grid tuples first, by product-grid index; then the others in lexicographic
    order of their positions, the product taken two factors at a time) and ``resolution`` the
    team's largest.
    """

    team: str
    t: int
    resolution: int
    vertices: FloatArray
    grid_candidates: FloatArray
    population: str | None = None
    factors: tuple[ReachableSet, ...] = ()

    @property
    def candidates(self) -> FloatArray:
        if not self.factors:
            return np.vstack([self.grid_candidates, self.vertices])
        # (points, is_grid) of the product so far, in the tie rule's order
        pts, grid = _candidates_of(self.factors[0])
        for f in self.factors[1:]:
            q, qg = _candidates_of(f)
            i, j = np.indices((pts.shape[0], q.shape[0])).reshape(2, -1)
            both = grid[i] & qg[j]
            order = np.concatenate([np.flatnonzero(both), np.flatnonzero(~both)])
            pts = np.concatenate([pts[i[order]], q[j[order]]], axis=1)
            grid = both[order]
        return pts

    def contains(self, points: ArrayLike, tol: float = 1e-9) -> NDArray[np.bool_]:
        """Which of ``points: (B, S)`` (or one ``(S,)``: a bool) lie in the set: a convex
        combination of the vertices within ``tol`` (Euclidean, entries summing to 1 included;
        a team of sub-populations: each block in its sub-population's set)."""
        from scipy.optimize import nnls

        p = np.asarray(points, dtype=np.float64)
        one = p.ndim == 1
        p = np.atleast_2d(p)
        S = self.vertices.shape[1]
        if p.shape[1] != S:
            raise UserError(f"points: expected {S} coordinates per point, got shape {p.shape}")
        if self.factors:
            out = np.ones(p.shape[0], dtype=bool)
            s0 = 0
            for f in self.factors:
                k = f.vertices.shape[1]
                out &= np.atleast_1d(f.contains(p[:, s0 : s0 + k], tol))
                s0 += k
            return out[0] if one else out
        # min ||[V^T; 1] lam - [p; 1]|| over lam >= 0: zero exactly for points of the hull
        A = np.vstack([self.vertices.T, np.ones(self.vertices.shape[0])])
        out = np.array([nnls(A, np.append(q, 1.0))[1] <= tol for q in p])
        return out[0] if one else out

    def __repr__(self) -> str:
        k, c = self.vertices.shape[0], self.grid_candidates.shape[0]
        who = self.team if self.population is None else f"{self.team}.{self.population}"
        parts = f" ({len(self.factors)} sub-populations)" if self.factors else ""
        return f"<ReachableSet {who} t={self.t}: {k} vertices, {c} grid candidates " \
               f"at R={self.resolution}{parts}>"


def _candidates_of(r: ReachableSet) -> tuple[FloatArray, NDArray[np.bool_]]:
    """A factor's candidates in its order (grid points, then vertices) and which are grid."""
    g, v = r.grid_candidates.shape[0], r.vertices.shape[0]
    return r.candidates, np.arange(g + v) < g


def _tuples(parts: Sequence[FloatArray]) -> FloatArray:
    """Every tuple of one row per array, the first slowest, as block vectors."""
    out = parts[0]
    for q in parts[1:]:
        i, j = np.indices((out.shape[0], q.shape[0])).reshape(2, -1)
        out = np.concatenate([out[i], q[j]], axis=1)
    return out


def reachable_set(
    game: CompiledGame,
    team: str,
    t: int,
    mu: MeanField,
    nu: MeanField,
    *,
    resolution: int | Mapping[str, int] | None = None,
    sol: Solution | None = None,
) -> ReachableSet:
    """``team``'s (``"blue"``/``"red"``) reachable set from ``(mu, nu)`` at ``t in 0..T-1``.

    Grid candidates are on the grid of ``resolution`` (default: ``sol``'s resolution for that
    team when a solution is given, else the game's default as in :func:`solve`; a team of
    sub-populations takes one per sub-population by name, ``{"fast": 40, "slow": 20}``). A team
    of sub-populations: ``mu``/``nu`` block vectors (each sub-population's block sums to 1) and
    the set the product of theirs (:class:`ReachableSet`'s ``factors``). Example 1 from
    ``mu0 = [0.96, 0.04]``, ``nu0 = [0.04, 0.96]``: Blue's set spans ``mu(x1)`` in
    ``[0.4172, 0.776]`` (the paper's first max-min move and Blue's reply).
    """
    from .coordinator import product
    from .coordinator.reachable import candidate_mask, reachable_sets
    from .coordinator.simplex import simplex_grid
    from .runtime.jobs import resolve_team_resolutions

    g = _game(game)
    if team not in ("blue", "red"):
        raise UserError(f"team: must be 'blue' or 'red', not {team!r}")
    tm = g.blue if team == "blue" else g.red
    m = _mean_field(mu, g.blue, "mu")
    n = _mean_field(nu, g.red, "nu")
    tt = _time(t, g.horizon, decision=True)
    if sol is not None:
        _check_pair(g, sol)
        Rt = sol.team_resolution(team)
    else:
        arg = _resolution_arg(resolution, "resolution")
        rb, rr = resolve_team_resolutions(g, None if arg is None else {team: arg}, None, None)
        Rt = rb if team == "blue" else rr
    own = m if team == "blue" else n
    parts = []
    for k, (pop, R) in enumerate(zip(tm.populations, product.resolutions(tm, Rt), strict=True)):
        if tm.is_product:  # each sub-population's own kernel, at everyone's mean fields
            P = g.block_kernel(tm, k, tt, m[None], n[None], check=True)  # (1, S_p, A_p, S_p)
        else:
            P = g.kernel(tm, tt, m[None], n[None], check=True)  # (1, S, A, S')
        sets = reachable_sets(P, own[pop.states][None], tm.population_available(k), R)
        grid = simplex_grid(pop.n_states, R)
        verts = np.array(sets.vertices[0, : int(sets.n_vertices[0])])
        on_grid = grid[candidate_mask(sets, 0, grid.shape[0])]
        parts.append(ReachableSet(team, tt, R, verts, on_grid,
                                  pop.name if tm.written_populations else None))  # fmt: skip
    if len(parts) == 1 and not tm.written_populations:
        return parts[0]
    verts, cands = _tuples([f.vertices for f in parts]), _tuples([f.grid_candidates for f in parts])
    return ReachableSet(team, tt, product.team_resolution(tm, Rt), verts, cands, None,
                        tuple(parts))  # fmt: skip


def evaluate(
    game: CompiledGame | LQGame,
    sol: Solution | LQSolution | None,
    *,
    n: Population | None = None,
    n1: Agents | None = None,
    n2: Agents | None = None,
    blue: StrategyLike = "maxmin",
    red: StrategyLike = "minmax",
    episodes: int = 10_000,
    seed: int = 0,
    exact: bool = False,
    mu0: MeanField | None = None,
    nu0: MeanField | None = None,
    max_states: int = 20_000,
    max_memory: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> EvalResult | LQEvaluation:
    """What ``mftg evaluate`` runs: the expected return of the finite game.

    Population: ``n`` (``N1 = round(rho N)``, halves up, ``N2 = N - N1``) or both ``n1`` and
    ``n2``. A team of sub-populations splits its agents by the largest remainder of ``share *
    N1`` (ties to the first written), or takes its sizes as a mapping, ``n1={"fast": 3, "slow":
    7}`` (or ``n={"blue": {"fast": 3, "slow": 7}, "red": 6}``); each sub-population needs an
    agent, and the result's ``populations`` names the sizes. Strategies (``blue``/``red``):
    ``maxmin``/``minmax`` (the coordinator's), ``reply``/``response``, ``uniform``,
    ``policy:FILE``, ``best-response``; or a policy given as a plain mapping, what a policy file
    holds (``{"x1": {"u1": 1.0}, "x2": "u2"}``, or per ``t``: ``{0: {...}, "default": {...}}``);
    or a callable ``(t, mu, nu) -> {state: {action: p}}`` (or an ``(S, A)`` array) called at
    every empirical pair with the true step ``t`` (also in an infinite horizon, whose exact
    mode then propagates the law over the steps that matter, ``truncation``, instead of a
    stationary solve; a ``best-response`` to a callable there is refused). Monte Carlo over
    counts with ``episodes`` and ``seed`` (same seed, same numbers), or exactly
    (``exact=True``) over joint count vectors, up to ``max_states`` of them. ``mu0: (X,)``/
    ``nu0: (Y,)`` (or ``{state: probability}``) replace the game's initial mean fields, rounded
    to counts by largest remainder. Returns an
    :class:`~mftg_cli.finite.rollouts.EvalResult` (``mean``, ``stderr``, ``ci95``,
    ``lower_value``, ``upper_value``, ...; ``to_json()`` is the CLI's JSON).

    A linear-quadratic game (``sol`` its :class:`~mftg_cli.linear_quadratic.riccati.LQSolution`,
    or None to solve it): ``n`` or ``n1``/``n2`` whole numbers; strategies ``"mean-field"``
    (or ``"maxmin"``/``"minmax"``, the same), ``"best-response"``, ``"zero"``,
    ``"gains:FILE"`` or a :class:`~mftg_cli.linear_quadratic.riccati.LinearStrategy`; ``exact``
    the expected return from the Gaussian means and covariances (O(T d^3) for any N), else
    Monte Carlo; returns an :class:`~mftg_cli.linear_quadratic.study.LQEvaluation` (``mean``,
    ``stderr``, ``ci95``, ``value``). ``mu0``/``nu0`` and ``max_states`` do not apply.
    """
    from .finite import rollouts

    lq = _lq_game(game)
    if lq is not None:
        return _lq_evaluate(lq, sol, n, n1, n2, blue, red, episodes, seed, exact,
                            mu0=mu0, nu0=nu0, max_memory=max_memory,
                            max_states=None if max_states == 20_000 else max_states)  # fmt: skip
    g = _game(game)
    if sol is not None:
        _check_pair(g, sol)
    assert sol is None or _is_solution(sol) or _is_learned(sol)
    n1, n2 = _population(g, n, n1, n2)
    m = None if mu0 is None else _mean_field(mu0, g.blue, "mu0")
    v = None if nu0 is None else _mean_field(nu0, g.red, "nu0")
    bs = _strategy(blue, "blue", g)
    rs = _strategy(red, "red", g)
    return rollouts.evaluate(
        g, sol, n1, n2, bs, rs, _int(episodes, "episodes", 1), _int(seed, "seed", 0),
        _bool(exact, "exact"), m, v, _int(max_states, "max_states", 1), progress,
        max_memory=_bytes(max_memory),
    )  # fmt: skip


def local_policy(
    game: CompiledGame,
    solution: object,
    team: str,
    t: int,
    mu: MeanField,
    nu: MeanField,
) -> FloatArray:
    """The row-stochastic ``(S, A)`` local policy a coordination strategy plays at ``(t, mu,
    nu)``: for a grid :class:`~mftg_cli.coordinator.solution.Solution`, Blue's max-min strategy
    (``team="blue"``, ``one_step(kind="lower").blue_local`` at the exact pair) or Red's min-max
    (``team="red"``, ``one_step(kind="upper").red_local``); ``solution`` may also be any
    strategy :func:`evaluate` takes (a Strategy, a policy mapping, a callable ``(t, mu, nu) ->
    (S, A)``). ``t in 0..T-1``; ignored by a stationary solution (any ``t >= 0``)."""
    g = _game(game)
    side = _team_name(team)
    strategy = _strategy_of(g, solution, side)
    step = _time(t, g.horizon, decision=True)
    m = _mean_field(mu, g.blue, "mu")
    n = _mean_field(nu, g.red, "nu")
    return np.array(strategy(step, m, n), dtype=np.float64)


def certify(
    game: CompiledGame, strategy: StrategyLike, team: str, *,
    solution: Solution | LearnedSolution | None = None,
    mu0: MeanField | None = None, nu0: MeanField | None = None, method: str = "auto",
    resolution: int | Sequence[int] | None = None, check: bool = True,
    n1: Agents | None = None, n2: Agents | None = None, seed: int = 0, starts: int = 32,
    iterations: int = 200, tolerance: float | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> Certificate:  # fmt: skip
    """What ``mftg certify`` runs for one team: the guaranteed value of ``team``'s strategy,
    its value against the opponent's best response in the coordinator game from ``(mu0, nu0)``
    (default the game's initial pair). ``strategy``: a grid Solution (its own: Blue's max-min,
    Red's min-max), or anything :func:`evaluate` takes (``"maxmin"``/``"minmax"`` with
    ``solution``, ``"uniform"``, ``"policy:FILE"``, a policy mapping, a callable ``(t, mu, nu)
    -> (S, A)``, a Strategy). ``method``: ``"grid"`` (the best response by a DP over the joint
    grid at ``resolution``, R or ``(R_blue, R_red)``, default the file's ``solver.resolution``,
    exact up to the interpolation error it measures at a second resolution unless
    ``check=False``), ``"search"`` (``starts`` multi-start searches of ``iterations`` steps,
    ``seed``: a bound, ``exact=False``) or ``"auto"`` (the grid where it fits); a discounted
    game's grid iterates to ``tolerance`` (default 1e-9, certified). ``n1, n2``: also
    the finite game's certificate (``.finite``), the exact best response over counts. Returns a
    :class:`~mftg_cli.certificates.Certificate` (``guaranteed``, ``exact``, ``method``, ``bound``,
    ``details``; ``to_json()``)."""
    from .certificates import certify_strategy, refuse_best_response
    from .coordinator.solution import Solution
    from .game.kind import DEFAULT_TOLERANCE

    lq = _lq_game(game)
    if lq is not None:  # closed form: the best response is an LQR (linear_quadratic.study)
        from .linear_quadratic.study import certify as _lq_certify

        side = _team_name(team)
        _no_lq_options(mu0=mu0, nu0=nu0, resolution=resolution, tolerance=tolerance)
        if (n1 is None) != (n2 is None):
            raise UserError("n1: give both n1 and n2 for the finite game's certificate, or "
                            "neither")  # fmt: skip
        from .linear_quadratic.riccati import LinearStrategy

        spec = "mean-field" if strategy in ("maxmin", "minmax") else strategy
        if not isinstance(spec, str | LinearStrategy):
            raise UserError(f"strategy: a linear-quadratic game's strategy is a name "
                            f"(mean-field, zero, gains:FILE) or a LinearStrategy, not "
                            f"{_what(spec)}")  # fmt: skip
        blue_spec, red_spec = (spec, None) if side == "blue" else (None, spec)
        rep = _lq_certify(lq, _lq_solution(lq, solution), blue_spec, red_spec,
                          n1=_int_or_none(n1, "n1", 1), n2=_int_or_none(n2, "n2", 1))  # fmt: skip
        cert = rep.blue if side == "blue" else rep.red
        assert cert is not None
        return cert
    g = _game(game)
    side = _team_name(team)
    refuse_best_response(strategy, side)
    if isinstance(strategy, Solution) or _is_learned(strategy):
        solution = strategy
    if solution is not None:
        _check_pair(g, solution)
    strat = _strategy_of(g, strategy, side, solution)
    m = _initial(mu0, g.blue, "mu0")
    v = _initial(nu0, g.red, "nu0")
    if (n1 is None) != (n2 is None):
        raise UserError("n1: give both n1 and n2 for the finite game's certificate, or neither")
    a1, a2 = (None, None) if n1 is None else _population(g, None, n1, n2)
    R: tuple[int, int] | None = None
    if resolution is not None:
        if isinstance(resolution, Sequence) and not isinstance(resolution, str):
            if len(resolution) != 2:
                raise UserError("resolution: expected R or (R_blue, R_red)")
            R = (_int(resolution[0], "resolution", 1), _int(resolution[1], "resolution", 1))
        else:
            r = _int(resolution, "resolution", 1)
            R = (r, r)
    elif isinstance(solution, Solution):
        R = (solution.resolution_blue, solution.resolution_red)
    return certify_strategy(
        g, strat, side, m, v, method=str(method), resolution=R, check=_bool(check, "check"),
        seed=_int(seed, "seed", 0), starts=_int(starts, "starts", 1),
        iterations=_int(iterations, "iterations", 0), n1=a1, n2=a2, progress=progress,
        tolerance=DEFAULT_TOLERANCE if tolerance is None else _float(tolerance, "tolerance"),
    )  # fmt: skip


def learn(
    game: CompiledGame, *, seed: int = 0, iterations: int | None = None,
    budget: float | None = None, certify: bool = True,
    progress: Callable[[int, int, float, float], None] | None = None,
) -> LearnedSolution:  # fmt: skip
    """What ``mftg learn`` runs: train Blue's and Red's coordination strategies by robust
    policy optimization through the mean-field dynamics (:mod:`mftg_cli.learned.training`),
    then (``certify``) certify each from the game's initial pair, stored in
    ``.certificates`` (the JSON of ``mftg certify``). ``iterations`` default sized to the game,
    ``budget`` (seconds) a wall-clock cap (default 600, or 1200 for games of more than 8 states
    in all); the same ``seed`` and ``iterations`` on the same machine give the same weights.
    ``progress(done, total, blue_bound, red_bound)`` after each iteration (the inner best
    responses' values from the initial pair). Returns a
    :class:`~mftg_cli.learned.solution.LearnedSolution`: a strategy for :func:`evaluate`,
    :func:`certify`, :func:`gap_study`, :func:`local_policy`; :func:`write_solution` writes it."""
    from .learned.training import learn as _learn
    from .runtime.learning import certify_learned, learn_options

    g = _game(game)
    for team in (g.blue, g.red):
        if team.initial is None:
            raise UserError(f"{team.name}.initial: learn needs the game's initial mean fields")
    opts = learn_options(g, iterations=_int_or_none(iterations, "iterations", 1),
                         seed=_int(seed, "seed", 0),
                         budget=None if budget is None else _float(budget, "budget"))  # fmt: skip
    sol = _learn(g, opts, progress)
    if _bool(certify, "certify"):
        certify_learned(g, sol)
    return sol


def finite_value(
    game: CompiledGame | str | Path,
    *,
    n: Population | None = None,
    n1: Agents | None = None,
    n2: Agents | None = None,
    mu0: MeanField | None = None,
    nu0: MeanField | None = None,
    max_states: int = 20_000,
    max_memory: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    tolerance: float | None = None,
    max_iterations: int | None = None,
) -> FiniteValue | LQFiniteValue:
    """What ``mftg finite`` runs: the finite game's own value at the initial counts (of a
    linear-quadratic game: ``J^{N*}`` in closed form, a
    :class:`~mftg_cli.linear_quadratic.study.LQFiniteValue`).

    ``game``: a compiled game or a game file's path. Population as in :func:`evaluate` (``n``,
    or ``n1`` and ``n2``; sizes per sub-population as a mapping, ``n1={"fast": 3, "slow": 7}``:
    the result's ``space.teams[0].sizes``); the initial mean fields (the game's, or
    ``mu0``/``nu0``) are rounded to counts by largest remainder (within each sub-population's
    block). By backward induction over the joint count states
    reachable from there: ``pure_lower`` (max over Blue allocations of min over Red's),
    ``value`` (the matrix-game value over mixed allocations, one LP per state) and
    ``pure_upper``; ``pure_lower <= value <= pure_upper``. Returns a
    :class:`~mftg_cli.finite.value.FiniteValue` (``blue_first: (X, U)`` and ``red_first: (Y, V)``
    the optimal first allocations, ``values`` the tables). Raises
    ResourceError with the estimate when it would not fit ``max_states`` or ``max_memory``.
    An infinite horizon (discounted) iterates Shapley's operator to a certified ``tolerance``
    (default 1e-9) within ``max_iterations`` (``error_bound``, ``iterations`` on the result).
    """
    from .finite.teamspace import TeamSpace
    from .finite.value import finite_value as _finite
    from .game.kind import DEFAULT_TOLERANCE

    lq = _lq_game(game)
    if lq is not None:  # J^{N*} in closed form (linear_quadratic.study.finite_value)
        from .linear_quadratic.study import finite_value as _lq_finite
        from .linear_quadratic.study import population

        _no_lq_options(mu0=mu0, nu0=nu0, max_memory=max_memory, tolerance=tolerance,
                       max_iterations=max_iterations)  # fmt: skip
        b1, b2 = population(lq, *(_int_or_none(v, k, 1) for k, v in
                                  (("n", n), ("n1", n1), ("n2", n2))))  # fmt: skip
        return _lq_finite(lq, _lq_solution(lq, None), b1, b2)
    g = _game(game)
    n1, n2 = _population(g, n, n1, n2)
    k0 = TeamSpace.of(g.blue, n1).round(_initial(mu0, g.blue, "mu0"))
    l0 = TeamSpace.of(g.red, n2).round(_initial(nu0, g.red, "nu0"))
    tol = DEFAULT_TOLERANCE if tolerance is None else _float(tolerance, "tolerance")
    return _finite(g, n1, n2, k0, l0, max_states=_int(max_states, "max_states", 1),
                   max_memory=_bytes(max_memory), progress=progress, tolerance=tol,
                   max_iterations=_int_or_none(max_iterations, "max_iterations", 1))  # fmt: skip


def gap_study(
    game: CompiledGame | LQGame,
    sol: Solution | LQSolution,
    ns: Sequence[int] | None = None,
    *,
    side: str = "blue",
    reference: str = "coordinator",
    episodes: int = 10_000,
    seed: int = 0,
    exact_up_to: int = 20_000,
    mu0: MeanField | None = None,
    nu0: MeanField | None = None,
    max_memory: int | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> GapReport:
    """What ``mftg gap`` runs: the suboptimality of the coordinator strategies against ``N``.

    For each total population in ``ns`` (default: 8, 16, 40, 80, 160, 400, 800, or smaller N
    where the exact best response would not fit) the deployed team (``side="blue"``: Blue's
    maxmin; ``"red"``: Red's minmax; ``"both"``) meets its opponents, the exact best response
    included; the worst value is compared with the ``reference``: ``"coordinator"`` (the
    coordinator value at that ``N``'s initial counts) or ``"finite"`` (the finite game's own
    value ``J^{N*}`` where it fits, as ``mftg gap --reference finite``). Values are exact up to
    ``exact_up_to`` joint count states, else Monte Carlo (``episodes``, ``seed``). Returns a
    :class:`~mftg_cli.finite.gap.GapReport` (``rows``, ``rate(side)``: the fitted slope and
    whether it is reliable; ``to_json()`` is the CLI's JSON).

    ``sol`` may also be strategies instead of a solution (issue 29 item 1): one strategy that
    :func:`evaluate` takes (a Python callable ``(t, mu, nu) -> policy``, a policy mapping, a
    Strategy) deployed by ``side``, or ``{"blue": ..., "red": ...}``. Each deployed strategy is
    certified first (:func:`certify`'s defaults, from ``mu0``/``nu0`` or the game's initial
    pair); its certified guarantee is every row's reference (``reference_kind =
    "certificate"``), and it meets the other team's deployed strategy (when given) and the
    exact best response.

    A linear-quadratic game (``sol`` its LQSolution): every value exact, the mean-field
    strategies' and each team's exact best response to the other's mean-field strategy per
    ``N`` (:func:`mftg_cli.linear_quadratic.study.gap_study`; ``reference``, ``episodes``,
    ``seed``, ``exact_up_to``, ``mu0``/``nu0`` and ``max_memory`` do not apply). The best
    response equals the mean-field strategy at every N, so the gap is ``|J^N - V| = O(1/N)``.
    """
    from .finite.gap import REFERENCE_CHOICES
    from .finite.gap import gap_study as _gap

    ns = _ns(ns)
    lq = _lq_game(game)
    if lq is not None:
        from .linear_quadratic.study import gap_study as _lq_gap

        _no_lq_options(mu0=mu0, nu0=nu0, max_memory=max_memory,
                       reference=None if reference == "coordinator" else reference,
                       episodes=None if episodes == 10_000 else episodes, seed=seed or None,
                       exact_up_to=None if exact_up_to == 20_000 else exact_up_to)  # fmt: skip
        return _lq_gap(lq, _lq_solution(lq, sol), ns, side, progress)
    g = _game(game)
    if not (_is_solution(sol) or _is_learned(sol)):  # strategies: each certified, then deployed
        if reference not in REFERENCE_CHOICES:
            raise UserError(f"reference: must be 'coordinator' or 'finite', not {reference!r}")
        m = None if mu0 is None else _mean_field(mu0, g.blue, "mu0")
        v = None if nu0 is None else _mean_field(nu0, g.red, "nu0")
        return _gap(
            g, _deployed_strategies(g, sol, side, m, v), ns, _int(episodes, "episodes", 2),
            _int(seed, "seed", 0), side, _int(exact_up_to, "exact_up_to", 0), m, v,
            progress=progress, max_memory=_bytes(max_memory), reference=reference,
        )  # fmt: skip
    _check_pair(g, sol)
    assert _is_solution(sol) or _is_learned(sol)
    if _is_learned(sol) and not sol.certificates:  # learned without certify: certify now
        from .runtime.learning import certify_learned

        certify_learned(g, sol)
    if reference not in REFERENCE_CHOICES:
        raise UserError(f"reference: must be 'coordinator' or 'finite', not {reference!r}")
    m = None if mu0 is None else _mean_field(mu0, g.blue, "mu0")
    v = None if nu0 is None else _mean_field(nu0, g.red, "nu0")
    return _gap(
        g, sol, ns, _int(episodes, "episodes", 2), _int(seed, "seed", 0), side,
        _int(exact_up_to, "exact_up_to", 0), m, v, progress=progress,
        max_memory=_bytes(max_memory), reference=reference,
    )  # fmt: skip


def _deployed_strategies(
    g: CompiledGame, spec: object, side: str, mu0: FloatArray | None, nu0: FloatArray | None,
) -> Any:  # fmt: skip
    """:func:`gap_study` of strategies (not a solution): ``spec`` one strategy (a callable, a
    policy mapping, a Strategy, a spec string) deployed by ``side``, or ``{"blue": ...,
    "red": ...}``; each certified from ``(mu0, nu0)`` (default the game's initial pair) with
    :func:`certify`'s defaults, its certificate the rows' reference."""
    from .certificates import certify_pair
    from .finite.gap import DeployedStrategies

    if isinstance(spec, Mapping) and spec and set(spec) <= {"blue", "red"}:
        specs = dict(spec)
    elif side in ("blue", "red"):
        specs = {side: spec}
    else:
        raise UserError("side: 'both' needs a strategy per team, {'blue': ..., 'red': ...}, "
                        f"not one {_what(spec)}")  # fmt: skip
    strategies = {s: _strategy_of(g, sp, s) for s, sp in specs.items()}
    m = g.blue.initial if mu0 is None else mu0
    v = g.red.initial if nu0 is None else nu0
    for name, val in (("mu0", m), ("nu0", v)):
        if val is None:
            raise UserError(f"{name}: the game has no initial mean field; give {name}")
    assert m is not None and v is not None
    rep = certify_pair(g, dict(strategies), m, v)
    return DeployedStrategies(strategies, rep.to_json())


def _ns(ns: object) -> list[int] | None:
    """``ns``: None or a list of distinct whole numbers >= 1."""
    if ns is None:
        return None
    if isinstance(ns, str | bytes) or not isinstance(ns, Sequence | np.ndarray):
        raise UserError(f"ns: expected a list of whole numbers, e.g. [8, 16, 40], not "
                        f"{_what(ns)}")  # fmt: skip
    out = [_int(x, "ns", 1) for x in ns]
    if len(set(out)) != len(out):
        raise UserError(f"ns: {out} repeats a population size")
    return out


def _lq_evaluate(
    game: LQGame, sol: object, n: object, n1: object, n2: object, blue: object, red: object,
    episodes: object, seed: object, exact: object, **refused: object,
) -> LQEvaluation:
    """:func:`evaluate` of a linear-quadratic game."""
    from .linear_quadratic.riccati import LinearStrategy
    from .linear_quadratic.study import evaluate as _lq_eval
    from .linear_quadratic.study import population

    _no_lq_options(**refused)
    s = _lq_solution(game, sol)
    a1, a2 = population(game, *(_int_or_none(v, k, 1) for k, v in
                                (("n", n), ("n1", n1), ("n2", n2))))  # fmt: skip
    specs: list[str | LinearStrategy] = []
    for name, spec in (("blue", blue), ("red", red)):
        if not isinstance(spec, str | LinearStrategy):
            raise UserError(f"{name}: expected a strategy name (mean-field, best-response, "
                            f"zero, gains:FILE) or a LinearStrategy, not "
                            f"{_what(spec)}")  # fmt: skip
        specs.append(spec)
    ex = _bool(exact, "exact")
    return _lq_eval(game, s, a1, a2, specs[0], specs[1], _int(episodes, "episodes", 1),
                    _int(seed, "seed", 0), ex)  # fmt: skip


def plot_data(
    source: Solution | LQSolution | str | Path,
    what: str,
    *,
    t: int | Sequence[int] | None = None,
    mu: MeanField | None = None,
    nu: MeanField | None = None,
    slice: str | tuple[str, float] | None = None,
    surface: bool = False,
    n: Sequence[int] | None = None,
    steps: int | None = None,
    over: str | Sequence[str] | None = None,
) -> FigureData:
    """The data behind figure ``what`` without drawing it (``mftg plot --json`` and
    ``--data``): a :class:`~mftg_cli.plots.common.FigureData` whose ``panels[i].arrays`` are the
    numbers drawn (``arrays()`` flattens them, ``write_npz(path)`` saves them). Arguments as
    :func:`plot`."""
    return _figure(source, what, t, mu, nu, slice, surface, n, steps, over)[0]


def plot(
    source: Solution | LQSolution | str | Path,
    what: str,
    *,
    t: int | Sequence[int] | None = None,
    mu: MeanField | None = None,
    nu: MeanField | None = None,
    slice: str | tuple[str, float] | None = None,
    surface: bool = False,
    n: Sequence[int] | None = None,
    steps: int | None = None,
    over: str | Sequence[str] | None = None,
    output: str | Path | None = None,
) -> Any:
    """Figure ``what`` as ``mftg plot`` draws it, returned as a ``matplotlib.figure.Figure`` to
    show, restyle or save (made without pyplot: a notebook displays it, no backend is switched,
    no global figure list grows). The kinds: ``values`` (the lower and upper value tables),
    ``reachable`` (the reachable sets at a pair), ``trajectory`` (the max-min and min-max
    trajectories), ``gap`` (the finite-population suboptimality against N) and ``convergence``
    (a stationary solve's residual and certified bound at each full sweep).

    ``source``: a :class:`~mftg_cli.coordinator.solution.Solution` or a results file's path.
    Options as the CLI's: ``t`` (``values``: times, default all or at most 12 panels;
    ``reachable``: one time, default 0), ``mu``/``nu`` (the pair of ``reachable`` and
    ``trajectory``, default the initial one; ``values``: draw one team's value at the other's
    point), ``slice`` (``"x1=0.7071"`` or ``("x1", 0.7071)``), ``surface`` (3-D surfaces), ``n``
    (``gap``: the populations), ``steps`` (``trajectory`` of a stationary solution: its first
    steps, default 10), ``over`` (``values`` on a slice: one or two states of two-state
    sub-populations or teams, ``"f1,y1"`` or ``["f1", "y1"]``, the rest fixed at ``mu``/``nu``,
    default the initial pair; a game with a team of sub-populations draws one by default, its
    reachable sets and trajectories per sub-population). ``output``: also save it there
    (atomically, format from the extension). The data drawn is ``fig.mftg_data``
    (:func:`plot_data`).

    A linear-quadratic solution (an LQSolution, or its results file) draws ``trajectory`` (the
    team means under the mean-field strategies with each agent's covariance: ellipses for 2-D
    states, bands for 1-D; ``n``: one total population ``[N]``, default the infinite one;
    ``steps`` for ``horizon: infinite``, default 30) or ``gap`` (the LQ gap study over ``n``).
    """
    from .plots.common import save

    data, render = _figure(source, what, t, mu, nu, slice, surface, n, steps, over)
    fig = render()
    fig.mftg_data = data
    if output is not None:
        from .runtime.outputs import check_writable

        out = Path(_path(output, "output"))
        check_writable(out, "output")
        data.file = save(fig, out, notes=data.notes)
    return fig


def sweep(
    game_path: str | Path,
    values: Mapping[str, Sequence[float] | str] | None = None,
    *,
    resolution: Sequence[int] | None = None,
    blue_resolution: Sequence[int] | None = None,
    red_resolution: Sequence[int] | None = None,
    zip_axes: bool = False,
    output: str | Path | None = None,
    jobs: int = 1,
    scheduler: str | None = None,
    force: bool = False,
    max_memory: int | None = None,
) -> SweepReport:
    """What ``mftg sweep`` runs: solve variants of one game file and gather their values.

    ``values`` maps a key (``rho``, ``horizon``, ``define.NAME``, ``blue.initial.x1``, any number
    of the file by its dotted path) to a list of numbers or a ``"START:STOP:COUNT"`` range;
    ``resolution`` (both teams) or ``blue_resolution``/``red_resolution`` are lists. The keys make
    the Cartesian product (``zip_axes=True`` pairs them). Each variant is written as its own game
    and results file under ``output`` (default ``results/sweep-<name>/``), ``sweep.csv`` and
    ``sweep.json`` beside them; variants already solved are skipped unless ``force``. ``jobs``
    local processes, or tasks on the dask scheduler at ``scheduler``. Returns a
    :class:`~mftg_cli.runtime.sweep.SweepReport` whose ``rows`` are the CLI's JSON rows
    (``values``, ``resolution``, ``lower_value``, ``upper_value``, ``status``, ...).
    """
    from .runtime import cluster
    from .runtime.sweep import plan_sweep, run_sweep

    if values is not None and not isinstance(values, Mapping):
        raise UserError(f"values: expected a mapping {{key: [numbers] or 'START:STOP:COUNT'}}, "
                        f"e.g. {{'rho': [0.4, 0.6]}}, not {_what(values)}")  # fmt: skip

    def spec(key: str, v: Sequence[float] | str) -> str:
        if isinstance(v, str):
            return v
        if not isinstance(v, Sequence | np.ndarray) or isinstance(v, bytes):
            raise UserError(f"values[{key!r}]: expected a list of numbers or 'START:STOP:COUNT',"
                            f" not {_what(v)}")  # fmt: skip
        for x in v:
            if isinstance(x, bool) or not isinstance(x, numbers.Real):
                raise UserError(f"values[{key!r}]: {x!r} is not a number")
        return ",".join(repr(float(x)) if not isinstance(x, numbers.Integral) else str(int(x))
                        for x in v)  # fmt: skip

    def res(v: Sequence[int] | None, name: str) -> str | None:
        if v is None:
            return None
        if isinstance(v, str | bytes) or not isinstance(v, Sequence | np.ndarray):
            raise UserError(f"{name}: expected a list of whole numbers, not {_what(v)}")
        return ",".join(str(_int(x, name, 1)) for x in v)

    sets = [f"{k}={spec(k, v)}" for k, v in (values or {}).items()]
    plan = plan_sweep(
        Path(_path(game_path, "game_path")), sets, res(resolution, "resolution"),
        res(blue_resolution, "blue_resolution"), res(red_resolution, "red_resolution"),
        _bool(zip_axes, "zip_axes"), None if output is None else Path(_path(output, "output")),
        yes=True,
    )  # fmt: skip
    n_jobs = _int(jobs, "jobs", 1)
    client = cluster.connect(scheduler) if scheduler is not None else None
    try:
        return run_sweep(plan, n_jobs, client, _bool(force, "force"), _bytes(max_memory))
    finally:
        if client is not None:
            client.close()


# --------------------------------------------------------------------------- linear-quadratic
def _lq_game(game: object) -> LQGame | None:
    """``game`` as an LQGame when it is one, or the path of an LQ game or results file; None
    for everything else (the finite-state checks then report what is wrong)."""
    from .linear_quadratic.model import LQGame

    if isinstance(game, LQGame):
        return game
    if not isinstance(game, str | Path):
        return None
    p = Path(game)
    if _is_results_file(p):
        from .runtime.results_file import is_lq_results, read_lq_solution

        return read_lq_solution(p)[1] if is_lq_results(p) else None
    try:
        head = p.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None  # load_game reports the problem with the path
    from .linear_quadratic.model import is_lq

    if not is_lq(head):
        return None
    loaded = load_game(p)
    assert isinstance(loaded, LQGame)
    return loaded


def _no_lq_options(**given: object) -> None:
    """Refuse the arguments that mean nothing for a linear-quadratic game (given: not None)."""
    bad = [f"{k}: not used for a linear-quadratic game (solved in closed form); leave it out"
           for k, v in given.items() if v is not None]  # fmt: skip
    if bad:
        raise UserError(bad)


def _lq_solution(game: LQGame, sol: object) -> LQSolution:
    """``sol`` checked to be ``game``'s LQSolution (by the game text it was solved from), or
    ``game`` solved when ``sol`` is None."""
    from .linear_quadratic.riccati import LQSolution
    from .linear_quadratic.riccati import solve as _lq_solve

    if sol is None:
        return _lq_solve(game)
    if not isinstance(sol, LQSolution):
        raise UserError(f"sol: expected the LQSolution of the linear-quadratic game (from solve "
                        f"or read_solution), not {_what(sol)}")  # fmt: skip
    _lq_pair(game, sol)
    return sol


def _lq_pair(game: object, sol: LQSolution) -> LQGame:
    """The LQGame ``sol`` was solved from, checked against ``game`` when given (the sha256 of
    their texts, as results files pair them)."""
    from .linear_quadratic.model import LQGame
    from .runtime.results_file import sha256

    mine = sol.game
    if mine is None:
        raise UserError("sol: an LQSolution without its game (make it with solve or "
                        "read_solution)")  # fmt: skip
    if game is None:
        return mine
    if not isinstance(game, LQGame):
        raise UserError(f"game: expected the LQGame the solution was solved from, not "
                        f"{_what(game)}")  # fmt: skip
    if not (game is mine or (bool(game.text) and sha256(game.text) == sha256(mine.text))):
        raise UserError(f"sol: solved from another game ({mine.name}, sha256 "
                        f"{sha256(mine.text)[:12]}...), not {game.name}")  # fmt: skip
    return game


def _lq_figure(sol: LQSolution, what: str, n: object, steps: object, **refused: object
               ) -> tuple[FigureData, Callable[[], Any]]:  # fmt: skip
    """:func:`plot_data`/:func:`plot` of an LQ solution."""
    from .finite.teamspace import split_population
    from .plots.linear_quadratic import lq_figure_for

    _no_lq_options(**refused)
    game = _lq_pair(None, sol)
    ns = _ns(n)
    st = _int_or_none(steps, "steps", 1)
    if what == "trajectory" and ns is not None:
        if len(ns) != 1:
            raise UserError("n: the trajectory figure takes one total population, e.g. [20]")
        n1, n2 = split_population(game.rho, ns[0])
        return lq_figure_for(game, sol, what, n1=n1, n2=n2, steps=st)
    return lq_figure_for(game, sol, what, ns=ns, steps=st)


# --------------------------------------------------------------------------- helpers
def _what(v: object) -> str:
    """A short description of a wrong value for messages: its type and a clipped repr."""
    text = repr(v)
    return f"{type(v).__name__} {text if len(text) <= 40 else text[:37] + '...'}"


def _int(v: object, name: str, minimum: int) -> int:
    """A whole number >= ``minimum``: an int, a numpy integer or a float without fraction;
    anything else (``2.5``, ``"8"``, ``True``) is a UserError, never truncated."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise UserError(f"{name}: expected a whole number, not {_what(v)}")
    if not isinstance(v, numbers.Integral):
        f = float(v)
        if not (math.isfinite(f) and f.is_integer()):
            raise UserError(f"{name}: expected a whole number, not {v!r}")
    value = int(float(v)) if not isinstance(v, numbers.Integral) else int(v)
    if value < minimum:
        raise UserError(f"{name}: must be at least {minimum}, not {value}")
    return value


def _float(v: object, name: str) -> float:
    """A finite number > 0 (``tolerance``), else a UserError naming ``name``."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise UserError(f"{name}: expected a number, not {_what(v)}")
    f = float(v)
    if not (math.isfinite(f) and f > 0):
        raise UserError(f"{name}: must be a number > 0, not {v!r}")
    return f


def _resolution_arg(v: object, name: str) -> int | dict[str, Any] | None:
    """A resolution argument: a whole number >= 1, or a mapping of teams or sub-populations to
    them (``{"A": 10, "B": 20}``, ``{"blue": {...}, "red": 8}``), every number checked."""
    if isinstance(v, Mapping):
        return {str(k): _resolution_arg(x, f"{name}.{k}") for k, x in v.items()}
    return _int_or_none(v, name, 1)


def _int_or_none(v: object, name: str, minimum: int) -> int | None:
    return None if v is None else _int(v, name, minimum)


def _bool(v: object, name: str) -> bool:
    if not isinstance(v, bool | np.bool_):
        raise UserError(f"{name}: expected True or False, not {_what(v)}")
    return bool(v)


def _bytes(v: object) -> int | None:
    """``max_memory``: a number of bytes (``8 * 2**30``) or None (80% of the free memory)."""
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise UserError(f"max_memory: expected a number of bytes, e.g. 8 * 2**30, not {_what(v)}")
    f = float(v)
    if not math.isfinite(f) or f <= 0:
        raise UserError(f"max_memory: must be a positive number of bytes, not {v!r}")
    return int(f)


def _path(v: object, name: str) -> str | Path:
    if not isinstance(v, str | Path):
        raise UserError(f"{name}: expected a path (str or Path), not {_what(v)}")
    return v


def _kind(kind: object) -> None:
    if kind not in ("lower", "upper"):
        raise UserError(f"kind: must be 'lower' or 'upper', not {kind!r}")


def _time(
    t: object, horizon: int | None, *, decision: bool = False, name: str = "t"
) -> int:
    """The one place a time argument is checked: a whole number in ``0..T`` (``0..T-1`` for a
    ``decision`` time, where a step is taken), or any whole number >= 0 for an infinite horizon
    (stationary: every step is the same), else a UserError naming ``name``."""
    if isinstance(t, bool) or not isinstance(t, numbers.Real):
        raise UserError(f"{name}: expected a whole number, not {_what(t)}")
    last = None if horizon is None else (horizon - 1 if decision else horizon)
    span = "0, 1, ..." if last is None else f"0..{last}"
    if not isinstance(t, numbers.Integral) and not float(t).is_integer():
        raise UserError(f"{name}: expected a whole number in {span}, not {t!r}")
    value = int(t) if isinstance(t, numbers.Integral) else int(float(t))
    if value < 0 or (last is not None and value > last):
        raise UserError(f"{name}: must be in {span}, not {t}")
    return value


def _game(game: object) -> CompiledGame:
    from .game.compiled import CompiledGame

    if isinstance(game, CompiledGame):
        return game
    if isinstance(game, str | Path):
        if _is_results_file(Path(game)):  # as `mftg finite RESULT.h5`: the game it embeds
            from .runtime.results_file import read_solution as _read

            return _read(Path(game), load_policies=False)[1]
        loaded = load_game(game)
        if isinstance(loaded, CompiledGame):
            return loaded
        game = loaded
    if _lq_game(game) is not None:
        raise UserError("game: a linear-quadratic game; solve, evaluate, gap_study, plot, "
                        "write_solution and read_solution take it, this function does not")
    raise UserError(f"game: expected a CompiledGame (from load_game or read_solution) or a game "
                    f"file's path, not {_what(game)}")  # fmt: skip


def _is_results_file(path: Path) -> bool:
    try:
        with path.open("rb") as f:
            return f.read(8) == b"\x89HDF\r\n\x1a\n"  # the first bytes of every HDF5 file
    except OSError:
        return False  # load_game reports the problem with the path


def _is_learned(sol: object) -> TypeGuard[LearnedSolution]:
    from .learned.solution import LearnedSolution

    return isinstance(sol, LearnedSolution)


def _is_solution(sol: object) -> TypeGuard[Solution]:
    """A finite-state Solution (what :func:`_check_pair` has already checked)."""
    from .coordinator.solution import Solution

    return isinstance(sol, Solution)


def _solution(sol: object) -> Solution:
    from .coordinator.solution import Solution

    if not isinstance(sol, Solution):
        raise UserError(f"sol: expected a Solution (from solve or read_solution), not "
                        f"{_what(sol)}")  # fmt: skip
    return sol


def _game_of(sol: Solution) -> CompiledGame:
    g = sol.cache.get("game")
    if g is None:
        g = compile_game(sol.game_yaml, "<solution>")
        sol.cache["game"] = g
    return g  # type: ignore[return-value]


def _check_pair(game: CompiledGame, sol: object) -> None:
    """Refuse a solution that was not solved from ``game``: its embedded game text (compared
    by sha256) must be ``game``'s and its tables of ``game``'s shapes (a game built in Python has
    no text: then it must be the very game the solution was solved from)."""
    from .runtime.results_file import sha256

    if _is_learned(sol):
        X, Y = game.blue.n_states, game.red.n_states
        a = sol.arch["blue"]
        if sha256(game.source_text) != sha256(sol.game_yaml) or a.inputs != X + Y:
            raise UserError(f"sol: was not learned from game {game.name!r} (it embeds the game "
                            f"{sol.game_name!r}); pass the game it was learned from, e.g. the "
                            "one read_solution returns with it")  # fmt: skip
        return
    s = _solution(sol)
    if s.cache.get("game") is game:
        return
    mine, theirs = game.source_text, s.game_yaml
    if mine or theirs:
        same = bool(mine) and bool(theirs) and sha256(mine) == sha256(theirs)
    else:  # two games built in Python: only their shapes can be compared
        same = True
    X, Y, T = game.blue.n_states, game.red.n_states, game.horizon
    shapes = (s.grid_blue.shape[1], s.grid_red.shape[1], s.horizon)
    if not same or shapes != (X, Y, T):
        other = s.meta.get("game_name") or getattr(s.cache.get("game"), "name", None) or "?"
        horizon = "infinite" if shapes[2] is None else shapes[2]
        got = f"{shapes[0]} Blue and {shapes[1]} Red states, T = {horizon}"
        raise UserError(
            f"sol: was not solved from game {game.name!r} (it embeds the game {other!r}: "
            f"{'another game text' if not same else got}); pass the game it was solved from, "
            "e.g. the one read_solution returns with it"
        )


def _mean_field(p: object, team: Team, name: str) -> FloatArray:
    """A mean field of ``team`` from an array, a list or ``{state: p}`` (a team of
    sub-populations: a block vector, each sub-population's block summing to 1, or also
    ``{subpopulation: {state: p}}``)."""
    if isinstance(p, Mapping):
        out = np.zeros(team.n_states)
        pops = {q.name: q for q in team.populations} if team.written_populations else {}
        for k, v in p.items():
            if k in pops and isinstance(v, Mapping):  # {subpopulation: {state: p}}
                q = pops[k]
                for st, x in v.items():
                    own = team.states[q.states]
                    if st not in own:
                        raise UserError(f"{name}: {k}.{st}: not a state of sub-population {k} "
                                        f"(states: {', '.join(own)})")  # fmt: skip
                    out[team.index_of_state(st)] = _number(x, f"{name}: {k}.{st}")
                continue
            if k not in team.states:
                raise UserError(f"{name}: {k!r} is not a {team.name} state (states: "
                                f"{', '.join(team.states)})")  # fmt: skip
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                raise UserError(f"{name}: {k}={v!r} is not a number")
            out[team.index_of_state(k)] = float(v)
        return _distribution(out, team, name)
    return _distribution(p, team, name)


def _number(v: object, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise UserError(f"{where}={v!r} is not a number")
    return float(v)


def _distribution(p: object, team: Team, name: str) -> FloatArray:
    """A mean field of ``team``: ``X`` entries >= 0 summing to 1 (a team of sub-populations: on
    each sub-population's block), or a UserError naming ``name``."""
    from .finite.teamspace import block_sums_problem

    size = team.n_states
    if isinstance(p, str | bytes):
        raise UserError(f"{name}: expected {size} probabilities or {{state: p}}, not {_what(p)}")
    try:
        a = np.asarray(p, dtype=np.float64)
    except (TypeError, ValueError):
        raise UserError(f"{name}: not a vector of numbers: {_what(p)}") from None
    if a.shape != (size,):
        raise UserError(f"{name}: expected {size} probabilities, got shape {a.shape}")
    if not team.is_product:
        if not np.all(np.isfinite(a)) or np.any(a < 0) or abs(float(a.sum()) - 1.0) > 1e-9:
            raise UserError(f"{name}: must be >= 0 and sum to 1, not {a.tolist()}")
        return a
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise UserError(f"{name}: must be >= 0, not {a.tolist()}")
    problem = block_sums_problem(team, a)
    if problem is not None:
        raise UserError(f"{name}: {problem}: {a.tolist()}")
    return a


def _initial(p: MeanField | None, team: Team, name: str) -> FloatArray:
    if p is not None:
        return _mean_field(p, team, name)
    if team.initial is None:
        raise UserError(f"{name}: the game file has no {team.name}.initial; give {name}")
    return np.asarray(team.initial, dtype=np.float64)


def _population(
    game: CompiledGame, n: object, n1: object, n2: object
) -> tuple[Any, Any]:
    """Each team's agents: ``n`` (an int, or ``{"blue": ..., "red": ...}``), or ``n1`` and
    ``n2``, each an int or, for a team of sub-populations, ``{name: agents}`` (or a list in
    the order written); whole numbers checked, then every sub-population's size
    (:func:`~mftg_cli.finite.teamspace.resolve_population`)."""
    from .finite.teamspace import resolve_population, split_population

    if n is not None and (n1 is not None or n2 is not None):
        raise UserError("n: give either n or both n1 and n2, not both")
    if n is not None and not isinstance(n, Mapping):
        a1, a2 = split_population(game.rho, _int(n, "n", 1))
        return resolve_population(game, None, a1, a2, ("n", "n", "n"))
    if n is None and (n1 is None or n2 is None):
        raise UserError("n: give the population size: n=N, or n1=N1 and n2=N2")

    def agents(v: object, name: str) -> Any:
        if isinstance(v, Mapping):
            return {str(k): _int(x, f"{name}.{k}", 1) for k, x in v.items()}
        if isinstance(v, Sequence | np.ndarray) and not isinstance(v, str | bytes):
            return tuple(_int(x, f"{name}[{i}]", 1) for i, x in enumerate(v))
        return _int(v, name, 1)

    if isinstance(n, Mapping):
        total = {str(k): agents(v, f"n.{k}") for k, v in n.items()}
        return resolve_population(game, total, None, None, ("n", "n1", "n2"))
    return resolve_population(game, None, agents(n1, "n1"), agents(n2, "n2"), ("n", "n1", "n2"))


def _strategy(spec: StrategyLike, side: str, game: CompiledGame) -> str | Strategy:
    """A strategy spec or Strategy as is; a policy mapping or a callable as a Strategy; else a
    UserError naming ``blue``/``red``."""
    from .finite.strategies import CallableStrategy, FixedStrategy, Strategy, parse_policy

    if isinstance(spec, str | Strategy):
        return spec
    team = game.blue if side == "blue" else game.red
    if isinstance(spec, Mapping):
        pol = parse_policy(dict(spec), team, game.horizon, side)
        # an infinite horizon's policy is one (1, S, A) for every t
        return FixedStrategy(f"policy:{side}", side, pol, stationary=game.horizon is None)
    if callable(spec):
        return CallableStrategy(spec, side, team)
    raise UserError(
        f"{side}: expected a strategy name ('maxmin', 'uniform', 'policy:FILE', ...), a policy "
        f"{{state: {{action: p}}}} or a callable (t, mu, nu) -> policy, not {_what(spec)}"
    )


def _team_name(team: object) -> str:
    if team not in ("blue", "red"):
        raise UserError(f"team: must be 'blue' or 'red', not {_what(team)}")
    return str(team)


def _strategy_of(
    game: CompiledGame, spec: object, side: str,
    solution: Solution | LearnedSolution | None = None,
) -> Strategy:  # fmt: skip
    """A Strategy from a grid Solution (its own coordination strategy), a spec (with
    ``solution`` for the coordinator's), a policy mapping, a callable or a Strategy."""
    from .coordinator.solution import Solution
    from .finite.strategies import make_strategy, solution_strategy

    if isinstance(spec, Solution):
        _check_pair(game, spec)
        return solution_strategy(game, spec, side)
    if _is_learned(spec):
        from .finite.strategies import learned_strategy

        _check_pair(game, spec)
        return learned_strategy(spec, side)
    got = _strategy(spec, side, game)
    if isinstance(got, str):
        if solution is not None:
            _check_pair(game, solution)
        return make_strategy(got, side, game, solution)
    return got


def _figure(
    source: object, what: str, t: object, mu: MeanField | None, nu: MeanField | None,
    slice_: object, surface: object, n: object, steps: object = None, over: object = None,
) -> tuple[FigureData, Callable[[], Any]]:  # fmt: skip
    from .linear_quadratic.riccati import LQSolution
    from .plots.figures import figure_for

    got: tuple[object, object]
    if isinstance(source, str | Path):
        got = read_solution(source)
    else:
        got = (source, source.game) if isinstance(source, LQSolution) else \
            (_solution(source), None)  # fmt: skip
    if isinstance(got[0], LQSolution):
        return _lq_figure(got[0], what, n, steps, t=t, mu=mu, nu=nu, slice=slice_,
                          surface=surface or None, over=over)  # fmt: skip
    sol = _solution(got[0])
    game = _game_of(sol)
    horizon = game.horizon
    ts = None
    if t is not None:
        items = [t] if isinstance(t, numbers.Real) else t
        if not isinstance(items, Sequence | np.ndarray) or isinstance(items, str):
            raise UserError(f"t: expected a whole number or a list of them, not {_what(t)}")
        ts = [_time(x, horizon) for x in items]
    sl = None
    if slice_ is not None:
        if isinstance(slice_, tuple) and len(slice_) == 2:
            sl = f"{slice_[0]}={slice_[1]!r}"
        elif isinstance(slice_, str):
            sl = slice_
        else:
            raise UserError(f"slice: expected 'STATE=LEVEL' or (state, level), not "
                            f"{_what(slice_)}")  # fmt: skip
    ns = None
    if n is not None:
        if isinstance(n, str | bytes) or not isinstance(n, Sequence | np.ndarray):
            raise UserError(f"n: expected a list of whole numbers, not {_what(n)}")
        ns = [_int(x, "n", 1) for x in n]
    m = None if mu is None else _mean_field(mu, game.blue, "mu")
    v = None if nu is None else _mean_field(nu, game.red, "nu")
    ov = None
    if over is not None:
        if isinstance(over, str):
            ov = over
        elif isinstance(over, Sequence) and all(isinstance(x, str) for x in over):
            ov = ",".join(over)
        else:
            raise UserError(f"over: expected state names ('f1,y1' or ['f1', 'y1']), not "
                            f"{_what(over)}")  # fmt: skip
    return figure_for(game, sol, what, t=ts, mu=m, nu=v, slice_=sl,
                      surface=_bool(surface, "surface"), ns=ns,
                      steps=_int_or_none(steps, "steps", 1), cli=False, over=ov)  # fmt: skip
