"""The results file: the one module that writes and reads solutions as HDF5.

Schema (format ``mftg-solution``, version 1; readable with h5py alone):

- root attributes: ``format``, ``format_version``, ``mftg_version``, ``game_yaml`` (the game
  file's full text), ``game_sha256``, ``game_name``, ``resolution_blue``, ``resolution_red``,
  ``created`` (ISO 8601), ``solve_seconds``, ``options`` and ``timings`` (JSON objects)
- ``/grid/blue: (G_mu, |X|)``, ``/grid/red: (G_nu, |Y|)`` float64, attribute ``states``
- ``/values/lower``, ``/values/upper: (T+1, G_mu, G_nu)``
- ``/policies/{blue_maxmin, red_maxmin_reply, red_minmax, blue_minmax_reply}/target:
  (T, G_mu, G_nu, |X| or |Y|)`` and ``/local: (T, G_mu, G_nu, |X|, |U|)`` (Red: ``|Y|, |V|``),
  attributes ``states`` and ``actions``. A solve with ``--policies targets`` has no ``local``
  datasets and one with ``--policies none`` no ``/policies`` group; the ``options`` attribute
  then says ``"policies": "targets"`` or ``"none"`` (``"full"`` otherwise)

An optional root attribute (or ``options`` key) ``policies`` in ``full``/``targets``/``none``
says which policy tables are absent by design (issue 13).

Discounted games (issue 17): root attributes ``horizon`` (``T``, or ``"infinite"``) and
``discount`` (``gamma``; absent in older files: a finite horizon, undiscounted). A stationary
solution (``horizon = "infinite"``) has no ``t`` axis: ``/values/lower, upper: (G_mu, G_nu)``,
``/policies/*/target: (G_mu, G_nu, S)``, ``local: (G_mu, G_nu, S, A)``; and the certified stop:
attributes ``iterations``, ``evaluations``, ``residual``, ``error_bound``, ``tolerance``,
``max_iterations`` and ``/convergence/history: (n, 4)`` (per full sweep: the sweep count,
residual, bound and seconds). Reading checks everything as untrusted input (see "reading,
checked" below; a missing ``game_sha256`` is an error), the record of the solve against itself
and against the embedded game included ("the record, checked": a bound above the tolerance, a
history that disagrees with the attributes, a bound that is not the solver's function of its
residual are refused).

Teams of several sub-populations (issue 18): a root attribute ``populations`` (a JSON object,
present when a team of the game is written with ``populations:``) lists, per such team, its
sub-populations in the order written: ``{"blue": [{"name", "share", "states", "resolution"},
...]}``. That team's grid is the product of its sub-populations' simplex grids at their
resolutions (rows are block vectors, lexicographic in the factor indices;
:mod:`mftg_cli.coordinator.product`) and its ``resolution_*`` attribute is the largest of
theirs. Reading checks the attribute against the game (names, shares, states) and every grid
against the product it names.

Datasets are gzip-compressed (with the shuffle filter). Files are written to a temporary file in
the target folder and renamed when complete, so an interrupted write leaves nothing behind.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import h5py
import numpy as np

from .._version import __version__
from ..coordinator import product
from ..coordinator.simplex import grid_size
from ..coordinator.solution import POLICY_NAMES, Convergence, PolicyTable, Solution
from ..errors import ResourceError, UserError
from ..game.compiled import REWARD_BOUND, CompiledGame, Team
from ..game.schema import MAX_RESOLUTION
from ..game.yamlload import MAX_FILE_BYTES
from ..memory import format_bytes, memory_limit
from . import interrupts
from .outputs import SafeFile, atomic_path

if TYPE_CHECKING:
    from ..learned.solution import LearnedSolution
    from ..linear_quadratic.model import LQGame
    from ..linear_quadratic.riccati import LQSolution

FORMAT = "mftg-solution"
FORMAT_VERSION = 1
_GZIP_LEVEL = 1  # policies dominate the size; level 1 is ~3x faster than 4 for ~5% more bytes


def sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def write_solution(
    sol: Solution,
    game: CompiledGame,
    path: Path,
    options: dict[str, object] | None = None,
    timings: dict[str, float] | None = None,
) -> Path:
    """Write ``sol`` atomically to ``path`` (HDF5, schema in the module docstring)."""
    path = Path(path)
    options = dict(options or {})
    if policies_kept(sol) != "full":  # readers find the absent tables announced here
        options["policies"] = policies_kept(sol)
    with atomic_path(path) as tmp:
        # HDF5 writes through a SafeFile: a full disk or a file-size limit is never reported to
        # it (h5py crashes after a failed write), so the file closes cleanly and the error is
        # raised by sink.close(), which atomic_path turns into one line naming path and errno.
        # Ctrl-C/SIGTERM are deferred to the end of the write: raised inside the driver's
        # callbacks they would be HDF5 errors too (the temporary file is removed either way).
        sink = SafeFile(tmp)
        try:
            with interrupts.deferred(), h5py.File(sink, "w") as f:
                _write_tables(f, sink, sol, game, options, timings)
        finally:
            sink.close()
    return path


def _write_tables(
    f: h5py.File, sink: SafeFile, sol: Solution, game: CompiledGame,
    options: dict[str, object], timings: dict[str, float] | None,
) -> None:  # fmt: skip
    """The attributes and tables of the schema into ``f``; stops adding tables once a write
    has failed (``sink.error``): the file is discarded and what follows would only be kept in
    memory."""
    comp = {"compression": "gzip", "compression_opts": _GZIP_LEVEL, "shuffle": True}
    a = f.attrs
    a["format"] = FORMAT
    a["format_version"] = FORMAT_VERSION
    a["mftg_version"] = __version__
    a["game_yaml"] = sol.game_yaml
    a["game_sha256"] = sha256(sol.game_yaml)
    a["game_name"] = game.name
    a["resolution_blue"] = sol.resolution_blue
    a["resolution_red"] = sol.resolution_red
    a["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    a["solve_seconds"] = float(sol.solve_seconds)
    a["options"] = json.dumps(options or {}, sort_keys=True)
    a["timings"] = json.dumps(timings or {}, sort_keys=True)
    pops = populations_attr(game, sol)
    if pops:
        a["populations"] = json.dumps(pops, sort_keys=True)
    a["horizon"] = "infinite" if sol.stationary else int(sol.lower.shape[0]) - 1
    a["discount"] = float(sol.discount)
    conv = sol.convergence
    if sol.stationary:
        if conv is None:
            raise ValueError("a stationary solution needs its convergence record")
        a["iterations"] = int(conv.iterations)
        a["evaluations"] = int(conv.evaluations)
        a["residual"] = float(conv.residual)
        a["error_bound"] = float(conv.error_bound)
        a["tolerance"] = float(conv.tolerance)
        a["max_iterations"] = int(conv.max_iterations)
        f.create_dataset("convergence/history", data=conv.history)
    for side, grid in (("blue", sol.grid_blue), ("red", sol.grid_red)):
        d = f.create_dataset(f"grid/{side}", data=grid)
        d.attrs["states"] = list(getattr(game, side).states)
    f.create_dataset("values/lower", data=sol.lower, **comp)
    f.create_dataset("values/upper", data=sol.upper, **comp)
    for name in POLICY_NAMES if sol.policies else ():
        if sink.error is not None:
            return
        team = game.blue if name.startswith("blue") else game.red
        g = f.create_group(f"policies/{name}")
        g.attrs["states"] = list(team.states)
        g.attrs["actions"] = list(team.actions)
        g.create_dataset("target", data=sol.policies[name].target, **comp)
        local = sol.policies[name].local
        if local is not None and sink.error is None:
            g.create_dataset("local", data=local, **comp)


def populations_attr(game: CompiledGame, sol: Solution) -> dict[str, list[dict[str, object]]]:
    """The ``populations`` attribute: per team written with sub-populations, each one's
    ``{name, share, states, resolution}`` in the order written (empty: no such team)."""
    out: dict[str, list[dict[str, object]]] = {}
    for side in ("blue", "red"):
        team = getattr(game, side)
        if not team.written_populations:
            continue
        Rs = product.resolutions(team, sol.team_resolution(side))
        out[side] = [
            {"name": p.name, "share": p.share, "states": list(team.states[p.states]),
             "resolution": int(r)}
            for p, r in zip(team.populations, Rs, strict=True)
        ]  # fmt: skip
    return out


def policies_kept(sol: Solution) -> str:
    """``"full"``, ``"targets"`` or ``"none"``: which policy tables ``sol`` holds."""
    if not sol.policies:
        return "none"
    return "full" if all(p.local is not None for p in sol.policies.values()) else "targets"


def _open(path: Path) -> h5py.File:
    path = Path(path)
    try:
        if not path.exists():
            raise UserError(f"{path}: no such results file")
        if path.is_dir():
            raise UserError(f"{path}: is a directory, not a results file")
        is_hdf5 = h5py.is_hdf5(path)
    except OSError as e:  # a name too long, a loop of links, permissions
        raise UserError(f"{path}: cannot be read: {_one_line(e)}") from None
    if not is_hdf5:
        raise UserError(f"{path}: not an HDF5 file (expected a results file from `mftg solve`)")
    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise UserError(
            f"{path}: cannot be read as HDF5 (truncated or damaged?): {_one_line(e)}"
        ) from None


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split())


# --------------------------------------------------------------------------- reading, checked
#
# A results file is read as untrusted input. What is checked, in this order, before any table
# is used (each failure a UserError ``RESULT.h5: what is wrong``, exit 2):
#
# 1. the root attributes: each at most MAX_ATTR_BYTES (fixed-size ones checked before reading,
#    text after: attributes are not compressed, so reading one costs at most the file); the
#    required ones present and of their type (:data:`REQUIRED_ATTRS`), the optional ones of
#    their type when present (:data:`OPTIONAL_ATTRS`); ``format`` and ``format_version`` the
#    supported ones; resolutions in ``1..MAX_RESOLUTION``;
# 2. ``game_sha256`` present and equal to the sha256 of ``game_yaml`` (recomputed: a file whose
#    hash was removed is refused, so the tables of one game are never used with another's
#    kernels);
# 3. the tables the game and resolutions imply (:func:`table_specs`; the ``policies`` option,
#    "full", "targets" or "none", says which policy tables are absent by design): the bytes
#    they need against the memory limit, before any is read; then each present, a float64
#    dataset of exactly its shape;
# 4. their contents: the grids equal ``simplex_grid(states, resolution)``; values finite and
#    within ``(T + 1) * REWARD_BOUND``; targets and local policies finite, in ``[0, 1]``;
# 5. the record (between 2 and 3, and after 4 for what needs the tables): every attribute
#    against the others and against the embedded game, compiled (the section "the record,
#    checked" at the end of this module, the one place every reader goes through).

#: Required root attributes and their types.
REQUIRED_ATTRS: dict[str, type] = {
    "format": str,
    "format_version": int,
    "game_yaml": str,
    "game_sha256": str,
    "resolution_blue": int,
    "resolution_red": int,
}
#: Optional root attributes and their types (``options``/``timings``: JSON objects as text).
OPTIONAL_ATTRS: dict[str, type] = {
    "mftg_version": str,
    "game_name": str,
    "created": str,
    "solve_seconds": float,
    "options": str,
    "timings": str,
    "policies": str,
    "discount": float,
}
#: Root attributes of a stationary solution (``horizon = "infinite"``), required there.
STATIONARY_ATTRS: dict[str, type] = {
    "iterations": int,
    "evaluations": int,
    "residual": float,
    "error_bound": float,
    "tolerance": float,
    "max_iterations": int,
}
#: Largest root attribute read (bytes stored); the game text is the only large one.
MAX_ATTR_BYTES = MAX_FILE_BYTES
#: Which policy tables a file holds (issue 13's ``policies`` option): with "targets" the
#: ``/policies/*/local`` datasets are absent, with "none" the whole ``/policies`` group.
POLICY_MODES = ("full", "targets", "none")
#: Slack of the range checks of stored probabilities (targets and local policies).
_PROB_TOL = 1e-9
#: Tolerance of the grid check (the grids are ``k / R``, written as computed).
_GRID_TOL = 1e-12

_TYPE_NAMES = {str: "text", int: "an integer", float: "a number"}


@dataclass(frozen=True)
class TableSpec:
    """A dataset a results file must hold: its shape and what its numbers must satisfy
    (``kind``: ``grid:blue``/``grid:red``, ``values`` or ``probability``)."""

    name: str
    shape: tuple[int, ...]
    kind: str

    @property
    def nbytes(self) -> int:
        return 8 * math.prod(self.shape)


def table_specs(
    X: int, U: int, Y: int, V: int, T: int | None, Gm: int, Gn: int, policies: str = "full",
    history: int = 0,
) -> list[TableSpec]:  # fmt: skip
    """The tables of a results file (schema in the module docstring): grids, values and the
    policy tables the ``policies`` mode keeps; ``T = None``: a stationary solution (no ``t``
    axis, and ``history`` rows of its convergence record)."""
    tv: tuple[int, ...] = () if T is None else (T + 1,)
    tp: tuple[int, ...] = () if T is None else (T,)
    out = [
        TableSpec("grid/blue", (Gm, X), "grid:blue"),
        TableSpec("grid/red", (Gn, Y), "grid:red"),
        TableSpec("values/lower", (*tv, Gm, Gn), "values"),
        TableSpec("values/upper", (*tv, Gm, Gn), "values"),
    ]
    if T is None:
        out.append(TableSpec("convergence/history", (history, 4), "history"))
    if policies == "none":
        return out
    for name in POLICY_NAMES:
        S, A = (X, U) if name.startswith("blue") else (Y, V)
        out.append(TableSpec(f"policies/{name}/target", (*tp, Gm, Gn, S), "probability"))
        if policies == "full":
            out.append(TableSpec(f"policies/{name}/local", (*tp, Gm, Gn, S, A), "probability"))
    return out


def value_bound(T: int | None, discount: float) -> float:
    """The largest magnitude a value table may hold: ``(T + 1) |r|`` at most, or
    ``|r| / (1 - gamma)`` for the infinite horizon, with ``|r| <= REWARD_BOUND``."""
    if T is None:
        return REWARD_BOUND / (1.0 - discount)
    return (T + 1) * REWARD_BOUND


#: A team's grid as a results file names it: ``(states, resolution)`` per sub-population (one
#: pair for a team of one population)
Factors = list[tuple[int, int]]


@dataclass(frozen=True)
class PopulationRecord:
    """One sub-population as the ``populations`` attribute records it."""

    name: str
    share: float
    states: tuple[str, ...]
    resolution: int

    def to_json(self) -> dict[str, object]:
        return {"name": self.name, "share": self.share, "states": list(self.states),
                "resolution": self.resolution}  # fmt: skip


@dataclass
class _Header:
    attrs: dict[str, object]
    text: str
    resolution_blue: int
    resolution_red: int
    options: object
    timings: object
    policies: str
    #: the ``populations`` attribute, checked (:func:`_populations`): per team written with
    #: sub-populations, its records in order
    populations: dict[str, list[PopulationRecord]] = field(default_factory=dict)

    def factors(self, side: str, n_states: int) -> Factors:
        """``side``'s grid: its sub-populations' ``(states, resolution)``, or one simplex of
        ``n_states`` at its ``resolution_*``."""
        pops = self.populations.get(side)
        if pops:
            return [(len(p.states), p.resolution) for p in pops]
        return [(n_states, self.resolution_blue if side == "blue" else self.resolution_red)]


def _populations(
    attrs: dict[str, object], res: dict[str, int], path: Path, problems: list[str]
) -> dict[str, list[PopulationRecord]]:
    """The ``populations`` attribute checked as untrusted input: a JSON object of teams, each a
    list of sub-populations ``{name: text, share: number in (0, 1], states: [text], resolution:
    integer in 1..MAX_RESOLUTION}`` whose largest resolution is the team's ``resolution_*``.
    Problems go to ``problems``; what is malformed is left out of the result. (Not in
    :data:`OPTIONAL_ATTRS`: only a game with sub-populations has it.)"""
    if "populations" in attrs and not isinstance(attrs["populations"], str):
        problems.append(f"{path}: attribute 'populations' is {_show(attrs['populations'])}, "
                        "not text")  # fmt: skip
        return {}
    value = _json_attr(attrs, "populations", path, problems)
    if not isinstance(value, dict):
        return {}
    out: dict[str, list[PopulationRecord]] = {}
    where = f"{path}: attribute 'populations'"
    for side, pops in value.items():
        if side not in ("blue", "red"):
            problems.append(f"{where}: {_show(side)} is not a team (blue or red)")
            continue
        if not isinstance(pops, list) or not pops:
            problems.append(f"{where}: {side} is not a non-empty list of sub-populations")
            continue
        records: list[PopulationRecord] = []
        for k, p in enumerate(pops):
            ok = (
                isinstance(p, dict) and set(p) == {"name", "share", "states", "resolution"}
                and isinstance(p["name"], str)
                and isinstance(p["share"], int | float) and not isinstance(p["share"], bool)
                and 0 < p["share"] <= 1
                and isinstance(p["states"], list) and len(p["states"]) >= 1
                and all(isinstance(x, str) for x in p["states"])
                and isinstance(p["resolution"], int) and not isinstance(p["resolution"], bool)
                and 1 <= p["resolution"] <= MAX_RESOLUTION
            )  # fmt: skip
            if not ok:
                problems.append(
                    f"{where}: {side}[{k}] is not {{name, share in (0, 1], states, resolution "
                    f"in 1..{MAX_RESOLUTION:,}}}"
                )
                continue
            rec = PopulationRecord(p["name"], float(p["share"]), tuple(p["states"]),
                                   int(p["resolution"]))  # fmt: skip
            records.append(rec)
        if len(records) != len(pops):
            continue
        top = max(r.resolution for r in records)
        if side in res and res[side] != top:
            problems.append(
                f"{where}: {side}'s largest resolution is {top}, but resolution_{side} is "
                f"{res[side]}"
            )
            continue
        out[side] = records
    return out


def _root_attrs(f: h5py.File, path: Path) -> dict[str, object]:
    """The root attributes as plain values, each at most MAX_ATTR_BYTES (step 1's size check,
    before anything large is read); a UserError listing the oversized ones or naming the
    damage."""
    problems: list[str] = []
    try:
        names = list(f.attrs.keys())
        for k in names:
            size = f.attrs.get_id(k).get_storage_size()
            if size > MAX_ATTR_BYTES:
                problems.append(
                    f"{path}: attribute {k!r} holds {format_bytes(size)}, more than a results "
                    f"file's attributes may ({format_bytes(MAX_ATTR_BYTES)})"
                )
        if problems:
            raise UserError(problems)
        # Variable-length text stores only a reference (its size is unknown until read), but
        # attributes are never compressed: reading one costs at most the file's own size.
        attrs = {k: _plain(f.attrs[k]) for k in names}
        for k, v in attrs.items():
            if isinstance(v, str) and len(v) > MAX_ATTR_BYTES:
                problems.append(
                    f"{path}: attribute {k!r} holds {len(v):,} characters, more than a results "
                    f"file's attributes may ({format_bytes(MAX_ATTR_BYTES)})"
                )
        if problems:
            raise UserError(problems)
    except (OSError, KeyError, TypeError, ValueError) as e:  # UnicodeDecodeError: a ValueError
        raise UserError(
            f"{path}: the attributes cannot be read (damaged?): {_one_line(e)}"
        ) from None
    return attrs


def _check_format(attrs: dict[str, object], path: Path) -> None:
    """``format`` and ``format_version`` the supported ones (every kind of results file)."""
    fmt = attrs.get("format")
    if fmt != FORMAT:
        raise UserError(f"{path}: format is {fmt!r}, not {FORMAT!r} (not a results file of mftg)")
    ver = attrs.get("format_version")
    if isinstance(ver, bool) or not isinstance(ver, int):
        raise UserError(
            f"{path}: format_version is {ver!r}, not an integer (this mftg reads {FORMAT_VERSION})"
        )
    if ver != FORMAT_VERSION:
        raise UserError(
            f"{path}: format_version {ver!r} is not supported (this mftg reads {FORMAT_VERSION})"
        )


def _header(f: h5py.File, path: Path, more: list[str] | None = None) -> _Header:
    """The root attributes, checked (steps 1 and 2 above); every problem listed at once.

    With ``more``, problems that leave the tables checkable (a hash that does not match, bad
    provenance attributes) are appended to it instead of raised, so a caller can list them
    together with the tables' problems."""
    attrs = _root_attrs(f, path)
    problems: list[str] = []
    _check_format(attrs, path)
    if attrs.get("kind") == LQ_KIND:
        raise UserError(f"{path}: a results file of kind {LQ_KIND} (read_lq_solution reads it)")
    if attrs.get("kind") == LEARNED_KIND:
        raise UserError(f"{path}: a results file of kind {LEARNED_KIND} (learned strategies, no "
                        "value tables; read_learned_solution reads it)")
    for key, typ in (*REQUIRED_ATTRS.items(), *OPTIONAL_ATTRS.items()):
        if key not in attrs:
            if key in REQUIRED_ATTRS:
                problems.append(f"{path}: attribute {key!r} is missing")
            continue
        v = attrs[key]
        ok = not isinstance(v, bool) and (
            isinstance(v, int | float) if typ is float else isinstance(v, typ)
        )
        if not ok:
            want = "a positive integer" if key.startswith("resolution") else _TYPE_NAMES[typ]
            problems.append(f"{path}: attribute {key!r} is {_show(v)}, not {want}")
    res = []
    for key in ("resolution_blue", "resolution_red"):
        v = attrs.get(key)
        if isinstance(v, int) and not isinstance(v, bool):
            if 1 <= v <= MAX_RESOLUTION:
                res.append(v)
            else:
                problems.append(f"{path}: attribute {key!r} is {v}, not in 1..{MAX_RESOLUTION:,}")
    v = attrs.get("solve_seconds", 0.0)
    if isinstance(v, int | float) and not isinstance(v, bool) and not (0 <= v < math.inf):
        problems.append(f"{path}: attribute 'solve_seconds' is {v!r}, not a duration")
    text = attrs.get("game_yaml")
    digest = attrs.get("game_sha256")
    if isinstance(text, str) and isinstance(digest, str) and digest != sha256(text):
        problems.append(f"{path}: the embedded game text does not match its game_sha256")
    hz = attrs.get("horizon")
    stationary = hz == "infinite"
    if hz is not None and not stationary and (isinstance(hz, bool) or not isinstance(hz, int)):
        problems.append(f"{path}: attribute 'horizon' is {_show(hz)}, not T or 'infinite'")
    g = attrs.get("discount")
    if isinstance(g, int | float) and not isinstance(g, bool) and not 0 < g <= 1:
        problems.append(f"{path}: attribute 'discount' is {g!r}, not in (0, 1]")
    if stationary:
        for key, typ in STATIONARY_ATTRS.items():
            v = attrs.get(key)
            if v is None:
                problems.append(f"{path}: attribute {key!r} is missing (a stationary solution)")
            elif isinstance(v, bool) or not isinstance(v, int | float if typ is float else typ):
                problems.append(f"{path}: attribute {key!r} is {_show(v)}, not {_TYPE_NAMES[typ]}")
            elif not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                problems.append(f"{path}: attribute {key!r} is {v!r}, not a number >= 0")
    options = _json_attr(attrs, "options", path, problems)
    timings = _json_attr(attrs, "timings", path, problems)
    pops = _populations(attrs, dict(zip(("blue", "red"), res, strict=False)), path, problems)
    mode = attrs.get("policies")
    if mode is None and isinstance(options, dict):
        mode = options.get("policies")
    mode = "full" if mode is None else mode
    if mode not in POLICY_MODES:
        problems.append(f"{path}: policies is {_show(mode)}, not one of {', '.join(POLICY_MODES)}")
    usable = isinstance(text, str) and len(res) == 2 and mode in POLICY_MODES
    if problems and (more is None or not usable):
        raise UserError([*(more or []), *problems])
    if more is not None:
        more += problems
    assert isinstance(text, str) and len(res) == 2
    return _Header(attrs, text, res[0], res[1], options, timings, str(mode), pops)


