"""Value tables on a 1- or 2-parameter slice (``mftg plot RESULT.h5 values`` for teams of
sub-populations, or ``--over`` on any game; issue 18).

A team of sub-populations has one coordinate per state but the last of each sub-population, so
its value tables live on a product of simplices that no single heat map shows. A *slice* draws
them along one or two coordinates, each the mean field ``mu(s)`` of a state ``s`` of a two-state
sub-population (or a two-state team; its block is then ``[mu(s), 1 - mu(s)]`` in the block's
order), every other coordinate of both teams fixed at a base pair: ``--mu``/``--nu`` (block
vectors), else the initial mean fields. Values come from the tables by the solver's own
interpolation (the tensor product of the sub-populations' Kuhn interpolations, exact at grid
points), at the grid points of the drawn coordinates' own sub-populations (``k / R_p``), so a
slice through grid points shows table entries.

- One coordinate (``--over f1``): a line per ``t``, lower solid and upper dashed where they
  differ (one panel).
- Two coordinates (``--over f1,y1``, default: the first coordinate of each team, or the first
  two of the team that has them): heat maps per ``t`` as for two two-state teams (lower, upper and
  ``upper - lower`` where they differ by more than 1e-9 on the slice, else one ``J_t`` panel).
- The base pair is marked on the ``t = 0`` panels with the one-step lower and upper values at
  that exact pair.

Anything else (a coordinate of a sub-population of three or more states, two states of one
block, more than two coordinates) is refused naming ``--over``. Shapes: ``x: (G_a,)``, ``y:
(G_b,)`` the coordinates' values, ``z: (G_a, G_b)`` a table on the slice, ``lower_t{t},
upper_t{t}: (G_a,)`` on a line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..arrays import FloatArray
from ..coordinator.product import product_kuhn, resolutions
from ..coordinator.solution import Solution
from ..errors import UserError
from ..game.compiled import CompiledGame, Team
from .common import (
    CMAP,
    DIFF_CMAP,
    GREEN,
    ORANGE,
    STATE_COLOURS,
    Figure,
    LabelItem,
    Mark,
    Panel,
    fmt_mf,
    lower_tex,
    new_figure,
    place_labels,
    recorded_warnings,
    state_tex,
    suptitle_fitted,
    time_label,
    upper_tex,
    value_tex,
    wrap_to_width,
)
from .values import DIFF_TOL, _mark_text, _pair_values, _times, mark_labels


@dataclass(frozen=True)
class Coordinate:
    """The mean field of state ``state`` (an index of ``team``'s states) of a two-state block
    ``block`` (a sub-population's slice of the states) of team ``side``, on the grid of
    resolution ``R`` (its sub-population's)."""

    side: str
    state: int
    block: slice
    R: int
    name: str
    population: str | None

    def tex(self, t: str) -> str:
        """``\\mu_t(f^1)`` (``\\nu`` for Red)."""
        sym = r"\mu" if self.side == "blue" else r"\nu"
        sub = f"_{{{t}}}" if t else ""
        return rf"{sym}{sub}({state_tex(self.name)})"


def _team(game: CompiledGame, side: str) -> Team:
    return game.blue if side == "blue" else game.red


def coordinates(game: CompiledGame, sol: Solution) -> dict[str, Coordinate]:
    """Every state that can be a coordinate (of a two-state sub-population or team), by name."""
    out: dict[str, Coordinate] = {}
    for side in ("blue", "red"):
        team = _team(game, side)
        Rs = resolutions(team, sol.team_resolution(side))
        for p, R in zip(team.populations, Rs, strict=True):
            if p.n_states != 2:
                continue
            for s in range(p.states.start, p.states.stop):
                out[team.states[s]] = Coordinate(side, s, p.states, R, team.states[s],
                                                 p.name if team.written_populations else None)
    return out


def parse_over(text: str | None, game: CompiledGame, sol: Solution) -> list[Coordinate]:
    """``"f1,y1"`` -> the coordinates to draw (default: see the module docstring); one line
    naming ``--over`` for anything that cannot be drawn."""
    coords = coordinates(game, sol)
    if text is None:
        per = {side: [c for c in coords.values() if c.side == side] for side in ("blue", "red")}
        first = [c for side in ("blue", "red") for c in per[side][:1] if c.state == c.block.start]
        if len(first) < 2:  # one team without a two-state block: two of the other's
            blocks = {(c.side, c.block.start): c for c in coords.values()
                      if c.state == c.block.start}  # fmt: skip
            first = list(blocks.values())[:2]
        if not first:
            raise UserError(
                "values: no team of this game has a sub-population (or is a team) of two states; "
                "slices are drawn along such states' mean fields ('trajectory' draws any game)"
            )
        return first
    items = [s.strip() for s in text.split(",")]
    if not items or any(not s for s in items):
        raise UserError(f"--over: {text!r}: expected one or two state names, e.g. "
                        f"{next(iter(coords), 'x1')}")  # fmt: skip
    if len(items) > 2:
        raise UserError(f"--over: {len(items)} states given; a slice is drawn over one (a line) "
                        "or two (a heat map)")  # fmt: skip
    out: list[Coordinate] = []
    for name in items:
        if name not in coords:
            raise UserError(_not_a_coordinate(game, name))
        c = coords[name]
        if any(o.side == c.side and o.block == c.block for o in out):
            raise UserError(f"--over: {out[0].name} and {name} are the two states of one block "
                            "(their mean fields sum to 1): give states of two blocks")  # fmt: skip
        out.append(c)
    return out


def _not_a_coordinate(game: CompiledGame, name: str) -> str:
    for team in (game.blue, game.red):
        if name in team.states:
            p = team.populations[team.population_of(team.index_of_state(name))]
            where = f"{team.name}.{p.name}" if team.written_populations else team.name
            return (f"--over: {name} is a state of {where}, which has {p.n_states} states; a "
                    "slice runs along the state of a two-state sub-population (or team)")
    states = ", ".join([*game.blue.states, *game.red.states])
    return f"--over: {name!r} is not a state of either team (states: {states})"


def _base(game: CompiledGame, mu: FloatArray | None, nu: FloatArray | None
          ) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    got = []
    for p, team, opt in ((mu, game.blue, "--mu"), (nu, game.red, "--nu")):
        if p is None:
            if team.initial is None:
                raise UserError(f"{opt}: the game has no {team.name}.initial; give {opt} (the "
                                "slice's fixed coordinates)")  # fmt: skip
            p = team.initial
        got.append(np.asarray(p, dtype=np.float64))
    return got[0], got[1]


def _points(base: tuple[FloatArray, FloatArray], coords: list[Coordinate],
            values: list[FloatArray]) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """``(mu: (n, X), nu: (n, Y))``: the base pair with each coordinate set to its values (a
    tensor grid, the first coordinate slowest)."""
    grids = np.meshgrid(*values, indexing="ij")
    n = grids[0].size
    pair = [np.repeat(base[0][None], n, axis=0), np.repeat(base[1][None], n, axis=0)]
    for c, g in zip(coords, grids, strict=True):
        m = pair[0 if c.side == "blue" else 1]
        other = c.block.start + c.block.stop - 1 - c.state  # the block's other state
        m[:, c.state] = g.ravel()
        m[:, other] = 1.0 - g.ravel()
    return pair[0], pair[1]


def slice_values(game: CompiledGame, sol: Solution, kind: str, t: int, mu: FloatArray,
                 nu: FloatArray) -> FloatArray:  # fmt: skip
    """The ``kind`` table at ``t`` at the pairs ``mu: (n, X)``, ``nu: (n, Y)``: ``(n,)``, by the
    tensor-product interpolation of each team's grid (what ``mftg.value_at`` computes)."""
    table = sol.value_table(kind, t)
    im, wm = product_kuhn(mu, game.blue, sol.team_resolution("blue"))  # (n, K_mu)
    jn, wn = product_kuhn(nu, game.red, sol.team_resolution("red"))  # (n, K_nu)
    out: FloatArray = np.einsum("nk,nkl,nl->n", wm, table[im[:, :, None], jn[:, None, :]], wn)
    return out


def slice_data(
    game: CompiledGame,
    sol: Solution,
    ts: list[int] | None,
    over: str | None,
    mu: FloatArray | None,
    nu: FloatArray | None,
) -> Figure:
    """What :func:`render_slice` draws (module docstring): panels ``lower``/``upper``/
    ``difference``/``value`` per ``t`` (two coordinates) or one ``line`` panel (one)."""
    coords = parse_over(over, game, sol)
    base = _base(game, mu, nu)
    values = [np.arange(c.R + 1) / float(c.R) for c in coords]
    pm, pn = _points(base, coords, values)
    heat = len(coords) == 2
    # heat maps: at most 12 panels without --t (values' rule); a line: every t in one panel
    chosen, note = _times(game, sol, ts, True, False, None) if heat else _line_times(game, ts)
    st = sol.stationary
    mark_mu, mark_nu = base[0].tolist(), base[1].tolist()
    lo0, up0 = _pair_values(game, sol, 0, *base)
    mt = None if st else 0
    panels: list[Panel] = []
    if heat:
        shape = (values[0].size, values[1].size)
        for t in chosen:
            tl = time_label(sol, t)
            lo = slice_values(game, sol, "lower", t, pm, pn).reshape(shape)
            up = slice_values(game, sol, "upper", t, pm, pn).reshape(shape)
            marks = ([Mark("lower", mark_mu, mark_nu, lo0, mt), Mark("upper", mark_mu, mark_nu,
                                                                      up0, mt)]
                     if t == 0 else [])  # fmt: skip
            xy = {"x": values[0], "y": values[1]}
            pt = None if st else t
            if float(np.max(np.abs(up - lo))) > DIFF_TOL:
                dm = [Mark("upper − lower", mark_mu, mark_nu, up0 - lo0, mt)] if marks else []
                panels += [
                    Panel(f"lower coordinator value ${lower_tex(tl)}$", "lower", {**xy, "z": lo},
                          marks[:1], pt),
                    Panel(f"upper coordinator value ${upper_tex(tl)}$", "upper", {**xy, "z": up},
                          marks[1:], pt),
                    Panel(f"${upper_tex(tl)} - {lower_tex(tl)}$ (no saddle point)", "difference",
                          {**xy, "z": up - lo}, dm, pt),
                ]  # fmt: skip
            else:
                panels.append(Panel(f"coordinator value ${value_tex(tl)}$ (lower = upper)",
                                    "value", {**xy, "z": lo}, marks, pt))  # fmt: skip
    else:
        arrays: dict[str, FloatArray] = {"x": values[0]}
        for t in chosen:
            lo = slice_values(game, sol, "lower", t, pm, pn)
            up = slice_values(game, sol, "upper", t, pm, pn)
            arrays[f"lower_t{t}"] = lo
            if float(np.max(np.abs(up - lo))) > DIFF_TOL:
                arrays[f"upper_t{t}"] = up
        marks = [Mark("lower", mark_mu, mark_nu, lo0, mt), Mark("upper", mark_mu, mark_nu, up0,
                                                                   mt)]  # fmt: skip
        sub = "" if st else "_t"
        panels.append(Panel(f"value along ${coords[0].tex(sub[1:])}$", "line", arrays, marks))
    fixed = _fixed_text(game, base, coords)
    over_tex = ", ".join(f"${c.tex('' if st else 't')}$" for c in coords)
    # the fixed coordinates on a line of their own: a one-panel figure is narrow
    title = f"{game.name}: coordinator values over {over_tex}\n{fixed}"
    if st:
        title = (f"{game.name}: stationary values ($\\gamma = {sol.discount:g}$) over "
                 f"{over_tex}\n{fixed}")  # fmt: skip
    fig = Figure("values", title, panels)
    fig.notes.append(f"layout:slice{len(coords)}")
    fig.notes.append("over:" + ",".join(c.name for c in coords))
    fig.notes.append(f"base: mu = {fmt_mf(base[0])}, nu = {fmt_mf(base[1])} (the coordinates "
                     "not drawn are fixed there)")  # fmt: skip
    if st:
        fig.notes.append("stationary")
    if note is not None:
        fig.notes.append(note)
    return fig


def _line_times(game: CompiledGame, ts: list[int] | None) -> tuple[list[int], str | None]:
    """A line figure draws every ``t`` in one panel (at most :data:`MAX_LINES` curves)."""
    if game.horizon is None:
        if ts is not None:
            raise UserError("--t: a stationary solution (horizon: infinite) has one value table, "
                            "no t axis; leave out --t")  # fmt: skip
        return [0], None
    T = game.horizon
    if ts is not None:
        return list(ts), None
    if T + 1 <= MAX_LINES:
        return list(range(T + 1)), None
    best = sorted({round(i * T / (MAX_LINES - 1)) for i in range(MAX_LINES)})
    return best, (f"t drawn: {', '.join(map(str, best))} of 0..{T} (at most {MAX_LINES} curves "
                  "without --t; --t chooses the times)")  # fmt: skip


#: most curves of a line slice without --t (a curve per t)
MAX_LINES = 8


def _fixed_text(game: CompiledGame, base: tuple[FloatArray, FloatArray],
                coords: list[Coordinate]) -> str:  # fmt: skip
    """``"the rest at mu = [...], nu = [...]"``: the blocks not drawn at the base pair."""
    parts = []
    for side, team, p in (("blue", game.blue, base[0]), ("red", game.red, base[1])):
        for q in team.populations:
            if any(c.side == side and c.block == q.states for c in coords):
                continue
            who = f"{team.name}.{q.name}" if team.written_populations else team.name
            parts.append(f"{who} {fmt_mf(p[q.states])}")
    return ("the rest at " + ", ".join(parts)) if parts else "nothing else fixed"


# ----------------------------------------------------------------------------- drawing
def render_slice(fig_data: Figure, game: CompiledGame) -> Any:
    """The ``matplotlib.figure.Figure`` of ``fig_data`` (from :func:`slice_data`)."""
    with recorded_warnings(fig_data.notes):
        return _render(fig_data, game)


def _coords_of(fig_data: Figure, game: CompiledGame) -> list[Coordinate]:
    names = next(n for n in fig_data.notes if n.startswith("over:")).split(":", 1)[1].split(",")
    everything = {**{s: ("blue", i) for i, s in enumerate(game.blue.states)},
                  **{s: ("red", i) for i, s in enumerate(game.red.states)}}  # fmt: skip
    out = []
    for name in names:
        side, s = everything[name]
        team = _team(game, side)
        p = team.populations[team.population_of(s)]
        out.append(Coordinate(side, s, p.states, 0, name, p.name))
    return out


def _render(fig_data: Figure, game: CompiledGame) -> Any:
    coords = _coords_of(fig_data, game)
    panels = fig_data.panels
    stationary = "stationary" in fig_data.notes
    if len(coords) == 1:
        fig = new_figure(figsize=(7.2, 4.6), layout="constrained")
        ax = fig.subplots()
        items = _draw_line(ax, panels[0], coords[0], stationary)
        suptitle_fitted(fig, fig_data.title, fontsize=10)
        place_labels([(ax, items)], fontsize=8)
        return fig
    n = len(panels)
    ncols = 2 if n == 4 else min(3, n)
    nrows = math.ceil(n / ncols)
    w, h = 4.4 * ncols, 3.6 * nrows + 0.7
    fig = new_figure(figsize=(w, h))
    # the title wrapped to the figure's width, the room above the panels grown to fit it
    title = wrap_to_width(fig, fig_data.title, 10, w - 0.5)
    extra = 0.2 * title.count("\n")
    h += extra
    fig.set_size_inches(w, h)
    fig.subplots_adjust(left=0.8 / w, right=1 - 1.0 / w, bottom=0.55 / h,
                        top=1 - (0.85 + extra) / h, wspace=0.6, hspace=0.5)  # fmt: skip
    axes = list(fig.subplots(nrows, ncols, squeeze=False).ravel())
    for ax in axes[n:]:
        fig.delaxes(ax)
    scale: dict[int | None, tuple[float, float]] = {}
    for p in panels:  # lower and upper at one t share a colour scale
        if p.kind in ("lower", "upper", "value"):
            z = p.arrays["z"]
            lo, hi = scale.get(p.t, (math.inf, -math.inf))
            scale[p.t] = (min(lo, float(z.min())), max(hi, float(z.max())))
    jobs: list[tuple[Any, list[LabelItem]]] = []
    for ax, p in zip(axes, panels, strict=False):
        t = "" if stationary else "t" if p.t is None else str(p.t)
        vmin, vmax = scale.get(p.t, (0.0, 1.0))
        if vmax - vmin <= 1e-12:
            vmin, vmax = vmin - 0.5, vmax + 0.5
        marks: list[LabelItem] = []
        im = _draw_heat(ax, p, coords, vmin, vmax, t, marks)
        jobs.append((ax, marks))
        names = {"lower": lower_tex(t), "upper": upper_tex(t),
                 "difference": f"{upper_tex(t)} - {lower_tex(t)}"}  # fmt: skip
        label = names.get(p.kind, value_tex(t))
        fig.colorbar(im, ax=ax, fraction=0.05, pad=0.04, label=f"${label}$")
        ax.set_title(p.title, fontsize=10)
    fig.suptitle(title, fontsize=10)
    place_labels(jobs, fontsize=8, boxed=True)
    return fig


def _position(m: Mark, c: Coordinate) -> float:
    own = m.mu if c.side == "blue" else m.nu
    assert own is not None
    return float(own[c.state])


def _draw_heat(ax: Any, p: Panel, coords: list[Coordinate], vmin: float, vmax: float,
               t: str, labels: list[LabelItem]) -> Any:  # fmt: skip
    x, y, z = p.arrays["x"], p.arrays["y"], p.arrays["z"]
    diff = p.kind == "difference"
    lo, hi = (float(z.min()), float(z.max())) if diff else (vmin, vmax)
    hx, hy = 0.5 / max(len(x) - 1, 1), 0.5 / max(len(y) - 1, 1)
    im = ax.imshow(z.T, origin="lower", extent=(-hx, 1 + hx, -hy, 1 + hy),
                   cmap=DIFF_CMAP if diff else CMAP, vmin=lo, vmax=hi, aspect="auto",
                   interpolation="nearest")  # fmt: skip
    if hi - lo > 1e-12 and np.ptp(z) > 0:
        ax.contour(x, y, z.T, levels=np.linspace(lo, hi, 9)[1:-1], colors="white",
                   linewidths=0.6, alpha=0.8, negative_linestyles="solid")  # fmt: skip
    for m, text, colour in mark_labels(p):
        labels.append(_mark_text(ax, _position(m, coords[0]), _position(m, coords[1]), text,
                                 colour))  # fmt: skip
    ax.set_xlabel(f"${coords[0].tex(t)}$")
    ax.set_ylabel(f"${coords[1].tex(t)}$")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    return im


def _draw_line(ax: Any, p: Panel, c: Coordinate, stationary: bool) -> list[LabelItem]:
    x = p.arrays["x"]
    for name, arr in p.arrays.items():
        if not name.startswith("lower_t"):
            continue
        t = name.removeprefix("lower_t")
        tl = "" if stationary else t
        colour = STATE_COLOURS[int(t) % len(STATE_COLOURS)]
        up = p.arrays.get(f"upper_t{t}")
        # the lower a pale thick band beneath, the upper dashed on top in the same colour:
        # where the two agree both stay visible
        ax.plot(x, arr, "-", color=colour, lw=3.5 if up is not None else 2.0, zorder=2,
                alpha=0.45 if up is not None else 1.0,
                label=f"${lower_tex(tl)}$" if up is not None else f"${value_tex(tl)}$")  # fmt: skip
        if up is not None:
            ax.plot(x, up, "--", color=colour, lw=1.3, zorder=3, label=f"${upper_tex(tl)}$")
    items: list[LabelItem] = []
    for m in p.marks:
        assert m.value is not None
        colour = GREEN if m.label == "lower" else ORANGE
        xm = _position(m, c)
        ax.plot([xm], [m.value], "o", mfc=colour, mec="black", ms=7, zorder=5)
        items.append((xm, m.value, f"{m.label} {m.value:.4f}", "black", m.label == "lower"))
    nums = [it[2].split()[-1] for it in items]
    if len(items) == 2 and nums[0] == nums[1]:  # one label for one number
        items = [(*items[0][:2], f"lower = upper {nums[0]}", "black", False)]
    ax.margins(y=0.25)  # room for the labels and the legend inside the axes
    ax.set_xlabel(f"${c.tex('' if stationary else 't')}$")
    ax.set_ylabel(f"${value_tex('' if stationary else 't')}$")
    ax.set_title(p.title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return items
