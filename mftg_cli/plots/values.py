"""The value tables (``mftg plot RESULT.h5 values``); paper: Example 1's figure of the game value
(subplots (a)-(c)) and Example 2's value figure.

Shapes in the paper's symbols: ``lower, upper: (T+1, G_mu, G_nu)`` from the results file.

- **Two-state teams** (heat maps): a panel per table and ``t``, over ``(mu_t(x^1), nu_t(y^1))``:
  the lower table, the upper table and ``upper - lower`` when they differ by more than
  :data:`DIFF_TOL` somewhere, else one panel ``J_t`` (lower = upper). One colour scale for every
  value panel. The initial pair is marked on the ``t = 0`` panels with the lower and upper values
  of the one-step max-min/min-max at the exact pair (``one_step``, as ``mftg solve`` prints).
  ``slice_`` adds a panel with the value along ``mu_t(x^1) = c`` (or ``nu_t(y^1) = c``), the
  tables interpolated linearly between grid rows (exact for the solver's interpolation).
- **One team drawn at a fixed point of the other** (``fix``, and always when a team has three
  states): the drawn team's value over its simplex (a line for two states, a triangular heat map
  for three) at the other team's grid point nearest to the given mean field (nearest in Euclidean
  distance, ties to the lower grid index); marks at the drawn team's initial mean field.
- Four or more states on the drawn team: :class:`UserError` saying what can be drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..arrays import FloatArray
from ..coordinator.simplex import kuhn_weights
from ..coordinator.solution import Solution
from ..coordinator.solver import one_step
from ..errors import UserError
from ..game.compiled import CompiledGame, Team
from .common import (
    CMAP,
    DIFF_CMAP,
    GREEN,
    GREY,
    ORANGE,
    STATE_COLOURS,
    Figure,
    LabelItem,
    Mark,
    Panel,
    draw_triangle,
    fmt_mf,
    lower_tex,
    new_figure,
    place_labels,
    recorded_warnings,
    simplex_xy,
    state_tex,
    time_label,
    upper_tex,
    value_tex,
    wrap_to_width,
)

#: lower and upper tables differing by at most this everywhere are drawn as one table
DIFF_TOL = 1e-9
#: without --t at most this many panels are drawn (times picked evenly from 0 to T): a long
#: horizon would otherwise make one panel per t (horizon 470: a 1584 x 67896 image in 151 s)
DEFAULT_MAX_PANELS = 12
#: --t may ask for at most this many panels
MAX_PANELS = 36


@dataclass
class Slice:
    """The line ``team``'s mean field of state ``state`` = ``level`` (``--slice x1=0.7071``)."""

    team: str  # "blue" or "red"
    state: int
    level: float


def parse_slice(text: str, game: CompiledGame) -> Slice:
    """``"x1=0.7071"`` -> :class:`Slice` (exit 2 naming ``--slice`` for anything else)."""
    name, eq, val = (s.strip() for s in text.partition("="))
    if not eq:
        raise UserError(f"--slice: {text!r}: expected STATE=LEVEL (e.g. {game.blue.states[0]}=0.5)")
    for side, team in (("blue", game.blue), ("red", game.red)):  # noqa: B007 (used below)
        if name in team.states:
            break
    else:
        raise UserError(
            f"--slice: {name!r} is not a state of either team (Blue: "
            f"{', '.join(game.blue.states)}; Red: {', '.join(game.red.states)})"
        )
    try:
        level = float(val)
    except ValueError:
        raise UserError(f"--slice: {name}={val!r} is not a number") from None
    if not (math.isfinite(level) and 0.0 <= level <= 1.0):
        raise UserError(f"--slice: {name}={val} must be a probability in [0, 1]")
    if team.n_states != 2:
        raise UserError(
            f"--slice: {name} is a state of {team.name}, which has {team.n_states} states; "
            "slices are drawn on the heat maps of two-state teams"
        )
    return Slice(side, team.index_of_state(name), level)


def nearest_grid_point(grid: FloatArray, p: FloatArray) -> int:
    """Index of the grid point nearest to ``p`` (Euclidean; ties to the lower index)."""
    return int(np.argmin(np.sum((grid - np.asarray(p)[None]) ** 2, axis=1)))


