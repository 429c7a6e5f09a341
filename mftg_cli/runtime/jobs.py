"""Plain functions behind ``mftg solve`` (and ``inspect``): load, check, solve, write, summarize.

No printing here: the CLI renders what these return; long work reports through ``progress``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..coordinator.simplex import default_resolution, grid_size
from ..coordinator.solution import Solution
from ..coordinator.solver import (
    DEFAULT_STEPS,
    POLICY_MODES,
    Engine,
    LocalEngine,
    ProgressFn,
    check_memory,
    one_step,
    solve,
    trajectory,
)
from ..errors import ResourceError, UserError
from ..game.compile import compile_game, load_game
from ..game.compiled import CompiledGame
from ..game.kind import DEFAULT_TOLERANCE
from ..game.schema import MAX_RESOLUTION
from .engine import TASK_TIMEOUT
from .outputs import check_writable
from .results_file import write_solution


def resolve_resolution(
    game: CompiledGame,
    resolution: int | None,
    blue_resolution: int | None,
    red_resolution: int | None,
) -> tuple[int, int]:
    """Command line, else the game file's ``solver.resolution``, else the per-size default."""
    if resolution is not None and (blue_resolution is not None or red_resolution is not None):
        raise UserError("--resolution: give either --resolution or --blue-/--red-resolution")
    for opt, v in (
        ("--resolution", resolution),
        ("--blue-resolution", blue_resolution),
        ("--red-resolution", red_resolution),
    ):
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise UserError(f"{opt}: must be a positive integer, not {v}")
        if v is not None and v > MAX_RESOLUTION:
            raise UserError(f"{opt}: {v} is too large (at most {MAX_RESOLUTION:,})")
    file_b, file_r = game.default_resolution or (None, None)
    rb = resolution or blue_resolution or file_b or default_resolution(game.blue.n_states)
    rr = resolution or red_resolution or file_r or default_resolution(game.red.n_states)
    for team, r in ((game.blue, rb), (game.red, rr)):
        g = grid_size(team.n_states, int(r))
        if g > MAX_GRID_POINTS:  # checked exactly, before any float or numpy sees the size
            raise ResourceError(
                f"solve: resolution {r} over {team.n_states} {team.name} states gives a grid of "
                f"{float(g):.3g} points, which no memory holds (lower the resolution)"
            )
    return int(rb), int(rr)


#: Most grid points a team may have (8 bytes each would be 64 PiB): larger grids are refused
#: from their exact size, before any estimate that works in floats or int64.
MAX_GRID_POINTS = 2**53


def default_output(game: CompiledGame, rb: int, rr: int) -> Path:
    tag = f"r{rb}" if rb == rr else f"r{rb}-{rr}"
    return Path("results") / f"{game.name}-{tag}.h5"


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


def plan_solve(
    game_path: Path,
    resolution: int | None = None,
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
    rb, rr = resolve_resolution(game, resolution, blue_resolution, red_resolution)
    out = Path(output) if output is not None else default_output(game, rb, rr)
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
    need = check_memory(game, rb, rr, max_memory, policies)
    from .cluster import scheduler_source
    from .engine import make_engine

    address, source = scheduler_source(scheduler)
    engine = make_engine(address, option=source, task_timeout=task_timeout)
    return SolvePlan(
        game, rb, rr, grid_size(game.blue.n_states, rb), grid_size(game.red.n_states, rr), need,
        out, policies, engine, tol, limit, n_steps,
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
        raise UserError(f"--tolerance: must be a number > 0, not {tolerance!r}")
    for opt, v in (("--max-iterations", max_iterations), ("--steps", steps)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise UserError(f"{opt}: must be a positive integer, not {v!r}")
    if steps is not None and steps > MAX_STEPS:
        raise UserError(f"--steps: at most {MAX_STEPS:,} (got {steps:,})")
    return float(tol), max_iterations, DEFAULT_STEPS if steps is None else steps


#: Most trajectory steps a stationary summary computes (each is a one-step max-min)
MAX_STEPS = 10_000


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
        sol = solve(game, plan.resolution_blue, plan.resolution_red, progress=progress,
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