def _show(v: object) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:40] + "..."


def _plain(v: object) -> object:
    if isinstance(v, bytes):
        return v.decode("utf-8")
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return [_plain(x) for x in v.tolist()]
    return v


def _json_attr(attrs: dict[str, object], key: str, path: Path, problems: list[str]) -> object:
    raw = attrs.get(key)
    if not isinstance(raw, str):
        return None  # absent, or of the wrong type (reported by _header)
    try:
        value = json.loads(raw, parse_constant=_no_constant)  # NaN/Infinity are not JSON
    except (ValueError, RecursionError):
        problems.append(f"{path}: attribute {key!r} is not JSON")
        return raw
    if not isinstance(value, dict):
        problems.append(f"{path}: attribute {key!r} is not a JSON object")
    return value


def _no_constant(name: str) -> object:
    raise ValueError(f"{name} is not a JSON number")


def _check_memory(specs: list[TableSpec], path: Path, largest_only: bool = False) -> None:
    """Refuse (exit 2) before reading when the tables would not fit in the memory limit."""
    sizes = [t.nbytes for t in specs]
    need = max(sizes, default=0) if largest_only else sum(sizes)
    limit = memory_limit(None)
    if need > limit:
        raise ResourceError(
            f"{path}: its tables would need {format_bytes(need)} of memory, over the limit of "
            f"{format_bytes(limit)} (resolutions {_res_text(specs)})"
        )


