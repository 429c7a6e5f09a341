"""What every figure shares: the output format from the file name, matplotlib figures (imported
only when a figure is drawn), the colour-blind-safe palette, the data behind a figure and the
atomic save.

Figures are ``matplotlib.figure.Figure`` objects made without pyplot: no backend is selected
(a notebook keeps its own, a script needs no display), no global list of open figures grows, and
the returned figure is the caller's to show, restyle or save. Saving renders with the canvas the
file format needs. Warnings matplotlib raises while drawing (an empty legend, a log axis with
nothing to draw) are recorded in the figure data's ``notes`` as one line each, never printed
with package paths on stderr.

The numerical layers never import this package; it imports matplotlib lazily so that
``import mftg_cli`` stays light.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..arrays import FloatArray
from ..errors import UserError
from ..runtime.outputs import write_atomic

#: file extension -> matplotlib format
FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}
#: raster resolution of PNG figures (small files, readable at the default size)
DPI = 120
#: colour-blind-safe colour maps: values (grey-blue to yellow, so the green and orange marks
#: stand out) and differences (upper - lower)
CMAP = "cividis"
DIFF_CMAP = "viridis"
#: Okabe-Ito colours (colour-blind safe): the paper's green (max-min) and yellow (min-max) points
#: become green and orange, Blue's and Red's objects blue and vermillion.
GREEN = "#009E73"
ORANGE = "#E69F00"
BLUE = "#0072B2"
RED = "#D55E00"
SKY = "#56B4E9"
PURPLE = "#CC79A7"
GREY = "#777777"
STATE_COLOURS = (BLUE, ORANGE, GREEN, PURPLE, SKY, RED, "#F0E442", "#000000")


def format_of(path: Path, option: str = "--output") -> str:
    """``png``, ``svg`` or ``pdf`` from the extension of ``path`` (exit 2 for anything else)."""
    ext = Path(path).suffix.lower()
    if ext not in FORMATS:
        raise UserError(
            f"{option}: {path}: the format follows the extension: .png, .svg or .pdf, "
            f"not {ext or 'none'!r}"
        )
    return FORMATS[ext]


def new_figure(**kwargs: Any) -> Any:
    """A ``matplotlib.figure.Figure`` (``figsize``, ``layout``, ...), not registered with pyplot."""
    from matplotlib.figure import Figure as MplFigure

    return MplFigure(**kwargs)


@contextmanager
def recorded_warnings(notes: list[str]) -> Iterator[None]:
    """Run a drawing with matplotlib's warnings appended to ``notes`` as ``warning: MESSAGE``
    lines (first line of the message, no file path) instead of printed on stderr."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    for w in caught:
        line = f"warning: {str(w.message).splitlines()[0] if str(w.message) else w.category}"
        if line not in notes:
            notes.append(line)


def save(fig: Any, path: Path, dpi: int = DPI, notes: list[str] | None = None) -> Path:
    """Write ``fig`` to ``path`` atomically in the format of its extension (warnings of the
    rendering go to ``notes`` when given)."""
    fmt = format_of(path)

    def write(tmp: Path) -> None:
        # svg and pdf keep their text as text: the metadata date would make files differ run to run
        meta: dict[str, Any] = {"Date": None} if fmt == "svg" else {}
        if fmt == "pdf":
            meta = {"CreationDate": None}
        with recorded_warnings(notes if notes is not None else []):
            fig.savefig(tmp, format=fmt, dpi=dpi, metadata=meta)

    return write_atomic(Path(path), write)


@dataclass
class Mark:
    """A marked point of a figure: ``label``, the mean fields it stands for and its value."""

    label: str
    mu: list[float] | None
    nu: list[float] | None
    value: float | None
    t: int | None = None

    def to_json(self) -> dict[str, object]:
        return {"label": self.label, "t": self.t, "mu": self.mu, "nu": self.nu,
                "value": self.value}  # fmt: skip


