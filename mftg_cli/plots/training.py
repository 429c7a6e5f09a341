"""The training curve of a learned solution (``mftg plot RESULT.h5 training``, issue 29).

``mftg learn`` trains Blue's and Red's networks side by side, each against its own inner best
responses (:mod:`mftg_cli.learned.training`). Per iteration it records, from the game's initial
pair, the value the first start's inner best response left each team: Blue's
``J^{alpha, beta_hat}_{cor,0}(mu_0, nu_0)``, at least Blue's guarantee
``min_beta J^{alpha,beta}_{cor,0}`` (any response of Red's is one Red can play), and Red's
``J^{alpha_hat, beta}_{cor,0}``, at most Red's ``max_alpha J^{alpha,beta}_{cor,0}``; and both
batch objectives (the mean over the batch's training starts). The figure draws these against
the iteration, with the final certificates' guaranteed values (``mftg certify``, stored in the
file when learning ended) as horizontal lines: the bounds approach them from above (Blue) and
below (Red) as training goes.

Arrays (one panel, kind ``training``): the six columns of
:data:`~mftg_cli.learned.solution.CURVE_COLUMNS`, each ``(n,)``, and per certified side
``blue_guaranteed``/``red_guaranteed: (1,)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import UserError
from ..game.compiled import CompiledGame
from ..learned.solution import CURVE_COLUMNS, LearnedSolution
from .common import BLUE, RED, Figure, Panel, new_figure, recorded_warnings, suptitle_fitted

#: curves of at most this many iterations are drawn with markers
MARKED_ITERATIONS = 40
_NAMES = {"blue": "Blue", "red": "Red"}


def _sub(sol: LearnedSolution) -> str:
    """The value's subscript: ``cor,0``, or ``cor`` for a stationary solution."""
    return r"\mathrm{cor}" if sol.stationary else r"\mathrm{cor},0"


def _certificate(sol: LearnedSolution, side: str) -> dict[str, Any] | None:
    """``sol.certificates[side]`` when it holds a finite guaranteed value (None: not
    certified)."""
    c = sol.certificates.get(side) if isinstance(sol.certificates, dict) else None
    if not isinstance(c, dict):
        return None
    g = c.get("guaranteed")
    if not isinstance(g, int | float) or isinstance(g, bool) or not np.isfinite(g):
        return None
    return c


def certificate_label(sol: LearnedSolution, side: str) -> str | None:
    """The legend entry of ``side``'s certified guaranteed value (None: not certified)."""
    c = _certificate(sol, side)
    if c is None:
        return None
    sub = _sub(sol)
    sym = (rf"\min_{{\beta}} J^{{\alpha,\beta}}_{{{sub}}}" if side == "blue"
           else rf"\max_{{\alpha}} J^{{\alpha,\beta}}_{{{sub}}}")  # fmt: skip
    method = str(c.get("method", ""))
    what = "certified guarantee" if c.get("exact") else "guarantee, search bound (not exact)"
    return (f"{_NAMES[side]}'s {what} ${sym}$ = {float(c['guaranteed']):.4f}"
            + (f" ({method})" if method else ""))  # fmt: skip


def bound_label(sol: LearnedSolution, side: str) -> str:
    """The legend entry of ``side``'s search bound per iteration."""
    sub = _sub(sol)
    # a stationary game trains on rollouts of a truncated horizon: a bound up to its tail
    tail = " up to the rollouts' tail" if sol.stationary else ""
    if side == "blue":
        return (rf"Blue: $J^{{\alpha,\hat\beta}}_{{{sub}}}$ against the inner best response "
                rf"$\hat\beta$ ($\geq$ Blue's guarantee{tail})")  # fmt: skip
    return (rf"Red: $J^{{\hat\alpha,\beta}}_{{{sub}}}$ against the inner best response "
            rf"$\hat\alpha$ ($\leq$ Red's guarantee{tail})")  # fmt: skip


