"""Certificates (issue 29, item 3): a team strategy's guaranteed value, its value against the
opponent's best response, by the grid DP (exact up to a measured interpolation error), by search
beyond the grid (a bound), and in the finite game (the exact best response over counts).

References, each independent of the code under test:

- a grid solution's own values (``one_step`` at the exact initial pair: the solver's max-min on
  its ``J_1``, and the tables at a grid pair): certifying its own strategies at its own
  resolution must reproduce them (same candidates, same interpolation), to 1e-9, the accuracy
  its local policies reproduce their targets with;
- example 1's R = 500 lower value 0.529925 (README, the paper's 0.5298), within the stated
  interpolation error at R = 40;
- uniform strategies in example 1: Red concedes 0.5409, Blue secures 0.4736 (issue 29; R = 40
  and R = 500 give the same four digits: 0.540924/0.540872 and 0.473596);
- a brute-force best response written here: open-loop local-policy sequences on a lattice and at
  random, rolled out by the plain dynamics ``mu' = sum_s mu_s sum_a pi[s, a] F[s, a, .]``: every
  one is a response the opponent can play, so none may beat an exact certificate by more than
  its stated error (the one-sided check of honesty);
- constrained rock-paper-scissors in closed form (games/rps.yaml's comment): value 1/3; uniform
  Blue secures 0, uniform Red concedes 1/2 (``r = 1 - 2a - b + 3ab`` at ``a`` or ``b = 1/2``);
- the finite game: ``evaluate --exact`` with ``--red best-response`` (the rollouts' exact
  expectation, another code path than the best response's own value).
"""

from __future__ import annotations

import itertools
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import mftg_cli as mftg
from mftg_cli.certificates import certify_pair
from mftg_cli.coordinator.solution import Solution
from mftg_cli.coordinator.solver import one_step, solve
from mftg_cli.errors import UserError
from mftg_cli.finite.strategies import Strategy, make_strategy
from mftg_cli.game.compile import load_game
from mftg_cli.game.compiled import CompiledGame
from mftg_cli.runtime.results_file import write_solution
from tests.conftest import invoke

GAMES = Path(__file__).resolve().parents[1] / "games"


@pytest.fixture(scope="module")
def e1() -> tuple[CompiledGame, Solution]:
    g = load_game(GAMES / "example1.yaml")
    return g, solve(g, 40, 40)


@pytest.fixture(scope="module")
def rps() -> tuple[CompiledGame, Solution]:
    g = load_game(GAMES / "rps.yaml")
    return g, solve(g, 12, 12)


def _rollout(game: CompiledGame, strategy: Strategy, side: str, sigma: np.ndarray,
             mu0: np.ndarray, nu0: np.ndarray) -> np.ndarray:  # fmt: skip
    """The plain dynamics: ``sigma: (B, T, S, A)`` the responder's local policies."""
    B, T = sigma.shape[:2]
    mu, nu = np.tile(mu0, (B, 1)), np.tile(nu0, (B, 1))
    total = np.zeros(B)
    for t in range(T):
        total += game.reward(t, mu, nu)
        pol = strategy.batch(t, mu, nu)
        F, G = game.blue_kernel(t, mu, nu), game.red_kernel(t, mu, nu)
        pb, pr = (pol, sigma[:, t]) if side == "blue" else (sigma[:, t], pol)
        mu, nu = (np.einsum("bs,bsa,bsat->bt", mu, pb, F),
                  np.einsum("bs,bsa,bsat->bt", nu, pr, G))  # fmt: skip
    return total + game.reward(T, mu, nu)


def _brute_force(game: CompiledGame, strategy: Strategy, side: str, levels: int,
                 samples: int, seed: int = 0) -> float:  # fmt: skip
    """The responder's best over a lattice of open-loop sequences (``levels`` probabilities of
    each action per state and step, teams of two actions per state) and ``samples`` random
    ones: Red's minimum against Blue's strategy, Blue's maximum against Red's."""
    team = game.red if side == "blue" else game.blue
    T = game.horizon
    assert T is not None
    S, A = team.n_states, team.n_actions
    grid = np.linspace(0, 1, levels)
    lattice = np.array(list(itertools.product(grid, repeat=T * S)))  # P(first action)
    rng = np.random.default_rng(seed)
    p = np.concatenate([lattice, rng.random((samples, T * S))]).reshape(-1, T, S)
    sigma = np.zeros((p.shape[0], T, S, A))
    sigma[..., 0], sigma[..., 1] = p, 1 - p
    mu0, nu0 = np.asarray(game.blue.initial), np.asarray(game.red.initial)
    v = _rollout(game, strategy, side, sigma, mu0, nu0)
    return float(v.min() if side == "blue" else v.max())


