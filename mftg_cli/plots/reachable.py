"""Reachable sets at a mean-field pair (``mftg plot RESULT.h5 reachable``); paper: Example 1's
figure, subplots (b)-(d), and "Reachable Sets", "Equivalent Form of Value Functions".

At ``(t, mu, nu)`` each team's reachable set (:func:`mftg_cli.coordinator.reachable.reachable_sets`,
exactly as the solver forms it) is drawn on its simplex: a segment for two states, a polygon on
the triangle for three, with its grid candidates (grid points within 1e-9) and its vertices,
the current mean field, the max-min target with Red's reply and the min-max target with Blue's
reply (``one_step`` at the exact pair, kinds ``"lower"`` and ``"upper"``).

For two two-state teams a second panel shows ``J_{t+1}`` over the product of the candidates
(the box ``R_mu x R_nu``), with the marginal functions

    m(mu') = min_{nu' in C_nu} lower_{t+1}(mu', nu')     (maximized by the max-min target)
    M(nu') = max_{mu' in C_mu} upper_{t+1}(mu', nu')     (minimized by the min-max target)

so that ``max m = lower_t(mu, nu) - r_t`` and ``min M = upper_t(mu, nu) - r_t``. Off-grid
candidates (the vertices) are valued by the solver's interpolation (linear for two states).
Shapes: ``C_mu``/``C_nu`` candidates per team, ``V`` vertices, ``S`` states.

A team of sub-populations (issue 18): an agent stays in its sub-population, so the team's set
is the product of its sub-populations' sets (each from its own kernel at everyone's mean
fields and its own distribution, on its own grid), and each is drawn in a panel of its own
(kind ``set_blue.NAME``; a segment or a polygon), with that sub-population's block of the
current mean field and of the targets. The box of ``J_{t+1}`` needs one coordinate per team
and is not drawn then (a note says so); a sub-population of four or more states is refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..arrays import FloatArray
from ..coordinator.reachable import candidate_mask, reachable_sets
from ..coordinator.simplex import kuhn_weights
from ..coordinator.solution import Solution
from ..coordinator.solver import one_step
from ..errors import UserError
from ..game.compiled import CompiledGame, Team
from .common import (
    BLUE,
    CMAP,
    GREEN,
    GREY,
    ORANGE,
    RED,
    Figure,
    Mark,
    Panel,
    draw_triangle,
    fmt_mf,
    lower_tex,
    new_figure,
    recorded_warnings,
    simplex_xy,
    state_tex,
    value_tex,
)


def interpolation_matrix(points: FloatArray, grid_size: int, resolution: int) -> FloatArray:
    """``W: (C, G)``: ``W @ f_grid`` interpolates ``f`` at ``points: (C, S)`` as the solver does."""
    idx, w = kuhn_weights(points, resolution)
    W = np.zeros((points.shape[0], grid_size))
    np.add.at(W, (np.arange(points.shape[0])[:, None], idx), w)
    return W


def team_set(
    game: CompiledGame, team: Team, t: int, mu: FloatArray, nu: FloatArray, sol: Solution
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(vertices (V, S), grid candidates (K, S), candidates (C, S))`` of ``team``'s reachable
    set at ``(t, mu, nu)``; candidates = grid candidates in grid order, then the vertices (the
    solver's order, README "Tie rule")."""
    P = game.kernel(team, t, mu[None], nu[None], check=True)
    own = mu if team is game.blue else nu
    R = sol.resolution_blue if team is game.blue else sol.resolution_red
    grid = sol.grid_blue if team is game.blue else sol.grid_red
    sets = reachable_sets(P, own[None], team.available, R)
    verts = sets.vertices[0, : int(sets.n_vertices[0])]
    on_grid = grid[candidate_mask(sets, 0, grid.shape[0])]
    return verts, on_grid, np.vstack([on_grid, verts])


