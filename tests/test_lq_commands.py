"""Linear-quadratic games through every command and the API (issue 30): validate, solve, inspect,
evaluate, gap, plot, the results file of kind ``linear-quadratic`` and ``mftg.*``.

References are independent of the code under test: the exact finite-N return against the joint
Gaussian of all N1 + N2 agents (:func:`tests.test_linear_quadratic.joint_gaussian_return`, no
mean/deviation split; tolerance 1e-9 relative: both are a few hundred float64 operations on
numbers of size ~25), the Riccati value against the nested-elimination reference of
tests/test_linear_quadratic.py (through the API's round trip), the trajectory figure's means and
covariances against the agents' own law written out here, Monte Carlo within 4 standard errors
of the exact return (a false alarm has probability ~6e-5).

The quick suite (``make test``) is at its time budget, so the tests that draw figures or
propagate a 400-step joint Gaussian (1-3 s each) are marked ``slow`` (``make test-slow``).
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

import mftg_cli as mftg
from mftg_cli.errors import UserError
from mftg_cli.linear_quadratic import LinearStrategy, load_lq, solve
from mftg_cli.linear_quadratic.finite import best_response, exact_return
from mftg_cli.plots.common import layout_problems

from .conftest import GAMES_DIR, invoke, invoke_json
from .test_linear_quadratic import joint_gaussian_return, random_game

EXAMPLE = GAMES_DIR / "lq_pursuit.yaml"


def _infinite_text() -> str:
    """The example with ``horizon: infinite`` (gamma 0.9, no terminal terms)."""
    text = EXAMPLE.read_text()
    text = text.replace("horizon: 30", "horizon: infinite").replace("discount: 0.98",
                                                                       "discount: 0.9")
    text = text.replace("name: lq_pursuit", "name: lq_pursuit_inf")
    return text[: text.index("  terminal_mean_reward:")]


@pytest.fixture(scope="module")
def solved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("lq") / "lq.h5"
    code, out, err = invoke("solve", EXAMPLE, "-o", path, "-q")
    assert code == 0, err
    assert out.strip() == str(path)
    return path


@pytest.fixture(scope="module")
def solved_inf(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("lqinf")
    game = d / "lq_inf.yaml"
    game.write_text(_infinite_text())
    path = d / "lq_inf.h5"
    code, _, err = invoke("solve", game, "-o", path, "-q")
    assert code == 0, err
    return game, path


def _game_and_solution() -> tuple[mftg.LQGame, mftg.LQSolution]:
    game = load_lq(EXAMPLE.read_text(), str(EXAMPLE))
    return game, solve(game)


# --------------------------------------------------------------------------- validate, solve


def test_validate_the_example() -> None:
    code, out, err = invoke("validate", EXAMPLE)
    assert code == 0, err
    assert "game lq_pursuit: linear-quadratic teams (T = 30, gamma = 0.98, rho = 0.5)" in out
    assert "state dimension n1 = 2, control dimension p1 = 2" in out


def test_validate_reports_each_problem_with_its_key_path(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(EXAMPLE.read_text().replace("control_cost: [[1.0, 0.0], [0.0, 1.0]]",
                                               "control_cost: [[1.0, 0.0], [0.0, -1.0]]")
                   .replace("B: [[0.3, 0.0], [0.0, 0.3]]", "B: [[0.3, 0.0]]"))  # fmt: skip
    code, out, err = invoke("validate", bad)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 2 and "Traceback" not in err
    assert any("linear_quadratic.blue.control_cost: should be positive definite" in x
               for x in lines)  # fmt: skip
    assert any("linear_quadratic.red.B: should be 2 x 2" in x for x in lines), lines
    assert all(x.startswith(f"{bad}:") for x in lines)


def test_solve_json_is_the_riccati_solution(tmp_path: Path) -> None:
    _, sol = _game_and_solution()
    data = invoke_json("solve", EXAMPLE, "-o", tmp_path / "s.h5")
    assert data["kind"] == "linear-quadratic" and data["output"] == str(tmp_path / "s.h5")
    assert data["value"] == data["lower_value"] == data["upper_value"] == sol.value
    assert np.array_equal(data["gains_t0"]["H"], sol.red.L[0])  # type: ignore[index]
    assert data["residual"] is None and data["horizon"] == 30


def test_solve_default_output_and_text(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, out, err = invoke("solve", EXAMPLE)
    assert code == 0, err
    assert out.startswith("wrote results/lq_pursuit.h5")
    assert "lower (max-min) = upper (min-max) = -24.132255" in out
    assert (tmp_path / "results" / "lq_pursuit.h5").exists()


@pytest.mark.parametrize("option", [("-r", "5"), ("--blue-resolution", "3"), ("--tolerance",
                                    "1e-3"), ("--policies", "none"), ("--max-memory", "1G")])
def test_solve_refuses_options_an_lq_game_cannot_take(option: tuple[str, str],
                                                      tmp_path: Path) -> None:  # fmt: skip
    code, _, err = invoke("solve", EXAMPLE, *option, "-o", tmp_path / "x.h5")
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith(option[0] if option[0] != "-r" else "-r/--resolution")
    assert "not used for a linear-quadratic game" in err
    assert not (tmp_path / "x.h5").exists()


def test_infinite_horizon_solve_states_its_residual(solved_inf: tuple[Path, Path]) -> None:
    _, path = solved_inf
    code, out, err = invoke("inspect", path, "--json")
    info = json.loads(out)
    assert code == 0, err
    assert info["horizon"] == "infinite" and 0 <= info["residual"] <= 1e-11
    assert info["iterations"] > 10
    shapes = {d["path"]: d["shape"] for d in info["datasets"]}
    assert shapes["/gains/blue/K"] == [1, 2, 2] and shapes["/riccati/P"] == [1, 4, 4]


@pytest.mark.slow
def test_infinite_horizon_evaluate_and_gap(solved_inf: tuple[Path, Path]) -> None:
    """The discounted game: exact (stationary Lyapunov sums) against the joint Gaussian
    truncated where gamma^t is below 1e-13 (400 steps at gamma = 0.9: the tail is ~1e-17 of
    the return), Monte Carlo (cut at gamma^H <= 1e-10) within 4 standard errors, and the gap's
    1/N rate."""
    _, path = solved_inf
    sol, game = mftg.read_solution(path)
    assert isinstance(sol, mftg.LQSolution) and isinstance(game, mftg.LQGame)
    exact = invoke_json("evaluate", path, "--n1", 2, "--n2", 1, "--exact")
    stat = [LinearStrategy(np.repeat(s.K, 400, 0), np.repeat(s.L, 400, 0))
            for s in (sol.blue, sol.red)]  # fmt: skip
    ref = joint_gaussian_return(game, stat[0], stat[1], 2, 1, steps=400)
    assert abs(float(exact["mean"]) - ref) <= 1e-9 * abs(ref)  # type: ignore[arg-type]
    mc = invoke_json("evaluate", path, "--n1", 2, "--n2", 1, "--episodes", 2000)
    assert mc["steps"] == 219  # the first t with 0.9^t <= 1e-10
    se = float(mc["stderr"])  # type: ignore[arg-type]
    assert abs(float(mc["mean"]) - float(exact["mean"])) <= 4 * se  # type: ignore[arg-type]
    gap = invoke_json("gap", path, "--n", "10,100,1000")
    assert abs(float(gap["slope"]) + 1.0) < 1e-2  # type: ignore[arg-type]


def test_the_no_saddle_game_is_refused(tmp_path: Path) -> None:
    """Red's reward for distance at T far above Blue's: Red's mean control is unboundedly
    profitable, the mean game has no saddle point (exit 2, naming t)."""
    bad = tmp_path / "nosaddle.yaml"
    bad.write_text(EXAMPLE.read_text()
                   .replace("- [-5.0, 0.0, 5.0, 0.0]", "- [60.0, 0.0, -60.0, 0.0]")
                   .replace("- [0.0, -5.0, 0.0, 5.0]", "- [0.0, 60.0, 0.0, -60.0]")
                   .replace("- [5.0, 0.0, -5.0, 0.0]", "- [-60.0, 0.0, 60.0, 0.0]")
                   .replace("- [0.0, 5.0, 0.0, -5.0]", "- [0.0, -60.0, 0.0, 60.0]"))  # fmt: skip
    code, _, err = invoke("solve", bad, "-o", tmp_path / "x.h5")
    assert code == 2 and "no saddle point" in err and "at t = 29" in err, err


# --------------------------------------------------------------------------- results file


def test_inspect_shows_the_lq_file(solved: Path) -> None:
    code, out, err = invoke("inspect", solved, "--game", EXAMPLE)
    assert code == 0, err
    assert "kind linear-quadratic" in out and "lower = upper = -24.13225" in out
    assert "/gains/red/H" in out and "(30, 2, 4)" in out and "same text" in out


def _copy(src: Path, dst: Path) -> Path:
    dst.write_bytes(src.read_bytes())
    return dst


@pytest.mark.parametrize("what", ["game_yaml", "sha", "table", "value", "extra"])
def test_tampered_files_are_refused(solved: Path, tmp_path: Path, what: str) -> None:
    path = _copy(solved, tmp_path / f"{what}.h5")
    with h5py.File(path, "r+") as f:
        if what == "game_yaml":  # the text changed, the hash kept
            f.attrs["game_yaml"] = str(f.attrs["game_yaml"]).replace("0.98", "0.97")
        elif what == "sha":  # both changed consistently: the tables are not that game's
            import hashlib

            text = str(f.attrs["game_yaml"]).replace("discount: 0.98", "discount: 0.97")
            f.attrs["game_yaml"] = text
            f.attrs["game_sha256"] = hashlib.sha256(text.encode()).hexdigest()
        elif what == "table":
            f["gains/blue/K"][3, 0, 0] += 1e-6
        elif what == "value":
            for k in ("value", "lower_value", "upper_value"):
                f.attrs[k] = -24.0
        else:
            f["extra"] = np.zeros(2)
    want = {"game_yaml": "does not match its game_sha256", "sha": "attribute 'discount'",
            "table": "/gains/blue/K differs from the embedded game's solution",
            "value": "attribute 'value' is -24.0", "extra": "/extra is not part"}[what]
    for command in ("inspect", "evaluate"):
        args = ("--n", "4", "--exact") if command == "evaluate" else ()
        code, _, err = invoke(command, path, *args)
        assert code == 2 and want in err and "Traceback" not in err, (command, err)


def test_the_finite_state_reader_names_the_kind(solved: Path) -> None:
    from mftg_cli.runtime.results_file import read_solution

    with pytest.raises(UserError, match="a results file of kind linear-quadratic"):
        read_solution(solved)


# --------------------------------------------------------------------------- evaluate


@pytest.mark.parametrize("n1,n2", [(1, 2), (3, 2)])
def test_exact_evaluate_matches_the_joint_gaussian(solved: Path, n1: int, n2: int) -> None:
    game, sol = _game_and_solution()
    data = invoke_json("evaluate", solved, "--n1", n1, "--n2", n2, "--exact")
    ref = joint_gaussian_return(game, sol.blue, sol.red, n1, n2)
    assert abs(data["mean"] - ref) <= 1e-9 * abs(ref)  # type: ignore[operator]
    assert data["stderr"] == 0 and data["lower_value"] == sol.value


def test_monte_carlo_within_four_standard_errors_of_exact(solved: Path) -> None:
    exact = invoke_json("evaluate", solved, "--n", 6, "--exact")
    mc = invoke_json("evaluate", solved, "--n", 6, "--episodes", 3000, "--seed", 3)
    se = float(mc["stderr"])  # type: ignore[arg-type]
    assert se > 0 and abs(float(mc["mean"]) - float(exact["mean"])) <= 4 * se  # type: ignore[arg-type]
    lo, hi = mc["ci95"]  # type: ignore[misc]
    assert abs((hi - lo) / 2 - 1.959963984540054 * se) < 1e-12
    again = invoke_json("evaluate", solved, "--n", 6, "--episodes", 3000, "--seed", 3)
    assert again["mean"] == mc["mean"]


def test_exact_at_a_million_agents_is_the_coordinator_value(solved: Path) -> None:
    """``J^N - V`` is O(1/N): the means' noise W/N and the deviations' (N-1)/N factors; at N =
    2 * 10^6 it is ~1e-6 (the example: 1.3 at N = 10, and exactly 1/N scaling)."""
    data = invoke_json("evaluate", solved, "--n", 2_000_000, "--exact")
    small = invoke_json("evaluate", solved, "--n", 20, "--exact")
    big_gap = float(data["mean_minus_lower"])  # type: ignore[arg-type]
    small_gap = float(small["mean_minus_lower"])  # type: ignore[arg-type]
    assert abs(big_gap) < 1e-5 and abs(small_gap / big_gap - 100_000) < 100


def test_evaluate_text_table(solved: Path) -> None:
    code, out, err = invoke("evaluate", solved, "--n", 20, "--exact", "--red", "zero")
    assert code == 0, err
    assert "evaluate: blue mean-field vs red zero" in out and "N1, N2" in out
    assert "coordinator lower value  -24.132255" in out


def test_strategies_by_name_against_the_core(solved: Path, tmp_path: Path) -> None:
    """best-response is the exact best response (the mean-field strategy itself, as the core's
    test shows), zero is u = 0, and a gains file holding the mean-field gains is the mean-field
    strategy."""
    game, sol = _game_and_solution()
    zero_r = LinearStrategy.zero(game.red, game.d, game.horizon)
    want = {
        ("mean-field", "zero"): exact_return(game, sol.blue, zero_r, 4, 4),
        ("maxmin", "best-response"): best_response(game, "red", sol.blue, 4, 4).value,
    }
    gains = tmp_path / "blue.yaml"
    gains.write_text(json.dumps({"K": sol.blue.K.tolist(), "L": sol.blue.L.tolist()}))
    want[(f"gains:{gains}", "minmax")] = exact_return(game, sol.blue, sol.red, 4, 4)
    for (b, r), v in want.items():
        data = invoke_json("evaluate", solved, "--n", 8, "--exact", "--blue", b, "--red", r)
        assert abs(float(data["mean"]) - v) <= 1e-12 * abs(v), (b, r)  # type: ignore[arg-type]
    # one matrix: the same gains at every t
    one = tmp_path / "one.npz"
    np.savez(one, K=sol.red.K[0], L=np.zeros((2, 4)))
    stat = LinearStrategy(np.repeat(sol.red.K[:1], 30, 0), np.zeros((30, 2, 4)))
    data = invoke_json("evaluate", solved, "--n", 8, "--exact", "--red", f"gains:{one}")
    assert abs(float(data["mean"]) - exact_return(game, sol.blue, stat, 4, 4)) < 1e-9  # type: ignore[arg-type]


@pytest.mark.parametrize("content,message", [
    ("K: [[1.0, 0.0]]\nL: [[0, 0, 0, 0], [0, 0, 0, 0]]\n", "K: should be 2 x 2"),
    ("K: [[1.0, 0.0], [0, 1]]\n", "L: required key is missing"),
    ("K: [[1.0, 0.0], [0, 1]]\nL: [[0, 0, 0, 0], [0, 0, 0, 0]]\nG: 1\n", "G: unknown key"),
    ("K: [[[1.0, 0.0], [0, 1]], [[1.0, 0.0], [0, 1]]]\nL: [[0, 0, 0, 0], [0, 0, 0, 0]]\n",
     "K: 2 matrices given; the game needs one matrix or 30"),
    ("K: [[1.0, x], [0, 1]]\nL: [[0, 0, 0, 0], [0, 0, 0, 0]]\n", "K[0][1]: should be a finite"),
])  # fmt: skip
def test_bad_gains_files_are_refused(solved: Path, tmp_path: Path, content: str,
                                     message: str) -> None:  # fmt: skip
    path = tmp_path / "g.yaml"
    path.write_text(content)
    code, out, err = invoke("evaluate", solved, "--n", 4, "--exact", "--blue", f"gains:{path}")
    assert code == 2 and out == "" and "Traceback" not in err
    assert err.startswith(f"--blue: {path}:") and message in err, err


def test_bad_npz_gains_are_refused(solved: Path, tmp_path: Path) -> None:
    path = tmp_path / "g.npz"
    np.savez(path, K=np.zeros((3, 2)), L=np.full((2, 4), np.nan))
    code, _, err = invoke("evaluate", solved, "--n", 4, "--exact", "--red", f"gains:{path}")
    assert code == 2 and err.startswith(f"--red: {path}: L[0, 0]: should be finite"), err
    np.savez(path, K=np.zeros((3, 2)), L=np.zeros((2, 4)))
    code, _, err = invoke("evaluate", solved, "--n", 4, "--exact", "--red", f"gains:{path}")
    assert code == 2 and f"--red: {path}: K: should be 2 x 2" in err, err
    missing = tmp_path / "m.npz"
    np.savez(missing, K=np.zeros((2, 2)))
    code, _, err = invoke("evaluate", solved, "--n", 4, "--exact", "--red", f"gains:{missing}")
    assert code == 2 and "array 'L' is missing" in err


@pytest.mark.parametrize("args,message", [
    (("--blue", "best-response", "--red", "best-response"), "both teams cannot be best"),
    (("--blue", "uniform"), "--blue: 'uniform' is not a strategy of a linear-quadratic game"),
    (("--mu0", "x1=1"), "--mu0: not used for a linear-quadratic game"),
    (("--max-states", "5"), "--max-states: not used"),
    (("--n1", "fast=3"), "--n1: must be a whole number of agents"),
])  # fmt: skip
def test_evaluate_refuses_what_an_lq_game_cannot_take(solved: Path, args: tuple[str, ...],
                                                      message: str) -> None:  # fmt: skip
    extra = ("--n2", "3") if "--n1" in args else ("--n", "4")
    code, _, err = invoke("evaluate", solved, *extra, "--exact", *args)
    assert code == 2 and message in err and "Traceback" not in err, err


# --------------------------------------------------------------------------- gap


def test_gap_is_the_exact_study(solved: Path) -> None:
    game, sol = _game_and_solution()
    data = invoke_json("gap", solved, "--n", "10,100,1000", "--side", "both")
    rows = data["rows"]
    assert isinstance(rows, list) and len(rows) == 6
    for row in rows:
        mf = exact_return(game, sol.blue, sol.red, row["n1"], row["n2"])
        assert row["values"]["mean-field"] == mf
        # the best response to the mean-field strategy is the mean-field strategy
        assert abs(row["values"]["best-response"] - mf) <= 1e-12 * abs(mf)
        want = sol.value - mf if row["side"] == "blue" else mf - sol.value
        assert abs(row["gap"] - want) <= 1e-12 and row["all_exact"]
    # J^N < V here, so Blue's shortfall is positive with the rate 1/N, Red's gap negative
    assert abs(float(data["slope"]) + 1.0) < 1e-3  # type: ignore[arg-type]
    assert data["red_slope"] is None and data["options"]["kind"] == "linear-quadratic"  # type: ignore[index]


def test_gap_text_notes_the_best_response(solved: Path, tmp_path: Path) -> None:
    code, out, err = invoke("gap", solved, "--n", "10,20,40", "--csv", tmp_path / "g.csv")
    assert code == 0, err
    assert "gap: blue plays mean-field" in out and "best-response" in out
    assert "note: the best response to the mean-field strategy is the mean-field strategy" in out
    assert (tmp_path / "g.csv").read_text().startswith("side,n,n1,n2")


@pytest.mark.parametrize("option", [("--reference", "finite"), ("--episodes", "50"),
                                    ("--mu0", "x1=1")])  # fmt: skip
def test_gap_refuses_options_of_the_finite_study(solved: Path, option: tuple[str, str]) -> None:
    code, _, err = invoke("gap", solved, "--n", "10,20", *option)
    assert code == 2 and f"{option[0]}: not used for a linear-quadratic game" in err, err


# --------------------------------------------------------------------------- plot


def _agents_law(game: mftg.LQGame, sol: mftg.LQSolution, T: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """The infinite population's means and one agent's covariance, from the agents' own law
    ``x' = A x + A_mean xbar + B (K (x - xbar) + L m) + C ybar + w``: averaging, the means move
    by ``xbar' = (A + A_mean) xbar + B L m + C ybar``; the agent's deviation ``x - xbar`` by
    ``(A + B K)`` plus its own noise (the mean is deterministic)."""
    b, r = game.blue, game.red
    xb, yb = [b.mean0], [r.mean0]
    Cx, Cy = [b.cov0], [r.cov0]
    for t in range(T):
        x, y = xb[-1], yb[-1]
        m = np.concatenate([x, y])
        K, L = sol.blue.K[t], sol.blue.L[t]
        G, H = sol.red.K[t], sol.red.L[t]
        xb.append((b.A + b.A_mean) @ x + b.B @ L @ m + b.coupling @ y)
        yb.append((r.A + r.A_mean) @ y + r.B @ H @ m + r.coupling @ x)
        Cx.append((b.A + b.B @ K) @ Cx[-1] @ (b.A + b.B @ K).T + b.noise)
        Cy.append((r.A + r.B @ G) @ Cy[-1] @ (r.A + r.B @ G).T + r.noise)
    return np.array(xb), np.array(yb), np.array(Cx), np.array(Cy)


@pytest.mark.slow
def test_trajectory_figure_data(solved: Path, tmp_path: Path) -> None:
    game, sol = _game_and_solution()
    png, npz = tmp_path / "t.png", tmp_path / "t.npz"
    code, out, err = invoke("plot", solved, "trajectory", "-o", png, "--data", npz)
    assert code == 0, err
    assert png.read_bytes()[:4] == b"\x89PNG" and "trajectory t=30 blue mean" in out
    z = np.load(npz)
    xb, yb, Cx, Cy = _agents_law(game, sol, 30)
    assert np.allclose(z["panel0/blue_mean"], xb, rtol=0, atol=1e-12)
    assert np.allclose(z["panel0/red_mean"], yb, rtol=0, atol=1e-12)
    assert np.allclose(z["panel0/blue_cov"], Cx, rtol=0, atol=1e-12)
    assert np.allclose(z["panel0/red_cov"], Cy, rtol=0, atol=1e-12)
    assert z["panel0/plane"] == 1 and list(z["panel0/ellipse_t"]) == [0, 10, 20, 30]
    meta = json.loads(str(z["meta"]))
    assert any("bar{x}_t" in e for e in meta["legend"]) and any("bar{y}_t" in e
                                                                for e in meta["legend"])


def test_trajectory_with_n_agents_has_the_means_spread(solved: Path) -> None:
    """With N1 = N2 = 5 the empirical means fluctuate: one agent's covariance at t = 0 is
    ``Sigma/N + (N-1)/N Sigma = Sigma`` and later exceeds the infinite population's by the
    means' noise (positive semidefinite difference)."""
    game, sol = _game_and_solution()
    inf = mftg.plot_data(sol, "trajectory").panels[0].arrays
    fin = mftg.plot_data(sol, "trajectory", n=[10]).panels[0].arrays
    assert np.allclose(fin["blue_cov"][0], game.blue.cov0, atol=1e-15)
    diff = fin["blue_cov"][5] - inf["blue_cov"][5]
    assert np.linalg.eigvalsh(diff)[0] > 0
    assert np.allclose(fin["blue_mean"], inf["blue_mean"], atol=1e-12)  # linear: same means


