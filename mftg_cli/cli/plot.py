"""``mftg plot RESULT.h5 WHAT``: the paper's figures from a results file (mftg_cli.plots)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .app import JsonFlag, NListOpt, QuietFlag, ResultArg, StepsOpt, app, fail, out, print_report
from .tables import num

#: notes of the figure data that are for the drawing code, not the reader
_INTERNAL_NOTES = ("layout:", "drawn:", "fixed:", "slice:", "reward:", "stationary", "over:")


def _parse_ts(text: str) -> list[int]:
    ts: list[int] = []
    for part in (s.strip() for s in text.split(",")):
        try:
            t = int(part)
        except ValueError:
            fail(f"--t: {part!r} is not an integer (e.g. --t 0,1)")
        if t not in ts:
            ts.append(t)
    return ts


@app.command(
    short_help="Draw a figure from a results file: values, reachable sets, trajectories, gap, "
    "convergence, training.",
)
def plot(
    result: ResultArg,
    what: Annotated[
        str,
        typer.Argument(
            help="values (lower and upper tables), reachable (reachable sets at a pair), "
            "trajectory (max-min and min-max trajectories), gap (suboptimality against N), "
            "convergence (a stationary solve's residual and certified bound per iteration); "
            "a learned results file (`mftg learn`): trajectory (both networks played), "
            "training (the training curve and the certified guarantees) and gap."
        ),
    ],
    output: Annotated[
        Path | None,
        typer.Option(
            "--output", "-o", help="Figure file: .png, .svg or .pdf (default: "
            "results/RESULT-WHAT.png, RESULT the results file's name without .h5)."
        ),
    ] = None,
    t: Annotated[
        str | None,
        typer.Option("--t", help="values: times to draw, e.g. 0,1 (default: all, or at most 12 "
                     "panels spread over 0..T); reachable: the time (default: 0)."),
    ] = None,
    mu: Annotated[
        str | None,
        typer.Option("--mu", help="Blue's mean field, e.g. x1=0.3,x2=0.7: reachable/trajectory: "
                     "the pair's (default: initial); values: draw Red's value with Blue fixed "
                     "here (nearest grid point)."),
    ] = None,
    nu: Annotated[
        str | None,
        typer.Option("--nu", help="Red's mean field: the mirror of --mu (values: draw Blue's "
                     "value with Red fixed here)."),
    ] = None,
    slice_: Annotated[
        str | None,
        typer.Option("--slice", help="values: also draw the value along STATE=LEVEL, e.g. "
                     "x1=0.7071 (two-state teams)."),
    ] = None,
    surface: Annotated[
        bool, typer.Option("--surface", help="values: 3-D surfaces instead of heat maps.")
    ] = False,
    over: Annotated[
        str | None,
        typer.Option("--over", help="values on a slice: one or two states of two-state "
                     "sub-populations (or teams), e.g. f1,y1 (a heat map) or f1 (a line), the "
                     "rest fixed at --mu/--nu (default: initial); a game of sub-populations "
                     "draws one by default."),
    ] = None,
    n: NListOpt = None,
    steps: StepsOpt = None,
    data: Annotated[
        Path | None,
        typer.Option("--data", help="Also write the arrays drawn to PATH (.npz; numpy.load(PATH)"
                     "['panel0/z'], and 'meta': the --json object)."),
    ] = None,
    as_json: JsonFlag = False,
    quiet: QuietFlag = False,
) -> None:  # fmt: skip
    """Draw a figure from a results file: value tables, reachable sets, trajectories, the gap
    or a stationary solve's convergence; of a learned results file (`mftg learn`) the learned
    pair's trajectory, the training curve (training) or the gap.

    The format follows the file extension (.png, .svg, .pdf); the file is written atomically.
    Without --json each marked point is printed (panel, t, label, mean fields, value); --json
    prints what was drawn, with the shapes of its arrays (--data writes the arrays).
    """

    import numpy as np

    from ..plots.common import format_of, save
    from ..plots.figures import LEARNED_WHATS, WHATS, figure_for, learned_figure_for
    from ..runtime.outputs import check_writable
    from ..runtime.results_file import is_learned_results, read_solution

    learned = is_learned_results(result)
    if what not in WHATS and not (what in LEARNED_WHATS and learned):
        if what in LEARNED_WHATS:  # training: a learned file's figure only
            fail(f"WHAT: {what} is drawn from a learned results file (`mftg learn`); "
                 f"{result} is a grid solution: choose one of {', '.join(WHATS)}")
        more = [w for w in LEARNED_WHATS if w not in WHATS]
        fail(f"WHAT: {what!r} is not a figure; choose one of {', '.join(WHATS)} (a learned "
             f"results file: {', '.join(LEARNED_WHATS)}; {', '.join(more)} only there)")
    if output is None:
        output = Path("results") / f"{result.stem}-{what}.png"
    check_writable(output, "--output")
    if output.exists() and result.exists() and output.samefile(result):
        fail(f"--output: {output} is the results file itself (it would be overwritten)")
    format_of(output, "--output")
    if data is not None:
        if data.suffix.lower() != ".npz":
            fail(f"--data: {data}: the arrays are written as .npz, not {data.suffix or 'none'!r}")
        check_writable(data, "--data")
        for other, opt in ((output, "--output"), (result, "RESULT")):
            if data.resolve() == other.resolve():
                fail(f"--data: {data} is also the {opt}")
    ts = None if t is None else _parse_ts(t)
    ns = None
    if n is not None:
        from ..finite.gap import parse_ns

        ns = parse_ns(n)  # checked whatever the figure: a typo is refused, not ignored
    if steps is not None and steps < 1:
        fail(f"--steps: must be a positive integer, not {steps}")
    from .linear_quadratic import is_lq_results_file, lq_figure

    if is_lq_results_file(result):
        given = {"--t": t, "--mu": mu, "--nu": nu, "--slice": slice_, "--surface": surface,
                 "--over": over}
        fig_data, render = lq_figure(result, what, ns, steps, given)
        game = None  # its marks name no mean fields
    elif learned:
        from ..runtime.results_file import read_learned_solution

        if what in LEARNED_WHATS:  # the figure's own options are checked by learned_figure_for
            bad = [f"{opt}: not used for a learned results file ({what} draws no value "
                   "tables); leave it out" for opt, v in (("--t", t), ("--slice", slice_),
                   ("--surface", surface or None), ("--over", over)) if v is not None]
            if bad:
                fail(bad)
        lsol, game = read_learned_solution(result)
        mu_p = nu_p = None
        if mu is not None or nu is not None:
            from ..finite.rollouts import parse_distribution

            mu_p = None if mu is None else parse_distribution(mu, game.blue, "--mu")
            nu_p = None if nu is None else parse_distribution(nu, game.red, "--nu")
        fig_data, render = learned_figure_for(game, lsol, what, mu=mu_p, nu=nu_p, ns=ns,
                                              steps=steps)  # fmt: skip
    else:
        sol, game = read_solution(result, load_policies=False)  # every figure needs only values
        mu_p = nu_p = None
        if mu is not None or nu is not None:
            from ..finite.rollouts import parse_distribution

            mu_p = None if mu is None else parse_distribution(mu, game.blue, "--mu")
            nu_p = None if nu is None else parse_distribution(nu, game.red, "--nu")
        fig_data, render = figure_for(
            game, sol, what, t=ts, mu=mu_p, nu=nu_p, slice_=slice_, surface=surface, ns=ns,
            steps=steps, over=over,
        )
    fig_data.file = save(render(), output, notes=fig_data.notes)
    written = [fig_data.file]
    if data is not None:
        written.append(fig_data.write_npz(data))

    def text() -> None:
        for p in fig_data.panels:
            for m in p.marks:
                from .tables import mean_field_text

                where = "" if game is None else ", ".join(  # sub-populations: blocks named
                    f"{sym} {mean_field_text(np.round(v, 4).tolist(), team, repr)}"
                    for sym, v, team in (("mu", m.mu, game.blue), ("nu", m.nu, game.red))
                    if v is not None
                )
                val = "" if m.value is None else f": {num(m.value, '.6f')}"
                tt_ = "" if m.t is None else f"t={m.t} "
                out.print(f"{p.kind} {tt_}{m.label} {where}{val}".rstrip(), highlight=False,
                          markup=False)  # fmt: skip
        for note in fig_data.notes:
            if not note.startswith(_INTERNAL_NOTES):
                out.print(note, highlight=False, markup=False)

    print_report(as_json, quiet, fig_data.to_json, text, written)