def _initial_pair(game: CompiledGame) -> tuple[FloatArray, FloatArray] | None:
    if game.blue.initial is None or game.red.initial is None:
        return None
    return np.asarray(game.blue.initial, float), np.asarray(game.red.initial, float)


def _pair_values(
    game: CompiledGame, sol: Solution, t: int, mu: FloatArray, nu: FloatArray
) -> tuple[float, float]:
    """Lower and upper values at the exact pair: ``one_step`` for ``t < T``, ``r_T`` at ``T``
    (a stationary solution: ``one_step``, every ``t`` the same)."""
    if game.horizon is not None and t == game.horizon:
        r = float(game.reward(t, mu[None], nu[None])[0])
        return r, r
    lo = one_step(game, sol, t, mu, nu, "lower").value
    up = one_step(game, sol, t, mu, nu, "upper").value
    return lo, up


def _tables_differ(sol: Solution, t: int) -> bool:
    return bool(
        np.max(np.abs(sol.value_table("upper", t) - sol.value_table("lower", t))) > DIFF_TOL
    )


def _line_at(table: FloatArray, level: float, R: int, axis: int) -> FloatArray:
    """``table: (G_mu, G_nu)`` interpolated at own-state-1 mean field ``level`` along ``axis``
    (0: Blue's mean field fixed, returns ``(G_nu,)``; 1: Red's fixed, returns ``(G_mu,)``)."""
    idx, w = kuhn_weights(np.array([level, 1.0 - level]), R)
    rows = np.take(table, idx, axis=axis)  # two rows (or columns)
    return np.tensordot(w, rows, axes=([0], [axis]))


def values_data(
    game: CompiledGame,
    sol: Solution,
    ts: list[int] | None = None,
    slice_: Slice | None = None,
    fix: tuple[str, FloatArray] | None = None,
) -> Figure:
    """What :func:`render_values` draws, without drawing it (see the module docstring).

    ``ts``: the times (default: every ``t`` when that makes at most :data:`DEFAULT_MAX_PANELS`
    panels, else times spread evenly from 0 to ``T``, which a note names); at most
    :data:`MAX_PANELS` panels in all. ``fix``: ``("red", nu)`` draws Blue's value at Red's grid
    point nearest ``nu`` (``("blue", mu)`` the mirror)."""
    two = game.blue.n_states == 2 and game.red.n_states == 2
    heat = two and fix is None
    if not heat and slice_ is not None:
        raise UserError("--slice: slices are drawn on the heat maps of two two-state teams "
                        "(without --mu or --nu)")  # fmt: skip
    chosen, note = _times(game, sol, ts, heat, slice_ is not None, fix)
    fig = _heatmap_data(game, sol, chosen, slice_) if heat else _fixed_data(game, sol, chosen, fix)
    if note is not None:
        fig.notes.append(note)
    return fig


def _times(
    game: CompiledGame,
    sol: Solution,
    ts: list[int] | None,
    heat: bool,
    slice_: bool,
    fix: tuple[str, FloatArray] | None,
) -> tuple[list[int], str | None]:
    """The times to draw and, when not every ``t``, a note saying which were drawn (a stationary
    solution has one table: ``[0]``, and ``--t`` is refused)."""
    if game.horizon is None:
        if ts is not None:
            raise UserError("--t: a stationary solution (horizon: infinite) has one value table, "
                            "no t axis; leave out --t")  # fmt: skip
        return [0], None
    T = game.horizon
    seen: dict[int, int] = {}
    drawn = game.blue if _drawn_is_blue(game, fix) else game.red

    def panels(t: int) -> int:  # a table where lower and upper differ takes two or three
        if t not in seen:
            differ = _tables_differ(sol, t)
            seen[t] = 1 if not differ else 3 if heat else 1 if drawn.n_states == 2 else 2
        return seen[t]

    extra = 1 if slice_ else 0
    if ts is not None:
        bad = [t for t in ts if not 0 <= t <= T]
        if bad:
            raise UserError(f"--t: {bad[0]} is out of range: values is drawn at t in 0..{T}")
        need = sum(panels(t) for t in ts) + extra
        if need > MAX_PANELS:
            raise UserError(
                f"--t: {len(ts)} times make {need} panels, more than {MAX_PANELS}; choose fewer "
                f"(e.g. --t 0,{T // 2},{T})"
            )
        return list(ts), None
    every = list(range(T + 1))
    if sum(panels(t) for t in every) + extra <= DEFAULT_MAX_PANELS:
        return every, None
    # evenly spread times, 0 and T included, as many as fit the default number of panels
    best = [0]
    for k in range(2, T + 2):
        cand = sorted({round(i * T / (k - 1)) for i in range(k)})
        if sum(panels(t) for t in cand) + extra > DEFAULT_MAX_PANELS:
            break
        best = cand
    note = (
        f"t drawn: {', '.join(map(str, best))} of 0..{T} (at most {DEFAULT_MAX_PANELS} panels "
        "without --t; --t chooses the times)"
    )
    return best, note


