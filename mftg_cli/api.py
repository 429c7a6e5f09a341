"""The Python API: what each ``mftg`` command runs, as plain functions for scripts and notebooks.

``import mftg_cli as mftg`` re-exports everything in :data:`__all__` (lazily, so the console
script starts fast). Shapes, in the paper's symbols: ``X``/``Y`` Blue's/Red's states, ``U``/``V``
their actions, ``T`` the horizon, ``G_mu``/``G_nu`` the grid points of each team's simplex grid.
Wherever an array is expected a list is accepted too (``mu=[0.96, 0.04]``).

Errors: a problem with the input (a game file, an argument out of range, a damaged results
file) raises :class:`~mftg_cli.errors.UserError` (the CLI's exit 2) whose ``problems`` are one
line each; work that would not fit the memory limit raises
:class:`~mftg_cli.errors.ResourceError`, a ``UserError`` too.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .errors import UserError

if TYPE_CHECKING:
    from .coordinator.solution import Solution
    from .coordinator.solver import Step
    from .finite.gap import GapReport
    from .finite.rollouts import EvalResult
    from .finite.strategies import Strategy
    from .finite.value import FiniteValue
    from .game.compiled import CompiledGame
    from .runtime.sweep import SweepReport

__all__ = [
    "compile_game",
    "evaluate",
    "finite_value",
    "gap_study",
    "load_game",
    "one_step",
    "read_solution",
    "solve",
    "sweep",
    "trajectory",
    "write_solution",
]


def load_game(path: str | Path) -> CompiledGame:
    """Read, validate and compile a game file (``docs/game-format.md``).

    Returns a :class:`~mftg_cli.game.compiled.CompiledGame`: vectorized kernels
    ``game.blue_kernel(t, mu, nu): (B, X, U, X')``, ``game.red_kernel: (B, Y, V, Y')`` and
    reward ``game.reward(t, mu, nu): (B,)`` for a batch ``mu: (B, X)``, ``nu: (B, Y)``.
    Raises :class:`~mftg_cli.errors.GameError` listing every problem, one line each.
    """
    from .game.compile import load_game as _load

    return _load(path)


def compile_game(text: str, path: str = "<string>") -> CompiledGame:
    """Compile the text of a game file (``path`` only names it in messages)."""
    from .game.compile import compile_game as _compile

    return _compile(text, path)


def solve(
    game: CompiledGame | str | Path,
    resolution: int | Mapping[str, int | Mapping[str, int]] | None = None,
    *,
    blue_resolution: int | Mapping[str, int] | None = None,
    red_resolution: int | Mapping[str, int] | None = None,
    max_memory: int | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    tolerance: float | None = None,
    max_iterations: int | None = None,
) -> Solution:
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
    """
    from .coordinator.solver import check_memory
    from .coordinator.solver import solve as _solve
    from .runtime.jobs import resolve_team_resolutions, stationary_options

    g = _game(game)
    rb, rr = resolve_team_resolutions(g, resolution, blue_resolution, red_resolution)
    tol, limit, _ = stationary_options(g, tolerance, max_iterations, None)
    check_memory(g, rb, rr, max_memory)
    sol = _solve(g, rb, rr, progress=progress, tolerance=tol, max_iterations=limit)
    sol.cache["game"] = g
    return sol


def write_solution(sol: Solution, path: str | Path, game: CompiledGame | None = None) -> Path:
    """Write ``sol`` to an HDF5 results file, atomically (the schema is in the README).

    ``game`` defaults to the game the solution was solved from (its text is embedded in
    ``sol.game_yaml``). Returns the path written.
    """
    from .runtime.results_file import write_solution as _write

    g = game if game is not None else _game_of(sol)
    options = {
        "resolution_blue": sol.resolution_blue,
        "resolution_red": sol.resolution_red,
        "game_path": g.source_path,
    }
    return _write(sol, g, Path(path), options=options)


def read_solution(path: str | Path) -> tuple[Solution, CompiledGame]:
    """``(solution, game)`` from a results file; the game is compiled from the embedded text."""
    from .runtime.results_file import read_solution as _read

    sol, game = _read(Path(path))
    sol.cache["game"] = game
    return sol, game


