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
    FloatArray,
    Mark,
    Panel,
    draw_triangle,
    fmt_mf,
    pyplot,
    simplex_xy,
    state_tex,
)

#: lower and upper tables differing by at most this everywhere are drawn as one table
DIFF_TOL = 1e-9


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
    """Lower and upper values at the exact pair: ``one_step`` for ``t < T``, ``r_T`` at ``T``."""
    if t == game.horizon:
        r = float(game.reward(t, mu[None], nu[None])[0])
        return r, r
    lo = one_step(game, sol, t, mu, nu, "lower").value
    up = one_step(game, sol, t, mu, nu, "upper").value
    return lo, up


def _tables_differ(sol: Solution, t: int) -> bool:
    return bool(np.max(np.abs(sol.upper[t] - sol.lower[t])) > DIFF_TOL)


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
    """What :func:`draw_values` draws, without drawing it (see the module docstring).

    ``ts``: the times (default ``0..T``); ``fix``: ``("red", nu)`` draws Blue's value at Red's
    grid point nearest ``nu`` (``("blue", mu)`` the mirror)."""
    T = game.horizon
    ts = list(range(T + 1)) if ts is None else list(ts)
    two = game.blue.n_states == 2 and game.red.n_states == 2
    if two and fix is None:
        if game.blue.n_states == 2 and game.red.n_states == 2:
            return _heatmap_data(game, sol, ts, slice_)
    if slice_ is not None:
        raise UserError("--slice: slices are drawn on the heat maps of two two-state teams "
                        "(without --mu or --nu)")  # fmt: skip
    return _fixed_data(game, sol, ts, fix)


def _heatmap_data(game: CompiledGame, sol: Solution, ts: list[int], slice_: Slice | None) -> Figure:
    x = sol.grid_blue[:, 0]
    y = sol.grid_red[:, 0]
    pair = _initial_pair(game)
    xs, ys = state_tex(game.blue.states[0]), state_tex(game.red.states[0])
    panels: list[Panel] = []
    for t in ts:
        marks: list[Mark] = []
        diff_marks: list[Mark] = []
        if t == 0 and pair is not None:
            lo, up = _pair_values(game, sol, 0, *pair)
            mu, nu = pair[0].tolist(), pair[1].tolist()
            marks = [Mark("lower", mu, nu, lo, 0), Mark("upper", mu, nu, up, 0)]
            diff_marks = [Mark("upper − lower", mu, nu, up - lo, 0)]
        if _tables_differ(sol, t):
            d = sol.upper[t] - sol.lower[t]
            specs = [
                ("lower", rf"lower value $\underline{{J}}_{t}$", sol.lower[t], marks[:1]),
                ("upper", rf"upper value $\overline{{J}}_{t}$", sol.upper[t], marks[1:]),
                ("difference", rf"$\overline{{J}}_{t} - \underline{{J}}_{t}$ (no saddle point)",
                 d, diff_marks),
            ]  # fmt: skip
        else:
            specs = [("value", rf"$J_{t}$ (lower = upper)", sol.lower[t], marks)]
        for kind, title, z, mk in specs:
            panels.append(Panel(title, kind, {"x": x, "y": y, "z": z}, list(mk), t))
    if slice_ is not None:
        R_own = sol.resolution_blue if slice_.team == "blue" else sol.resolution_red
        level = slice_.level if slice_.state == 0 else 1.0 - slice_.level
        axis = 0 if slice_.team == "blue" else 1
        coord = y if slice_.team == "blue" else x
        arrays: dict[str, FloatArray] = {"coord": coord}
        for t in ts:
            arrays[f"lower_t{t}"] = _line_at(sol.lower[t], level, R_own, axis)
            if _tables_differ(sol, t):
                arrays[f"upper_t{t}"] = _line_at(sol.upper[t], level, R_own, axis)
        team = game.blue if slice_.team == "blue" else game.red
        sym = r"\mu_t" if slice_.team == "blue" else r"\nu_t"
        title = rf"value along ${sym}({state_tex(team.states[slice_.state])}) = {slice_.level:.4g}$"
        panels.append(Panel(title, "slice", arrays, [], None))
    title = f"{game.name}: coordinator values over $(\\mu_t({xs}), \\nu_t({ys}))$"
    fig = Figure("values", title, panels)
    fig.notes.append("layout:heatmap")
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
        lo_t = sol.lower[t][:, j] if fixed == "red" else sol.lower[t][j, :]
        up_t = sol.upper[t][:, j] if fixed == "red" else sol.upper[t][j, :]
        marks: list[Mark] = []
        start = None if pair is None else (pair[0] if fixed == "red" else pair[1])
        if t == 0 and start is not None:
            mu, nu = (start, snapped) if fixed == "red" else (snapped, start)
            lo, up = _pair_values(game, sol, 0, mu, nu)
            marks = [Mark("lower", mu.tolist(), nu.tolist(), lo, 0),
                     Mark("upper", mu.tolist(), nu.tolist(), up, 0)]  # fmt: skip
        differ = bool(np.max(np.abs(up_t - lo_t)) > DIFF_TOL)
        if drawn.n_states == 2:
            arrays = {"x": grid_d[:, 0], "lower": lo_t}
            if differ:
                arrays["upper"] = up_t
            title = rf"$\underline{{J}}_{t}, \overline{{J}}_{t}$" if differ else rf"$J_{t}$"
            panels.append(Panel(title, "line", arrays, marks, t))
        elif differ:
            panels.append(Panel(rf"lower value $\underline{{J}}_{t}$", "lower",
                                {"points": grid_d, "z": lo_t}, marks[:1], t))  # fmt: skip
            panels.append(Panel(rf"upper value $\overline{{J}}_{t}$", "upper",
                                {"points": grid_d, "z": up_t}, marks[1:], t))  # fmt: skip
        else:
            panels.append(Panel(rf"$J_{t}$ (lower = upper)", "value",
                                {"points": grid_d, "z": lo_t}, marks, t))  # fmt: skip
    near = f", nearest grid point to {fmt_mf(point)}"
    given = "" if np.allclose(snapped, point, atol=1e-12) else near
    title = (
        f"{game.name}: value over ${d_sym}_t$ ({drawn.name.capitalize()}) at "
        f"${f_sym}_t = {fmt_mf(snapped)}$ ({other.name.capitalize()}{given})"
    )
    fig = Figure("values", title, panels)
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
def _mark_text(ax: Any, x: float, y: float, text: str, colour: str) -> None:
    """A marker at ``(x, y)`` (axes in [0, 1]) with its text placed toward the middle."""
    ax.plot([x], [y], "o", ms=8, mfc=colour, mec="black", mew=1.0, zorder=5, clip_on=False)
    dx = -14 if x > 0.5 else 14
    dy = 14 if y < 0.5 else -14
    ax.annotate(text, (x, y), xytext=(dx, dy), textcoords="offset points",
                ha="right" if dx < 0 else "left", va="bottom" if dy > 0 else "top", fontsize=8,
                bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": colour, "alpha": 0.9},
                zorder=6)  # fmt: skip