def _drawn_is_blue(game: CompiledGame, fix: tuple[str, FloatArray] | None) -> bool:
    """Whether Blue's simplex is the one drawn over (the other team fixed)."""
    if fix is not None:
        return fix[0] == "red"
    return game.blue.n_states in (2, 3) and game.red.n_states in (1, 2, 3)


def _heatmap_data(game: CompiledGame, sol: Solution, ts: list[int], slice_: Slice | None) -> Figure:
    x = sol.grid_blue[:, 0]
    y = sol.grid_red[:, 0]
    pair = _initial_pair(game)
    xs, ys = state_tex(game.blue.states[0]), state_tex(game.red.states[0])
    sub = "" if sol.stationary else "_t"
    panels: list[Panel] = []
    for t in ts:
        tl = time_label(sol, t)
        lo_tab, up_tab = sol.value_table("lower", t), sol.value_table("upper", t)
        marks: list[Mark] = []
        diff_marks: list[Mark] = []
        if t == 0 and pair is not None:
            lo, up = _pair_values(game, sol, 0, *pair)
            mu, nu = pair[0].tolist(), pair[1].tolist()
            mt = None if sol.stationary else 0
            marks = [Mark("lower", mu, nu, lo, mt), Mark("upper", mu, nu, up, mt)]
            diff_marks = [Mark("upper − lower", mu, nu, up - lo, mt)]
        if _tables_differ(sol, t):
            d = up_tab - lo_tab
            specs = [
                ("lower", f"lower coordinator value ${lower_tex(tl)}$", lo_tab, marks[:1]),
                ("upper", f"upper coordinator value ${upper_tex(tl)}$", up_tab, marks[1:]),
                ("difference", f"${upper_tex(tl)} - {lower_tex(tl)}$ (no saddle point)", d,
                 diff_marks),
            ]  # fmt: skip
        else:
            specs = [("value", f"coordinator value ${value_tex(tl)}$ (lower = upper)",
                      lo_tab, marks)]  # fmt: skip
        for kind, title, z, mk in specs:
            panels.append(Panel(title, kind, {"x": x, "y": y, "z": z}, list(mk),
                                None if sol.stationary else t))  # fmt: skip
    if slice_ is not None:
        R_own = sol.resolution_blue if slice_.team == "blue" else sol.resolution_red
        level = slice_.level if slice_.state == 0 else 1.0 - slice_.level
        axis = 0 if slice_.team == "blue" else 1
        coord = y if slice_.team == "blue" else x
        arrays: dict[str, FloatArray] = {"coord": coord}
        for t in ts:
            arrays[f"lower_t{t}"] = _line_at(sol.value_table("lower", t), level, R_own, axis)
            if _tables_differ(sol, t):
                arrays[f"upper_t{t}"] = _line_at(sol.value_table("upper", t), level, R_own, axis)
        team = game.blue if slice_.team == "blue" else game.red
        sym = (r"\mu" if slice_.team == "blue" else r"\nu") + sub
        title = rf"value along ${sym}({state_tex(team.states[slice_.state])}) = {slice_.level:.4g}$"
        panels.append(Panel(title, "slice", arrays, [], None))
    title = f"{game.name}: coordinator values over $(\\mu{sub}({xs}), \\nu{sub}({ys}))$"
    if sol.stationary:  # shorter: one panel's figure is narrow (the axes name the pair)
        title = f"{game.name}: stationary values, $\\gamma = {sol.discount:g}$"
    fig = Figure("values", title, panels)
    fig.notes.append("layout:heatmap")
    if sol.stationary:
        fig.notes.append("stationary")
    if slice_ is not None:
        fig.notes.append(f"slice:{slice_.team}:{slice_.state}:{slice_.level!r}")
    return fig