# --------------------------------------------------------------------------- grid: the tables
def test_own_strategies_reproduce_the_solution(e1: tuple[CompiledGame, Solution]) -> None:
    g, sol = e1
    mu0, nu0 = g.blue.initial, g.red.initial
    blue = mftg.certify(g, sol, "blue")
    red = mftg.certify(g, sol, "red")
    assert blue.exact and red.exact and blue.method == red.method == "grid DP, R=40"
    # the solver's own values at the exact pair (its max-min on J_1): the same candidates
    assert blue.guaranteed == pytest.approx(one_step(g, sol, 0, mu0, nu0, "lower").value,
                                            abs=1e-9)  # fmt: skip
    assert red.guaranteed == pytest.approx(one_step(g, sol, 0, mu0, nu0, "upper").value, abs=1e-9)
    # against the R = 500 lower value, within the interpolation error stated at R = 40
    err = blue.details["interpolation_error"]
    assert 0 < err < 1e-3 and abs(blue.guaranteed - 0.529925) <= err + 1e-6
    assert blue.bound == pytest.approx(blue.guaranteed - err, abs=1e-15)  # the safe side
    assert red.bound >= red.guaranteed


def test_three_states_coupled_reproduce_the_solution() -> None:
    # 2-D reachable sets (several grid runs each, kernels coupled through both mean fields)
    g = load_game(GAMES.parent / "bench" / "games" / "three_state_coupled.yaml")
    sol = solve(g, 10, 10)
    mu0, nu0 = g.blue.initial, g.red.initial
    for side, kind in (("blue", "lower"), ("red", "upper")):
        c = mftg.certify(g, sol, side, check=False)
        assert c.guaranteed == pytest.approx(one_step(g, sol, 0, mu0, nu0, kind).value, abs=1e-9)


def test_own_strategies_from_a_grid_pair_equal_the_tables(
    e1: tuple[CompiledGame, Solution],
) -> None:
    g, sol = e1
    mu0, nu0 = np.array([0.95, 0.05]), np.array([0.1, 0.9])  # grid points at R = 40
    for side, kind in (("blue", "lower"), ("red", "upper")):
        c = mftg.certify(g, sol, side, mu0=mu0, nu0=nu0, check=False)
        assert c.guaranteed == pytest.approx(mftg.value_at(sol, 0, mu0, nu0, kind), abs=1e-9)
        assert "interpolation_error" not in c.details  # check=False: not measured


def test_uniform_strategies_show_their_exploitability(e1: tuple[CompiledGame, Solution]) -> None:
    g, sol = e1
    uni = {s: make_strategy("uniform", s, g, None) for s in ("blue", "red")}
    rep = certify_pair(g, uni, g.blue.initial, g.red.initial, sol, resolution=(40, 40))  # type: ignore[arg-type]
    assert rep.blue is not None and rep.red is not None
    assert rep.blue.guaranteed == pytest.approx(0.4736, abs=5e-5)
    assert rep.red.guaranteed == pytest.approx(0.5409, abs=5e-5)
    out = rep.to_json()
    assert out["exploitability"] == pytest.approx(0.5409 - 0.4736, abs=1e-4)
    # each against the grid's values: far below the lower value, above the upper one
    assert out["against"]["blue_below_lower"] > 0.05 and out["against"]["red_above_upper"] > 0


@pytest.mark.parametrize("side", ["blue", "red"])
def test_no_brute_force_response_beats_the_grid_certificate(
    e1: tuple[CompiledGame, Solution], side: str
) -> None:  # fmt: skip
    g, sol = e1
    for spec in ("uniform", "maxmin" if side == "blue" else "minmax"):
        strategy = make_strategy(spec, side, g, sol)
        c = mftg.certify(g, strategy, side, resolution=40)
        found = _brute_force(g, strategy, side, levels=9, samples=3000)
        tol = c.details["interpolation_error"] + 1e-9
        if side == "blue":  # Red's best found secures no less than Blue's certificate - tol
            assert found >= c.guaranteed - tol, (spec, found, c.guaranteed, tol)
        else:
            assert found <= c.guaranteed + tol, (spec, found, c.guaranteed, tol)
        # and the brute force is not far from it either: the certificate is attained
        assert abs(found - c.guaranteed) < 2e-3, (spec, found, c.guaranteed)


