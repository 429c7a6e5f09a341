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

Datasets are gzip-compressed (with the shuffle filter). Files are written to a temporary file in
the target folder and renamed when complete, so an interrupted write leaves nothing behind.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
from pathlib import Path

import h5py
import numpy as np

from .._version import __version__
from ..coordinator.solution import POLICY_NAMES, PolicyTable, Solution
from ..errors import UserError
from ..game.compiled import CompiledGame
from .outputs import atomic_path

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
    comp = {"compression": "gzip", "compression_opts": _GZIP_LEVEL, "shuffle": True}
    options = dict(options or {})
    if policies_kept(sol) != "full":  # readers find the absent tables announced here
        options["policies"] = policies_kept(sol)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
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
        for side, grid in (("blue", sol.grid_blue), ("red", sol.grid_red)):
            d = f.create_dataset(f"grid/{side}", data=grid)
            d.attrs["states"] = list(getattr(game, side).states)
        f.create_dataset("values/lower", data=sol.lower, **comp)
        f.create_dataset("values/upper", data=sol.upper, **comp)
        for name in POLICY_NAMES if sol.policies else ():
            team = game.blue if name.startswith("blue") else game.red
            g = f.create_group(f"policies/{name}")
            g.attrs["states"] = list(team.states)
            g.attrs["actions"] = list(team.actions)
            g.create_dataset("target", data=sol.policies[name].target, **comp)
            local = sol.policies[name].local
            if local is not None:
                g.create_dataset("local", data=local, **comp)
    return path


def policies_kept(sol: Solution) -> str:
    """``"full"``, ``"targets"`` or ``"none"``: which policy tables ``sol`` holds."""
    if not sol.policies:
        return "none"
    return "full" if all(p.local is not None for p in sol.policies.values()) else "targets"


def _open(path: Path) -> h5py.File:
    path = Path(path)
    if not path.exists():
        raise UserError(f"{path}: no such results file")
    if path.is_dir():
        raise UserError(f"{path}: is a directory, not a results file")
    try:
        is_hdf5 = h5py.is_hdf5(path)
    except OSError as e:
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


def _attrs(f: h5py.File, path: Path) -> dict[str, object]:
    try:
        attrs = {k: _plain(v) for k, v in f.attrs.items()}
    except (OSError, TypeError, ValueError) as e:  # UnicodeDecodeError is a ValueError
        raise UserError(
            f"{path}: the attributes cannot be read (damaged?): {_one_line(e)}"
        ) from None
    fmt = attrs.get("format")
    if fmt != FORMAT:
        raise UserError(f"{path}: format is {fmt!r}, not {FORMAT!r} (not a results file of mftg)")
    ver = attrs.get("format_version")
    if ver != FORMAT_VERSION:
        raise UserError(
            f"{path}: format_version {ver!r} is not supported (this mftg reads {FORMAT_VERSION})"
        )
    problems = []
    for key in ("game_yaml", "resolution_blue", "resolution_red"):
        if key not in attrs:
            problems.append(f"{path}: attribute {key!r} is missing")
    if not isinstance(attrs.get("game_yaml", ""), str):
        problems.append(f"{path}: attribute 'game_yaml' is not text")
    for key in ("resolution_blue", "resolution_red"):
        v = attrs.get(key, 1)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            problems.append(f"{path}: attribute {key!r} is {v!r}, not a positive integer")
    v = attrs.get("solve_seconds", 0.0)
    if isinstance(v, bool) or not isinstance(v, int | float):
        problems.append(f"{path}: attribute 'solve_seconds' is {v!r}, not a number")
    if problems:
        raise UserError(problems)
    return attrs


def _plain(v: object) -> object:
    if isinstance(v, bytes):
        return v.decode("utf-8")
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return [_plain(x) for x in v.tolist()]
    return v


def _dataset(f: h5py.File, name: str, path: Path, shape: tuple[int, ...]) -> np.ndarray:
    if name not in f:
        raise UserError(f"{path}: dataset /{name} is missing")
    try:
        obj = f[name]
    except (OSError, KeyError) as e:
        raise UserError(f"{path}: /{name} cannot be read (damaged?): {_one_line(e)}") from None
    if not isinstance(obj, h5py.Dataset):
        raise UserError(f"{path}: /{name} is not a dataset")
    if obj.dtype.kind not in "fiu":
        raise UserError(f"{path}: dataset /{name} holds {obj.dtype}, not numbers")
    try:
        data = np.asarray(obj[()], dtype=np.float64)
    except (OSError, KeyError, TypeError, ValueError) as e:
        raise UserError(
            f"{path}: dataset /{name} cannot be read (damaged?): {_one_line(e)}"
        ) from None
    if data.shape != shape:
        raise UserError(f"{path}: dataset /{name} has shape {data.shape}, expected {shape}")
    return data


