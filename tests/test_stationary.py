"""The discounted infinite horizon in the coordinator game (issue 17): the stationary solve.

References, each derived below: the finite game with rewards ``gamma^t r`` (the two dynamic
programs differ by the scaling ``J_t / gamma^t``), plain value iteration against the
finite-horizon solver bit for bit, closed forms of games whose values are affine in the mean
fields (so the Kuhn interpolation is exact), and the certified bound checked against a solve at
a 100x smaller tolerance.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from mftg_cli.coordinator.solver import one_step, solve
from mftg_cli.coordinator.stationary import solve_stationary
from mftg_cli.errors import UserError
from mftg_cli.game.compile import compile_game, load_game
from mftg_cli.game.compiled import CompiledGame
from mftg_cli.runtime.results_file import read_solution, write_solution

from .conftest import invoke, invoke_json
from .randgames import random_game

GAMES = Path(__file__).resolve().parents[1] / "games"


def stationary(seed: int, nx: int, ny: int, gamma: float) -> CompiledGame:
    """A random coupled game of :mod:`tests.randgames` made stationary: its ``t = 0`` reward
    at every step, the infinite horizon, discount ``gamma`` (its kernels ignore ``t``)."""
    g = random_game(seed, nx=nx, ny=ny, horizon=1, coupled=True)
    base = g.reward_fn
    return dataclasses.replace(
        g, horizon=None, discount=gamma, reward_fn=lambda t, mu, nu: base(0, mu, nu)
    )


def finite(g: CompiledGame, T: int, scaled: bool) -> CompiledGame:
    """``g`` over ``T`` steps: rewards ``gamma^t r`` undiscounted (``scaled``), or ``r`` with
    ``discount: gamma``."""
    gamma, base = g.discount, g.reward_fn
    if scaled:
        return dataclasses.replace(
            g, horizon=T, discount=1.0, reward_fn=lambda t, mu, nu: gamma**t * base(0, mu, nu)
        )
    return dataclasses.replace(g, horizon=T)


def max_abs_reward(g: CompiledGame, sol_grid: tuple[np.ndarray, np.ndarray]) -> float:
    gb, gr = sol_grid
    i, j = np.divmod(np.arange(gb.shape[0] * gr.shape[0]), gr.shape[0])
    return float(np.abs(g.reward(0, gb[i], gr[j])).max())


# --------------------------------------------------------------------------- identities
@pytest.mark.parametrize(("seed", "nx", "ny", "R"), [(1, 2, 2, 16), (2, 3, 2, 5), (3, 2, 3, 5)])
def test_finite_game_with_rewards_gamma_t_converges_to_the_stationary_tables(
    seed: int, nx: int, ny: int, R: int
) -> None:
    # With V_t = J_t / gamma^t the finite game with rewards gamma^t r satisfies
    # V_t = r + gamma max-min V_{t+1}, V_T = r: V_0 is the stationary operator applied T times
    # to r, so |V_0 - J*| <= gamma^T |r - J*| <= gamma^T (max|r| + max|r|/(1-gamma))
    # <= gamma^T 2 max|r| / (1 - gamma); the stationary tables are within their own bound of J*.
    gamma, T = 0.7, 12
    g = stationary(seed, nx, ny, gamma)
    sol = solve(g, R, R)
    assert sol.stationary and sol.lower.ndim == 2
    assert sol.convergence is not None and sol.convergence.error_bound <= 1e-9
    fin = solve(finite(g, T, scaled=True), R, R)
    r_max = max_abs_reward(g, (sol.grid_blue, sol.grid_red))
    allowed = gamma**T * 2 * r_max / (1 - gamma) + sol.convergence.error_bound
    assert np.abs(fin.lower[0] - sol.lower).max() <= allowed
    assert np.abs(fin.upper[0] - sol.upper).max() <= allowed
    # and lower <= upper, as for every finite horizon
    assert np.all(sol.lower <= sol.upper + 1e-12)


def test_discount_key_of_a_finite_game_is_the_gamma_t_scaling() -> None:
    # J_t (discount: gamma, reward r) = V_t (rewards gamma^t r, undiscounted) / gamma^t: the same
    # max-min choices (scaling by gamma^t > 0 keeps every comparison), values to rounding.
    g = stationary(4, 2, 2, 0.8)
    a = solve(finite(g, 5, scaled=False), 12, 12)
    b = solve(finite(g, 5, scaled=True), 12, 12)
    for t in range(6):
        scale = 0.8**t
        np.testing.assert_allclose(a.lower[t] * scale, b.lower[t], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(a.upper[t] * scale, b.upper[t], rtol=1e-12, atol=1e-14)
    for name, pa in a.policies.items():
        np.testing.assert_array_equal(pa.target, b.policies[name].target)


def test_plain_value_iteration_is_the_finite_horizon_solver_bit_for_bit() -> None:
    # From J_0 = r the k-th sweep is T applied k times to r: the finite game with horizon k and
    # discount gamma computes exactly that (J_k = r, then k steps of r + gamma max-min), with the
    # same kernel calls on the same blocks, so the numbers are identical.
    g = stationary(5, 2, 2, 0.6)
    sol = solve_stationary(g, 10, 10, tolerance=1e-4, evaluations=False)
    assert sol.convergence is not None
    k = sol.convergence.iterations
    assert sol.convergence.evaluations == 0 and k > 3
    fin = solve(finite(g, k, scaled=False), 10, 10)
    np.testing.assert_array_equal(fin.lower[0], sol.lower)
    np.testing.assert_array_equal(fin.upper[0], sol.upper)


def test_evaluation_sweeps_change_only_the_work() -> None:
    g = stationary(6, 3, 2, 0.9)
    fast = solve_stationary(g, 5, 5, tolerance=1e-10)
    plain = solve_stationary(g, 5, 5, tolerance=1e-10, evaluations=False)
    assert fast.convergence is not None and plain.convergence is not None
    assert fast.convergence.iterations < plain.convergence.iterations
    bound = fast.convergence.error_bound + plain.convergence.error_bound
    assert np.abs(fast.lower - plain.lower).max() <= bound
    assert np.abs(fast.upper - plain.upper).max() <= bound


@pytest.mark.parametrize("seed", [7, 8])
def test_the_certified_bound_is_honest(seed: int) -> None:
    # |J_tol - J_fine| <= |J_tol - J*| + |J_fine - J*| <= bound_tol + bound_fine
    g = stationary(seed, 2, 2, 0.95)
    coarse = solve(g, 14, 14, tolerance=1e-7)
    fine = solve(g, 14, 14, tolerance=1e-9)
    assert coarse.convergence is not None and fine.convergence is not None
    assert fine.convergence.error_bound <= 1e-9 < coarse.convergence.error_bound * 100
    dist = max(
        np.abs(coarse.lower - fine.lower).max(), np.abs(coarse.upper - fine.upper).max()
    )
    assert dist <= coarse.convergence.error_bound + fine.convergence.error_bound


# --------------------------------------------------------------------------- closed forms
def _game(body: str) -> CompiledGame:
    return compile_game("name: closed\nhorizon: infinite\n" + body, "<closed>")


RED_IDLE = """
red:
  states: [y1]
  actions: [v1]
  initial: {y1: 1}
  kernel: {y1: {v1: {y1: 1}}}