@pytest.mark.slow  # about 3 s; the sub-population and discounted tests check it quickly too
def test_a_search_agrees_with_the_grid_on_example1(e1: tuple[CompiledGame, Solution]) -> None:
    g, sol = e1
    for side in ("blue", "red"):
        exact = mftg.certify(g, sol, side)
        found = mftg.certify(g, sol, side, method="search", starts=3, iterations=25)
        assert not found.exact and found.method.startswith("search: 3 starts")
        err = exact.details["interpolation_error"] + 1e-9
        # a search bound claims no more than the exact certificate (up to its error) ...
        if side == "blue":
            assert found.guaranteed >= exact.guaranteed - err
        else:
            assert found.guaranteed <= exact.guaranteed + err
        # ... and, on two states and two steps, finds the best response
        assert abs(found.guaranteed - exact.guaranteed) < 1e-3


# --------------------------------------------------------------------------- games
def test_rps_closed_form_on_the_grid(rps: tuple[CompiledGame, Solution]) -> None:
    g, sol = rps
    # the tables: lower = upper = 1/3 at R = 12 (divisible by 3: exact, see games/rps.yaml)
    assert mftg.value_at(sol, 0, g.blue.initial, g.red.initial, "lower") == pytest.approx(1 / 3)
    assert mftg.value_at(sol, 0, g.blue.initial, g.red.initial, "upper") == pytest.approx(1 / 3)
    for side in ("blue", "red"):
        c = mftg.certify(g, sol, side, check=False)
        assert c.guaranteed == pytest.approx(1 / 3, abs=1e-9), side
    assert mftg.certify(g, "uniform", "blue", resolution=12).guaranteed == pytest.approx(0.0)
    assert mftg.certify(g, "uniform", "red", resolution=12).guaranteed == pytest.approx(0.5)
    # from the uniform pair the value is 0 (cyclic symmetry: staying uniform zeroes the reward)
    third = [1 / 3] * 3
    for side in ("blue", "red"):
        c = mftg.certify(g, sol, side, mu0=third, nu0=third, check=False)
        assert c.guaranteed == pytest.approx(0.0, abs=1e-9)


