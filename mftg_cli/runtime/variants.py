"""The variants of a parameter study (``mftg sweep``): options parsed, values written into the
game file's text.

``--set KEY=VALUES`` names a number of the game file by its dotted path (``rho``,
``blue.initial.x1``, ``define.c``, ...); VALUES is a comma list or ``START:STOP:COUNT``. A
variant's text is the file with each swept value replaced at the character positions PyYAML
records for its scalar, so comments, layout and every other byte stay as written (tested
against a plain dict update of the loaded data on every shipped game). Nothing is solved or
written here: :func:`plan_sweep` returns the variants, :mod:`mftg_cli.runtime.sweep` runs them.

A swept sub-population share (``blue.populations.fast.share``) changes the dynamics only where an
expression reads it by its name (``share_blue_fast``, docs/game-format.md); the plan's ``notes``
say so for each swept share that no kernel or reward expression reads.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ..errors import GameError, UserError
from ..game.compile import constants_read
from ..game.schema import share_name
from ..game.yamlload import _Loader, read_text
from ..lists import split_items

Number = int | float

#: Variants a sweep may have without ``--yes``, and at all.
MAX_VARIANTS = 10_000
HARD_MAX_VARIANTS = 1_000_000
#: Significant digits of range values, so ``0.2:0.8:4`` gives 0.6, not 0.6000000000000001.
RANGE_DIGITS = 12
#: Longest file stem built from the values; longer ones become ``v<index>-<hash>``.
MAX_STEM = 200

_NUMBER = re.compile(r"^[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?$")
_INTEGER = re.compile(r"^[-+]?[0-9]+$")
_NUMERIC_TAGS = ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")
_STR_TAG = "tag:yaml.org,2002:str"
#: A ``--set`` key of a sub-population's share: team, sub-population
_SHARE_KEY = re.compile(r"^(blue|red)\.populations\.([^.]+)\.share$")


# ---------------------------------------------------------------------------------------------
# parsing the options


def parse_number(text: str, where: str) -> Number:
    """``3`` -> int, ``0.4`` / ``1e-3`` -> float; anything else a UserError naming ``where``
    and the text typed (``1e400`` is not a finite number, though float() would make it inf)."""
    t = text.strip()
    if not _NUMBER.match(t):
        raise UserError(f"{where}: {t!r} is not a number")
    if _INTEGER.match(t):
        if len(t.lstrip("+-")) > 300:  # beyond any float: math and YAML would overflow on it
            raise UserError(f"{where}: {t[:20]}... ({len(t)} characters) is too large a number")
        return int(t)
    v = float(t)
    if not math.isfinite(v):
        raise UserError(f"{where}: {t!r} is not a finite number (too large for a float)")
    return v


def parse_values(text: str, where: str, unique: bool = True) -> list[Number]:
    """A comma list ``0.2,0.4`` or an inclusive range ``START:STOP:COUNT`` (evenly spaced).

    Range values are integers when START and STOP are integers and the step is one too; else
    floats rounded to :data:`RANGE_DIGITS` significant digits. Repeated values are refused
    unless not ``unique`` (``--zip``: a list paired element by element may repeat a value).
    """
    t = text.strip()
    if not t:
        raise UserError(f"{where}: no values (give a comma list like 0.2,0.4 or START:STOP:COUNT)")
    if ":" in t:
        parts = t.split(":")
        if len(parts) != 3:
            raise UserError(f"{where}: a range is START:STOP:COUNT (three parts), not {t!r}")
        start, stop = (parse_number(p, f"{where}: range {t!r}") for p in parts[:2])
        if not _INTEGER.match(parts[2].strip()):
            raise UserError(f"{where}: range {t!r}: COUNT must be an integer, not {parts[2]!r}")
        count = int(parts[2])
        if count < 1:
            raise UserError(f"{where}: range {t!r}: COUNT must be at least 1, not {count}")
        if count > HARD_MAX_VARIANTS:
            raise UserError(f"{where}: range {t!r}: COUNT must be at most {HARD_MAX_VARIANTS:,}")
        if count == 1:
            values: list[Number] = [start]
        elif isinstance(start, int) and isinstance(stop, int) and (stop - start) % (count - 1) == 0:
            step = (stop - start) // (count - 1)
            values = [start + i * step for i in range(count)]
        else:
            a, b = float(start), float(stop)
            values = [
                float(f"{a + i * (b - a) / (count - 1):.{RANGE_DIGITS}g}") for i in range(count - 1)
            ] + [b]
    else:
        values = [parse_number(s, where) for s in split_items(t, where)]
    seen: set[float] = set()
    for v in values:
        if not math.isfinite(v):
            raise UserError(f"{where}: {v!r} is not a finite number")
        if unique and v in seen:
            raise UserError(f"{where}: the value {v!r} is repeated")
        seen.add(v)
    return values


def parse_resolutions(text: str | None, option: str, unique: bool = True) -> list[int] | None:
    """``25,50,100`` or ``START:STOP:COUNT``: positive integers (repeats: as
    :func:`parse_values`)."""
    if text is None:
        return None
    values = parse_values(text, option, unique)
    for v in values:
        if not isinstance(v, int) or v < 1:
            raise UserError(f"{option}: {v!r} is not a positive integer")
    return [int(v) for v in values]


@dataclass(frozen=True)
class Place:
    """Where a swept number sits in the game file's text: characters ``start:end``."""

    key: str
    start: int
    end: int
    was_text: bool  # a define written as an expression string


