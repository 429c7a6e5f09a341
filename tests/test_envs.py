"""mftg's games as PettingZoo and Gymnasium environments (``mftg_cli/envs.py``).

Checked: both API checkers; the coordinator env's return against a hand-written rollout of
Example 1's kernels (1e-12) and against the package's mean-field rollout; the finite env's mean
return against the exact finite-N evaluation (4 standard errors); refusals; a callable trained
"elsewhere" certified through the env's wrapper, the API's and as the policy it is."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import mftg_cli as mftg
from mftg_cli.api import certify
from mftg_cli.certificates.search import rollout
from mftg_cli.envs import (
    FiniteGameEnv,
    action_to_local,
    as_strategy,
    coordinator_env,
    finite_env,
)
from mftg_cli.errors import UserError
from mftg_cli.finite.strategies import FixedStrategy
from mftg_cli.game.compiled import CompiledGame

GAMES = Path(__file__).resolve().parents[1] / "games"


def _game(name: str) -> CompiledGame:
    g = mftg.load_game(GAMES / name)
    assert isinstance(g, CompiledGame)
    return g


# --------------------------------------------------------------------------- API checkers
@pytest.mark.parametrize(("name", "n1", "n2"), [("example1.yaml", 3, 2),
                                                ("two_kinds.yaml", 4, 2)])  # fmt: skip
def test_parallel_api(name: str, n1: int, n2: int) -> None:
    env = finite_env(_game(name), n1, n2, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker's warnings (missing keys, revived agents)
        parallel_api_test(env, num_cycles=10)
    assert env.possible_agents == [*(f"blue_{i}" for i in range(n1)),
                                   *(f"red_{i}" for i in range(n2))]  # fmt: skip


def test_two_kinds_agents_stay_in_their_subpopulation() -> None:
    # 4 Blue agents split by the shares 0.3/0.7: largest remainder of (1.2, 2.8) -> (1, 3);
    # mu0 = [0.96, 0.04] per kind rounds to [1, 0] and [3, 0]: blue_0 fast at f1, the rest
    # slow at s1 (states f1, f2, s1, s2 = 0..3)
    g = _game("two_kinds.yaml")
    env = finite_env(g, 4, 2, seed=3)
    rng = np.random.default_rng(1)
    for _ in range(20):
        obs, _ = env.reset()
        assert [obs[f"blue_{i}"]["state"] for i in range(4)] == [0, 2, 2, 2]
        while env.agents:
            acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"])))
                    for a in env.agents}  # fmt: skip
            obs, *_ = env.step(acts)
            assert obs["blue_0"]["state"] in (0, 1)
            assert all(obs[f"blue_{i}"]["state"] in (2, 3) for i in (1, 2, 3))
            mu = obs["blue_0"]["mu"]
            # each kind's block of the empirical mean field sums to 1 (counts / N_p)
            assert mu[:2].sum() == 1.0 and abs(mu[2:].sum() - 1.0) < 1e-15


@pytest.mark.parametrize(("name", "side", "steps"), [
    ("example1.yaml", "blue", None), ("example1.yaml", "red", None),
    ("two_kinds.yaml", "blue", None), ("example1_discounted.yaml", "red", 5)])  # fmt: skip
def test_check_env(name: str, side: str, steps: int | None) -> None:
    check_env(coordinator_env(_game(name), side, "uniform", max_steps=steps),
              skip_render_check=True)  # fmt: skip


# --------------------------------------------------------------------------- exactness
def _example1_kernels(mu: np.ndarray, nu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """games/example1.yaml's kernels written out by hand: F (2, 2, 2), G (2, 2, 2)."""
    rho = 0.6
    a = [rho * mu[0] - (1 - rho) * nu[0], rho * mu[1] - (1 - rho) * nu[1]]
    b = [(1 - rho) * nu[0] - rho * mu[0], (1 - rho) * nu[1] - rho * mu[1]]

    def kernel(d: list[float]) -> np.ndarray:
        K = np.empty((2, 2, 2))
        K[0, 0] = [0.5 * (1 + d[0]), 0.5 * (1 - d[0])]
        K[0, 1] = [0.5 * (1 - 0.3 * d[0]), 0.5 * (1 + 0.3 * d[0])]
        K[1, 0] = [0.5 * (1 - d[1]), 0.5 * (1 + d[1])]
        K[1, 1] = [0.5 * (1 + 0.3 * d[1]), 0.5 * (1 - 0.3 * d[1])]
        return K

    return kernel(a), kernel(b)