def reachable_data(
    game: CompiledGame, sol: Solution, t: int, mu: FloatArray, nu: FloatArray
) -> Figure:
    """What :func:`render_reachable` draws at ``(t, mu, nu)``, ``t in 0..T-1`` (module docstring);
    a stationary solution's sets and table are the same at every ``t`` (drawn without one)."""
    T = game.horizon
    if T is None:
        if t != 0:
            raise UserError("--t: a stationary solution (horizon: infinite) has the same "
                            "reachable sets at every t; leave out --t")  # fmt: skip
    elif not 0 <= t < T:
        raise UserError(f"--t: reachable sets are drawn at t in 0..{T - 1}, not {t}")
    st = sol.stationary
    tj: int | str = "" if st else t + 1  # of the table maximized over
    if game.blue.written_populations or game.red.written_populations:
        return _product_data(game, sol, t, np.asarray(mu, float), np.asarray(nu, float))
    for team in (game.blue, game.red):
        if team.n_states not in (2, 3):
            raise UserError(
                f"reachable: {team.name} has {team.n_states} state"
                f"{'' if team.n_states == 1 else 's'}; reachable sets are drawn "
                "for teams of 2 or 3 states (a segment or a polygon); 'trajectory' draws any game"
            )
    mu = np.asarray(mu, dtype=np.float64)
    nu = np.asarray(nu, dtype=np.float64)
    lo = one_step(game, sol, t, mu, nu, "lower")
    up = one_step(game, sol, t, mu, nu, "upper")
    r = float(game.reward(t, mu[None], nu[None])[0])
    panels: list[Panel] = []
    sets = {}
    for side, team in (("blue", game.blue), ("red", game.red)):
        verts, on_grid, cands = team_set(game, team, t, mu, nu, sol)
        sets[side] = cands
        own = mu if side == "blue" else nu
        now, nxt = (None, None) if st else (t, t + 1)
        if side == "blue":
            marks = [
                Mark("current", mu.tolist(), None, None, now),
                Mark("max-min target", lo.blue_target.tolist(), None, lo.value, nxt),
                Mark("Blue's reply (min-max)", up.blue_target.tolist(), None, up.value, nxt),
            ]
        else:
            marks = [
                Mark("current", None, nu.tolist(), None, now),
                Mark("Red's reply (max-min)", None, lo.red_target.tolist(), lo.value, nxt),
                Mark("min-max target", None, up.red_target.tolist(), up.value, nxt),
            ]
        sub = "" if st else f",{t}"
        sym = (rf"\mathcal{{R}}_{{\mu{sub}}}" if side == "blue"
               else rf"\mathcal{{R}}_{{\nu{sub}}}")  # fmt: skip
        title = f"{side.capitalize()}'s reachable set ${sym}$ from {fmt_mf(own)}"
        arrays = {"vertices": verts, "grid_candidates": on_grid, "current": own}
        panels.append(Panel(title, f"set_{side}", arrays, marks, None if st else t))
    if game.blue.n_states == 2 and game.red.n_states == 2:
        cm, cn = sets["blue"], sets["red"]
        om, on = np.argsort(cm[:, 0], kind="stable"), np.argsort(cn[:, 0], kind="stable")
        cm, cn = cm[om], cn[on]
        Wm = interpolation_matrix(cm, sol.grid_blue.shape[0], sol.resolution_blue)
        Wn = interpolation_matrix(cn, sol.grid_red.shape[0], sol.resolution_red)
        J_lo, J_up = sol.next_table("lower", t), sol.next_table("upper", t)
        z_lo = Wm @ J_lo @ Wn.T  # (C_mu, C_nu)
        z_up = Wm @ J_up @ Wn.T
        arrays = {
            "x": cm[:, 0],
            "y": cn[:, 0],
            "z": z_lo,
            "z_upper": z_up,
            "maxmin_marginal": z_lo.min(axis=1),  # m(mu'), (C_mu,)
            "minmax_marginal": z_up.max(axis=0),  # M(nu'), (C_nu,)
            # the grid steps 1/R (Blue's, Red's): the width of a lone candidate's cell
            "step": np.array([1.0 / sol.resolution_blue, 1.0 / sol.resolution_red]),
        }
        nxt = None if st else t + 1
        g = sol.discount  # a value is r + gamma J(next): the box's J at the chosen pair
        marks = [
            Mark("max-min", lo.blue_target.tolist(), lo.red_target.tolist(), (lo.value - r) / g,
                 nxt),
            Mark("min-max", up.blue_target.tolist(), up.red_target.tolist(), (up.value - r) / g,
                 nxt),
        ]  # fmt: skip
        same = bool(np.max(np.abs(J_up - J_lo)) <= 1e-9)
        what = f"${value_tex(tj)}$" if same else f"${lower_tex(tj)}$ (lower)"
        sub = "" if st else f",{t}"
        title = f"{what} over " + rf"$\mathcal{{R}}_{{\mu{sub}}} \times \mathcal{{R}}_{{\nu{sub}}}$"
        panels.append(Panel(title, "box", arrays, marks, None if st else t + 1))
    where = "" if st else f", t = {t}"
    fig = Figure(
        "reachable",
        f"{game.name}{where}: lower value {lo.value:.4f}, upper value {up.value:.4f} at "
        + ("$(\\mu, \\nu)$" if st else f"$(\\mu_{t}, \\nu_{t})$"),
        panels,
    )
    fig.notes.append(f"reward:{r!r}")
    if st:
        fig.notes.append("stationary")
    return fig


