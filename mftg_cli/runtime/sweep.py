"""Parameter studies (``mftg sweep``): a grid of variants of one game file, solved and tabulated.

A *variant* is the game file's text with some numbers replaced (``--set KEY=VALUES``), solved at
some resolution (``--resolution``), exactly as ``mftg solve`` would solve the edited file: each
variant's text is written beside its results file (``DIR/<stem>.yaml``) and solved by
:func:`mftg_cli.runtime.jobs.plan_solve` / :func:`~mftg_cli.runtime.jobs.run_solve` on that file,
so ``mftg solve DIR/<stem>.yaml -o X.h5`` reproduces ``DIR/<stem>.h5`` bit for bit (only the
creation time and the timings differ).

Values are substituted into the text at the character positions PyYAML records for each scalar,
so comments, layout and every other byte of the file stay as written.

Where work runs: in-process (``jobs = 1``), in a pool of local processes (``forkserver``; each
loads the numba kernels under the node-wide lock of
:func:`~mftg_cli.runtime.warmup.ensure_compiled` before its first task), or as tasks on a dask
cluster. On a cluster each task reads its variant file and writes its results file itself, so
the output folder must be on a file system the workers share with the client (the client checks
that every file it was told about is there).

No printing here: :func:`run_sweep` reports each finished variant through a callback.
"""

from __future__ import annotations

import itertools
import json
import math
import multiprocessing
import os
import re
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from ..errors import UserError
from ..game.yamlload import _Loader
from .outputs import write_atomic, write_csv

if TYPE_CHECKING:
    from distributed import Client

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


# ---------------------------------------------------------------------------------------------
# parsing the options


def parse_number(text: str, where: str) -> Number:
    """``3`` -> int, ``0.4`` / ``1e-3`` -> float; anything else a UserError naming ``where``."""
    t = text.strip()
    if not _NUMBER.match(t):
        raise UserError(f"{where}: {t!r} is not a number")
    return int(t) if _INTEGER.match(t) else float(t)