def _episode(env: Any, action: np.ndarray) -> tuple[float, list[np.ndarray]]:
    obs, _ = env.reset(seed=0)
    total, seen, done = 0.0, [obs], False
    while not done:
        obs, r, term, trunc, _ = env.step(action)
        total += r
        seen.append(obs)
        done = term or trunc
    return total, seen


def test_coordinator_uniform_equals_hand_rollout() -> None:
    # Both teams uniform: mu' = einsum(mu, uniform, F), nu' likewise, at the same pair; the
    # only reward is mu_2(x2) at T = 2. Rounding only (a few dozen flops): 1e-12.
    g = _game("example1.yaml")
    mu, nu = np.array([0.96, 0.04]), np.array([0.04, 0.96])
    uni = np.full((2, 2), 0.5)
    for _ in range(2):
        F, G = _example1_kernels(mu, nu)
        mu, nu = np.einsum("x,xu,xuy->y", mu, uni, F), np.einsum("x,xu,xuy->y", nu, uni, G)
    expected = mu[1]
    for side, sign in (("blue", 1.0), ("red", -1.0)):
        env = coordinator_env(g, side, "uniform")
        # all-zero rows read as uniform; all-one rows normalize to uniform too
        for action in (np.zeros(4, np.float32), np.ones(4, np.float32)):
            total, seen = _episode(env, action)
            assert abs(total - sign * expected) < 1e-12
            np.testing.assert_allclose(seen[-1][:4], [*mu, *nu], rtol=0, atol=1e-12)
            assert [o[4] for o in seen] == [0.0, 0.5, 1.0]  # t / T


def test_coordinator_discounted_equals_rollout() -> None:
    # example1_discounted: r = mu(x2) at every t, gamma = 0.9, cut at K = 7 steps:
    # sum_{t<7} 0.9^t mu_t(x2) with both teams uniform, by the same einsum (kernels from the
    # compiled game, read at t = 0); no tail is added at a truncation.
    g = _game("example1_discounted.yaml")
    mu, nu = np.array([0.96, 0.04]), np.array([0.04, 0.96])
    uni = np.full((2, 2), 0.5)
    expected = 0.0
    for t in range(7):
        expected += 0.9**t * mu[1]
        F, G = g.blue_kernel(0, mu, nu)[0], g.red_kernel(0, mu, nu)[0]
        mu, nu = np.einsum("x,xu,xuy->y", mu, uni, F), np.einsum("x,xu,xuy->y", nu, uni, G)
    env = coordinator_env(g, "blue", "uniform", max_steps=7)
    total, _ = _episode(env, np.zeros(4))
    assert abs(total - expected) < 1e-12
    env.reset()
    for _ in range(6):
        assert env.step(np.zeros(4))[2:4] == (False, False)
    assert env.step(np.zeros(4))[2:4] == (False, True)  # truncated, not terminated