def _product_data(game: CompiledGame, sol: Solution, t: int, mu: FloatArray,
                  nu: FloatArray) -> Figure:  # fmt: skip
    """:func:`reachable_data` of a game with a team of sub-populations: a panel per
    sub-population (module docstring)."""
    from ..coordinator.product import resolutions
    from ..coordinator.simplex import simplex_grid

    for team in (game.blue, game.red):
        for q in team.populations:
            if q.n_states not in (2, 3):
                who = f"{team.name}.{q.name}" if team.written_populations else team.name
                raise UserError(
                    f"reachable: {who} has {q.n_states} state{'' if q.n_states == 1 else 's'}; "
                    "reachable sets are drawn for sub-populations (and teams) of 2 or 3 states "
                    "(a segment or a polygon); 'trajectory' draws any game"
                )
    st = sol.stationary
    lo = one_step(game, sol, t, mu, nu, "lower")
    up = one_step(game, sol, t, mu, nu, "upper")
    r = float(game.reward(t, mu[None], nu[None])[0])
    panels: list[Panel] = []
    now, nxt = (None, None) if st else (t, t + 1)
    for side, team in (("blue", game.blue), ("red", game.red)):
        own = mu if side == "blue" else nu
        Rs = resolutions(team, sol.team_resolution(side))
        for k, (q, R) in enumerate(zip(team.populations, Rs, strict=True)):
            if team.is_product:
                P = game.block_kernel(team, k, t, mu[None], nu[None], check=True)
            else:
                P = game.kernel(team, t, mu[None], nu[None], check=True)
            sets = reachable_sets(P, own[q.states][None], team.population_available(k), R)
            grid = simplex_grid(q.n_states, R)
            verts = np.array(sets.vertices[0, : int(sets.n_vertices[0])])
            on_grid = grid[candidate_mask(sets, 0, grid.shape[0])]
            b = q.states
            if side == "blue":
                marks = [
                    Mark("current", own[b].tolist(), None, None, now),
                    Mark("max-min target", lo.blue_target[b].tolist(), None, lo.value, nxt),
                    Mark("Blue's reply (min-max)", up.blue_target[b].tolist(), None, up.value,
                         nxt),
                ]  # fmt: skip
            else:
                marks = [
                    Mark("current", None, own[b].tolist(), None, now),
                    Mark("Red's reply (max-min)", None, lo.red_target[b].tolist(), lo.value, nxt),
                    Mark("min-max target", None, up.red_target[b].tolist(), up.value, nxt),
                ]
            sub = "" if st else f",{t}"
            sym = r"\mu" if side == "blue" else r"\nu"
            name = q.name if team.written_populations else None
            who = f"{side.capitalize()}'s {name}" if name else side.capitalize() + "'s"
            sup = rf"^{{\mathrm{{{name}}}}}" if name else ""
            title = (rf"{who} reachable set $\mathcal{{R}}_{{{sym}{sub}}}{sup}$ from "
                     f"{fmt_mf(own[b])}")  # fmt: skip
            kind = f"set_{side}" + (f".{name}" if name else "")
            arrays = {"vertices": verts, "grid_candidates": on_grid, "current": own[b]}
            panels.append(Panel(title, kind, arrays, marks, None if st else t))
    where = "" if st else f", t = {t}"
    fig = Figure(
        "reachable",
        f"{game.name}{where}: lower value {lo.value:.4f}, upper value {up.value:.4f} at "
        + ("$(\\mu, \\nu)$" if st else f"$(\\mu_{t}, \\nu_{t})$")
        + " (each sub-population's set; the team's set is their product)",
        panels,
    )
    fig.notes.append(f"reward:{r!r}")
    fig.notes.append("the box of J over the product of the sets is drawn for two two-state "
                     "teams only")  # fmt: skip
    if st:
        fig.notes.append("stationary")
    return fig