def parse_values(text: str, where: str) -> list[Number]:
    """A comma list ``0.2,0.4`` or an inclusive range ``START:STOP:COUNT`` (evenly spaced).

    Range values are integers when START and STOP are integers and the step is one too; else
    floats rounded to :data:`RANGE_DIGITS` significant digits. Repeated values are refused.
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
        items = t.split(",")
        if any(not s.strip() for s in items):
            raise UserError(f"{where}: an empty item in {t!r}")
        values = [parse_number(s, where) for s in items]
    seen: set[float] = set()
    for v in values:
        if not math.isfinite(v):
            raise UserError(f"{where}: {v!r} is not a finite number")
        if v in seen:
            raise UserError(f"{where}: the value {v!r} is repeated")
        seen.add(v)
    return values


def parse_resolutions(text: str | None, option: str) -> list[int] | None:
    """``25,50,100`` or ``START:STOP:COUNT``: positive integers."""
    if text is None:
        return None
    values = parse_values(text, option)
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
            raise UserError(
                f"{option} {key}: unknown key: {here} of {path} has no {part!r} (it has {have})"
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


def parse_sets(sets: Iterable[str]) -> list[tuple[str, list[Number]]]:
    """``["rho=0.2,0.4", "define.c=0:1:3"]`` -> ``[(key, values), ...]``; duplicates refused."""
    out: list[tuple[str, list[Number]]] = []
    for s in sets:
        key, eq, vals = s.partition("=")
        key = key.strip()
        if not eq or not key:
            raise UserError(f"--set {s}: write KEY=VALUES (e.g. rho=0.2,0.4 or rho=0.1:0.9:9)")
        if key in [k for k, _ in out]:
            raise UserError(f"--set {key}: the key is given twice")
        out.append((key, parse_values(vals, f"--set {key}")))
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
        import hashlib

        stem = f"v{index:06d}-{hashlib.sha256(stem.encode()).hexdigest()[:12]}"
    return stem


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
    try:
        text = game_path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise UserError(f"{game_path}: no such file") from None
    except IsADirectoryError:
        raise UserError(f"{game_path}: is a directory, not a game file") from None
    except OSError as e:
        raise UserError(f"{game_path}: cannot read: {e.strerror}") from None
    except UnicodeDecodeError as e:
        raise UserError(f"{game_path}: not UTF-8 text (byte {e.start})") from None
    if resolution is not None and (blue_resolution is not None or red_resolution is not None):
        raise UserError("--resolution: give either --resolution or --blue-/--red-resolution")
    pairs = parse_sets(sets)
    root = _compose(text, str(game_path))
    places = [locate(root, key, str(game_path)) for key, _ in pairs]
    axes = [Axis(k, f"--set {k}", tuple(v)) for k, v in pairs]
    for name, opt, spec in (
        ("resolution", "--resolution", resolution),
        ("blue_resolution", "--blue-resolution", blue_resolution),
        ("red_resolution", "--red-resolution", red_resolution),
    ):
        res = parse_resolutions(spec, opt)
        if res is not None:
            axes.append(Axis(name, opt, tuple(res)))
    sizes = [len(a.values) for a in axes]
    if zip_axes and len(set(sizes)) > 1:
        lengths = ", ".join(f"{a.option}: {len(a.values)}" for a in axes)
        raise UserError(f"--zip: every list needs the same length ({lengths})")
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
    return SweepPlan(game_path, name, axes, [k for k, _ in pairs], variants, out_dir)


# ---------------------------------------------------------------------------------------------
# running one variant (in-process, in a pool process or on a dask worker)


@dataclass(frozen=True)
class Task:
    """What a worker needs to solve one variant (picklable)."""

    index: int
    text: str
    game_file: str
    output: str
    resolution: int | None
    blue_resolution: int | None
    red_resolution: int | None
    max_memory: int | None
    force: bool


@dataclass
class Outcome:
    index: int
    status: str  # "ok" | "failed" | "skipped"
    lower_value: float | None = None
    upper_value: float | None = None
    resolution_blue: int | None = None
    resolution_red: int | None = None
    message: str = ""
    seconds: float = 0.0
    internal: bool = False  # failed by a bug, not by the variant's input


def _up_to_date(task: Task) -> tuple[int, int] | None:
    """The resolutions of an existing, complete results file of this very variant, else None.

    Reads attributes and table shapes only (:func:`~mftg_cli.runtime.results_file.describe`).
    The text must equal the variant's; each resolution given on the command line must match
    (one not given follows from the text, which is the same).
    """
    from .results_file import describe

    out = Path(task.output)
    if not out.is_file():
        return None
    try:
        info = describe(out)
    except UserError:
        return None  # damaged or not ours: solve again
    res: Any = info["resolution"]
    rb, rr = int(res["blue"]), int(res["red"])
    want_b = task.resolution if task.resolution is not None else task.blue_resolution
    want_r = task.resolution if task.resolution is not None else task.red_resolution
    if info["game_yaml"] != task.text or want_b not in (None, rb) or want_r not in (None, rr):
        return None
    return rb, rr


def run_task(task: Task) -> Outcome:
    """Solve one variant like ``mftg solve`` (or read it back when it is up to date).

    A problem with the variant (its game, its memory need, its output) is a failed outcome
    with the message; a bug propagates.
    """
    from . import interrupts
    from .jobs import initial_values, plan_solve, run_solve

    t0 = time.perf_counter()
    if not task.force:
        done = _up_to_date(task)
        if done is not None:
            from .results_file import read_solution

            try:
                sol, game = read_solution(Path(task.output), load_policies=False)
            except UserError:
                pass  # unreadable after all: solve again
            else:
                lo = up = None
                if game.blue.initial is not None and game.red.initial is not None:
                    lo, up = initial_values(game, sol, game.blue.initial, game.red.initial)
                secs = time.perf_counter() - t0
                return Outcome(task.index, "skipped", lo, up, done[0], done[1], "", secs)
    try:
        plan = plan_solve(
            Path(task.game_file),
            task.resolution,
            task.blue_resolution,
            task.red_resolution,
            Path(task.output),
            task.max_memory,
        )
        report = run_solve(plan, lambda stage, done, total: interrupts.check())
    except UserError as e:
        return Outcome(
            task.index, "failed", message="\n".join(e.problems), seconds=time.perf_counter() - t0
        )
    return Outcome(
        task.index,
        "ok",
        report.lower_value,
        report.upper_value,
        plan.resolution_blue,
        plan.resolution_red,
        "",
        report.seconds,
    )


def _init_worker(threads: int) -> None:
    """Pool process start: numba threads shared out, kernels loaded under the node lock, and
    Ctrl-C/SIGTERM turned into exceptions, so a stopped solve removes its temporary file."""
    import numba

    from . import interrupts
    from .warmup import ensure_compiled

    interrupts.install()

    numba.set_num_threads(max(1, min(threads, int(numba.config.NUMBA_NUM_THREADS))))  # type: ignore[attr-defined]
    ensure_compiled()


def _pool_task(task: Task) -> Outcome:
    """:func:`run_task` in a pool process, which exits when interrupted (a pool process that
    went on would take the next variant)."""
    from . import interrupts

    try:
        return run_task(task)
    except KeyboardInterrupt as e:
        os._exit(143 if isinstance(e, interrupts.Terminated) else 130)


# ---------------------------------------------------------------------------------------------
# running the sweep


@dataclass
class SweepReport:
    plan: SweepPlan
    rows: list[dict[str, object]] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def failed(self) -> int:
        return sum(r["status"] == "failed" for r in self.rows)

    @property
    def internal_errors(self) -> int:
        return sum(bool(r.get("internal")) for r in self.rows)

    def to_json(self) -> dict[str, object]:
        return {"rows": [{k: v for k, v in r.items() if k != "internal"} for r in self.rows]}


def _row(v: Variant, o: Outcome) -> dict[str, object]:
    """A variant's row; a failed one shows the resolutions asked for (None: the file's)."""
    rb, rr = o.resolution_blue, o.resolution_red
    if rb is None and rr is None:
        rb = v.resolution if v.resolution is not None else v.blue_resolution
        rr = v.resolution if v.resolution is not None else v.red_resolution
    return {
        "values": dict(v.values),
        "resolution": {"blue": rb, "red": rr},
        "lower_value": o.lower_value,
        "upper_value": o.upper_value,
        "status": o.status,
        "message": o.message,
        "output": str(v.output),
        "game": str(v.game_file),
        "seconds": round(o.seconds, 4),
        "internal": o.internal,
    }


def csv_rows(rows: Sequence[dict[str, object]], keys: Sequence[str]) -> list[dict[str, object]]:
    """The table of ``sweep.csv``: one column per key, then resolutions, values, gap, status."""
    out = []
    for r in rows:
        values: Any = r["values"]
        res: Any = r["resolution"]
        lo, up = r["lower_value"], r["upper_value"]
        gap = up - lo if isinstance(lo, float) and isinstance(up, float) else None
        out.append(
            {
                **{k: values[k] for k in keys},
                "resolution_blue": res["blue"],
                "resolution_red": res["red"],
                "lower_value": "" if lo is None else repr(lo),
                "upper_value": "" if up is None else repr(up),
                "gap": "" if gap is None else repr(gap),
                "status": r["status"],
                "message": " | ".join(str(r["message"]).splitlines()),
                "output": r["output"],
                "seconds": r["seconds"],
            }
        )
    return out


def _prepare_dir(plan: SweepPlan) -> None:
    d = plan.output_dir
    if d.exists() and not d.is_dir():
        raise UserError(f"--output: {d} is a file, not a folder")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        why = "a file is in the way" if isinstance(e, FileExistsError) else e.strerror
        raise UserError(f"--output: cannot create the folder {d} ({why})") from None
    if not os.access(d, os.W_OK | os.X_OK):
        raise UserError(f"--output: folder {d} is not writable")


def _write_text(path: Path, text: str) -> None:
    path.write_text(text, encoding="utf-8")


def _write_variant_files(plan: SweepPlan) -> None:
    """Each variant's game text as ``<stem>.yaml`` (left alone when already identical)."""
    for v in plan.variants:
        if v.game_file.exists() and v.game_file.samefile(plan.game_path):
            raise UserError(
                f"--output: {v.game_file} is the game file itself (it would be overwritten)"
            )
        try:
            if v.game_file.read_text(encoding="utf-8") == v.text:
                continue
        except (OSError, UnicodeDecodeError):
            pass
        write_atomic(v.game_file, lambda tmp, v=v: _write_text(tmp, v.text))  # type: ignore[misc]