@pytest.mark.slow
def test_one_dimensional_states_draw_bands(tmp_path: Path) -> None:
    game = random_game(7, horizon=6, discount=0.9, dims=(1, 1, 1, 1))
    sol = solve(game)
    data = mftg.plot_data(sol, "trajectory")
    arrays = data.panels[0].arrays
    assert arrays["plane"] == 0 and arrays["ellipse_t"].size == 0
    fig = mftg.plot(sol, "trajectory", output=tmp_path / "b.png")
    assert (tmp_path / "b.png").read_bytes()[:4] == b"\x89PNG"
    assert fig.axes[0].get_xlabel() == "$t$"
    assert layout_problems(fig) == []


@pytest.mark.slow
def test_plane_figure_layout() -> None:
    _, sol = _game_and_solution()
    fig = mftg.plot(sol, "trajectory")
    assert layout_problems(fig) == []
    assert "x^{(1)}" in fig.axes[0].get_xlabel() and "y^{(2)}" in fig.axes[0].get_ylabel()


@pytest.mark.slow
def test_gap_figure_is_the_study(solved: Path, tmp_path: Path) -> None:
    png, npz = tmp_path / "g.png", tmp_path / "g.npz"
    code, _, err = invoke("plot", solved, "gap", "--n", "10,100,1000", "-o", png, "--data", npz)
    assert code == 0, err
    z = np.load(npz)
    gap = invoke_json("gap", solved, "--n", "10,100,1000", "--side", "both")
    blue = [r["gap"] for r in gap["rows"] if r["side"] == "blue"]  # type: ignore[union-attr]
    assert np.array_equal(z["panel0/gap"], blue) and list(z["panel0/x"]) == [5, 50, 500]


