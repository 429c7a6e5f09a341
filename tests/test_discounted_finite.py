"""Discounted finite populations (issue 17): the count-space engine's infinite horizon and the
discount of a finite horizon, for exact evaluation, the exact best response and the finite game.

References: the truncation identity (a finite game with rewards ``gamma^t r`` and horizon ``T``
is the discounted game up to its tail, ``gamma^T 2 max|r| / (1 - gamma)``); the scaling identity
of a discounted finite horizon; a game with a closed form derived below; honest certified
bounds (the distance to a run at a 100x smaller tolerance); Monte Carlo within its confidence
interval plus its bias bound; brute force over stationary deterministic policies for N <= 2.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from pathlib import Path

import numpy as np
import pytest

from mftg_cli.errors import ResourceError, UserError
from mftg_cli.finite.best_response import best_response
from mftg_cli.finite.engine import CountSpace, Limits, backward_induction, value_iteration
from mftg_cli.finite.matrixgame import certified_game, matrix_game
from mftg_cli.finite.operators import EvaluationOperator, GameOperator, ResponseOperator
from mftg_cli.finite.rollouts import evaluate, exact_evaluation, reward_bound
from mftg_cli.finite.strategies import FixedStrategy, StepCache, make_strategy
from mftg_cli.finite.value import KINDS, finite_value, stage_game
from mftg_cli.game.compile import load_game
from mftg_cli.game.compiled import CompiledGame, Team
from tests.conftest import invoke, invoke_json
from tests.randgames import random_game

GAMES = Path(__file__).resolve().parent.parent / "games"
#: The finite horizon's LP tolerance (HiGHS, about 1e-9; matrix_game's docstring): values that
#: went through an LP of the finite path agree to it only.
LP_TOL = 1e-8


# --------------------------------------------------------------------------- games
def rough(seed: int, nx: int = 2, ny: int = 2, gamma: float = 0.7) -> CompiledGame:
    """A stationary random game whose stage games often lack a pure saddle: the random game's
    kernels sharpened (nearly deterministic moves) and a reward ``sum_k W_k cos(f_k . (mu, nu) +
    phase_k)`` (as tests/test_finite_value.py's rough games, without ``t``)."""
    g = random_game(seed, nx=nx, ny=ny, horizon=None, discount=gamma)
    rng = np.random.default_rng(1000 + seed)
    W = rng.normal(size=4)
    freq = rng.normal(scale=6.0, size=(4, nx + ny))
    phase = rng.uniform(0.0, 2 * math.pi, size=4)

    def reward(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        out: np.ndarray = np.cos(np.concatenate([mu, nu], axis=1) @ freq.T + phase) @ W
        return out

    def sharp(team: Team) -> Team:
        def kernel(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
            P = np.asarray(team.kernel(t, mu, nu)) ** 4
            out: np.ndarray = P / P.sum(axis=-1, keepdims=True)
            return out

        return dataclasses.replace(team, kernel=kernel)

    return dataclasses.replace(g, reward_fn=reward, blue=sharp(g.blue), red=sharp(g.red))


def truncated(game: CompiledGame, T: int) -> CompiledGame:
    """The undiscounted finite game with horizon ``T`` and rewards ``gamma^t r`` of a stationary
    discounted ``game``: the same objective up to the rewards after ``T``."""
    g, fn = game.discount, game.reward_fn
    return dataclasses.replace(
        game, horizon=T, discount=1.0, reward_fn=lambda t, mu, nu: g**t * fn(0, mu, nu)
    )


def stationary_policy(team: Team, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pol = rng.random((team.n_states, team.n_actions)) * team.available
    return np.asarray(pol / pol.sum(axis=-1, keepdims=True))


def fixed(game: CompiledGame, side: str, seed: int) -> FixedStrategy:
    """A random stationary local policy as a strategy of ``game`` (one per ``t`` if finite)."""
    team = game.blue if side == "blue" else game.red
    pol = stationary_policy(team, seed)
    if game.horizon is None:
        return FixedStrategy(f"p{seed}", side, pol[None], stationary=True)
    return FixedStrategy(f"p{seed}", side, np.broadcast_to(pol, (game.horizon, *pol.shape)))


def tail(game: CompiledGame, T: int, n1: int, n2: int, k0: np.ndarray, l0: np.ndarray) -> float:
    """``gamma^T 2 max|r| / (1 - gamma)`` with ``max|r|`` over every joint count pair (exact)."""
    R, exact = reward_bound(game, n1, n2, k0, l0)
    assert exact
    return float(game.discount**T * 2 * R / (1 - game.discount))


# --------------------------------------------------------------------------- truncation
CASES = [(1, 2, 2, 3, 2), (2, 3, 2, 2, 2), (5, 2, 3, 2, 2)]


@pytest.mark.parametrize(("seed", "nx", "ny", "n1", "n2"), CASES)
def test_truncated_finite_game_reproduces_the_discounted_values(
    seed: int, nx: int, ny: int, n1: int, n2: int
) -> None:
    # The finite game with horizon T and rewards gamma^t r sums the same rewards as the
    # discounted game up to t = T; the rewards after T add at most gamma^(T+1) max|r| / (1 -
    # gamma), whatever the teams do, so every value (each a max-min / matrix-game value / min-max
    # of the objective) moves by at most that, within the gamma^T 2 max|r| / (1 - gamma).
    game = rough(seed, nx, ny, gamma=0.6)
    T = 10
    inf, fin = finite_value(game, n1, n2), finite_value(truncated(game, T), n1, n2)
    assert inf.stationary and inf.error_bound is not None and inf.error_bound <= 1e-9
    bound = tail(game, T, n1, n2, inf.blue0, inf.red0) + inf.error_bound
    for k in KINDS:
        a, b = getattr(inf, k), getattr(fin, k)
        assert abs(a - b) <= bound + (LP_TOL if k == "value" else 1e-12), (k, a, b, bound)
    assert inf.pure_lower <= inf.value + 1e-9 <= inf.pure_upper + 2e-9
    # the best responses and the exact evaluation of fixed stationary strategies alike
    blue, red = fixed(game, "blue", seed), fixed(game, "red", seed + 1)
    gt = truncated(game, T)
    bt, rt = fixed(gt, "blue", seed), fixed(gt, "red", seed + 1)
    for side, opp, opp_t in (("red", blue, bt), ("blue", red, rt)):
        a = best_response(game, opp, side, n1, n2)
        b = best_response(gt, opp_t, side, n1, n2)
        assert a.error_bound is not None
        assert abs(a.value - b.value) <= bound + a.error_bound + 1e-12, side
    ea = exact_evaluation(game, blue, red, inf.blue0, inf.red0)
    eb = exact_evaluation(gt, bt, rt, inf.blue0, inf.red0)
    assert ea.error_bound is not None and ea.error_bound <= 1e-9
    assert abs(ea.value - eb.value) <= bound + 1e-12


def test_the_truncation_bound_is_attained_in_order() -> None:
    """The test above can fail: with T = 1 the difference is of the order of the bound."""
    game = rough(1, gamma=0.6)
    inf, fin = finite_value(game, 3, 2), finite_value(truncated(game, 1), 3, 2)
    assert abs(inf.value - fin.value) > 0.01 * tail(game, 1, 3, 2, inf.blue0, inf.red0)


# --------------------------------------------------------------------------- scaling
def scaled(game: CompiledGame) -> CompiledGame:
    """The undiscounted game with rewards ``gamma^t r_t`` of a discounted finite ``game``."""
    g, fn = game.discount, game.reward_fn
    return dataclasses.replace(game, discount=1.0, reward_fn=lambda t, mu, nu: g**t * fn(t, mu, nu))


@pytest.mark.parametrize("seed", [2, 7])
def test_finite_discount_equals_undiscounted_rewards_gamma_t_r_t(seed: int) -> None:
    # With discount gamma the tables are J_t = r_t + gamma opt E[J_{t+1}], J_T = r_T. Those of
    # the undiscounted game with rewards gamma^t r_t are K_t = gamma^t r_t + opt E[K_{t+1}]. By
    # induction K_t = gamma^t J_t: K_T = gamma^T r_T, and K_t = gamma^t r_t + opt E[gamma^(t+1)
    # J_{t+1}] = gamma^t (r_t + gamma opt E[J_{t+1}]) since max, min and the value of a matrix
    # game commute with a positive factor. At t = 0 the two are equal.
    base = random_game(seed, nx=2, ny=2, horizon=3)
    game = dataclasses.replace(base, discount=0.7)
    other = scaled(game)
    a, b = finite_value(game, 3, 2), finite_value(other, 3, 2)
    for k in KINDS:
        tol = LP_TOL if (k == "value" and a.lps) else 1e-12
        assert getattr(a, k) == pytest.approx(getattr(b, k), abs=tol), k
    blue, red = fixed(game, "blue", seed), fixed(game, "red", seed + 1)
    for side, opp in (("red", blue), ("blue", red)):
        assert best_response(game, opp, side, 3, 2).value == pytest.approx(
            best_response(other, opp, side, 3, 2).value, abs=1e-12
        )
    k0, l0 = a.blue0, a.red0
    assert exact_evaluation(game, blue, red, k0, l0).value == pytest.approx(
        exact_evaluation(other, blue, red, k0, l0).value, abs=1e-12
    )
    # Monte Carlo: the same draws, the returns summed with the weights inside or outside
    mc = [evaluate(g, None, 3, 2, blue, red, episodes=500, seed=4).mean for g in (game, other)]
    assert mc[0] == pytest.approx(mc[1], abs=1e-12)
    # and an undiscounted game is unchanged by the discount machinery (gamma = 1 exactly)
    assert finite_value(base, 3, 2).value == finite_value(scaled(base), 3, 2).value


# --------------------------------------------------------------------------- closed form
A_X, A_Y, C0 = 1.0, -0.5, 0.25  # r(mu, nu) = A_X mu(x1) + A_Y nu(y1) + C0
GAMMA = 0.8
#: Blue's kernel: at x1, u1 stays with probability 0.9 and u2 with 0.6; at x2, u1 reaches x1
#: with probability 0.2 and u2 with 0.5. Red has one action: y1 -> y2 w.p. 0.3, y2 -> y1 w.p. 0.4.
BLUE_LEAVE = {"u1": 0.1, "u2": 0.4}
BLUE_ARRIVE = {"u1": 0.2, "u2": 0.5}
RED_LEAVE, RED_ARRIVE = 0.3, 0.4


def switching_game() -> CompiledGame:
    def blue_kernel(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        F = np.zeros((mu.shape[0], 2, 2, 2))
        for a, u in enumerate(("u1", "u2")):
            F[:, 0, a] = [1 - BLUE_LEAVE[u], BLUE_LEAVE[u]]
            F[:, 1, a] = [BLUE_ARRIVE[u], 1 - BLUE_ARRIVE[u]]
        return F

    def red_kernel(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        G = np.zeros((mu.shape[0], 2, 1, 2))
        G[:, 0, 0] = [1 - RED_LEAVE, RED_LEAVE]
        G[:, 1, 0] = [RED_ARRIVE, 1 - RED_ARRIVE]
        return G

    def reward(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        out: np.ndarray = A_X * mu[:, 0] + A_Y * nu[:, 0] + C0
        return out

    blue = Team("blue", ("x1", "x2"), ("u1", "u2"), np.ones((2, 2), bool), blue_kernel,
                np.array([0.5, 0.5]), uses_mu=False, uses_nu=False, uses_t=False)  # fmt: skip
    red = Team("red", ("y1", "y2"), ("v1",), np.ones((2, 1), bool), red_kernel,
               np.array([1.0, 0.0]), uses_mu=False, uses_nu=False, uses_t=False)  # fmt: skip
    return CompiledGame("switching", None, 0.5, blue, red, reward, discount=GAMMA)


def discounted_share(m0: float, leave: float, arrive: float, gamma: float = GAMMA) -> float:
    """``sum_t gamma^t E[mu_t(x1)]`` when every agent leaves x1 w.p. ``leave`` and enters it
    w.p. ``arrive``, independently.

    Derivation: E[mu_{t+1}(x1) | mu_t] = (1 - leave) mu_t(x1) + arrive (1 - mu_t(x1)) = arrive +
    lam mu_t(x1) with lam = 1 - leave - arrive, so m_t = E mu_t(x1) = m* + lam^t (m0 - m*) with
    the fixed point m* = arrive / (leave + arrive), and sum_t gamma^t m_t = m* / (1 - gamma) +
    (m0 - m*) / (1 - gamma lam). The count-space values are these at m0 = k1 / N1: exact for
    every N, since the reward is linear in the counts and E is linear.
    """
    lam = 1.0 - leave - arrive
    star = arrive / (leave + arrive)
    return star / (1 - gamma) + (m0 - star) / (1 - gamma * lam)


def closed_form(m0: float, n0: float, leave: float, arrive: float) -> float:
    """``J = A_X S_blue + A_Y S_red + C0 / (1 - gamma)`` (:func:`discounted_share` per team)."""
    return (A_X * discounted_share(m0, leave, arrive)
            + A_Y * discounted_share(n0, RED_LEAVE, RED_ARRIVE) + C0 / (1 - GAMMA))  # fmt: skip


def test_closed_form_count_space_values() -> None:
    # Blue maximizes: with J linear and increasing in mu(x1) (slope A_X / (1 - gamma lam) > 0),
    # the greedy allocation maximizes E mu'(x1), i.e. every agent takes the action most likely to
    # be at x1 next (u1 at x1, u2 at x2: leave 0.1, arrive 0.5), and that policy's value is
    # linear increasing again: policy iteration's fixed point, so optimal. Red cannot act, so
    # all three finite values are J* and Blue's best response is it too. Under Blue's uniform
    # policy an agent leaves x1 w.p. (0.1 + 0.4) / 2 and arrives w.p. (0.2 + 0.5) / 2.
    game = switching_game()
    n1, n2 = 4, 3
    k0, l0 = np.array([1, 3]), np.array([2, 1])
    star = closed_form(1 / 4, 2 / 3, 0.1, 0.5)
    fv = finite_value(game, n1, n2, k0, l0)
    assert fv.error_bound is not None and fv.error_bound <= 1e-9
    for k in KINDS:
        assert getattr(fv, k) == pytest.approx(star, abs=1e-9), k
    # at every state of the closed set, not only the start
    tab = fv.tables
    sp = fv.space
    for pos in range(tab.sets[0].size):
        m, n = sp.blue[tab.sets[0].ib[pos]], sp.red[tab.sets[0].ir[pos]]
        want = closed_form(m[0] / n1, n[0] / n2, 0.1, 0.5)
        assert tab.values[0][:, pos] == pytest.approx([want] * 3, abs=1e-9)
    red = make_strategy("uniform", "red", game, None)
    br = best_response(game, red, "blue", n1, n2, k0, l0)
    assert br.value == pytest.approx(star, abs=1e-9)
    assert br.allocation(7, k0, l0).tolist() == [[1, 0], [0, 3]]  # any t: stationary
    blue = make_strategy("uniform", "blue", game, None)
    uni = closed_form(1 / 4, 2 / 3, 0.25, 0.35)
    ev = exact_evaluation(game, blue, red, k0, l0)
    assert ev.value == pytest.approx(uni, abs=1e-12)  # a linear solve: rounding only
    assert ev.error_bound is not None and ev.error_bound <= 1e-12
    # Red's "best response" has nothing to choose: the evaluation again
    assert best_response(game, blue, "red", n1, n2, k0, l0).value == pytest.approx(uni, abs=1e-9)


def test_monte_carlo_of_an_infinite_game_within_ci_and_bias() -> None:
    game = switching_game()
    blue = make_strategy("uniform", "blue", game, None)
    red = make_strategy("uniform", "red", game, None)
    res = evaluate(game, None, 5, 4, blue, red, episodes=4_000, seed=3)
    want = closed_form(res.mu0[0], res.nu0[0], 0.25, 0.35)
    assert res.truncation is not None and res.bias_bound is not None
    assert res.reward_bound_exact
    # max|r| over every count pair: |A_X m + A_Y n + C0| is largest at mu(x1) = 1, nu(y1) = 0
    assert res.reward_bound == pytest.approx(1.25, abs=1e-15)
    assert res.truncation == game.kind.truncation(1.25)
    assert res.bias_bound == pytest.approx(GAMMA**res.truncation * 1.25 / (1 - GAMMA))
    assert res.bias_bound <= 1e-9 * 1.25
    assert abs(res.mean - want) <= 4 * res.stderr + res.bias_bound
    assert res.stderr > 0
    data = res.to_json()
    assert data["horizon"] == "infinite" and data["discount"] == GAMMA
    assert data["truncation"] == res.truncation and data["bias_bound"] == res.bias_bound
    ex = evaluate(game, None, 5, 4, blue, red, exact=True)
    assert ex.mean == pytest.approx(want, abs=1e-12) and ex.error_bound is not None


# --------------------------------------------------------------------------- honest bounds
def _engine_run(game: CompiledGame, op: object, n1: int, n2: int, tol: float, accelerate: bool,
                ) -> tuple[np.ndarray, np.ndarray, object]:  # fmt: skip
    space = CountSpace.of(game, n1, n2)
    assert game.blue.initial is not None and game.red.initial is not None
    from mftg_cli.finite.counts import round_to_counts

    start = space.key(round_to_counts(game.blue.initial, n1), round_to_counts(game.red.initial, n2))
    fp = value_iteration(game, space, op, start, Limits(20_000, 1e15, 2**34),  # type: ignore[arg-type]
                         tolerance=tol, accelerate=accelerate)  # fmt: skip
    return fp.values, fp.error_bound, fp


@pytest.mark.parametrize("accelerate", [False, True])
def test_certified_bound_is_honest(accelerate: bool) -> None:
    # Plain value iteration's bound is tight (gamma delta / (1 - gamma) over-estimates the error
    # by a bounded factor), so the distance to a run at a 100x smaller tolerance is a good part of
    # it: a bound that were too optimistic would fail. The three tables of a game with mixed stage
    # games (Shapley's iteration, certified matrix games) and a best response.
    game = rough(3, gamma=0.85)
    for make in (
        lambda: GameOperator(game, "finite game"),
        lambda: ResponseOperator(game, "red", fixed(game, "blue", 9), "best response"),
    ):
        a, bound_a, fp = _engine_run(game, make(), 3, 3, 1e-6, accelerate)
        b, bound_b, _ = _engine_run(game, make(), 3, 3, 1e-8, accelerate)
        dist = np.max(np.abs(a - b), axis=1)
        assert np.all(bound_a <= 1e-6) and np.all(bound_b <= 1e-8)
        assert np.all(dist <= bound_a + bound_b), (dist, bound_a)
        if not accelerate:
            assert float(np.max(dist)) >= 0.05 * float(np.max(bound_a))  # not vacuous
            assert fp.iterations > 40  # type: ignore[attr-defined]


def test_certified_matrix_games_bracket_the_value() -> None:
    rng = np.random.default_rng(0)
    for trial in range(40):
        M = rng.normal(size=(int(rng.integers(1, 7)), int(rng.integers(1, 7))))
        if trial % 4 == 0:  # duplicated rows and columns: degenerate supports
            M = np.vstack([M, M[:1]])
            M = np.hstack([M, M[:, :1]])
        ref = matrix_game(M)
        warm = None if trial % 3 else (np.array([0]), np.array([M.shape[1] - 1]))  # a bad guess
        cg = certified_game(M, warm)
        assert np.min(cg.x @ M) >= cg.value - cg.error - 1e-15
        assert np.max(M @ cg.y) <= cg.value + cg.error + 1e-15
        assert cg.error <= 1e-12 * (1 + np.abs(M).max())
        assert abs(cg.value - ref.value) <= cg.error + LP_TOL
        again = certified_game(M + 1e-12, (cg.rows, cg.cols))  # warm start on the right support
        assert not again.lp and again.error <= 1e-12


# --------------------------------------------------------------------------- brute force
def _policy_value(P: np.ndarray, r: np.ndarray, gamma: float) -> np.ndarray:
    """``(I - gamma P)^-1 r`` for a batch ``P: (K, n, n)``."""
    n = r.size
    rhs = np.broadcast_to(r, (P.shape[0], n))[..., None]
    return np.linalg.solve(np.eye(n)[None] - gamma * P, rhs)[..., 0]


def _labeled(game: CompiledGame) -> tuple[list[tuple[int, int]], np.ndarray, np.ndarray]:
    """One Blue and one Red agent: states ``(x, y)``, the law ``T[s, a, b, s']`` and ``r[s]``."""
    X, Y = game.blue.n_states, game.red.n_states
    states = [(x, y) for x in range(X) for y in range(Y)]
    U, V = game.blue.n_actions, game.red.n_actions
    T = np.zeros((len(states), U, V, len(states)))
    r = np.zeros(len(states))
    for i, (x, y) in enumerate(states):
        mu, nu = np.eye(X)[x][None], np.eye(Y)[y][None]
        F, G = game.blue_kernel(0, mu, nu)[0], game.red_kernel(0, mu, nu)[0]
        r[i] = float(game.reward(0, mu, nu)[0])
        for j, (x2, y2) in enumerate(states):
            T[i, :, :, j] = F[x, :, x2][:, None] * G[y, :, y2][None, :]
    return states, T, r


#: Matching pennies, discounted: each agent stays or switches (deterministically); Blue is paid
#: 1 at every step where the two are apart. With one agent a team the stage game at any state is
#: [[A, B], [B, A]] in the next state's values (A apart, B together): both staying or both
#: switching keeps apart-ness. So val = (A + B) / 2, A = 1 + gamma (A + B) / 2 and B = gamma
#: (A + B) / 2: A - B = 1, A + B = 1 / (1 - gamma); gamma = 0.8 gives A = 3, B = 2. Blue
#: committing first (pure_lower) is always met: Bl = gamma Bl = 0, Al = 1; Red committing first
#: (pure_upper) is always avoided: Au = 1 + gamma Au = 5, Bu = gamma Au = 4. The start is
#: together: (0, 2, 4).
PENNIES = """\
name: pennies
horizon: infinite
discount: 0.8
rho: 0.5
blue:
  states: [x1, x2]
  actions: [stay, switch]
  initial: {x1: 1, x2: 0}
  kernel:
    x1: {stay: {x1: 1}, switch: {x2: 1}}
    x2: {stay: {x2: 1}, switch: {x1: 1}}
red:
  states: [y1, y2]
  actions: [stay, switch]
  initial: {y1: 1, y2: 0}
  kernel:
    y1: {stay: {y1: 1}, switch: {y2: 1}}
    y2: {stay: {y2: 1}, switch: {y1: 1}}
reward: "mu[x1]*nu[y2] + mu[x2]*nu[y1]"
"""


def pennies() -> CompiledGame:
    from mftg_cli.game.compile import compile_game

    return compile_game(PENNIES, "pennies.yaml")


def test_matching_pennies_closed_form(tmp_path: Path) -> None:
    fv = finite_value(pennies(), 1, 1)
    assert fv.lps > 0  # mixed stage games: Shapley's iteration with certified matrix games
    assert fv.error_bounds is not None and max(fv.error_bounds.values()) <= 1e-9
    assert (fv.pure_lower, fv.value, fv.pure_upper) == pytest.approx((0.0, 2.0, 4.0), abs=1e-9)
    assert [p for p, _ in fv.blue_mixed] == pytest.approx([0.5, 0.5], abs=1e-9)
    path = tmp_path / "pennies.yaml"
    path.write_text(PENNIES)
    data = invoke_json("finite", path, "--n1", 1, "--n2", 1)
    assert data["value"] == pytest.approx(2.0, abs=1e-9) and data["lps"] > 0  # type: ignore[operator]


@pytest.mark.parametrize("which", ["rough4", "rough11", "pennies"])
def test_brute_force_stationary_policies_one_agent_a_team(which: str) -> None:
    # N1 = N2 = 1: a joint count state is the pair of agents' states and an allocation is the
    # agent's action, so the finite game is a 4-state stochastic game with 2 x 2 actions.
    # Stationary deterministic policies are optimal in discounted MDPs, and in the sequential
    # stage games behind pure_lower (Blue commits, Red replies) and pure_upper: each value is a
    # max over one side's stationary policies of a min over the other's (given it), all 16 x 16
    # evaluated by linear solves. The mixed value: the stationary mixtures read off the final
    # stage games must guarantee it against every pure stationary reply.
    game = pennies() if which == "pennies" else rough(int(which[5:]), gamma=0.75)
    seed = 3
    states, T, r = _labeled(game)
    n, g = len(states), game.discount
    pols = np.array(list(itertools.product(range(2), repeat=n)))  # (16, n)
    ar = np.arange(n)
    P = T[ar[None, None, :], pols[:, None, :], pols[None, :, :]]  # (16 blue, 16 red, n, n)
    V = _policy_value(P.reshape(-1, n, n), r, g).reshape(16, 16, n)
    for s0 in range(n):
        x0, y0 = states[s0]
        k0, l0 = np.eye(2, dtype=np.int64)[x0], np.eye(2, dtype=np.int64)[y0]
        fv = finite_value(game, 1, 1, k0, l0)
        lower = V[:, :, s0].min(axis=1).max()  # Blue commits to a policy, Red replies
        upper = V[:, :, s0].max(axis=0).min()
        assert fv.pure_lower == pytest.approx(lower, abs=1e-9)
        assert fv.pure_upper == pytest.approx(upper, abs=1e-9)
        blue = fixed(game, "blue", seed)
        q = np.einsum("sa,sabz->sbz", blue.policies[0][[x for x, _ in states]], T)  # (n, V, n)
        Pr = q[ar[None, :], pols, :]  # (16, n, n): Red's stationary policies vs Blue's policy
        worst = _policy_value(Pr, r, g)[:, s0].min()
        assert best_response(game, blue, "red", 1, 1, k0, l0).value == pytest.approx(
            worst, abs=1e-9
        )
    # the mixed value: Blue's stationary mixtures guarantee it, Red's hold Blue to it
    fv = finite_value(game, 1, 1, np.array([1, 0]), np.array([1, 0]))
    dense = fv.values[:, 0]  # (3, C1, C2)
    xs, ys = [], []
    for x, y in states:
        st = stage_game(game, 0, np.eye(2, dtype=np.int64)[x], np.eye(2, dtype=np.int64)[y], dense)
        mg = matrix_game(st.M[1])
        xs.append(mg.x @ st.blue_alloc[:, x, :])  # the agent's action probabilities
        ys.append(mg.y @ st.red_alloc[:, y, :])
    X_, Y_ = np.array(xs), np.array(ys)  # (n, 2)
    Pb = np.einsum("sa,sabz->sbz", X_, T)[ar[None, :], pols, :]  # Red's pure replies to Blue's x
    Pr = np.einsum("sb,sabz->saz", Y_, T)[ar[None, :], pols, :]  # Blue's pure replies to y
    s0 = states.index((0, 0))
    assert _policy_value(Pb, r, g)[:, s0].min() >= fv.value - 1e-7
    assert _policy_value(Pr, r, g)[:, s0].max() <= fv.value + 1e-7
    assert fv.pure_lower - 1e-9 <= fv.value <= fv.pure_upper + 1e-9


def test_brute_force_best_response_of_two_agents() -> None:
    # N1 = 2 Blue agents against one Red agent playing a fixed stationary policy: Blue's count
    # vectors (0,2), (1,1), (2,0) have 3, 4, 3 allocations (agents per action at each state),
    # times Red's 2 count vectors: 6 joint states and 3*4*3 squared = 1296 stationary
    # deterministic Blue policies, each evaluated by a linear solve; Blue's best response is
    # the largest value from the start.
    from mftg_cli.finite.counts import allocation_pmf, sum_multinomials_pmf

    game = rough(6, gamma=0.8)
    red = fixed(game, "red", 2)
    space = CountSpace.of(game, 2, 1)
    k0, l0 = np.array([1, 1]), np.array([1, 0])
    res = best_response(game, red, "blue", 2, 1, k0, l0)
    n = space.joint  # states in key order: i * C2 + j
    rew = np.empty(n)
    laws: list[list[np.ndarray]] = []  # per state, per allocation: the next state's law (n,)
    for key in range(n):
        i, j = divmod(key, space.C2)
        m, l_ = space.blue[i], space.red[j]
        mu, nu = (m / 2.0)[None], (l_ / 1.0)[None]
        rew[key] = float(game.reward(0, mu, nu)[0])
        F, G = game.blue_kernel(0, mu, nu), game.red_kernel(0, mu, nu)[0]
        q = np.einsum("sa,saz->sz", red.policies[0], G)  # where the Red agent lands
        pr = sum_multinomials_pmf(l_, q[None])[0]  # (C2,)
        row = []
        for a in range(m[0] + 1):
            for b in range(m[1] + 1):
                alloc = np.array([[a, m[0] - a], [b, m[1] - b]])
                row.append(np.outer(allocation_pmf(alloc, F)[0], pr).reshape(-1))
        laws.append(row)
    start = space.key(k0, l0)
    best = -np.inf
    for choice in itertools.product(*[range(len(r_)) for r_ in laws]):
        P = np.array([laws[s_][k] for s_, k in enumerate(choice)])
        best = max(best, float(np.linalg.solve(np.eye(n) - game.discount * P, rew)[start]))
    assert res.value == pytest.approx(best, abs=1e-9)


# --------------------------------------------------------------------------- the engine
def test_backward_induction_of_the_evaluation_equals_forward_propagation() -> None:
    # The two drivers on one operator: E[sum_t r_t] by propagating the law forward (exact mode)
    # and J_0 of J_t = r_t + E[J_{t+1}] backward, over the same reachable states.
    game = random_game(3, nx=3, ny=2, horizon=3)
    blue, red = fixed(game, "blue", 1), fixed(game, "red", 2)
    k0, l0 = np.array([1, 1, 1]), np.array([2, 1])
    fwd = exact_evaluation(game, blue, red, k0, l0)
    space = CountSpace.of(game, 3, 3)
    tab = backward_induction(game, space, EvaluationOperator(game, blue, red),
                             space.key(k0, l0), Limits(20_000, 1e15, 2**32))  # fmt: skip
    assert float(tab.values[0][0, 0]) == pytest.approx(fwd.value, abs=1e-12)
    assert max(s.size for s in tab.sets) == fwd.support
    # infinite horizon: the linear solve and value iteration of the same operator
    inf = random_game(3, nx=3, ny=2, horizon=None, discount=0.9)
    blue, red = fixed(inf, "blue", 1), fixed(inf, "red", 2)
    lin = exact_evaluation(inf, blue, red, k0, l0)
    space = CountSpace.of(inf, 3, 3)
    fp = value_iteration(inf, space, EvaluationOperator(inf, blue, red), space.key(k0, l0),
                         Limits(20_000, 1e15, 2**32), accelerate=False)  # fmt: skip
    assert float(fp.values[0, fp.states.position(space.key(k0, l0))]) == pytest.approx(
        lin.value, abs=float(fp.error_bound[0]) + 1e-12
    )


def test_stationary_strategies_and_solutions() -> None:
    game = switching_game()
    uni = make_strategy("uniform", "blue", game, None)
    assert isinstance(uni, FixedStrategy) and uni.stationary and uni.policies.shape == (1, 2, 2)
    assert np.array_equal(uni(0, np.array([1.0, 0]), np.array([1.0, 0])),
                          uni(123, np.array([1.0, 0]), np.array([1.0, 0])))  # fmt: skip

    class Stationary:
        stationary = True

    calls: list[int] = []

    def step_fn(g: object, sol: object, t: int, mu: np.ndarray, nu: np.ndarray, kind: str):  # type: ignore[no-untyped-def]
        calls.append(t)
        from types import SimpleNamespace

        local = {"blue_local": np.full((2, 2), 0.5), "red_local": np.ones((2, 1))}
        return SimpleNamespace(value=0.0, blue_target=mu, red_target=nu, **local)

    cache = StepCache(game, Stationary(), step_fn)  # type: ignore[arg-type]
    mu, nu = np.array([0.5, 0.5]), np.array([1.0, 0.0])
    for t in (0, 1, 5, 100):
        cache.get(t, "lower", mu, nu)
    assert calls == [0] and cache.calls == 1  # each pair solved once, at t = 0


def test_time_keyed_policy_files_are_refused_for_an_infinite_game(tmp_path: Path) -> None:
    game = switching_game()
    per_t = tmp_path / "pt.yaml"
    per_t.write_text("0: {x1: u1, x2: u2}\ndefault: {x1: u2, x2: u2}\n")
    with pytest.raises(UserError) as e:
        make_strategy(f"policy:{per_t}", "blue", game, None)
    assert len(e.value.problems) == 1 and "--blue" in str(e.value) and "infinite" in str(e.value)
    ok = tmp_path / "ok.yaml"
    ok.write_text("x1: u1\nx2: {u1: 0.25, u2: 0.75}\n")
    pol = make_strategy(f"policy:{ok}", "blue", game, None)
    assert isinstance(pol, FixedStrategy) and pol.stationary
    assert pol(50, np.array([1.0, 0]), np.array([1.0, 0])).tolist() == [[1, 0], [0.25, 0.75]]


# --------------------------------------------------------------------------- issue 20
def _ring_game(n_states: int) -> str:
    xs = [f"x{i + 1}" for i in range(n_states)]
    ys = [f"y{i + 1}" for i in range(n_states)]

    def kernel(st: list[str], a: str, b: str) -> str:
        return "\n".join(
            f"    {s}:\n      {a}: {{{s}: 0.5, {st[(i + 1) % n_states]}: 0.5}}\n"
            f"      {b}: {{{st[(i + 1) % n_states]}: 1}}"
            for i, s in enumerate(st)
        )

    init = ", ".join(f"{s}: {1 / n_states!r}" for s in xs)
    init_r = ", ".join(f"{s}: {1 / n_states!r}" for s in ys)
    return (f"name: ring\nhorizon: 3\nrho: 0.8\nblue:\n  states: [{', '.join(xs)}]\n"
            f"  actions: [u1, u2]\n  initial: {{{init}}}\n  kernel:\n{kernel(xs, 'u1', 'u2')}\n"
            f"red:\n  states: [{', '.join(ys)}]\n  actions: [v1, v2]\n  initial: {{{init_r}}}\n"
            f"  kernel:\n{kernel(ys, 'v1', 'v2')}\nreward: \"mu[x1] - nu[y1]\"\n")  # fmt: skip


@pytest.mark.parametrize("n_states", [12, 13])
def test_many_states_are_refused_quickly_with_the_estimate(tmp_path: Path, n_states: int) -> None:
    # Issue 20: 12 states and --n1 4 --n2 1 allocated 4 GiB (the count lattice 5^11) and died.
    path = tmp_path / "ring.yaml"
    path.write_text(_ring_game(n_states))
    game = load_game(path)
    start = time.perf_counter()
    with pytest.raises(ResourceError, match=r"count lattice \{0\.\.4\}\^\d+ has [\d,]+ points"):
        finite_value(game, 4, 1)
    assert time.perf_counter() - start < 1.0
    code, out, err = invoke("finite", path, "--n1", 4, "--n2", 1)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err + out
    assert "points" in err and "GiB" in err


def test_long_horizons_are_refused_by_the_work_estimate(tmp_path: Path) -> None:
    # Issue 20: a horizon of 1e5 with --n 2 was not refused: the work now counts every t.
    text = (GAMES / "example1.yaml").read_text().replace("horizon: 2", "horizon: 100000")
    path = tmp_path / "long.yaml"
    path.write_text(text)
    start = time.perf_counter()
    with pytest.raises(ResourceError, match="over 100,000 steps exceed the limit"):
        finite_value(load_game(path), 1, 1)
    assert time.perf_counter() - start < 1.0
    code, _, err = invoke("finite", path, "--n", 2)
    assert code == 2 and "operations over 100,000 steps" in err


def test_both_teams_with_one_state(tmp_path: Path) -> None:
    # Issue 20: `evaluate --n 2` failed with a ValueError in matmul (episode pairs coded over no
    # columns). Monte Carlo, exact mode and the finite value of a game without any state choice.
    text = (
        "name: one\nhorizon: 2\nrho: 0.5\nblue:\n  states: [x1]\n  actions: [u1, u2]\n"
        "  initial: {x1: 1}\n  kernel:\n    x1: {u1: {x1: 1}, u2: {x1: 1}}\nred:\n"
        "  states: [y1]\n  actions: [v1]\n  initial: {y1: 1}\n  kernel:\n    y1: {v1: {y1: 1}}\n"
        'reward:\n  default: "1"\n'
    )
    path = tmp_path / "one.yaml"
    path.write_text(text)
    game = load_game(path)
    for exact in (False, True):
        res = evaluate(game, None, 1, 1, "uniform", "uniform", episodes=10, exact=exact)
        assert res.mean == 3.0
    assert finite_value(game, 1, 1).value == 3.0
    out = tmp_path / "one.h5"
    assert invoke("solve", path, "-o", out, "-q")[0] == 0
    data = invoke_json("evaluate", out, "--n", 2)
    assert data["mean"] == 3.0 and data["lower_value"] == 3.0


# --------------------------------------------------------------------------- CLI
def test_finite_command_on_the_discounted_example() -> None:
    data = invoke_json("finite", GAMES / "example1_discounted.yaml", "--n", 20)
    assert data["horizon"] == "infinite" and data["discount"] == 0.9
    assert isinstance(data["iterations"], int) and data["iterations"] >= 1
    assert data["error_bound"] <= 1e-9  # type: ignore[operator]
    assert set(data["error_bounds"]) == set(KINDS)  # type: ignore[arg-type]
    assert data["pure_lower"] <= data["value"] + 1e-9 <= data["pure_upper"] + 2e-9  # type: ignore[operator]
    assert data["reachable"] == [data["states"]]
    code, out, err = invoke("finite", GAMES / "example1_discounted.yaml", "--n", 20)
    assert code == 0 and "infinite, gamma = 0.9" in out and "certified error bound" in out
    code, _, err = invoke("finite", GAMES / "example1_discounted.yaml", "--n", 20,
                          "--max-iterations", 2)  # fmt: skip
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "not converged within --max-iterations 2" in err and "raise --max-iterations" in err
    code, _, err = invoke("finite", GAMES / "example1_discounted.yaml", "--n", 20,
                          "--tolerance", 0)  # fmt: skip
    assert code == 2 and "--tolerance" in err