def _compose(text: str, path: str) -> yaml.Node:
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
    except yaml.YAMLError as e:
        raise UserError(f"{path}: not valid YAML ({' '.join(str(e).split())})") from None
    finally:
        loader.dispose()
    if not isinstance(node, yaml.MappingNode):
        raise UserError(f"{path}: the top level is not a mapping of keys (not a game file)")
    return node


def _scalar_ids(node: yaml.Node, counts: dict[int, int]) -> None:
    """How often each node object occurs (an alias repeats its anchor's node)."""
    counts[id(node)] = counts.get(id(node), 0) + 1
    if counts[id(node)] > 1:
        return
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            _scalar_ids(k, counts)
            _scalar_ids(v, counts)
    elif isinstance(node, yaml.SequenceNode):
        for v in node.value:
            _scalar_ids(v, counts)


def locate(root: yaml.Node, key: str, path: str, option: str = "--set") -> Place:
    """The scalar at dotted ``key`` (``rho``, ``define.c``, ``blue.initial.x1``, ...).

    It must exist and be a number, except a ``define`` entry, which may be an expression (the
    sweep replaces it by a constant). Mapping keys match by their text (``reward.2``).
    """
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise UserError(f"{option} {key}=...: a key is a dotted path like rho or blue.initial.x1")
    node = root
    for i, part in enumerate(parts):
        here = ".".join(parts[:i]) or "the top level"
        if not isinstance(node, yaml.MappingNode):
            raise UserError(f"{option} {key}: {here} in {path} is not a mapping (no key {part!r})")
        found = [v for k, v in node.value if isinstance(k, yaml.ScalarNode) and k.value == part]
        if not found:
            have = ", ".join(k.value for k, _ in node.value if isinstance(k, yaml.ScalarNode))
            hint = ""
            if i == 1 and _has_population(node, part):  # blue.fast.share for a sub-population
                hint = f"; write {'.'.join([parts[0], 'populations', *parts[1:]])}"
            raise UserError(
                f"{option} {key}: unknown key: {here} of {path} has no {part!r} (it has {have})"
                + hint
            )
        node = found[0]
    if not isinstance(node, yaml.ScalarNode):
        kind = "a mapping" if isinstance(node, yaml.MappingNode) else "a list"
        raise UserError(f"{option} {key}: is {kind} in {path}, not a number")
    is_define = len(parts) == 2 and parts[0] == "define"
    if node.tag not in _NUMERIC_TAGS and not (is_define and node.tag == _STR_TAG):
        raise UserError(
            f"{option} {key}: is not a number in {path} (it is {node.value!r}); only numbers "
            "(and define entries) can be swept"
        )
    counts: dict[int, int] = {}
    _scalar_ids(root, counts)
    if counts[id(node)] > 1:
        raise UserError(
            f"{option} {key}: is a YAML anchor used elsewhere in {path} (*alias); write the "
            "value out to sweep it"
        )
    return Place(key, node.start_mark.index, node.end_mark.index, node.tag == _STR_TAG)


def _has_population(team: yaml.MappingNode, name: str) -> bool:
    """Whether a team's node has ``populations:`` with a sub-population ``name``."""
    pops = [v for k, v in team.value if isinstance(k, yaml.ScalarNode) and k.value == "populations"]
    return (
        bool(pops)
        and isinstance(pops[0], yaml.MappingNode)
        and any(isinstance(k, yaml.ScalarNode) and k.value == name for k, _ in pops[0].value)
    )


def format_value(v: Number) -> str:
    """The text of a value in YAML and in file names: ``3``, ``0.4``, ``1e-05`` (exact)."""
    return str(v) if isinstance(v, int) else repr(float(v))