@pytest.mark.parametrize("args,message", [
    (("values",), "not a figure of a linear-quadratic results file"),
    (("trajectory", "--t", "3"), "--t: not used for a linear-quadratic game"),
    (("trajectory", "--n", "10,20"), "takes one population"),
    (("gap", "--steps", "3"), "--steps"),
])  # fmt: skip
def test_plot_refusals(solved: Path, tmp_path: Path, args: tuple[str, ...], message: str) -> None:
    code, _, err = invoke("plot", solved, *args, "-o", tmp_path / "x.png")
    assert code == 2 and message in err, err


# --------------------------------------------------------------------------- the API


def test_api_round_trip(tmp_path: Path) -> None:
    game = mftg.load_game(EXAMPLE)
    assert isinstance(game, mftg.LQGame) and game.name == "lq_pursuit"
    sol = mftg.solve(game)
    assert isinstance(sol, mftg.LQSolution) and sol.lower_value == sol.upper_value
    assert sol.blue.K.shape == (30, 2, 2) and sol.P.shape == (31, 4, 4)
    path = mftg.write_solution(sol, tmp_path / "a.h5")
    back, g2 = mftg.read_solution(path)
    assert isinstance(back, mftg.LQSolution) and isinstance(g2, mftg.LQGame)
    for a, b in ((back.blue.L, sol.blue.L), (back.red.K, sol.red.K), (back.P2, sol.P2)):
        assert np.array_equal(a, b)
    assert back.value == sol.value and repr(back).startswith("<LQSolution lq_pursuit T=30")
    ev = mftg.evaluate(game, sol, n=8, exact=True)
    assert isinstance(ev, mftg.LQEvaluation)
    assert ev.mean == exact_return(game, sol.blue, sol.red, 4, 4)
    assert mftg.evaluate(EXAMPLE, None, n1=2, n2=2, exact=True).mean == exact_return(
        game, sol.blue, sol.red, 2, 2)
    rep = mftg.gap_study(game, sol, [10, 100], side="red")
    assert rep.sides == ("red",) and len(rep.rows) == 2
    fig = mftg.plot(path, "gap", n=[10, 20, 40])
    assert fig.mftg_data.what == "gap"


