"""Tables the commands print, rendered for where stdout goes (issue 19, item 4).

On a terminal a table is a rich table: a cell may stack its parts on lines of their own (a value
over its standard error) and bold marks a cell. Anywhere else (a file, a pipe, a notebook's
captured output) the table is plain aligned text: every cell on one line, every number whole,
no width limit and no markup, so that ``mftg gap ... | grep`` and ``> table.txt`` see the same
numbers as the terminal; bold becomes a trailing ``*``. Each table's data is also in the
command's ``--json`` (and ``gap --csv``).

:func:`num` formats numbers without a negative zero: ``-0.000000`` is never printed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

from rich.console import Console

if TYPE_CHECKING:
    from ..game.compiled import Team


def num(value: float, spec: str) -> str:
    """``format(value, spec)``, with a negative number that rounds to zero shown as zero."""
    text = format(value, spec)
    if text.startswith("-") and float(text) == 0.0:
        return text[1:]
    return text


def by_population(
    items: Sequence[str], populations: Sequence[dict[str, object]] | None, sep: str = ", "
) -> str:
    """One text per state joined by ``sep``; for a team of sub-populations (``populations``:
    ``[{name, states, ...}]`` in the order written, as the ``--json`` of every command lists
    them) grouped by sub-population and named, ``fast: a, b; slow: c, d``, so that a block mean
    field (each block sums to 1) is never read as one distribution."""
    if not populations:
        return sep.join(items)
    parts, k = [], 0
    for p in populations:
        states = p["states"]
        assert isinstance(states, list)
        parts.append(f"{p['name']}: {sep.join(items[k : k + len(states)])}")
        k += len(states)
    return "; ".join(parts)


def mean_field_text(values: Sequence[float], team: Team, fmt: Callable[[float], str]) -> str:
    """``[0.96, 0.04]`` (each number through ``fmt``); a team of sub-populations block by
    block, each named: ``{fast: [0.96, 0.04], slow: [0.96, 0.04]}``."""
    xs = [fmt(float(x)) for x in values]
    if not team.written_populations:
        return "[" + ", ".join(xs) + "]"
    blocks = (f"{p.name}: [{', '.join(xs[p.states])}]" for p in team.populations)
    return "{" + ", ".join(blocks) + "}"


@dataclass
class Cell:
    """One cell: its ``parts`` (one line each on a terminal, joined by a space elsewhere)."""

    parts: list[str]
    bold: bool = False

    def line(self) -> str:
        return " ".join(p for p in self.parts if p) + ("*" if self.bold else "")


@dataclass
class TextTable:
    """A table: ``columns`` (header, justification), ``rows`` of cells, optional title and
    caption lines (printed below the table)."""

    columns: list[tuple[str, Literal["left", "right"]]]
    rows: list[list[Cell]] = field(default_factory=list)
    title: str | None = None
    caption: list[str] = field(default_factory=list)
    show_header: bool = True

    def add_row(self, *cells: str | list[str] | Cell) -> None:
        row = []
        for c in cells:
            if isinstance(c, Cell):
                row.append(c)
            elif isinstance(c, str):
                row.append(Cell([c]))
            else:
                row.append(Cell(list(c)))
        if len(row) != len(self.columns):
            raise ValueError(f"{len(row)} cells for {len(self.columns)} columns")
        self.rows.append(row)

    def plain(self) -> str:
        """The table as aligned text, one line per row."""
        cells = [[c.line() for c in row] for row in self.rows]
        heads = [h for h, _ in self.columns]
        widths = [
            max([len(heads[i]) if self.show_header else 0, *(len(r[i]) for r in cells)])
            for i in range(len(heads))
        ]

        def line(values: list[str]) -> str:
            out = [
                v.rjust(w) if just == "right" else v.ljust(w)
                for v, w, (_, just) in zip(values, widths, self.columns, strict=True)
            ]
            return "  ".join(out).rstrip()

        lines = [] if self.title is None else [self.title]
        if self.show_header:
            lines += [line(heads), "  ".join("-" * w for w in widths)]
        lines += [line(r) for r in cells]
        lines += self.caption
        return "\n".join(lines)

    def rich(self) -> object:
        from rich import box
        from rich.markup import escape
        from rich.table import Table

        t = Table(
            title=None if self.title is None else escape(self.title),
            box=box.SIMPLE_HEAD,
            pad_edge=False,
            show_header=self.show_header,
        )
        for head, just in self.columns:
            t.add_column(escape(head), justify=just)
        for row in self.rows:
            t.add_row(*(
                f"[bold]{escape(chr(10).join(c.parts))}[/bold]" if c.bold
                else escape("\n".join(c.parts))
                for c in row
            ))  # fmt: skip
        if self.caption:
            t.caption = escape("\n".join(self.caption))
        return t


def print_table(console: Console, table: TextTable) -> None:
    """Print ``table`` on ``console``: rich on a terminal, plain aligned text elsewhere."""
    if console.is_terminal:
        console.print(table.rich())
    else:
        console.print(table.plain(), markup=False, highlight=False, soft_wrap=True)