def read_solution(path: Path, load_policies: bool = True) -> tuple[Solution, CompiledGame]:
    """Read a results file and compile its embedded game. Problems are UserErrors (exit 2)."""
    from ..game.compile import compile_game

    path = Path(path)
    with _open(path) as f:
        attrs = _attrs(f, path)
        text = str(attrs["game_yaml"])
        if "game_sha256" in attrs and attrs["game_sha256"] != sha256(text):
            raise UserError(f"{path}: the embedded game text does not match its game_sha256")
        game = compile_game(text, f"{path}:game_yaml")
        Rb, Rr = int(attrs["resolution_blue"]), int(attrs["resolution_red"])  # type: ignore[call-overload]
        from ..coordinator.simplex import grid_size

        X, Y = game.blue.n_states, game.red.n_states
        Gm, Gn = grid_size(X, Rb), grid_size(Y, Rr)
        T = game.horizon
        grid_b = _dataset(f, "grid/blue", path, (Gm, X))
        grid_r = _dataset(f, "grid/red", path, (Gn, Y))
        lower = _dataset(f, "values/lower", path, (T + 1, Gm, Gn))
        upper = _dataset(f, "values/upper", path, (T + 1, Gm, Gn))
        policies: dict[str, PolicyTable] = {}
        kept = _policies_option(attrs)
        if load_policies and kept != "none":
            for name in POLICY_NAMES:
                team = game.blue if name.startswith("blue") else game.red
                S, A = team.n_states, team.n_actions
                policies[name] = PolicyTable(
                    target=_dataset(f, f"policies/{name}/target", path, (T, Gm, Gn, S)),
                    local=None
                    if kept == "targets"
                    else _dataset(f, f"policies/{name}/local", path, (T, Gm, Gn, S, A)),
                )
        meta = {k: v for k, v in attrs.items() if k not in ("game_yaml",)}
    sol = Solution(
        game_yaml=text,
        resolution_blue=Rb,
        resolution_red=Rr,
        grid_blue=grid_b,
        grid_red=grid_r,
        lower=lower,
        upper=upper,
        policies=policies,
        solve_seconds=float(attrs.get("solve_seconds", 0.0)),  # type: ignore[arg-type]
        meta=meta,
    )
    return sol, game


def _policies_option(attrs: dict[str, object]) -> str:
    """The ``policies`` entry of the ``options`` attribute (``"full"`` when absent)."""
    try:
        opts = json.loads(str(attrs.get("options") or "{}"))
    except ValueError:
        return "full"
    kept = opts.get("policies", "full") if isinstance(opts, dict) else "full"
    return kept if kept in ("full", "targets", "none") else "full"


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


#: Every dataset a results file holds (schema in the module docstring).
DATASETS = (
    "grid/blue",
    "grid/red",
    "values/lower",
    "values/upper",
    *(f"policies/{name}/{part}" for name in POLICY_NAMES for part in ("target", "local")),
)


def _json_attr(attrs: dict[str, object], key: str, path: Path, problems: list[str]) -> object:
    raw = attrs.get(key)
    if raw is None:
        return None
    try:
        return json.loads(str(raw))
    except ValueError:
        problems.append(f"{path}: attribute {key!r} is not JSON")
        return raw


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


