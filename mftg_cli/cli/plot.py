"""``mftg plot RESULT.h5 WHAT``: the paper's figures from a results file (mftg_cli.plots)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .app import app, err, fail, out

WHATS = ("values", "reachable", "trajectory", "gap")


def _parse_ts(text: str, horizon: int, what: str) -> list[int]:
    last = horizon if what == "values" else horizon - 1
    ts: list[int] = []
    for part in (s.strip() for s in text.split(",")):
        try:
            t = int(part)
        except ValueError:
            fail(f"--t: {part!r} is not an integer (e.g. --t 0,1)")
        if not 0 <= t <= last:
            why = "the horizon T" if what == "values" else "T-1 (no decision at T)"
            fail(f"--t: {t} is out of range: {what} is drawn at t in 0..{last} ({why} = {last})")
        if t not in ts:
            ts.append(t)
    return ts


@app.command(
    short_help="Draw a figure from a results file: values, reachable sets, trajectories, gap.",
)
def plot(
    result: Annotated[Path, typer.Argument(help="Results file written by `mftg solve`.")],
    what: Annotated[
        str,
        typer.Argument(
            help="values (lower and upper tables), reachable (reachable sets at a pair), "
            "trajectory (max-min and min-max trajectories), gap (suboptimality against N)."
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
        typer.Option("--t", help="values: times to draw, e.g. 0,1 (default: all); reachable: "
                     "the time (default: 0)."),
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
    n: Annotated[
        str, typer.Option("--n", help="gap: total populations N, comma-separated.")
    ] = "8,16,40,80,160,400,800",
    as_json: Annotated[
        bool, typer.Option("--json", help="Print what was drawn as one JSON object.")
    ] = False,
) -> None:  # fmt: skip
    """Draw a figure from a results file: value tables, reachable sets, trajectories or the gap.

    The format follows the file extension (.png, .svg, .pdf); the file is written atomically.
    """
    import json

    import numpy as np

    from ..plots.common import format_of
    from ..runtime.outputs import check_writable
    from ..runtime.results_file import read_solution

    if what not in WHATS:
        fail(f"WHAT: {what!r} is not a figure; choose one of {', '.join(WHATS)}")
    if output is None:
        output = Path("results") / f"{result.stem}-{what}.png"
    check_writable(output, "--output")
    if output.exists() and result.exists() and output.samefile(result):
        fail(f"--output: {output} is the results file itself (it would be overwritten)")
    format_of(output, "--output")
    pair_whats = ("values", "reachable", "trajectory")
    only = {
        "--slice": (slice_, ("values",)),
        "--surface": (surface or None, ("values",)),
        "--t": (t, ("values", "reachable")),
        "--mu": (mu, pair_whats),
        "--nu": (nu, pair_whats),
    }
    for opt, (val, whats) in only.items():
        if val is not None and what not in whats:
            fail(f"{opt}: not used by {what} (only by {', '.join(whats)})")
    sol, game = read_solution(result, load_policies=False)  # every figure needs only values
    mu_p = nu_p = None
    if mu is not None or nu is not None:
        from ..finite.rollouts import parse_distribution

        mu_p = None if mu is None else parse_distribution(mu, game.blue, "--mu")
        nu_p = None if nu is None else parse_distribution(nu, game.red, "--nu")

    def pair() -> tuple[np.ndarray, np.ndarray]:
        got = []
        for p, team, opt in ((mu_p, game.blue, "--mu"), (nu_p, game.red, "--nu")):
            if p is None:
                if team.initial is None:
                    fail(f"{opt}: the game has no {team.name}.initial; give {opt} STATE=P,...")
                p = np.asarray(team.initial, dtype=np.float64)
            got.append(p)
        return got[0], got[1]

    if what == "values":
        from ..plots import values as pv

        if mu_p is not None and nu_p is not None:
            fail("--mu, --nu: give one: values are drawn over one team's simplex at a fixed "
                 "point of the other")  # fmt: skip
        ts = None if t is None else _parse_ts(t, game.horizon, what)
        sl = None if slice_ is None else pv.parse_slice(slice_, game)
        fix = ("blue", mu_p) if mu_p is not None else ("red", nu_p) if nu_p is not None else None
        data = pv.values_data(game, sol, ts, sl, fix)
        fig = pv.draw_values(data, output, game, surface=surface)
    elif what == "reachable":
        from ..plots import reachable as pr

        tt = 0 if t is None else _parse_ts(t, game.horizon, what)
        if isinstance(tt, list):
            if len(tt) != 1:
                fail(f"--t: reachable sets are drawn at one t, not {t!r}")
            tt = tt[0]
        data = pr.reachable_data(game, sol, tt, *pair())
        fig = pr.draw_reachable(data, output, game)
    elif what == "trajectory":
        from ..plots import trajectory as ptr

        fig = ptr.draw_trajectory(ptr.trajectory_data(game, sol, *pair()), output, game)
    else:
        from ..finite import gap as gapmod
        from ..plots import gap as pg

        report = gapmod.gap_study(game, sol, gapmod.parse_ns(n))
        fig = pg.draw_gap(pg.gap_data(report), output, report)
    if as_json:
        out.print_json(json.dumps(fig.to_json()))
    else:
        for p in fig.panels:
            for m in p.marks:
                where = ", ".join(
                    f"{sym} {np.round(v, 4).tolist()}"
                    for sym, v in (("mu", m.mu), ("nu", m.nu))
                    if v is not None
                )
                val = "" if m.value is None else f": {m.value:.6f}"
                tt_ = "" if m.t is None else f"t={m.t} "
                out.print(f"{p.kind} {tt_}{m.label} {where}{val}".rstrip(), highlight=False)
        for note in fig.notes:
            if not note.startswith(("layout:", "drawn:", "fixed:", "slice:", "reward:")):
                out.print(note, highlight=False)
    err.print(f"wrote {fig.file}", highlight=False)