def test_coordinator_equals_the_package_mean_field_return() -> None:
    # The certificate search's rollout (certificates/search.py) is the package's mean-field
    # return sum_t gamma^t r_t under fixed policies; the env with Blue's action a fixed weight
    # table and Red "uniform" must give it (same dynamics, to rounding: 1e-12). two_kinds has
    # 4 Blue action slots, 2 available per state.
    g = _game("two_kinds.yaml")
    w = np.array([[3.0, 1.0, 0, 0], [0, 0, 0, 0], [0, 0, 1.0, 1.0], [0, 0, 0, 2.0]])
    local = action_to_local(g.blue, w.ravel())
    # weights normalized over the available slots; the all-zero row f2 uniform over u1, u2
    np.testing.assert_allclose(local, [[0.75, 0.25, 0, 0], [0.5, 0.5, 0, 0],
                                       [0, 0, 0.5, 0.5], [0, 0, 0, 1.0]], rtol=0, atol=1e-15)
    blue = FixedStrategy("w", "blue", local[None], stationary=True)
    sigma = np.broadcast_to(g.red.uniform_local(), (1, 2, 2, 2))
    assert g.blue.initial is not None and g.red.initial is not None
    want = rollout(g, blue, "blue", sigma, g.blue.initial, g.red.initial)[0]
    total, _ = _episode(coordinator_env(g, "blue", "uniform"), w.ravel())
    assert abs(total - want) < 1e-12
    assert 0.0 < want < 1.0  # m2 at T: a share of agents, not a trivial 0


# --------------------------------------------------------------------------- statistics
@pytest.mark.parametrize(("name", "n1", "n2", "episodes"), [
    ("example1.yaml", 2, 2, 4000), ("two_kinds.yaml", 4, 2, 2000)])  # fmt: skip
def test_finite_env_mean_matches_exact_evaluation(
    name: str, n1: int, n2: int, episodes: int
) -> None:  # fmt: skip
    # Every agent uniform over its available actions is the identical team strategy
    # "uniform"; the exact expectation over count vectors (finite/rollouts, the count-space
    # engine: no simulation) is the mean of the episode's Blue return. A sample mean is within
    # 4 standard errors of it but with probability ~6e-5 (the seeds are fixed: no flakes).
    g = _game(name)
    exact = mftg.evaluate(g, None, n1=n1, n2=n2, blue="uniform", red="uniform", exact=True)
    env = finite_env(g, n1, n2, seed=11)
    rng = np.random.default_rng(12)
    returns = np.empty(episodes)
    for e in range(episodes):
        obs, _ = env.reset()
        total = 0.0
        while env.agents:
            acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"])))
                    for a in env.agents}  # fmt: skip
            obs, rew, *_ = env.step(acts)
            vals = np.array(list(rew.values()))
            assert np.all(vals[:n1] == vals[0]) and np.all(vals[n1:] == -vals[0])
            total += rew["blue_0"]
        returns[e] = total
    se = returns.std(ddof=1) / np.sqrt(episodes)
    assert se > 0.003  # a real spread (N1 agents: mu(x2) in steps of 1/N_p)
    assert abs(returns.mean() - exact.mean) < 4 * se, (returns.mean(), exact.mean, se)


def test_finite_env_reward_convention() -> None:
    # example1's only reward is mu(x2) at T = 2, paid with the last step: step 1 pays 0, step
    # 2 pays the share of Blue agents at x2 after moving; Red's is its negative.
    env = finite_env(_game("example1.yaml"), 2, 2, seed=5)
    obs, _ = env.reset()
    assert obs["blue_0"]["t"] == 0 and list(obs["blue_0"]["mu"]) == [1.0, 0.0]
    acts = dict.fromkeys(env.agents, 0)
    _, rew, term, trunc, _ = env.step(acts)
    assert set(rew.values()) == {0.0} and not any(term.values()) and not any(trunc.values())
    obs, rew, term, trunc, _ = env.step(acts)
    share = obs["blue_0"]["mu"][1]
    assert rew["blue_1"] == share and rew["red_0"] == -share
    assert all(term.values()) and not any(trunc.values()) and env.agents == []
    with pytest.raises(ValueError, match="reset"):
        env.step({})


def test_discounted_finite_env_truncates() -> None:
    # gamma^t r_t per step with r = mu(x2): Blue starts all at x1 (mu(x2) = 0 at t = 0), so the
    # first reward is 0; the episode stops at max_steps = 3 by truncation.
    env = finite_env(_game("example1_discounted.yaml"), 2, 2, seed=0, max_steps=3)
    obs, _ = env.reset()
    steps = 0
    while env.agents:
        mu_x2 = obs["blue_0"]["mu"][1]
        obs, rew, term, trunc, _ = env.step(dict.fromkeys(env.agents, 1))
        assert rew["blue_0"] == pytest.approx(0.9**steps * mu_x2, abs=1e-15)
        steps += 1
    assert steps == 3 and all(trunc.values()) and not any(term.values())