def prepare_output(plan: SweepPlan) -> None:
    """Create the output folder and write the variant files (once; a UserError names
    ``--output`` when the folder cannot be used)."""
    if plan.prepared:
        return
    _prepare_dir(plan)
    _write_variant_files(plan)
    plan.prepared = True


def run_sweep(
    plan: SweepPlan,
    jobs: int = 1,
    client: Client | None = None,
    force: bool = False,
    max_memory: int | None = None,
    on_done: Callable[[dict[str, object]], None] | None = None,
) -> SweepReport:
    """Solve every variant (``jobs`` local processes, or tasks on ``client``), then write
    ``sweep.csv`` and ``sweep.json`` into the output folder. Rows are in variant order
    whatever order they finish in; ``on_done(row)`` is called as each finishes."""
    t0 = time.perf_counter()
    prepare_output(plan)
    absolute = client is not None  # workers may run in another folder
    tasks = [
        Task(
            v.index,
            v.text,
            str(v.game_file.resolve() if absolute else v.game_file),
            str(v.output.resolve() if absolute else v.output),
            v.resolution,
            v.blue_resolution,
            v.red_resolution,
            max_memory,
            force,
        )
        for v in plan.variants
    ]
    outcomes: dict[int, Outcome] = {}

    def done(o: Outcome) -> None:
        if client is not None and o.status == "ok" and not plan.variants[o.index].output.exists():
            o = Outcome(
                o.index,
                "failed",
                message=f"--output: the worker wrote {tasks[o.index].output}, which this machine "
                "cannot see; give an --output folder shared with the workers",
            )
        outcomes[o.index] = o
        if on_done is not None:
            on_done(_row(plan.variants[o.index], o))

    def crashed(index: int, e: BaseException) -> Outcome:
        why = " ".join(str(e).split())
        return Outcome(index, "failed", message=f"internal error: {type(e).__name__}: {why}",
                       internal=True)  # fmt: skip

    from . import interrupts

    # Up-to-date variants are read back here, before any pool starts: cheap, and never
    # concurrent with a worker loading the numba cache.
    todo = []
    for t in tasks:
        local = replace(t, game_file=str(plan.variants[t.index].game_file),
                        output=str(plan.variants[t.index].output))  # fmt: skip
        if not force and _up_to_date(local) is not None:
            interrupts.check()
            try:
                done(run_task(local))
            except Exception as e:
                done(crashed(t.index, e))
        else:
            todo.append(t)
    if client is not None and todo:
        _run_dask(client, todo, done, crashed)
    elif jobs <= 1 or len(todo) <= 1:
        for t in todo:
            interrupts.check()
            try:
                o = run_task(t)
            except Exception as e:
                o = crashed(t.index, e)
            done(o)
    else:
        _run_pool(min(jobs, len(todo)), todo, done, crashed)
    report = SweepReport(plan, [_row(v, outcomes[v.index]) for v in plan.variants])
    report.seconds = time.perf_counter() - t0
    write_csv(csv_rows(report.rows, plan.keys), plan.output_dir / "sweep.csv")
    body = json.dumps(report.to_json(), indent=2) + "\n"
    write_atomic(plan.output_dir / "sweep.json", lambda tmp: _write_text(tmp, body))
    return report