@dataclass
class Panel:
    """One panel: its title, what it shows (``kind``), the arrays drawn (by name) and its marks."""

    title: str
    kind: str
    arrays: dict[str, FloatArray] = field(default_factory=dict)
    marks: list[Mark] = field(default_factory=list)
    t: int | None = None

    def __repr__(self) -> str:
        shapes = ", ".join(f"{k} {np.shape(v)}" for k, v in self.arrays.items())
        return f"<Panel {self.kind} t={self.t}: {shapes}>"

    def to_json(self) -> dict[str, object]:
        return {
            "title": self.title,
            "kind": self.kind,
            "t": self.t,
            "arrays": {k: list(np.shape(v)) for k, v in self.arrays.items()},
            "points": [m.to_json() for m in self.marks],
        }


@dataclass
class Figure:
    """The data behind a figure (``mftg.plot_data``, ``mftg plot --json/--data``).

    ``what``: ``values``, ``reachable``, ``trajectory``, ``gap``, ``convergence`` or ``sweep``;
    ``title``;
    ``panels``: one :class:`Panel` per drawn panel, each with ``title``, ``kind``, ``t``, its
    ``arrays`` by name (the numbers drawn, e.g. ``z: (G_mu, G_nu)`` of a value heat map) and its
    ``marks``; ``notes``: what the reader should know (which ``t`` were drawn, warnings);
    ``legend``: the legend entries drawn; ``file``: the file written, if any.
    """

    what: str
    title: str
    panels: list[Panel]
    file: Path | None = None
    notes: list[str] = field(default_factory=list)
    #: the legend entries drawn (filled by the drawing function)
    legend: list[str] = field(default_factory=list)

    def panel(self, kind: str, t: int | None = None) -> Panel:
        """The first panel of ``kind`` (at ``t`` when given)."""
        for p in self.panels:
            if p.kind == kind and (t is None or p.t == t):
                return p
        raise KeyError(f"no {kind!r} panel" + ("" if t is None else f" at t={t}"))

    def __repr__(self) -> str:
        kinds = ", ".join(p.kind if p.t is None else f"{p.kind}@t{p.t}" for p in self.panels[:6])
        more = f", +{len(self.panels) - 6}" if len(self.panels) > 6 else ""
        return f"<FigureData {self.what}: {len(self.panels)} panels ({kinds}{more})>"

    def arrays(self) -> dict[str, FloatArray]:
        """Every panel's arrays as one flat mapping ``"panel{i}/{name}"`` (``i`` in drawing
        order), e.g. ``arrays()["panel0/z"]``; what the npz file of ``--data`` holds."""
        return {f"panel{i}/{k}": np.asarray(v) for i, p in enumerate(self.panels)
                for k, v in p.arrays.items()}  # fmt: skip

    def write_npz(self, path: Path) -> Path:
        """Write :meth:`arrays` and, as ``meta`` (a JSON string), :meth:`to_json`, to an
        uncompressed ``.npz`` file atomically (``numpy.load(path)["panel0/z"]``)."""
        arrays = self.arrays()
        arrays["meta"] = np.array(json.dumps(self.to_json()))

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:  # a file object: numpy adds no ".npz" to the name
                np.savez(f, **arrays)  # type: ignore[arg-type]

        return write_atomic(Path(path), write)

    def to_json(self) -> dict[str, object]:
        return {
            "file": None if self.file is None else str(self.file),
            "what": self.what,
            "title": self.title,
            "panels": [p.to_json() for p in self.panels],
            "notes": self.notes,
            "legend": self.legend,
        }


def _cor(t: int | str) -> str:
    """The subscript ``cor,t`` (``cor`` alone for ``t = ""``: a stationary table)."""
    return r"\mathrm{cor}" if t == "" else rf"\mathrm{{cor}},{t}"