def draw_values(fig_data: Figure, path: Any, game: CompiledGame, surface: bool = False) -> Figure:
    """Draw ``fig_data`` (from :func:`values_data`) to ``path`` (format from the extension);
    returns ``fig_data`` with ``file`` set, the arrays it drew unchanged."""
    from .common import save

    layout = next(n for n in fig_data.notes if n.startswith("layout:")).split(":", 1)[1]
    if surface and layout != "heatmap":
        raise UserError("--surface: 3-D surfaces are drawn for two two-state teams (heat maps)")
    if surface and any(p.kind == "slice" for p in fig_data.panels):
        raise UserError("--surface: not with --slice (the slice is drawn on the heat maps)")
    plt = pyplot()
    panels = fig_data.panels
    n = len(panels)
    ncols = 2 if n == 4 else min(3, n)
    nrows = math.ceil(n / ncols)
    sub: dict[str, Any] = {"projection": "3d"} if surface else {}
    # a fixed layout: matplotlib's constrained layout would double the drawing time
    w, h = 4.4 * ncols, 3.6 * nrows + 0.6
    fig, axes = plt.subplots(nrows, ncols, figsize=(w, h), squeeze=False, subplot_kw=sub)
    fig.subplots_adjust(left=0.8 / w, right=1 - 1.0 / w, bottom=0.55 / h, top=1 - 0.75 / h,
                        wspace=0.6, hspace=0.5)  # fmt: skip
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
    for ax, p in zip(flat, panels, strict=False):
        t = "t" if p.t is None else str(p.t)
        if p.kind == "slice":
            _draw_slice(ax, p, fig_data, game)
            continue
        if layout == "line":
            _draw_line(ax, p, game, fig_data, t)
            continue
        vmin, vmax = scale.get(p.t, (0.0, 1.0))
        if layout == "heatmap":
            im = _draw_heat(ax, p, vmin, vmax, surface, t, state_tex(bs), state_tex(rs))
        else:
            im = _draw_tri(ax, p, vmin, vmax, game, fig_data)
        ax.set_title(p.title, fontsize=10)
        # every panel its own colour bar; lower and upper at the same t share the scale
        label = r"$\overline{J} - \underline{J}$" if p.kind == "difference" else f"$J_{t}$"
        fig.colorbar(im, ax=ax, fraction=0.05, pad=0.04, label=label)
    fig.suptitle(fig_data.title, fontsize=11)
    fig_data.file = save(fig, path)
    return fig_data


