"""The ``mftg`` command line: thin typer wrappers over plain functions.

Exit codes: 0 success, 2 invalid input (game files, options, results files), 1 internal error,
130 interrupted (Ctrl-C), 143 terminated (SIGTERM). A user mistake never shows a traceback unless
``--debug`` is given; each problem is one line on stderr, usage errors included.
Every command's work is done by a plain function elsewhere; here we parse options and render.
"""

from __future__ import annotations

import math
import traceback
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from typer._click.exceptions import (
    BadParameter,
    MissingParameter,
    NoArgsIsHelpError,
    UsageError,
)
from typer.core import TyperGroup

from . import interrupts
from .errors import UserError
from .game import Team

_STATE = {"debug": False}


def _usage_line(e: UsageError, ctx: typer.Context) -> str:
    """A usage error (typer's own option parsing) as one line naming the option."""
    if e.ctx is not None:
        where = e.ctx.command_path
    else:
        where = " ".join(filter(None, (ctx.command_path, ctx.invoked_subcommand)))
    param = getattr(e, "param", None)
    if isinstance(e, BadParameter) and not isinstance(e, MissingParameter) and param is not None:
        what = f"{'/'.join(param.opts)}: invalid value: {e.message}"
    else:
        what = f"{where}: {e.format_message()}"
    return " ".join(f"{what} (see '{where} -h')".split())


class _Group(TyperGroup):
    """Maps exceptions to exit codes, for the console script and CliRunner alike."""

    def parse_args(self, ctx: typer.Context, args: list[str]) -> list[str]:  # type: ignore[override]
        try:
            return super().parse_args(ctx, args)
        except NoArgsIsHelpError:
            raise
        except UsageError as e:
            typer.echo(_usage_line(e, ctx), err=True)
            ctx.exit(2)
        raise AssertionError("unreachable")

    def invoke(self, ctx: typer.Context) -> object:  # type: ignore[override]
        try:
            rv = super().invoke(ctx)
            interrupts.check()  # an interrupt swallowed by compiled code still exits 130
            return rv
        except NoArgsIsHelpError:
            raise
        except UsageError as e:
            typer.echo(_usage_line(e, ctx), err=True)
            ctx.exit(2)
        except (typer.TyperException, typer.Exit, typer.Abort):
            raise
        except UserError as e:
            if _STATE["debug"]:
                traceback.print_exc()
            for line in e.problems:
                typer.echo(line, err=True)
            ctx.exit(2)
        except interrupts.Terminated:
            typer.echo("terminated", err=True)
            ctx.exit(143)
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            ctx.exit(130)
        except BrokenPipeError:
            raise  # typer exits quietly when stdout is closed (mftg ... | head)
        except Exception as e:
            if _STATE["debug"]:
                traceback.print_exc()
            else:
                typer.echo(
                    f"internal error: {type(e).__name__}: {e} (run with --debug for a traceback)",
                    err=True,
                )
            ctx.exit(1)
        return None


app = typer.Typer(
    cls=_Group,
    add_completion=False,
    no_args_is_help=True,
    help="Zero-sum mean-field team games: solve the coordinator game, roll out finite teams, "
    "and measure the suboptimality gap.",
    context_settings={"help_option_names": ["-h", "--help"]},
)

out = Console(soft_wrap=True)
err = Console(stderr=True, soft_wrap=True)


@app.callback()
def _root(
    debug: Annotated[
        bool, typer.Option("--debug", help="Show tracebacks for errors (for bug reports).")
    ] = False,
) -> None:
    _STATE["debug"] = debug


def fail(problems: list[str] | str) -> None:
    """Raise a user error from CLI option checks."""
    raise UserError(problems)


# --------------------------------------------------------------------------- validate
@app.command()
def validate(
    game: Annotated[Path, typer.Argument(help="Game file (YAML), see docs/game-format.md.")],
) -> None:
    """Check a game file and print a summary of the game (or one line per problem, exit 2)."""
    from .compile import load_game
    from .summary import game_summary

    g = load_game(game)
    # The summary is plain text: state lists like [x1, x2] must not be read as rich markup.
    out.print(game_summary(g), markup=False, highlight=False, soft_wrap=True)


