"""``mftg gap RESULT.h5``: suboptimality of the coordinator strategies against N."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import typer

from .app import (
    EpisodesOpt,
    JsonFlag,
    MaxMemoryOpt,
    Mu0Opt,
    NListOpt,
    Nu0Opt,
    PlotOpt,
    QuietFlag,
    ResultArg,
    SeedOpt,
    app,
    err,
    fail,
    out,
    parse_bytes,
    print_report,
)
from .tables import Cell, TextTable, num, print_table

if TYPE_CHECKING:
    from ..coordinator.solution import Solution
    from ..finite.gap import DeployedStrategies, FloatArray, GapReport
    from ..game.compiled import CompiledGame, Team
    from ..learned.solution import LearnedSolution


_DEPLOY_BLUE = ("Deploy this Blue strategy instead of the file's: any strategy evaluate takes "
                "(uniform, policy:FILE, python:FILE.py:NAME, maxmin, learned, ...). It is "
                "certified first, and its certificate is the reference; RESULT may then be a "
                "game file.")  # fmt: skip
_DEPLOY_RED = ("Deploy this Red strategy instead of the file's (as --blue; with --red alone, "
               "--side is red).")  # fmt: skip


@app.command(
    short_help="Suboptimality of the coordinator strategies against N, with the fitted rate.",
)
def gap(
    result: ResultArg,
    n: NListOpt = None,
    # the defaults are gap.DEFAULT_EPISODES / DEFAULT_EXACT_UP_TO (tests check they agree)
    episodes: EpisodesOpt = 10_000,
    seed: SeedOpt = 0,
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
            "best response is skipped when more states are reachable at a decision time); 0: "
            "every value by Monte Carlo, no best response.",
        ),
    ] = 20_000,
    max_memory: MaxMemoryOpt = None,
    reference: Annotated[
        str,
        typer.Option(
            "--reference",
            help="coordinator: the gap is measured against the coordinator value at each N's "
            "initial counts; finite: against the finite game's own value (J^{N*} bracket, `mftg "
            "finite`) where it fits --exact-up-to and --max-memory, else the coordinator value.",
        ),
    ] = "coordinator",
    mu0: Mu0Opt = None,
    nu0: Nu0Opt = None,
    as_json: JsonFlag = False,
    quiet: QuietFlag = False,
    csv_path: Annotated[
        Path | None, typer.Option("--csv", help="Also write the table as CSV to PATH.")
    ] = None,
    plot: PlotOpt = None,
    blue: Annotated[str | None, typer.Option("--blue", help=_DEPLOY_BLUE)] = None,
    red: Annotated[str | None, typer.Option("--red", help=_DEPLOY_RED)] = None,
) -> None:
    """Suboptimality of the coordinator strategies in finite populations, against N.

    For each N the deployed team's worst value over its opponents (including the exact
    best response) is compared with the coordinator value; the log-log slope of the gap
    against min(N1, N2) is fitted over the rows whose gap is positive and exceeds two standard
    errors (column "fit"; a gap at or below the reference, or within noise, is no evidence of a
    rate) and shown next to the paper's rate -0.5: no rate when fewer than 3 rows qualify,
    flagged unreliable when its standard error exceeds half its size. --plot draws the table's
    gaps against min(N1, N2), log-log, with the same fit.
    """

    from ..finite import gap as gapmod
    from ..plots.common import format_of
    from ..plots.gap import write_plot
    from ..runtime.outputs import check_writable, write_csv
    from ..runtime.results_file import read_solution

    ns = None if n is None else gapmod.parse_ns(n)
    if side not in gapmod.SIDE_CHOICES:
        fail(f"--side: must be blue, red or both, not {side!r}")
    if episodes < 2:
        fail(f"--episodes: must be at least 2, not {episodes}")
    if exact_up_to < 0:
        fail(f"--exact-up-to: must be >= 0, not {exact_up_to}")
    if reference not in gapmod.REFERENCE_CHOICES:
        fail(f"--reference: must be coordinator or finite, not {reference!r}")
    if csv_path is not None:
        check_writable(csv_path, "--csv")
    if plot is not None:
        check_writable(plot, "--plot")
    for opt, path in (("--csv", csv_path), ("--plot", plot)):
        if path is not None and path.exists() and result.exists() and path.samefile(result):
            fail(f"{opt}: {path} is the results file itself (it would be overwritten)")
    if csv_path is not None and plot is not None and csv_path.resolve() == plot.resolve():
        fail(f"--plot: {plot} is also the --csv output")
    if plot is not None:
        format_of(plot, "--plot")  # before the study: .png, .svg or .pdf
    if seed < 0:
        fail(f"--seed: must be a non-negative integer, not {seed}")
    limit = parse_bytes(max_memory, "--max-memory")
    from .linear_quadratic import is_lq_results_file, lq_gap_report

    if is_lq_results_file(result):  # all exact: Monte Carlo and finite-game options mean nothing
        given = {"--episodes": None if episodes == 10_000 else episodes,
                 "--seed": seed or None, "--exact-up-to": None if exact_up_to == 20_000 else
                 exact_up_to, "--max-memory": max_memory, "--mu0": mu0, "--nu0": nu0,
                 "--reference": None if reference == "coordinator" else reference,
                 "--blue": blue, "--red": red}
        report = lq_gap_report(result, ns, side, as_json or quiet, given)
    else:
        from ..runtime.results_file import LEARNED_KIND, read_learned_solution, results_kind

        solution: Solution | LearnedSolution | DeployedStrategies
        if blue is not None or red is not None:  # strategies given: each certified, then deployed
            if red is not None and blue is None and side == "blue":
                side = "red"
            if exact_up_to == 0 and (blue is None or red is None):
                fail(f"--exact-up-to 0: skips the exact best response, the only opponent of "
                     f"--{'blue' if red is None else 'red'}'s strategy; deploy the other team's "
                     "strategy too, or leave --exact-up-to out")  # fmt: skip
            solution, game = _deployed(result, blue, red, side, mu0, nu0, as_json or quiet)
        elif results_kind(result) == LEARNED_KIND:  # networks: the certificates are the reference
            solution, game = read_learned_solution(result)
            if not solution.certificates:  # learned with --no-certify: certify now
                from ..runtime.learning import certify_learned

                if not (as_json or quiet):
                    err.print(f"gap: {result} holds no certificates (learned with --no-certify):"
                              " certifying both strategies first", highlight=False)
                certify_learned(game, solution)
        else:
            solution, game = read_solution(result, load_policies=False)  # values suffice
        start = _start(game, mu0, nu0)
        kwargs = dict(max_memory=limit, reference=reference)
        if as_json or quiet:
            report = gapmod.gap_study(
                game, solution, ns, episodes, seed, side, exact_up_to, *start, **kwargs  # type: ignore[arg-type]
            )
        else:
            from rich.progress import Progress

            with Progress(console=err, transient=True) as bar:
                task = bar.add_task("gap", total=None)

                def progress(done: int, total: int, label: str) -> None:
                    bar.update(task, completed=done, total=total, description=label)

                report = gapmod.gap_study(
                    game, solution, ns, episodes, seed, side, exact_up_to, *start,
                    progress=progress, **kwargs,  # type: ignore[arg-type]
                )  # fmt: skip
    written = []
    if csv_path is not None:
        written.append(write_csv(gapmod.csv_rows(report), csv_path))
    if plot is not None:
        written.append(write_plot(report, plot))

    def text() -> None:
        chosen = report.options.get("n_chosen")
        if chosen:
            out.print(f"populations chosen: {chosen}", highlight=False, markup=False)
        for s in report.sides:
            print_table(out, _gap_table(report, s))
            skipped = [
                f"  N={row.n}: {r.opponent} skipped: {r.skipped}"
                for row in report.side_rows(s)
                for r in row.results
                if r.skipped is not None
            ]
            used = ("the certified guarantee used" if report.options.get("learned") is not None
                    else "coordinator value used")  # fmt: skip
            skipped += [
                f"  N={row.n}: finite reference skipped ({used}): {row.reference_skipped}"
                for row in report.side_rows(s)
                if row.reference_skipped is not None
            ]
            for line in skipped:
                out.print(line, highlight=False, markup=False)

    print_report(as_json, quiet, report.to_json, text, written)


def _deployed(
    result: Path, blue: str | None, red: str | None, side: str, mu0: str | None,
    nu0: str | None, silent: bool,
) -> tuple[DeployedStrategies, CompiledGame]:  # fmt: skip
    """``--blue/--red SPEC``: the strategies to deploy (specs as evaluate takes them, from
    RESULT's solution when it is a results file, else RESULT a game file), each certified from
    the study's initial pair (``mftg certify``'s defaults), as
    :class:`~mftg_cli.finite.gap.DeployedStrategies`."""
    from ..certificates import certify_pair
    from ..finite.gap import DeployedStrategies
    from ..finite.strategies import make_strategy
    from ..game.compile import load_game
    from ..runtime.results_file import (
        LEARNED_KIND,
        read_learned_solution,
        read_solution,
        results_kind,
    )

    specs = {s: v for s, v in (("blue", blue), ("red", red)) if v is not None}
    for s in ("blue", "red") if side == "both" else (side,):
        if s not in specs:
            fail(f"--side {side}: give --{s} SPEC too (deployed: "
                 f"{', '.join(f'--{k}' for k in specs)})")  # fmt: skip
    sol: Solution | LearnedSolution | None = None
    if result.suffix.lower() in (".yaml", ".yml"):
        game = load_game(result)
    elif results_kind(result) == LEARNED_KIND:
        sol, game = read_learned_solution(result)
    else:
        sol, game = read_solution(result, load_policies=False)
    for s, v in specs.items():  # the study's own opponent; it needs the N it is run at
        if v.partition(":")[0] == "best-response":
            fail(f"--{s}: {v} plays count allocations (a best response), not a team strategy "
                 "to deploy; the study plays it against the deployed team at every N")  # fmt: skip
    strategies = {s: make_strategy(v, s, game, sol) for s, v in specs.items()}
    start = _start(game, mu0, nu0)
    if not silent:
        err.print(f"gap: certifying {', '.join(f'--{s} {v}' for s, v in specs.items())} first "
                  "(the reference)", highlight=False)  # fmt: skip
    rep = certify_pair(game, dict(strategies), start[0], start[1])
    return DeployedStrategies(strategies, rep.to_json()), game


def _start(game: CompiledGame, mu0: str | None, nu0: str | None) -> list[FloatArray]:
    """The study's initial pair: ``--mu0``/``--nu0`` where given, else the game's."""
    from ..finite.rollouts import parse_distribution

    return [parse_distribution(text, team, opt) if text is not None else initial_of(team, opt)
            for text, team, opt in ((mu0, game.blue, "--mu0"), (nu0, game.red, "--nu0"))]


def initial_of(team: Team, option: str) -> FloatArray:
    """A team's initial mean field from the game, or a one-line error naming ``option``."""
    import numpy as np

    if team.initial is None:
        fail(f"{option}: the game has no {team.name}.initial; give {option} STATE=P,...")
    return np.asarray(team.initial, dtype=np.float64)