def test_api_value_matches_an_independent_riccati() -> None:
    """Random finite and discounted games through mftg.solve: against the nested-elimination
    reference of tests/test_linear_quadratic.py (1e-9)."""
    from .test_linear_quadratic import ref_value

    for seed, (T, g) in enumerate([(4, 1.0), (6, 0.8)]):
        game = random_game(900 + seed, horizon=T, discount=g)
        sol = mftg.solve(game)
        ref, _, _ = ref_value(game, "maxmin")
        assert abs(sol.value - ref) <= 1e-9 * (1 + abs(ref))


@pytest.mark.parametrize("call,message", [
    (lambda g, s: mftg.solve(g, resolution=5), "resolution: not used"),
    (lambda g, s: mftg.evaluate(g, s, n=2.5), "n: expected a whole number"),
    (lambda g, s: mftg.evaluate(g, s, n=4, blue=3), "blue: expected a strategy name"),
    (lambda g, s: mftg.evaluate(g, s, n=4, mu0=[1, 0]), "mu0: not used"),
    (lambda g, s: mftg.evaluate(g, solve(random_game(3, horizon=30)), n=4), "another game"),
    (lambda g, s: mftg.gap_study(g, s, [10], reference="finite"), "reference: not used"),
    (lambda g, s: mftg.one_step(g, s, 0, [1], [1]), "a linear-quadratic game"),
])  # fmt: skip
def test_api_misuse(call: object, message: str) -> None:
    game, sol = _game_and_solution()
    with pytest.raises(UserError, match=message):
        call(game, sol)  # type: ignore[operator]


