"""The certified stop of a stationary solve (``mftg plot RESULT.h5 convergence``, issue 17).

A discounted infinite-horizon solve iterates the coordinator's one-step operator until the bound
``(gamma delta + eps) / (1 - gamma)`` on the distance to its fixed point is at most the
tolerance (:mod:`mftg_cli.coordinator.stationary`). The figure draws, per full sweep, the
sup-norm change ``delta`` (the residual) and the bound, on a log scale, against the number of
sweeps so far (full and evaluation sweeps: the evaluation sweeps between two full ones are the
gaps in the x axis), with the tolerance as a line. Arrays: ``sweeps, residual, bound, seconds:
(n,)`` (``/convergence/history`` of the results file).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..coordinator.solution import Solution
from ..errors import UserError
from ..game.compiled import CompiledGame
from .common import GREEN, GREY, ORANGE, Figure, Panel, new_figure, recorded_warnings, save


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
    arrays = {
        "sweeps": h[:, 0],
        "residual": h[:, 1],
        "bound": h[:, 2],
        "seconds": h[:, 3],
        "tolerance": np.array([conv.tolerance]),
    }
    title = f"{game.name}: certified stop of the stationary solve, $\\gamma = {sol.discount:g}$"
    panel = (f"{conv.iterations} full sweeps, {conv.evaluations} evaluation sweeps: bound "
             f"{conv.error_bound:.2g} <= tolerance {conv.tolerance:g}")  # fmt: skip
    fig = Figure("convergence", title, [Panel(panel, "convergence", arrays)])
    fig.notes.append(
        f"{conv.iterations} iterations, residual {conv.residual:.3g}, error bound "
        f"{conv.error_bound:.3g} <= tolerance {conv.tolerance:g}"
    )
    return fig


def render_convergence(fig_data: Figure, game: CompiledGame) -> Any:
    """The ``matplotlib.figure.Figure`` of ``fig_data`` (from :func:`convergence_data`)."""
    with recorded_warnings(fig_data.notes):
        return _render(fig_data)


def draw_convergence(fig_data: Figure, path: Any, game: CompiledGame) -> Figure:
    """Draw ``fig_data`` to ``path`` (format from the extension); returns it with ``file``."""
    fig = render_convergence(fig_data, game)
    fig_data.file = save(fig, path, notes=fig_data.notes)
    return fig_data


def _render(fig_data: Figure) -> Any:
    fig = new_figure(figsize=(7.5, 4.6), layout="constrained")
    ax = fig.subplots(1, 1)
    a = fig_data.panels[0].arrays
    x, res, bound = a["sweeps"], a["residual"], a["bound"]
    tol = float(a["tolerance"][0])
    # a change of exactly 0 has no place on a log scale: drawn at the axis floor, and said so
    floor = max(1e-300, 0.1 * min([v for v in (*res, *bound, tol) if v > 0], default=1.0))
    ax.semilogy(x, np.maximum(res, floor), "o-", color=GREEN, lw=1.4, ms=4,
                label=r"residual $\delta = \|J_{k+1} - J_k\|_\infty$")  # fmt: skip
    label = r"bound $(\gamma\delta + \epsilon)/(1-\gamma) \geq \|J - J^*\|_\infty$"
    ax.semilogy(x, np.maximum(bound, floor), "s--", color=ORANGE, lw=1.2, ms=4, mfc="white",
                label=label)  # fmt: skip
    ax.axhline(tol, color=GREY, lw=1.0, ls=":", label=f"tolerance {tol:g}")
    ax.set_xlabel("sweeps (full and evaluation)")
    ax.set_ylabel("sup norm")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(fig_data.panels[0].title, fontsize=10)
    fig.suptitle(fig_data.title, fontsize=11)
    return fig
