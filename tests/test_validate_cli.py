"""``mftg validate`` through the CLI: a summary and exit 0, or one line per problem and exit 2."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mftg_cli import cli

from .conftest import FINITE_GAMES, GAMES_DIR


def validate(path: Path) -> tuple[int, str]:
    result = CliRunner().invoke(cli.app, ["validate", str(path)])
    return result.exit_code, result.output


def line_of(text: str, fragment: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if fragment in line)


@pytest.mark.parametrize("path", FINITE_GAMES, ids=lambda p: p.stem)
def test_shipped_games_validate(path: Path) -> None:
    code, out = validate(path)
    assert code == 0, out
    assert out.startswith(f"{path.stem}  ({path})") and "joint grid:" in out


def test_summary_content() -> None:
    code, out = validate(GAMES_DIR / "discontinuous.yaml")
    assert code == 0
    for piece in (
        "horizon T = 1 (decisions at t = 0), rho = 0.5",
        "blue: 2 states (x1, x2), 4 actions (u1, u2, u3, u4), 4 pure local policies",
        "available actions: x1: u1, u2; x2: u3, u4",
        "initial mu0 = [0.5, 0.5]",
        "red: 1 state (y1), 1 action (v1), 1 pure local policy",
        "joint grid: 201 x 1 = 201 mean-field pairs",
    ):
        assert piece in out, out
    code, out = validate(GAMES_DIR / "pairwise.yaml")
    assert code == 0 and "3 states (x1, x2, x3), 2 actions (u1, u2), 8 pure local policies" in out


# Each case: (what it breaks, old fragment, new fragment, fragment of the offending line or None
# for line 1, expected "key.path: message" start).
CASES = [
    (
        "row sum",
        "u2: {x2: 1}",
        "u2: {x2: 0.9}",
        "u2: {x2: 0.9}",
        "blue.kernel.x1.u2: row sums to 0.9, not 1 at t=0, mu=[1, 0], nu=[1, 0]",
    ),
    (
        "negative somewhere",
        '{x1: "0.5*(1 + adv)", x2: "0.5*(1 - adv)"}',
        '{x1: "2*adv", x2: "1 - 2*adv"}',
        'x1: "2*adv"',
        "blue.kernel.x1.u1: row has a negative entry x1=-1 at t=0, mu=[0, 1], nu=[1, 0]",
    ),
    (
        "unknown state",
        "u2: {x2: 1}",
        "u2: {x3: 1}",
        "u2: {x3: 1}",
        "blue.kernel.x1.u2.x3: 'x3' is not a blue state (x1, x2)",
    ),
    (
        "import",
        '"0.5*(1 - adv)"',
        "\"__import__('os').system('touch PWNED')\"",
        "PWNED",
        "blue.kernel.x1.u1.x2: expression \"__import__('os').system('touch PWNED')\": "
        "attribute access",
    ),
    (
        "attribute",
        '"0.5*(1 - adv)"',
        '"adv.__class__"',
        "adv.__class__",
        'blue.kernel.x1.u1.x2: expression "adv.__class__": attribute access (.name) is not allowed',
    ),
    (
        "lambda",
        '"0.5*(1 - adv)"',
        '"(lambda: 0.5)()"',
        "lambda",
        'blue.kernel.x1.u1.x2: expression "(lambda: 0.5)()": lambda is not allowed',
    ),
    (
        "unknown key",
        "  actions: [u1, u2]\n",
        "  actions: [u1, u2]\n  colour: blue\n",
        "colour",
        "blue.colour: unknown key (allowed here: populations, states, actions, initial, kernel)",
    ),
    ("missing key", "horizon: 2\n", "", None, "horizon: required key is missing"),
    ("rho high", "rho: 0.5", "rho: 1.5", "rho:", "rho: should be less than 1 (got 1.5)"),
    ("rho zero", "rho: 0.5", "rho: 0", "rho:", "rho: should be greater than 0 (got 0)"),
    (
        "initial sum",
        "{x1: 0.5, x2: 0.5}",
        "{x1: 0.5, x2: 0.6}",
        "x2: 0.6",
        "blue.initial: sums to 1.1, not 1 (tolerance 1e-9)",
    ),
    (
        "red initial sum",
        "{y1: 1, y2: 0}",
        "{y1: 0.9}",
        "y1: 0.9",
        "red.initial: sums to 0.9, not 1 (tolerance 1e-9)",
    ),
]


@pytest.mark.parametrize(
    ("old", "new", "where", "expected"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_invalid_game_exits_2_naming_the_place(
    base_game: str,
    write_game: Callable[..., Path],
    old: str,
    new: str,
    where: str | None,
    expected: str,
) -> None:
    assert base_game.count(old) == 1
    text = base_game.replace(old, new)
    path = write_game(text)
    code, out = validate(path)
    line = 1 if where is None else line_of(text, where)
    assert code == 2, out
    assert "Traceback" not in out
    assert f"{path}:{line}: {expected}" in out.splitlines()[0], out
    assert not (path.parent / "PWNED").exists() and not Path("PWNED").exists()


def test_every_problem_is_one_line(base_game: str, write_game: Callable[..., Path]) -> None:
    text = base_game.replace("rho: 0.5", "rho: 2").replace("horizon: 2", "horizon: -1")
    text = text.replace("  actions: [v1]", "  actions: [v1]\n  extra: 1")
    code, out = validate(write_game(text))
    lines = out.splitlines()
    assert code == 2 and len(lines) == 3, out
    assert all(line.startswith(f"{write_game('x').parent}/game.yaml:") for line in lines)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("name: a\nblue:\n  states: [x1, x2\n", ":4: YAML syntax error:"),
        ("name: a\n\tbad: 1\n", ":2: YAML syntax error:"),
        ("", ":1: the file is empty"),
        ("\n# nothing here\n", ":1: the file is empty"),
    ],
    ids=["unclosed list", "tab", "empty", "comment only"],
)
def test_unreadable_yaml_exits_2(write_game: Callable[..., Path], text: str, expected: str) -> None:
    path = write_game(text)
    code, out = validate(path)
    assert code == 2 and "Traceback" not in out
    assert out.startswith(f"{path}{expected}"), out
    assert len(out.splitlines()) == 1


def test_missing_file_exits_2(tmp_path: Path) -> None:
    code, out = validate(tmp_path / "nope.yaml")
    assert code == 2 and out.strip() == f"{tmp_path / 'nope.yaml'}: no such file"
