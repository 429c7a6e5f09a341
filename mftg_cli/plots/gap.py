"""The gap figure: ``|gap|`` against ``N`` (``mftg gap --plot``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..finite.gap import PAPER_RATE, GapReport
from ..runtime.outputs import write_atomic


def write_plot(report: GapReport, path: Path) -> Path:
    """PNG: ``|gap|`` against ``N`` on log-log axes with standard-error bars and an
    ``N^-1/2`` reference line through the first point of each side. Written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    colors = {"blue": "tab:blue", "red": "tab:red"}
    for side in report.sides:
        rows = [r for r in report.side_rows(side) if r.gap != 0 and math.isfinite(r.gap)]
        if not rows:
            continue
        n = np.array([r.n for r in rows], dtype=np.float64)
        g = np.abs(np.array([r.gap for r in rows]))
        se = np.array([r.stderr for r in rows])
        slope, slope_se = report.slopes[side]
        label = f"{side}: |gap|"
        if slope is not None:
            label += f", slope {slope:.2f}" + (f" ± {slope_se:.2f}" if slope_se else "")
        ax.errorbar(n, g, yerr=np.minimum(se, 0.999 * g), fmt="o-", color=colors[side],
                    capsize=3, label=label)  # fmt: skip
        ref = g[0] * (n / n[0]) ** PAPER_RATE
        ax.plot(n, ref, "--", color=colors[side], alpha=0.5, label=f"{side}: N^-1/2 reference")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("N (total agents)")
    ax.set_ylabel("|gap|")
    ax.set_title("Suboptimality gap of the coordinator strategies")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()

    def write(tmp: Path) -> None:
        fig.savefig(tmp, format="png", dpi=120)

    try:
        return write_atomic(path, write)
    finally:
        plt.close(fig)