def _fixed_data(
    game: CompiledGame, sol: Solution, ts: list[int], fix: tuple[str, FloatArray] | None
) -> Figure:
    if fix is None:  # draw a team of 2 or 3 states, the other fixed at its initial
        if game.blue.n_states in (2, 3) and game.red.n_states in (1, 2, 3):
            fixed = "red"
        elif game.red.n_states in (2, 3):
            fixed = "blue"
        else:
            raise _too_many(game)
        team_f = game.red if fixed == "red" else game.blue
        if team_f.initial is None:
            opt = "--nu" if fixed == "red" else "--mu"
            raise UserError(f"{opt}: the game has no {team_f.name}.initial; give {opt} STATE=P,...")
        point = np.asarray(team_f.initial, float)
    else:
        fixed, point = fix
    drawn = game.blue if fixed == "red" else game.red
    other = game.red if fixed == "red" else game.blue
    if drawn.n_states not in (2, 3):
        raise _too_many(game, drawn)
    grid_d = sol.grid_blue if fixed == "red" else sol.grid_red
    grid_f = sol.grid_red if fixed == "red" else sol.grid_blue
    j = nearest_grid_point(grid_f, point)
    snapped = grid_f[j]
    pair = _initial_pair(game)
    d_sym, f_sym = (r"\mu", r"\nu") if fixed == "red" else (r"\nu", r"\mu")
    panels: list[Panel] = []
    for t in ts:
        lo_full, up_full = sol.value_table("lower", t), sol.value_table("upper", t)
        lo_t = lo_full[:, j] if fixed == "red" else lo_full[j, :]
        up_t = up_full[:, j] if fixed == "red" else up_full[j, :]
        tl = time_label(sol, t)
        pt = None if sol.stationary else t
        marks: list[Mark] = []
        start = None if pair is None else (pair[0] if fixed == "red" else pair[1])
        if t == 0 and start is not None:
            mu, nu = (start, snapped) if fixed == "red" else (snapped, start)
            lo, up = _pair_values(game, sol, 0, mu, nu)
            mt = None if sol.stationary else 0
            marks = [Mark("lower", mu.tolist(), nu.tolist(), lo, mt),
                     Mark("upper", mu.tolist(), nu.tolist(), up, mt)]  # fmt: skip
        differ = bool(np.max(np.abs(up_t - lo_t)) > DIFF_TOL)
        if drawn.n_states == 2:
            arrays = {"x": grid_d[:, 0], "lower": lo_t}
            if differ:
                arrays["upper"] = up_t
            title = (f"lower ${lower_tex(tl)}$ and upper ${upper_tex(tl)}$" if differ
                     else f"coordinator value ${value_tex(tl)}$")  # fmt: skip
            panels.append(Panel(title, "line", arrays, marks, pt))
        elif differ:
            panels.append(Panel(f"lower value ${lower_tex(tl)}$", "lower",
                                {"points": grid_d, "z": lo_t}, marks[:1], pt))  # fmt: skip
            panels.append(Panel(f"upper value ${upper_tex(tl)}$", "upper",
                                {"points": grid_d, "z": up_t}, marks[1:], pt))  # fmt: skip
        else:
            panels.append(Panel(f"${value_tex(tl)}$ (lower = upper)", "value",
                                {"points": grid_d, "z": lo_t}, marks, pt))  # fmt: skip
    near = f", nearest grid point to {fmt_mf(point)}"
    given = "" if np.allclose(snapped, point, atol=1e-12) else near
    sub = "" if sol.stationary else "_t"
    title = (
        f"{game.name}: value over ${d_sym}{sub}$ ({drawn.name.capitalize()}) at "
        f"${f_sym}{sub} = {fmt_mf(snapped)}$ ({other.name.capitalize()}{given})"
    )
    fig = Figure("values", title, panels)
    if sol.stationary:
        fig.notes.append("stationary")
    fig.notes += [f"layout:{'line' if drawn.n_states == 2 else 'triangle'}", f"drawn:{drawn.name}",
                  f"fixed:{fmt_mf(snapped)}"]  # fmt: skip
    return fig


