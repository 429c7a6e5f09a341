"""The max-min and min-max trajectories (``mftg plot RESULT.h5 trajectory``); paper: Example 1's
figure "Max-min and min-max trajectory of the coordinator game".

From ``(mu0, nu0)`` the trajectories of :func:`mftg_cli.coordinator.solver.trajectory` (those
``mftg solve`` prints): at each ``t < T`` the one-step max-min (``kind="lower"``: Blue's max-min
target, Red's reply) or min-max (``"upper"``: Red's min-max target, Blue's reply) moves the pair,
and ``value`` is the lower (upper) value ``J_t`` there (``r_T`` at ``T``). Arrays per trajectory:
``mu: (T+1, X)``, ``nu: (T+1, Y)``, ``value: (T+1,)``.

A team of sub-populations (issue 18) gets a panel per sub-population (kind ``blue.NAME``),
each with its own distribution ``mu^p_t: (T+1, S_p)`` (its block of ``mu_t``, summing to 1).

A learned solution (issue 29, :func:`learned_trajectory_data`) has one path, ``learned``: both
teams play their networks ``alpha_t(mu_t, nu_t)``, ``beta_t(mu_t, nu_t)`` through the
deterministic mean-field dynamics, and ``value`` is that pair's value-to-go
``J^{alpha,beta}_{cor,t} = r_t + gamma J^{alpha,beta}_{cor,t+1}`` (``r_T`` at ``T``) along it;
no value table is needed. A stationary (discounted) one draws the first ``steps`` decisions,
its values-to-go summed over ``H`` further steps with the rest at most ``TAIL`` (a note).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..arrays import FloatArray
from ..certificates.dynamics import next_mean_field
from ..certificates.search import truncation
from ..coordinator.solution import Solution
from ..coordinator.solver import trajectory
from ..game.compiled import CompiledGame
from ..learned.solution import LearnedSolution
from .common import (
    GREEN,
    ORANGE,
    PURPLE,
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
#: the paths a trajectory figure may hold, in drawing order
PATHS = ("maxmin", "minmax", "learned")
#: a learned stationary path's values-to-go leave out at most this much (the sum's tail)
TAIL = 1e-10
#: the default decisions drawn of a stationary solution
DEFAULT_STEPS = 10


def _panels(game: CompiledGame, arr: dict[str, dict[str, FloatArray]], ts: FloatArray,
            marks: list[Mark], value_title: str) -> list[Panel]:  # fmt: skip
    """A panel per team (per sub-population of a team written with them) and the value panel,
    each holding every path of ``arr`` (``{path: {"mu", "nu", "value"}}``)."""
    panels = []
    for side, team, key, sym in (("blue", game.blue, "mu", r"\mu"), ("red", game.red, "nu",
                                                                      r"\nu")):  # fmt: skip
        if not team.written_populations:
            panels.append(Panel(f"{side.capitalize()}'s mean field ${sym}_t$", side,
                                {"t": ts, **{k: a[key] for k, a in arr.items()}}))  # fmt: skip
            continue
        for q in team.populations:  # each sub-population's own distribution (its block)
            b = q.states
            title = f"{side.capitalize()}'s {q.name}: ${sym}^{{\\mathrm{{{q.name}}}}}_t$"
            block = {k: a[key][:, b] for k, a in arr.items()}
            panels.append(Panel(title, f"{side}.{q.name}", {"t": ts, **block}))
    panels.append(Panel(value_title, "value",
                        {"t": ts, **{k: a["value"] for k, a in arr.items()}}, marks))  # fmt: skip
    return panels


def learned_trajectory_data(
    game: CompiledGame, sol: LearnedSolution, mu0: FloatArray, nu0: FloatArray,
    steps: int | None = None,
) -> Figure:  # fmt: skip
    """What :func:`render_trajectory` draws for a learned solution (module docstring): panels
    as :func:`trajectory_data`'s with one path, arrays ``t`` and ``learned: (K+1, S)`` (``K = T``,
    or ``steps``, default 10, for a stationary solution), the value panel ``learned: (K+1,)``
    the learned pair's value-to-go at each point, and a mark (label ``learned``) per point."""
    mu = np.asarray(mu0, dtype=np.float64)[None]
    nu = np.asarray(nu0, dtype=np.float64)[None]
    shown = game.horizon if game.horizon is not None else (steps or DEFAULT_STEPS)
    extra = 0 if game.horizon is not None else truncation(game, TAIL)[0]
    mus, nus, rew = [mu[0]], [nu[0]], []
    for t in range(shown + extra):  # decisions at t = 0..K-1 (and H more for the values)
        tk = 0 if game.horizon is None else t
        rew.append(float(game.reward(tk, mu, nu)[0]))
        pb = sol.local_policies("blue", t, mu, nu)
        pr = sol.local_policies("red", t, mu, nu)
        mu, nu = (next_mean_field(game, "blue", t, mu, nu, pb),
                  next_mean_field(game, "red", t, mu, nu, pr))  # fmt: skip
        mus.append(mu[0])
        nus.append(nu[0])
    g = game.discount
    if game.horizon is not None:
        rew.append(float(game.reward(game.horizon, mu, nu)[0]))  # the terminal reward r_T
        value = np.zeros(shown + 1)
        value[-1] = rew[-1]
        for t in range(shown - 1, -1, -1):
            value[t] = rew[t] + g * value[t + 1]
    else:  # J(mu_k, nu_k) ~ sum_{j=k}^{k+H-1} gamma^{j-k} r_j, the rest at most TAIL
        r = np.asarray(rew)
        w = g ** np.arange(extra)
        value = np.array([float(r[k : k + extra] @ w) for k in range(shown + 1)])
    arr = {"learned": {"mu": np.array(mus[: shown + 1]), "nu": np.array(nus[: shown + 1]),
                       "value": value}}  # fmt: skip
    ts = np.arange(shown + 1, dtype=np.float64)
    marks = [Mark("learned", arr["learned"]["mu"][k].tolist(), arr["learned"]["nu"][k].tolist(),
                  float(value[k]), k) for k in range(shown + 1)]  # fmt: skip
    panels = _panels(game, arr, ts, marks, "the learned pair's value along its trajectory")
    title = (
        f"{game.name}: trajectory of the learned strategies from $\\mu_0$ = "
        f"{fmt_team_mf(game.blue, np.asarray(mu0))}, $\\nu_0$ = "
        f"{fmt_team_mf(game.red, np.asarray(nu0))}"
    )
    fig = Figure("trajectory", title, panels)
    fig.notes.append("learned: both teams play their networks (no value tables)")
    if sol.stationary:
        fig.title += f" (stationary, $\\gamma = {sol.discount:g}$, first {shown} steps)"
        fig.notes.append("stationary")
        fig.notes.append(f"values-to-go summed over {extra} steps each, the rest at most "
                         f"{TAIL:g} (of the reward scale)")  # fmt: skip
    return fig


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
    panels = _panels(game, arr, ts, marks, "value along the trajectories")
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