def one_step(
    game: CompiledGame,
    sol: Solution,
    t: int,
    mu: ArrayLike,
    nu: ArrayLike,
    kind: str = "lower",
) -> Step:
    """The one-step max-min (``kind="lower"``) or min-max (``"upper"``) at an exact pair.

    ``mu: (X,)``, ``nu: (Y,)`` are any points of the simplices (not only grid points),
    ``t in 0..T-1`` (any ``t >= 0`` for a stationary solution: the same table every step);
    the stored ``J_{t+1}`` is interpolated at off-grid candidates. Returns a
    :class:`~mftg_cli.coordinator.solver.Step`: ``value`` (``r_t(mu, nu)`` plus the max-min or
    min-max), ``blue_target: (X,)``, ``red_target: (Y,)``, ``blue_local: (X, U)``,
    ``red_local: (Y, V)``. Lower: Blue's max-min target and Red's reply; upper: Red's min-max
    target and Blue's reply.
    """
    from .coordinator.solver import one_step as _one_step

    m = _distribution(mu, game.blue.n_states, "mu")
    n = _distribution(nu, game.red.n_states, "nu")
    if kind not in ("lower", "upper"):
        raise UserError(f"kind: must be 'lower' or 'upper', not {kind!r}")
    T = game.horizon
    if int(t) < 0 or (T is not None and int(t) >= T):
        raise UserError(f"t: must be in 0..{'' if T is None else T - 1}, not {t}")
    return _one_step(game, sol, int(t), m, n, kind)


def trajectory(
    game: CompiledGame,
    sol: Solution,
    mu0: ArrayLike | None = None,
    nu0: ArrayLike | None = None,
    kind: str = "lower",
    steps: int | None = None,
) -> list[dict[str, object]]:
    """The max-min (``kind="lower"``) or min-max (``"upper"``) trajectory from ``(mu0, nu0)``
    (default the game's initial mean fields): a list of ``{t, mu, nu, value, blue_local,
    red_local}`` for ``t = 0..T`` (the last step has no local policies); for a stationary
    solution the first ``steps`` decisions (default 10) and where they lead."""
    from .coordinator.solver import trajectory as _trajectory

    if kind not in ("lower", "upper"):
        raise UserError(f"kind: must be 'lower' or 'upper', not {kind!r}")
    m = _initial(mu0, game.blue.initial, game.blue.n_states, "mu0")
    n = _initial(nu0, game.red.initial, game.red.n_states, "nu0")
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
        raise UserError(f"steps: must be a positive integer, not {steps!r}")
    return _trajectory(game, sol, m, n, kind, steps)