def lower_tex(t: int | str) -> str:
    """The paper's lower coordinator value at ``t``, ``\\underline{J}_{cor,t}`` (mathtext; the
    empty group keeps the subscript beside the J rather than under the underline); ``t = ""``
    the stationary table ``\\underline{J}_{cor}``."""
    return rf"\underline{{J}}{{}}_{{{_cor(t)}}}"


def upper_tex(t: int | str) -> str:
    """The paper's upper coordinator value at ``t``, ``\\overline{J}_{cor,t}``."""
    return rf"\overline{{J}}{{}}_{{{_cor(t)}}}"


def value_tex(t: int | str) -> str:
    """The coordinator value at ``t`` where lower and upper agree, ``J_{cor,t}``."""
    return rf"J_{{{_cor(t)}}}"


def time_label(sol: object, t: int) -> int | str:
    """What the tex helpers take for the table at ``t``: ``t``, or ``""`` for a stationary
    solution (one table, no ``t`` subscript)."""
    return "" if getattr(sol, "stationary", False) else t


#: the name the API exports the data class under (matplotlib's own class is ``Figure`` too)
FigureData = Figure


def fmt_mf(p: FloatArray | list[float] | None) -> str:
    """A mean field as ``[0.4172, 0.5828]`` (4 decimals)."""
    if p is None:
        return "-"
    return "[" + ", ".join(f"{float(v):.4f}" for v in np.asarray(p)) + "]"


def fmt_team_mf(team: Any, p: FloatArray | list[float]) -> str:
    """A team's mean field as :func:`fmt_mf`, each sub-population's block under its name for a
    team of sub-populations (``fast [0.9600, 0.0400], slow [...]``)."""
    if not getattr(team, "written_populations", False):
        return fmt_mf(p)
    a = np.asarray(p, dtype=np.float64)
    return ", ".join(f"{q.name} {fmt_mf(a[q.states])}" for q in team.populations)


def simplex_xy(p: FloatArray) -> FloatArray:
    """Points of the 3-state simplex ``p: (..., 3)`` in the plane, ``(..., 2)``: an equilateral
    triangle with corners state 1 ``(0, 0)``, state 2 ``(1, 0)``, state 3 ``(1/2, sqrt(3)/2)``."""
    p = np.asarray(p, dtype=np.float64)
    return np.stack([p[..., 1] + 0.5 * p[..., 2], p[..., 2] * (np.sqrt(3.0) / 2.0)], axis=-1)


def draw_triangle(ax: Any, states: tuple[str, ...]) -> None:
    """The 3-state simplex outline with its corners named after the states."""
    corners = simplex_xy(np.eye(3))
    ax.plot(*np.vstack([corners, corners[:1]]).T, color="black", lw=0.8)
    offsets = ((-0.04, -0.05, "right", "top"), (0.04, -0.05, "left", "top"),
               (0.0, 0.04, "center", "bottom"))  # fmt: skip
    for (x, y), (dx, dy, ha, va), s in zip(corners, offsets, states, strict=True):
        ax.text(x + dx, y + dy, f"${state_tex(s)}$", ha=ha, va=va, fontsize=10)
    ax.set_aspect("equal")
    ax.set_xlim(-0.12, 1.12)
    ax.set_ylim(-0.12, 1.02)  # room above the top corner's label, under the panel's title
    ax.axis("off")


def state_tex(state: str) -> str:
    """``x1`` -> ``x^1`` (the paper's superscript state index), else the name as is."""
    head = state.rstrip("0123456789")
    tail = state[len(head) :]
    return f"{head}^{{{tail}}}" if head and tail else state.replace("_", r"\_")


# ----------------------------------------------------------------------------- layout checks
#: a text box may stick out of the figure, or into another text box, by at most this many
#: pixels (anti-aliasing and mathtext's glyph boxes overshoot by about one)
LAYOUT_SLACK_PX = 1.5


