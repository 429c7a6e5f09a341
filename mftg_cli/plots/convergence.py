"""The certified stop of a stationary solve (``mftg plot RESULT.h5 convergence``, issue 17).

A discounted infinite-horizon solve iterates the coordinator's one-step operator until the bound
``(gamma delta + eps) / (1 - gamma)`` on the distance to its fixed point is at most the
tolerance (:mod:`mftg_cli.coordinator.stationary`). The figure draws, per full sweep, the
sup-norm change ``delta`` (the residual) and the bound, on a log scale, against the number of
sweeps so far (full and evaluation sweeps), with the tolerance as a line. Both are measured at
the full sweeps only, so they are drawn as markers there, not joined: a run of evaluation sweeps
between two full ones (where nothing was measured) is a shaded band, not a line through it.
Arrays: ``sweeps, residual, bound, seconds: (n,)`` (``/convergence/history`` of the results
file) and ``evaluation_runs: (m, 2)``, the first and last sweep of each run of evaluation
sweeps.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..coordinator.solution import Solution
from ..errors import UserError
from ..game.compiled import CompiledGame
from .common import (
    GREEN,
    GREY,
    ORANGE,
    SKY,
    Figure,
    Panel,
    new_figure,
    recorded_warnings,
    suptitle_fitted,
)


def convergence_data(game: CompiledGame, sol: Solution) -> Figure:
    """What :func:`render_convergence` draws (module docstring); a UserError for a finite
    horizon (a backward induction has no iterations)."""
    conv = sol.convergence
    if not sol.stationary or conv is None:
        raise UserError(
            f"convergence: {game.name} has a finite horizon (T = {game.horizon}): its tables come "
            "from a backward induction, not from iterations (only horizon: infinite has them)"
        )
    h = np.asarray(conv.history, dtype=np.float64)
    x = h[:, 0]
    gaps = np.flatnonzero(np.diff(x) > 1)  # evaluation sweeps between rows i and i + 1
    arrays = {
        "sweeps": h[:, 0],
        "residual": h[:, 1],
        "bound": h[:, 2],
        "seconds": h[:, 3],
        "tolerance": np.array([conv.tolerance]),
        "evaluation_runs": np.column_stack([x[gaps] + 1, x[gaps + 1] - 1]).reshape(-1, 2),
    }
    title = f"{game.name}: certified stop of the stationary solve, $\\gamma = {sol.discount:g}$"
    # the record says how the bound compares: "<=" only where it is true
    cmp = "<=" if conv.error_bound <= conv.tolerance else ">"
    tex = r"$\leq$" if cmp == "<=" else "$>$"
    panel = (f"{conv.iterations} full sweeps, {conv.evaluations} evaluation sweeps: bound "
             f"{conv.error_bound:.2g} {tex} tolerance {conv.tolerance:g}")  # fmt: skip
    fig = Figure("convergence", title, [Panel(panel, "convergence", arrays)])
    fig.notes.append(
        f"{conv.iterations} iterations, residual {conv.residual:.3g}, error bound "
        f"{conv.error_bound:.3g} {cmp} tolerance {conv.tolerance:g}"
    )
    return fig


def render_convergence(fig_data: Figure, game: CompiledGame) -> Any:
    """The ``matplotlib.figure.Figure`` of ``fig_data`` (from :func:`convergence_data`)."""
    with recorded_warnings(fig_data.notes):
        return _render(fig_data)


def _render(fig_data: Figure) -> Any:
    fig = new_figure(figsize=(7.5, 5.2), layout="constrained")
    ax = fig.subplots(1, 1)
    a = fig_data.panels[0].arrays
    x, res, bound = a["sweeps"], a["residual"], a["bound"]
    tol = float(a["tolerance"][0])
    # a change of exactly 0 has no place on a log scale: drawn at the axis floor
    floor = max(1e-300, 0.1 * min([v for v in (*res, *bound, tol) if v > 0], default=1.0))
    # measured at the full sweeps only: markers, no line through the sweeps in between
    res_label = r"residual $\delta = \|J_{k+1} - J_k\|_\infty$ (at a full sweep)"
    ax.semilogy(x, np.maximum(res, floor), "o", color=GREEN, ms=4.5, zorder=4, label=res_label)
    label = r"bound $(\gamma\delta + \epsilon)/(1-\gamma) \geq \|J - J^*\|_\infty$"
    ax.semilogy(x, np.maximum(bound, floor), "s", color=ORANGE, ms=7, mfc="none", mew=1.3,
                zorder=3, label=label)  # fmt: skip
    runs = a.get("evaluation_runs", np.zeros((0, 2)))
    for i, (s0, s1) in enumerate(runs):
        ax.axvspan(s0 - 0.5, s1 + 0.5, color=SKY, alpha=0.18, lw=0, zorder=1,
                   label="evaluation sweeps (no bound computed)" if i == 0 else None)  # fmt: skip
    ax.axhline(tol, color=GREY, lw=1.0, ls=":", label=f"tolerance {tol:g}")
    ax.set_xlabel("sweeps so far (full and evaluation)")
    ax.set_ylabel("sup norm")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2,
              frameon=False)  # fmt: skip
    ax.set_title(fig_data.panels[0].title, fontsize=10)
    suptitle_fitted(fig, fig_data.title, fontsize=11)
    return fig