def _too_many(game: CompiledGame, team: Team | None = None) -> UserError:
    b, r = game.blue.n_states, game.red.n_states
    what = (f"{team.name} has {team.n_states} states" if team is not None
            else f"Blue has {b} and Red {r} states")  # fmt: skip
    can = []
    if b in (2, 3):
        can.append("Blue's value with --nu fixing Red")
    if r in (2, 3):
        can.append("Red's value with --mu fixing Blue")
    hint = ("; can be drawn: " + ", ".join(can)) if can else ""
    return UserError(
        f"values: {what}; value heat maps need a team of 2 or 3 states{hint}; "
        "'trajectory' draws any game"
    )


# ----------------------------------------------------------------------------- drawing
def mark_labels(p: Panel) -> list[tuple[Mark, str, str]]:
    """Each mark of a heat-map panel with its annotation and colour: a panel where lower =
    upper carries both values in one box (at the lower mark), others one box a mark."""
    out: list[tuple[Mark, str, str]] = []
    for m in p.marks:
        assert m.value is not None
        colour = {"lower": GREEN, "upper": ORANGE}.get(m.label, "white")
        if p.kind == "value" and len(p.marks) == 2:
            if m.label == "upper":
                continue
            lo, up = f"{m.value:.4f}", f"{p.marks[1].value:.4f}"
            text = f"lower = upper {lo}" if lo == up else f"lower {lo}\nupper {up}"
        else:
            text = f"{m.label} {m.value:.4f}"
        out.append((m, text, colour))
    return out


def _mark_text(ax: Any, x: float, y: float, text: str, colour: str) -> LabelItem:
    """A marker at ``(x, y)`` (axes in [0, 1]) and its label, to be placed (boxed) by
    :func:`~mftg_cli.plots.common.place_labels` once the figure is drawn: toward the middle
    first (a point in the upper half: spots below it first)."""
    ax.plot([x], [y], "o", ms=8, mfc=colour, mec="black", mew=1.0, zorder=5, clip_on=False)
    return (x, y, text, colour, y > 0.5)


def _layout(fig_data: Figure) -> str:
    return next(n for n in fig_data.notes if n.startswith("layout:")).split(":", 1)[1]


def check_surface(fig_data: Figure) -> None:
    """Refuse ``--surface`` for a figure that cannot be drawn as surfaces."""
    if _layout(fig_data) != "heatmap":
        raise UserError("--surface: 3-D surfaces are drawn for two two-state teams (heat maps)")
    if any(p.kind == "slice" for p in fig_data.panels):
        raise UserError("--surface: not with --slice (the slice is drawn on the heat maps)")


def render_values(fig_data: Figure, game: CompiledGame, surface: bool = False) -> Any:
    """The ``matplotlib.figure.Figure`` of ``fig_data`` (from :func:`values_data`); warnings
    while drawing go to ``fig_data.notes``."""
    layout = _layout(fig_data)
    if surface:
        check_surface(fig_data)
    with recorded_warnings(fig_data.notes):
        return _render(fig_data, game, surface, layout)


