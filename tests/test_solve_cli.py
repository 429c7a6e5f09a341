"""`mftg solve` end to end, and the results file round trip."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from mftg_cli.cli import app
from mftg_cli.coordinator.solution import POLICY_NAMES
from mftg_cli.coordinator.solver import solve
from mftg_cli.game.compile import load_game
from mftg_cli.runtime.results_file import read_solution, sha256, write_solution

GAMES = Path(__file__).resolve().parent.parent / "games"
runner = CliRunner()


def test_solve_json_keys_and_values(tmp_path: Path) -> None:
    out = tmp_path / "ex1.h5"
    res = runner.invoke(app, ["solve", str(GAMES / "example1.yaml"), "-r", "100", "-o", str(out),
                              "--json"])  # fmt: skip
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert set(data) >= {"lower_value", "upper_value", "output", "seconds", "resolution",
                         "grid_points", "trajectories"}  # fmt: skip
    # published code at R = 100 (issue 3): 0.529932 / 0.538536
    assert data["lower_value"] == pytest.approx(0.529932, abs=1e-6)
    assert data["upper_value"] == pytest.approx(0.538536, abs=1e-6)
    assert data["resolution"] == {"blue": 100, "red": 100}
    assert data["grid_points"] == {"blue": 101, "red": 101}
    assert data["output"] == str(out) and out.exists()
    for kind in ("maxmin", "minmax"):
        steps = data["trajectories"][kind]
        assert [s["t"] for s in steps] == [0, 1, 2]
        assert all({"t", "mu", "nu"} <= set(s) for s in steps)
    # --json prints nothing but the object
    assert res.stdout.strip().startswith("{") and res.stdout.strip().endswith("}")


def test_solve_default_output_and_separate_resolutions(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(app, ["solve", str(GAMES / "example2.yaml"), "--blue-resolution", "20",
                              "--red-resolution", "10", "--quiet"])  # fmt: skip
    assert res.exit_code == 0, res.output
    path = tmp_path / "results" / "example2-r20-10.h5"
    assert path.exists()
    with h5py.File(path) as f:
        assert f["grid/blue"].shape == (21, 2) and f["grid/red"].shape == (11, 2)
        assert f.attrs["resolution_blue"] == 20 and f.attrs["resolution_red"] == 10


def test_solve_refuses_over_memory_limit(tmp_path: Path) -> None:
    out = tmp_path / "big.h5"
    res = runner.invoke(app, ["solve", str(GAMES / "example1.yaml"), "-o", str(out),
                              "--max-memory", "1M"])  # fmt: skip
    assert res.exit_code == 2
    assert "memory" in res.output and "limit" in res.output and "Traceback" not in res.output
    assert not out.exists()


@pytest.mark.parametrize(
    "args",
    [
        ["-r", "0"],
        ["-r", "-3"],
        ["--blue-resolution", "0"],
        ["-r", "10", "--blue-resolution", "5"],
        ["--max-memory", "lots"],
        ["-o", "/nonexistent-folder/x.h5"],
    ],
)
def test_solve_bad_options_exit_2(args: list[str]) -> None:
    res = runner.invoke(app, ["solve", str(GAMES / "example2.yaml"), *args])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output


def test_results_file_round_trip(tmp_path: Path) -> None:
    """Everything written is read back identically, with the embedded game recompiled."""
    game = load_game(GAMES / "pairwise.yaml")
    sol = solve(game, 4, 3)
    path = write_solution(sol, game, tmp_path / "pw.h5", options={"a": 1}, timings={"solve": 1.0})
    back, game2 = read_solution(path)
    assert back.game_yaml == game.source_text and game2.name == game.name
    assert (back.resolution_blue, back.resolution_red) == (4, 3)
    for name in ("grid_blue", "grid_red", "lower", "upper"):
        np.testing.assert_array_equal(getattr(back, name), getattr(sol, name))
    for name in POLICY_NAMES:
        np.testing.assert_array_equal(back.policies[name].target, sol.policies[name].target)
        np.testing.assert_array_equal(back.policies[name].local, sol.policies[name].local)
    with h5py.File(path) as f:
        assert f.attrs["format"] == "mftg-solution" and f.attrs["format_version"] == 1
        assert f.attrs["game_sha256"] == sha256(game.source_text)
        assert json.loads(f.attrs["options"]) == {"a": 1}
        assert f["values/lower"].compression == "gzip"
        assert list(f["grid/blue"].attrs["states"]) == list(game.blue.states)
    # no temporary file is left beside the output
    assert [p.name for p in tmp_path.iterdir()] == ["pw.h5"]


def test_solve_is_deterministic_bit_for_bit() -> None:
    game = load_game(GAMES / "pairwise.yaml")
    a, b = solve(game, 5, 5), solve(game, 5, 5)
    np.testing.assert_array_equal(a.lower, b.lower)
    np.testing.assert_array_equal(a.upper, b.upper)
    for name in POLICY_NAMES:
        np.testing.assert_array_equal(a.policies[name].local, b.policies[name].local)


def test_solve_rechecks_kernels_at_grid_points(tmp_path: Path) -> None:
    """A row that is a probability vector everywhere except in a sliver around mu(x1) = 0.37 passes
    the load-time sample (vertices, centres, seeded random points) but not the solve, which checks
    every grid point it evaluates: exit 2, naming team, state, action, t and the mean fields."""
    game = tmp_path / "sliver.yaml"
    game.write_text(
        """name: sliver
