"""`mftg evaluate` through the command line (typer's CliRunner on mftg_cli.cli).

Games come from games/*.yaml, solved at a low resolution and written as results files.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from mftg_cli.coordinator.solver import solve
from mftg_cli.finite.rollouts import DEFAULT_EPISODES, DEFAULT_MAX_STATES
from mftg_cli.game.compile import load_game
from mftg_cli.runtime.results_file import write_solution
from tests.conftest import invoke, invoke_json
from tests.test_rollouts import EX2_BLUE, EX2_J, EX2_RED, C

GAMES = Path(__file__).resolve().parent.parent / "games"

runner = CliRunner()
Solved = Callable[[str, int], Path]


@pytest.fixture
def solved(tmp_path: Path) -> Solved:
    """``solved(game_name, R) -> results path`` for games/<game_name>.yaml solved at R."""

    def make(name: str, R: int) -> Path:
        game = load_game(GAMES / f"{name}.yaml")
        path = tmp_path / f"{name}-{R}.h5"
        write_solution(solve(game, R, R), game, path)
        return path

    return make


def run(*args: str | Path | int) -> tuple[int, str, str]:
    return invoke("evaluate", *args)


def run_json(*args: str | Path | int) -> dict[str, Any]:
    return invoke_json("evaluate", *args)


def write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_two_node_example(solved: Solved, tmp_path: Path) -> None:
    """Paper, "Examples": both Blue agents use u2 at x1, N1 = N2 = 2: J = 0.625 (paper: 0.63)."""
    res = solved("two_node", 10)
    pol = write(tmp_path, "u2.yaml", "x1: u2\nx2: u1\n")
    d = run_json(res, "--n", 4, "--blue", f"policy:{pol}", "--red", "uniform", "--exact")
    assert (d["n1"], d["n2"], d["exact"], d["stderr"]) == (2, 2, True, 0.0)
    assert d["mean"] == pytest.approx(0.625, abs=1e-12)
    assert d["ci95"] == [d["mean"], d["mean"]]
    assert d["mu0"] == {"x1": 1.0, "x2": 0.0} and d["nu0"] == {"y1": 0.5, "y2": 0.5}
    mc = run_json(res, "--n1", 2, "--n2", 2, "--blue", f"policy:{pol}", "--red", "uniform")
    assert mc["episodes"] == DEFAULT_EPISODES == 10_000 and mc["seed"] == 0
    assert mc["exact"] is False
    assert abs(mc["mean"] - 0.625) < 4 * mc["stderr"]


def test_example2_finite_population(solved: Solved, tmp_path: Path) -> None:
    """Paper, "Numerical Example 2", N1 = 3: J = -nu0(y1) - 0.518 nu0(y2) (derivation in
    tests/test_rollouts.py)."""
    res = solved("example2", 20)
    b = write(tmp_path, "b.yaml", EX2_BLUE)
    r = write(tmp_path, "r.yaml", EX2_RED)
    d = run_json(res, "--n", 8, "--blue", f"policy:{b}", "--red", f"policy:{r}", "--exact")
    assert (d["n1"], d["n2"]) == (3, 5)
    assert d["mean"] == pytest.approx(EX2_J, abs=1e-12)
    assert abs(d["mean"] - (-0.6 - 0.518 * 0.4)) < 5e-4
    # the coordinator value at mu0 = [1, 0], nu0 = [0.6, 0.4] is -nu0(y1) (paper), on the grid
    assert d["lower_value"] == pytest.approx(-0.6, abs=0.02)
    assert d["upper_value"] == pytest.approx(-0.6, abs=0.02)


def test_example2_against_reds_best_response(solved: Solved, tmp_path: Path) -> None:
    """Red's exact best response to Blue's identical mixed policy is the dominant v2 at y2:
    J = -nu0(y1) - 0.518 nu0(y2); Blue's best response to Red's minmax is the paper's
    non-identical deterministic strategy, J^{3*} = -nu0(y1) - 0.016 nu0(y2)."""
    res = solved("example2", 20)
    b = write(tmp_path, "b.yaml", EX2_BLUE)
    d = run_json(res, "--n", 8, "--blue", f"policy:{b}", "--red", "best-response", "--exact")
    assert d["mean"] == pytest.approx(EX2_J, abs=1e-9)
    mc = run_json(res, "--n", 8, "--blue", f"policy:{b}", "--red", "best-response")
    assert abs(mc["mean"] - EX2_J) < 4 * mc["stderr"]
    d = run_json(res, "--n", 8, "--blue", "best-response", "--exact")
    assert d["mean"] == pytest.approx(-0.6 - 10 * (2 / 3 - C) ** 2 * 0.4, abs=1e-9)


def test_default_strategies_monte_carlo_matches_exact(solved: Solved) -> None:
    """maxmin against minmax on Example 1 (one_step at every empirical pair): Monte Carlo within
    4 standard errors of the exact expectation; the table renders."""
    res = solved("example1", 20)
    ex = run_json(res, "--n1", 4, "--n2", 3, "--exact")
    mc = run_json(res, "--n1", 4, "--n2", 3, "--episodes", 20_000, "--seed", 7)
    assert (ex["blue"], ex["red"]) == ("maxmin", "minmax")
    assert abs(mc["mean"] - ex["mean"]) < 4 * mc["stderr"]
    assert ex["lower_value"] <= ex["upper_value"] + 1e-9
    again = run_json(res, "--n1", 4, "--n2", 3, "--episodes", 20_000, "--seed", 7)
    assert again["mean"] == mc["mean"]
    code, out, err = run(res, "--n", 10, "--episodes", 500, "--mu0", "x1=0.5,x2=0.5")
    assert code == 0, err
    for word in ("mean return", "standard error", "95% CI", "coordinator lower value",
                 "mean - lower", "x1=0.5 (3)", "y2=1 (4)"):  # fmt: skip
        assert word in out, out


def test_required_json_keys(solved: Solved) -> None:
    res = solved("two_node", 10)
    d = run_json(res, "--n", 6, "--blue", "uniform", "--red", "response", "--episodes", 100)
    for key in ("n1", "n2", "episodes", "seed", "blue", "red", "mean", "stderr", "ci95", "exact",
                "lower_value", "upper_value"):  # fmt: skip
        assert key in d


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--n", "0"], "--n: must be a positive number of agents, not 0"),
        (["--n", "-3"], "--n: must be a positive number of agents"),
        (["--n", "1"], "--n 1: gives N1=1, N2=0"),
        (["--n1", "0", "--n2", "3"], "--n1: must be at least 1"),
        (["--n1", "3", "--n2", "0"], "--n2: must be at least 1"),
        (["--n1", "3"], "--n: give the population size"),
        (["--n", "4", "--n1", "2"], "--n: give either --n or both --n1 and --n2"),
        (["--n", "4", "--blue", "bogus"], "--blue: unknown strategy 'bogus'"),
        (["--n", "4", "--red", "maxmin"], "--red: unknown strategy 'maxmin'"),
        (["--n", "4", "--mu0", "x1=0.5"], "--mu0: probabilities sum to 0.5, not 1"),
        (["--n", "4", "--mu0", "x9=1"], "--mu0: 'x9' is not a blue state"),
        (["--n", "4", "--nu0", "y1:1"], "--nu0: 'y1:1': expected STATE=P"),
        (["--n", "4", "--episodes", "1"], "--episodes: must be at least 2"),
        (["--n", "400", "--exact", "--max-states", "100"], "above --max-states 100"),
        (["--n", "300", "--exact"], f"above --max-states {DEFAULT_MAX_STATES:,}"),
        (["--n", "4", "--blue", "policy:"], "--blue: policy needs an argument"),
    ],
)
def test_bad_options_exit_2_one_line(solved: Solved, args: list[str], message: str) -> None:
    res = solved("two_node", 4)
    code, out, err = run(res, *args)
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], err
    assert "Traceback" not in err + out


def test_bad_policy_file_exit_2(solved: Solved, tmp_path: Path) -> None:
    res = solved("two_node", 4)
    pol = write(tmp_path, "p.yaml", "x1: u2\nz9: u1\n")
    code, _, err = run(res, "--n", 4, "--blue", f"policy:{pol}")
    assert code == 2
    assert f"{pol}: z9: not a blue state (states: x1, x2)" in err
    assert f"{pol}: x2: missing" in err
    assert all(line.startswith(str(pol)) for line in err.strip().splitlines())
    code, _, err = run(res, "--n", 4, "--red", f"policy:{tmp_path / 'none.yaml'}")
    assert code == 2 and "cannot read policy file" in err and "Traceback" not in err


def test_missing_results_file(tmp_path: Path) -> None:
    code, out, err = run(tmp_path / "none.h5", "--n", 4)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err + out