def _render(fig_data: Figure, game: CompiledGame, surface: bool, layout: str) -> Any:
    panels = fig_data.panels
    n = len(panels)
    ncols = 2 if n == 4 else min(3, n)
    nrows = math.ceil(n / ncols)
    sub: dict[str, Any] = {"projection": "3d"} if surface else {}
    # a fixed layout: matplotlib's constrained layout would double the drawing time. Surfaces
    # have no colour bar (their z axis is the scale), so nothing sits beside their z ticks.
    w, h = (4.6 if surface else 4.4) * ncols, (4.0 if surface else 3.6) * nrows + 0.6
    fig = new_figure(figsize=(w, h))
    # the title wrapped to the figure's width (one narrow panel clipped it at both edges), and
    # the room above the panels grown by a line height (0.22 in at 11 pt) for each extra line
    title = wrap_to_width(fig, fig_data.title, 11, w - 0.5)
    extra = 0.22 * title.count("\n")
    h += extra
    fig.set_size_inches(w, h)
    axes = fig.subplots(nrows, ncols, squeeze=False, subplot_kw=sub)
    if surface:
        fig.subplots_adjust(left=0.2 / w, right=1 - 0.5 / w, bottom=0.2 / h,
                            top=1 - (0.75 + extra) / h, wspace=0.25, hspace=0.25)  # fmt: skip
    else:
        fig.subplots_adjust(left=0.8 / w, right=1 - 1.0 / w, bottom=0.55 / h,
                            top=1 - (0.75 + extra) / h, wspace=0.6, hspace=0.5)  # fmt: skip
    flat = list(axes.ravel())
    for ax in flat[n:]:
        fig.delaxes(ax)
    # one colour scale per t, shared by its lower and upper panels (so they compare at a glance)
    scale: dict[int | None, tuple[float, float]] = {}
    for p in panels:
        if p.kind in ("lower", "upper", "value"):
            z = p.arrays["z"]
            lo, hi = scale.get(p.t, (math.inf, -math.inf))
            scale[p.t] = (min(lo, float(z.min())), max(hi, float(z.max())))
    scale = {k: (a, b) if b - a > 1e-12 else (a - 0.5, b + 0.5) for k, (a, b) in scale.items()}
    bs, rs = game.blue.states[0], game.red.states[0]
    stationary = "stationary" in fig_data.notes
    boxed: list[tuple[Any, list[LabelItem]]] = []  # heat maps' labels
    plain: list[tuple[Any, list[LabelItem]]] = []  # lines' labels
    for ax, p in zip(flat, panels, strict=False):
        t = "" if stationary else "t" if p.t is None else str(p.t)
        if p.kind == "slice":
            _draw_slice(ax, p, fig_data, game)
            continue
        if layout == "line":
            plain.append((ax, _draw_line(ax, p, game, fig_data, t)))
            continue
        vmin, vmax = scale.get(p.t, (0.0, 1.0))
        if layout == "heatmap":
            items: list[LabelItem] = []
            im = _draw_heat(ax, p, vmin, vmax, surface, t, state_tex(bs), state_tex(rs), items)
            boxed.append((ax, items))
        else:
            im = _draw_tri(ax, p, vmin, vmax, game, fig_data)
        ax.set_title(p.title, fontsize=10)
        if surface:
            continue
        # every panel its own colour bar; lower and upper at the same t share the scale
        label = {
            "lower": lower_tex(t), "upper": upper_tex(t),
            "difference": f"{upper_tex(t)} - {lower_tex(t)}",
        }.get(p.kind, value_tex(t))  # fmt: skip
        fig.colorbar(im, ax=ax, fraction=0.05, pad=0.04, label=f"${label}$")
    fig.suptitle(title, fontsize=11)
    # last, clear of every line, marker and legend drawn (the slice's line on the heat maps)
    place_labels(boxed, fontsize=8, boxed=True)
    place_labels(plain, fontsize=8)
    return fig