def _draw_heat(ax: Any, p: Panel, vmin: float, vmax: float, surface: bool, t: str,
               xs: str, ys: str) -> Any:  # fmt: skip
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
        for m in p.marks:
            assert m.mu is not None and m.nu is not None and m.value is not None
            colour = GREEN if m.label == "lower" else ORANGE
            ax.scatter([m.mu[0]], [m.nu[0]], [m.value], color=colour, s=40, edgecolor="black",
                       depthshade=False, zorder=10)  # fmt: skip
            ax.text(m.mu[0], m.nu[0], m.value, f"  {m.label} {m.value:.4f}", fontsize=8,
                    bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": colour, "alpha": 0.9},
                    zorder=11)  # fmt: skip
        ax.set_xlabel(rf"$\mu_{t}({xs})$")
        ax.set_ylabel(rf"$\nu_{t}({ys})$")
        ax.set_zlabel("$J$" if not diff else "")
        return im
    hx = 0.5 / max(len(x) - 1, 1)
    hy = 0.5 / max(len(y) - 1, 1)
    im = ax.imshow(z.T, origin="lower", extent=(-hx, 1 + hx, -hy, 1 + hy), cmap=cmap,
                   vmin=lo, vmax=hi, aspect="auto", interpolation="nearest")  # fmt: skip
    if hi - lo > 1e-12:
        levels = np.linspace(lo, hi, 9)[1:-1]
        # contours of a thinned table (at most ~170 points a side): the same lines at this size
        sx, sy = max(1, len(x) // 170), max(1, len(y) // 170)
        ax.contour(x[::sx], y[::sy], z[::sx, ::sy].T, levels=levels, colors="white",
                   linewidths=0.6, alpha=0.8, negative_linestyles="solid")  # fmt: skip
    for m in p.marks:
        assert m.mu is not None and m.nu is not None and m.value is not None
        colour = {"lower": GREEN, "upper": ORANGE}.get(m.label, "white")
        if p.kind == "value" and len(p.marks) == 2:
            if m.label == "upper":
                continue
            up = p.marks[1].value
            text = f"lower {m.value:.4f}\nupper {up:.4f}"
        else:
            text = f"{m.label} {m.value:.4f}"
        _mark_text(ax, m.mu[0], m.nu[0], text, colour)
    ax.set_xlabel(rf"$\mu_{t}({xs})$")
    ax.set_ylabel(rf"$\nu_{t}({ys})$")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    return im


def _draw_slice(ax: Any, p: Panel, fig_data: Figure, game: CompiledGame) -> None:
    note = next(n for n in fig_data.notes if n.startswith("slice:")).split(":")
    team, state, level = note[1], int(note[2]), float(note[3])
    coord = p.arrays["coord"]
    styles = ("-", "--", ":", "-.")
    for name, arr in ((k, v) for k, v in p.arrays.items() if k != "coord"):
        kind, t = name.split("_t")
        label = (
            rf"$J_{t}$"
            if f"upper_t{t}" not in p.arrays
            else rf"$\underline{{J}}_{t}$"
            if kind == "lower"
            else rf"$\overline{{J}}_{t}$"
        )
        ax.plot(
            coord,
            arr,
            styles[int(t) % 4],
            lw=1.6,
            label=label,
            alpha=0.9,
            color=STATE_COLOURS[int(t) % len(STATE_COLOURS)] if kind == "lower" else GREY,
        )
    other = game.red if team == "blue" else game.blue
    sym = r"\nu_t" if team == "blue" else r"\mu_t"
    ax.set_xlabel(rf"${sym}({state_tex(other.states[0])})$")
    ax.set_ylabel("$J$")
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


def _draw_line(ax: Any, p: Panel, game: CompiledGame, fig_data: Figure, t: str) -> None:
    drawn = game.blue if "drawn:" + game.blue.name in fig_data.notes else game.red
    sym = r"\mu" if drawn is game.blue else r"\nu"
    x = p.arrays["x"]
    if "upper" in p.arrays:
        ax.plot(x, p.arrays["lower"], "-", color=GREEN, label=r"lower $\underline{J}$")
        ax.plot(x, p.arrays["upper"], "--", color=ORANGE, label=r"upper $\overline{J}$")
        ax.legend(fontsize=8)
    else:
        ax.plot(x, p.arrays["lower"], "-", color="black", lw=1.4)
    for m in p.marks:
        own = m.mu if drawn is game.blue else m.nu
        assert own is not None and m.value is not None
        colour = GREEN if m.label == "lower" else ORANGE
        ax.plot([own[0]], [m.value], "o", mfc=colour, mec="black", ms=7, zorder=5)
        ax.annotate(f"{m.label} {m.value:.4f}", (own[0], m.value), xytext=(8, -12 if m.label ==
                    "upper" else 6), textcoords="offset points", fontsize=8)  # fmt: skip
    ax.set_xlabel(rf"${sym}_{t}({state_tex(drawn.states[0])})$")
    ax.set_ylabel("$J$")
    ax.set_title(p.title, fontsize=10)
    ax.grid(alpha=0.3)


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
        ax.annotate(text, tuple(xy), xytext=(12, 8), textcoords="offset points", fontsize=8,
                    bbox={"boxstyle": "round,pad=0.25", "fc": "white", "alpha": 0.9})  # fmt: skip
    return im