# --------------------------------------------------------------------------- refusals
def test_bad_action_is_a_value_error() -> None:
    env = finite_env(_game("two_kinds.yaml"), 4, 2, seed=0)
    env.reset()
    acts = dict.fromkeys(env.agents, 0)
    acts["blue_0"] = 2  # slow's u1 slot; blue_0 is a fast agent at f1
    with pytest.raises(ValueError, match=r"blue_0: action 2 \(u1\) is not available in state f1"):
        env.step(acts)
    acts["blue_0"] = 7
    with pytest.raises(ValueError, match="blue_0: action 7"):
        env.step(acts)
    del acts["blue_0"]
    with pytest.raises(ValueError, match="missing"):
        env.step(acts)
    env2 = coordinator_env(_game("example1.yaml"), "blue")
    env2.reset()
    with pytest.raises(ValueError, match="3 entries, not S\\*A = 4"):
        env2.step(np.zeros(3))
    with pytest.raises(ValueError, match="non-finite"):
        env2.step(np.array([np.nan, 0, 0, 0]))


def test_discounted_game_needs_max_steps() -> None:
    g = _game("example1_discounted.yaml")
    with pytest.raises(UserError, match="max_steps"):
        finite_env(g, 2, 2)
    with pytest.raises(UserError, match="max_steps"):
        coordinator_env(g, "blue", "uniform")
    with pytest.raises(UserError, match="side"):
        coordinator_env(_game("example1.yaml"), "green")


# --------------------------------------------------------------------------- certification
def test_callable_certified_like_its_policy() -> None:
    # A "trained" policy: a lambda returning a fixed local policy. The API's callable path,
    # the env's as_strategy wrapper and the same policy given as a mapping are the same
    # strategy, so the same deterministic certificate (same seed) gives the same number; and
    # the search's value (the best Red response found, whose starts include uniform Red) is
    # at most the return against uniform Red that the coordinator env measures.
    g = _game("example1.yaml")
    pol = np.array([[0.3, 0.7], [1.0, 0.0]])

    def trained(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        return pol

    mapping = {"x1": {"u1": 0.3, "u2": 0.7}, "x2": {"u1": 1.0}}
    values = [certify(g, s, "blue", method="search", starts=3, iterations=10).guaranteed
              for s in (trained, as_strategy(trained, "blue", g), mapping)]
    assert max(values) - min(values) < 1e-12, values
    grid = [certify(g, s, "blue", method="grid", resolution=30, check=False).guaranteed
            for s in (trained, as_strategy(trained, "blue", g))]
    assert grid[0] == grid[1]
    against_uniform, _ = _episode(coordinator_env(g, "blue", "uniform"), pol.ravel())
    assert values[0] <= against_uniform + 1e-12
    # the opponent may be the callable too: Red "uniform" against Blue's callable
    red_env = coordinator_env(g, "red", trained)
    total, _ = _episode(red_env, np.zeros(4))
    assert abs(total + against_uniform) < 1e-12


def test_as_strategy_checks_outputs() -> None:
    g = _game("example1.yaml")
    bad = as_strategy(lambda t, mu, nu: np.array([[0.5, 0.4], [1.0, 0.0]]), "blue", g)
    with pytest.raises(UserError, match="blue"):
        bad(0, np.array([0.5, 0.5]), np.array([0.5, 0.5]))
    env = coordinator_env(g, "blue", lambda t, mu, nu: np.ones((3, 2)))
    env.reset()
    with pytest.raises(UserError, match="opponent"):
        env.step(np.zeros(4))
    assert isinstance(finite_env(g, 1, 1), FiniteGameEnv)
