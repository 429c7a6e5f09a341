"""Shared fixtures: the shipped games directory and writing game files into a temporary dir."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

GAMES_DIR = Path(__file__).resolve().parents[1] / "games"
#: the shipped games of finite state spaces: games/*.yaml but the linear-quadratic ones (issue
#: 30), which tests/test_lq_commands.py runs through every command
FINITE_GAMES = sorted(p for p in GAMES_DIR.glob("*.yaml")
                      if "\nlinear_quadratic:" not in p.read_text(encoding="utf-8"))

#: A small valid game; tests derive broken variants from it by replacing one fragment.
BASE_GAME = """\
name: base
horizon: 2
rho: 0.5
define:
  adv: "rho*mu[x1] - (1-rho)*nu[y1]"
blue:
  states: [x1, x2]
  actions: [u1, u2]
  initial: {x1: 0.5, x2: 0.5}
  kernel:
    x1:
      u1: {x1: "0.5*(1 + adv)", x2: "0.5*(1 - adv)"}
      u2: {x2: 1}
    x2:
      u1: {x2: 1}
red:
  states: [y1, y2]
  actions: [v1]
  initial: {y1: 1, y2: 0}
  kernel:
    y1: {v1: {y1: 1}}
    y2: {v1: {y1: 0.5, y2: 0.5}}
reward:
  default: 0
  2: "mu[x2]"
"""


@pytest.fixture
def games_dir() -> Path:
    """``games/`` of the repository."""
    return GAMES_DIR


@pytest.fixture
def base_game() -> str:
    """The text of :data:`BASE_GAME`."""
    return BASE_GAME


@pytest.fixture
def write_game(tmp_path: Path) -> Callable[..., Path]:
    """``write_game(text, name="game.yaml") -> Path`` in a fresh temporary directory."""

    def write(text: str, name: str = "game.yaml") -> Path:
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        return path

    return write


def invoke(command: str, *args: object) -> tuple[int, str, str]:
    """``mftg COMMAND ARGS...`` through typer's CliRunner: ``(exit code, stdout, stderr)``."""
    from typer.testing import CliRunner

    from mftg_cli import cli

    r = CliRunner().invoke(cli.app, [command, *map(str, args)])
    return r.exit_code, r.stdout, r.stderr


def invoke_json(command: str, *args: object) -> dict[str, object]:
    """``mftg COMMAND ARGS... --json``, which must succeed and print one JSON object."""
    import json

    code, out, err = invoke(command, *args, "--json")
    assert code == 0, err
    data = json.loads(out)
    assert isinstance(data, dict)
    return data


def team_split(team: object, n: int) -> tuple[int, ...]:
    """``n`` agents of ``team`` split by its shares (the size rule of the count spaces,
    :func:`mftg_cli.finite.teamspace.split_by_shares`)."""
    from mftg_cli.finite.teamspace import split_by_shares

    return split_by_shares([p.share for p in team.populations], n)  # type: ignore[attr-defined]