#: each path's name in the legends of the mean-field panels
NAMES = {"maxmin": "max-min", "minmax": "min-max", "learned": "learned"}
#: a learned solution's one path: a solid line with diamonds
LEARNED_STYLE = {"ls": "-", "marker": "D", "ms": 5.0, "lw": 1.5, "zorder": 4}


def coincide(p: Panel) -> bool:
    """Whether the panel's max-min and min-max curves are the same (within :data:`SAME_TOL`)."""
    if "maxmin" not in p.arrays or "minmax" not in p.arrays:
        return False
    return bool(np.max(np.abs(p.arrays["maxmin"] - p.arrays["minmax"])) <= SAME_TOL)


def _style(kind: str, short: bool) -> dict[str, Any]:
    styles = {"maxmin": MAXMIN_STYLE, "minmax": MINMAX_STYLE, "learned": LEARNED_STYLE}
    st = dict(styles[kind])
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
        kinds = [k for k in PATHS if k in p.arrays]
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
                for kind in kinds:
                    ax.plot(t, p.arrays[kind][:, s], color=c, **_style(kind, short))
                handles.append(Line2D([], [], color=c, lw=6, alpha=0.8,
                                      label=rf"${sym}({state_tex(state)})$"))  # fmt: skip
            if len(states) == 2 and short:  # the paper quotes state 1's moves: label them
                first = p.arrays[kinds[0]][:, 0]
                items = _pair_items(t, first, p.arrays[kinds[-1]][:, 0],
                                    (STATE_COLOURS[0], STATE_COLOURS[0]), first=1)  # fmt: skip
            ax.set_ylabel("mean field")
            ax.set_ylim(-0.05, 1.05)
            colours: tuple[str, ...] = ("black",) * len(kinds)
            names: tuple[str, ...] = tuple(NAMES[k] for k in kinds)
        else:
            tl = "" if stationary else "t"
            path_colours = {"maxmin": GREEN, "minmax": ORANGE, "learned": PURPLE}
            for kind in kinds:
                ax.plot(t, p.arrays[kind], color=path_colours[kind], **_style(kind, short))
            if short:
                items = _pair_items(t, p.arrays[kinds[0]], p.arrays[kinds[-1]],
                                    (path_colours[kinds[0]], path_colours[kinds[-1]]),
                                    first=0)  # fmt: skip
            # a stationary solution has one value function, the same at every step (no t)
            what = "stationary value" if stationary else "value"
            ax.set_ylabel(what + r" at $(\mu_t, \nu_t)$")
            ax.margins(y=0.2)
            colours = tuple(path_colours[k] for k in kinds)
            value_names = {"maxmin": f"max-min, lower ${lower_tex(tl)}$",
                           "minmax": f"min-max, upper ${upper_tex(tl)}$",
                           "learned": f"learned, ${learned_tex(tl)}$"}  # fmt: skip
            names = tuple(value_names[k] for k in kinds)
        for kind, c, nm in zip(kinds, colours, names, strict=True):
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


def learned_tex(t: int | str) -> str:
    """The learned pair's value-to-go ``J^{alpha,beta}_{cor,t}`` (``cor`` alone: stationary)."""
    sub = r"\mathrm{cor}" if t == "" else rf"\mathrm{{cor}},{t}"
    return rf"J^{{\alpha,\beta}}_{{{sub}}}"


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