horizon: 1
rho: 0.5
define:
  bump: "where(abs(mu[x1] - 0.37) < 1e-4, 0.2, 0)"
blue:
  states: [x1, x2]
  actions: [u1]
  kernel:
    x1: {u1: {x1: "1 + bump", x2: "-bump"}}
    x2: {u1: {x2: 1}}
red:
  states: [y1]
  actions: [v1]
  kernel: {y1: {v1: {y1: 1}}}
reward: "mu[x1]"
"""
    )
    ok = runner.invoke(app, ["validate", str(game)])
    assert ok.exit_code == 0, ok.output
    res = runner.invoke(app, ["solve", str(game), "-r", "100", "-o", str(tmp_path / "s.h5")])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    line = res.output.strip().splitlines()[-1]
    assert "blue" in line and "x1" in line and "u1" in line and "t=0" in line
    assert "0.37" in line and not (tmp_path / "s.h5").exists()
    assert f"{game}:10: blue.kernel.x1.u1:" in line  # the line of x1's u1 row


@pytest.mark.slow
def test_long_horizon_with_time_independent_kernels_loads(tmp_path: Path) -> None:
    """Kernels that ignore t are checked at one step, so a long horizon loads at once (it used
    to evaluate every row at each of the 10^5 steps); a t-dependent row is still checked at
    every step: the bad row at t = 7000 of 8000 is found."""
    from mftg_cli.errors import GameError
    from mftg_cli.game.compile import compile_game

    text = """name: long
horizon: 100000
rho: 0.5
blue:
  states: [x1, x2]
  actions: [u1]
  kernel: {x1: {u1: {x1: 0.5, x2: 0.5}}, x2: {u1: {x2: 1}}}
red:
  states: [y1]
  actions: [v1]
  kernel: {y1: {v1: {y1: 1}}}
reward: {default: "0", 100000: "mu[x1]"}
"""
    game = compile_game(text, "long.yaml")
    assert game.horizon == 100000 and not game.blue.uses_t
    bad = text.replace("x2: {u1: {x2: 1}}}", 'x2: {u1: {x2: "1 + 0.5*(t == 7000)"}}}')
    assert bad != text
    bad = bad.replace("horizon: 100000", "horizon: 8000").replace("100000:", "8000:")
    with pytest.raises(GameError) as err:
        compile_game(bad, "bad.yaml")
    assert "t=7000" in str(err.value) and "blue.kernel.x2.u1" in str(err.value)
