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

from ..arrays import FloatArray
from ..coordinator.solution import Solution
from ..coordinator.solver import trajectory
from ..game.compiled import CompiledGame
from .common import (
    GREEN,
    ORANGE,
    STATE_COLOURS,
    Figure,
    LabelItem,
    Mark,
    Panel,
    fmt_team_mf,
    lower_tex,
    new_figure,
    place_labels,
    recorded_warnings,
    state_tex,
    suptitle_fitted,
    upper_tex,
)

KINDS = (("maxmin", "lower"), ("minmax", "upper"))


def trajectory_data(
    game: CompiledGame, sol: Solution, mu0: FloatArray, nu0: FloatArray, steps: int | None = None
) -> Figure:
    """What :func:`render_trajectory` draws: panels ``blue``, ``red`` (arrays ``t`` and, per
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
        f"{game.name}: max-min and min-max trajectories from $\\mu_0$ = "
        f"{fmt_team_mf(game.blue, mu0)}, $\\nu_0$ = {fmt_team_mf(game.red, nu0)}"
    )
    fig = Figure("trajectory", title, panels)
    if all(coincide(p) for p in panels):
        fig.notes.append(SAME_NOTE)
    if sol.stationary:
        fig.title += f" (stationary, $\\gamma = {sol.discount:g}$, first {len(ts) - 1} steps)"
        fig.notes.append("stationary")
    return fig


#: up to this horizon every point is marked and labelled with its value (the paper's figure has
#: T = 2); beyond it the curves are plain lines with integer ticks chosen by matplotlib, so a
#: horizon of 2000 draws in a second instead of labelling 8000 points
LABELLED_HORIZON = 12


def render_trajectory(fig_data: Figure, game: CompiledGame) -> Any:
    """The ``matplotlib.figure.Figure`` of ``fig_data`` (from :func:`trajectory_data`)."""
    with recorded_warnings(fig_data.notes):
        return _render(fig_data, game)


#: how the two trajectories are told apart, in every panel: max-min a solid line with small
#: filled circles drawn on top, min-max a dashed line with larger hollow squares beneath, so
#: that where they coincide both stay visible (a circle inside a square)
MAXMIN_STYLE = {"ls": "-", "marker": "o", "ms": 4.5, "lw": 1.5, "zorder": 4}
MINMAX_STYLE = {"ls": "--", "marker": "s", "ms": 8.5, "lw": 1.6, "mfc": "none", "mew": 1.3,
                "zorder": 3}  # fmt: skip
#: trajectories closer than this everywhere are said to coincide (a note and the legend)
SAME_TOL = 1e-9
SAME_NOTE = "the max-min and min-max trajectories coincide"


def coincide(p: Panel) -> bool:
    """Whether the panel's max-min and min-max curves are the same (within :data:`SAME_TOL`)."""
    return bool(np.max(np.abs(p.arrays["maxmin"] - p.arrays["minmax"])) <= SAME_TOL)


def _style(kind: str, short: bool) -> dict[str, Any]:
    st = dict(MAXMIN_STYLE if kind == "maxmin" else MINMAX_STYLE)
    if not short:  # a long horizon: lines only
        st["marker"] = "None"
    return st


