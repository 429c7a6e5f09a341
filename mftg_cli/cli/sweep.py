"""``mftg sweep GAME``: solve a grid of variants of one game and tabulate their values."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import typer

from .app import (
    JsonFlag,
    MaxIterationsOpt,
    MaxMemoryOpt,
    PlotOpt,
    PoliciesOpt,
    QuietFlag,
    SchedulerOpt,
    ToleranceOpt,
    app,
    err,
    fail,
    out,
    parse_bytes,
    parse_timeout,
)
from .tables import TextTable, num, print_table


@app.command(
    short_help="Solve variants of a game (--set, --resolution) and tabulate them.",
)
def sweep(
    game: Annotated[Path, typer.Argument(help="Game file (YAML).")],
    sets: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            "-s",
            help="KEY=VALUES (repeatable): KEY rho, horizon, define.NAME, blue.initial.STATE or "
            "any number's dotted path; VALUES a comma list or START:STOP:COUNT (inclusive).",
        ),
    ] = None,
    resolution: Annotated[
        str | None,
        typer.Option("--resolution", "-r", help="Resolutions for both teams, e.g. 25,50,100."),
    ] = None,
    blue_resolution: Annotated[
        str | None, typer.Option("--blue-resolution", help="Blue's resolutions (a list).")
    ] = None,
    red_resolution: Annotated[
        str | None, typer.Option("--red-resolution", help="Red's resolutions (a list).")
    ] = None,
    zip_axes: Annotated[
        bool,
        typer.Option(
            "--zip", help="Pair the lists element by element (no product): a list may repeat a "
            "value, and a list of one value goes with every pair.",
        ),
    ] = False,
    output: Annotated[
        Path | None,
        typer.Option("--output", "-o", help="Folder (default: results/sweep-<name>/)."),
    ] = None,
    jobs: Annotated[
        int | None,
        typer.Option(
            "--jobs", "-j", help="Local processes (default: the cores, as many as the memory "
            "holds; more than the cores only with --oversubscribe).", min=1,
        ),
    ] = None,
    oversubscribe: Annotated[
        bool, typer.Option("--oversubscribe", help="Allow --jobs above the number of cores.")
    ] = False,
    scheduler: SchedulerOpt = None,
    task_timeout: Annotated[
        float | None,
        typer.Option(
            "--task-timeout",
            help="With --scheduler: seconds to wait for the next variant to finish before the "
            "rest are failed (default: 3600; 0: no limit).",
            metavar="SECONDS",
        ),
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Solve again variants whose results file is current.")
    ] = False,
    yes: Annotated[
        bool, typer.Option("--yes", "-y", help="Allow more than 10,000 variants.")
    ] = False,
    max_memory: MaxMemoryOpt = None,
    policies: PoliciesOpt = "full",
    tolerance: ToleranceOpt = None,
    max_iterations: MaxIterationsOpt = None,
    learn: Annotated[
        bool,
        typer.Option("--learn", help="Learn each variant like `mftg learn` (and certify it) "
                     "instead of solving it on the grid: for games past the grid. Rows give "
                     "both learned strategies' certified guarantees."),
    ] = False,
    seed: Annotated[
        int | None, typer.Option("--seed", help="With --learn: mftg learn's --seed (default 0).")
    ] = None,
    iterations: Annotated[
        int | None,
        typer.Option("--iterations", help="With --learn: mftg learn's --iterations (default "
                     "sized to the game)."),
    ] = None,
    budget: Annotated[
        float | None,
        typer.Option("--budget", help="With --learn: mftg learn's --budget in seconds, per "
                     "variant (default sized to the game)."),
    ] = None,
    plot: PlotOpt = None,
    as_json: JsonFlag = False,
    quiet: QuietFlag = False,
) -> None:
    """Solve variants of GAME (values substituted with --set, resolutions with --resolution)
    like `mftg solve`, each into its own results file, and gather the lower and upper values at
    the initial mean fields in sweep.csv and sweep.json. --policies, --tolerance and
    --max-iterations apply to every variant, as in `mftg solve`. With --learn each variant is
    learned and certified like `mftg learn` (--seed, --iterations, --budget), one at a time
    unless --jobs says otherwise, and the rows hold the certified guarantees."""
    import json

    from ..runtime import cluster
    from ..runtime.outputs import check_writable
    from ..runtime.sweep import (
        SWEEP_TASK_TIMEOUT,
        check_inputs_kept,
        check_solve_options,
        plan_jobs,
        plan_sweep,
        prepare_output,
        run_sweep,
    )
    from .linear_quadratic import is_lq_game_file

    if is_lq_game_file(game):  # refused before any variant or file is written
        fail([f"{game}: a game of linear-quadratic teams is not swept (sweep substitutes into "
              "finite-state games); solve each variant, or loop over mftg.solve in Python"])
    learn_args = _learn_args(learn, seed, iterations, budget, resolution, blue_resolution,
                             red_resolution, policies, tolerance, max_iterations)  # fmt: skip
    limit = parse_bytes(max_memory, "--max-memory")
    timeout = parse_timeout(task_timeout, "--task-timeout", SWEEP_TASK_TIMEOUT)
    plan = plan_sweep(
        game, sets or [], resolution, blue_resolution, red_resolution, zip_axes, output, yes
    )
    for note in plan.notes:  # swept shares that no expression reads (stderr: stdout stays data)
        err.print(note, highlight=False, markup=False)
    if plot is not None:
        from ..plots.common import format_of

        format_of(plot, "--plot")  # .png, .svg or .pdf, as every figure
        check_writable(plot, "--plot")
    check_inputs_kept(plan, [("--plot", plot)] if plot is not None else [])
    check_solve_options(plan, tolerance, max_iterations, policies)
    address, source = cluster.scheduler_source(scheduler)
    if address is not None and jobs is not None:
        fail(f"--jobs: local processes and {source} ({address}) exclude each other")
    n_jobs = 1
    if address is None:
        # a learn run uses every core itself (JAX): one variant at a time unless --jobs says
        jp = plan_jobs(1 if learn and jobs is None else jobs, len(plan.variants), oversubscribe,
                       limit)  # fmt: skip
        n_jobs, limit = jp.jobs, jp.max_memory
        if jp.note is not None and not as_json:
            err.print(jp.note, highlight=False, markup=False)
    prepare_output(plan)  # the folder locked, before any connection is made
    client = None
    if address is not None:
        cluster.quiet_logs()
        client = cluster.connect(address, option=source)
    show = not (as_json or quiet)
    try:
        if show:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
            )

            with Progress(
                TextColumn("sweep"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("variants  {task.description}"),
                TimeElapsedColumn(),
                console=err,
                transient=True,
            ) as bar:
                task = bar.add_task("", total=len(plan.variants))
                failed = [0]

                def on_done(row: dict[str, object]) -> None:
                    failed[0] += row["status"] == "failed"
                    bar.update(
                        task, advance=1, description=f"{failed[0]} failed" if failed[0] else ""
                    )

                report = run_sweep(plan, n_jobs, client, force, limit, on_done,
                                   task_timeout=timeout, option=source, tolerance=tolerance,
                                   max_iterations=max_iterations, policies=policies,
                                   learn=learn_args)  # fmt: skip
        else:
            report = run_sweep(plan, n_jobs, client, force, limit, task_timeout=timeout,
                               option=source, tolerance=tolerance,
                               max_iterations=max_iterations, policies=policies,
                               learn=learn_args)  # fmt: skip
    finally:
        if client is not None:
            cluster.close_quietly(client)
    if plot is not None:
        from ..plots.sweep import write_plot

        write_plot(report.rows, [a.name for a in plan.axes], plot)
    if as_json:
        out.print_json(json.dumps(report.to_json()))
    elif quiet:
        out.print(str(plan.output_dir / "sweep.csv"), highlight=False)
    else:
        if learn:
            _print_learned_table(report.rows, plan.keys)
        else:
            _print_table(report.rows, plan.keys)
        earlier = f" (and {len(report.earlier)} of earlier runs)" if report.earlier else ""
        out.print(
            f"wrote {len(report.rows)} variants, {plan.output_dir / 'sweep.csv'} and "
            f"{plan.output_dir / 'sweep.json'}{earlier}  ({report.seconds:.2f} s)"
            + (f"; plot {plot}" if plot is not None else ""),
            highlight=False,
        )
    for r in report.rows:
        if r["status"] == "failed":
            where = ", ".join(f"{k}={v}" for k, v in _label(r).items())
            for line in str(r["message"]).splitlines():
                err.print(f"variant {where}: {line}", highlight=False, markup=False)
    if report.internal_errors:
        raise typer.Exit(1)
    if report.failed:
        raise typer.Exit(2)


def _label(row: dict[str, object]) -> dict[str, object]:
    values: Any = row["values"]
    res: Any = row["resolution"]
    lab = dict(values)
    if res["blue"] is not None or res["red"] is not None:
        lab["R"] = res["blue"] if res["blue"] == res["red"] else f"{res['blue']}/{res['red']}"
    return lab


def _num(v: object) -> str:
    return "" if v is None else num(float(v), ".6f")  # type: ignore[arg-type]


def _print_table(rows: list[dict[str, object]], keys: list[str]) -> None:
    cols: list[tuple[str, Literal["left", "right"]]] = [(k, "right") for k in [*keys, "R"]]
    cols += [("lower", "right"), ("upper", "right"), ("upper - lower", "right"),
             ("status", "left"), ("seconds", "right")]  # fmt: skip
    table = TextTable(cols)
    for r in rows:
        values: Any = r["values"]
        res: Any = r["resolution"]
        lo, up = r["lower_value"], r["upper_value"]
        diff = up - lo if isinstance(lo, float) and isinstance(up, float) else None
        rcol = "" if res["blue"] is None and res["red"] is None else (
            str(res["blue"]) if res["blue"] == res["red"] else f"{res['blue']}/{res['red']}"
        )  # fmt: skip
        table.add_row(
            *[str(values[k]) for k in keys],
            rcol,
            _num(lo),
            _num(up),
            _num(diff),
            str(r["status"]),
            f"{r['seconds']:.2f}",
        )
    print_table(out, table)


def _learn_args(
    learn: bool, seed: int | None, iterations: int | None, budget: float | None,
    resolution: str | None, blue_resolution: str | None, red_resolution: str | None,
    policies: str, tolerance: float | None, max_iterations: int | None,
) -> tuple[int | None, int, float | None] | None:  # fmt: skip
    """``--learn``'s ``(iterations, seed, budget)``, or None; every option that belongs to the
    other way of solving is refused, one line each."""
    problems = []
    if not learn:
        problems += [f"{opt}: only with --learn (it is mftg learn's option)"
                     for opt, v in (("--seed", seed), ("--iterations", iterations),
                                    ("--budget", budget)) if v is not None]  # fmt: skip
        if problems:
            fail(problems)
        return None
    problems += [f"{opt}: not with --learn (the grid solve's option; certificates use the "
                 "game's resolution, mftg certify --resolution another)"
                 for opt, v in (("--resolution", resolution),
                                ("--blue-resolution", blue_resolution),
                                ("--red-resolution", red_resolution)) if v is not None]  # fmt: skip
    problems += [f"{opt}: not with --learn (the grid solve's option)"
                 for opt, v in (("--tolerance", tolerance), ("--max-iterations", max_iterations),
                                ("--policies", None if policies == "full" else policies))
                 if v is not None]  # fmt: skip
    if seed is not None and seed < 0:
        problems.append(f"--seed: must be a non-negative integer, not {seed}")
    if iterations is not None and iterations < 1:
        problems.append(f"--iterations: must be at least 1, not {iterations}")
    if budget is not None and not budget > 0:
        problems.append(f"--budget: must be a positive number of seconds, not {budget}")
    if problems:
        fail(problems)
    return iterations, 0 if seed is None else seed, budget


def _print_learned_table(rows: list[dict[str, object]], keys: list[str]) -> None:
    cols: list[tuple[str, Literal["left", "right"]]] = [(k, "right") for k in keys]
    cols += [("blue guaranteed", "right"), ("red guaranteed", "right"), ("red - blue", "right"),
             ("certificates", "left"), ("status", "left"), ("seconds", "right")]  # fmt: skip
    table = TextTable(cols)
    for r in rows:
        values: Any = r["values"]
        exact = [r.get("blue_exact"), r.get("red_exact")]
        kind = "" if None in exact else "exact" if all(exact) else "exact, bound" if exact[0] \
            else "bound, exact" if exact[1] else "bounds"  # fmt: skip
        table.add_row(*[str(values[k]) for k in keys], _num(r.get("blue_guaranteed")),
                      _num(r.get("red_guaranteed")), _num(r.get("exploitability")), kind,
                      str(r["status"]), f"{r['seconds']:.2f}")  # fmt: skip
    print_table(out, table)