def substitute(text: str, places: Sequence[Place], values: Sequence[Number]) -> str:
    """``text`` with each place's scalar replaced by its value (trailing whitespace kept)."""
    out = text
    for place, v in sorted(zip(places, values, strict=True), key=lambda pv: -pv[0].start):
        old = out[place.start : place.end]
        tail = old[len(old.rstrip()) :]
        out = out[: place.start] + format_value(v) + tail + out[place.end :]
    return out


def value_at(text: str, key: str) -> object:
    """The value at dotted ``key`` of a YAML text (for checking a substitution)."""
    loader = _Loader(text)
    try:
        data: Any = loader.get_single_data()
    finally:
        loader.dispose()
    for part in key.split("."):
        data = next(v for k, v in data.items() if str(k) == part)
    return data


# ---------------------------------------------------------------------------------------------
# the plan


@dataclass(frozen=True)
class Axis:
    """One swept dimension: a ``--set`` key or a resolution option, with its values."""

    name: str  # the KEY, or "resolution" / "blue_resolution" / "red_resolution"
    option: str  # for messages: "--set rho", "--resolution"
    values: tuple[Number, ...]


@dataclass(frozen=True)
class Variant:
    index: int
    values: dict[str, Number]  # the --set keys, in the order given
    resolution: int | None
    blue_resolution: int | None
    red_resolution: int | None
    text: str
    game_file: Path
    output: Path


@dataclass
class SweepPlan:
    game_path: Path
    name: str
    axes: list[Axis]
    keys: list[str]
    variants: list[Variant]
    output_dir: Path
    prepared: bool = False  # the folder and the variant files exist (prepare_output)
    lock: object | None = None  # the folder's lock while this sweep holds it (runtime.sweep)
    #: said before the sweep runs (on stderr by the CLI): swept shares no expression reads
    notes: list[str] = field(default_factory=list)


def parse_sets(sets: Iterable[str], unique: bool = True) -> list[tuple[str, list[Number]]]:
    """``["rho=0.2,0.4", "define.c=0:1:3"]`` -> ``[(key, values), ...]``; a key given twice is
    refused, and a repeated value unless not ``unique`` (as :func:`parse_values`)."""
    out: list[tuple[str, list[Number]]] = []
    for s in sets:
        key, eq, vals = s.partition("=")
        key = key.strip()
        if not eq or not key:
            raise UserError(f"--set {s}: write KEY=VALUES (e.g. rho=0.2,0.4 or rho=0.1:0.9:9)")
        if key in [k for k, _ in out]:
            raise UserError(f"--set {key}: the key is given twice")
        out.append((key, parse_values(vals, f"--set {key}", unique)))
    return out


def _game_name(text: str, path: Path) -> str:
    try:
        loader = _Loader(text)
        try:
            data = loader.get_single_data()
        finally:
            loader.dispose()
    except yaml.YAMLError:
        data = None
    name = data.get("name") if isinstance(data, dict) else None
    if isinstance(name, str) and re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        return name
    return re.sub(r"[^A-Za-z0-9_.-]", "_", path.stem) or "game"


def _stem(name: str, index: int, values: dict[str, Number], rb: int | None, rr: int | None) -> str:
    parts = [f"{k}={format_value(v)}" for k, v in values.items()]
    if rb is not None or rr is not None:
        b = "" if rb is None else str(rb)
        r = "" if rr is None else str(rr)
        parts.append(f"r{b}" if rb == rr else f"r{b}-{r}")
    stem = "_".join(parts) or name
    if len(stem) > MAX_STEM or stem.startswith("."):
        stem = f"v{index:06d}-{hashlib.sha256(stem.encode()).hexdigest()[:12]}"
    return stem


def _zip_axes(axes: list[Axis]) -> list[Axis]:
    """``--zip``: every list of the same length, a list of one value repeated to it."""
    longest = max((len(a.values) for a in axes), default=1)
    if any(len(a.values) not in (1, longest) for a in axes):
        lengths = ", ".join(f"{a.option}: {len(a.values)}" for a in axes)
        raise UserError(f"--zip: every list needs the same length, or one value ({lengths})")
    return [a if len(a.values) == longest else Axis(a.name, a.option, a.values * longest)
            for a in axes]  # fmt: skip


def _distinct_combos(axes: list[Axis]) -> list[tuple[Number, ...]]:
    """The zipped combinations; one that repeats an earlier one is refused (the two would be
    one variant, written to one file)."""
    seen: dict[tuple[Number, ...], int] = {}
    combos = list(zip(*(a.values for a in axes), strict=True))
    for i, combo in enumerate(combos):
        if combo in seen:
            what = ", ".join(f"{a.option} {format_value(v)}" for a, v in zip(axes, combo,
                                                                              strict=True))
            raise UserError(f"--zip: variant {i + 1} ({what}) repeats variant {seen[combo] + 1}")
        seen[combo] = i
    return combos