@dataclass(frozen=True)
class _Block:
    """The states a panel's set lives on (a team's, or a sub-population's)."""

    states: tuple[str, ...]
    n_states: int


def _block_of(game: CompiledGame, kind: str) -> tuple[_Block, bool]:
    """The states of panel ``kind`` (``set_blue``, ``set_red.NAME``) and whether it is Blue's."""
    side, _, name = kind.removeprefix("set_").partition(".")
    team = game.blue if side == "blue" else game.red
    q = next((p for p in team.populations if p.name == name), team.populations[0])
    states = team.states[q.states]
    return _Block(tuple(states), len(states)), side == "blue"


# ----------------------------------------------------------------------------- drawing
#: marker, colour, size, z-order: green stars over orange diamonds, so coinciding targets show both
_MARK_STYLE = {
    "current": ("X", "black", 9, 5),
    "max-min target": ("*", GREEN, 14, 7),
    "Red's reply (max-min)": ("*", GREEN, 14, 7),
    "Blue's reply (min-max)": ("D", ORANGE, 11, 6),
    "min-max target": ("D", ORANGE, 11, 6),
}


def render_reachable(fig_data: Figure, game: CompiledGame) -> Any:
    """The ``matplotlib.figure.Figure`` of ``fig_data`` (from :func:`reachable_data`)."""
    with recorded_warnings(fig_data.notes):
        return _render(fig_data, game)


def _render(fig_data: Figure, game: CompiledGame) -> Any:
    if game.blue.written_populations or game.red.written_populations:
        return _render_product(fig_data, game)
    box = [p for p in fig_data.panels if p.kind == "box"]
    if box:
        fig = new_figure(figsize=(12.0, 5.6), layout="constrained")
        outer = fig.add_gridspec(1, 2, width_ratios=(1.0, 1.25))
        left = outer[0].subgridspec(2, 1)
        set_axes = [fig.add_subplot(left[0]), fig.add_subplot(left[1])]
        right = outer[1].subgridspec(2, 3, width_ratios=(4, 1.2, 0.2), height_ratios=(1.2, 4))
        ax_box = fig.add_subplot(right[1, 0])
        ax_top = fig.add_subplot(right[0, 0], sharex=ax_box)
        ax_right = fig.add_subplot(right[1, 1], sharey=ax_box)
        ax_cb = fig.add_subplot(right[1, 2])
    else:
        fig = new_figure(figsize=(10.5, 5.6), layout="constrained")
        fig.get_layout_engine().set(rect=(0.0, 0.0, 1.0, 0.95))  # the title's own row
        set_axes = list(fig.subplots(1, 2))
    for ax, p in zip(set_axes, fig_data.panels[:2], strict=True):
        team = game.blue if p.kind == "set_blue" else game.red
        if team.n_states == 2:
            _draw_segment(ax, p, team, p.kind == "set_blue", fig_data.notes)
        else:
            _draw_polygon(ax, p, team, p.kind == "set_blue")
    if box:
        _draw_box(fig, box[0], ax_box, ax_top, ax_right, ax_cb, game)
    fig.suptitle(fig_data.title, fontsize=11)
    return fig