def _gap_table(report: GapReport, side: str) -> TextTable:
    from ..finite.gap import PAPER_RATE

    rows = report.side_rows(side)
    if side == "blue":
        ref_name, ref = "lower", report.lower_value
    else:
        ref_name, ref = "upper", report.upper_value
    learned = report.options.get("learned") is not None
    if learned:  # a learned solution: its certified guarantee, no coordinator value
        ref_name = f"{'Blue' if side == 'blue' else 'Red'}'s certified guarantee"
    worst = "worst" if side == "blue" else "best"
    finite = report.options.get("reference") == "finite"
    product = any(r.populations for r in rows)
    cols: list[tuple[str, Literal["left", "right"]]] = [
        ("N", "right"), ("N1", "right"), ("N2", "right"),
        *((("sub-populations", "left"), ("min N_p", "right")) if product else ()),
        *((opp, "right") for opp in _named(report, side)[1]),
    ]  # fmt: skip
    if finite:
        cols.append(("reference", "right"))
    cols += [(worst, "right"), ("gap", "right"), ("fit", "left"), ("exact", "left")]
    what = ref_name if learned else f"{ref_name} value"
    t = TextTable(
        cols,
        title=f"gap: {side} plays {_named(report, side)[0]} ({what} {num(ref, '.6f')} "
        "at the initial pair)",
    )

    def value(v: float, se: float, exact: bool) -> list[str]:
        return [num(v, ".5f")] if exact else [num(v, ".5f"), f"±{se:.1g}"]

    for row in rows:
        cells: list[str | list[str] | Cell] = [str(row.n), str(row.n1), str(row.n2)]
        if product:
            from .evaluate import sizes_text

            cells += [sizes_text(row.populations).replace(": ", " ").replace(",", ""),
                      str(row.n_min)]  # fmt: skip
        for r in row.results:
            parts = ["skipped"] if r.value is None else value(r.value, r.stderr, r.exact)
            cells.append(Cell(parts, bold=r.opponent == row.opponent))
        gap = [num(row.gap, ".4g")] + ([f"±{row.stderr:.1g}"] if row.stderr > 0 else [])
        if finite:
            kind = {"finite": "J^N*", "certificate": "cert."}.get(row.reference_kind, "coord.")
            cells.append([kind, num(row.reference, ".5f")])
            if row.gap_bracket is not None and row.gap_bracket[0] != row.gap_bracket[1]:
                lo, hi = row.gap_bracket
                gap.append(f"[{num(lo, '.4g')}, {num(hi, '.4g')}]")
        cells += [num(row.value, ".5f"), gap, report.row_status(row), "yes" if row.exact else "no"]
        t.add_row(*cells)
    rate = report.rate(side)
    if finite:
        fallback = (f"cert.: {ref_name} at the game's initial pair" if learned else
                    f"coord.: the {ref_name} coordinator value at the N's initial counts")
        ref_text = (
            "J^N*: the finite game's value (`mftg finite`; the gap is the upper end of the "
            "bracket of J^N* - worst, shown beside it when the ends differ), "
            f"{fallback}"
        )
    elif report.options.get("note"):  # a linear-quadratic study: no counts, initial laws
        ref_text = "the coordinator value V at the initial means and covariances"
    elif learned:
        certs = report.options["learned"]
        cert = certs.get(side, {}) if isinstance(certs, dict) else {}
        how = cert.get("method")
        # a search's number is a response found, so the guarantee lies beyond it (it is Blue's
        # upper bound, Red's lower bound): the gap measured from it is then only indicative
        found = ("" if cert.get("exact", True) else "; a search bound: the guarantee is at "
                 f"{'most' if side == 'blue' else 'least'} this, so the gap is indicative")
        ref_text = (f"{ref_name} (its value against a best response in the infinite-population "
                    f"game, at the game's initial pair, not each N's rounded counts; "
                    f"{how or 'method not recorded'}{found})")  # fmt: skip
    else:
        ref_text = f"{ref_name} value at each N's initial counts"
    var = "min N_p (the smallest sub-population of both teams)" if product else "min(N1, N2)"
    if rate.slope is None:
        fitted = rate.reason or "no rate can be fitted"  # the reason starts with those words
    else:
        fitted = f"{rate.describe()} (paper: {PAPER_RATE})"
    t.caption = [
        f"slope of log gap against log {var} over the rows fitted (gap > 0 and above 2 "
        f"standard errors): {fitted}",
        f"gap = {'reference - worst' if side == 'blue' else 'best - reference'}, reference = "
        f"{ref_text}",
        "bold (* when not on a terminal): the opponent attaining it; ± = Monte Carlo standard "
        "error (others exact); exact: every value of the row exact, the best response included",
    ]
    if report.options.get("note"):  # a linear-quadratic study: why its gap is what it is
        t.caption.append(f"note: {report.options['note']}")
    return t


def _named(report: GapReport, side: str) -> tuple[str, tuple[str, ...]]:
    """What ``side`` deploys and the opponents it meets, as the study names them (a
    linear-quadratic study's ``options``), else the finite-state study's."""
    from ..finite.gap import DEPLOYED, OPPONENTS

    named, opps = report.options.get("deployed"), report.options.get("opponents")
    return (str(named[side]) if isinstance(named, dict) else DEPLOYED[side],
            tuple(map(str, opps)) if isinstance(opps, list) else OPPONENTS[side])