def _run_pool(
    workers: int,
    tasks: list[Task],
    done: Callable[[Outcome], None],
    crashed: Callable[[int, BaseException], Outcome],
) -> None:
    from . import interrupts

    threads = max(1, (os.cpu_count() or 1) // workers)
    ctx = multiprocessing.get_context("forkserver")
    ex = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(threads,))
    try:
        futures: dict[Future[Outcome], int] = {ex.submit(_pool_task, t): t.index for t in tasks}
        for f in as_completed(futures):
            interrupts.check()
            try:
                o = f.result()
            except Exception as e:  # a bug in the task, or a worker that died
                o = crashed(futures[f], e)
            done(o)
    except BaseException:
        # Our own pool's processes: SIGTERM makes a running solve raise (its temporary file is
        # removed, nothing is renamed) and the process exit (_pool_task).
        procs = list((getattr(ex, "_processes", None) or {}).values())
        for p in procs:
            p.terminate()
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.join(timeout=10)
        raise
    ex.shutdown(wait=True)


def _run_dask(
    client: Client,
    tasks: list[Task],
    done: Callable[[Outcome], None],
    crashed: Callable[[int, BaseException], Outcome],
) -> None:
    """Each variant one task (``pure=False``: a rerun solves again); solved on its worker."""
    from distributed import as_completed as dask_completed

    from . import interrupts

    futures = [client.submit(run_task, t, pure=False, key=f"mftg-sweep-{t.index}-{os.getpid()}-"
                             f"{time.time_ns()}") for t in tasks]  # fmt: skip
    index = {f.key: t.index for f, t in zip(futures, tasks, strict=True)}
    try:
        for f in dask_completed(futures, loop=client.loop):
            interrupts.check()
            try:
                o = f.result()
            except Exception as e:
                o = crashed(index[f.key], e)
            done(o)
    except BaseException:
        client.cancel(futures)
        raise
