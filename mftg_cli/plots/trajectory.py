"""The max-min and min-max trajectories (``mftg plot RESULT.h5 trajectory``); paper: Example 1's
figure "Max-min and min-max trajectory of the coordinator game".

From ``(mu0, nu0)`` the trajectories of :func:`mftg_cli.coordinator.solver.trajectory` (those
``mftg solve`` prints): at each ``t < T`` the one-step max-min (``kind="lower"``: Blue's max-min
target, Red's reply) or min-max (``"upper"``: Red's min-max target, Blue's reply) moves the pair,
and ``value`` is the lower (upper) value ``J_t`` there (``r_T`` at ``T``). Arrays per trajectory:
``mu: (T+1, X)``, ``nu: (T+1, Y)``, ``value: (T+1,)``.

A team of sub-populations (issue 18) gets a panel per sub-population (kind ``blue.NAME``),
each with its own distribution ``mu^p_t: (T+1, S_p)`` (its block of ``mu_t``, summing to 1).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..coordinator.solution import Solution
from ..coordinator.solver import trajectory
from ..game.compiled import CompiledGame
from .common import (
    GREEN,
    ORANGE,
    STATE_COLOURS,
    Figure,
    FloatArray,
    Mark,
    Panel,
    fmt_mf,
    lower_tex,
    new_figure,
    recorded_warnings,
    save,
    state_tex,
    upper_tex,
)

KINDS = (("maxmin", "lower"), ("minmax", "upper"))


def trajectory_data(
    game: CompiledGame, sol: Solution, mu0: FloatArray, nu0: FloatArray, steps: int | None = None
) -> Figure:
    """What :func:`draw_trajectory` draws: panels ``blue``, ``red`` (arrays ``t`` and, per
    trajectory, ``maxmin``/``minmax: (T+1, S)``) and ``value`` (``(T+1,)`` each), and a mark per
    step of each trajectory. A stationary solution: the first ``steps`` (default 10) decisions
    and where they lead (``steps + 1`` points), each valued by the one-step operator."""
    mu0 = np.asarray(mu0, dtype=np.float64)
    nu0 = np.asarray(nu0, dtype=np.float64)
    paths = {name: trajectory(game, sol, mu0, nu0, kind, steps) for name, kind in KINDS}
    ts = np.arange(len(paths["maxmin"]), dtype=np.float64)
    arr: dict[str, dict[str, FloatArray]] = {}
    for name, path in paths.items():
        arr[name] = {
            "mu": np.array([s["mu"] for s in path], dtype=np.float64),
            "nu": np.array([s["nu"] for s in path], dtype=np.float64),
            "value": np.array([s["value"] for s in path], dtype=np.float64),
        }
    marks = [
        Mark(
            name,
            arr[name]["mu"][k].tolist(),
            arr[name]["nu"][k].tolist(),
            float(arr[name]["value"][k]),
            k,
        )
        for name in arr
        for k in range(len(ts))
    ]
    panels = []
    for side, team, key, sym in (("blue", game.blue, "mu", r"\mu"), ("red", game.red, "nu",
                                                                      r"\nu")):  # fmt: skip
        if not team.written_populations:
            panels.append(Panel(f"{side.capitalize()}'s mean field ${sym}_t$", side,
                                {"t": ts, "maxmin": arr["maxmin"][key],
                                 "minmax": arr["minmax"][key]}))  # fmt: skip
            continue
        for q in team.populations:  # each sub-population's own distribution (its block)
            b = q.states
            title = f"{side.capitalize()}'s {q.name}: ${sym}^{{\\mathrm{{{q.name}}}}}_t$"
            panels.append(Panel(title, f"{side}.{q.name}",
                                {"t": ts, "maxmin": arr["maxmin"][key][:, b],
                                 "minmax": arr["minmax"][key][:, b]}))  # fmt: skip
    panels.append(Panel("value along the trajectories", "value",
                        {"t": ts, "maxmin": arr["maxmin"]["value"],
                         "minmax": arr["minmax"]["value"]}, marks))  # fmt: skip
    title = (
        f"{game.name}: max-min and min-max trajectories from $\\mu_0 = {fmt_mf(mu0)}$, "
        f"$\\nu_0 = {fmt_mf(nu0)}$"
    )
    fig = Figure("trajectory", title, panels)
    if sol.stationary:
        fig.title += f" (stationary, $\\gamma = {sol.discount:g}$, first {len(ts) - 1} steps)"
        fig.notes.append("stationary")
    return fig


#: up to this horizon every point is marked and labelled with its value (the paper's figure has
#: T = 2); beyond it the curves are plain lines with integer ticks chosen by matplotlib, so a
#: horizon of 2000 draws in a second instead of labelling 8000 points
LABELLED_HORIZON = 12


def draw_trajectory(fig_data: Figure, path: Any, game: CompiledGame) -> Figure:
    """Draw ``fig_data`` (from :func:`trajectory_data`) to ``path``; returns it with ``file``."""
    fig = render_trajectory(fig_data, game)
    fig_data.file = save(fig, path, notes=fig_data.notes)
    return fig_data


def render_trajectory(fig_data: Figure, game: CompiledGame) -> Any:
    """The ``matplotlib.figure.Figure`` of ``fig_data`` (from :func:`trajectory_data`)."""
    with recorded_warnings(fig_data.notes):
        return _render(fig_data, game)


def _render(fig_data: Figure, game: CompiledGame) -> Any:
    from matplotlib.ticker import MaxNLocator

    n = len(fig_data.panels)
    ncols = n if n <= 4 else math.ceil(n / 2)
    nrows = math.ceil(n / ncols)
    fig = new_figure(figsize=(13.0 * max(1.0, ncols / 3), 4.3 * nrows), layout="constrained")
    axes = list(fig.subplots(nrows, ncols, squeeze=False).ravel())
    for ax in axes[n:]:
        fig.delaxes(ax)
    for ax, p in zip(axes, fig_data.panels, strict=False):
        t = p.arrays["t"]
        short = len(t) <= LABELLED_HORIZON + 1
        mk, mk2 = ("o-", "s--") if short else ("-", "--")
        if p.kind != "value":
            side, _, name = p.kind.partition(".")
            team = game.blue if side == "blue" else game.red
            q = next((x for x in team.populations if x.name == name), team.populations[0])
            states = team.states[q.states]
            sym = r"\mu_t" if side == "blue" else r"\nu_t"
            for s, state in enumerate(states):
                c = STATE_COLOURS[s % len(STATE_COLOURS)]
                lab = rf"${sym}({state_tex(state)})$"
                ax.plot(t, p.arrays["maxmin"][:, s], mk, color=c, lw=1.6, label=f"{lab} max-min")
                ax.plot(t, p.arrays["minmax"][:, s], mk2, color=c, lw=1.2, mfc="white",
                        label=f"{lab} min-max")  # fmt: skip
            if len(states) == 2 and short:  # the paper quotes state 1's moves: label them
                _label_pair(ax, t, p.arrays["maxmin"][:, 0], p.arrays["minmax"][:, 0],
                            (STATE_COLOURS[0], STATE_COLOURS[0]), first=1)  # fmt: skip
            ax.set_ylabel("mean field")
            ax.set_ylim(-0.05, 1.05)
        else:
            tl = "" if "stationary" in fig_data.notes else "t"
            ax.plot(t, p.arrays["maxmin"], mk, color=GREEN, lw=1.6,
                    label=f"max-min, lower ${lower_tex(tl)}$")  # fmt: skip
            ax.plot(t, p.arrays["minmax"], mk2, color=ORANGE, lw=1.2, mfc="white",
                    label=f"min-max, upper ${upper_tex(tl)}$")  # fmt: skip
            if short:
                _label_pair(ax, t, p.arrays["maxmin"], p.arrays["minmax"], (GREEN, ORANGE),
                            first=0)  # fmt: skip
            ax.set_ylabel("value at $(\\mu_t, \\nu_t)$")
            ax.margins(y=0.15)
        ax.set_xlabel("$t$")
        if short:
            ax.set_xticks(t)
            ax.set_xlim(t[0] - 0.15, t[-1] + 0.45)
        else:
            ax.xaxis.set_major_locator(MaxNLocator(nbins=8, integer=True))
            ax.set_xlim(t[0], t[-1])
        ax.grid(alpha=0.3)
        ax.set_title(p.title, fontsize=10)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(fig_data.title, fontsize=11)
    return fig


def _label_pair(ax: Any, t: FloatArray, a: FloatArray, b: FloatArray, colours: tuple[str, str],
                first: int) -> None:  # fmt: skip
    """Label both curves' points from ``t[first]``: the higher of each pair above its point,
    the lower below, so the two labels never sit on each other; a label that would overlap one
    already placed (the next step's, at about the same height: a trajectory that has settled)
    is left out, so every label drawn is readable."""
    lo = float(min(np.min(a), np.min(b)))
    hi = float(max(np.max(a), np.max(b)))
    span = max(hi - lo, 1e-12)
    placed: list[tuple[float, float, bool]] = []  # (t, value, above)
    for k in range(first, len(t)):
        same = abs(a[k] - b[k]) < 5e-5  # one label for coinciding points
        pairs = [(a[k], b[k], colours[0])] + ([] if same else [(b[k], a[k], colours[1])])
        for v, other, c in pairs:
            up = bool(v >= other)
            # a label is about one step wide and 6% of the value range high
            if any(abs(t[k] - tp) < 1.2 and abs(v - vp) < 0.06 * span and up == upp
                   for tp, vp, upp in placed):  # fmt: skip
                continue
            placed.append((float(t[k]), float(v), up))
            ax.annotate(
                f"{v:.4f}",
                (t[k], v),
                xytext=(5, 6 if up else -6),
                fontsize=7,
                va="bottom" if up else "top",
                textcoords="offset points",
                color=c,
            )