def test_the_python_api_page_example(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The LQ block of docs/python-api.md runs as written and prints what its comments say."""
    import contextlib
    import io
    import re
    import shutil

    text = (GAMES_DIR.parent / "docs" / "python-api.md").read_text(encoding="utf-8")
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, re.S) if "lq_game" in b)
    shutil.copytree(GAMES_DIR, tmp_path / "games")
    (tmp_path / "results").mkdir()
    monkeypatch.chdir(tmp_path)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(block, {"mftg": mftg})
    printed = buf.getvalue().splitlines()
    want = ["<LQSolution lq_pursuit T=30: value -24.1323>", "(30, 2, 2) (30, 2, 4)",
            "(31, 4, 4) (30, 2, 2)", "-1.3e-05", "-1.000"]  # fmt: skip
    assert printed == want
    comments = [line.split("# ", 1)[1] for line in block.splitlines() if line.startswith("print(")]
    assert all(c.startswith(w) for c, w in zip(comments, want, strict=True)), comments
    assert (tmp_path / "results" / "lq.h5").exists()


def test_an_lq_game_from_a_pipe_is_read_once(tmp_path: Path) -> None:
    """`cat lq.yaml | mftg solve /dev/stdin`: the command first asks which kind of game the file
    holds, then reads it; a pipe delivers its bytes once, so both readers must see the same text
    (before the fix the second read found the pipe empty and refused it)."""
    import os

    for cmd in ("validate", "solve"):
        r, w = os.pipe()
        os.write(w, EXAMPLE.read_bytes())
        os.close(w)
        extra = ("-o", str(tmp_path / "p.h5"), "-q") if cmd == "solve" else ()
        try:
            code, _, se = invoke(cmd, f"/dev/fd/{r}", *extra)
        finally:
            os.close(r)
        assert code == 0, se
    assert mftg.read_solution(tmp_path / "p.h5")[0].value == pytest.approx(
        mftg.solve(mftg.load_game(EXAMPLE)).value, rel=1e-12)  # fmt: skip


def test_sweep_refuses_an_lq_game_before_writing_anything(tmp_path: Path) -> None:
    """A sweep of an LQ game used to run every variant into a failure and write a sweep.csv of
    failed rows; it is refused at once, nothing written (exit 2, one line)."""
    out = tmp_path / "sw"
    code, _, err = invoke("sweep", EXAMPLE, "--set", "rho=0.4", "-o", out)
    assert code == 2 and not out.exists()
    assert err.strip().endswith("a game of linear-quadratic teams is not swept (sweep substitutes "
                                "into finite-state games); solve each variant, or loop over "
                                "mftg.solve in Python")  # fmt: skip