def _render_product(fig_data: Figure, game: CompiledGame) -> Any:
    """A row per team, a panel per sub-population."""
    rows = [[p for p in fig_data.panels if p.kind.startswith(f"set_{side}")]
            for side in ("blue", "red")]  # fmt: skip
    ncols = max(len(r) for r in rows)
    fig = new_figure(figsize=(5.6 * ncols, 8.0), layout="constrained")
    axes = fig.subplots(2, ncols, squeeze=False)
    for i, row in enumerate(rows):
        for j in range(ncols):
            ax = axes[i][j]
            if j >= len(row):
                fig.delaxes(ax)
                continue
            p = row[j]
            block, blue = _block_of(game, p.kind)
            if block.n_states == 2:
                _draw_segment(ax, p, block, blue, fig_data.notes)
            else:
                _draw_polygon(ax, p, block, blue)
    fig.suptitle(fig_data.title, fontsize=11)
    return fig


def _own(m: Mark, blue: bool) -> list[float]:
    p = m.mu if blue else m.nu
    assert p is not None
    return p


def _draw_segment(ax: Any, p: Panel, team: Team | _Block, blue: bool,
                  fig_notes: list[str]) -> None:  # fmt: skip
    colour = BLUE if blue else RED
    v = p.arrays["vertices"][:, 0]
    g = p.arrays["grid_candidates"][:, 0]
    ax.plot([0, 1], [0, 0], color=GREY, lw=1.0)
    ax.plot([v.min(), v.max()], [0, 0], color=colour, lw=6, alpha=0.35, solid_capstyle="butt",
            label="reachable set")  # fmt: skip
    ax.plot(g, np.zeros_like(g), "|", color=colour, ms=10, mew=0.6,
            label=f"grid candidates ({g.size})")  # fmt: skip
    ax.plot(v, np.zeros_like(v), "s", mfc="white", mec="black", ms=7, label="vertices")
    labelled: list[float] = []
    for k, m in enumerate(p.marks):
        marker, c, ms, z = _MARK_STYLE[m.label]
        x = _own(m, blue)[0]
        ax.plot([x], [0], marker, color=c, mec="black", ms=ms, zorder=z, label=m.label,
                clip_on=False)  # fmt: skip
        if any(abs(x - v) < 5e-5 for v in labelled):
            continue  # coinciding marks (a reply equal to the target): one label, not two
        labelled.append(x)
        dy = (0.55, -0.55, 0.9)[k % 3]
        text = f"{x:.4f}"
        # centred over its point, but kept inside the axes at the segment's ends
        ha = "right" if x > 0.93 else "left" if x < 0.07 else "center"
        ax.annotate(text, (x, 0), xytext=(x, dy), fontsize=8, ha=ha,
                    va="bottom" if dy > 0 else "top",
                    arrowprops={"arrowstyle": "-", "color": c, "lw": 0.8})  # fmt: skip
    sym = r"\mu" if blue else r"\nu"
    if "stationary" in fig_notes:  # one kernel for every t: the next mean field and this one
        ax.set_xlabel(rf"${sym}'({state_tex(team.states[0])})$ (from ${sym}$)")
    else:
        t = "t" if p.t is None else p.t
        t1 = "t+1" if p.t is None else p.t + 1
        ax.set_xlabel(rf"${sym}_{{{t1}}}({state_tex(team.states[0])})$ (from ${sym}_{{{t}}}$)")
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-1.4, 1.6)
    ax.set_yticks([])
    for s in ("left", "right", "top"):
        ax.spines[s].set_visible(False)
    ax.set_title(p.title, fontsize=10)
    ax.legend(fontsize=7, loc="upper left", ncol=3, frameon=False)


def _draw_polygon(ax: Any, p: Panel, team: Team | _Block, blue: bool) -> None:
    colour = BLUE if blue else RED
    draw_triangle(ax, team.states)
    v = simplex_xy(p.arrays["vertices"])
    g = simplex_xy(p.arrays["grid_candidates"])
    ax.fill(v[:, 0], v[:, 1], color=colour, alpha=0.25, label="reachable set")
    ax.plot(*np.vstack([v, v[:1]]).T, color=colour, lw=1.0)
    ax.plot(g[:, 0], g[:, 1], ".", color=colour, ms=3, label=f"grid candidates ({len(g)})")
    ax.plot(v[:, 0], v[:, 1], "s", mfc="white", mec="black", ms=6, label="vertices")
    for m in p.marks:
        marker, c, ms, z = _MARK_STYLE[m.label]
        xy = simplex_xy(np.asarray(_own(m, blue)))
        label = f"{m.label} {fmt_mf(_own(m, blue))}"
        ax.plot([xy[0]], [xy[1]], marker, color=c, mec="black", ms=ms, zorder=z, label=label)
    ax.set_title(p.title, fontsize=10)
    ax.set_ylim(-0.42, 0.95)  # room for the legend below the triangle
    ax.legend(fontsize=7, loc="lower center", ncol=2, frameon=False)


