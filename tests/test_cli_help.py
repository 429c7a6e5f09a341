"""The help a user reads: ``mftg -h`` lists every command with a one-line summary, and each
command's help shows its options, flags without a value type (typer 0.29 printed ``--json
<bool>``, as if the flag took a value) and defaults in words typer's markup keeps."""

from __future__ import annotations

import re

import pytest
from typer.testing import CliRunner

from mftg_cli.cli import app

runner = CliRunner()
COMMANDS = ["validate", "solve", "evaluate", "gap", "finite", "certify", "inspect", "plot",
            "sweep"]


def _help(*args: str) -> str:
    r = runner.invoke(app, [*args, "--help"], env={"COLUMNS": "100"})
    assert r.exit_code == 0, r.output
    return r.output


def test_the_app_lists_every_command_once() -> None:
    text = _help()
    for name in COMMANDS:
        assert len(re.findall(rf"^│ {name}\s+\S", text, flags=re.M)) == 1, (name, text)
    assert "<bool>" not in text


@pytest.mark.parametrize("name", COMMANDS)
def test_flags_show_no_value_type(name: str) -> None:
    text = _help(name)
    assert "<bool>" not in text, text
    assert "--help" in text and "Show this message and exit." in text
    # options that take a value still say of what type
    if name in ("solve", "evaluate", "gap", "finite", "sweep"):
        assert re.search(r"--max-memory\s+<str>", text), text


def test_a_flag_given_a_value_is_a_one_line_usage_error() -> None:
    r = runner.invoke(app, ["finite", "games/example2.yaml", "--n1", "1", "--n2", "1", "--json",
                            "true"])  # fmt: skip
    assert r.exit_code == 2
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "unexpected extra argument(s) (true)" in r.stderr, r.stderr
