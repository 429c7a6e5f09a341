"""What every figure shares: the output format from the file name, matplotlib (Agg, imported
only when a figure is drawn), the colour-blind-safe palette, and the atomic save.

The numerical layers never import this package; it imports matplotlib lazily so that
``import mftg_cli`` stays light.
"""

from __future__ import annotations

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


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig: Any, path: Path, dpi: int = DPI) -> Path:
    """Write ``fig`` to ``path`` atomically in the format of its extension, and close it."""
    fmt = format_of(path)
    plt = pyplot()

    def write(tmp: Path) -> None:
        # svg and pdf keep their text as text: the metadata date would make files differ run to run
        meta: dict[str, Any] = {"Date": None} if fmt == "svg" else {}
        if fmt == "pdf":
            meta = {"CreationDate": None}
        extra: dict[str, Any] = {}
        fig.savefig(tmp, format=fmt, dpi=dpi, metadata=meta, **extra)

    try:
        return write_atomic(Path(path), write)
    finally:
        plt.close(fig)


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
    """What a figure drew: its panels (with their arrays) and, once written, its file."""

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

    def to_json(self) -> dict[str, object]:
        return {
            "file": None if self.file is None else str(self.file),
            "what": self.what,
            "title": self.title,
            "panels": [p.to_json() for p in self.panels],
            "notes": self.notes,
            "legend": self.legend,
        }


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
