"""The gap figure: the suboptimality gap against ``N`` (``mftg gap --plot``, ``mftg plot ... gap``);
paper: "Numerical Example 2", figure of the deviation against N.

Log-log axes need positive numbers, so each point is drawn at ``|gap|`` but its sign is kept:
a positive gap (the deployed team does worse than the reference) is a filled marker, a negative
gap (it does better, as in Example 1) a hollow one, and the legend says so. Rows whose
``reference_kind`` is ``"finite"`` (the finite game's own value ``J^{N*}``) are drawn with a
distinct marker (squares; circles for the coordinator value). Zero and non-finite gaps cannot be
drawn on a log axis and are listed in :attr:`Figure.notes`. An ``N^-1/2`` reference line goes
through each side's first drawn point.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..finite.gap import PAPER_RATE, GapReport
from .common import BLUE, RED, Figure, Mark, Panel, pyplot, save

#: marker per reference kind
REFERENCE_MARKERS = {"coordinator": "o", "finite": "s"}
REFERENCE_LABELS = {"coordinator": "vs coordinator value", "finite": "vs finite value $J^{N*}$"}


def gap_data(report: GapReport) -> Figure:
    """Per side a panel with arrays ``n``, ``gap`` (signed), ``stderr`` (``(K,)`` over its rows
    with a finite, non-zero gap), ``reference_kind`` codes (0 coordinator, 1 finite) and
    ``reference_line`` (``|gap_0| (n / n_0)^-1/2``); a mark per row."""
    panels: list[Panel] = []
    notes: list[str] = []
    kinds = list(REFERENCE_MARKERS)
    for side in report.sides:
        rows = report.side_rows(side)
        for r in rows:
            if r.gap == 0 or not math.isfinite(r.gap):
                notes.append(f"{side} N={r.n}: gap {r.gap!r} not drawn on log axes")
        rows = [r for r in rows if r.gap != 0 and math.isfinite(r.gap)]
        n = np.array([r.n for r in rows], dtype=np.float64)
        g = np.array([r.gap for r in rows], dtype=np.float64)
        se = np.array([r.stderr for r in rows], dtype=np.float64)
        kind = np.array([kinds.index(r.reference_kind) if r.reference_kind in kinds else 0
                         for r in rows], dtype=np.float64)  # fmt: skip
        ref = np.abs(g[0]) * (n / n[0]) ** PAPER_RATE if n.size else np.zeros(0)
        marks = [Mark(f"{side} N={r.n} ({r.reference_kind})", None, None, r.gap) for r in rows]
        arrays = {"n": n, "gap": g, "stderr": se, "reference_kind": kind, "reference_line": ref}
        panels.append(Panel(side, "gap", arrays, marks))
    title = "Suboptimality gap of the coordinator strategies"
    return Figure("gap", title, panels, notes=notes)


def draw_gap(fig_data: Figure, path: Path, report: GapReport) -> Figure:
    """Draw ``fig_data`` (from :func:`gap_data`) to ``path``; returns it with ``file`` set."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.5), layout="constrained")
    colours = {"blue": BLUE, "red": RED}
    kinds = list(REFERENCE_MARKERS)
    any_neg = False
    for p in fig_data.panels:
        side = p.title
        n, g, se = p.arrays["n"], p.arrays["gap"], p.arrays["stderr"]
        if n.size == 0:
            continue
        c = colours.get(side, "black")
        a = np.abs(g)
        ax.plot(n, a, "-", color=c, lw=1.0, alpha=0.7)
        ax.errorbar(n, a, yerr=np.minimum(se, 0.999 * a), fmt="none", ecolor=c, capsize=3)
        slope, slope_se = report.slopes.get(side, (None, None))
        fit = "" if slope is None else f", slope {slope:.2f}" + (
            f" ± {slope_se:.2f}" if slope_se else "")  # fmt: skip
        for k, kind in enumerate(kinds):
            for neg in (False, True):
                sel = (p.arrays["reference_kind"] == k) & ((g < 0) == neg)
                if not sel.any():
                    continue
                any_neg |= neg
                sign = "gap < 0 (better than the reference)" if neg else "gap > 0"
                ax.plot(n[sel], a[sel], REFERENCE_MARKERS[kind], ms=7, color=c, mec=c,
                        mfc="white" if neg else c, mew=1.5,
                        label=f"{side}: {sign}, {REFERENCE_LABELS[kind]}")  # fmt: skip
        ax.plot(
            n,
            p.arrays["reference_line"],
            ":",
            color=c,
            alpha=0.7,
            label=f"{side}: $N^{{-1/2}}$ reference{fit.replace(', slope', '; fitted slope')}",
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("$N$ (total agents)")
    ax.set_ylabel("|gap|" + (" (hollow: gap < 0)" if any_neg else ""))
    ax.set_title(fig_data.title, fontsize=11)
    ax.grid(True, which="both", alpha=0.3)
    leg = ax.legend(fontsize=7)
    fig_data.legend = [x.get_text() for x in leg.get_texts()]
    fig_data.file = save(fig, path)
    return fig_data


def write_plot(report: GapReport, path: Path) -> Path:
    """``mftg gap --plot PATH``: :func:`draw_gap` of :func:`gap_data`, written atomically."""
    out = draw_gap(gap_data(report), Path(path), report).file
    assert out is not None
    return out