# --------------------------------------------------------------------------- solve
def _parse_bytes(text: str | None, option: str) -> int | None:
    """``--max-memory 8G`` / ``512M`` / ``1.5GiB`` / plain bytes."""
    if text is None:
        return None
    units = {"": 1, "b": 1, "k": 1024, "m": 1024**2, "g": 1024**3, "t": 1024**4}
    t = text.strip().lower().removesuffix("ib").removesuffix("b")
    num, unit = (t[:-1], t[-1]) if t and t[-1] in "kmgt" else (t, "")
    try:
        value = float(num) * units[unit]
    except ValueError:
        fail(f"{option}: not a size: {text!r} (use e.g. 512M or 8G)")
    if not math.isfinite(value):
        fail(f"{option}: not a size: {text!r} (use e.g. 512M or 8G)")
    if value <= 0:
        fail(f"{option}: must be positive, not {text!r}")
    return int(value)


def _fmt_vec(v: object) -> str:
    return "[" + ", ".join(f"{x:.4f}" for x in v) + "]"  # type: ignore[attr-defined]


@app.command()
def solve(
    game: Annotated[Path, typer.Argument(help="Game file (YAML).")],
    resolution: Annotated[
        int | None,
        typer.Option("--resolution", "-r", help="Grid resolution R for both teams.", min=1),
    ] = None,
    blue_resolution: Annotated[
        int | None, typer.Option("--blue-resolution", help="Blue's grid resolution.", min=1)
    ] = None,
    red_resolution: Annotated[
        int | None, typer.Option("--red-resolution", help="Red's grid resolution.", min=1)
    ] = None,
    output: Annotated[
        Path | None,
        typer.Option("--output", "-o", help="Results file [default: results/<name>-r<R>.h5]."),
    ] = None,
    max_memory: Annotated[
        str | None,
        typer.Option(
            "--max-memory",
            help="Refuse a solve estimated to need more (e.g. 4G) [default: 80% of free memory].",
        ),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object, no progress.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Solve the coordinator game: lower and upper value tables, reachable sets and coordination
    policies on simplex grids, written to an HDF5 results file."""
    import json

    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from .jobs import plan_solve, run_solve

    limit = _parse_bytes(max_memory, "--max-memory")
    plan = plan_solve(game, resolution, blue_resolution, red_resolution, output, limit)
    show = not (as_json or quiet)
    if show:
        from .memory import format_bytes

        err.print(
            f"grid: blue {plan.grid_points_blue} x red {plan.grid_points_red} = "
            f"{plan.grid_points_blue * plan.grid_points_red} mean-field pairs "
            f"(resolution {plan.resolution_blue}/{plan.resolution_red}), "
            f"T = {plan.game.horizon}, memory ~{format_bytes(plan.memory_bytes)}",
            highlight=False,
        )
    if show:
        with Progress(
            TextColumn("solving {task.description}"),
            BarColumn(),
            TextColumn("{task.completed}/{task.total} points"),
            TimeElapsedColumn(),
            console=err,
            transient=True,
        ) as bar:
            task = bar.add_task("", total=None)

            def progress(stage: str, done: int, total: int) -> None:
                interrupts.check()
                bar.update(task, description=stage, completed=done, total=total)

            report = run_solve(plan, progress)
    else:
        report = run_solve(plan, lambda stage, done, total: interrupts.check())
    if as_json:
        out.print_json(json.dumps(report.to_json()))
        return
    if quiet:
        out.print(str(plan.output), highlight=False)
        return
    g = plan.game
    out.print(f"wrote {plan.output}  ({report.seconds:.2f} s)", highlight=False)
    if report.lower_value is None:
        out.print("(no initial mean fields in the game file: no values at a start point)")
        return
    assert g.blue.initial is not None and g.red.initial is not None
    out.print(
        f"at mu0 = {_fmt_vec(g.blue.initial)}, nu0 = {_fmt_vec(g.red.initial)}:  "
        f"lower (max-min) = {report.lower_value:.6f}   upper (min-max) = "
        f"{report.upper_value:.6f}",
        highlight=False,
    )
    for kind, label in (("maxmin", "max-min"), ("minmax", "min-max")):
        out.print(f"{label} trajectory:", highlight=False)
        for step in report.trajectories[kind]:
            out.print(
                f"  t={step['t']}: mu = {_fmt_vec(step['mu'])}  nu = {_fmt_vec(step['nu'])}",
                highlight=False,
            )
            if "blue_local" in step:
                out.print(f"       blue plays {_fmt_local(step['blue_local'], g.blue)}",
                          highlight=False, markup=False)  # fmt: skip
                out.print(f"       red plays  {_fmt_local(step['red_local'], g.red)}",
                          highlight=False, markup=False)  # fmt: skip


def _fmt_local(local: object, team: Team) -> str:
    """``x1: u1 0.71, u2 0.29 | x2: u1 1`` (actions with probability 0 left out)."""
    rows = []
    for s, row in zip(team.states, local, strict=True):  # type: ignore[call-overload]
        acts = ", ".join(
            f"{a} {p:.4g}" for a, p in zip(team.actions, row, strict=True) if p > 1e-12
        )
        rows.append(f"{s}: {acts}")
    return " | ".join(rows)


# --------------------------------------------------------------------------- evaluate
_BLUE_HELP = (
    "Blue team strategy: maxmin (the coordinator's max-min policy, default), reply (Blue's reply "
    "in the min-max), uniform, policy:FILE (fixed local policies, see README), best-response "
    "(exact finite-population best response to Red's strategy, small N)."
)
_RED_HELP = (
    "Red team strategy: minmax (the coordinator's min-max policy, default), response (Red's "
    "reply in the max-min), uniform, policy:FILE, best-response (exact best response to Blue's "
    "strategy, small N)."
)


def _read_result(path: Path) -> tuple[object, object]:
    """``(Solution, CompiledGame)`` from a results file (a seam for tests)."""
    from .results_file import read_solution

    return read_solution(path)


@app.command()
def evaluate(
    result: Annotated[Path, typer.Argument(help="Results file written by `mftg solve`.")],
    n: Annotated[
        int | None, typer.Option("--n", help="Total agents N; N1 = round(rho N), N2 = N - N1.")
    ] = None,
    n1: Annotated[int | None, typer.Option("--n1", help="Blue agents (with --n2).")] = None,
    n2: Annotated[int | None, typer.Option("--n2", help="Red agents (with --n1).")] = None,
    blue: Annotated[str, typer.Option("--blue", help=_BLUE_HELP)] = "maxmin",
    red: Annotated[str, typer.Option("--red", help=_RED_HELP)] = "minmax",
    # the defaults are rollouts.DEFAULT_EPISODES / DEFAULT_MAX_STATES (tests check they agree)
    episodes: Annotated[int, typer.Option("--episodes", help="Monte Carlo episodes.")] = 10_000,
    seed: Annotated[int, typer.Option("--seed", help="Random seed (same seed, same numbers).")] = 0,
    exact: Annotated[
        bool, typer.Option("--exact", help="Exact expectation over count vectors (small N).")
    ] = False,
    mu0: Annotated[
        str | None, typer.Option("--mu0", help="Blue initial mean field, e.g. x1=0.5,x2=0.5.")
    ] = None,
    nu0: Annotated[
        str | None, typer.Option("--nu0", help="Red initial mean field, e.g. y1=1.")
    ] = None,
    max_states: Annotated[
        int,
        typer.Option("--max-states", help="Largest number of joint count vectors for --exact."),
    ] = 20_000,
    max_memory: Annotated[
        str | None,
        typer.Option(
            "--max-memory",
            help="Refuse --exact when estimated to need more (e.g. 4G) [default: 80% of free "
            "memory].",
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Roll out team strategies in a finite population (N1 Blue, N2 Red agents) and report the
    expected return (Monte Carlo, or exact with --exact)."""
    import json

    from . import rollouts

    if n is not None and (n1 is not None or n2 is not None):
        fail("--n: give either --n or both --n1 and --n2, not both")
    if n is None and (n1 is None or n2 is None):
        fail("--n: give the population size: --n N, or --n1 N1 --n2 N2")
    if n is not None and n <= 0:
        fail(f"--n: must be a positive number of agents, not {n}")
    for opt, v in (("--n1", n1), ("--n2", n2)):
        if v is not None and v <= 0:
            fail(f"{opt}: must be at least 1 (each team needs an agent), not {v}")
    if not exact and episodes < 2:
        fail(f"--episodes: must be at least 2, not {episodes}")
    if max_states <= 0:
        fail(f"--max-states: must be positive, not {max_states}")
    if seed < 0:
        fail(f"--seed: must be a non-negative integer, not {seed}")
    limit = _parse_bytes(max_memory, "--max-memory")
    solution, game = _read_result(result)
    from .game import CompiledGame
    from .solution import Solution

    assert isinstance(game, CompiledGame) and isinstance(solution, Solution)
    if n is not None:
        n1, n2 = rollouts.split_population(game.rho, n)
    assert n1 is not None and n2 is not None
    mu = rollouts.parse_distribution(mu0, game.blue, "--mu0") if mu0 is not None else None
    nu = rollouts.parse_distribution(nu0, game.red, "--nu0") if nu0 is not None else None
    if as_json:
        res = rollouts.evaluate(
            game, solution, n1, n2, blue, red, episodes, seed, exact, mu, nu, max_states,
            max_memory=limit,
        )  # fmt: skip
        out.print_json(json.dumps(res.to_json()))
        return
    from rich.progress import Progress

    with Progress(console=err, transient=True) as bar:
        task = bar.add_task("exact" if exact else "episodes", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        res = rollouts.evaluate(
            game, solution, n1, n2, blue, red, episodes, seed, exact, mu, nu, max_states, progress,
            max_memory=limit,
        )  # fmt: skip
    out.print(_evaluate_table(res))


def _evaluate_table(res: object) -> object:
    from rich.table import Table

    from .rollouts import EvalResult

    assert isinstance(res, EvalResult)

    def dist(states: tuple[str, ...], p: list[float], k: list[int]) -> str:
        return ", ".join(f"{s}={v:.6g} ({c})" for s, v, c in zip(states, p, k, strict=True))

    def num(v: float | None) -> str:
        return "-" if v is None else f"{v:.6f}"

    t = Table(title=f"evaluate: blue {res.blue} vs red {res.red}", show_header=False)
    t.add_column("quantity", style="bold")
    t.add_column("value")
    t.add_row("N1, N2", f"{res.n1}, {res.n2}")
    mu0 = dist(res.blue_states, res.mu0.tolist(), res.mu0_counts.tolist())
    nu0 = dist(res.red_states, res.nu0.tolist(), res.nu0_counts.tolist())
    t.add_row("initial mu (counts)", mu0)
    t.add_row("initial nu (counts)", nu0)
    if res.exact:
        t.add_row("mode", f"exact ({res.exact_support:,} joint count vectors at most)")
    else:
        t.add_row("episodes, seed", f"{res.episodes:,}, {res.seed}")
    t.add_row("mean return", num(res.mean))
    t.add_row("standard error", num(res.stderr))
    t.add_row("95% CI", f"[{res.ci95[0]:.6f}, {res.ci95[1]:.6f}]")
    t.add_row("coordinator lower value", num(res.lower_value))
    t.add_row("coordinator upper value", num(res.upper_value))
    t.add_row("mean - lower", num(res.gap))
    t.add_row("time", f"{res.seconds:.2f} s")
    return t


# --------------------------------------------------------------------------- gap
@app.command()
def gap(
    result: Annotated[Path, typer.Argument(help="Results file written by `mftg solve`.")],
    n: Annotated[
        str,
        typer.Option(
            "--n", help="Total populations N, comma-separated; N1 = round(rho N), N2 = N - N1."
        ),
    ] = "8,16,40,80,160,400,800",
    # the defaults are gap.DEFAULT_EPISODES / DEFAULT_EXACT_UP_TO (tests check they agree)
    episodes: Annotated[
        int, typer.Option("--episodes", help="Monte Carlo episodes per value (large N).")
    ] = 10_000,
    seed: Annotated[int, typer.Option("--seed", help="Random seed (same seed, same numbers).")] = 0,
    side: Annotated[
        str,
        typer.Option(
            "--side",
            help="blue: Blue's maxmin against Red's minmax, response and best response; red: the "
            "mirror (Red's minmax against maxmin, reply, best response); both.",
        ),
    ] = "blue",
    exact_up_to: Annotated[
        int,
        typer.Option(
            "--exact-up-to",
            metavar="STATES",
            help="Exact values up to this many joint count states (above: Monte Carlo, and the "
            "best response is skipped when more states are reachable at a decision time).",
        ),
    ] = 20_000,
    max_memory: Annotated[
        str | None,
        typer.Option(
            "--max-memory",
            help="Exact values and best responses only when estimated to need at most this "
            "much memory (e.g. 4G) [default: 80% of free memory].",
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    csv_path: Annotated[
        Path | None, typer.Option("--csv", help="Write the table as CSV to PATH.")
    ] = None,
    plot: Annotated[
        Path | None,
        typer.Option("--plot", help="Write a PNG: |gap| against N, log-log, N^-1/2 reference."),
    ] = None,
) -> None:
    """Suboptimality of the coordinator strategies in finite populations, against N.

    For each N the deployed team's worst value over its opponents (including the exact
    best response) is compared with the coordinator value; the log-log slope of the gap
    against min(N1, N2) is fitted and shown next to the paper's rate -0.5.
    """
    import json

    from . import gap as gapmod
    from .results_file import read_solution

    ns = gapmod.parse_ns(n)
    if side not in gapmod.SIDE_CHOICES:
        fail(f"--side: must be blue, red or both, not {side!r}")
    if episodes < 2:
        fail(f"--episodes: must be at least 2, not {episodes}")
    if exact_up_to < 0:
        fail(f"--exact-up-to: must be >= 0, not {exact_up_to}")
    if csv_path is not None:
        gapmod.check_output_path(csv_path, "--csv")
    if plot is not None:
        gapmod.check_output_path(plot, "--plot")
    for opt, path in (("--csv", csv_path), ("--plot", plot)):
        if path is not None and path.exists() and result.exists() and path.samefile(result):
            fail(f"{opt}: {path} is the results file itself (it would be overwritten)")
    if csv_path is not None and plot is not None and csv_path.resolve() == plot.resolve():
        fail(f"--plot: {plot} is also the --csv output")
    if seed < 0:
        fail(f"--seed: must be a non-negative integer, not {seed}")
    limit = _parse_bytes(max_memory, "--max-memory")
    solution, game = read_solution(result)
    if as_json:
        report = gapmod.gap_study(
            game, solution, ns, episodes, seed, side, exact_up_to, max_memory=limit
        )
    else:
        from rich.progress import Progress

        with Progress(console=err, transient=True) as bar:
            task = bar.add_task("gap", total=None)

            def progress(done: int, total: int, label: str) -> None:
                bar.update(task, completed=done, total=total, description=label)

            report = gapmod.gap_study(
                game, solution, ns, episodes, seed, side, exact_up_to, progress=progress,
                max_memory=limit,
            )  # fmt: skip
    written = []
    if csv_path is not None:
        written.append(gapmod.write_csv(report, csv_path))
    if plot is not None:
        written.append(gapmod.write_plot(report, plot))
    if as_json:
        out.print_json(json.dumps(report.to_json()))
    else:
        for s in report.sides:
            out.print(_gap_table(report, s))
            skipped = [
                f"  N={row.n}: {r.opponent} skipped: {r.skipped}"
                for row in report.side_rows(s)
                for r in row.results
                if r.skipped is not None
            ]
            for line in skipped:
                out.print(line, highlight=False)
    for path in written:
        err.print(f"wrote {path}", highlight=False)


def _gap_table(report: object, side: str) -> object:
    from rich import box
    from rich.table import Table

    from .gap import DEPLOYED, OPPONENTS, PAPER_RATE, GapReport

    assert isinstance(report, GapReport)
    rows = report.side_rows(side)
    if side == "blue":
        ref_name, ref = "lower", report.lower_value
    else:
        ref_name, ref = "upper", report.upper_value
    worst = "worst" if side == "blue" else "best"
    t = Table(
        title=(
            f"gap: {side} plays {DEPLOYED[side]} ({ref_name} value {ref:.6f} at the initial pair)"
        ),
        box=box.SIMPLE_HEAD,
        pad_edge=False,
    )
    for col in ("N", "N1", "N2"):
        t.add_column(col, justify="right")
    for opp in OPPONENTS[side]:
        t.add_column(opp.replace("-", "\n"), justify="right")
    t.add_column(worst, justify="right")
    t.add_column("gap", justify="right")

    def num(v: float, se: float, exact: bool) -> str:
        return f"{v:.5f}" if exact else f"{v:.5f}\n±{se:.1g}"

    for row in rows:
        cells = [str(row.n), str(row.n1), str(row.n2)]
        for r in row.results:
            cell = "skipped" if r.value is None else num(r.value, r.stderr, r.exact)
            cells.append(f"[bold]{cell}[/bold]" if r.opponent == row.opponent else cell)
        gap = f"{row.gap:.4g}" + (f"\n±{row.stderr:.1g}" if row.stderr > 0 else "")
        cells += [f"{row.value:.5f}", gap]
        t.add_row(*cells)
    slope, se = report.slopes[side]
    fit = "-" if slope is None else f"{slope:.3f}" + ("" if se is None else f" ± {se:.3f}")
    t.caption = (
        f"slope of log|gap| against log min(N1, N2): {fit} (paper: {PAPER_RATE}); "
        f"gap = {'reference - worst' if side == 'blue' else 'best - reference'}, reference = "
        f"{ref_name} value at each N's initial counts; bold: the opponent attaining it; "
        "± = Monte Carlo standard error (others exact)"
    )
    return t


# --------------------------------------------------------------------------- inspect
def _read_text(path: Path, option: str) -> str:
    """A game file's text exactly as ``load_game`` reads it (UTF-8, newlines untouched)."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        fail(f"{option}: {path}: no such file")
    except IsADirectoryError:
        fail(f"{option}: {path}: is a directory, not a game file")
    except OSError as e:
        fail(f"{option}: {path}: cannot read: {e.strerror or e}")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        fail(f"{option}: {path}: not UTF-8 text (byte {e.start})")
    raise AssertionError("unreachable")


def _size(n: object) -> str:
    b = float(n)  # type: ignore[arg-type]
    for unit in ("bytes", "KiB", "MiB", "GiB"):
        if b < 1024 or unit == "GiB":
            return f"{int(b)} bytes" if unit == "bytes" else f"{b:.1f} {unit}"
        b /= 1024
    raise AssertionError("unreachable")


def _mapping(v: object, unit: str = "") -> str:
    if isinstance(v, dict):
        return ", ".join(f"{k}={x}{unit}" for k, x in v.items()) or "(none)"
    return "-" if v is None else str(v)


@app.command("inspect")
def inspect_result(
    result: Annotated[Path, typer.Argument(help="Results file written by `mftg solve`.")],
    game: Annotated[
        Path | None,
        typer.Option(
            "--game",
            help="Check that this game file is the one the results were solved from (exit 2 "
            "when its text differs from the embedded game).",
        ),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object (embedded game text included).")
    ] = False,
) -> None:
    """Show a results file's provenance and tables; exit 2 if it is damaged.

    Provenance: format, mftg version, game and its sha256, creation time, resolutions, options
    and timings. Tables: every dataset's path, shape, dtype, compression and stored size.
    """
    import json

    from .results_file import check_same_game, describe

    info = describe(result)
    if game is not None:
        text = _read_text(game, "--game")
        check_same_game(str(info["game_yaml"]), text, str(game), result)
        info["game_file"] = {"path": str(game), "same_text": True}
    if as_json:
        out.print_json(json.dumps(info))
        return
    res, pts = info["resolution"], info["grid_points"]
    assert isinstance(res, dict) and isinstance(pts, dict)
    rows = [
        ("results file", f"{info['path']} ({_size(info['file_bytes'])})"),
        ("format", f"{info['format']}, format_version {info['format_version']}"),
        ("mftg_version", str(info["mftg_version"])),
        ("game", f"{info['game_name']} (T = {info['horizon']})"),
        ("game_sha256", str(info["game_sha256"])),
    ]
    if game is not None:
        rows.append(("game file", f"{game}: same text as the embedded game"))
    rows += [
        ("created", str(info["created"])),
        (
            "resolution",
            f"blue {res['blue']}, red {res['red']} ({pts['blue']} x {pts['red']} grid points)",
        ),
        ("solve_seconds", str(info["solve_seconds"])),
        ("options", _mapping(info["options"])),
        ("timings", _mapping(info["timings"], " s")),
    ]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        out.print(f"{key:<{width}}  {value}", markup=False, highlight=False)
    datasets = info["datasets"]
    assert isinstance(datasets, list)
    table = [("dataset", "shape", "dtype", "compression", "stored")]
    for d in datasets:
        comp = d["compression"] or "none"
        if d["compression_opts"] is not None:
            comp += f" {d['compression_opts']}"
        if d["shuffle"]:
            comp += " + shuffle"
        shape = "(" + ", ".join(map(str, d["shape"])) + ")"
        table.append((d["path"], shape, d["dtype"], comp, _size(d["stored_bytes"])))
    widths = [max(len(r[i]) for r in table) for i in range(5)]
    out.print("tables:", highlight=False)
    for r in table:  # plain aligned text: never truncated to the terminal width
        cells = [f"{c:<{w}}" for c, w in zip(r[:4], widths[:4], strict=True)]
        out.print("  " + "  ".join([*cells, f"{r[4]:>{widths[4]}}"]), markup=False,
                  highlight=False)  # fmt: skip


def main() -> None:
    """Console-script entry point."""
    interrupts.install()
    try:
        app(prog_name="mftg")
    except KeyboardInterrupt as e:  # outside a command (while parsing), or raised again
        typer.echo("terminated" if isinstance(e, interrupts.Terminated) else "interrupted",
                   err=True)  # fmt: skip
        raise SystemExit(143 if isinstance(e, interrupts.Terminated) else 130) from None


if __name__ == "__main__":  # pragma: no cover
    main()
