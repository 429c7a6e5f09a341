"""``mftg solve GAME``: the coordinator game's value tables and policies, to HDF5."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import numpy as np
import typer

from ..game.compiled import CompiledGame, Team
from ..runtime import interrupts
from .app import (
    JsonFlag,
    MaxIterationsOpt,
    MaxMemoryOpt,
    PoliciesOpt,
    QuietFlag,
    SchedulerOpt,
    StepsOpt,
    ToleranceOpt,
    app,
    err,
    out,
    parse_bytes,
    parse_timeout,
)
from .tables import mean_field_text, num

if TYPE_CHECKING:
    from ..runtime.jobs import SolvePlan


def _resolution_option(text: str) -> str:
    """``--resolution``: a positive integer, or ``TEAM[.SUBPOPULATION]=R,...`` (checked in
    full by :func:`mftg_cli.runtime.jobs.resolve_team_resolutions`; the usage error of a value
    that is neither names the option, as typer's own would)."""
    t = text.strip()
    if t.isdigit() and int(t) >= 1:
        return t
    if "=" not in t:
        raise typer.BadParameter(
            f"{text!r} is not a positive integer or TEAM[.SUBPOPULATION]=R,... "
            "(e.g. blue.A=10,blue.B=20,red=5)"
        )
    return t


def _fmt_vec(v: object, team: Team) -> str:
    """``[0.9600, 0.0400]``; a team of sub-populations block by block, each named:
    ``{fast: [0.9600, 0.0400], slow: [0.9600, 0.0400]}`` (each block sums to 1 on its own)."""
    return mean_field_text(v, team, lambda x: num(x, ".4f"))  # type: ignore[arg-type]


def attained_value(game: CompiledGame, steps: list[dict[str, object]]) -> float:
    """What a trajectory of :func:`mftg_cli.coordinator.solver.trajectory` attains: the
    rewards along it, discounted, ``sum_t gamma^t r_t(mu_t, nu_t)`` for ``t = 0..T`` (the
    last step's value is the terminal reward). A stationary solution's trajectory stops after
    its ``K`` steps: the rewards of those, plus ``gamma^K`` times the table's value where it
    stops (the one-step value of its last step). The grid value at ``t = 0`` differs from it
    by the interpolation error of the coarse grid the targets were chosen on."""
    g = game.discount
    total = 0.0
    for step in steps[:-1]:
        t = int(step["t"])  # type: ignore[call-overload]
        mu = np.asarray(step["mu"], dtype=np.float64)[None]
        nu = np.asarray(step["nu"], dtype=np.float64)[None]
        # a stationary game's reward does not depend on t: read at 0, as the solve does
        total += g**t * float(game.reward(t if game.horizon is not None else 0, mu, nu)[0])
    last = steps[-1]
    return total + g ** int(last["t"]) * float(last["value"])  # type: ignore[call-overload,arg-type]


@app.command(
    short_help="Solve the coordinator game: lower and upper value tables and policies, to HDF5.",
)
def solve(
    game: Annotated[Path, typer.Argument(help="Game file (YAML).")],
    resolution: Annotated[
        str | None,
        typer.Option(
            "--resolution",
            "-r",
            help="Grid resolution R for both teams, or per team and sub-population: "
            "blue.A=10,blue.B=20,red=5 (teams or sub-populations not named: the file's, else "
            "the default).",
            parser=_resolution_option,
            metavar="R",
        ),
    ] = None,
    blue_resolution: Annotated[
        int | None, typer.Option("--blue-resolution", help="Blue's grid resolution.", min=1)
    ] = None,
    red_resolution: Annotated[
        int | None, typer.Option("--red-resolution", help="Red's grid resolution.", min=1)
    ] = None,
    output: Annotated[
        Path | None,
        typer.Option("--output", "-o", help="Results file (default: results/<name>-r<R>.h5; a "
                     "linear-quadratic game: results/<name>.h5)."),
    ] = None,
    max_memory: MaxMemoryOpt = None,
    policies: PoliciesOpt = "full",
    scheduler: SchedulerOpt = None,
    task_timeout: Annotated[
        float | None,
        typer.Option(
            "--task-timeout",
            help="With --scheduler: seconds to wait for the next block to finish before the "
            "solve stops (default: 600; 0: no limit).",
            metavar="SECONDS",
        ),
    ] = None,
    tolerance: ToleranceOpt = None,
    max_iterations: MaxIterationsOpt = None,
    steps: StepsOpt = None,
    as_json: JsonFlag = False,
    quiet: QuietFlag = False,
) -> None:
    """Solve the coordinator game: lower and upper value tables, reachable sets and coordination
    policies on simplex grids, written to an HDF5 results file."""
    import json

    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from ..runtime import cluster
    from ..runtime.engine import TASK_TIMEOUT
    from ..runtime.jobs import plan_solve, run_solve
    from .linear_quadratic import is_lq_game_file, lq_solve

    if is_lq_game_file(game):
        given = {"-r/--resolution": resolution, "--blue-resolution": blue_resolution,
                 "--red-resolution": red_resolution, "--max-memory": max_memory,
                 "--policies": None if policies == "full" else policies,
                 "--scheduler": scheduler, "--task-timeout": task_timeout,
                 "--tolerance": tolerance, "--max-iterations": max_iterations, "--steps": steps}
        lq_solve(game, output, as_json, quiet, given)
        return
    limit = parse_bytes(max_memory, "--max-memory")
    timeout = parse_timeout(task_timeout, "--task-timeout", TASK_TIMEOUT)
    if cluster.scheduler_address(scheduler) is not None:
        cluster.quiet_logs()  # cluster failures are mftg's one line, not distributed's logs
    plan = plan_solve(
        game, resolution, blue_resolution, red_resolution, output, limit, policies, scheduler,
        tolerance, max_iterations, steps, task_timeout=timeout,
    )  # fmt: skip
    show = not (as_json or quiet)
    if show:
        from ..memory import format_bytes

        err.print(
            f"grid: blue {plan.grid_points_blue} x red {plan.grid_points_red} = "
            f"{plan.grid_points_blue * plan.grid_points_red} mean-field pairs "
            f"(resolution {plan.resolution_blue}/{plan.resolution_red}), "
            f"{_kind_text(plan)}, memory ~{format_bytes(plan.memory_bytes)} "
            f"(policies: {plan.policies})",
            highlight=False,
        )
        if plan.engine is not None and plan.engine.describe()["kind"] == "dask":
            info = plan.engine.describe()
            err.print(f"cluster: {info['address']} ({info['workers']} workers)", highlight=False)
    if show:
        with Progress(
            TextColumn("solving {task.description}"),
            BarColumn(),
            TextColumn("{task.completed}/{task.total} {task.fields[unit]}"),
            TimeElapsedColumn(),
            console=err,
            transient=True,
        ) as bar:
            task = bar.add_task("", total=None, unit="points")

            def progress(stage: str, done: int, total: int) -> None:
                interrupts.check()
                # a stationary solve reports its sweeps (and an estimate of how many it needs)
                unit = "iterations" if ": error bound" in stage else "points"
                bar.update(task, description=stage, completed=done, total=total, unit=unit)

            report = run_solve(plan, progress)
    else:
        report = run_solve(plan, lambda stage, done, total: interrupts.check())
    if as_json:
        body = report.to_json()
        if report.trajectories:  # what the text prints beside the values
            body["attained"] = {k: attained_value(plan.game, v)
                                for k, v in report.trajectories.items()}  # fmt: skip
        out.print_json(json.dumps(body))
        return
    if quiet:
        out.print(str(plan.output), highlight=False)
        return
    g = plan.game
    out.print(f"wrote {plan.output}  ({report.seconds:.2f} s)", highlight=False)
    conv = report.solution.convergence
    if conv is not None:
        out.print(
            f"converged: {conv.iterations} iterations ({conv.evaluations} evaluation sweeps), "
            f"residual {conv.residual:.2e}, error bound |J - J*| <= {conv.error_bound:.2e} "
            f"(tolerance {conv.tolerance:g}; first iteration {conv.seconds_first:.2f} s, "
            f"later ones at most {conv.seconds_later:.2f} s)",
            highlight=False,
        )
    if report.lower_value is None:
        out.print("(no initial mean fields in the game file: no values at a start point)")
        return
    assert g.blue.initial is not None and g.red.initial is not None
    assert report.upper_value is not None
    out.print(
        f"at mu0 = {_fmt_vec(g.blue.initial, g.blue)}, nu0 = {_fmt_vec(g.red.initial, g.red)}:  "
        f"lower (max-min) = {num(report.lower_value, '.6f')}   upper (min-max) = "
        f"{num(report.upper_value, '.6f')}",
        highlight=False,
    )
    attained = {k: attained_value(g, report.trajectories[k]) for k in ("maxmin", "minmax")}
    tail = "" if g.horizon is not None else (
        f" (their {plan.steps} steps, then the table's value where they stop)"
    )  # fmt: skip
    out.print(
        f"  attained by the trajectories below: max-min {num(attained['maxmin'], '.6f')}   "
        f"min-max {num(attained['minmax'], '.6f')}{tail}; the values above are interpolated on "
        "the grid, and differ by the interpolation error (smaller at a larger -r)",
        highlight=False,
    )
    first = "" if g.horizon is not None else f" (the first {plan.steps} steps)"
    for kind, label in (("maxmin", "max-min"), ("minmax", "min-max")):
        out.print(f"{label} trajectory{first}:", highlight=False)
        for step in report.trajectories[kind]:
            out.print(
                f"  t={step['t']}: mu = {_fmt_vec(step['mu'], g.blue)}  "
                f"nu = {_fmt_vec(step['nu'], g.red)}",
                highlight=False,
            )
            if "blue_local" in step:
                out.print(f"       blue plays {_fmt_local(step['blue_local'], g.blue)}",
                          highlight=False, markup=False)  # fmt: skip
                out.print(f"       red plays  {_fmt_local(step['red_local'], g.red)}",
                          highlight=False, markup=False)  # fmt: skip


def _kind_text(plan: SolvePlan) -> str:
    kind = plan.game.kind
    if kind.horizon is None:
        return f"infinite horizon, gamma = {kind.discount:g}, tolerance {plan.tolerance:g}"
    return kind.describe()


def _fmt_local(local: object, team: Team) -> str:
    """``x1: u1 0.71, u2 0.29 | x2: u1 1`` (actions with probability 0 left out)."""
    rows = []
    for s, row in zip(team.states, local, strict=True):  # type: ignore[call-overload]
        acts = ", ".join(
            f"{a} {p:.4g}" for a, p in zip(team.actions, row, strict=True) if p > 1e-12
        )
        rows.append(f"{s}: {acts}")
    return " | ".join(rows)
