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
from numpy.typing import NDArray

from ..errors import UserError
from ..runtime.outputs import write_atomic

FloatArray = NDArray[np.float64]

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
    ax.set_ylim(-0.12, 0.98)
    ax.axis("off")


def state_tex(state: str) -> str:
    """``x1`` -> ``x^1`` (the paper's superscript state index), else the name as is."""
    head = state.rstrip("0123456789")
    tail = state[len(head) :]
    return f"{head}^{{{tail}}}" if head and tail else state.replace("_", r"\_")
