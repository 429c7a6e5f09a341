"""The gap figure: the suboptimality gap against the population (``mftg gap --plot``, ``mftg plot
... gap``); paper: "Numerical Example 2", figure of the deviation against N, and "Performance
Guarantees" (the gap is ``O(1/sqrt(min(N1, N2)))``).

The horizontal axis is ``min(N1, N2)``, the variable of the paper's rate and of the fitted slope
(:mod:`mftg_cli.fits`), so the fitted line drawn is the one the table reports. Each side draws
its series separately, each with its own fit (:data:`mftg_cli.finite.gap.SERIES`):

- against the coordinator value (circles): every row;
- against the finite game's value ``J^{N*}`` (squares): the rows that have it
  (``--reference finite``);
- ``J_cor - J^{N*}`` (diamonds; Red: ``J^{N*} - J_cor``): where both exist, the coordinator
  value's own optimism.

Log axes need positive numbers, so each point is drawn at ``|value|`` with its sign kept: a
negative value is a hollow marker and the legend says so. Error bars are the Monte Carlo
standard errors. Zero and non-finite values cannot be drawn on a log axis and are listed in
:attr:`Figure.notes`. A dotted ``min(N1, N2)^-1/2`` reference line goes through each side's first
series' first point; a line of the series' colour is its fit (dashed and labelled so when the
fit is unreliable).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..finite.gap import PAPER_RATE, GapReport, GapRow, series_points
from .common import (
    BLUE,
    GREEN,
    ORANGE,
    PURPLE,
    RED,
    SKY,
    Figure,
    Mark,
    Panel,
    new_figure,
    recorded_warnings,
    save,
)

#: marker and its size per series: the coordinator's circles larger than the J^{N*} squares,
#: so that both show where the two references (nearly) coincide
SERIES_MARKERS = {
    "coordinator": ("o", 9), "finite": ("s", 5), "coordinator_minus_finite": ("D", 6)
}  # fmt: skip
#: colour per side and series (Okabe-Ito: colour-blind safe)
COLOURS = {
    ("blue", "coordinator"): BLUE, ("blue", "finite"): SKY,
    ("blue", "coordinator_minus_finite"): GREEN,
    ("red", "coordinator"): RED, ("red", "finite"): PURPLE,
    ("red", "coordinator_minus_finite"): ORANGE,
}  # fmt: skip


def _series_label(side: str, series: str) -> str:
    ref = r"\underline{J}{}_{\mathrm{cor}}" if side == "blue" else r"\overline{J}{}_{\mathrm{cor}}"
    return {
        "coordinator": f"vs coordinator value ${ref}$",
        "finite": "vs finite game's value $J^{N*}$",
        "coordinator_minus_finite": (
            f"${ref} - J^{{N*}}$" if side == "blue" else f"$J^{{N*}} - {ref}$"
        ),
    }[series]


def gap_data(report: GapReport) -> Figure:
    """A panel per side and series with points (kind ``gap``, title ``"{side} {series}"``):
    arrays ``x = min(N1, N2)`` (``min_p N_p``, the smallest sub-population over both teams, for
    teams of sub-populations), ``n`` (total N), ``gap`` (signed), ``stderr`` (``(K,)`` over the
    rows with a finite, non-zero value), ``fit_line`` (the fitted power law at ``x``, empty when
    no fit) and ``reference_line`` (``|gap_0| (x / x_0)^-1/2``); a mark per point."""
    panels: list[Panel] = []
    notes: list[str] = []
    for side in report.sides:
        rows = report.side_rows(side)
        for series in SERIES_MARKERS:
            x, y, se = series_points(rows, series)
            if not x:
                continue
            picked = _rows_of(rows, series)
            keep = [i for i, v in enumerate(y) if v != 0 and math.isfinite(v)]
            for i in range(len(y)):
                if i not in keep:
                    notes.append(f"{side} {series} N={picked[i].n}: {y[i]!r} not drawn on log axes")
            xs = np.array([x[i] for i in keep], dtype=np.float64)
            g = np.array([y[i] for i in keep], dtype=np.float64)
            e = np.array([se[i] for i in keep], dtype=np.float64)
            n = np.array([picked[i].n for i in keep], dtype=np.float64)
            rate = report.rate(side, series)
            if rate.slope is not None and xs.size:
                # the fit's line: log|y| = a + slope log x, a from the points it used
                used = np.abs(g) > 2.0 * e
                a = float(np.mean(np.log(np.abs(g[used])) - rate.slope * np.log(xs[used])))
                fit = np.exp(a + rate.slope * np.log(xs))
            else:
                fit = np.zeros(0)
            ref = np.abs(g[0]) * (xs / xs[0]) ** PAPER_RATE if xs.size else np.zeros(0)
            marks = [Mark(f"{side} {series} N={int(k)}", None, None, float(v))
                     for k, v in zip(n, g, strict=True)]  # fmt: skip
            arrays = {"x": xs, "n": n, "gap": g, "stderr": e, "fit_line": fit,
                      "reference_line": ref}  # fmt: skip
            panels.append(Panel(f"{side} {series}", "gap", arrays, marks))
    title = "Suboptimality gap of the coordinator strategies"
    return Figure("gap", title, panels, notes=notes)


def _rows_of(rows: list[GapRow], series: str) -> list[GapRow]:
    """The rows behind :func:`series_points`' points, in its order."""
    if series == "finite":
        return [r for r in rows if r.reference_kind == "finite"]
    if series == "coordinator_minus_finite":
        return [r for r in rows if r.reference_gap is not None]
    return list(rows)