def _res_text(specs: list[TableSpec]) -> str:
    return "x".join(str(n) for n in specs[2].shape) if len(specs) > 2 else "?"


def _layout(f: h5py.File, spec: TableSpec, path: Path) -> h5py.Dataset | str:
    """The dataset of ``spec`` from its metadata alone (nothing read), or the problem."""
    name = spec.name
    try:
        if name not in f:
            return f"{path}: dataset /{name} is missing"
        obj = f[name]
    except (OSError, KeyError, ValueError) as e:
        return f"{path}: /{name} cannot be read (damaged?): {_one_line(e)}"
    if not isinstance(obj, h5py.Dataset):
        return f"{path}: /{name} is not a dataset"
    if obj.dtype != np.float64:
        return f"{path}: dataset /{name} holds {obj.dtype}, not float64"
    if tuple(obj.shape) != spec.shape:
        return f"{path}: dataset /{name} has shape {tuple(obj.shape)}, expected {spec.shape}"
    return obj


def _read(d: h5py.Dataset, name: str, path: Path) -> np.ndarray:
    try:
        return np.asarray(d[()], dtype=np.float64)
    except (OSError, KeyError, TypeError, ValueError) as e:
        raise UserError(
            f"{path}: dataset /{name} cannot be read (damaged?): {_one_line(e)}"
        ) from None


def _check_contents(
    spec: TableSpec, data: np.ndarray, grids: dict[str, Factors], bound: float, path: Path
) -> str | None:
    """Step 4 for one table; None when it is fine. Two passes (min, max) over the data: NaN
    propagates through both, so one comparison each catches nan, inf and values out of range.
    ``grids``: each team's grid (:data:`Factors`)."""
    name = spec.name
    if spec.kind.startswith("grid:"):
        side = spec.kind.split(":")[1]
        factors = grids[side]
        expected = product.product_grid([n for n, _ in factors], [r for _, r in factors])
        err = float(np.max(np.abs(data - expected))) if data.size else 0.0
        if not err <= _GRID_TOL:
            if len(factors) == 1:
                R = factors[0][1]
                return (
                    f"{path}: /{name} is not the grid of resolution {R} (the points k/{R} in "
                    "lexicographic order)"
                )
            res = ", ".join(str(r) for _, r in factors)
            return (
                f"{path}: /{name} is not the product of the sub-populations' grids of "
                f"resolutions {res} (lexicographic in the factors)"
            )
        return None
    if data.size == 0:
        return None
    lo, hi = float(data.min()), float(data.max())
    if spec.kind == "history":
        if math.isfinite(lo) and math.isfinite(hi) and lo >= 0:
            return None
        bad = np.argwhere(~(np.isfinite(data) & (data >= 0)))[0]
        what = "not a count, residual, bound or duration"
    elif spec.kind == "values":
        if lo >= -bound and hi <= bound:
            return None
        bad = np.argwhere(~(np.abs(data) <= bound))[0]
        what = f"beyond +-{bound:.3g}"
    else:
        if lo >= -_PROB_TOL and hi <= 1 + _PROB_TOL:
            return None
        bad = np.argwhere(~((data >= -_PROB_TOL) & (data <= 1 + _PROB_TOL)))[0]
        what = "not a probability"
    v = float(data[tuple(bad)])
    why = "not finite" if not math.isfinite(v) else what
    return f"{path}: /{name}[{', '.join(map(str, bad))}] is {v!r}: {why}"


