"""`mftg inspect`: a results file's provenance and table layout (results_file.describe), and the
check that a game file is the one embedded in it."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import h5py
import pytest
from typer.testing import CliRunner

from mftg_cli import __version__
from mftg_cli.cli import app
from mftg_cli.runtime.results_file import DATASETS, describe, sha256

GAMES = Path(__file__).resolve().parent.parent / "games"
runner = CliRunner()


@pytest.fixture(scope="module")
def solved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``mftg solve games/example2.yaml`` at blue/red resolutions 12/9."""
    path = tmp_path_factory.mktemp("inspect") / "ex2.h5"
    r = runner.invoke(app, ["solve", str(GAMES / "example2.yaml"), "--blue-resolution", "12",
                            "--red-resolution", "9", "-o", str(path), "-q"])  # fmt: skip
    assert r.exit_code == 0, r.output
    return path


def run(*args: object) -> tuple[int, str, str]:
    r = runner.invoke(app, ["inspect", *map(str, args)])
    return r.exit_code, r.stdout, r.stderr


def test_describe(solved: Path) -> None:
    info = describe(solved)
    text = (GAMES / "example2.yaml").read_text()
    assert info["format"] == "mftg-solution" and info["format_version"] == 1
    assert info["mftg_version"] == __version__ and info["game_name"] == "example2"
    assert info["game_yaml"] == text and info["game_sha256"] == sha256(text)
    assert info["resolution"] == {"blue": 12, "red": 9}
    assert info["grid_points"] == {"blue": 13, "red": 10} and info["horizon"] == 2
    engine = {"kind": "local", "threads": os.cpu_count() or 1}
    game_path = str(GAMES / "example2.yaml")
    assert info["options"] == {"game_path": game_path, "resolution_blue": 12, "resolution_red": 9,
                               "policies": "full", "engine": engine}  # fmt: skip
    assert isinstance(info["timings"], dict) and {"solve", "summary"} <= set(info["timings"])
    assert isinstance(info["solve_seconds"], float) and info["file_bytes"] == solved.stat().st_size
    datasets = {d["path"]: d for d in info["datasets"]}  # type: ignore[union-attr, index]
    assert sorted(datasets) == sorted("/" + name for name in DATASETS)
    assert datasets["/values/lower"]["shape"] == [3, 13, 10]
    assert datasets["/policies/red_minmax/local"]["shape"] == [2, 13, 10, 2, 2]
    assert datasets["/grid/blue"]["states"] == ["x1", "x2"]
    assert datasets["/policies/blue_maxmin/local"]["actions"] == ["u1", "u2"]
    for d in datasets.values():
        assert d["dtype"] == "float64" and d["stored_bytes"] > 0  # type: ignore[operator]
    assert datasets["/values/upper"]["compression"] == "gzip"
    assert datasets["/values/upper"]["shuffle"] is True
    assert datasets["/grid/red"]["compression"] is None


def test_text_output_shows_provenance_and_every_table(solved: Path) -> None:
    code, out, err = run(solved)
    assert code == 0 and err == ""
    info = describe(solved)
    for label in ("format", "mftg_version", "game", "game_sha256", "created", "resolution",
                  "solve_seconds", "options", "timings"):  # fmt: skip
        assert any(line.startswith(label + " ") for line in out.splitlines()), label
    assert str(info["game_sha256"]) in out and "blue 12, red 9 (13 x 10 grid points)" in out
    assert "resolution_blue=12" in out and "solve=" in out
    for name in DATASETS:  # full paths, never truncated to the terminal width
        line = next(x for x in out.splitlines() if x.split()[:1] == ["/" + name])
        assert "float64" in line
    assert "(3, 13, 10)" in out and "gzip 1 + shuffle" in out


def test_json_is_one_object(solved: Path) -> None:
    code, out, _ = run(solved, "--json")
    assert code == 0
    data = json.loads(out)
    assert data == json.loads(json.dumps(describe(solved)))


def test_game_check(solved: Path, tmp_path: Path) -> None:
    code, out, _ = run(solved, "--game", GAMES / "example2.yaml")
    assert code == 0 and "same text as the embedded game" in out
    code, out, _ = run(solved, "--game", GAMES / "example2.yaml", "--json")
    assert json.loads(out)["game_file"] == {"path": str(GAMES / "example2.yaml"), "same_text": True}
    edited = tmp_path / "example2.yaml"
    edited.write_text((GAMES / "example2.yaml").read_text() + "# a comment is a difference\n")
    for game in (edited, GAMES / "example1.yaml"):
        code, out, err = run(solved, "--game", game)
        assert code == 2 and out == ""
        assert err.strip() == f"{game}: differs from the game embedded in {solved} (solve it " \
            "again, or pass the matching game file)"  # fmt: skip
    for game, why in ((tmp_path / "none.yaml", "no such file"), (tmp_path, "is a directory")):
        code, _, err = run(solved, "--game", game)
        assert code == 2 and err.startswith(f"--game: {game}: {why}")


def test_inconsistent_tables_are_refused(solved: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.h5"
    shutil.copy(solved, bad)
    with h5py.File(bad, "a") as f:
        data = f["policies/blue_maxmin/target"][()]
        del f["policies/blue_maxmin/target"]
        f.create_dataset("policies/blue_maxmin/target", data=data[:1])
        f.attrs["resolution_red"] = 8
        options = json.loads(f.attrs["options"])
        f.attrs["options"] = json.dumps({**options, "resolution_red": 8})  # edited to match
    code, _, err = run(bad)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 2, err
    assert lines[0] == f"{bad}: /grid/red has 10 points, but resolution 8 over 2 states gives 9"
    assert lines[1].startswith(f"{bad}: /policies/blue_maxmin/target has shape (1, 13, 10, 2)")
