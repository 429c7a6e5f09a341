"""``mftg gap RESULT.h5``: suboptimality of the coordinator strategies against N."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .app import app, err, fail, out, parse_bytes


@app.command(
    short_help="Suboptimality of the coordinator strategies against N, with the fitted rate.",
)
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
            "much memory (e.g. 4G) (default: 80% of free memory).",
        ),
    ] = None,
    reference: Annotated[
        str,
        typer.Option(
            "--reference",
            help="coordinator: the gap is measured against the coordinator value at each N's "
            "initial counts; finite: against the finite game's own value (J^{N*} bracket, `mftg "
            "finite`) where it fits --exact-up-to and --max-memory, else the coordinator value.",
        ),
    ] = "coordinator",
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    csv_path: Annotated[
        Path | None, typer.Option("--csv", help="Write the table as CSV to PATH.")
    ] = None,
    plot: Annotated[
        Path | None,
        typer.Option(
            "--plot",
            help="Write a figure (.png, .svg, .pdf): |gap| against N, log-log, N^-1/2 "
            "reference; hollow markers: gap < 0.",
        ),
    ] = None,
) -> None:
    """Suboptimality of the coordinator strategies in finite populations, against N.

    For each N the deployed team's worst value over its opponents (including the exact
    best response) is compared with the coordinator value; the log-log slope of the gap
    against min(N1, N2) is fitted and shown next to the paper's rate -0.5.
    """
    import json

    from ..finite import gap as gapmod
    from ..plots.common import format_of
    from ..plots.gap import write_plot
    from ..runtime.outputs import check_writable, write_csv
    from ..runtime.results_file import read_solution

    ns = gapmod.parse_ns(n)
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
    solution, game = read_solution(result, load_policies=False)  # values suffice
    if as_json:
        report = gapmod.gap_study(
            game, solution, ns, episodes, seed, side, exact_up_to, max_memory=limit,
            reference=reference,
        )  # fmt: skip
    else:
        from rich.progress import Progress

        with Progress(console=err, transient=True) as bar:
            task = bar.add_task("gap", total=None)

            def progress(done: int, total: int, label: str) -> None:
                bar.update(task, completed=done, total=total, description=label)

            report = gapmod.gap_study(
                game, solution, ns, episodes, seed, side, exact_up_to, progress=progress,
                max_memory=limit, reference=reference,
            )  # fmt: skip
    written = []
    if csv_path is not None:
        written.append(write_csv(gapmod.csv_rows(report), csv_path))
    if plot is not None:
        written.append(write_plot(report, plot))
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
            skipped += [
                f"  N={row.n}: finite reference skipped (coordinator value used): "
                f"{row.reference_skipped}"
                for row in report.side_rows(s)
                if row.reference_skipped is not None
            ]
            for line in skipped:
                out.print(line, highlight=False, markup=False)
    for path in written:
        err.print(f"wrote {path}", highlight=False)


def _gap_table(report: object, side: str) -> object:
    from rich import box
    from rich.table import Table

    from ..finite.gap import DEPLOYED, OPPONENTS, PAPER_RATE, GapReport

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
    finite = report.options.get("reference") == "finite"
    if finite:
        t.add_column("reference", justify="right")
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
        if finite:
            kind = "J^N* " if row.reference_kind == "finite" else "coord. "
            cells.append(f"{kind}{row.reference:.5f}")
            if row.gap_bracket is not None and row.gap_bracket[0] != row.gap_bracket[1]:
                gap += f"\n\\[{row.gap_bracket[0]:.4g}, {row.gap_bracket[1]:.4g}]"
        cells += [f"{row.value:.5f}", gap]
        t.add_row(*cells)
    slope, se = report.slopes[side]
    fit = "-" if slope is None else f"{slope:.3f}" + ("" if se is None else f" ± {se:.3f}")
    if finite:
        ref_text = (
            "J^N*: the finite game's value (`mftg finite`; the gap is the upper end of the "
            "bracket of J^N* - worst, shown below it when the ends differ), coord.: the "
            f"{ref_name} coordinator value at the N's initial counts"
        )
    else:
        ref_text = f"{ref_name} value at each N's initial counts"
    t.caption = (
        f"slope of log|gap| against log min(N1, N2): {fit} (paper: {PAPER_RATE}); "
        f"gap = {'reference - worst' if side == 'blue' else 'best - reference'}, reference = "
        f"{ref_text}; bold: the opponent attaining it; "
        "± = Monte Carlo standard error (others exact)"
    )
    return t