"""


def test_closed_form_a_team_that_moves_anywhere() -> None:
    # Blue can stay or switch with certainty, so from any mu it reaches every point of the
    # simplex; Red cannot act. J(mu) = mu(x2) + gamma max J = mu(x2) + gamma J(x2 = 1), and
    # J(x2 = 1) = 1 + gamma J(x2 = 1): J(mu) = mu(x2) + gamma / (1 - gamma). Affine in mu, so
    # the grid's interpolation is exact and the tables equal it to rounding.
    g = _game(
        """discount: 0.8
rho: 0.5
blue:
  states: [x1, x2]
  actions: [stay, switch]
  initial: {x1: 1}
  kernel:
    x1: {stay: {x1: 1}, switch: {x2: 1}}
    x2: {stay: {x2: 1}, switch: {x1: 1}}
"""
        + RED_IDLE
        + 'reward: "mu[x2]"\n'
    )
    sol = solve(g, 25, 1)
    expected = sol.grid_blue[:, 1] + 0.8 / 0.2
    np.testing.assert_allclose(sol.lower[:, 0], expected, rtol=0, atol=1e-8)
    np.testing.assert_allclose(sol.upper[:, 0], expected, rtol=0, atol=1e-8)
    assert sol.convergence is not None and sol.convergence.error_bound <= 1e-9
    # the max-min target is x2 = 1 from everywhere
    np.testing.assert_allclose(sol.policies["blue_maxmin"].target[:, 0, 1], 1.0, atol=1e-12)


def test_closed_form_a_slow_drift_against_a_free_opponent() -> None:
    # Blue: at x1, u1 stays and u2 moves to x2 with probability p; x2 is absorbing, so from
    # m = mu(x2) Blue reaches m' in [m, m + p (1 - m)]. Red moves freely (n' = nu'(y2) anywhere
    # in [0, 1]) and the reward is m - n. Try J(m, n) = a + b m - n with b > 0: Red's best next
    # is n' = 1, Blue's m' = m + p (1 - m), so
    #   J(m, n) = m - n + gamma (a + b (m + p (1 - m)) - 1).
    # The m terms: b = 1 + gamma b (1 - p), b = 1 / (1 - gamma (1 - p)); the constants:
    # a = gamma (a + b p - 1), a = gamma (b p - 1) / (1 - gamma). Affine, so exact on the grid
    # (Blue's target is a vertex, interpolated linearly between grid points).
    p, gamma = 0.3, 0.75
    g = _game(
        f"""discount: {gamma}