def read_solution(path: Path, load_policies: bool = True) -> tuple[Solution, CompiledGame]:
    """Read a results file, checked as untrusted input (the steps above), and compile its
    embedded game. Problems are UserErrors (exit 2), one line each, ``RESULT.h5: ...``.
    Policy tables absent by design (the ``policies`` option) are left out of
    ``Solution.policies``; ``load_policies=False`` reads none (their datasets must still be
    present with their dtype and shape: a damaged file is refused whatever reads it)."""
    from ..game.compile import compile_game

    path = Path(path)
    with _open(path) as f:
        head = _header(f, path)
        game = compile_game(head.text, f"{path}:game_yaml")
        Rb, Rr = head.resolution_blue, head.resolution_red
        X, Y = game.blue.n_states, game.red.n_states
        T = game.horizon
        problems = record_problems(f, head, game, path)
        if problems:
            raise UserError(problems)
        grids = {"blue": head.factors("blue", X), "red": head.factors("red", Y)}
        n_hist = int(head.attrs["iterations"]) if T is None else 0  # type: ignore[call-overload]
        specs = table_specs(
            X, game.blue.n_actions, Y, game.red.n_actions, T, _grid_points(grids["blue"]),
            _grid_points(grids["red"]), head.policies, n_hist,
        )  # fmt: skip
        undeclared = _undeclared_tables(f, head.policies, path)
        if undeclared:
            raise UserError(undeclared)
        # Every table the mode declares must be there with its dtype and shape (metadata only);
        # without load_policies the policy tables are not read (nor their contents checked).
        reads = [load_policies or not s.name.startswith("policies/") for s in specs]
        found = [_layout(f, spec, path) for spec in specs]  # metadata only: nothing read yet
        problems = [p for p in found if isinstance(p, str)]
        if problems:
            raise UserError(problems)
        _check_memory([s for s, read in zip(specs, reads, strict=True) if read], path)
        data: dict[str, np.ndarray] = {}
        for spec, d, read in zip(specs, found, reads, strict=True):
            assert isinstance(d, h5py.Dataset)
            if not read:
                continue
            data[spec.name] = _read(d, spec.name, path)
            bad = _check_contents(
                spec, data[spec.name], grids, value_bound(T, game.discount), path
            )
            if bad is not None:
                problems.append(bad)
        if not problems and T is None:
            problems = history_problems(
                head, game, path, data["convergence/history"],
                _values_scale(data["values/lower"], data["values/upper"]),
            )  # fmt: skip
        if problems:
            raise UserError(problems)
        meta = {k: v for k, v in head.attrs.items() if k not in ("game_yaml",)}
    policies: dict[str, PolicyTable] = {}
    for name in POLICY_NAMES:
        target, local = data.get(f"policies/{name}/target"), data.get(f"policies/{name}/local")
        if target is not None:  # local is None in a --policies targets file
            policies[name] = PolicyTable(target=target, local=local)
    per = {
        side: tuple(r for _, r in grids[side]) if getattr(game, side).written_populations else None
        for side in ("blue", "red")
    }
    sol = Solution(
        game_yaml=head.text,
        resolution_blue=Rb,
        resolution_red=Rr,
        resolutions_blue=per["blue"],
        resolutions_red=per["red"],
        grid_blue=data["grid/blue"],
        grid_red=data["grid/red"],
        lower=data["values/lower"],
        upper=data["values/upper"],
        policies=policies,
        solve_seconds=float(head.attrs.get("solve_seconds", 0.0)),  # type: ignore[arg-type]
        meta=meta,
        stationary=T is None,
        discount=game.discount,
        convergence=(
            None if T is not None else _convergence(head.attrs, data["convergence/history"])
        ),
    )
    return sol, game


def _values_scale(*tables: np.ndarray) -> float:
    """The largest magnitude in the value tables (0 for empty ones): the scale of the
    stationary bound's rounding allowance."""
    return max((float(np.abs(t).max()) for t in tables if t.size), default=0.0)


def _grid_points(factors: Factors) -> int:
    return math.prod(grid_size(n, r) for n, r in factors)


def _raw_populations(head: _Header) -> dict[str, object]:
    raw = head.attrs.get("populations")
    if not isinstance(raw, str):
        return {}
    try:
        v = json.loads(raw, parse_constant=_no_constant)
    except (ValueError, RecursionError):
        return {}
    return v if isinstance(v, dict) else {}


def _convergence(attrs: dict[str, object], history: np.ndarray) -> Convergence:
    """The checked record as a :class:`Convergence` (counts kept exact: a float holds no
    integer above 2**53, and ``max_iterations`` may be up to 2**63 - 1)."""

    def num(key: str) -> float:
        v = attrs[key]
        assert isinstance(v, int | float)
        return float(v)

    def count(key: str) -> int:
        v = attrs[key]
        assert isinstance(v, int)
        return v

    return Convergence(
        iterations=count("iterations"),
        evaluations=count("evaluations"),
        residual=num("residual"),
        error_bound=num("error_bound"),
        tolerance=num("tolerance"),
        max_iterations=count("max_iterations"),
        history=history,
    )


def check_same_game(sol: Solution | str, game_text: str, game_path: str, result_path: Path) -> None:
    """Refuse a game file whose text differs from the one embedded in a results file.

    ``sol``: the solution read from ``result_path``, or its embedded game text.
    """
    embedded = sol if isinstance(sol, str) else sol.game_yaml
    if sha256(game_text) != sha256(embedded):
        raise UserError(
            f"{game_path}: differs from the game embedded in {result_path} "
            "(solve it again, or pass the matching game file)"
        )


#: Every dataset a results file holds with all its policies (schema in the module docstring).
DATASETS = (
    "grid/blue",
    "grid/red",
    "values/lower",
    "values/upper",
    *(f"policies/{name}/{part}" for name in POLICY_NAMES for part in ("target", "local")),
)


def _undeclared_tables(f: h5py.File, mode: str, path: Path) -> list[str]:
    """A file whose ``policies`` mode says tables are absent must not hold them: unchecked
    tables (a NaN target) would be read by nobody and listed by ``inspect`` as present and
    absent at once, so such a file is refused (our writer never makes one)."""
    if mode == "full":
        return []
    found: list[str] = []
    try:
        group = f.get("policies")
        if isinstance(group, h5py.Group):
            group.visititems(lambda n, o: found.append(f"policies/{n}")
                             if isinstance(o, h5py.Dataset) else None)  # fmt: skip
    except (OSError, KeyError, TypeError, ValueError) as e:
        return [f"{path}: /policies cannot be listed (damaged?): {_one_line(e)}"]
    extra = [n for n in found if mode == "none" or n.endswith("/local")]
    if not extra:
        return []
    shown = ", ".join(f"/{n}" for n in sorted(extra)[:3]) + (", ..." if len(extra) > 3 else "")
    kind = "policy tables" if mode == "none" else "local policies"
    return [
        f"{path}: its policies option is {mode!r} (no {kind}), but it holds {shown}: edited "
        "or damaged (solve it again)"
    ]


def _expected_datasets(mode: str, stationary: bool = False) -> tuple[str, ...]:
    extra = ("convergence/history",) if stationary else ()
    if mode == "none":
        return (*DATASETS[:4], *extra)
    if mode == "targets":
        return (*(n for n in DATASETS if not n.endswith("/local")), *extra)
    return (*DATASETS, *extra)


def _dataset_info(name: str, d: h5py.Dataset) -> dict[str, object]:
    info: dict[str, object] = {
        "path": "/" + name,
        "shape": list(d.shape),
        "dtype": str(d.dtype),
        "compression": d.compression,
        "compression_opts": _plain(d.compression_opts),
        "shuffle": bool(d.shuffle),
        "chunks": None if d.chunks is None else list(d.chunks),
        "stored_bytes": int(d.id.get_storage_size()),
    }
    for key in ("states", "actions"):  # on the dataset (grids) or its group (policies)
        for holder in (d, d.parent):
            if key in holder.attrs:
                info[key] = _plain(holder.attrs[key])
                break
    return info


def _check_shapes(
    shapes: dict[str, tuple[int, ...]], rb: int, rr: int, path: Path, mode: str = "full",
    stationary: bool = False, horizon: int | None = None,
    populations: dict[str, list[PopulationRecord]] | None = None,
) -> list[str]:  # fmt: skip
    """Consistency of the tables with each other and with the resolutions; ``populations``:
    the checked attribute, whose teams' grids are products; ``horizon``: the game's ``T`` of a
    finite-horizon file, when known (the history's rows are checked against ``iterations`` by
    :func:`record_problems`)."""
    out: list[str] = []
    gb, gr = shapes["grid/blue"], shapes["grid/red"]
    if len(gb) != 2 or len(gr) != 2:
        return [f"{path}: /grid/blue and /grid/red must be (points, states) tables"]
    (gm, x), (gn, y) = gb, gr
    for team, g, s, r in (("blue", gm, x, rb), ("red", gn, y, rr)):
        pops = (populations or {}).get(team)
        if pops:
            factors = [(len(p.states), p.resolution) for p in pops]
            want = _grid_points(factors)
            if s != sum(n for n, _ in factors) or g != want:
                out.append(
                    f"{path}: /grid/{team} has shape ({g}, {s}), but its sub-populations "
                    f"(attribute 'populations') give ({want}, {sum(n for n, _ in factors)})"
                )
            continue
        if s >= 1 and g != math.comb(r + s - 1, s - 1):
            out.append(
                f"{path}: /grid/{team} has {g} points, but resolution {r} over {s} states "
                f"gives {math.comb(r + s - 1, s - 1)}"
            )
    lower = shapes["values/lower"]
    if stationary:
        for name in ("values/lower", "values/upper"):
            if shapes[name] != (gm, gn):
                out.append(f"{path}: /{name} has shape {shapes[name]}, expected ({gm}, {gn}) "
                           "(a stationary solution)")  # fmt: skip
        hist = shapes.get("convergence/history")
        if hist is not None and (len(hist) != 2 or hist[1] != 4):
            out.append(f"{path}: /convergence/history has shape {hist}, expected "
                       "(iterations, 4) (one row per iteration)")  # fmt: skip
        head: tuple[int, ...] = (gm, gn)
    else:
        for name in ("values/lower", "values/upper"):
            if len(shapes[name]) != 3 or shapes[name][1:] != (gm, gn) or shapes[name] != lower:
                out.append(
                    f"{path}: /{name} has shape {shapes[name]}, expected (T+1, {gm}, {gn}) "
                    "like /values/lower"
                )
        if horizon is not None and lower[:1] != (horizon + 1,):
            out.append(f"{path}: /values/lower has shape {lower}, expected ({horizon + 1}, {gm}, "
                       f"{gn}) (its game's horizon T = {horizon})")  # fmt: skip
        T = lower[0] - 1 if lower else 0
        head = (T, gm, gn)
    if mode == "none":
        return out
    for name in POLICY_NAMES:
        s = x if name.startswith("blue") else y
        tgt = shapes[f"policies/{name}/target"]
        if tgt != (*head, s):
            out.append(f"{path}: /policies/{name}/target has shape {tgt}, expected "
                       f"{(*head, s)}")  # fmt: skip
        loc = shapes.get(f"policies/{name}/local")
        if mode == "full" and loc is not None and (
            len(loc) != len(head) + 2 or loc[: len(head) + 1] != (*head, s)
        ):
            out.append(f"{path}: /policies/{name}/local has shape {loc}, expected "
                       f"{(*head, s)} + (actions,)")  # fmt: skip
    return out


