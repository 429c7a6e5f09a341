"""The gap figure: the suboptimality gap against the population (``mftg gap --plot``, ``mftg plot
... gap``); paper: "Numerical Example 2", figure of the deviation against N, and "Performance
Guarantees" (the gap is ``O(1/sqrt(min(N1, N2)))``).

The figure shows exactly what ``mftg gap`` prints (issue 27): per side, the table's gap column
(:data:`mftg_cli.finite.gap.SERIES` ``"gap"``: each row against its own reference) against
``min(N1, N2)`` (``min_p N_p`` for teams of sub-populations), the variable of the paper's rate
and of the fit, and the fitted line of the very :class:`~mftg_cli.fits.Rate` the table prints
(:func:`mftg_cli.finite.gap.fit_series`, drawn by :meth:`~mftg_cli.fits.Rate.line`). Each
point has the table's ``fit`` status:

- ``fitted`` (``too few to fit``: positive above noise, but fewer than three such rows): a
  filled marker (circle: against the coordinator value; square: against the
  finite game's value ``J^{N*}``, ``--reference finite``);
- ``within noise``: a positive gap within two standard errors of 0, a hollow marker, not fitted;
- ``at or below the reference`` (and non-finite gaps): a log axis cannot show them and drawing
  ``|gap|`` would read "better than the reference" as a shortfall, so they are not drawn; the
  legend lists them, with their gaps and status, under "not drawn" (as does a gap at or below
  0 within noise).

Error bars are the Monte Carlo standard errors. A dotted ``min(N1, N2)^-1/2`` line (the paper's
rate) goes through each side's first fitted point (the first drawn one when none is fitted); a
line of the side's colour is its fit, dashed when unreliable; with fewer than three fitted rows
there is no line and the legend says that no rate can be fitted.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from ..finite.gap import PAPER_RATE, GapReport
from ..fits import BELOW, FITTED, NOISE, NOT_FINITE, TOO_FEW
from .common import (
    BLUE,
    RED,
    Figure,
    Mark,
    Panel,
    new_figure,
    recorded_warnings,
    save,
)

#: marker and size per reference kind of a row
MARKERS = {"coordinator": ("o", 8), "finite": ("s", 7)}
#: colour per side (Okabe-Ito: colour-blind safe)
COLOURS = {"blue": BLUE, "red": RED}
#: status codes of the ``status`` array (the marks' labels spell them out)
STATUS_CODES = {FITTED: 0.0, NOISE: 1.0, BELOW: 2.0, NOT_FINITE: 3.0, TOO_FEW: 4.0}


def _ref_tex(side: str) -> str:
    return r"\underline{J}_{\mathrm{cor}}" if side == "blue" else r"\overline{J}_{\mathrm{cor}}"


def gap_data(report: GapReport) -> Figure:
    """A panel per side (kind ``gap``, title ``"{side} gap"``) holding the table's rows, in its
    order: arrays ``x = min(N1, N2)`` (``min_p N_p`` for teams of sub-populations), ``n`` (total
    N), ``gap`` (signed, the table's), ``stderr``, ``finite`` (1 where the reference is
    ``J^{N*}``), ``status`` (:data:`STATUS_CODES`), ``drawn`` (1 for the points
    on the log axes: positive finite gaps), ``fit_line`` (the fitted power law at ``x``, empty
    when no rate) and ``reference_line`` (the paper's rate through the first fitted point, else
    the first drawn one; NaN where none is drawn); a mark per row labelled with its status."""
    panels: list[Panel] = []
    notes: list[str] = []
    for side in report.sides:
        rows = report.side_rows(side)
        if not rows:
            continue
        rate = report.rate(side)
        status = [report.row_status(r) for r in rows]
        xs = np.array([r.n_min for r in rows], dtype=np.float64)
        g = np.array([r.gap for r in rows], dtype=np.float64)
        drawn = np.array([v > 0 and math.isfinite(v) for v in g], dtype=bool)
        fitted = np.array([st == FITTED for st in status], dtype=bool)
        anchor = int(np.argmax(fitted)) if fitted.any() else (
            int(np.argmax(drawn)) if drawn.any() else -1)  # fmt: skip
        if anchor >= 0:
            ref = g[anchor] * (xs / xs[anchor]) ** PAPER_RATE
        else:
            ref = np.full(xs.shape, np.nan)
        for r, st, v, d in zip(rows, status, g.tolist(), drawn.tolist(), strict=True):
            if not d:
                notes.append(f"{side} N={r.n}: gap {v:.4g} {st}, not drawn (a log axis shows "
                             "positive gaps only)")  # fmt: skip
        arrays = {
            "x": xs,
            "n": np.array([r.n for r in rows], dtype=np.float64),
            "gap": g,
            "stderr": np.array([r.stderr for r in rows], dtype=np.float64),
            "finite": np.array([r.reference_kind == "finite" for r in rows], dtype=np.float64),
            "status": np.array([STATUS_CODES[st] for st in status]),
            "drawn": drawn.astype(np.float64),
            "fit_line": rate.line(xs),
            "reference_line": ref,
        }
        marks = [Mark(f"{side} N={r.n}: {st}", None, None, float(r.gap))
                 for r, st in zip(rows, status, strict=True)]  # fmt: skip
        panels.append(Panel(f"{side} gap", "gap", arrays, marks))
    title = "Suboptimality gap of the coordinator strategies"
    return Figure("gap", title, panels, notes=notes)


def render_gap(fig_data: Figure, report: GapReport) -> Any:
    """The ``matplotlib.figure.Figure`` of ``fig_data`` (from :func:`gap_data`)."""
    with recorded_warnings(fig_data.notes):
        return _render(fig_data, report)


def _wrap(text: str, width: int = 58) -> str:
    return "\n    ".join(textwrap.wrap(text, width))


def _render(fig_data: Figure, report: GapReport) -> Any:
    fig = new_figure(figsize=(10.4, 5.2), layout="constrained")
    ax = fig.subplots()
    drawn_any = False
    finite_mode = report.options.get("reference") == "finite"
    var_tex = _rate_var(report)
    for p in fig_data.panels:
        side = p.title.split(" ", 1)[0]
        c = COLOURS.get(side, "black")
        x, g, se = p.arrays["x"], p.arrays["gap"], p.arrays["stderr"]
        drawn = p.arrays["drawn"] > 0
        status, fin = p.arrays["status"], p.arrays["finite"] > 0
        rate = report.rate(side)
        name = "Blue" if side == "blue" else "Red"
        if drawn.any():
            drawn_any = True
            # a lower bar reaching 0 or below is cut at a tenth of the gap (a log axis): the
            # point is then "within noise" and drawn hollow, which says the rest
            lower = np.minimum(se[drawn], 0.9 * g[drawn])
            ax.errorbar(x[drawn], g[drawn], yerr=np.vstack([lower, se[drawn]]),
                        fmt="none", ecolor=c, capsize=3, alpha=0.8)  # fmt: skip
        for kind, sel_kind in (("coordinator", ~fin), ("finite", fin)):
            marker, size = MARKERS[kind]
            ref = f"${_ref_tex(side)}$" if kind == "coordinator" else "$J^{N*}$"
            for st, word in ((FITTED, "fitted"), (TOO_FEW, "too few to fit a rate"),
                             (NOISE, "within noise, not fitted")):  # fmt: skip
                sel = drawn & sel_kind & (status == STATUS_CODES[st])
                if not sel.any():
                    continue
                label = f"{name}: gap against {ref}" if finite_mode else f"{name}: gap"
                ax.plot(x[sel], g[sel], marker, ms=size, color=c, mec=c, mew=1.5,
                        mfc="white" if st == NOISE else c, ls="none",
                        label=f"{label} ({word})")  # fmt: skip
        fit = p.arrays["fit_line"]
        if fit.size and drawn.any():
            style = "-" if rate.reliable else (0, (4, 3))
            ax.plot(x[drawn], fit[drawn], color=c, lw=1.2, ls=style, alpha=0.9,
                    label=_wrap(f"{name} fit: slope {rate.describe()}"))  # fmt: skip
        else:
            ax.plot([], [], " ", label=_wrap(f"{name}: {rate.reason}"))
        ref_line = p.arrays["reference_line"]
        if drawn.any():
            ax.plot(x[drawn], ref_line[drawn], ":", color="black", alpha=0.6, lw=1.0,
                    label=f"{name}: paper's rate ${var_tex}^{{{PAPER_RATE}}}$")  # fmt: skip
        for st, why in ((BELOW, BELOW), (NOISE, "within noise, gap <= 0"),
                        (NOT_FINITE, NOT_FINITE)):  # fmt: skip
            hidden = [f"N={int(n)} ({v:.3g})" for n, v, d, code in
                      zip(p.arrays["n"], g, drawn, status, strict=True)
                      if not d and code == STATUS_CODES[st]]  # fmt: skip
            if hidden:
                ax.plot([], [], " ", label=_wrap(
                    f"{name}, not drawn ({why}): {', '.join(hidden)}"))
    if drawn_any:  # a log axis with nothing on it cannot be scaled
        ax.set_xscale("log")
        ax.set_yscale("log")
    else:
        ax.set_xticks([])
        ax.set_yticks([])
    xs = sorted({float(v) for p in fig_data.panels
                 for v, d in zip(p.arrays["x"], p.arrays["drawn"], strict=True) if d})  # fmt: skip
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
    ax.set_ylabel(what.get(report.sides, "gap (Blue: reference - worst, Red: best - reference)"))
    ax.set_title(fig_data.title, fontsize=11)
    ax.grid(True, which="both", alpha=0.3)
    if fig_data.panels:
        # beside the axes: inside, the entries (one per series and fit) cover the points
        leg = ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        fig_data.legend = [t.get_text() for t in leg.get_texts()]
    if not drawn_any:
        ax.text(0.5, 0.5, "no positive gap to draw\n(every gap is at or below the reference)",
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