def evaluate(
    game: CompiledGame,
    sol: Solution | None,
    *,
    n: int | None = None,
    n1: int | None = None,
    n2: int | None = None,
    blue: str | Strategy = "maxmin",
    red: str | Strategy = "minmax",
    episodes: int = 10_000,
    seed: int = 0,
    exact: bool = False,
    mu0: ArrayLike | Mapping[str, float] | None = None,
    nu0: ArrayLike | Mapping[str, float] | None = None,
    max_states: int = 20_000,
    max_memory: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> EvalResult:
    """What ``mftg evaluate`` runs: the expected return of the finite game.

    Population: ``n`` (``N1 = round(rho N)``, halves up, ``N2 = N - N1``) or both ``n1`` and
    ``n2``. Strategies (``blue``/``red``): ``maxmin``/``minmax`` (the coordinator's), ``reply``/
    ``response``, ``uniform``, ``policy:FILE``, ``best-response``. Monte Carlo over counts with
    ``episodes`` and ``seed`` (same seed, same numbers), or exactly (``exact=True``) over joint
    count vectors, up to ``max_states`` of them. ``mu0: (X,)``/``nu0: (Y,)`` (or ``{state:
    probability}``) replace the game's initial mean fields, rounded to counts by largest
    remainder. Returns an :class:`~mftg_cli.finite.rollouts.EvalResult` (``mean``, ``stderr``,
    ``ci95``, ``lower_value``, ``upper_value``, ...; ``to_json()`` is the CLI's JSON).
    """
    from .finite import rollouts

    n1, n2 = _population(game, n, n1, n2)
    m = (
        mu0
        if mu0 is None or isinstance(mu0, Mapping)
        else _distribution(mu0, game.blue.n_states, "mu0")
    )
    v = (
        nu0
        if nu0 is None or isinstance(nu0, Mapping)
        else _distribution(nu0, game.red.n_states, "nu0")
    )
    return rollouts.evaluate(
        game, sol, n1, n2, blue, red, episodes, seed, exact, m, v, max_states, progress,
        max_memory=max_memory,
    )  # fmt: skip


def finite_value(
    game: CompiledGame,
    *,
    n: int | None = None,
    n1: int | None = None,
    n2: int | None = None,
    max_states: int = 20_000,
    max_memory: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> FiniteValue:
    """What ``mftg finite`` runs: the finite game's own value at the initial counts.

    Population as in :func:`evaluate` (``n``, or ``n1`` and ``n2``); the initial mean fields are
    rounded to counts by largest remainder. By backward induction over the joint count states
    reachable from there: ``pure_lower`` (max over Blue allocations of min over Red's),
    ``value`` (the matrix-game value over mixed allocations, one LP per state) and
    ``pure_upper``; ``pure_lower <= value <= pure_upper``. Returns a
    :class:`~mftg_cli.finite.value.FiniteValue` (``blue_first: (X, U)`` and ``red_first: (Y, V)``
    the optimal first allocations, ``values`` the tables). Raises
    ResourceError with the estimate when it would not fit ``max_states`` or ``max_memory``.
    """
    from .finite.value import finite_value as _finite

    n1, n2 = _population(game, n, n1, n2)
    return _finite(game, n1, n2, max_states=max_states, max_memory=max_memory, progress=progress)


def gap_study(
    game: CompiledGame,
    sol: Solution,
    ns: Sequence[int] = (8, 16, 40, 80, 160, 400, 800),
    *,
    side: str = "blue",
    episodes: int = 10_000,
    seed: int = 0,
    exact_up_to: int = 20_000,
    mu0: ArrayLike | None = None,
    nu0: ArrayLike | None = None,
    max_memory: int | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> GapReport:
    """What ``mftg gap`` runs: the suboptimality of the coordinator strategies against ``N``.

    For each total population in ``ns`` the deployed team (``side="blue"``: Blue's maxmin;
    ``"red"``: Red's minmax; ``"both"``) meets its opponents, the exact best response included;
    the worst value is compared with the coordinator value at that ``N``'s initial counts. Values
    are exact up to ``exact_up_to`` joint count states, else Monte Carlo (``episodes``,
    ``seed``). Returns a :class:`~mftg_cli.finite.gap.GapReport` (``rows``, ``slopes``;
    ``to_json()`` is the CLI's JSON).
    """
    from .finite.gap import gap_study as _gap

    m = None if mu0 is None else _distribution(mu0, game.blue.n_states, "mu0")
    v = None if nu0 is None else _distribution(nu0, game.red.n_states, "nu0")
    return _gap(
        game, sol, [int(x) for x in ns], episodes, seed, side, exact_up_to, m, v,
        progress=progress, max_memory=max_memory,
    )  # fmt: skip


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

    def spec(v: Sequence[float] | str) -> str:
        return v if isinstance(v, str) else ",".join(str(x) for x in v)

    def res(v: Sequence[int] | None) -> str | None:
        return None if v is None else ",".join(str(int(x)) for x in v)

    sets = [f"{k}={spec(v)}" for k, v in (values or {}).items()]
    plan = plan_sweep(
        Path(game_path), sets, res(resolution), res(blue_resolution), res(red_resolution),
        zip_axes, None if output is None else Path(output), yes=True,
    )  # fmt: skip
    client = cluster.connect(scheduler) if scheduler is not None else None
    try:
        return run_sweep(plan, jobs, client, force, max_memory)
    finally:
        if client is not None:
            client.close()


# --------------------------------------------------------------------------- helpers
def _game(game: CompiledGame | str | Path) -> CompiledGame:
    return load_game(game) if isinstance(game, str | Path) else game


def _game_of(sol: Solution) -> CompiledGame:
    g = sol.cache.get("game")
    if g is None:
        g = compile_game(sol.game_yaml, "<solution>")
        sol.cache["game"] = g
    return g  # type: ignore[return-value]


def _distribution(p: ArrayLike, size: int, name: str) -> np.ndarray:
    """A probability vector of ``size`` entries, or a UserError naming ``name``."""
    try:
        a = np.asarray(p, dtype=np.float64)
    except (TypeError, ValueError):
        raise UserError(f"{name}: not a vector of numbers: {p!r}") from None
    if a.shape != (size,):
        raise UserError(f"{name}: expected {size} probabilities, got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0) or abs(float(a.sum()) - 1.0) > 1e-9:
        raise UserError(f"{name}: must be >= 0 and sum to 1, not {a.tolist()}")
    return a


def _initial(p: ArrayLike | None, default: np.ndarray | None, size: int, name: str) -> np.ndarray:
    if p is not None:
        return _distribution(p, size, name)
    if default is None:
        raise UserError(f"{name}: the game file has no initial mean field; give {name}")
    return default


def _population(
    game: CompiledGame, n: int | None, n1: int | None, n2: int | None
) -> tuple[int, int]:
    from .finite.rollouts import split_population

    if n is not None and (n1 is not None or n2 is not None):
        raise UserError("n: give either n or both n1 and n2, not both")
    if n is not None:
        if int(n) <= 0:
            raise UserError(f"n: must be a positive number of agents, not {n}")
        return split_population(game.rho, int(n))
    if n1 is None or n2 is None:
        raise UserError("n: give the population size: n=N, or n1=N1 and n2=N2")
    return int(n1), int(n2)
