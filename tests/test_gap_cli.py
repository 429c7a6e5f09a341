"""`mftg gap` through the command line (typer's CliRunner on mftg_cli.cli).

Example 2 of the paper (games/example2.yaml) solved at a low resolution and written as a
results file.
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from mftg_cli import cli
from mftg_cli.coordinator.solver import solve
from mftg_cli.finite.gap import DEFAULT_EPISODES, DEFAULT_EXACT_UP_TO, DEFAULT_NS
from mftg_cli.game.compile import load_game
from mftg_cli.runtime.results_file import write_solution
from tests.conftest import invoke, invoke_json

GAMES = Path(__file__).resolve().parent.parent / "games"
runner = CliRunner()


@pytest.fixture(scope="module")
def result(tmp_path_factory: pytest.TempPathFactory) -> Path:
    game = load_game(GAMES / "example2.yaml")
    path = tmp_path_factory.mktemp("gap") / "example2-50.h5"
    write_solution(solve(game, 50, 50), game, path)
    return path


def run(*args: str | Path | int) -> tuple[int, str, str]:
    return invoke("gap", *args)


def run_json(*args: str | Path | int) -> dict[str, Any]:
    return invoke_json("gap", *args)


def test_json_report(result: Path) -> None:
    data = run_json(result, "--n", "8,16,40")
    assert set(data) >= {"lower_value", "upper_value", "rows", "slope", "slope_stderr"}
    assert "red_slope" not in data
    assert [r["n"] for r in data["rows"]] == [8, 16, 40]
    for r in data["rows"]:
        assert set(r) >= {"side", "n", "n1", "n2", "value", "stderr", "gap", "opponent", "values"}
        assert r["side"] == "blue"
        assert set(r["values"]) == {"minmax", "response", "best-response"}
        assert r["value"] == pytest.approx(min(r["values"].values()), abs=1e-9)
    assert data["slope"] < -0.5


def test_json_both_sides(result: Path) -> None:
    data = run_json(result, "--n", "8,16,40", "--side", "both")
    assert [(r["side"], r["n"]) for r in data["rows"]] == [
        ("blue", 8), ("blue", 16), ("blue", 40), ("red", 8), ("red", 16), ("red", 40)
    ]  # fmt: skip
    assert {"red_slope", "red_slope_stderr"} <= set(data)
    red = run_json(result, "--n", "8,16,40", "--side", "red")
    assert red["slope"] == pytest.approx(data["red_slope"])


def test_table_csv_plot(result: Path, tmp_path: Path) -> None:
    csv_path, png = tmp_path / "g.csv", tmp_path / "g.png"
    code, out, err = run(result, "--n", "8,16", "--csv", csv_path, "--plot", png)
    assert code == 0, err
    assert "best" in out and "response" in out
    # two rows: no rate (issue 27), and so no number beside the paper's
    assert "no rate can be fitted: 2 of 2 rows qualify; a fit needs 3" in out
    assert csv_path.read_text().startswith("side,n,n1,n2,")
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert f"wrote {csv_path}" in err and f"wrote {png}" in err


def test_skipped_best_response_is_reported(result: Path) -> None:
    code, out, err = run(result, "--n", "40", "--exact-up-to", "10", "--episodes", "200")
    assert code == 0, err
    assert "best-response skipped" in out
    data = run_json(result, "--n", "40", "--exact-up-to", "10", "--episodes", "200")
    assert "best-response" in data["rows"][0]["skipped"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--n", "8,x"], "--n: "),
        (["--n", "0"], "--n: "),
        (["--side", "green"], "--side: "),
        (["--episodes", "1"], "--episodes: "),
        (["--exact-up-to", "-1"], "--exact-up-to: "),
        (["--csv", "/nonexistent-folder/g.csv"], "--csv: "),
        (["--plot", "/nonexistent-folder/g.png"], "--plot: "),
    ],
)
def test_bad_options_exit_2_one_line(result: Path, args: list[str], message: str) -> None:
    code, _out, err = run(result, *args)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message), err


def test_missing_results_file(tmp_path: Path) -> None:
    code, _, err = run(tmp_path / "nope.h5")
    assert code == 2 and "no such results file" in err


def test_defaults_agree_with_the_module() -> None:
    params = inspect.signature(cli.gap.gap).parameters
    assert params["episodes"].default == DEFAULT_EPISODES
    assert params["exact_up_to"].default == DEFAULT_EXACT_UP_TO
    # --n defaults to the module's choice (DEFAULT_NS where the best response fits), which its
    # help names
    assert params["n"].default is None
    assert ",".join(map(str, DEFAULT_NS)) in _help_of("gap", "--n")


def _help_of(command: str, option: str) -> str:
    import typer

    click_cmd = typer.main.get_command(cli.app).commands[command]  # type: ignore[attr-defined]
    return next(p.help for p in click_cmd.params if option in p.opts)