def _texts(fig: Any) -> list[Any]:
    """Every visible, non-empty text artist of ``fig`` (titles, labels, tick labels, legend
    entries, annotations)."""
    from matplotlib.text import Text

    # the labels of ticks outside the view: matplotlib keeps them but does not draw them
    undrawn: set[int] = set()
    for ax in fig.axes:
        for axis in (getattr(ax, n) for n in ("xaxis", "yaxis", "zaxis") if hasattr(ax, n)):
            lo, hi = sorted(axis.get_view_interval())
            eps = 1e-9 * max(1.0, abs(hi - lo))
            for tick in (*axis.get_major_ticks(), *axis.get_minor_ticks()):
                loc = tick.get_loc()
                if loc is None or not lo - eps <= loc <= hi + eps:
                    undrawn.update((id(tick.label1), id(tick.label2)))
    out = []
    for a in fig.findobj(Text):
        if not a.get_visible() or not a.get_text().strip() or id(a) in undrawn:
            continue
        ax = a.axes
        if ax is not None and not ax.get_visible():
            continue
        out.append(a)
    return out


def text_box(a: Any, r: Any) -> Any:
    """The window extent of text ``a``: its glyphs and its box (a boxed label), not an
    annotation's arrow (which reaches the point it labels)."""
    from matplotlib.text import Text

    a.get_window_extent(r)  # an annotation places itself
    boxes = [Text.get_window_extent(a, r)]
    patch = a.get_bbox_patch()
    if patch is not None:
        a.update_bbox_position_size(r)
        boxes.append(patch.get_window_extent(r))
    from matplotlib.transforms import Bbox

    return Bbox.union(boxes)


def _name(a: Any) -> str:
    return repr(a.get_text()[:40])


def _overlap(a: Any, b: Any, slack: float) -> bool:
    return bool(
        min(a.x1, b.x1) - max(a.x0, b.x0) > slack and min(a.y1, b.y1) - max(a.y0, b.y0) > slack
    )


def _segments_hit(pts: FloatArray, box: Any) -> bool:
    """Whether the polyline ``pts: (n, 2)`` (display coordinates) passes through ``box`` shrunk
    by a pixel (Liang-Barsky clipping of every segment at once; a single point: inside)."""
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo = np.array([box.x0 + 1.0, box.y0 + 1.0])
    hi = np.array([box.x1 - 1.0, box.y1 - 1.0])
    if len(pts) == 0 or np.any(hi <= lo):
        return False
    if len(pts) == 1:
        return bool(np.all((pts[0] > lo) & (pts[0] < hi)))
    a, d = pts[:-1], np.diff(pts, axis=0)  # segment k: a[k] + s d[k], s in [0, 1]
    s0, s1 = np.zeros(len(a)), np.ones(len(a))
    for k in range(2):
        with np.errstate(divide="ignore", invalid="ignore"):
            u = (lo[k] - a[:, k]) / d[:, k]
            v = (hi[k] - a[:, k]) / d[:, k]
        flat = d[:, k] == 0
        inside = (a[:, k] > lo[k]) & (a[:, k] < hi[k])
        s0 = np.where(flat, np.where(inside, s0, 2.0), np.maximum(s0, np.minimum(u, v)))
        s1 = np.where(flat, np.where(inside, s1, -1.0), np.minimum(s1, np.maximum(u, v)))
    return bool(np.any(s0 < s1))


def _covers(box: Any, pts: FloatArray, joined: bool) -> bool:
    """Whether ``box`` covers a point of ``pts: (n, 2)`` or, ``joined``, a piece of the line
    through them (display coordinates)."""
    if joined:
        return _segments_hit(pts, box)
    return bool(np.any((pts[:, 0] > box.x0 + 1) & (pts[:, 0] < box.x1 - 1)
                       & (pts[:, 1] > box.y0 + 1) & (pts[:, 1] < box.y1 - 1)))  # fmt: skip


