"""Plain functions behind ``mftg solve`` (and ``inspect``): load, check, solve, write, summarize.

No printing here: the CLI renders what these return; long work reports through ``progress``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..coordinator import product
from ..coordinator.simplex import grid_size
from ..coordinator.solution import Solution
from ..coordinator.solver import (
    DEFAULT_STEPS,
    MAX_STEPS,
    POLICY_MODES,
    Engine,
    LocalEngine,
    ProgressFn,
    check_memory,
    one_step,
    solve,
    trajectory,
)
from ..errors import ResourceError, UserError, echo_number
from ..game.compile import compile_game, load_game
from ..game.compiled import CompiledGame, Team, TeamResolution
from ..game.kind import DEFAULT_TOLERANCE
from ..game.schema import MAX_RESOLUTION
from .engine import TASK_TIMEOUT
from .outputs import check_writable
from .results_file import write_solution

#: ``--resolution`` (and the API's resolution arguments) as given: ``R`` for both teams, or per
#: team and sub-population, ``"blue.A=10,blue.B=20,red=5"`` or
#: ``{"blue": {"A": 10, "B": 20}, "red": 5}``
ResolutionOption = int | str | Mapping[str, int | Mapping[str, int]] | Mapping[str, int]


def parse_resolution_option(
    text: str, option: str = "--resolution"
) -> dict[str, int | dict[str, int]]:
    """``"blue.A=10,blue.B=20,red=5"`` -> ``{"blue": {"A": 10, "B": 20}, "red": 5}``: items
    ``TEAM=R`` or ``TEAM.SUBPOPULATION=R`` (UserError naming ``option`` otherwise)."""
    out: dict[str, int | dict[str, int]] = {}
    for item in text.split(","):
        key, eq, value = item.strip().partition("=")
        key, value = key.strip(), value.strip()
        if not eq or not key:
            raise UserError(
                f"{option}: {item.strip()!r} is not R or TEAM[.SUBPOPULATION]=R (e.g. 20, or "
                "blue.A=10,blue.B=20,red=5)"
            )
        team, dot, pop = key.partition(".")
        if team not in ("blue", "red"):
            raise UserError(f"{option}: {team!r} is not a team (blue or red) in {item.strip()!r}")
        if not value.isdigit():
            raise UserError(f"{option}: {value!r} is not a positive integer in {item.strip()!r}")
        r = int(value)
        if dot:
            per = out.setdefault(team, {})
            if not isinstance(per, dict):
                raise UserError(f"{option}: {team} is given a resolution twice")
            if pop in per:
                raise UserError(f"{option}: {key} is given twice")
            per[pop] = r
        else:
            if team in out:
                raise UserError(f"{option}: {team} is given a resolution twice")
            out[team] = r
    return out


def _check_value(option: str, v: object) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise UserError(f"{option}: must be a positive integer, not {v}")
    if v > MAX_RESOLUTION:
        raise UserError(f"{option}: {v} is too large (at most {MAX_RESOLUTION:,})")
    return v


def _team_option(
    team: Team, given: object, option: str
) -> tuple[int | None, dict[int, int]]:
    """A team's part of a resolution option: its one R (or None) and R per sub-population
    index (names checked against the team's)."""
    if given is None:
        return None, {}
    if not isinstance(given, Mapping):
        return _check_value(option, given), {}
    if not team.written_populations:
        raise UserError(f"{option}: {team.name} has no sub-populations (give one resolution R)")
    names = [p.name for p in team.populations]
    per: dict[int, int] = {}
    for name, v in given.items():
        if name not in names:
            raise UserError(
                f"{option}: {name!r} is not a sub-population of {team.name} ({', '.join(names)})"
            )
        per[names.index(name)] = _check_value(f"{option}: {team.name}.{name}", v)
    return None, per


def resolve_team_resolutions(
    game: CompiledGame,
    resolution: ResolutionOption | None,
    blue_resolution: int | Mapping[str, int] | None,
    red_resolution: int | Mapping[str, int] | None,
) -> tuple[TeamResolution, TeamResolution]:
    """Each team's resolution (an int, or a tuple per sub-population in the order written).
    Per sub-population, the first given of: the command line for it (``blue.A=R``), the
    command line for its team (``-r R``, ``blue=R``, ``--blue-resolution R``), the game file's
    ``solver.resolution`` (for it, else its team), the default
    (:func:`~mftg_cli.coordinator.product.default_team_resolution`)."""
    if resolution is not None and (blue_resolution is not None or red_resolution is not None):
        raise UserError("--resolution: give either --resolution or --blue-/--red-resolution")
    for opt, v in (("--blue-resolution", blue_resolution), ("--red-resolution", red_resolution)):
        if v is not None and not isinstance(v, Mapping):
            _check_value(opt, v)
    given: dict[str, object] = {"blue": blue_resolution, "red": red_resolution}
    option = {"blue": "--blue-resolution", "red": "--red-resolution"}
    if isinstance(resolution, str):
        text = resolution.strip()
        resolution = int(text) if text.isdigit() else parse_resolution_option(text)
    if isinstance(resolution, Mapping):
        for key in resolution:
            if key not in ("blue", "red"):
                raise UserError(f"--resolution: {key!r} is not a team (blue or red)")
        given = {"blue": resolution.get("blue"), "red": resolution.get("red")}
        option = {"blue": "--resolution", "red": "--resolution"}
    elif resolution is not None:
        _check_value("--resolution", resolution)
        given = {"blue": resolution, "red": resolution}
        option = {"blue": "--resolution", "red": "--resolution"}
    file_res = game.default_resolution or (None, None)
    out: list[TeamResolution] = []
    for side, team, from_file in (("blue", game.blue, file_res[0]), ("red", game.red, file_res[1])):
        R, per = _team_option(team, given[side], option[side])
        P = len(team.populations)
        if isinstance(from_file, tuple):
            file_per: list[int | None] = list(from_file)
        else:
            file_per = [from_file] * P
        default = product.default_team_resolution(team)
        Rs = tuple(
            per.get(k, R if R is not None else (file_per[k] or default)) for k in range(P)
        )
        for pop, r in zip(team.populations, Rs, strict=True):
            g = grid_size(pop.n_states, int(r))
            if g > MAX_GRID_POINTS:  # checked exactly, before any float or numpy sees the size
                where = team.name if P == 1 else f"{team.name}.{pop.name}"
                raise ResourceError(
                    f"solve: resolution {r} over {pop.n_states} {where} states gives a grid of "
                    f"{float(g):.3g} points, which no memory holds (lower the resolution)"
                )
        if product.team_grid_size(team, Rs) > MAX_GRID_POINTS:
            raise ResourceError(
                f"solve: resolution {product.describe(team, Rs)} gives {team.name} a product "
                f"grid of {float(product.team_grid_size(team, Rs)):.3g} points, which no memory "
                "holds (lower the resolution)"
            )
        out.append(Rs[0] if not team.written_populations else Rs)
    return out[0], out[1]


def resolve_resolution(
    game: CompiledGame,
    resolution: ResolutionOption | None,
    blue_resolution: int | Mapping[str, int] | None,
    red_resolution: int | Mapping[str, int] | None,
) -> tuple[int, int]:
    """Command line, else the game file's ``solver.resolution``, else the per-size default:
    each team's one resolution number (the largest of its sub-populations';
    :func:`resolve_team_resolutions` gives them all)."""
    rb, rr = resolve_team_resolutions(game, resolution, blue_resolution, red_resolution)
    return product.team_resolution(game.blue, rb), product.team_resolution(game.red, rr)


#: Most grid points a team may have (8 bytes each would be 64 PiB): larger grids are refused
#: from their exact size, before any estimate that works in floats or int64.
MAX_GRID_POINTS = 2**53


def default_output(game: CompiledGame, rb: TeamResolution, rr: TeamResolution) -> Path:
    """``results/<name>-r<R>.h5``, ``-r<R1>-<R2>`` for two resolutions; a team whose
    sub-populations have different resolutions is written ``A10.B20``."""

    def tag(team: Team, R: TeamResolution) -> str:
        Rs = product.resolutions(team, R)
        if len(set(Rs)) == 1:
            return str(Rs[0])
        return ".".join(f"{p.name}{r}" for p, r in zip(team.populations, Rs, strict=True))

    b, r = tag(game.blue, rb), tag(game.red, rr)
    return Path("results") / f"{game.name}-r{b if b == r else f'{b}-{r}'}.h5"


@dataclass
class SolvePlan:
    """What a solve will do, known before any large allocation."""

    game: CompiledGame
    resolution_blue: int
    resolution_red: int
    grid_points_blue: int
    grid_points_red: int
    memory_bytes: int
    output: Path
    policies: str = "full"
    engine: Engine | None = None
    #: the stationary solve's certified stop (infinite horizons): ``--tolerance``,
    #: ``--max-iterations`` (None: from the tolerance and gamma), ``--steps`` of the summary
    tolerance: float = DEFAULT_TOLERANCE
    max_iterations: int | None = None
    steps: int = DEFAULT_STEPS
    #: each team's resolution as the solver takes it (a tuple per sub-population for a team
    #: written with ``populations:``); None: ``resolution_blue``, ``resolution_red``
    team_resolutions: tuple[TeamResolution, TeamResolution] | None = None

    def solver_resolutions(self) -> tuple[TeamResolution, TeamResolution]:
        if self.team_resolutions is not None:
            return self.team_resolutions
        return self.resolution_blue, self.resolution_red


def plan_solve(
    game_path: Path,
    resolution: ResolutionOption | None = None,
    blue_resolution: int | None = None,
    red_resolution: int | None = None,
    output: Path | None = None,
    max_memory: int | None = None,
    policies: str = "full",
    scheduler: str | None = None,
    tolerance: float | None = None,
    max_iterations: int | None = None,
    steps: int | None = None,
    text: str | None = None,
    task_timeout: float | None = TASK_TIMEOUT,
) -> SolvePlan:
    """Everything checked before the solve: the game, resolutions, output, memory (for the
    policy tables ``policies`` keeps) and, with ``scheduler`` (``--scheduler``, else
    ``$MFTG_SCHEDULER``), a connection to the cluster (UserError naming the address and which
    of the two gave it).

    ``tolerance``, ``max_iterations`` and ``steps`` are for infinite horizons (refused for a
    finite one, which has neither iterations nor a choice of steps). ``text``: the game file's
    text, already read (a sweep solves the text it planned, never what the file holds by the
    time the solve starts); ``game_path`` then only names it. ``task_timeout``: seconds a
    cluster solve waits for the next task (None: no limit)."""
    if policies not in POLICY_MODES:
        raise UserError(f"--policies: must be one of {', '.join(POLICY_MODES)}, not {policies!r}")
    game = load_game(game_path) if text is None else compile_game(text, str(game_path))
    tol, limit, n_steps = stationary_options(game, tolerance, max_iterations, steps)
    tb, tr = resolve_team_resolutions(game, resolution, blue_resolution, red_resolution)
    rb, rr = product.team_resolution(game.blue, tb), product.team_resolution(game.red, tr)
    out = Path(output) if output is not None else default_output(game, tb, tr)
    if output is None:
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            why = "a file is in the way" if isinstance(e, FileExistsError) else e.strerror
            raise UserError(
                f"--output: cannot create the default folder {out.parent} ({why}); give -o PATH"
            ) from None
    check_writable(out)
    if out.exists() and Path(game_path).exists() and out.samefile(game_path):
        raise UserError(f"--output: {out} is the game file itself (it would be overwritten)")
    need = check_memory(game, tb, tr, max_memory, policies)
    from .cluster import scheduler_source
    from .engine import make_engine

    address, source = scheduler_source(scheduler)
    engine = make_engine(address, option=source, task_timeout=task_timeout)
    return SolvePlan(
        game, rb, rr, product.team_grid_size(game.blue, tb), product.team_grid_size(game.red, tr),
        need, out, policies, engine, tol, limit, n_steps, (tb, tr),
    )  # fmt: skip


def stationary_options(
    game: CompiledGame, tolerance: float | None, max_iterations: int | None, steps: int | None
) -> tuple[float, int | None, int]:
    """``(tolerance, max_iterations, steps)`` checked: numbers in range, and only for a game
    with an infinite horizon (a finite one is a backward induction of ``T`` steps)."""
    if game.kind.horizon is not None:
        for opt, v in (("--tolerance", tolerance), ("--max-iterations", max_iterations),
                       ("--steps", steps)):  # fmt: skip
            if v is not None:
                raise UserError(
                    f"{opt}: only for an infinite horizon ({game.name} has T = "
                    f"{game.kind.horizon}: a backward induction, no iterations)"
                )
        return DEFAULT_TOLERANCE, None, DEFAULT_STEPS
    tol = DEFAULT_TOLERANCE if tolerance is None else tolerance
    if isinstance(tol, bool) or not isinstance(tol, int | float) or not (0 < tol < math.inf):
        raise UserError(f"--tolerance: must be a number > 0, not {echo_number(tolerance)}")
    limit = check_max_iterations(max_iterations)
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
        raise UserError(f"--steps: must be a positive integer, not {echo_number(steps)}")
    if steps is not None and steps > MAX_STEPS:
        raise UserError(f"--steps: at most {MAX_STEPS:,} (got {steps:,})")
    return float(tol), limit, DEFAULT_STEPS if steps is None else steps


#: Most full iterations a fixed-point iteration may be allowed (``--max-iterations``): the
#: largest 64-bit signed integer, the type the results file stores it as (attribute
#: ``max_iterations``) and the compiled kernels count in. Only a cap: a solve stops when its
#: bound meets the tolerance, and the default (:meth:`GameKind.default_max_iterations`) is far
#: below it for any discount a game may have.
MAX_ITERATIONS = 2**63 - 1


def check_max_iterations(v: object, option: str = "--max-iterations") -> int | None:
    """``--max-iterations`` (or the API's ``max_iterations``) checked before any work: None
    (the default from the tolerance and the discount), or an integer in
    ``1..MAX_ITERATIONS``; a UserError naming ``option`` and echoing the value as given
    otherwise. Shared by every command that takes the option (``solve``, ``finite``)."""
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise UserError(f"{option}: must be a positive integer, not {echo_number(v)}")
    if v > MAX_ITERATIONS:
        raise UserError(
            f"{option}: {v} is too large (at most {MAX_ITERATIONS:,}, a 64-bit integer: the "
            "results file stores it as one)"
        )
    return v


@dataclass
class SolveReport:
    plan: SolvePlan
    solution: Solution
    lower_value: float | None
    upper_value: float | None
    trajectories: dict[str, list[dict[str, object]]] = field(default_factory=dict)
    seconds: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)
    engine: dict[str, object] = field(default_factory=dict)

    def to_json(self) -> dict[str, object]:
        out: dict[str, object] = {
            "lower_value": self.lower_value,
            "upper_value": self.upper_value,
            "output": str(self.plan.output),
            "seconds": round(self.seconds, 4),
            "resolution": {"blue": self.plan.resolution_blue, "red": self.plan.resolution_red},
            "grid_points": {"blue": self.plan.grid_points_blue, "red": self.plan.grid_points_red},
            "policies": self.plan.policies,
            "engine": self.engine,
            "trajectories": self.trajectories,
            **self.plan.game.kind.to_json(),
        }
        pops = populations_json(self.plan.game, *self.plan.solver_resolutions())
        if pops:
            out["populations"] = pops
        conv = self.solution.convergence
        if conv is not None:
            out.update(
                iterations=conv.iterations,
                evaluations=conv.evaluations,
                residual=conv.residual,
                error_bound=conv.error_bound,
                tolerance=conv.tolerance,
                max_iterations=conv.max_iterations,
                seconds_first_iteration=round(conv.seconds_first, 4),
                seconds_later_iteration=round(conv.seconds_later, 4),
            )
        return out


