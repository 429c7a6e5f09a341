"""Figures of a linear-quadratic game (``mftg plot LQ.h5 trajectory|gap``; issue 30).

``trajectory``: the team means ``\\bar{x}_t``, ``\\bar{y}_t`` under the mean-field strategies over
``t = 0..T`` (an infinite horizon: ``--steps``, default 30), with the spread of one agent's state
around them: its covariance ``Cov(x_{i,t}) = Cov(\\bar{x}_t) + D_t``
(:func:`mftg_cli.linear_quadratic.finite.moments`; ``D_t`` the agents' average deviation second
moment). In the infinite population (the default) the means are deterministic and ``Cov =
D_t``; with ``--n`` the empirical means of N1, N2 agents fluctuate too. When both teams' states
have at least two coordinates the figure is the plane of the first two, the means as paths and
2-standard-deviation ellipses (``{z : z' C^-1 z <= 4}`` of the 2 x 2 block ``C``) at
:data:`ELLIPSES` times spread over the horizon (the first and the last among them), the start
and end points marked; otherwise the first coordinate of each team
against ``t`` with a band of 2 standard deviations. ``gap``: the LQ gap study
(:func:`mftg_cli.linear_quadratic.study.gap_study`) drawn by the finite-state gap figure's own
code (:mod:`mftg_cli.plots.gap`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..errors import UserError
from ..linear_quadratic.finite import moments
from ..linear_quadratic.model import LQGame
from ..linear_quadratic.riccati import LQSolution
from .common import BLUE, RED, Figure, Mark, Panel, new_figure, recorded_warnings

#: most ellipses per team on the plane figure
ELLIPSES = 4
#: an infinite horizon's default number of steps drawn
DEFAULT_STEPS = 30
#: the figures of an LQ results file
LQ_WHATS = ("trajectory", "gap")


def trajectory_data(game: LQGame, sol: LQSolution, n1: int | None = None, n2: int | None = None,
                    steps: int | None = None) -> Figure:  # fmt: skip
    """One panel (kind ``trajectory``): arrays ``t: (K+1,)``, ``blue_mean: (K+1, n1)``,
    ``red_mean: (K+1, n2)``, ``blue_cov: (K+1, n1, n1)``, ``red_cov: (K+1, n2, n2)`` (one
    agent's state covariance), ``ellipse_t`` (the times with an ellipse; empty for bands) and
    ``plane`` (1: the plane figure, 0: bands); marks at ``t = 0`` and ``t = K`` per team."""
    if steps is not None and game.horizon is not None:
        raise UserError(f"--steps: only for horizon: infinite; {game.name} has T = "
                        f"{game.horizon}")  # fmt: skip
    K = game.horizon if game.horizon is not None else (steps or DEFAULT_STEPS)
    mom = moments(game, sol.blue, sol.red, n1, n2, K)
    b, r = game.blue.n, game.red.n
    blue_cov = mom.mean_cov[:, :b, :b] + mom.dev_blue
    red_cov = mom.mean_cov[:, b:, b:] + mom.dev_red
    plane = b >= 2 and r >= 2
    ts = np.arange(K + 1, dtype=np.float64)
    ell = np.unique(np.linspace(0, K, min(ELLIPSES, K + 1)).round()) if plane else np.array([])
    arrays = {
        "t": ts, "blue_mean": mom.mean[:, :b], "red_mean": mom.mean[:, b:],
        "blue_cov": blue_cov, "red_cov": red_cov, "ellipse_t": ell.astype(np.float64),
        "plane": np.array(float(plane)),
    }  # fmt: skip
    marks: list[Mark] = []
    for team, mean in (("blue", mom.mean[:, :b]), ("red", mom.mean[:, b:])):
        for t in (0, K):
            marks.append(Mark(f"{team} mean {np.round(mean[t], 4).tolist()}", None, None, None,
                              t))  # fmt: skip
    pop = "infinite population" if n1 is None else f"N1 = {n1}, N2 = {n2}"
    notes = [f"population: {pop}; the value V = {sol.value:.6g}"]
    if plane and max(b, r) > 2:
        notes.append(f"the plane of the first two state coordinates (Blue has {b}, Red {r})")
    if not plane and max(b, r) > 1:
        notes.append("the first state coordinate of each team")
    title = f"Team means under the mean-field strategies: {game.name} ({pop})"
    return Figure("trajectory", title, [Panel("trajectory", "trajectory", arrays, marks)],
                  notes=notes)  # fmt: skip


def render_trajectory(fig_data: Figure) -> Any:
    """The ``matplotlib.figure.Figure`` of ``fig_data`` (from :func:`trajectory_data`)."""
    with recorded_warnings(fig_data.notes):
        return _render(fig_data)


def _ellipse(C: np.ndarray, k: float = 2.0, points: int = 80) -> np.ndarray:
    """Points ``(points, 2)`` of ``{z : z'C^-1 z = k^2}`` for a 2 x 2 covariance ``C``
    (``k`` standard deviations along each principal axis)."""
    w, V = np.linalg.eigh(0.5 * (C + C.T))
    a = np.linspace(0.0, 2.0 * np.pi, points)
    circle = np.stack([np.cos(a), np.sin(a)], axis=1)
    return np.asarray(k * circle * np.sqrt(np.clip(w, 0.0, None)) @ V.T)


def _render(fig_data: Figure) -> Any:
    p = fig_data.panels[0]
    A = p.arrays
    fig = new_figure(figsize=(8.4, 6.0), layout="constrained")
    ax = fig.subplots()
    teams = (("Blue", r"\bar{x}_t", "blue", BLUE), ("Red", r"\bar{y}_t", "red", RED))
    if float(A["plane"]) > 0:
        for name, sym, key, c in teams:
            mean, cov = A[f"{key}_mean"], A[f"{key}_cov"]
            ax.plot(mean[:, 0], mean[:, 1], "-", color=c, lw=1.6, marker=".", ms=4,
                    label=f"{name} mean ${sym}$")  # fmt: skip
            ax.plot(mean[0, 0], mean[0, 1], "o", color=c, ms=8, mfc="white", mew=1.5,
                    label=f"{name} at $t = 0$")  # fmt: skip
            ax.plot(mean[-1, 0], mean[-1, 1], "s", color=c, ms=7,
                    label=f"{name} at $t = {int(A['t'][-1])}$")  # fmt: skip
            for i, t in enumerate(A["ellipse_t"].astype(int)):
                e = _ellipse(cov[t][:2, :2]) + mean[t, :2]
                ax.plot(e[:, 0], e[:, 1], color=c, lw=0.9, alpha=0.55,
                        label=f"{name}: one agent's state, 2 s.d. at "
                        f"$t = {', '.join(str(int(x)) for x in A['ellipse_t'])}$"
                        if i == 0 else None)  # fmt: skip
        ax.set_xlabel(r"first state coordinate ($x^{(1)}$, $y^{(1)}$)")
        ax.set_ylabel(r"second state coordinate ($x^{(2)}$, $y^{(2)}$)")
        ax.set_aspect("equal", adjustable="datalim")
    else:
        t = A["t"]
        for name, sym, key, c in teams:
            mean, cov = A[f"{key}_mean"][:, 0], A[f"{key}_cov"][:, 0, 0]
            sd = np.sqrt(np.clip(cov, 0.0, None))
            ax.plot(t, mean, "-", color=c, lw=1.6, label=f"{name} mean ${sym}$")
            ax.fill_between(t, mean - 2 * sd, mean + 2 * sd, color=c, alpha=0.18, lw=0,
                            label=f"{name}: one agent, mean $\\pm$ 2 s.d.")  # fmt: skip
        ax.set_xlabel("$t$")
        ax.set_ylabel(r"first state coordinate ($x^{(1)}$, $y^{(1)}$)")
    ax.set_title(fig_data.title, fontsize=10)
    ax.grid(True, alpha=0.3)
    leg = ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig_data.legend = [x.get_text() for x in leg.get_texts()]
    return fig


def lq_figure_for(
    game: LQGame, sol: LQSolution, what: str, *, ns: Sequence[int] | None = None,
    n1: int | None = None, n2: int | None = None, steps: int | None = None,
) -> tuple[Figure, Callable[[], Any]]:
    """``(data, render)`` of figure ``what`` of an LQ solution: ``trajectory`` (with ``n1``,
    ``n2`` agents, default the infinite population; ``steps`` for an infinite horizon) or
    ``gap`` (over the totals ``ns``)."""
    if what not in LQ_WHATS:
        raise UserError(f"WHAT: {what!r} is not a figure of a linear-quadratic results file; "
                        f"choose one of {', '.join(LQ_WHATS)}")  # fmt: skip
    if what == "trajectory":
        if ns is not None and len(ns) != 1:
            raise UserError("--n: the trajectory figure takes one population (e.g. --n 20)")
        data = trajectory_data(game, sol, n1, n2, steps)
        return data, lambda: render_trajectory(data)
    if steps is not None:
        raise UserError("--steps: not used by gap (only by trajectory)")
    from ..linear_quadratic.study import BEST_RESPONSE_NOTE, gap_study
    from .gap import gap_data, render_gap

    report = gap_study(game, sol, ns, "both")
    data = gap_data(report)
    data.notes.append(f"note: {BEST_RESPONSE_NOTE}")
    return data, lambda: render_gap(data, report)


__all__ = ["LQ_WHATS", "lq_figure_for", "render_trajectory", "trajectory_data"]