def _drawn_lines(ax: Any) -> Iterator[tuple[Any, FloatArray, bool]]:
    """``(line, points: (n, 2), joined)`` per visible, non-empty line of ``ax``: its vertices in
    display coordinates, ``joined`` when drawn with a line style."""
    for ln in ax.get_lines():
        if not ln.get_visible():
            continue
        xy = np.column_stack([np.asarray(ln.get_xdata(), float),
                              np.asarray(ln.get_ydata(), float)])  # fmt: skip
        if xy.size == 0:
            continue
        disp = ln.get_transform().transform(xy)
        yield ln, disp, ln.get_linestyle() not in ("None", "", " ", "none")


def _data_points(ax: Any) -> list[tuple[str, FloatArray, bool]]:
    """What ``ax`` plots, in display coordinates: ``(label, points: (n, 2), joined)`` per line
    (its vertices, ``joined`` when drawn with a line style) and per scatter collection."""
    from matplotlib.collections import PathCollection

    out = [(str(ln.get_label()), disp, joined) for ln, disp, joined in _drawn_lines(ax)]
    for c in ax.collections:
        if isinstance(c, PathCollection) and c.get_visible():
            off = np.asarray(c.get_offsets(), dtype=np.float64)
            if off.size:
                out.append((str(c.get_label()), c.get_offset_transform().transform(off), False))
    return out


def layout_problems(fig: Any) -> list[str]:
    """What a reader would see as broken in ``fig``, one line each (empty: none), after drawing
    it with the Agg renderer:

    - a text (title, label, tick label, legend entry, annotation) sticking out of the figure;
    - two texts overlapping (the entries of one legend, laid out by matplotlib, excepted);
    - a text placed in an axes (a value label, an annotation) outside it, or on a plotted
      line or point;
    - a legend covering a plotted point, or a line passing under it.

    Checked on the window extents of the artists, ``LAYOUT_SLACK_PX`` pixels allowed. 3-D axes
    are skipped (their tick labels are placed by the view, not the layout)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.legend import Legend
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    fbox = fig.bbox
    slack = LAYOUT_SLACK_PX
    problems: list[str] = []
    texts = [a for a in _texts(fig) if not hasattr(a.axes, "zaxis")]
    boxes = [text_box(a, r) for a in texts]
    legends = [a for a in fig.findobj(Legend) if a.get_visible()]

    def legend_of(a: Any) -> Any:
        return next((lg for lg in legends if a in lg.get_texts() or a is lg.get_title()), None)

    for a, b in zip(texts, boxes, strict=True):
        if (b.x0 < fbox.x0 - slack or b.x1 > fbox.x1 + slack or b.y0 < fbox.y0 - slack
                or b.y1 > fbox.y1 + slack):  # fmt: skip
            problems.append(f"text {_name(a)} sticks out of the figure")
    for i in range(len(texts)):
        for j in range(i + 1, len(texts)):
            la, lb = legend_of(texts[i]), legend_of(texts[j])
            if la is not None and la is lb:
                continue
            if _overlap(boxes[i], boxes[j], slack):
                problems.append(f"texts {_name(texts[i])} and {_name(texts[j])} overlap")
    for a, b in zip(texts, boxes, strict=True):
        ax = a.axes
        if ax is None or a not in ax.texts:  # titles, axis and tick labels: laid out
            continue
        if ax.axison:  # an axes drawn without its frame (a simplex) has no edge to keep to
            abox = ax.get_window_extent(r)
            if (b.x0 < abox.x0 - slack or b.x1 > abox.x1 + slack or b.y0 < abox.y0 - slack
                    or b.y1 > abox.y1 + slack):  # fmt: skip
                problems.append(f"value label {_name(a)} is outside its axes")
        patch = a.get_bbox_patch()
        if patch is not None and patch.get_alpha() in (None, 1.0) and a.get_zorder() > max(
                (ln.get_zorder() for ln in ax.get_lines()), default=0):  # fmt: skip
            continue  # an opaque box drawn over the lines: they pass under it, not through it
        for label, pts, joined in _data_points(ax):
            if _covers(b, pts, joined):
                problems.append(f"value label {_name(a)} lies on the line {label!r}")
    for lg in legends:
        ax = lg.axes
        if ax is None or hasattr(ax, "zaxis"):
            continue
        lb = lg.get_window_extent(r)
        for label, pts, joined in _data_points(ax):
            if _covers(lb, pts, joined):
                problems.append(f"the legend covers {label!r}")
    return problems


# ----------------------------------------------------------------------------- placing text
def renderer_of(fig: Any) -> Any:
    """The Agg renderer of ``fig`` (the figure is given an Agg canvas if it has none: saving to
    svg or pdf still switches to their canvas), to measure text before the figure is saved."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    return fig.canvas.get_renderer()