def populations_json(
    game: CompiledGame, rb: TeamResolution, rr: TeamResolution
) -> dict[str, list[dict[str, object]]]:
    """The sub-populations of the teams written with ``populations:``: per team a list of
    ``{name, share, states, resolution, grid_points}`` in the order written (empty: none)."""
    out: dict[str, list[dict[str, object]]] = {}
    for team, R in ((game.blue, rb), (game.red, rr)):
        if not team.written_populations:
            continue
        out[team.name] = [
            {"name": p.name, "share": p.share, "states": list(team.states[p.states]),
             "resolution": r, "grid_points": grid_size(p.n_states, r)}
            for p, r in zip(team.populations, product.resolutions(team, R), strict=True)
        ]  # fmt: skip
    return out


def initial_values(
    game: CompiledGame, sol: Solution, mu0: np.ndarray, nu0: np.ndarray
) -> tuple[float, float]:
    """Lower and upper values at an exact pair (one-step at ``t = 0``, exact off the grid)."""
    return (
        one_step(game, sol, 0, mu0, nu0, "lower").value,
        one_step(game, sol, 0, mu0, nu0, "upper").value,
    )


def run_solve(plan: SolvePlan, progress: ProgressFn | None = None) -> SolveReport:
    """Solve, write the results file atomically, and summarize at the initial mean fields."""
    game = plan.game
    t0 = time.perf_counter()
    engine = plan.engine if plan.engine is not None else LocalEngine()
    close = getattr(engine, "close", None)
    try:
        sol = solve(game, *plan.solver_resolutions(), progress=progress,
                    engine=engine, policies=plan.policies, tolerance=plan.tolerance,
                    max_iterations=plan.max_iterations)  # fmt: skip
        described = engine.describe()
    finally:
        if close is not None:
            close()
    t1 = time.perf_counter()
    lower = upper = None
    trajs: dict[str, list[dict[str, object]]] = {}
    if game.blue.initial is not None and game.red.initial is not None:
        mu0, nu0 = game.blue.initial, game.red.initial
        lower, upper = initial_values(game, sol, mu0, nu0)
        trajs = {
            "maxmin": trajectory(game, sol, mu0, nu0, "lower", plan.steps),
            "minmax": trajectory(game, sol, mu0, nu0, "upper", plan.steps),
        }
    t2 = time.perf_counter()
    options = {
        "resolution_blue": plan.resolution_blue,
        "resolution_red": plan.resolution_red,
        "game_path": game.source_path,
        "policies": plan.policies,
        "engine": described,
    }
    timings = {"solve": round(t1 - t0, 4), "summary": round(t2 - t1, 4)}
    write_solution(sol, game, plan.output, options=options, timings=timings)
    t3 = time.perf_counter()
    timings["write"] = round(t3 - t2, 4)
    return SolveReport(plan, sol, lower, upper, trajs, t3 - t0, timings, described)