def plan_sweep(
    game_path: Path,
    sets: Sequence[str] = (),
    resolution: str | None = None,
    blue_resolution: str | None = None,
    red_resolution: str | None = None,
    zip_axes: bool = False,
    output: Path | None = None,
    yes: bool = False,
) -> SweepPlan:
    """Parse the options and build every variant's text (nothing is solved or written)."""
    game_path = Path(game_path)
    # Read once, through the game format's reader (size limit, FIFOs refused, /dev/stdin
    # works): every variant is built from, and solved from, this text.
    text = read_text(game_path, "game file")
    if resolution is not None and (blue_resolution is not None or red_resolution is not None):
        raise UserError("--resolution: give either --resolution or --blue-/--red-resolution")
    # --zip pairs lists element by element: a list may repeat a value (rho 0.3 at -r 10 and 20),
    # and a list of one value goes with every element of the others
    pairs = parse_sets(sets, unique=not zip_axes)
    root = _compose(text, str(game_path))
    places = [locate(root, key, str(game_path)) for key, _ in pairs]
    axes = [Axis(k, f"--set {k}", tuple(v)) for k, v in pairs]
    for name, opt, spec in (
        ("resolution", "--resolution", resolution),
        ("blue_resolution", "--blue-resolution", blue_resolution),
        ("red_resolution", "--red-resolution", red_resolution),
    ):
        res = parse_resolutions(spec, opt, unique=not zip_axes)
        if res is not None:
            axes.append(Axis(name, opt, tuple(res)))
    sizes = [len(a.values) for a in axes]
    if zip_axes:
        axes = _zip_axes(axes)
        sizes = [len(a.values) for a in axes]
    count = (sizes[0] if sizes else 1) if zip_axes else math.prod(sizes)
    if count > HARD_MAX_VARIANTS:
        raise UserError(
            f"--set: {count:,} variants; at most {HARD_MAX_VARIANTS:,} (even with --yes)"
        )
    if count > MAX_VARIANTS and not yes:
        opts = "/".join(dict.fromkeys(a.option.split(" ")[0] for a in axes))
        raise UserError(
            f"{opts}: {count:,} variants (more than {MAX_VARIANTS:,}); pass --yes to run them all"
        )
    name = _game_name(text, game_path)
    out_dir = Path(output) if output is not None else Path("results") / f"sweep-{name}"
    combos: Iterable[tuple[Number, ...]] = (
        zip(*(a.values for a in axes), strict=True)
        if zip_axes
        else itertools.product(*(a.values for a in axes))
    )
    if zip_axes:
        combos = _distinct_combos(axes)
    n_set = len(pairs)
    variants: list[Variant] = []
    for index, combo in enumerate(combos):
        values = dict(zip((k for k, _ in pairs), combo[:n_set], strict=True))
        chosen: dict[str, int | None] = dict.fromkeys(
            ("resolution", "blue_resolution", "red_resolution")
        )
        for a, v in zip(axes[n_set:], combo[n_set:], strict=True):
            chosen[a.name] = int(v)
        r, b, rd = chosen["resolution"], chosen["blue_resolution"], chosen["red_resolution"]
        rb, rr = (r, r) if r is not None else (b, rd)
        vtext = substitute(text, places, list(combo[:n_set]))
        stem = _stem(name, index, values, rb, rr)
        game_file, result = out_dir / f"{stem}.yaml", out_dir / f"{stem}.h5"
        variants.append(Variant(index, values, r, b, rd, vtext, game_file, result))
    notes = share_notes(text, str(game_path), [k for k, _ in pairs])
    return SweepPlan(game_path, name, axes, [k for k, _ in pairs], variants, out_dir,
                     notes=notes)  # fmt: skip


def share_notes(text: str, path: str, keys: Sequence[str]) -> list[str]:
    """One note per swept share (``blue.populations.fast.share``) that no kernel or reward
    expression of the game reads (as ``share_blue_fast``): its variants then solve to the same
    values, and only the sizes finite populations are split into differ. A game that does not
    compile gives no notes (each variant reports its problems when it runs)."""
    swept = [(k, m) for k in keys if (m := _SHARE_KEY.match(k)) is not None]
    if not swept:
        return []
    try:
        read = constants_read(text, path)
    except GameError:
        return []
    notes = []
    for key, m in swept:
        name = share_name(m.group(1), m.group(2))
        if name not in read:
            notes.append(
                f"--set {key}: no kernel or reward expression reads {name}, so every value "
                "gives the same dynamics and the same solved values; only the sizes a finite "
                f"population is split into change (write {name} where the game uses the "
                "share)"
            )
    return notes