def _breaks(text: str) -> list[str]:
    """``text`` cut at its spaces outside ``$...$`` (each piece keeps its trailing space)."""
    pieces, cur, math = [], "", False
    for ch in text:
        cur += ch
        if ch == "$":
            math = not math
        elif ch == " " and not math:
            pieces.append(cur)
            cur = ""
    if cur:
        pieces.append(cur)
    return pieces


def wrap_to_width(fig: Any, text: str, fontsize: float, width_in: float) -> str:
    """``text`` with line breaks (at spaces outside mathtext) so that each line, set at
    ``fontsize``, is at most ``width_in`` inches wide (a single word wider than that keeps its
    own line)."""
    from matplotlib.font_manager import FontProperties

    r = renderer_of(fig)
    prop = FontProperties(size=fontsize)
    limit = width_in * fig.dpi

    def width(s: str) -> float:
        s = s.strip()
        return float(r.get_text_width_height_descent(s, prop, ismath=s.count("$") >= 2)[0])

    out: list[str] = []
    for para in text.split("\n"):
        line = ""
        for piece in _breaks(para):
            if line and width(line + piece) > limit:
                out.append(line.rstrip())
                line = piece
            else:
                line += piece
        out.append(line.rstrip())
    return "\n".join(out)


def suptitle_fitted(fig: Any, text: str, fontsize: float = 11, margin_in: float = 0.3) -> Any:
    """``fig.suptitle(text)`` wrapped to the figure's width less ``margin_in`` a side, so that
    no title is clipped at the figure's edges."""
    w = float(fig.get_figwidth()) - 2 * margin_in
    return fig.suptitle(wrap_to_width(fig, text, fontsize, w), fontsize=fontsize)


#: the least gap between two value labels (pixels at the figure's dpi): above and below, and
#: side by side, where two numbers closer than about two characters read as one ("0.48260.4763")
LABEL_GAP_PX = 4.0
LABEL_GAP_SIDE_PX = 12.0


def _gap_box(b: Any) -> Any:
    """``b`` grown by the least gaps between labels (:data:`LABEL_GAP_PX` above and below,
    :data:`LABEL_GAP_SIDE_PX` left and right)."""
    from matplotlib.transforms import Bbox

    return Bbox.from_extents(b.x0 - LABEL_GAP_SIDE_PX, b.y0 - LABEL_GAP_PX,
                             b.x1 + LABEL_GAP_SIDE_PX, b.y1 + LABEL_GAP_PX)  # fmt: skip
#: where a value label may go, tried in turn: offset from its point (points) and alignment
LABEL_SPOTS = ((5, 5, "left", "bottom"), (5, -5, "left", "top"), (-5, 5, "right", "bottom"),
               (-5, -5, "right", "top"), (0, 9, "center", "bottom"), (0, -9, "center", "top"),
               (6, 14, "left", "bottom"), (6, -14, "left", "top"), (-6, 14, "right", "bottom"),
               (-6, -14, "right", "top"))  # fmt: skip