def training_data(sol: LearnedSolution, game: CompiledGame | None = None) -> Figure:
    """What :func:`render_training` draws (module docstring); a UserError for an empty curve.
    ``game`` only names the figure (default: the solution's game name)."""
    curve = np.asarray(sol.curve, dtype=np.float64)
    if curve.ndim != 2 or curve.shape[1] != len(CURVE_COLUMNS):
        raise UserError(f"training: the training curve must be an (n, {len(CURVE_COLUMNS)}) "
                        f"table, not {curve.shape}")  # fmt: skip
    if curve.shape[0] == 0:
        raise UserError("training: the results file's training curve is empty (no iteration "
                        "was recorded)")  # fmt: skip
    arrays = {name: curve[:, k].copy() for k, name in enumerate(CURVE_COLUMNS)}
    notes: list[str] = []
    for side in ("blue", "red"):
        c = _certificate(sol, side)
        if c is None:
            notes.append(f"{side}: not certified (no guaranteed value stored)")
            continue
        arrays[f"{side}_guaranteed"] = np.array([float(c["guaranteed"])])
        notes.append(f"{side}: guaranteed {float(c['guaranteed']):.6f} ("
                     f"{'exact' if c.get('exact') else 'not exact'}, {c.get('method', '?')})")
    name = game.name if game is not None else sol.game_name
    kind = (f"infinite horizon, $\\gamma = {sol.discount:g}$" if sol.stationary
            else f"T = {sol.horizon}")  # fmt: skip
    title = f"{name}: training of the learned strategies ({kind}, seed {sol.seed})"
    n = curve.shape[0]
    last = curve[-1]
    panel = (f"{n} iterations in {last[1]:.1f} s: bounds at the initial pair "
             r"$(\mu_0, \nu_0)$ from training's inner best responses")  # fmt: skip
    fig = Figure("training", title, [Panel(panel, "training", arrays)], notes=notes)
    fig.notes.append(f"last iteration {int(last[0])}: blue bound {last[2]:.6f}, red bound "
                     f"{last[3]:.6f}")  # fmt: skip
    if sol.stationary:
        fig.notes.append("stationary: training's values are rollouts of its truncated horizon")
    return fig


def render_training(fig_data: Figure, sol: LearnedSolution) -> Any:
    """The ``matplotlib.figure.Figure`` of ``fig_data`` (from :func:`training_data`)."""
    with recorded_warnings(fig_data.notes):
        return _render(fig_data, sol)


def _render(fig_data: Figure, sol: LearnedSolution) -> Any:
    from matplotlib.ticker import MaxNLocator

    fig = new_figure(figsize=(8.0, 5.6), layout="constrained")
    ax = fig.subplots(1, 1)
    a = fig_data.panels[0].arrays
    x = a["iteration"]
    marked = len(x) <= MARKED_ITERATIONS
    for side, colour in (("blue", BLUE), ("red", RED)):
        ax.plot(x, a[f"{side}_bound"], color=colour, lw=1.6, marker="o" if marked else "None",
                ms=4, zorder=4, label=bound_label(sol, side))  # fmt: skip
        ax.plot(x, a[f"{side}_objective"], color=colour, lw=1.0, ls=":", alpha=0.8, zorder=3,
                label=f"{_NAMES[side]}: batch objective (mean over the training starts)")
        if f"{side}_guaranteed" in a:
            ax.axhline(float(a[f"{side}_guaranteed"][0]), color=colour, lw=1.2, ls="--",
                       zorder=2, label=certificate_label(sol, side))  # fmt: skip
    ax.set_xlabel("iteration")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # iterations are whole numbers
    ax.set_ylabel(rf"value at $(\mu_0, \nu_0)$, $J^{{\alpha,\beta}}_{{{_sub(sol)}}}$")
    if len(x) == 1:  # one point: a visible x-range around it
        ax.set_xlim(x[0] - 1, x[0] + 1)
    ax.margins(y=0.15)
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    fig_data.legend = list(labels)
    ax.legend(handles, labels, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12),
              ncol=1, frameon=False)  # fmt: skip
    ax.set_title(fig_data.panels[0].title, fontsize=10)
    suptitle_fitted(fig, fig_data.title, fontsize=11)
    return fig


__all__ = ["bound_label", "certificate_label", "render_training", "training_data"]
