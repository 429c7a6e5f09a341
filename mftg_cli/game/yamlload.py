"""YAML loading that remembers where every key and list item sits in the file.

Every problem in a game file is reported as one line ``FILE:LINE: key.path: message``. To get
``LINE`` the loader builds :class:`LineMap` / :class:`LineList` (a ``dict`` / ``list`` that also
records the 1-based line of each key or item) instead of plain containers, and :class:`Source`
turns a key path such as ``("blue", "kernel", "x1", "u2", "x2")`` into ``FILE:LINE: blue.kernel.
x1.u2.x2``.

Two deliberate departures from PyYAML's YAML 1.1 defaults, both closer to YAML 1.2 and neither
changing the meaning of a file written to the format page (no field of the format is boolean):

- only ``true``/``false`` are booleans, so a state named ``on``, ``no`` or ``y`` stays a string;
- ``1e-3`` is a number (YAML 1.1 needs a dot in a float), so ``rho: 4e-1`` works.

Duplicate keys are problems (YAML says they are errors; PyYAML would silently keep the last),
because a repeated state or action must not quietly replace an earlier one.
"""

from __future__ import annotations

import os
import re
import select
import stat
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ..errors import GameError

#: A place in the document: mapping keys (str, or int for reward time steps) and list indices.
KeyPath = tuple[Any, ...]

_BOOL = "tag:yaml.org,2002:bool"
_FLOAT = "tag:yaml.org,2002:float"


class LineMap(dict[Any, Any]):
    """A YAML mapping: ``line`` of its first key, ``key_lines[key]`` for each key (1-based)."""

    line: int
    key_lines: dict[Any, int]
    duplicates: list[tuple[Any, int, int]]  # (key, line, line of the first occurrence)


class LineList(list[Any]):
    """A YAML sequence: ``line`` of its start and ``item_lines[i]`` for each item (1-based)."""

    line: int
    item_lines: list[int]


class _Loader(yaml.SafeLoader):
    """SafeLoader building LineMap/LineList, with YAML 1.2 booleans and exponent floats."""