rho: 0.5
blue:
  states: [x1, x2]
  actions: [u1, u2]
  initial: {{x1: 1}}
  kernel:
    x1: {{u1: {{x1: 1}}, u2: {{x1: {1 - p}, x2: {p}}}}}
    x2: {{u1: {{x2: 1}}}}
red:
  states: [y1, y2]
  actions: [stay, switch]
  initial: {{y1: 1}}
  kernel:
    y1: {{stay: {{y1: 1}}, switch: {{y2: 1}}}}
    y2: {{stay: {{y2: 1}}, switch: {{y1: 1}}}}
reward: "mu[x2] - nu[y2]"
"""
    )
    sol = solve(g, 20, 20)
    b = 1 / (1 - gamma * (1 - p))
    a = gamma * (b * p - 1) / (1 - gamma)
    m = sol.grid_blue[:, 1][:, None]
    n = sol.grid_red[:, 1][None, :]
    expected = a + b * m - n
    np.testing.assert_allclose(sol.lower, expected, rtol=0, atol=1e-8)
    np.testing.assert_allclose(sol.upper, expected, rtol=0, atol=1e-8)


# --------------------------------------------------------------------------- policies, files
def test_stationary_policies_are_what_one_step_gives_at_grid_points() -> None:
    g = stationary(9, 2, 2, 0.85)
    sol = solve(g, 9, 9)
    rng = np.random.default_rng(0)
    for i, j in rng.integers(0, 10, size=(6, 2)):
        for kind, name, team in (("lower", "blue_maxmin", "blue"), ("upper", "red_minmax", "red")):
            s = one_step(g, sol, 0, sol.grid_blue[i], sol.grid_red[j], kind)
            target = s.blue_target if team == "blue" else s.red_target
            np.testing.assert_allclose(sol.policies[name].target[i, j], target, atol=1e-12)
        # any t: the same table
        assert one_step(g, sol, 7, sol.grid_blue[i], sol.grid_red[j], "lower").value == (
            one_step(g, sol, 0, sol.grid_blue[i], sol.grid_red[j], "lower").value
        )


def test_results_file_round_trip(tmp_path: Path) -> None:
    g = load_game(GAMES / "example1_discounted.yaml")
    sol = solve(g, 12, 12, policies="targets")
    path = write_solution(sol, g, tmp_path / "d.h5")
    back, game = read_solution(path)
    assert back.stationary and game.kind.infinite and back.discount == 0.9
    np.testing.assert_array_equal(back.lower, sol.lower)
    np.testing.assert_array_equal(back.policies["red_minmax"].target,
                                  sol.policies["red_minmax"].target)  # fmt: skip
    assert sol.convergence is not None and back.convergence is not None
    assert back.convergence.iterations == sol.convergence.iterations
    assert back.convergence.error_bound == sol.convergence.error_bound
    np.testing.assert_array_equal(back.convergence.history, sol.convergence.history)


def test_a_damaged_stationary_file_is_refused(tmp_path: Path) -> None:
    import h5py

    g = load_game(GAMES / "example1_discounted.yaml")
    sol = solve(g, 8, 8, policies="none")
    path = write_solution(sol, g, tmp_path / "d.h5")
    with h5py.File(path, "a") as f:
        del f.attrs["error_bound"]
    with pytest.raises(UserError, match="'error_bound' is missing"):
        read_solution(path)
    path = write_solution(sol, g, tmp_path / "e.h5")
    with h5py.File(path, "a") as f:
        f.attrs["horizon"] = 3
    with pytest.raises(UserError, match="attribute 'horizon' is 3, but its game's is 'infinite'"):
        read_solution(path)


# --------------------------------------------------------------------------- the command
def test_solve_command_json_and_summary(tmp_path: Path) -> None:
    out = tmp_path / "d.h5"
    res = invoke_json(
        "solve", str(GAMES / "example1_discounted.yaml"), "-r", "20", "-o", out, "--json",
        "--steps", "3", "--tolerance", "1e-8",
    )  # fmt: skip
    assert res["horizon"] == "infinite" and res["discount"] == 0.9
    assert isinstance(res["error_bound"], float) and res["error_bound"] <= 1e-8
    assert isinstance(res["iterations"], int) and isinstance(res["residual"], float)
    traj = res["trajectories"]
    assert isinstance(traj, dict) and len(traj["maxmin"]) == 4  # 3 steps and where they lead
    code, text, _ = invoke("solve", str(GAMES / "example1_discounted.yaml"), "-r", "20", "-o",
                           tmp_path / "e.h5", "--steps", "2")  # fmt: skip
    assert code == 0 and "error bound" in text and "the first 2 steps" in text


def test_not_converged_exits_2_without_a_file(tmp_path: Path) -> None:
    out = tmp_path / "d.h5"
    code, _, err = invoke("solve", str(GAMES / "example1_discounted.yaml"), "-r", "20", "-o",
                          out, "--max-iterations", "3", "--tolerance", "1e-10")  # fmt: skip
    assert code == 2 and not out.exists()
    assert "not converged after 3 iterations" in err and "raise --max-iterations" in err


def test_stationary_options_on_a_finite_game_are_refused(tmp_path: Path) -> None:
    code, _, err = invoke("solve", str(GAMES / "example1.yaml"), "-r", "10", "-o",
                          tmp_path / "x.h5", "--tolerance", "1e-6")  # fmt: skip
    assert code == 2 and "--tolerance: only for an infinite horizon" in err
    code, _, err = invoke("solve", str(GAMES / "example1_discounted.yaml"), "-r", "10", "-o",
                          tmp_path / "x.h5", "--tolerance", "1e-30")  # fmt: skip
    assert code == 2 and "below what float64 rounding certifies" in err


# --------------------------------------------------------------------------- the format
BASE = (GAMES / "example1_discounted.yaml").read_text()


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("discount: 0.9\n", ""), "horizon: an infinite horizon needs 'discount: gamma'"),
        (("discount: 0.9", "discount: 1"), "discount: an infinite horizon needs a discount 0 <"),
        (("discount: 0.9", "discount: 0"), "discount: should be a number gamma in (0, 1]"),
        (("discount: 0.9", "discount: fast"), "discount: should be a number gamma in (0, 1]"),
        (("horizon: infinite", "horizon: forever"), "horizon: should be an integer T >= 1 or"),
        (('reward: "mu[x2]"', 'reward: "mu[x2] * t"'), "reward: expression \"mu[x2] * t\" "
         "mentions t, but a game with horizon: infinite is stationary"),
        (('reward: "mu[x2]"', 'reward: {default: 0, 3: "mu[x2]"}'), "reward.3: a reward by time "
         "step, but an infinite-horizon game is stationary"),
        (('x1: "0.5*(1 + (rho*mu[x1]', 'x1: "0.5*(1 + 0*t + (rho*mu[x1]'),
         "blue.kernel.x1.u1.x1: expression"),
    ],
)
def test_format_refusals_name_the_place(write_game, edit: tuple[str, str], message: str) -> None:  # type: ignore[no-untyped-def]
    path = write_game(BASE.replace(*edit, 1))
    code, _, err = invoke("validate", path)
    assert code == 2
    assert message in err, err
    assert err.count("\n") == 1  # one problem, one line


def test_define_mentioning_t_is_refused_where_it_is_written(write_game) -> None:  # type: ignore[no-untyped-def]
    text = BASE.replace("rho: 0.6\n", 'rho: 0.6\ndefine:\n  s: "t / 10"\n').replace(
        'reward: "mu[x2]"', 'reward: "mu[x2] + s"'
    )
    code, _, err = invoke("validate", write_game(text))
    assert code == 2 and "define.s: expression \"t / 10\" mentions t" in err
    assert err.count("\n") == 1  # the reward using it is not reported again


def test_finite_discount_one_is_no_discount() -> None:
    text = (GAMES / "example1.yaml").read_text()
    plain = compile_game(text)
    one = compile_game(text.replace("horizon: 2\n", "horizon: 2\ndiscount: 1\n"))
    assert one.kind == plain.kind and not one.kind.discounted
    a, b = solve(plain, 20, 20), solve(one, 20, 20)
    np.testing.assert_array_equal(a.lower, b.lower)
    np.testing.assert_array_equal(a.upper, b.upper)
    half = compile_game(text.replace("horizon: 2\n", "horizon: 2\ndiscount: 0.5\n"))
    c = solve(half, 20, 20)
    # only the terminal reward is non-zero: J_0 = gamma^2 times the undiscounted J_0 (its
    # choices are those of the undiscounted game, the scale does not change any comparison)
    np.testing.assert_allclose(c.lower[0], 0.25 * a.lower[0], rtol=1e-12)


# --------------------------------------------------------------------------- figures
@pytest.fixture(scope="module")
def stationary_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    g = load_game(GAMES / "example1_discounted.yaml")
    sol = solve(g, 16, 16)
    return write_solution(sol, g, tmp_path_factory.mktemp("fig") / "d.h5")


@pytest.mark.slow  # long-running (make test-slow, CI): keeps make test within its 3 minutes
def test_figures_of_a_stationary_solution(stationary_file: Path, tmp_path: Path) -> None:
    import mftg_cli as mftg

    sol, _ = read_solution(stationary_file)
    for what in ("values", "reachable", "trajectory", "convergence"):
        fig = mftg.plot(stationary_file, what, output=tmp_path / f"{what}.png")
        assert (tmp_path / f"{what}.png").stat().st_size > 0
        data = fig.mftg_data
        assert data.what == what
    # the data drawn: the one stationary table, K + 1 trajectory points, the history
    values = mftg.plot_data(stationary_file, "values")
    np.testing.assert_array_equal(values.panels[0].arrays["z"], sol.lower)
    traj = mftg.plot_data(stationary_file, "trajectory", steps=4)
    assert traj.panels[0].arrays["t"].tolist() == [0, 1, 2, 3, 4]
    conv = mftg.plot_data(stationary_file, "convergence")
    assert sol.convergence is not None
    np.testing.assert_array_equal(conv.panels[0].arrays["bound"], sol.convergence.history[:, 2])
    assert conv.panels[0].arrays["bound"][-1] <= 1e-9


def test_figure_options_that_a_kind_does_not_have(stationary_file: Path, tmp_path: Path) -> None:
    code, _, err = invoke("plot", stationary_file, "values", "--t", "0", "-o", tmp_path / "a.png")
    assert code == 2 and "--t: a stationary solution" in err
    fin = tmp_path / "f.h5"
    invoke("solve", str(GAMES / "example1.yaml"), "-r", "10", "-o", fin, "-q")
    code, _, err = invoke("plot", fin, "convergence", "-o", tmp_path / "b.png")
    assert code == 2 and "convergence: example1 has a finite horizon" in err
    code, _, err = invoke("plot", fin, "trajectory", "--steps", "3", "-o", tmp_path / "c.png")
    assert code == 2 and "--steps: only for a stationary solution" in err