def _render(fig_data: Figure, game: CompiledGame) -> Any:
    from matplotlib.lines import Line2D
    from matplotlib.ticker import MaxNLocator

    n = len(fig_data.panels)
    ncols = n if n <= 4 else math.ceil(n / 2)
    nrows = math.ceil(n / ncols)
    fig = new_figure(figsize=(13.0 * max(1.0, ncols / 3), 4.9 * nrows), layout="constrained")
    axes = list(fig.subplots(nrows, ncols, squeeze=False).ravel())
    for ax in axes[n:]:
        fig.delaxes(ax)
    stationary = "stationary" in fig_data.notes
    same = SAME_NOTE in fig_data.notes
    labels: list[tuple[Any, list[LabelItem]]] = []
    for ax, p in zip(axes, fig_data.panels, strict=False):
        t = p.arrays["t"]
        short = len(t) <= LABELLED_HORIZON + 1
        handles: list[Any] = []
        items: list[LabelItem] = []
        if p.kind != "value":
            side, _, name = p.kind.partition(".")
            team = game.blue if side == "blue" else game.red
            q = next((x for x in team.populations if x.name == name), team.populations[0])
            states = team.states[q.states]
            sym = r"\mu_t" if side == "blue" else r"\nu_t"
            for s, state in enumerate(states):
                c = STATE_COLOURS[s % len(STATE_COLOURS)]
                ax.plot(t, p.arrays["maxmin"][:, s], color=c, **_style("maxmin", short))
                ax.plot(t, p.arrays["minmax"][:, s], color=c, **_style("minmax", short))
                handles.append(Line2D([], [], color=c, lw=6, alpha=0.8,
                                      label=rf"${sym}({state_tex(state)})$"))  # fmt: skip
            if len(states) == 2 and short:  # the paper quotes state 1's moves: label them
                items = _pair_items(t, p.arrays["maxmin"][:, 0], p.arrays["minmax"][:, 0],
                                    (STATE_COLOURS[0], STATE_COLOURS[0]), first=1)  # fmt: skip
            ax.set_ylabel("mean field")
            ax.set_ylim(-0.05, 1.05)
            colours = ("black", "black")
            names = ("max-min", "min-max")
        else:
            tl = "" if stationary else "t"
            ax.plot(t, p.arrays["maxmin"], color=GREEN, **_style("maxmin", short))
            ax.plot(t, p.arrays["minmax"], color=ORANGE, **_style("minmax", short))
            if short:
                items = _pair_items(t, p.arrays["maxmin"], p.arrays["minmax"], (GREEN, ORANGE),
                                    first=0)  # fmt: skip
            # a stationary solution has one value function, the same at every step (no t)
            what = "stationary value" if stationary else "value"
            ax.set_ylabel(what + r" at $(\mu_t, \nu_t)$")
            ax.margins(y=0.2)
            colours = (GREEN, ORANGE)
            names = (f"max-min, lower ${lower_tex(tl)}$", f"min-max, upper ${upper_tex(tl)}$")
        for kind, c, nm in zip(("maxmin", "minmax"), colours, names, strict=True):
            handles.append(Line2D([], [], color=c, **_style(kind, short), label=nm))
        ax.set_xlabel("$t$")
        if short:
            ax.set_xticks(t)
            ax.set_xlim(t[0] - 0.3, t[-1] + 0.6)
        else:
            ax.xaxis.set_major_locator(MaxNLocator(nbins=8, integer=True))
            ax.set_xlim(t[0], t[-1])
        ax.grid(alpha=0.3)
        ax.set_title(p.title, fontsize=10)
        # below the panel: a legend inside would cover some trajectory sooner or later
        ax.legend(handles=handles, fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.16),
                  ncol=min(4, len(handles)), frameon=False,
                  title="max-min and min-max coincide" if same else None,
                  title_fontsize=7.5)  # fmt: skip
        labels.append((ax, items))
    suptitle_fitted(fig, fig_data.title, fontsize=11)
    place_labels(labels, fontsize=7)  # last: they are placed clear of everything else
    return fig


def _pair_items(t: FloatArray, a: FloatArray, b: FloatArray, colours: tuple[str, str],
                first: int) -> list[LabelItem]:  # fmt: skip
    """The value labels of both curves' points from ``t[first]``: one label where the two
    points coincide, else the higher labelled above and the lower below; a point whose label
    would repeat the one before it on its curve (a settled trajectory) is not labelled."""
    items: list[LabelItem] = []
    last: list[str | None] = [None, None]
    for k in range(first, len(t)):
        texts = (f"{a[k]:.4f}", f"{b[k]:.4f}")
        same = texts[0] == texts[1]
        for i, (v, w) in enumerate(((a[k], b[k]), (b[k], a[k]))):
            if texts[i] != last[i] and not (same and i == 1):
                items.append((float(t[k]), float(v), texts[i], colours[i], bool(v < w)))
            last[i] = texts[i]
    return items
