"""The results file: the one module that writes and reads solutions as HDF5.

Schema (format ``mftg-solution``, version 1; readable with h5py alone):

- root attributes: ``format``, ``format_version``, ``mftg_version``, ``game_yaml`` (the game
  file's full text), ``game_sha256``, ``game_name``, ``resolution_blue``, ``resolution_red``,
  ``created`` (ISO 8601), ``solve_seconds``, ``options`` and ``timings`` (JSON objects)
- ``/grid/blue: (G_mu, |X|)``, ``/grid/red: (G_nu, |Y|)`` float64, attribute ``states``
- ``/values/lower``, ``/values/upper: (T+1, G_mu, G_nu)``
- ``/policies/{blue_maxmin, red_maxmin_reply, red_minmax, blue_minmax_reply}/target:
  (T, G_mu, G_nu, |X| or |Y|)`` and ``/local: (T, G_mu, G_nu, |X|, |U|)`` (Red: ``|Y|, |V|``),
  attributes ``states`` and ``actions``

Datasets are gzip-compressed (with the shuffle filter). Files are written to a temporary file in
the target folder and renamed when complete, so an interrupted write leaves nothing behind.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np

from . import __version__
from .errors import UserError
from .game import CompiledGame
from .solution import POLICY_NAMES, PolicyTable, Solution

FORMAT = "mftg-solution"
FORMAT_VERSION = 1
_GZIP_LEVEL = 1  # policies dominate the size; level 1 is ~3x faster than 4 for ~5% more bytes


def sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def check_writable(path: Path, option: str = "--output") -> None:
    """Refuse (exit 2) an output path whose folder does not exist or cannot be written."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise UserError(f"{option}: {path} is a directory")
    if not parent.is_dir():
        raise UserError(f"{option}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise UserError(f"{option}: folder {parent} is not writable")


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
        for name in POLICY_NAMES:
            team = game.blue if name.startswith("blue") else game.red
            g = f.create_group(f"policies/{name}")
            g.attrs["states"] = list(team.states)
            g.attrs["actions"] = list(team.actions)
            g.create_dataset("target", data=sol.policies[name].target, **comp)
            g.create_dataset("local", data=sol.policies[name].local, **comp)
    return path


def _open(path: Path) -> h5py.File:
    path = Path(path)
    if not path.exists():
        raise UserError(f"{path}: no such results file")
    if path.is_dir():
        raise UserError(f"{path}: is a directory, not a results file")
    if not h5py.is_hdf5(path):
        raise UserError(f"{path}: not an HDF5 file (expected a results file from `mftg solve`)")
    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise UserError(f"{path}: cannot be read as HDF5 (truncated or damaged?): {e}") from None


def read_attrs(path: Path) -> dict[str, object]:
    """The root attributes of a results file, checked for format and version."""
    with _open(path) as f:
        return _attrs(f, Path(path))


def _attrs(f: h5py.File, path: Path) -> dict[str, object]:
    attrs = {k: _plain(v) for k, v in f.attrs.items()}
    fmt = attrs.get("format")
    if fmt != FORMAT:
        raise UserError(f"{path}: format is {fmt!r}, not {FORMAT!r} (not a results file of mftg)")
    ver = attrs.get("format_version")
    if ver != FORMAT_VERSION:
        raise UserError(
            f"{path}: format_version {ver} is not supported (this mftg reads {FORMAT_VERSION})"
        )
    for key in ("game_yaml", "resolution_blue", "resolution_red"):
        if key not in attrs:
            raise UserError(f"{path}: attribute {key!r} is missing")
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
        data = np.asarray(f[name][()], dtype=np.float64)
    except (OSError, KeyError, TypeError) as e:
        raise UserError(f"{path}: dataset /{name} cannot be read (damaged?): {e}") from None
    if data.shape != shape:
        raise UserError(f"{path}: dataset /{name} has shape {data.shape}, expected {shape}")
    return data


def read_solution(path: Path, load_policies: bool = True) -> tuple[Solution, CompiledGame]:
    """Read a results file and compile its embedded game. Problems are UserErrors (exit 2)."""
    from .compile import compile_game

    path = Path(path)
    with _open(path) as f:
        attrs = _attrs(f, path)
        text = str(attrs["game_yaml"])
        if "game_sha256" in attrs and attrs["game_sha256"] != sha256(text):
            raise UserError(f"{path}: the embedded game text does not match its game_sha256")
        game = compile_game(text, f"{path}:game_yaml")
        Rb, Rr = int(attrs["resolution_blue"]), int(attrs["resolution_red"])  # type: ignore[call-overload]
        from .simplex import grid_size

        X, Y = game.blue.n_states, game.red.n_states
        Gm, Gn = grid_size(X, Rb), grid_size(Y, Rr)
        T = game.horizon
        grid_b = _dataset(f, "grid/blue", path, (Gm, X))
        grid_r = _dataset(f, "grid/red", path, (Gn, Y))
        lower = _dataset(f, "values/lower", path, (T + 1, Gm, Gn))
        upper = _dataset(f, "values/upper", path, (T + 1, Gm, Gn))
        policies: dict[str, PolicyTable] = {}
        if load_policies:
            for name in POLICY_NAMES:
                team = game.blue if name.startswith("blue") else game.red
                S, A = team.n_states, team.n_actions
                policies[name] = PolicyTable(
                    target=_dataset(f, f"policies/{name}/target", path, (T, Gm, Gn, S)),
                    local=_dataset(f, f"policies/{name}/local", path, (T, Gm, Gn, S, A)),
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


def check_same_game(sol: Solution, game_text: str, game_path: str, result_path: Path) -> None:
    """Refuse a game file whose text differs from the one embedded in a results file."""
    if sha256(game_text) != sha256(sol.game_yaml):
        raise UserError(
            f"{game_path}: differs from the game embedded in {result_path} "
            "(solve it again, or pass the matching game file)"
        )