def _check_shapes(shapes: dict[str, tuple[int, ...]], rb: int, rr: int, path: Path) -> list[str]:
    """Consistency of the tables with each other and with the resolutions (no game needed)."""
    out: list[str] = []
    gb, gr = shapes["grid/blue"], shapes["grid/red"]
    if len(gb) != 2 or len(gr) != 2:
        return [f"{path}: /grid/blue and /grid/red must be (points, states) tables"]
    (gm, x), (gn, y) = gb, gr
    for team, g, s, r in (("blue", gm, x, rb), ("red", gn, y, rr)):
        if s >= 1 and g != math.comb(r + s - 1, s - 1):
            out.append(
                f"{path}: /grid/{team} has {g} points, but resolution {r} over {s} states "
                f"gives {math.comb(r + s - 1, s - 1)}"
            )
    lower = shapes["values/lower"]
    for name in ("values/lower", "values/upper"):
        if len(shapes[name]) != 3 or shapes[name][1:] != (gm, gn) or shapes[name] != lower:
            out.append(
                f"{path}: /{name} has shape {shapes[name]}, expected (T+1, {gm}, {gn}) "
                "like /values/lower"
            )
    T = lower[0] - 1 if lower else 0
    for name in POLICY_NAMES:
        s = x if name.startswith("blue") else y
        tgt, loc = shapes[f"policies/{name}/target"], shapes[f"policies/{name}/local"]
        if tgt != (T, gm, gn, s):
            out.append(f"{path}: /policies/{name}/target has shape {tgt}, expected "
                       f"{(T, gm, gn, s)}")  # fmt: skip
        if len(loc) != 5 or loc[:4] != (T, gm, gn, s):
            out.append(f"{path}: /policies/{name}/local has shape {loc}, expected "
                       f"{(T, gm, gn, s)} + (actions,)")  # fmt: skip
    return out


def describe(path: Path) -> dict[str, object]:
    """Provenance and table layout of a results file, read with h5py alone (nothing compiled).

    Returns ``path, file_bytes, format, format_version, mftg_version, game_name, game_sha256,
    created, resolution {blue, red}, grid_points {blue, red}, horizon, solve_seconds, options,
    timings, game_yaml`` and ``datasets``: one ``{path, shape, dtype, compression,
    compression_opts, shuffle, chunks, stored_bytes}`` (plus ``states``/``actions`` where
    stored) per dataset, in file order. A file that is not a complete, consistent results file
    (wrong format or version, a missing or misshapen table, text not matching ``game_sha256``)
    is a :class:`UserError` listing every problem.
    """
    path = Path(path)
    problems: list[str] = []
    with _open(path) as f:
        attrs = _attrs(f, path)
        datasets: list[dict[str, object]] = []
        shapes: dict[str, tuple[int, ...]] = {}

        def visit(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset):
                datasets.append(_dataset_info(name, obj))
                shapes[name] = tuple(obj.shape)

        try:
            f.visititems(visit)
        except (OSError, KeyError, TypeError, ValueError) as e:
            raise UserError(
                f"{path}: the tables cannot be listed (damaged?): {_one_line(e)}"
            ) from None
    kept = _policies_option(attrs)
    absent_ok = {  # tables a --policies targets|none solve does not write
        name
        for name in DATASETS
        if (kept == "none" and name.startswith("policies/"))
        or (kept == "targets" and name.endswith("/local"))
    }
    missing = [name for name in DATASETS if name not in shapes and name not in absent_ok]
    shapes_ok = all(name in shapes for name in DATASETS)
    problems += [f"{path}: dataset /{name} is missing" for name in missing]
    for d in datasets:
        if d["dtype"] != "float64" and str(d["path"])[1:] in DATASETS:
            problems.append(f"{path}: dataset {d['path']} holds {d['dtype']}, not float64")
    rb, rr = int(attrs["resolution_blue"]), int(attrs["resolution_red"])  # type: ignore[call-overload]
    if not missing and shapes_ok:
        problems += _check_shapes(shapes, rb, rr, path)
    text = str(attrs["game_yaml"])
    digest = attrs.get("game_sha256")
    if digest is not None and digest != sha256(text):
        problems.append(f"{path}: the embedded game text does not match its game_sha256")
    options = _json_attr(attrs, "options", path, problems)
    timings = _json_attr(attrs, "timings", path, problems)
    if problems:
        raise UserError(problems)
    lower = shapes["values/lower"]
    return {
        "path": str(path),
        "file_bytes": path.stat().st_size,
        "format": attrs["format"],
        "format_version": attrs["format_version"],
        "mftg_version": attrs.get("mftg_version"),
        "game_name": attrs.get("game_name"),
        "game_sha256": digest if digest is not None else sha256(text),
        "created": attrs.get("created"),
        "resolution": {"blue": rb, "red": rr},
        "grid_points": {"blue": shapes["grid/blue"][0], "red": shapes["grid/red"][0]},
        "horizon": lower[0] - 1,
        "solve_seconds": attrs.get("solve_seconds"),
        "options": options,
        "timings": timings,
        "policies": kept,
        "absent": sorted(absent_ok),
        "game_yaml": text,
        "datasets": datasets,
    }