def _draw_heat(ax: Any, p: Panel, vmin: float, vmax: float, surface: bool, t: str,
               xs: str, ys: str, labels: list[LabelItem]) -> Any:  # fmt: skip
    x, y, z = p.arrays["x"], p.arrays["y"], p.arrays["z"]
    diff = p.kind == "difference"
    cmap = DIFF_CMAP if diff else CMAP
    lo, hi = (float(z.min()), float(z.max())) if diff else (vmin, vmax)
    if surface:
        sx = max(1, len(x) // 80)
        sy = max(1, len(y) // 80)
        X, Y = np.meshgrid(x[::sx], y[::sy], indexing="ij")
        im = ax.plot_surface(X, Y, z[::sx, ::sy], cmap=cmap, vmin=lo, vmax=hi, linewidth=0,
                             antialiased=False, rcount=X.shape[0], ccount=X.shape[1])  # fmt: skip
        if not diff and hi - lo > 1e-12:
            ax.set_zlim(lo, hi)  # lower and upper at one t on one z scale, as their colours
        # the marked values as text in the panel's top left corner (a label beside the 3-D
        # point would sit over the tick labels at some view angles)
        lines = []
        for m in p.marks:
            assert m.mu is not None and m.nu is not None and m.value is not None
            colour = GREEN if m.label == "lower" else ORANGE if m.label == "upper" else "black"
            ax.scatter([m.mu[0]], [m.nu[0]], [m.value], color=colour, s=40, edgecolor="black",
                       depthshade=False, zorder=10)  # fmt: skip
            lines.append(f"{m.label} {m.value:.4f} at ({m.mu[0]:.2f}, {m.nu[0]:.2f})")
        if lines:
            ax.text2D(0.0, 1.0, "\n".join(lines), transform=ax.transAxes, fontsize=8, va="top",
                      bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": GREY,
                            "alpha": 0.9})  # fmt: skip
        ax.set_xlabel(rf"$\mu_{{{t}}}({xs})$", fontsize=9, labelpad=2)
        ax.set_ylabel(rf"$\nu_{{{t}}}({ys})$", fontsize=9, labelpad=2)
        zsym = {"lower": lower_tex(t), "upper": upper_tex(t)}.get(
            p.kind, f"{upper_tex(t)} - {lower_tex(t)}" if diff else value_tex(t))
        ax.set_zlabel(f"${zsym}$", fontsize=9, labelpad=6)
        ax.tick_params(labelsize=7, pad=0)
        ax.view_init(elev=25, azim=-60)
        return im
    hx = 0.5 / max(len(x) - 1, 1)
    hy = 0.5 / max(len(y) - 1, 1)
    im = ax.imshow(z.T, origin="lower", extent=(-hx, 1 + hx, -hy, 1 + hy), cmap=cmap,
                   vmin=lo, vmax=hi, aspect="auto", interpolation="nearest")  # fmt: skip
    if hi - lo > 1e-12:
        levels = np.linspace(lo, hi, 9)[1:-1]
        # contours of a thinned table (at most ~170 points a side): the same lines at this size
        sx, sy = max(1, len(x) // 170), max(1, len(y) // 170)
        zz = z[::sx, ::sy]
        if np.ptp(zz) > 0:  # a constant table (or a flat one drawn thinned) has no contours
            ax.contour(x[::sx], y[::sy], zz.T, levels=levels, colors="white",
                       linewidths=0.6, alpha=0.8, negative_linestyles="solid")  # fmt: skip
    for m, text, colour in mark_labels(p):
        assert m.mu is not None and m.nu is not None
        labels.append(_mark_text(ax, m.mu[0], m.nu[0], text, colour))
    ax.set_xlabel(rf"$\mu_{{{t}}}({xs})$")
    ax.set_ylabel(rf"$\nu_{{{t}}}({ys})$")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    return im


def _draw_slice(ax: Any, p: Panel, fig_data: Figure, game: CompiledGame) -> None:
    note = next(n for n in fig_data.notes if n.startswith("slice:")).split(":")
    team, state, level = note[1], int(note[2]), float(note[3])
    coord = p.arrays["coord"]
    stationary = game.horizon is None  # one table: no t in its labels
    for name, arr in ((k, v) for k, v in p.arrays.items() if k != "coord"):
        kind, tk = name.split("_t")
        t = "" if stationary else tk
        label = (
            f"${value_tex(t)}$"
            if f"upper_t{tk}" not in p.arrays
            else f"${lower_tex(t)}$"
            if kind == "lower"
            else f"${upper_tex(t)}$"
        )
        # a colour per t; the lower (or the one value) solid and thick beneath, the upper
        # dashed on top in the same colour, so that where the two agree both stay visible
        light = kind == "lower" and f"upper_t{tk}" in p.arrays  # a pale band under the dashes
        if kind == "lower":
            style = {"ls": "-", "lw": 3.5 if light else 2.0, "alpha": 0.45 if light else 1.0,
                     "zorder": 2}  # fmt: skip
        else:
            style = {"ls": "--", "lw": 1.4, "zorder": 3}
        ax.plot(coord, arr, label=label, color=STATE_COLOURS[int(tk) % len(STATE_COLOURS)],
                **style)  # fmt: skip
    other = game.red if team == "blue" else game.blue
    sym = (r"\nu" if team == "blue" else r"\mu") + ("" if stationary else "_t")
    ax.set_xlabel(rf"${sym}({state_tex(other.states[0])})$")
    ax.set_ylabel(f"${value_tex('' if stationary else 't')}$")
    ax.set_title(p.title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    # the line itself on every heat map of the same figure
    for a, q in zip(ax.figure.axes, fig_data.panels, strict=False):
        if q.kind in ("lower", "upper", "value", "difference") and not hasattr(a, "zaxis"):
            if team == "blue":
                a.axvline(level if state == 0 else 1 - level, color="black", lw=1.4, ls="--")
            else:
                a.axhline(level if state == 0 else 1 - level, color="black", lw=1.4, ls="--")


def _draw_line(ax: Any, p: Panel, game: CompiledGame, fig_data: Figure, t: str
               ) -> list[LabelItem]:  # fmt: skip
    drawn = game.blue if "drawn:" + game.blue.name in fig_data.notes else game.red
    sym = r"\mu" if drawn is game.blue else r"\nu"
    x = p.arrays["x"]
    if "upper" in p.arrays:
        # lower solid and thick beneath, upper dashed on top: where they agree both show
        ax.plot(x, p.arrays["lower"], "-", color=GREEN, lw=2.4, label=f"lower ${lower_tex(t)}$")
        ax.plot(x, p.arrays["upper"], "--", color=ORANGE, lw=1.4,
                label=f"upper ${upper_tex(t)}$")  # fmt: skip
    else:
        ax.plot(x, p.arrays["lower"], "-", color="black", lw=1.4)
    items: list[LabelItem] = []
    for m in p.marks:
        own = m.mu if drawn is game.blue else m.nu
        assert own is not None and m.value is not None
        colour = GREEN if m.label == "lower" else ORANGE
        ax.plot([own[0]], [m.value], "o", mfc=colour, mec="black", ms=7, zorder=5)
        items.append((own[0], m.value, f"{m.label} {m.value:.4f}", "black", m.label == "lower"))
    nums = [it[2].split()[-1] for it in items]
    if len(items) == 2 and nums[0] == nums[1]:  # one label for one number
        items = [(*items[0][:2], f"lower = upper {nums[0]}", "black", False)]
    ax.margins(y=0.25)  # room for the labels and the legend inside the axes
    if "upper" in p.arrays:
        ax.legend(fontsize=8, loc="best")
    ax.set_xlabel(rf"${sym}_{{{t}}}({state_tex(drawn.states[0])})$")
    ax.set_ylabel(f"${value_tex(t)}$")
    ax.set_title(p.title, fontsize=10)
    ax.grid(alpha=0.3)
    return items


def _draw_tri(ax: Any, p: Panel, vmin: float, vmax: float, game: CompiledGame,
              fig_data: Figure) -> Any:  # fmt: skip
    import matplotlib.tri as mtri

    drawn = game.blue if "drawn:" + game.blue.name in fig_data.notes else game.red
    pts = simplex_xy(p.arrays["points"])
    tri = mtri.Triangulation(pts[:, 0], pts[:, 1])
    im = ax.tripcolor(tri, p.arrays["z"], cmap=CMAP, vmin=vmin, vmax=vmax, shading="gouraud")
    if vmax - vmin > 1e-12 and np.ptp(p.arrays["z"]) > 1e-12:
        ax.tricontour(tri, p.arrays["z"], levels=np.linspace(vmin, vmax, 9)[1:-1],
                      colors="white", linewidths=0.6, alpha=0.8,
                      negative_linestyles="solid")  # fmt: skip
    draw_triangle(ax, drawn.states)
    marks = p.marks
    if marks:
        own = marks[0].mu if drawn is game.blue else marks[0].nu
        assert own is not None
        xy = simplex_xy(np.asarray(own))
        text = "\n".join(f"{m.label} {m.value:.4f}" for m in marks)
        colour = GREEN if marks[0].label == "lower" else ORANGE
        ax.plot([xy[0]], [xy[1]], "o", ms=8, mfc=colour, mec="black", zorder=5)
        # the values below the triangle, where nothing else is drawn: next to the point they
        # ran into the panel title or a corner's label (a start near the top corner)
        text = ", ".join(f"{m.label} {m.value:.4f}" for m in marks)
        ax.text(0.5, 0.0, f"at {fmt_mf(own)}:\n{text}", transform=ax.transAxes, fontsize=8,
                va="top", ha="center",
                bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": colour,
                      "alpha": 0.9})  # fmt: skip
    return im
