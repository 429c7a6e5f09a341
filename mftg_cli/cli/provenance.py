"""What every ``mftg inspect`` prints first, whatever the results file's kind (grid,
linear-quadratic, learned): the ``--game`` check, ``--json``, and the provenance rows."""

from __future__ import annotations

import json
from pathlib import Path

from .app import fail, out


def read_game_text(path: Path, option: str) -> str:
    """A game file's text exactly as ``load_game`` reads it (UTF-8, newlines untouched, at most
    the game-file size limit, so ``--game /dev/zero`` is refused rather than read forever)."""
    from ..errors import GameError
    from ..game.yamlload import read_text

    try:
        return read_text(path, "game file")
    except GameError as e:
        fail([f"{option}: {p}" for p in e.problems])
    raise AssertionError("unreachable")


def check_game_or_print_json(
    info: dict[str, object], game: Path | None, result: Path, as_json: bool
) -> bool:
    """``--game GAME``: refuse (exit 2) unless GAME's text is the embedded game's, and note it
    in ``info``; then with ``--json`` print ``info``. True when the JSON was printed (the
    caller is done)."""
    from ..runtime.results_file import check_same_game

    if game is not None:
        text = read_game_text(game, "--game")
        check_same_game(str(info["game_yaml"]), text, str(game), result)
        info["game_file"] = {"path": str(game), "same_text": True}
    if as_json:
        out.print_json(json.dumps(info))
    return as_json


def header_rows(
    info: dict[str, object], game: Path | None, size: str, kind: str, with_kind: bool = True
) -> list[tuple[str, str]]:
    """The first rows: the file and its ``size``, format (and ``kind``), mftg version, the game
    (``kind``: its horizon) and sha256, the ``--game`` file when given, the creation time."""
    fmt = f"{info['format']}, format_version {info['format_version']}"
    rows = [
        ("results file", f"{info['path']} ({size})"),
        ("format", f"{fmt}, kind {info['kind']}" if with_kind else fmt),
        ("mftg_version", str(info["mftg_version"])),
        ("game", f"{info['game_name']} ({kind})"),
        ("game_sha256", str(info["game_sha256"])),
    ]
    if game is not None:
        rows.append(("game file", f"{game}: same text as the embedded game"))
    rows.append(("created", str(info["created"])))
    return rows