def describe(path: Path) -> dict[str, object]:
    """Provenance and table layout of a results file (its embedded game compiled to check the
    record against it, no solver kernels run).

    Returns ``path, file_bytes, format, format_version, mftg_version, game_name, game_sha256,
    created, resolution {blue, red}, grid_points {blue, red}, populations (per team written
    with sub-populations: ``[{name, share, states, resolution, grid_points}]``), horizon,
    solve_seconds, options,
    timings, game_yaml`` and ``datasets``: one ``{path, shape, dtype, compression,
    compression_opts, shuffle, chunks, stored_bytes}`` (plus ``states``/``actions`` where
    stored) per dataset, in file order. A file that is not a complete, consistent results file
    (the checks of :func:`read_solution`: attributes, ``game_sha256``, the record against its
    game (:func:`record_problems`, :func:`history_problems`), table presence, types and shapes,
    grids, finite tables in range) is a :class:`UserError` listing every problem. Tables are
    read one at a time, each checked against the memory limit first.
    """
    from ..game.compile import compile_game

    path = Path(path)
    problems: list[str] = []
    with _open(path) as f:
        head = _header(f, path, problems)
        # The record is checked against the embedded game, as read_solution does, and the
        # tables against the game's kind (so a wrong or missing attribute is named, not blamed
        # on a table); a game text that does not match its hash is not trusted for that (its
        # problem is listed, and the tables are checked against the attributes alone).
        game = None if problems else compile_game(head.text, f"{path}:game_yaml")
        if game is not None:
            problems += record_problems(f, head, game, path)
        datasets: list[dict[str, object]] = []
        shapes: dict[str, tuple[int, ...]] = {}
        dtypes: dict[str, str] = {}

        def visit(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset):
                datasets.append(_dataset_info(name, obj))
                shapes[name] = tuple(obj.shape)
                dtypes[name] = str(obj.dtype)

        try:
            f.visititems(visit)
        except (OSError, KeyError, TypeError, ValueError) as e:
            raise UserError(
                f"{path}: the tables cannot be listed (damaged?): {_one_line(e)}"
            ) from None
        n_header = len(problems)
        if game is not None:
            stationary, horizon = game.kind.infinite, game.horizon
        else:
            stationary, horizon = head.attrs.get("horizon") == "infinite", None
        problems += _undeclared_tables(f, head.policies, path)
        expected = _expected_datasets(head.policies, stationary)
        missing = [name for name in expected if name not in shapes]
        problems += [f"{path}: dataset /{name} is missing" for name in missing]
        for name in expected:
            if name in dtypes and dtypes[name] != "float64":
                problems.append(f"{path}: dataset /{name} holds {dtypes[name]}, not float64")
        rb, rr = head.resolution_blue, head.resolution_red
        if not missing:
            problems += _check_shapes(
                shapes, rb, rr, path, head.policies, stationary, horizon, head.populations
            )
        if len(problems) == n_header:  # the layout is sound: check the contents
            lower = shapes["values/lower"]
            g = head.attrs.get("discount", 1.0) if game is None else game.discount
            gamma = float(g) if isinstance(g, int | float) and 0 < g < 1 else 1.0
            vbound = value_bound(None if stationary else lower[0] - 1, gamma)
            kinds = {"grid/blue": "grid:blue", "grid/red": "grid:red",
                     "convergence/history": "history"}  # fmt: skip
            specs = [
                TableSpec(
                    n,
                    shapes[n],
                    kinds.get(n, "values" if n.startswith("values") else "probability"),
                )
                for n in expected
            ]
            _check_memory(specs, path, largest_only=True)
            scale, history = 0.0, None
            for spec in specs:
                data = _read(f[spec.name], spec.name, path)
                grids = {"blue": head.factors("blue", shapes["grid/blue"][1]),
                         "red": head.factors("red", shapes["grid/red"][1])}  # fmt: skip
                bad = _check_contents(spec, data, grids, vbound, path)
                if spec.kind == "values":
                    scale = max(scale, _values_scale(data))
                elif spec.kind == "history":
                    history = data
                del data
                if bad is not None:
                    problems.append(bad)
            if not problems and game is not None and history is not None:
                problems += history_problems(head, game, path, history, scale)
    if problems:
        raise UserError(problems)
    lower = shapes["values/lower"]
    attrs = head.attrs
    return {
        "path": str(path),
        "file_bytes": path.stat().st_size,
        "format": attrs["format"],
        "format_version": attrs["format_version"],
        "mftg_version": attrs.get("mftg_version"),
        "game_name": attrs.get("game_name"),
        "game_sha256": attrs["game_sha256"],
        "created": attrs.get("created"),
        "resolution": {"blue": rb, "red": rr},
        "grid_points": {"blue": shapes["grid/blue"][0], "red": shapes["grid/red"][0]},
        "populations": {
            side: [
                {**p.to_json(), "grid_points": grid_size(len(p.states), p.resolution)}
                for p in pops
            ]
            for side, pops in head.populations.items()
        },
        "horizon": "infinite" if stationary else lower[0] - 1,
        "discount": attrs.get("discount", 1.0),
        "convergence": (
            {k: attrs.get(k) for k in STATIONARY_ATTRS} if stationary else None
        ),
        "solve_seconds": attrs.get("solve_seconds"),
        "options": head.options,
        "timings": head.timings,
        "policies": head.policies,
        "absent": sorted(set(DATASETS) - set(_expected_datasets(head.policies, stationary))),
        "game_yaml": head.text,
        "datasets": datasets,
    }


# --------------------------------------------------------------------------- the record, checked
#
# What a results file claims about its solve, checked against itself and against its embedded
# game, in one place that every reader goes through (read_solution, and describe, so `mftg
# inspect`, `evaluate`, `gap`, `plot` and the API alike): :func:`record_problems` before any
# table is read (the attributes), :func:`history_problems` once the values and the convergence
# history are read (what the attributes say against what the tables hold). Each problem is one
# line naming the file and the attribute.
#
# - ``horizon`` and ``discount`` are the game's (``horizon`` may be absent only from a
#   finite-horizon file, ``discount`` only when the game's is 1: files older than issue 17);
#   ``populations`` names the game's sub-populations; ``game_name`` is the game's name; the
#   ``states``/``actions`` attributes of the tables are the game's; ``options`` repeats the
#   resolutions and policies mode the attributes give; ``timings`` are durations; ``created``
#   a time;
# - a stationary solution's record (``iterations`` .. ``max_iterations``, and
#   ``/convergence/history``): ``1 <= iterations <= max_iterations``, one history row per
#   iteration, ``error_bound <= tolerance`` (only a converged solve is written), the history's
#   sweep counts ``1, ...`` strictly increasing to ``iterations + evaluations``, its last row
#   the attributes' ``residual`` and ``error_bound``, no earlier row's bound at most the
#   tolerance (the solve stops at the first one), and every bound the function of its residual
#   that :mod:`mftg_cli.coordinator.stationary` computes: ``(gamma delta + eps) / (1 - gamma)``
#   with ``eps = rounding(game, scale)`` (exactly recomputable for the last row, whose tables
#   are the stored ones; between its values at scales 1 and ``value_bound`` for earlier rows);
# - a finite-horizon file holds none of that record (a backward induction has no iterations).

#: Relative slack of a bound recomputed from its residual: the writer's three float64
#: operations ``(gamma * delta + eps) / (1 - gamma)`` give the same bits when recomputed on
#: IEEE 754 hardware; 1e-12 (about 4,500 ulps) leaves room for a writer that orders or fuses
#: them differently (a few roundings of 2**-53 each), and any edit of the residual, the bound or
#: the values' scale in its first 12 significant digits is caught.
BOUND_RTOL = 1e-12


def _int_attr(attrs: dict[str, object], key: str) -> int | None:
    v = attrs.get(key)
    return v if isinstance(v, int) and not isinstance(v, bool) else None


def _num_attr(attrs: dict[str, object], key: str) -> float | None:
    v = attrs.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


def _dataset_shape(f: h5py.File, name: str) -> tuple[int, ...] | None:
    """The shape of dataset ``name`` from its metadata (None: absent, or not a dataset)."""
    try:
        obj = f.get(name)
        return tuple(obj.shape) if isinstance(obj, h5py.Dataset) else None
    except (OSError, KeyError, TypeError, ValueError):
        return None  # reported by the table checks


def record_problems(
    f: h5py.File, head: _Header, game: CompiledGame, path: Path
) -> list[str]:
    """The attributes of a results file against each other and against its compiled embedded
    game (the section above), before any table is read: one line per problem."""
    return [
        *_kind_problems(head, game, path),
        *_populations_problems(head, game, path),
        *_provenance_problems(f, head, game, path),
        *_convergence_attr_problems(f, head, game, path),
    ]


def _kind_problems(head: _Header, game: CompiledGame, path: Path) -> list[str]:
    """``horizon``/``discount`` are the game's; absent only where older files lack them."""
    hz = head.attrs.get("horizon")
    kind = game.kind
    want: object = "infinite" if kind.horizon is None else kind.horizon
    problems = []
    if hz is None and kind.horizon is None:
        problems.append(f"{path}: attribute 'horizon' is missing (its game's is infinite)")
    elif hz is not None and hz != want:
        problems.append(f"{path}: attribute 'horizon' is {_show(hz)}, but its game's is {want!r}")
    g = head.attrs.get("discount")
    if g is None and (kind.horizon is None or kind.discount != 1.0):
        problems.append(
            f"{path}: attribute 'discount' is missing (its game's is {kind.discount:g})"
        )
    elif g is not None and g != kind.discount:
        problems.append(
            f"{path}: attribute 'discount' is {_show(g)}, but its game's is {kind.discount!r}"
        )
    return problems


def _populations_problems(head: _Header, game: CompiledGame, path: Path) -> list[str]:
    """The ``populations`` attribute names exactly the sub-populations of the embedded game
    (names, shares, states, in order), for the teams written with them and no other."""
    problems = []
    for side in ("blue", "red"):
        team = getattr(game, side)
        got = head.populations.get(side)
        if not team.written_populations:
            if got is not None or side in _raw_populations(head):
                problems.append(
                    f"{path}: attribute 'populations' names sub-populations of {side}, but its "
                    "game's team has none"
                )
            continue
        if got is None:
            problems.append(
                f"{path}: attribute 'populations' is missing or lacks {side} (its game's team "
                "has sub-populations)"
            )
            continue
        want = [(p.name, p.share, tuple(team.states[p.states])) for p in team.populations]
        have = [(p.name, p.share, p.states) for p in got]
        if have != want:
            problems.append(
                f"{path}: attribute 'populations' does not match its game's sub-populations of "
                f"{side} ({', '.join(f'{n} {s:g}' for n, s, _ in want)})"
            )
    return problems


