"""One notion of a coordination strategy (issue 29, item 1): ``mftg.local_policy(game, solution,
team, t, mu, nu)`` is Blue's max-min or Red's min-max local policy of a grid solution at the exact
pair, a user's callable's answer, or a policy mapping's, whatever the kind; a stationary solution
ignores ``t``; mean fields are taken as the API takes them elsewhere."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import mftg_cli as mftg
from mftg_cli.coordinator.solution import Solution
from mftg_cli.coordinator.solver import one_step, solve
from mftg_cli.errors import UserError
from mftg_cli.finite.strategies import make_strategy, solution_strategy
from mftg_cli.game.compile import load_game
from mftg_cli.game.compiled import CompiledGame

GAMES = Path(__file__).resolve().parents[1] / "games"


@pytest.fixture(scope="module")
def e1() -> tuple[CompiledGame, Solution]:
    g = load_game(GAMES / "example1.yaml")
    return g, solve(g, 20, 20)


@pytest.fixture(scope="module")
def e1d() -> tuple[CompiledGame, Solution]:
    g = load_game(GAMES / "example1_discounted.yaml")
    return g, solve(g, 8, 8, tolerance=1e-6)


@pytest.mark.parametrize(("team", "kind", "field"),
                         [("blue", "lower", "blue_local"), ("red", "upper", "red_local")])
def test_a_grid_solution_plays_its_one_step_policy(
    e1: tuple[CompiledGame, Solution], team: str, kind: str, field: str
) -> None:  # fmt: skip
    g, sol = e1
    mu, nu = np.array([0.913, 0.087]), np.array([0.271, 0.729])  # off the R = 20 grid
    for t in (0, 1):
        pol = mftg.local_policy(g, sol, team, t, mu, nu)
        step = one_step(g, sol, t, mu, nu, kind)
        assert np.array_equal(pol, getattr(step, field))
        # independent of the solver's bookkeeping: row-stochastic, and played by every agent
        # it moves the team's mean field onto the step's target (mu^T F(pi) = target, 1e-9)
        assert pol.shape == (2, 2) and np.allclose(pol.sum(axis=1), 1.0, atol=1e-12)
        P = (g.blue_kernel if team == "blue" else g.red_kernel)(t, mu[None], nu[None])[0]
        own = mu if team == "blue" else nu
        target = step.blue_target if team == "blue" else step.red_target
        np.testing.assert_allclose(np.einsum("s,sa,sat->t", own, pol, P), target, atol=1e-9)


def test_mean_fields_as_mappings_and_the_adapter_agree(e1: tuple[CompiledGame, Solution]) -> None:
    g, sol = e1
    flat = mftg.local_policy(g, sol, "blue", 0, [0.6, 0.4], [0.3, 0.7])
    named = mftg.local_policy(g, sol, "blue", 0, {"x1": 0.6, "x2": 0.4}, {"y1": 0.3, "y2": 0.7})
    assert np.array_equal(flat, named)
    # the one adapter from a solution to the strategy interface, as evaluate's maxmin
    a = solution_strategy(g, sol, "blue")(0, np.array([0.6, 0.4]), np.array([0.3, 0.7]))
    b = make_strategy("maxmin", "blue", g, sol)(0, np.array([0.6, 0.4]), np.array([0.3, 0.7]))
    assert np.array_equal(a, flat) and np.array_equal(b, flat)


def test_a_stationary_solution_ignores_t(e1d: tuple[CompiledGame, Solution]) -> None:
    g, sol = e1d
    mu, nu = [0.7, 0.3], [0.45, 0.55]
    first = mftg.local_policy(g, sol, "red", 0, mu, nu)
    for t in (1, 7, 1000):
        assert np.array_equal(mftg.local_policy(g, sol, "red", t, mu, nu), first)


def test_a_callable_and_a_mapping_are_strategies_too(e1: tuple[CompiledGame, Solution]) -> None:
    g, _ = e1
    seen: list[tuple[int, list[float]]] = []

    def mine(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        seen.append((t, mu.tolist()))
        return np.array([[mu[0], mu[1]], [0.0, 1.0]])  # reads the mean field

    pol = mftg.local_policy(g, mine, "blue", 1, [0.25, 0.75], [0.5, 0.5])
    assert np.array_equal(pol, [[0.25, 0.75], [0.0, 1.0]]) and seen == [(1, [0.25, 0.75])]
    as_map = mftg.local_policy(g, {"y1": "v2", "y2": {"v1": 0.5, "v2": 0.5}}, "red", 0,
                               [0.5, 0.5], [0.5, 0.5])  # fmt: skip
    assert np.array_equal(as_map, [[0.0, 1.0], [0.5, 0.5]])


def test_bad_arguments_are_one_line_user_errors(e1: tuple[CompiledGame, Solution]) -> None:
    g, sol = e1
    with pytest.raises(UserError, match="team: must be 'blue' or 'red'"):
        mftg.local_policy(g, sol, "green", 0, [0.5, 0.5], [0.5, 0.5])
    with pytest.raises(UserError, match=r"t: must be in 0\.\.1"):
        mftg.local_policy(g, sol, "blue", 2, [0.5, 0.5], [0.5, 0.5])
    with pytest.raises(UserError, match="mu: must be >= 0 and sum to 1"):
        mftg.local_policy(g, sol, "blue", 0, [0.5, 0.6], [0.5, 0.5])
    with pytest.raises(UserError, match="the callable returned"):
        mftg.local_policy(g, lambda t, m, n: [[2.0, -1.0], [0, 1]], "blue", 0, [1, 0], [1, 0])