#: a value label: its point ``(x, y)`` (data coordinates), text, colour, and whether the spots
#: under the point are tried first
LabelItem = tuple[float, float, str, str, bool]


def place_labels(jobs: list[tuple[Any, list[LabelItem]]], fontsize: float = 7,
                 boxed: bool = False) -> list[Any]:  # fmt: skip
    """Label points: for each ``(ax, items)``, each item (:data:`LabelItem`) at the first of
    :data:`LABEL_SPOTS` where its box lies inside the axes and clears the labels already placed,
    the legend, and every line and marker drawn in ``ax``; a label with no such spot is left
    out (the numbers are in the figure's data). ``boxed``: black text in an opaque white box
    edged in the item's colour (on a heat map), the spots twice as far; a boxed label with no
    spot clear of lines takes the spot under the fewest (its box hides them), as it is the
    point's only label. Call it when everything else is
    drawn: the layout is computed once (one draw of the figure for all ``jobs``), and the
    labels are kept out of it so that it does not move. Returns the annotations placed."""
    out: list[Any] = []
    if not any(items for _, items in jobs):
        return out
    fig = jobs[0][0].figure
    r = renderer_of(fig)
    fig.canvas.draw()  # the final layout (the labels do not take part in it)
    k = 2.0 if boxed else 1.0
    spots = [(k * dx, k * dy, ha, va) for dx, dy, ha, va in LABEL_SPOTS]
    above = [sp for sp in spots if sp[1] > 0]
    under = [sp for sp in spots if sp[1] <= 0]
    for ax, items in jobs:
        abox = ax.get_window_extent(r)
        avoid = []
        lg = ax.get_legend()
        if lg is not None:
            avoid.append(lg.get_window_extent(r))
        drawn = []
        for ln, disp, joined in _drawn_lines(ax):
            marker = ln.get_marker() not in ("None", "", " ", "none", None)
            radius = 0.5 * float(ln.get_markersize()) * fig.dpi / 72.0 if marker else 0.0
            drawn.append((disp, joined, radius))
        placed: list[Any] = []
        for x, y, text, colour, below in items:
            fallback: tuple[int, Any, Any] | None = None  # (lines under it, box, label)
            for dx, dy, ha, va in (under + above) if below else spots:
                style: dict[str, Any] = {"color": colour}
                if boxed:
                    style = {"color": "black", "bbox": {"boxstyle": "round,pad=0.25",
                                                        "fc": "white", "ec": colour}}  # fmt: skip
                ann = ax.annotate(text, (x, y), xytext=(dx, dy), textcoords="offset points",
                                  ha=ha, va=va, fontsize=fontsize, zorder=6, **style)  # fmt: skip
                ann.set_in_layout(False)
                b = text_box(ann, r)
                ok = (b.x0 >= abox.x0 + 1 and b.x1 <= abox.x1 - 1 and b.y0 >= abox.y0 + 1
                      and b.y1 <= abox.y1 - 1)  # fmt: skip
                # a gap of a few pixels: labels side by side read as one number
                ok = ok and not any(_overlap(_gap_box(b), o, 0.0)
                                    for o in (*placed, *avoid))  # fmt: skip
                hits = 0
                for disp, joined, radius in drawn if ok else ():
                    grown = b.padded(radius) if radius else b
                    if (joined and _segments_hit(disp, b)) or (
                            radius and _covers(grown, disp, False)):  # fmt: skip
                        hits += 1
                if ok and hits == 0:
                    placed.append(b)
                    out.append(ann)
                    if fallback is not None:
                        fallback[2].remove()
                    fallback = None
                    break
                if ok and boxed and (fallback is None or hits < fallback[0]):
                    if fallback is not None:
                        fallback[2].remove()
                    fallback = (hits, b, ann)  # an opaque box may hide a line: kept in reserve
                    continue
                ann.remove()
            if fallback is not None:
                placed.append(fallback[1])
                out.append(fallback[2])
    return out