def _provenance_problems(
    f: h5py.File, head: _Header, game: CompiledGame, path: Path
) -> list[str]:
    """``game_name``, ``created``, ``options``, ``timings`` and the tables' ``states`` and
    ``actions`` attributes (shown by ``inspect``) against the game and the other attributes."""
    a = head.attrs
    problems = []
    name = a.get("game_name")
    if isinstance(name, str) and name != game.name:
        problems.append(
            f"{path}: attribute 'game_name' is {_show(name)}, but its game's name is "
            f"{game.name!r}"
        )
    created = a.get("created")
    if isinstance(created, str):
        try:
            _dt.datetime.fromisoformat(created)
        except ValueError:
            problems.append(f"{path}: attribute 'created' is {_show(created)}, not an ISO 8601 "
                            "time")  # fmt: skip
    if isinstance(head.options, dict):
        said = {"resolution_blue": head.resolution_blue, "resolution_red": head.resolution_red,
                "policies": head.policies}  # fmt: skip
        for key, want in said.items():
            if key in head.options and head.options[key] != want:
                problems.append(
                    f"{path}: attribute 'options' gives {key} {_show(head.options[key])}, but "
                    f"the file's is {want!r}"
                )
    if isinstance(head.timings, dict):
        for key, v in head.timings.items():
            ok = isinstance(v, int | float) and not isinstance(v, bool) and 0 <= v < math.inf
            if not ok:
                problems.append(f"{path}: attribute 'timings' gives {_show(key)} "
                                f"{_show(v)}, not a duration in seconds")  # fmt: skip
    holders: list[tuple[str, Team, tuple[str, ...]]] = [
        (f"grid/{side}", getattr(game, side), ("states",)) for side in ("blue", "red")
    ]
    holders += [(f"policies/{n}", game.blue if n.startswith("blue") else game.red,
                 ("states", "actions")) for n in POLICY_NAMES]  # fmt: skip
    for where, team, keys in holders:
        try:
            obj = f.get(where)
            if obj is None:
                continue  # absent: the table checks report it (or it is absent by design)
            stored = {k: _plain(obj.attrs[k]) for k in keys if k in obj.attrs}
        except (OSError, KeyError, TypeError, ValueError) as e:
            problems.append(f"{path}: the attributes of /{where} cannot be read (damaged?): "
                            f"{_one_line(e)}")  # fmt: skip
            continue
        for key, v in stored.items():
            want_names = [str(s) for s in getattr(team, key)]
            if v != want_names:
                problems.append(
                    f"{path}: /{where} attribute {key!r} is {_show(v)}, but its game's "
                    f"{team.name} {key} are {', '.join(want_names)}"
                )
    return problems


def _convergence_attr_problems(
    f: h5py.File, head: _Header, game: CompiledGame, path: Path
) -> list[str]:
    """A stationary solution's record attributes against each other and the history's rows;
    a finite-horizon file must have none of them."""
    a = head.attrs
    problems = []
    rows = _dataset_shape(f, "convergence/history")
    if game.horizon is not None:
        why = f"its game has T = {game.horizon}: a backward induction, no iterations"
        problems += [f"{path}: attribute {key!r} is for an infinite horizon ({why})"
                     for key in STATIONARY_ATTRS if key in a]  # fmt: skip
        if rows is not None:
            problems.append(f"{path}: dataset /convergence/history is for an infinite horizon "
                            f"({why})")  # fmt: skip
        return problems
    it, mx = _int_attr(a, "iterations"), _int_attr(a, "max_iterations")
    bound, tol = _num_attr(a, "error_bound"), _num_attr(a, "tolerance")
    if it is not None and it < 1:
        problems.append(f"{path}: attribute 'iterations' is {it}, not at least 1 (a stationary "
                        "solve makes at least one full sweep)")  # fmt: skip
    if it is not None and mx is not None and mx < it:
        problems.append(
            f"{path}: attribute 'max_iterations' is {mx}, below attribute 'iterations' {it} (a "
            "solve stops at its limit)"
        )
    if tol is not None and tol <= 0:
        problems.append(f"{path}: attribute 'tolerance' is {tol:g}, not a number > 0")
    elif bound is not None and tol is not None and bound > tol:
        problems.append(
            f"{path}: attributes 'error_bound' {bound:g} and 'tolerance' {tol:g} disagree: the "
            "bound is above the tolerance, but only a converged solve is written (it stops once "
            "the bound is at most the tolerance)"
        )
    if it is not None and it >= 1 and rows is not None and len(rows) == 2 and rows[0] != it:
        problems.append(
            f"{path}: attribute 'iterations' is {it}, but /convergence/history has {rows[0]} "
            "rows (one per full sweep)"
        )
    return problems


def history_problems(
    head: _Header, game: CompiledGame, path: Path, history: np.ndarray, scale: float
) -> list[str]:
    """A stationary solution's ``/convergence/history: (iterations, 4)`` (checked finite and
    >= 0) against the record's attributes and the bound's formula (the section above);
    ``scale``: the largest magnitude in the stored value tables (the last sweep's output).
    Call after :func:`record_problems` found nothing."""
    from ..coordinator.stationary import rounding  # the solver's own allowance, not a copy

    a = head.attrs
    it, ev = _int_attr(a, "iterations"), _int_attr(a, "evaluations")
    res, bound, tol = (_num_attr(a, k) for k in ("residual", "error_bound", "tolerance"))
    if None in (it, ev, res, bound, tol) or history.ndim != 2 or history.shape[0] < 1:
        return []  # reported by the attribute and shape checks
    assert it is not None and ev is not None and res is not None and bound is not None
    assert tol is not None
    where = f"{path}: /convergence/history"
    g = game.discount
    problems = []
    sweeps, deltas, bounds = history[:, 0], history[:, 1], history[:, 2]
    steps = np.diff(sweeps)
    if not (np.all(sweeps == np.floor(sweeps)) and sweeps[0] == 1 and np.all(steps >= 1)):
        problems.append(
            f"{where} column 0 is not the sweeps so far (1 at the first full sweep, then up by "
            "at least 1 per full sweep)"
        )
    elif sweeps[-1] != it + ev:
        problems.append(
            f"{path}: attribute 'evaluations' is {ev}, but /convergence/history counts "
            f"{int(sweeps[-1]) - it} evaluation sweeps ({int(sweeps[-1])} sweeps in all, {it} of "
            "them full)"
        )
    if deltas[-1] != res:
        problems.append(f"{path}: attribute 'residual' is {res!r}, but the last row of "
                        f"/convergence/history has {float(deltas[-1])!r}")  # fmt: skip
    if bounds[-1] != bound:
        problems.append(f"{path}: attribute 'error_bound' is {bound!r}, but the last row of "
                        f"/convergence/history has {float(bounds[-1])!r}")  # fmt: skip
    early = np.flatnonzero(bounds[:-1] <= tol)
    if early.size:
        k = int(early[0])
        problems.append(
            f"{where}[{k}]: bound {float(bounds[k]):.3g} is already at most attribute "
            f"'tolerance' {tol:g}, but the solve went on (it stops at the first such sweep)"
        )
    total = float(history[:, 3].sum())
    took = _num_attr(a, "solve_seconds")
    # each sweep is timed inside the solve's own clock (1e-9 relative: the float sum's rounding)
    if took is not None and total > took * (1.0 + 1e-9):
        problems.append(
            f"{path}: attribute 'solve_seconds' is {took!r}, less than the {total:.6g} seconds "
            "of the sweeps /convergence/history times"
        )
    eps = rounding(game, scale)
    want = (g * res + eps) / (1.0 - g)
    if not abs(bound - want) <= BOUND_RTOL * want:
        problems.append(
            f"{path}: attributes 'residual' {res!r} and 'error_bound' {bound!r} disagree: the "
            f"bound of that residual at gamma = {g:g} is (gamma residual + eps) / (1 - gamma) "
            f"= {want!r} (eps = {eps:.3g}, the rounding allowance at the tables' scale "
            f"{scale:.6g})"
        )
    # earlier rows: eps between its values at scale 1 (max(1, scale) in rounding) and at the
    # largest magnitude a value table may hold
    lo = (g * deltas + rounding(game, 0.0)) / (1.0 - g) * (1.0 - BOUND_RTOL)
    hi = (g * deltas + rounding(game, value_bound(None, g))) / (1.0 - g) * (1.0 + BOUND_RTOL)
    off = np.flatnonzero(~((bounds >= lo) & (bounds <= hi))[:-1])
    if off.size:
        k = int(off[0])
        problems.append(
            f"{where}[{k}]: bound {float(bounds[k])!r} is not (gamma residual + eps) / (1 - "
            f"gamma) of its residual {float(deltas[k])!r} at gamma = {g:g} (between "
            f"{float(lo[k]):.6g} and {float(hi[k]):.6g})"
        )
    return problems


# --------------------------------------------------------------------------- linear-quadratic kind
#
# A linear-quadratic game's solution (issue 30; docs/results-file.md, "The linear-quadratic
# kind"): the same ``format``/``format_version``, ``game_yaml``/``game_sha256``, ``game_name``,
# ``mftg_version``, ``created``, ``solve_seconds`` and ``options`` as above, plus ``kind =
# "linear-quadratic"``, ``horizon`` (``T`` or ``"infinite"``), ``discount``, ``value`` (=
# ``lower_value`` = ``upper_value``, Blue's objective at the initial means and covariances),
# ``mean_value`` and, for an infinite horizon, ``residual`` and ``iterations``; the tables (float64,
# ``S`` = T for a finite horizon, 1 when stationary):
#
# - ``/gains/blue/K: (S, p1, n1)``, ``/gains/blue/L: (S, p1, d)``, ``/gains/red/G: (S, p2, n2)``,
#   ``/gains/red/H: (S, p2, d)``: the mean-field strategies ``u_i = K_t (x_i - xbar) + L_t m``,
#   ``v_j = G_t (y_j - ybar) + H_t m``;
# - ``/riccati/P: (S+1, d, d)`` (the mean game), ``/riccati/P1: (S+1, n1, n1)``,
#   ``/riccati/c1: (S+1,)``, ``/riccati/P2``, ``/riccati/c2`` (the deviation LQRs), one row
#   each when stationary.
#
# Reading checks the attributes, the hash, the game (parsed and validated again), every table's
# presence, dtype and shape (before any is read, with the memory they need), and then every number
# against the embedded game's own solution, solved again (O(T d^3), the cost of the solve): a
# table or value that was altered, or belongs to another game, is refused naming it.