def _concentrate(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Blue's hand-written strategy on the battlefield: every alive agent heads for the cell
    where Red has the least alive mass (cw or ccw, the nearer way; stays there)."""
    target = int(np.argmin(nu[:4]))
    pol = np.zeros((8, 3))
    for i in range(4):
        d = (target - i) % 4
        pol[i, 0 if d == 0 else 1 if d in (1, 2) else 2] = 1.0  # stay, cw, ccw
    pol[4:, 0] = 1.0
    return pol


@pytest.mark.parametrize("strategy", [
    "uniform",
    pytest.param(_concentrate, marks=pytest.mark.slow),  # about 3 s: a Python call per pair
], ids=["uniform", "callable"])  # fmt: skip
def test_the_battlefield_is_certified_by_search(strategy: Any) -> None:
    g = load_game(GAMES / "battlefield.yaml")
    c = mftg.certify(g, strategy, "blue", starts=2, iterations=4, seed=3)
    assert not c.exact and c.method.startswith("search: 2 starts x 4 Adam steps, seed 3")
    # every response searched is one Red can play: the bound is at most the value against
    # uniform Red (a start of the search), rolled out here by the plain dynamics
    s = make_strategy("uniform", "blue", g, None) if strategy == "uniform" else \
        _as_strategy(g, strategy)  # fmt: skip
    uni = np.broadcast_to(g.red.uniform_local(), (1, 4, 8, 3)).copy()
    mu0, nu0 = np.asarray(g.blue.initial), np.asarray(g.red.initial)
    against_uniform = float(_rollout(g, s, "blue", uni, mu0, nu0)[0])
    assert c.guaranteed <= against_uniform + 1e-12
    # the search's best is a rollout too: the plain dynamics under random open-loop Red
    # policies never do much better for Red (a quality check, 2% of the reward range 5)
    rng = np.random.default_rng(0)
    sigma = rng.dirichlet(np.ones(3), size=(400, 4, 8)) * g.red.available[None, None]
    sigma /= sigma.sum(axis=-1, keepdims=True)
    assert _rollout(g, s, "blue", sigma, mu0, nu0).min() >= c.guaranteed - 0.1


def test_a_warm_start_is_a_response_the_search_keeps() -> None:
    # Red's warm start (a feedback strategy: every alive Red agent heads for Blue's weakest
    # cell, _concentrate with the teams' roles exchanged) is played along its own path: the
    # bound is at most that pair's value, rolled out by the plain dynamics, whatever the search
    g = load_game(GAMES / "battlefield.yaml")
    blue = make_strategy("uniform", "blue", g, None)

    def hunt(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        return _concentrate(t, nu, mu)

    red = _as_strategy(g, hunt)
    mu0, nu0 = np.asarray(g.blue.initial), np.asarray(g.red.initial)
    path = []
    mu, nu = mu0[None], nu0[None]
    for t in range(g.horizon or 0):
        path.append(red.batch(t, mu, nu)[0])
        pb = blue.batch(t, mu, nu)
        mu, nu = (np.einsum("bs,bsa,bsat->bt", mu, pb, g.blue_kernel(t, mu, nu)),
                  np.einsum("bs,bsa,bsat->bt", nu, red.batch(t, mu, nu), g.red_kernel(t, mu, nu)))
    against_hunt = float(_rollout(g, blue, "blue", np.stack(path)[None], mu0, nu0)[0])
    plain = certify_pair(g, {"blue": blue}, mu0, nu0, method="search", starts=1, iterations=0)
    warm = certify_pair(g, {"blue": blue}, mu0, nu0, method="search", starts=1, iterations=0,
                        warm={"blue": [red]})
    assert warm.blue is not None and plain.blue is not None
    assert warm.blue.guaranteed <= against_hunt + 1e-12 < plain.blue.guaranteed  # it counts
    assert warm.blue.guaranteed <= plain.blue.guaranteed + 1e-12  # warm starts only add
    assert warm.blue.method.endswith("(1 from the opponent's strategy)")


def _gather(side: str) -> Strategy:
    """games/battlefield.yaml's optimal strategies (its description derives them): every alive
    agent to one cell at t = 0 (Blue: a0 cw and a2 ccw reach a1; Red: a1 ccw and a3 cw reach
    a0), then every agent stays."""
    from mftg_cli.finite.strategies import FixedStrategy

    pol = np.zeros((4, 8, 3))
    pol[..., 0] = 1.0
    for state, action in {"blue": {0: 1, 2: 2}, "red": {1: 2, 3: 1}}[side].items():
        pol[0, state] = np.eye(3)[action]
    return FixedStrategy(f"gather ({side})", side, pol)


def test_the_battlefield_value_is_zero_and_gathering_secures_it() -> None:
    # the closed form of games/battlefield.yaml's description: a team gathered in one cell
    # never loses an agent, so gathering Blue secures >= 0 and gathering Red concedes <= 0,
    # and the value is 0, in the coordinator game and in the finite game at N1 = N2. Attacks
    # on it: no response the search finds, and no exact best response over counts, may pass
    # 0 (up to rounding, 1e-12); and each side's best response reaches 0 (Red avoids the
    # gathered Blue cell, Blue the Red one), which the search finds to 1e-6 (its softmax
    # corners and rounded pure policies) and the counts exactly.
    g = load_game(GAMES / "battlefield.yaml")
    for side, sign in (("blue", 1.0), ("red", -1.0)):
        c = mftg.certify(g, _gather(side), side, starts=4, iterations=20, seed=0, n1=2, n2=2)
        assert not c.exact
        assert sign * c.guaranteed >= -1e-12, (side, c.guaranteed)
        assert abs(c.guaranteed) <= 1e-6, (side, c.guaranteed)
        assert c.finite is not None and c.finite.exact
        assert c.finite.guaranteed == pytest.approx(0.0, abs=1e-12), (side, c.finite.guaranteed)
    # random open-loop responses (the plain dynamics of _rollout) never pass 0 either
    rng = np.random.default_rng(1)
    mu0, nu0 = np.asarray(g.blue.initial), np.asarray(g.red.initial)
    for side, sign in (("blue", 1.0), ("red", -1.0)):
        resp = g.red if side == "blue" else g.blue
        sigma = rng.dirichlet(np.full(3, 0.3), size=(300, 4, 8)) * resp.available[None, None]
        sigma /= sigma.sum(axis=-1, keepdims=True)
        assert (sign * _rollout(g, _gather(side), side, sigma, mu0, nu0)).min() >= -1e-12


def _as_strategy(g: CompiledGame, fn: Any) -> Strategy:
    from mftg_cli.api import _strategy

    s = _strategy(fn, "blue", g)
    assert isinstance(s, Strategy)
    return s


def test_teams_of_sub_populations_are_certified_too() -> None:
    g = load_game(GAMES / "two_kinds.yaml")  # Blue: two sub-populations of two states
    sol = solve(g, 6, 6)
    mu0, nu0 = g.blue.initial, g.red.initial
    for side, kind in (("blue", "lower"), ("red", "upper")):
        c = mftg.certify(g, sol, side, check=False)
        assert c.guaranteed == pytest.approx(one_step(g, sol, 0, mu0, nu0, kind).value, abs=1e-9)
        # uniform: the grid (product-grid interpolation) and the search find the same response
        grid = mftg.certify(g, "uniform", side, resolution=6, check=False)
        found = mftg.certify(g, "uniform", side, method="search", starts=3, iterations=20)
        assert found.guaranteed == pytest.approx(grid.guaranteed, abs=1e-6)


# --------------------------------------------------------------------------- finite game
def test_the_finite_certificate_is_the_exact_best_response(
    e1: tuple[CompiledGame, Solution],
) -> None:
    g, sol = e1
    c = mftg.certify(g, sol, "blue", n1=3, n2=2, check=False)
    assert c.finite is not None and c.finite.exact
    assert c.finite.method == "finite game N1=3, N2=2: exact best response over counts"
    ref = mftg.evaluate(g, sol, n1=3, n2=2, blue="maxmin", red="best-response", exact=True)
    assert c.finite.guaranteed == pytest.approx(ref.mean, abs=1e-12)


# --------------------------------------------------------------------------- refusals
def test_refusals_are_user_errors(e1: tuple[CompiledGame, Solution]) -> None:
    g, sol = e1
    with pytest.raises(UserError, match="--method: must be one of auto, grid, search"):
        mftg.certify(g, sol, "blue", method="exact")
    with pytest.raises(UserError, match="the joint grid at resolution"):
        mftg.certify(load_game(GAMES / "battlefield.yaml"), "uniform", "blue",
                     method="grid", resolution=10)  # fmt: skip
    gd = load_game(GAMES / "example1_discounted.yaml")
    with pytest.raises(UserError, match="may depend on t, and example1_discounted"):
        mftg.certify(gd, lambda t, m, n: [[1, 0], [1, 0]], "blue", method="grid", resolution=4)
    with pytest.raises(UserError, match="below what float64 rounding certifies"):
        mftg.certify(gd, "uniform", "red", resolution=4, tolerance=1e-17)
    with pytest.raises(UserError, match="plays count allocations, not an identical team"):
        mftg.certify(g, "best-response", "red", solution=sol)


def test_a_discounted_solution_certifies_to_its_values() -> None:
    g = load_game(GAMES / "example1_discounted.yaml")
    sol = solve(g, 8, 8, tolerance=1e-9)
    mu0, nu0 = g.blue.initial, g.red.initial
    for side, kind in (("blue", "lower"), ("red", "upper")):
        c = mftg.certify(g, sol, side, check=False)
        assert c.details["error_bound"] <= 1e-9
        assert c.guaranteed == pytest.approx(one_step(g, sol, 0, mu0, nu0, kind).value, abs=1e-8)


@pytest.mark.slow  # about 3 s: 110 steps rolled out per trajectory
def test_a_discounted_search_adds_its_tail_in_the_safe_direction() -> None:
    g = load_game(GAMES / "example1_discounted.yaml")
    grid = mftg.certify(g, "uniform", "blue", resolution=8)
    found = mftg.certify(g, "uniform", "blue", method="search", starts=2, iterations=3)
    d = found.details
    # cut after H steps: gamma^H M / (1 - gamma) <= 1e-4, M = max |r| = 1 (r = mu(x2))
    assert d["reward_bound"] == 1.0 and 0 < d["tail_bound"] <= 1e-4
    assert 0.9 ** d["horizon"] / 0.1 == pytest.approx(d["tail_bound"])
    assert found.guaranteed == pytest.approx(d["rollout"] + d["tail_bound"], abs=1e-15)
    # a bound on Blue's guarantee: never below the exact certificate (up to its error)
    assert found.guaranteed >= grid.guaranteed - grid.details["interpolation_error"]


# --------------------------------------------------------------------------- the command
def test_the_command(e1: tuple[CompiledGame, Solution], tmp_path: Path) -> None:
    g, sol = e1
    res = write_solution(sol, g, tmp_path / "e1.h5")
    out_json = tmp_path / "cert.json"
    code, out, err = invoke("certify", str(res), "--no-check", "--json", "-o", str(out_json))
    assert code == 0, err
    data = json.loads(out)
    assert set(data) >= {"blue", "red", "exploitability"}
    assert data["blue"]["exact"] is True and data["blue"]["method"] == "grid DP, R=40"
    assert data["exploitability"] == pytest.approx(data["red"]["guaranteed"]
                                                   - data["blue"]["guaranteed"])  # fmt: skip
    assert json.loads(out_json.read_text()) == data
    code, out, err = invoke("certify", str(res), "--no-check", "-q", "-o", str(out_json))
    assert code == 0 and out.strip() == str(out_json)
    code, out, err = invoke("certify", str(GAMES / "example1.yaml"), "--blue", "uniform", "-r",
                            "20", "--against", str(res))  # fmt: skip
    assert code == 0, err
    rows = dict(re.split(r"\s{2,}", line.strip(), maxsplit=1) for line in out.splitlines()
                if re.search(r"\S\s{2,}\S", line))  # fmt: skip
    assert rows["blue: exact, method"].strip() == "yes, grid DP, R=20"
    lower, upper = (float(x) for x in rows["against: lower, upper"].split(","))
    assert lower == pytest.approx(data["blue"]["guaranteed"], abs=1e-6)  # R = 40's own
    assert upper == pytest.approx(data["red"]["guaranteed"], abs=1e-6)
    assert float(rows["blue: below the lower value by"]) == pytest.approx(
        lower - float(rows["blue: guaranteed (secures at least)"]), abs=2e-6)
    code, out, err = invoke("certify", str(GAMES / "rps.yaml"), "--blue", "uniform", "-r", "6",
                            "--against", str(res))  # fmt: skip
    assert code == 2 and err.strip() == "--against: was not solved from 'rps' (another game text)"
    code, out, err = invoke("certify", str(GAMES / "rps.yaml"))
    assert code == 2 and "give --blue and/or --red" in err and len(err.strip().splitlines()) == 1
    code, out, err = invoke("certify", str(res), "--method", "exact", "--starts", "0")
    assert code == 2 and len(err.strip().splitlines()) == 2, err


def test_the_battlefield_is_past_the_grid(tmp_path: Path) -> None:
    """The 8-state game is the issue's game that `mftg solve` refuses (make examples skips it
    for that reason): at its file's resolution the joint grid would need terabytes, refused up
    front with the estimate (exit 2), nothing written."""
    out = tmp_path / "bf.h5"
    code, _, err = invoke("solve", GAMES / "battlefield.yaml", "-o", out)
    assert code == 2 and not out.exists()
    assert re.search(r"needs about [0-9.]+ TiB of memory, over the limit", err), err
    g = load_game(GAMES / "battlefield.yaml")
    assert len(g.blue.states) >= 8 and len(g.red.states) >= 8


def test_the_search_defaults_are_one_pair_of_numbers() -> None:
    # the command's and the API's --starts/--iterations defaults are the core's constants (the
    # CLI writes them as literals so that `mftg --help` imports no numerical module)
    import inspect

    from mftg_cli.certificates import core
    from mftg_cli.certificates.search import search_value
    from mftg_cli.cli import certify as cli_certify

    want = {"starts": core.DEFAULT_STARTS, "iterations": core.DEFAULT_ITERATIONS}
    for fn in (cli_certify.certify, mftg.certify, search_value):
        params = inspect.signature(fn).parameters
        for name, value in want.items():
            default = params[name].default
            assert getattr(default, "default", default) == value, (fn, name)


def test_a_search_bound_reads_from_the_side_it_bounds() -> None:
    # a search's number is a response the opponent can play: Blue's strategy secures at MOST
    # it, Red's concedes at LEAST it, and red - blue is a lower bound on the exploitability;
    # the table must not print them as exact certificates' "secures at least"
    code, out, err = invoke("certify", str(GAMES / "battlefield.yaml"), "--blue", "uniform",
                            "--red", "uniform", "--starts", "2", "--iterations", "4")  # fmt: skip
    assert code == 0, err
    assert "blue: guaranteed (secures at most: a search bound)" in out
    assert "red: guaranteed (concedes at least: a search bound)" in out
    assert "exploitability (red - blue), at least: search bounds" in out
    assert "secures at least" not in out and "concedes at most" not in out