def _edges(c: FloatArray, step: float) -> FloatArray:
    """The ``(n + 1,)`` cell edges around sorted centres ``c: (n,)``: midway between
    neighbours, half a neighbour gap (or half ``step`` for a lone centre, or centres that are
    all one point: a vertex on the grid is listed twice) beyond the ends."""
    if len(c) == 1 or np.ptp(c) < 1e-12:  # the caller draws one cell
        return np.array([c[0] - step / 2, c[0] + step / 2])
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def _draw_box(fig: Any, p: Panel, ax: Any, ax_top: Any, ax_right: Any, ax_cb: Any,
              game: CompiledGame) -> None:  # fmt: skip
    x, y, z = p.arrays["x"], p.arrays["y"], p.arrays["z"]
    # the cells' edges: midway between candidates, half a grid step beyond the outer ones (a
    # single candidate, which matplotlib's "nearest" shading draws as nothing, a cell of one
    # grid step of the team's resolution)
    step = p.arrays.get("step", np.array([0.1, 0.1]))
    zc = z
    if np.ptp(x) < 1e-12:  # every candidate one point (a vertex on the grid, listed twice)
        zc = zc[:1]
    if np.ptp(y) < 1e-12:
        zc = zc[:, :1]
    im = ax.pcolormesh(_edges(x, float(step[0])), _edges(y, float(step[1])), zc.T,
                       shading="flat", cmap=CMAP)  # fmt: skip
    if np.ptp(z) > 1e-12 and min(np.ptp(x), np.ptp(y)) > 1e-12:  # contours need an area
        ax.contour(x, y, z.T, levels=8, colors="white", linewidths=0.6, alpha=0.8,
                   negative_linestyles="solid")  # fmt: skip
    fig.colorbar(im, cax=ax_cb, label=p.title.split(" over ")[0])
    mm, mx = p.marks
    # max-min small on top of a larger min-max: where the two pairs coincide both show
    for m, colour, ms, zo in ((mm, GREEN, 7, 6), (mx, ORANGE, 12, 5)):
        assert m.mu is not None and m.nu is not None
        ax.plot(
            [m.mu[0]],
            [m.nu[0]],
            "o",
            ms=ms,
            mfc=colour,
            mec="black",
            zorder=zo,
            clip_on=False,
            label=f"{m.label} ({m.mu[0]:.4f}, {m.nu[0]:.4f}): {m.value:.4f}",
        )
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, -0.13), ncol=1, frameon=False)
    xs, ys = state_tex(game.blue.states[0]), state_tex(game.red.states[0])
    if p.t is None:  # a stationary solution: the next pair
        ax.set_xlabel(rf"$\mu'({xs})$")
        ax.set_ylabel(rf"$\nu'({ys})$")
    else:
        ax.set_xlabel(rf"$\mu_{{{p.t}}}({xs})$")
        ax.set_ylabel(rf"$\nu_{{{p.t}}}({ys})$")
    ax_top.plot(x, p.arrays["maxmin_marginal"], color=GREEN, lw=1.5)
    ax_top.plot([mm.mu[0]], [mm.value], "o", mfc=GREEN, mec="black", ms=7)  # type: ignore[index]
    ax_top.set_ylabel(r"$\min_{\nu'} J$", fontsize=9)
    ax_top.tick_params(labelbottom=False, labelsize=7)
    ax_top.grid(alpha=0.3)
    ax_right.plot(p.arrays["minmax_marginal"], y, color=ORANGE, lw=1.5)
    ax_right.plot([mx.value], [mx.nu[0]], "o", mfc=ORANGE, mec="black", ms=7)  # type: ignore[index]
    ax_right.set_xlabel(r"$\max_{\mu'} J$", fontsize=9)
    ax_right.tick_params(labelleft=False, labelsize=7)
    ax_right.grid(alpha=0.3)