LQ_KIND = "linear-quadratic"
#: Relative tolerance of a stored LQ table against the re-solve: the same code on the same
#: inputs gives the same bits; 1e-9 leaves room for another BLAS's summation order.
LQ_RTOL = 1e-9
_LQ_ATTRS: dict[str, type] = {"kind": str, "game_yaml": str, "game_sha256": str,
                              "value": float, "lower_value": float, "upper_value": float,
                              "mean_value": float}  # fmt: skip


def _lq_tables(sol: LQSolution) -> dict[str, np.ndarray]:
    return {
        "gains/blue/K": sol.blue.K, "gains/blue/L": sol.blue.L,
        "gains/red/G": sol.red.K, "gains/red/H": sol.red.L,
        "riccati/P": sol.P, "riccati/P1": sol.P1, "riccati/c1": sol.c1,
        "riccati/P2": sol.P2, "riccati/c2": sol.c2,
    }  # fmt: skip


def _lq_shapes(game: LQGame) -> dict[str, tuple[int, ...]]:
    S = 1 if game.horizon is None else game.horizon
    S1 = 1 if game.horizon is None else game.horizon + 1
    b, r, d = game.blue, game.red, game.d
    return {
        "gains/blue/K": (S, b.p, b.n), "gains/blue/L": (S, b.p, d),
        "gains/red/G": (S, r.p, r.n), "gains/red/H": (S, r.p, d),
        "riccati/P": (S1, d, d), "riccati/P1": (S1, b.n, b.n), "riccati/c1": (S1,),
        "riccati/P2": (S1, r.n, r.n), "riccati/c2": (S1,),
    }  # fmt: skip


def _kind_header(a: h5py.AttributeManager, kind: str, text: str, name: str, horizon: int | None,
                 discount: float) -> None:  # fmt: skip
    """The root attributes a results file of another kind than the grid's begins with: format,
    kind, version, the game's text, hash and name, creation time, horizon, discount."""
    a["format"], a["format_version"], a["kind"] = FORMAT, FORMAT_VERSION, kind
    a["mftg_version"] = __version__
    a["game_yaml"], a["game_sha256"] = text, sha256(text)
    a["game_name"] = name
    a["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    a["horizon"] = "infinite" if horizon is None else int(horizon)
    a["discount"] = float(discount)


def write_lq_solution(
    sol: LQSolution, game: LQGame, path: Path, options: dict[str, object] | None = None,
    seconds: float = 0.0,
) -> Path:  # fmt: skip
    """Write an LQ game's solution atomically to ``path`` (the schema above)."""
    path = Path(path)
    comp = {"compression": "gzip", "compression_opts": _GZIP_LEVEL, "shuffle": True}
    with atomic_path(path) as tmp:
        sink = SafeFile(tmp)
        try:
            with interrupts.deferred(), h5py.File(sink, "w") as f:
                a = f.attrs
                _kind_header(a, LQ_KIND, game.text, game.name, game.horizon, game.discount)
                a["solve_seconds"] = float(seconds)
                a["options"] = json.dumps(dict(options or {}))
                a["value"] = a["lower_value"] = a["upper_value"] = float(sol.value)
                a["mean_value"] = float(sol.mean_value)
                if sol.residual is not None and sol.iterations is not None:
                    a["residual"], a["iterations"] = float(sol.residual), int(sol.iterations)
                for name, data in _lq_tables(sol).items():
                    if sink.error is not None:
                        break
                    f.create_dataset(name, data=np.asarray(data, dtype=np.float64),
                                     **comp if data.size > 1 else {})  # fmt: skip
        finally:
            sink.close()
    return path


def is_lq_results(path: Path) -> bool:
    """Whether ``path`` is a results file of the linear-quadratic kind (its ``kind``
    attribute). Never raises: a file that cannot be read is not (the ordinary reader then
    reports why)."""
    try:
        if not Path(path).is_file() or not h5py.is_hdf5(path):
            return False
        with h5py.File(path, "r") as f:
            return _plain(f.attrs.get("kind")) == LQ_KIND
    except (OSError, ValueError, TypeError):
        return False


def _embedded_game_problems(attrs: dict[str, object], game: Any, path: Path) -> list[str]:
    """The ``horizon``, ``discount`` and ``game_name`` attributes against the embedded game
    (an LQ or a finite-state one), one line each that differs."""
    want = {"horizon": "infinite" if game.horizon is None else game.horizon,
            "discount": game.discount, "game_name": game.name}  # fmt: skip
    return [f"{path}: attribute {key!r} is {_show(attrs.get(key))}, but the embedded game's is "
            f"{_show(v)}" for key, v in want.items() if attrs.get(key) != v]  # fmt: skip


def _typed_attr_problems(attrs: dict[str, object], spec: dict[str, type], path: Path) -> list[str]:
    """One line per attribute of ``spec`` that is missing or not of its type (a float: a
    finite number; never a bool)."""
    problems = []
    for key, typ in spec.items():
        v = attrs.get(key)
        if v is None:
            problems.append(f"{path}: attribute {key!r} is missing")
        elif isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v)
                                         if typ is float else isinstance(v, typ)):  # fmt: skip
            problems.append(f"{path}: attribute {key!r} is {_show(v)}, not {_TYPE_NAMES[typ]}")
    return problems


def _lq_header(f: h5py.File, path: Path) -> tuple[dict[str, object], LQGame]:
    """The attributes of an LQ results file, checked, and its embedded game (validated)."""
    from ..linear_quadratic.model import load_lq

    attrs = _root_attrs(f, path)
    _check_format(attrs, path)
    problems = _typed_attr_problems(attrs, _LQ_ATTRS, path)
    if attrs.get("kind") != LQ_KIND:
        problems.append(f"{path}: attribute 'kind' is {_show(attrs.get('kind'))}, not {LQ_KIND!r}")
    text, digest = attrs.get("game_yaml"), attrs.get("game_sha256")
    if isinstance(text, str) and isinstance(digest, str) and digest != sha256(text):
        problems.append(f"{path}: the embedded game text does not match its game_sha256")
    if problems:
        raise UserError(problems)
    assert isinstance(text, str)
    game = load_lq(text, f"{path}:game_yaml")
    problems += _embedded_game_problems(attrs, game, path)
    values = {k: attrs[k] for k in ("value", "lower_value", "upper_value")}
    if len(set(values.values())) != 1:
        problems.append(f"{path}: value, lower_value and upper_value differ ({values}): the "
                        "coordinator game of an LQ game has one value")  # fmt: skip
    _json_attr(attrs, "options", path, problems)
    if problems:
        raise UserError(problems)
    return attrs, game


def _lq_data(f: h5py.File, path: Path, game: LQGame) -> dict[str, np.ndarray]:
    """Every table, checked for presence, dtype, shape and memory before any is read, then
    finite."""
    specs = [TableSpec(n, shape, "values") for n, shape in _lq_shapes(game).items()]
    found = [_layout(f, spec, path) for spec in specs]
    problems = [p for p in found if isinstance(p, str)]
    extra: list[str] = []
    f.visit(lambda name: extra.append(name) if isinstance(f[name], h5py.Dataset)
            and name not in _lq_shapes(game) else None)  # fmt: skip
    problems += [f"{path}: dataset /{n} is not part of a linear-quadratic results file"
                 for n in extra]  # fmt: skip
    if problems:
        raise UserError(problems)
    need, limit = sum(s.nbytes for s in specs), memory_limit(None)
    if need > limit:
        raise ResourceError(f"{path}: its tables would need {format_bytes(need)} of memory, over "
                            f"the limit of {format_bytes(limit)}")  # fmt: skip
    data = {}
    for spec, d in zip(specs, found, strict=True):
        assert isinstance(d, h5py.Dataset)
        a = _read(d, spec.name, path)
        if not np.all(np.isfinite(a)):
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
            problems.append(f"{path}: /{spec.name}[{', '.join(map(str, bad))}] is "
                            f"{float(a[bad])!r}: not finite")  # fmt: skip
        data[spec.name] = a
    if problems:
        raise UserError(problems)
    return data


def read_lq_solution(path: Path) -> tuple[LQSolution, LQGame]:
    """Read a results file of the linear-quadratic kind, checked as untrusted input (the schema
    above): every problem a UserError line ``RESULT.h5: ...`` (exit 2)."""
    from ..linear_quadratic.riccati import solve

    path = Path(path)
    with _open(path) as f:
        attrs, game = _lq_header(f, path)
        data = _lq_data(f, path, game)
    sol = solve(game)
    problems = []
    for name, want in _lq_tables(sol).items():
        got = data[name]
        diff = float(np.max(np.abs(got - want))) if got.size else 0.0
        if diff > LQ_RTOL * (1.0 + float(np.max(np.abs(want)))):
            problems.append(f"{path}: /{name} differs from the embedded game's solution by up to "
                            f"{diff:.3g} (altered, or written for another game)")  # fmt: skip
    for key in ("value", "mean_value"):
        v, want_v = float(attrs[key]), getattr(sol, key)  # type: ignore[arg-type]
        if abs(v - want_v) > LQ_RTOL * (1.0 + abs(want_v)):
            problems.append(f"{path}: attribute {key!r} is {v!r}, but the embedded game's "
                            f"solution has {want_v!r}")  # fmt: skip
    if problems:
        raise UserError(problems)
    return sol, game


def describe_lq(path: Path) -> dict[str, object]:
    """``mftg inspect`` of an LQ results file: provenance (as :func:`describe`), the value, the
    infinite horizon's residual and iterations, and the datasets; the whole file checked as
    :func:`read_lq_solution` does."""
    path = Path(path)
    sol, game = read_lq_solution(path)
    datasets: list[dict[str, object]] = []
    with _open(path) as f:
        attrs = _root_attrs(f, path)
        f.visititems(lambda name, obj: datasets.append(_dataset_info(name, obj))
                     if isinstance(obj, h5py.Dataset) else None)  # fmt: skip
    options = json.loads(str(attrs.get("options", "{}")))
    b, r = game.blue, game.red
    return {
        "path": str(path), "file_bytes": path.stat().st_size, "format": attrs["format"],
        "format_version": attrs["format_version"], "kind": LQ_KIND,
        "mftg_version": attrs.get("mftg_version"), "game_name": game.name,
        "game_sha256": attrs["game_sha256"], "created": attrs.get("created"),
        "horizon": "infinite" if game.horizon is None else game.horizon,
        "discount": game.discount,
        "dimensions": {"n1": b.n, "p1": b.p, "n2": r.n, "p2": r.p, "d": game.d},
        "value": sol.value, "lower_value": sol.value, "upper_value": sol.value,
        "mean_value": sol.mean_value, "residual": sol.residual, "iterations": sol.iterations,
        "solve_seconds": attrs.get("solve_seconds"), "options": options,
        "game_yaml": game.text, "datasets": datasets,
    }  # fmt: skip