def render_gap(fig_data: Figure, report: GapReport) -> Any:
    """The ``matplotlib.figure.Figure`` of ``fig_data`` (from :func:`gap_data`)."""
    with recorded_warnings(fig_data.notes):
        return _render(fig_data, report)


def _render(fig_data: Figure, report: GapReport) -> Any:
    fig = new_figure(figsize=(10.4, 5.2), layout="constrained")
    ax = fig.subplots()
    any_neg = False
    drawn = 0
    referenced: set[str] = set()
    for p in fig_data.panels:
        side, series = p.title.split(" ", 1)
        x, g, se = p.arrays["x"], p.arrays["gap"], p.arrays["stderr"]
        if x.size == 0:
            continue
        drawn += 1
        c = COLOURS.get((side, series), "black")
        a = np.abs(g)
        marker, size = SERIES_MARKERS[series]
        ax.errorbar(x, a, yerr=np.minimum(se, 0.999 * a), fmt="none", ecolor=c, capsize=3)
        rate = report.rate(side, series)
        for neg in (False, True):
            sel = (g < 0) == neg
            if not sel.any():
                continue
            any_neg |= neg
            label = f"{side}: {_series_label(side, series)}"
            if neg:
                label += " (hollow: < 0)"
            ax.plot(x[sel], a[sel], marker, ms=size, color=c, mec=c,
                    mfc="white" if neg else c, mew=1.5, label=label)  # fmt: skip
        fit = p.arrays["fit_line"]
        if fit.size:
            style = "-" if rate.reliable else (0, (4, 3))
            ax.plot(x, fit, color=c, lw=1.2, ls=style, alpha=0.9,
                    label=f"  fit: slope {rate.describe()}")  # fmt: skip
        if side not in referenced:  # the paper's rate once per side, through its first series
            referenced.add(side)
            rate_tex = f"${{{_rate_var(report)}}}^{{{PAPER_RATE}}}$"
            ax.plot(x, p.arrays["reference_line"], ":", color="black", alpha=0.6, lw=1.0,
                    label=f"{side}: paper's rate {rate_tex}")  # fmt: skip
    ax.set_xscale("log")
    ax.set_yscale("log")
    xs = sorted({float(v) for p in fig_data.panels for v in p.arrays["x"]})
    if xs:  # the populations themselves as ticks (a short log range would show 3 x 10^0)
        from matplotlib.ticker import NullLocator

        ax.set_xticks(xs, [f"{v:g}" for v in xs])
        ax.xaxis.set_minor_locator(NullLocator())
    if _product(report):
        ax.set_xlabel(r"$\mathrm{min}_p\,N_p$ (the smallest sub-population, over both teams)")
    else:
        ax.set_xlabel(r"$\min(N_1, N_2)$ (Blue $N_1$, Red $N_2$ agents)")
    what: dict[tuple[str, ...], str] = {
        ("blue",): "gap = reference - worst value", ("red",): "gap = best value - reference"
    }  # fmt: skip
    both = "Blue: reference - worst, Red: best - reference"
    hollow = " (hollow: gap < 0)" if any_neg else ""
    ax.set_ylabel(f"|gap|, {what.get(report.sides, both)}{hollow}")
    ax.set_title(fig_data.title, fontsize=11)
    ax.grid(True, which="both", alpha=0.3)
    if drawn:
        # beside the axes: inside, the entries (one per series and fit) cover the points
        leg = ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        fig_data.legend = [t.get_text() for t in leg.get_texts()]
    else:
        ax.text(0.5, 0.5, "no non-zero gap to draw\n(every gap is 0 or not finite)",
                transform=ax.transAxes, ha="center", va="center", fontsize=10)  # fmt: skip
    return fig


def _product(report: GapReport) -> bool:
    """A team of the study has sub-populations: the axis is the smallest one's size."""
    return any(r.populations for r in report.rows)


def _rate_var(report: GapReport) -> str:
    return r"(\mathrm{min}_p\,N_p)" if _product(report) else r"\min(N_1, N_2)"


def draw_gap(fig_data: Figure, path: Path, report: GapReport) -> Figure:
    """Draw ``fig_data`` (from :func:`gap_data`) to ``path``; returns it with ``file`` set."""
    fig = render_gap(fig_data, report)
    fig_data.file = save(fig, path, notes=fig_data.notes)
    return fig_data


def write_plot(report: GapReport, path: Path) -> Path:
    """``mftg gap --plot PATH``: :func:`draw_gap` of :func:`gap_data`, written atomically."""
    out = draw_gap(gap_data(report), Path(path), report).file
    assert out is not None
    return out