_Loader.yaml_implicit_resolvers = {
    ch: [r for r in resolvers if r[0] != _BOOL]
    for ch, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver(
    _BOOL, re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF")
)
_Loader.add_implicit_resolver(
    _FLOAT,
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _construct_map(loader: _Loader, node: yaml.MappingNode) -> Any:
    data = LineMap()
    data.line = node.start_mark.line + 1
    data.key_lines = {}
    data.duplicates = []
    yield data
    loader.flatten_mapping(node)
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        line = key_node.start_mark.line + 1
        if not isinstance(key, Hashable):
            raise yaml.constructor.ConstructorError(
                None, None, "a key must be a name or a number", key_node.start_mark
            )
        value = loader.construct_object(value_node, deep=True)
        if key in data:
            # Keep the first value: the duplicate is reported, and the first is what a reader
            # scanning from the top would take as the definition.
            data.duplicates.append((key, line, data.key_lines[key]))
            continue
        data.key_lines[key] = line
        data[key] = value


def _construct_seq(loader: _Loader, node: yaml.SequenceNode) -> Any:
    data = LineList()
    data.line = node.start_mark.line + 1
    data.item_lines = [item.start_mark.line + 1 for item in node.value]
    yield data
    data.extend(loader.construct_sequence(node, deep=True))


_Loader.add_constructor("tag:yaml.org,2002:map", _construct_map)
_Loader.add_constructor("tag:yaml.org,2002:seq", _construct_seq)


@dataclass
class Source:
    """A loaded game file: its name (for messages), full text and the line-aware data."""

    path: str
    text: str
    data: LineMap
    problems: list[str] = field(default_factory=list)

    def line(self, loc: Sequence[Any]) -> int:
        """The line of the deepest key of ``loc`` present in the file (the parent's if missing)."""
        line: int = self.data.line
        node: Any = self.data
        for key in loc:
            if isinstance(node, LineMap):
                k = _match_key(node, key)
                if k is _MISSING:
                    break
                line, node = node.key_lines[k], node[k]
            elif isinstance(node, LineList) and isinstance(key, int) and 0 <= key < len(node):
                line, node = node.item_lines[key], node[key]
            else:
                break
        return line

    def where(self, loc: Sequence[Any], line: int | None = None) -> str:
        """``FILE:LINE: key.path`` (``FILE:LINE`` alone for the top level)."""
        head = f"{self.path}:{self.line(loc) if line is None else line}"
        return f"{head}: {self.format_path(loc)}" if loc else head

    def problem(self, loc: Sequence[Any], message: str, line: int | None = None) -> str:
        """One complete problem line: ``FILE:LINE: key.path: message``."""
        return f"{self.where(loc, line)}: {message}"

    def format_path(self, loc: Sequence[Any]) -> str:
        """``("blue", "states", 1)`` -> ``blue.states[1]``; mapping keys are joined with dots."""
        out = ""
        node: Any = self.data
        for key in loc:
            if isinstance(node, LineList) and isinstance(key, int):
                out += f"[{key}]"
                node = node[key] if 0 <= key < len(node) else None
                continue
            k = _match_key(node, key) if isinstance(node, dict) else _MISSING
            # A YAML null key (``~:``) is shown as YAML writes it, not as Python's None.
            out += ("." if out else "") + ("null" if k is None else str(key))
            node = node[k] if k is not _MISSING else None
        return out

    def is_map(self, loc: Sequence[Any]) -> bool:
        """Whether the value at ``loc`` was written as a YAML mapping."""
        node: Any = self.data
        for key in loc:
            k = _match_key(node, key) if isinstance(node, dict) else _MISSING
            if k is _MISSING:
                return False
            node = node[k]
        return isinstance(node, dict)


_MISSING = object()


def _match_key(node: dict[Any, Any], key: Any) -> Any:
    """The key of ``node`` that ``key`` names, else :data:`_MISSING` (a key may be None)."""
    try:
        if key in node:
            return key
    except TypeError:  # an unhashable key path element
        return _MISSING
    # Pydantic reports some keys as str; the file may hold them as int (reward time steps) or
    # as YAML null (reported as 'None').
    for k in node:
        if str(k) == str(key):
            return k
    return _MISSING


#: Largest game or policy file read (bytes). Real files are kilobytes; the limit keeps
#: ``/dev/zero`` or a huge file from being read into memory before any check.
MAX_FILE_BYTES = 16 * 1024**2
#: Seconds a pipe or FIFO may go without delivering a byte (or its end) before it is refused:
#: ``cat game.yaml | mftg solve /dev/stdin`` delivers at once; a FIFO that a writer holds open
#: without writing must not hang the command.
PIPE_IDLE_SECONDS = 10.0


#: what each pipe or FIFO read by this process delivered, by (path, inode)
_PIPED: dict[tuple[str, int], bytes] = {}


def read_text(path: str | Path, what: str) -> str:
    """The UTF-8 text of a game or policy file (``what`` names it in messages), at most
    :data:`MAX_FILE_BYTES` read, and read once (so ``/dev/stdin`` works wherever a file does).
    Every problem is a :class:`GameError` naming the file.

    The file is opened without blocking: a FIFO nobody writes to is refused at once instead of
    waiting for a writer for ever, and a pipe or FIFO is read with :data:`PIPE_IDLE_SECONDS`
    as the longest wait for its next bytes. Devices are read like files, up to the limit
    (``/dev/zero`` is refused by its size)."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise GameError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise GameError(f"{p}: is a directory, not a {what}") from None
    except OSError as e:
        raise GameError(f"{p}: cannot read: {e.strerror or e}") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise GameError(f"{p}: is a directory, not a {what}")
        if stat.S_ISFIFO(mode) or stat.S_ISSOCK(mode):
            # a pipe delivers its bytes once: a second reader in this process (a command that
            # first asks which kind of game the file holds) gets what the first one read
            key = (str(p), os.fstat(fd).st_ino)
            if key not in _PIPED:
                _PIPED[key] = _read_pipe(fd, p, what)
            raw = _PIPED[key]
        else:
            os.set_blocking(fd, True)  # a terminal (or another device) is read as usual
            with os.fdopen(fd, "rb", closefd=False) as f:
                raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise GameError(f"{p}: cannot read: {e.strerror or e}") from None
    finally:
        os.close(fd)
    if len(raw) > MAX_FILE_BYTES:
        raise GameError(f"{p}: larger than {MAX_FILE_BYTES // 1024**2} MiB, too large for a {what}")
    if b"\0" in raw:
        line = raw[: raw.index(b"\0")].count(b"\n") + 1
        raise GameError(f"{p}:{line}: not a {what}: holds a NUL byte (binary data?)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise GameError(f"{p}:{line}: not UTF-8 text (byte {e.start})") from None


def _read_pipe(fd: int, p: Path, what: str) -> bytes:
    """Everything a pipe or FIFO delivers until its end, at most ``MAX_FILE_BYTES + 1``
    bytes; refused when nothing is written to it (no writer, or none for a while)."""
    chunks: list[bytes] = []
    size = 0
    while size <= MAX_FILE_BYTES:
        try:
            chunk = os.read(fd, min(1 << 16, MAX_FILE_BYTES + 1 - size))
        except BlockingIOError:  # a writer holds it open: wait for its next bytes
            ready, _, _ = select.select([fd], [], [], PIPE_IDLE_SECONDS)
            if not ready:
                raise GameError(
                    f"{p}: a pipe or FIFO that delivered nothing for {PIPE_IDLE_SECONDS:g} s; "
                    f"give the {what} as a regular file"
                ) from None
            continue
        if not chunk:
            break
        chunks.append(chunk)
        size += len(chunk)
    if not chunks:
        raise GameError(
            f"{p}: a FIFO (named pipe) or pipe with nothing written to it; give the {what} as "
            "a regular file"
        )
    return b"".join(chunks)


def load_yaml(text: str, path: str) -> Any:
    """Parse one YAML document with the game format's grammar (YAML 1.2 booleans, ``1e-3``
    numbers, :class:`LineMap`/:class:`LineList` containers) and the same limits (nesting,
    alias expansion, self-referring aliases, integer length). Errors are one-line GameErrors;
    an empty document is None."""
    loader: _Loader | None = None
    try:
        loader = _Loader(text)  # a SafeLoader: no arbitrary objects
        node = loader.get_single_node()
        if node is not None:
            _check_nodes(node, path)
        data = loader.construct_document(node) if node is not None else None
    except RecursionError:
        raise GameError(f"{path}:1: YAML error: nested too deeply") from None
    except yaml.reader.ReaderError as e:
        line = text[: e.position].count("\n") + 1 if isinstance(e.position, int) else 1
        ch = e.character
        code = ch if isinstance(ch, int) else ord(ch) if isinstance(ch, str) and len(ch) == 1 else 0
        what = f"character U+{code:04X} is not allowed in YAML ({e.reason})"
        raise GameError(f"{path}:{line}: YAML error: {what}") from None
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = mark.line + 1 if mark else 1
        col = f" (column {mark.column + 1})" if mark else ""
        what = e.problem or e.context or "invalid YAML"
        raise GameError(f"{path}:{line}: YAML syntax error: {what}{col}") from None
    except yaml.YAMLError as e:
        raise GameError(f"{path}:1: YAML error: {' '.join(str(e).split())}") from None
    except ValueError as e:  # a value PyYAML cannot convert
        raise GameError(f"{path}:1: YAML error: {' '.join(str(e).split())}") from None
    finally:
        if loader is not None:
            loader.dispose()
    return data


def load_source(text: str, path: str) -> Source:
    """Parse ``text``; a syntax error, an empty file or a non-mapping top level is a GameError.

    Duplicate keys do not stop loading: they are collected in ``Source.problems`` so they are
    reported together with the schema's problems.
    """
    data = load_yaml(text, path)
    if data is None:
        raise GameError(f"{path}:1: the file is empty (a game is a mapping: docs/game-format.md)")
    if not isinstance(data, LineMap):
        raise GameError(
            f"{path}:1: the top level must be a mapping of keys (name, horizon, rho, blue, red, "
            f"reward, ...), not a {type(data).__name__}"
        )
    src = Source(path=path, text=text, data=data)
    src.problems = [
        src.problem([*loc, key], f"duplicate key (first given at line {first})", line)
        for loc, key, line, first in duplicates(data)
    ]
    return src


#: Most values a file may hold once YAML aliases (``*name``) are expanded: a few aliases nested
#: in each other can otherwise stand for billions of values ("billion laughs").
MAX_NODES = 1_000_000
#: Longest integer literal (Python refuses to convert longer ones: 4300 digits).
MAX_DIGITS = 4000
_INT = "tag:yaml.org,2002:int"


def _check_nodes(root: yaml.Node, path: str) -> None:
    """Refuse documents whose alias expansion is too large, aliases that refer to themselves
    (``&a [*a]``: an infinite value), and over-long integers (with their line). Expanded sizes
    are counted per distinct node, so this is linear in the file."""
    size: dict[int, int] = {}
    open_: set[int] = set()  # nodes whose children are being visited: a cycle returns to one
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        if id(node) in size:
            continue
        if not done and id(node) in open_:
            line = node.start_mark.line + 1
            raise GameError(
                f"{path}:{line}: YAML error: an alias (*name) refers to the value that contains "
                "it, so the value would be infinite"
            )
        if isinstance(node, yaml.ScalarNode):
            if node.tag == _INT and len(node.value) > MAX_DIGITS:
                line = node.start_mark.line + 1
                raise GameError(
                    f"{path}:{line}: YAML error: a number with {len(node.value)} digits "
                    f"(at most {MAX_DIGITS})"
                )
            size[id(node)] = 1
            continue
        children: list[yaml.Node] = (
            [n for pair in node.value for n in pair]
            if isinstance(node, yaml.MappingNode)
            else list(node.value)
        )
        if done:
            open_.discard(id(node))
            total = 1 + sum(size.get(id(c), 1) for c in children)
            if total > MAX_NODES:
                line = node.start_mark.line + 1
                raise GameError(
                    f"{path}:{line}: YAML error: more than {MAX_NODES:,} values once aliases "
                    "(*name) are expanded"
                )
            size[id(node)] = total
            continue
        open_.add(id(node))
        stack.append((node, True))
        stack += [(c, False) for c in children if id(c) not in size]


def duplicates(node: Any, loc: KeyPath = ()) -> list[tuple[KeyPath, Any, int, int]]:
    """``(key path of the mapping, key, line, line of the first occurrence)`` per repeated key."""
    out: list[tuple[KeyPath, Any, int, int]] = []
    if isinstance(node, LineMap):
        out += [(loc, k, line, first) for k, line, first in node.duplicates]
        for k, v in node.items():
            out += duplicates(v, (*loc, k))
    elif isinstance(node, LineList):
        for i, v in enumerate(node):
            out += duplicates(v, (*loc, i))
    return out


def show_value(v: object) -> str:
    """A value written in a game file as a message shows it after ``got``: ``nothing``, ``a
    mapping``, ``a list``, or its repr cut to 40 characters."""
    if v is None:
        return "nothing"
    if isinstance(v, Mapping):
        return "a mapping"
    if isinstance(v, list | tuple):
        return "a list"
    text = repr(v)
    return text if len(text) <= 40 else text[:40] + "..."