# --------------------------------------------------------------------------- learned kind
#
# A learned solution (issue 29; docs/results-file.md, "The learned kind"): ``format``,
# ``format_version``, ``mftg_version``, ``game_yaml``/``game_sha256``, ``game_name``, ``created``,
# ``kind = "learned"``, ``horizon`` (``T`` or ``"infinite"``), ``discount``, ``seed``,
# ``learn_seconds``, ``options`` (the training options, JSON), ``architecture`` (JSON: per team
# the network and its sizes) and ``certificates`` (JSON: what ``mftg certify`` found for both
# teams when learning ended, or ``{}``); the tables (float64):
#
# - ``/params/blue/{W1, b1, W2, b2, W3, b3}``, ``/params/red/...``: the networks' weights
#   (shapes in :mod:`mftg_cli.learned.policy`, against the architecture and the game's sizes);
# - ``/training/curve: (n, 6)``: per iteration the columns of
#   :data:`mftg_cli.learned.solution.CURVE_COLUMNS`.
#
# Reading checks the attributes, the hash, the game (compiled again), the architecture against the
# game's states and actions, every table's presence, dtype and shape before any is read, and
# every number finite.

LEARNED_KIND = "learned"
_LEARNED_ATTRS: dict[str, type] = {"kind": str, "game_yaml": str, "game_sha256": str,
                                   "seed": int, "architecture": str}  # fmt: skip


def write_learned_solution(sol: object, game: CompiledGame, path: Path) -> Path:
    """Write a :class:`~mftg_cli.learned.solution.LearnedSolution` atomically to ``path``."""
    from ..learned.solution import LearnedSolution

    assert isinstance(sol, LearnedSolution)
    path = Path(path)
    with atomic_path(path) as tmp:
        sink = SafeFile(tmp)
        try:
            with interrupts.deferred(), h5py.File(sink, "w") as f:
                a = f.attrs
                _kind_header(a, LEARNED_KIND, game.source_text, game.name, game.horizon,
                             game.discount)  # fmt: skip
                a["seed"] = int(sol.seed)
                a["learn_seconds"] = float(sol.seconds)
                a["options"] = json.dumps(sol.options)
                a["architecture"] = json.dumps({s: sol.arch[s].to_json() for s in sol.arch})
                a["certificates"] = json.dumps(sol.certificates)
                for side, params in sol.params.items():
                    for name, data in params.items():
                        if sink.error is None:
                            f.create_dataset(f"params/{side}/{name}",
                                             data=np.asarray(data, dtype=np.float64))  # fmt: skip
                if sink.error is None:
                    f.create_dataset("training/curve", data=np.asarray(sol.curve, np.float64))
        finally:
            sink.close()
    return path


def results_kind(path: Path) -> str | None:
    """The ``kind`` attribute of a results file (None: a grid solution, or not readable: the
    ordinary reader then reports why). Never raises."""
    try:
        if not Path(path).is_file() or not h5py.is_hdf5(path):
            return None
        with h5py.File(path, "r") as f:
            k = _plain(f.attrs.get("kind"))
            return k if isinstance(k, str) else None
    except (OSError, ValueError, TypeError):
        return None


def is_learned_results(path: Path) -> bool:
    return results_kind(path) == LEARNED_KIND


def _learned_arch(raw: object, game: CompiledGame, path: Path) -> dict[str, object]:
    from ..learned.policy import Architecture

    problems: list[str] = []
    out: dict[str, object] = {}
    teams = {"blue": game.blue, "red": game.red}
    sets = 1 if game.horizon is None else game.horizon
    if not isinstance(raw, dict) or set(raw) != {"blue", "red"}:
        raise UserError(f"{path}: attribute 'architecture' must name the networks of blue and red")
    for side, team in teams.items():
        a = raw[side]
        keys = ("sets", "inputs", "hidden", "states", "actions")
        if not isinstance(a, dict) or not all(_positive_int(a.get(k)) for k in keys):
            problems.append(f"{path}: architecture.{side} must give positive integers {keys}")
            continue
        want = {"sets": sets, "inputs": game.blue.n_states + game.red.n_states,
                "states": team.n_states, "actions": team.n_actions}  # fmt: skip
        for k, v in want.items():
            if a[k] != v:
                problems.append(f"{path}: architecture.{side}.{k} is {a[k]}, but the embedded "
                                f"game needs {v}")  # fmt: skip
        if a["hidden"] > 4096:
            problems.append(f"{path}: architecture.{side}.hidden is {a['hidden']} (at most 4096)")
        out[side] = Architecture(*(int(a[k]) for k in keys))
    if problems:
        raise UserError(problems)
    return out


def _positive_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


def read_learned_solution(path: Path) -> tuple[LearnedSolution, CompiledGame]:
    """Read a results file of the learned kind, checked as untrusted input (the schema above):
    ``(LearnedSolution, CompiledGame)``; every problem a UserError line naming the file."""
    from ..game.compile import compile_game
    from ..learned.policy import Architecture
    from ..learned.solution import CURVE_COLUMNS, LearnedSolution

    path = Path(path)
    with _open(path) as f:
        attrs = _root_attrs(f, path)
        _check_format(attrs, path)
        problems = _typed_attr_problems(attrs, _LEARNED_ATTRS, path)
        if problems:
            raise UserError(problems)
        if attrs["kind"] != LEARNED_KIND:
            raise UserError(f"{path}: attribute 'kind' is {_show(attrs['kind'])}, not "
                            f"{LEARNED_KIND!r}")  # fmt: skip
        text = str(attrs["game_yaml"])
        if attrs["game_sha256"] != sha256(text):
            raise UserError(f"{path}: the embedded game text does not match its game_sha256")
        game = compile_game(text, f"{path}:game_yaml")
        problems += _embedded_game_problems(attrs, game, path)
        options = _json_attr(attrs, "options", path, problems)
        certs = _json_attr(attrs, "certificates", path, problems)
        arch_raw = _json_attr(attrs, "architecture", path, problems)
        if problems:
            raise UserError(problems)
        arch = _learned_arch(arch_raw, game, path)
        specs = [TableSpec(f"params/{side}/{n}", shape, "values")
                 for side, a in arch.items() if isinstance(a, Architecture)
                 for n, shape in a.shapes().items()]  # fmt: skip
        curve = f.get("training/curve")
        if not isinstance(curve, h5py.Dataset) or curve.ndim != 2 or \
                curve.shape[1] != len(CURVE_COLUMNS):  # fmt: skip
            problems.append(f"{path}: /training/curve must be an (n, {len(CURVE_COLUMNS)}) table")
        found = [_layout(f, spec, path) for spec in specs]
        problems += [p for p in found if isinstance(p, str)]
        if problems:
            raise UserError(problems)
        need, limit = sum(s.nbytes for s in specs), memory_limit(None)
        if need > limit:
            raise ResourceError(f"{path}: its weights would need {format_bytes(need)} of memory, "
                                f"over the limit of {format_bytes(limit)}")  # fmt: skip
        params: dict[str, dict[str, np.ndarray]] = {"blue": {}, "red": {}}
        for spec, d in zip(specs, found, strict=True):
            assert isinstance(d, h5py.Dataset)
            a = _read(d, spec.name, path)
            if not np.all(np.isfinite(a)):
                problems.append(f"{path}: /{spec.name} holds a value that is not finite")
            _, side, name = spec.name.split("/")
            params[side][name] = a
        assert isinstance(curve, h5py.Dataset)
        cv = _read(curve, "training/curve", path)
    if problems:
        raise UserError(problems)
    sol = LearnedSolution(
        params=params, arch={s: a for s, a in arch.items() if isinstance(a, Architecture)},
        available={"blue": game.blue.available, "red": game.red.available},
        horizon=game.horizon, discount=game.discount, curve=cv, seed=int(attrs["seed"]),  # type: ignore[call-overload]
        options=options if isinstance(options, dict) else {},
        certificates=certs if isinstance(certs, dict) else {}, game_yaml=text,
        game_name=game.name, seconds=float(attrs.get("learn_seconds", 0.0)),  # type: ignore[arg-type]
    )  # fmt: skip
    return sol, game


def describe_learned(path: Path) -> dict[str, object]:
    """``mftg inspect`` of a learned results file: provenance, the training options and
    architecture, the training curve's last row, the certificates and the datasets."""
    from ..learned.solution import CURVE_COLUMNS, LearnedSolution

    path = Path(path)
    sol, game = read_learned_solution(path)
    assert isinstance(sol, LearnedSolution)
    datasets: list[dict[str, object]] = []
    with _open(path) as f:
        attrs = _root_attrs(f, path)
        f.visititems(lambda name, obj: datasets.append(_dataset_info(name, obj))
                     if isinstance(obj, h5py.Dataset) else None)  # fmt: skip
    last = dict(zip(CURVE_COLUMNS, sol.curve[-1].tolist(), strict=True)) if sol.curve.size else {}
    return {
        "path": str(path), "file_bytes": path.stat().st_size, "format": attrs["format"],
        "format_version": attrs["format_version"], "kind": LEARNED_KIND,
        "mftg_version": attrs.get("mftg_version"), "game_name": game.name,
        "game_sha256": attrs["game_sha256"], "created": attrs.get("created"),
        "horizon": "infinite" if game.horizon is None else game.horizon,
        "discount": game.discount, "seed": sol.seed, "learn_seconds": sol.seconds,
        "options": sol.options, "architecture": {s: a.to_json() for s, a in sol.arch.items()},
        "training": {"iterations": int(sol.curve.shape[0]), "last": last},
        "certificates": sol.certificates, "game_yaml": game.source_text, "datasets": datasets,
    }  # fmt: skip
