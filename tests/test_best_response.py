"""The exact finite-population best response (``mftg_cli.finite.best_response``).

Reference numbers: the paper, "Numerical Example 2", finite-population case; a slow obvious
re-implementation (every agent's next state enumerated) on random small games; and a brute-force
enumeration of all deterministic non-identical Red team policies for two Red agents.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import pytest

from mftg_cli.errors import ResourceError, UserError
from mftg_cli.finite.best_response import (
    BestResponseStrategy,
    best_response,
    estimate_size,
)
from mftg_cli.finite.strategies import FixedStrategy, make_strategy
from mftg_cli.game.compiled import CompiledGame, Team
from tests.randgames import random_game

S2 = 1.0 / math.sqrt(2.0)


# --------------------------------------------------------------------------- games
def example2() -> CompiledGame:
    """Numerical Example 2 of the paper (T = 2, rho = 0.375, mu0 = [1, 0], nu0 = [0.6, 0.4])."""

    def blue_kernel(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        F = np.zeros((mu.shape[0], 2, 2, 2))
        F[:, 0, 0, 0] = F[:, 0, 1, 1] = F[:, 1, 0, 1] = F[:, 1, 1, 0] = 1.0  # u1 stay, u2 move
        return F

    def red_kernel(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        G = np.zeros((mu.shape[0], 2, 2, 2))
        G[:, 0, :, 0] = G[:, 1, :, 1] = 1.0  # frozen ...
        if t == 1:  # ... except y2 under v2 at t = 1
            p = np.minimum(5 * ((mu[:, 0] - S2) ** 2 + (mu[:, 1] - (1 - S2)) ** 2), 1.0)
            G[:, 1, 1, 0], G[:, 1, 1, 1] = p, 1 - p
        return G

    def reward(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        return -nu[:, 0] if t == 2 else np.zeros(mu.shape[0])

    avail = np.ones((2, 2), dtype=bool)
    blue = Team("blue", ("x1", "x2"), ("u1", "u2"), avail, blue_kernel, np.array([1.0, 0.0]))
    red = Team("red", ("y1", "y2"), ("v1", "v2"), avail, red_kernel, np.array([0.6, 0.4]))
    return CompiledGame("example2", 2, 0.375, blue, red, reward)


def paper_blue(T: int = 2) -> FixedStrategy:
    """The paper's identical Blue policy from mu0 = [1, 0]: stay with probability 1/sqrt(2)."""
    pol = np.zeros((T, 2, 2))
    pol[:, :, 0] = 1.0
    pol[0, 0] = [S2, 1 - S2]
    return FixedStrategy("paper", "blue", pol)


def move_prob(m1: float) -> float:
    """Example 2: probability that a Red agent at y2 playing v2 at t=1 reaches y1."""
    return min(5 * ((m1 - S2) ** 2 + ((1 - m1) - (1 - S2)) ** 2), 1.0)


# --------------------------------------------------------------------------- slow reference
def slow_best_response(
    game: CompiledGame,
    deployed: Callable[[int, np.ndarray, np.ndarray], np.ndarray],
    side: str,
    n1: int,
    n2: int,
    blue0: tuple[int, ...],
    red0: tuple[int, ...],
) -> float:
    """The DP over count vectors written the obvious way: every allocation is listed and every
    agent's next state enumerated (``S^(N1+N2)`` outcomes per allocation)."""
    own, opp = (game.blue, game.red) if side == "blue" else (game.red, game.blue)
    memo: dict[tuple[int, tuple[int, ...], tuple[int, ...]], float] = {}

    def value(t: int, b: tuple[int, ...], r: tuple[int, ...]) -> float:
        key = (t, b, r)
        if key in memo:
            return memo[key]
        mu, nu = np.array(b, float)[None] / n1, np.array(r, float)[None] / n2
        rew = float(game.reward(t, mu, nu)[0])
        if t == game.horizon:
            memo[key] = rew
            return rew
        own_c, opp_c = (b, r) if side == "blue" else (r, b)
        K_own = game.kernel(own, t, mu, nu)[0]
        K_opp = game.kernel(opp, t, mu, nu)[0]
        q = np.einsum("sa,saz->sz", deployed(t, mu[0], nu[0]), K_opp)
        opp_rows = [q[s] for s in range(opp.n_states) for _ in range(opp_c[s])]
        per_state = []
        for s in range(own.n_states):
            acts = np.flatnonzero(own.available[s])
            per_state.append(
                [
                    c
                    for c in itertools.product(range(own_c[s] + 1), repeat=len(acts))
                    if sum(c) == own_c[s]
                ]
            )
        best: float | None = None
        for choice in itertools.product(*per_state):
            rows = list(opp_rows)
            for s, c in enumerate(choice):
                acts = np.flatnonzero(own.available[s])
                for a, k in zip(acts, c, strict=True):
                    rows += [K_own[s, a]] * k
            n_opp = sum(opp_c)
            e = 0.0
            for nxt in itertools.product(*[range(len(row)) for row in rows]):
                p = float(np.prod([rows[i][z] for i, z in enumerate(nxt)]))
                if p == 0.0:
                    continue
                oc = tuple(int(np.sum(np.array(nxt[:n_opp]) == z)) for z in range(opp.n_states))
                wc = tuple(int(np.sum(np.array(nxt[n_opp:]) == z)) for z in range(own.n_states))
                nb, nr = (wc, oc) if side == "blue" else (oc, wc)
                e += p * value(t + 1, nb, nr)
            if best is None or (e > best if side == "blue" else e < best):
                best = e
        assert best is not None
        memo[key] = rew + best
        return memo[key]

    return value(0, tuple(blue0), tuple(red0))


# --------------------------------------------------------------------------- paper, Example 2
def test_example2_three_blue_agents_paper_value() -> None:
    # Paper, Numerical Example 2, finite-population case: three Blue agents at x1 each stay with
    # probability p = 1/sqrt(2), so M = #stay ~ Binomial(3, p) and a Red agent at y2 playing v2
    # moves to y1 with probability g(M/3) = min(10 (M/3 - p)^2, 1):
    #   P(M=3) = p^3,      g = 10 (1 - p)^2 = 0.857864
    #   P(M=2) = 3p^2(1-p), g = 10 (2/3 - p)^2 = 0.016352
    #   P(M<=1) = 1 - p^3 - 3p^2(1-p), g = 1
    # E g = 0.517593 ("0.518"), and the value is -nu0(y1) - E g * nu0(y2) = -0.6 - 0.4 * 0.517593.
    p = S2
    eg = p**3 * 10 * (1 - p) ** 2 + 3 * p**2 * (1 - p) * 10 * (2 / 3 - p) ** 2
    eg += 1 - p**3 - 3 * p**2 * (1 - p)
    assert round(eg, 3) == 0.518
    game = example2()
    res = best_response(game, paper_blue(), "red", 3, 5)  # N = 8: N1 = 3, N2 = 5 (3 at y1)
    assert res.red0.tolist() == [3, 2]
    assert res.value == pytest.approx(-0.6 - 0.4 * eg, abs=1e-12)
    assert round(res.value, 3) == round(-0.6 - 0.4 * 0.518, 3)


def test_example2_best_response_is_the_dominant_red_policy() -> None:
    # Paper: all Red agents at y2 play v2 at t=1, whatever the Blue distribution.
    game = example2()
    for n1, n2 in [(3, 5), (9, 15), (24, 40)]:
        res = best_response(game, paper_blue(), "red", n1, n2)
        red1 = res.red0  # Red is frozen at t=0
        for m in range(n1 + 1):
            a = res.allocation(1, np.array([m, n1 - m]), red1)
            assert a is not None
            assert a[1].tolist() == [0, int(red1[1])]


def test_example2_blue_best_response_is_deterministic_split() -> None:
    # Paper: against Red's dominant policy the best Blue team sends 2 of 3 agents to stay, one
    # to move, so mu_1 = [2/3, 1/3] and the move probability is 10 (2/3 - 1/sqrt 2)^2 = 0.016.
    game = example2()
    red = np.zeros((2, 2, 2))
    red[:, :, 1] = 1.0  # v2 everywhere (only y2 at t=1 matters)
    res = best_response(game, FixedStrategy("dominant", "red", red), "blue", 3, 5)
    assert res.allocation(0, np.array([3, 0]), res.red0).tolist() == [[2, 1], [0, 0]]
    assert res.value == pytest.approx(-0.6 - 0.4 * move_prob(2 / 3), abs=1e-12)
    assert round(move_prob(2 / 3), 3) == 0.016


@pytest.mark.slow
def test_example2_gap_rate() -> None:
    # Gap of the paper's identical Blue policy against the best response, relative to the
    # coordinator value -nu0(y1) = -0.6, for N = 8 .. 800 (N1 = 3 .. 300): it decays like 1/N1
    # (variance of a binomial), so the fitted log-log slope is at most -0.5.
    game = example2()
    ns = [8, 16, 40, 80, 160, 400, 800]
    gaps, mins = [], []
    for n in ns:
        n1 = round(0.375 * n)
        res = best_response(game, paper_blue(), "red", n1, n - n1)
        gaps.append(-0.6 - res.value)
        mins.append(min(n1, n - n1))
    slope = np.polyfit(np.log(mins), np.log(gaps), 1)[0]
    assert slope <= -0.5


# --------------------------------------------------------------------------- references
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("side", ["red", "blue"])
def test_matches_slow_reference_on_random_games(seed: int, side: str) -> None:
    nx = 3 if seed % 3 == 2 else 2
    game = random_game(seed, nx=nx, ny=2, nv=3 if seed % 2 else 2, restrict_actions=seed >= 3)
    rng = np.random.default_rng(100 + seed)
    other = game.red if side == "blue" else game.blue
    pol = rng.random((game.horizon, other.n_states, other.n_actions)) * other.available
    pol /= pol.sum(axis=-1, keepdims=True)
    deployed = FixedStrategy("fixed", "red" if side == "blue" else "blue", pol)
    n1, n2 = (2, 2) if nx == 3 else (2, 3)
    b0 = (1, 1, 0)[:nx] if nx == 3 else (2, 0)
    r0 = (1, 2) if n2 == 3 else (1, 1)
    fast = best_response(game, deployed, side, n1, n2, np.array(b0), np.array(r0))
    slow = slow_best_response(game, deployed, side, n1, n2, b0, r0)
    assert fast.value == pytest.approx(slow, abs=1e-10)


@pytest.mark.parametrize(("nx", "ny", "nv"), [(1, 2, 2), (2, 1, 3), (2, 2, 1)])
@pytest.mark.parametrize("side", ["red", "blue"])
def test_single_state_or_action_teams(nx: int, ny: int, nv: int, side: str) -> None:
    game = random_game(3, nx=nx, ny=ny, nv=nv)
    other = game.red if side == "blue" else game.blue
    pol = np.full((game.horizon, other.n_states, other.n_actions), 1.0 / other.n_actions)
    deployed = FixedStrategy("uniform", "red" if side == "blue" else "blue", pol)
    b0 = (2,) + (0,) * (nx - 1)
    r0 = (2, 1) if ny == 2 else (3,)
    fast = best_response(game, deployed, side, 2, 3, np.array(b0), np.array(r0))
    slow = slow_best_response(game, deployed, side, 2, 3, b0, r0)
    assert fast.value == pytest.approx(slow, abs=1e-10)


def test_merged_actions_do_not_change_the_value() -> None:
    # Duplicating Red's first action (same kernel row) must give the same best-response value.
    base = random_game(7, ny=2, nv=2)
    red = base.red

    def kernel(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        G = red.kernel(t, mu, nu)
        return np.concatenate([G, G[:, :, :1]], axis=2)

    red3 = Team(
        "red", red.states, (*red.actions, "dup"), np.ones((2, 3), bool), kernel, red.initial
    )
    game3 = CompiledGame("dup", base.horizon, base.rho, base.blue, red3, base.reward_fn)
    blue = FixedStrategy("u", "blue", np.full((base.horizon, 2, 2), 0.5))
    a = best_response(base, blue, "red", 4, 5, np.array([2, 2]), np.array([3, 2]))
    b = best_response(game3, blue, "red", 4, 5, np.array([2, 2]), np.array([3, 2]))
    assert a.value == pytest.approx(b.value, abs=1e-12)


def test_brute_force_non_identical_red_teams_never_beat_it() -> None:
    # Two Red agents, one Blue agent, T = 2, a random coupled game. A deterministic non-identical
    # Red team policy gives each agent j an action at t=0 (the start is fixed) and at t=1 an action
    # per joint state (x, y_1, y_2) (with two agents this is the same information as (own state,
    # count pair)): 2 * 2 * 2^8 * 2^8 policies, all evaluated exactly.
    game = random_game(11, nx=2, nu_=2, ny=2, nv=2, horizon=2)
    blue = FixedStrategy(
        "b", "blue", np.array([[[0.3, 0.7], [0.6, 0.4]], [[0.5, 0.5], [0.2, 0.8]]])
    )
    x0, y0 = 0, (0, 1)
    n1, n2 = 1, 2

    def pair(x: int, ys: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        mu = np.eye(2)[x][None]
        nu = (np.eye(2)[ys[0]] + np.eye(2)[ys[1]])[None] / 2
        return mu, nu

    def step(t: int, x: int, ys: tuple[int, int], acts: tuple[int, int]) -> dict:
        """Law of the next labeled joint state."""
        mu, nu = pair(x, ys)
        F, G = game.blue_kernel(t, mu, nu)[0], game.red_kernel(t, mu, nu)[0]
        qx = blue(t, mu[0], nu[0])[x] @ F[x]
        out: dict = {}
        for x2, y1, y2 in itertools.product(range(2), repeat=3):
            p = qx[x2] * G[ys[0], acts[0], y1] * G[ys[1], acts[1], y2]
            out[(x2, (y1, y2))] = out.get((x2, (y1, y2)), 0.0) + p
        return out

    def terminal(x: int, ys: tuple[int, int]) -> float:
        return float(game.reward(2, *pair(x, ys))[0])

    states1 = [(x, (y1, y2)) for x, y1, y2 in itertools.product(range(2), repeat=3)]
    # e1[i, a1, a2]: reward at t=1 plus expected terminal reward from joint state i under (a1, a2)
    e1 = np.zeros((8, 2, 2))
    for i, (x, ys) in enumerate(states1):
        for a1, a2 in itertools.product(range(2), repeat=2):
            e1[i, a1, a2] = float(game.reward(1, *pair(x, ys))[0]) + sum(
                p * terminal(*s) for s, p in step(1, x, ys, (a1, a2)).items()
            )
    tables = np.array(list(itertools.product(range(2), repeat=8)))  # (256, 8): action per state
    r0 = float(game.reward(0, *pair(x0, y0))[0])
    brute = np.inf
    for a1, a2 in itertools.product(range(2), repeat=2):
        law = step(0, x0, y0, (a1, a2))
        p1 = np.array([law[s] for s in states1])  # (8,)
        # value[f1, f2] = sum_i p1[i] e1[i, f1[i], f2[i]]
        v = np.einsum("i,fgi->fg", p1, e1[np.arange(8), tables[:, None, :], tables[None, :, :]])
        brute = min(brute, r0 + float(v.min()))
    res = best_response(game, blue, "red", n1, n2, np.array([1, 0]), np.array([1, 1]))
    assert res.value <= brute + 1e-12
    # labeled agents can realize every count allocation, so the two optima coincide
    assert res.value == pytest.approx(brute, abs=1e-10)


def test_best_response_beats_every_fixed_identical_red_policy() -> None:
    game = random_game(3, horizon=2)
    blue = FixedStrategy("b", "blue", np.full((2, 2, 2), 0.5))
    br = best_response(game, blue, "red", 2, 3, np.array([1, 1]), np.array([2, 1]))
    rng = np.random.default_rng(0)
    for _ in range(5):
        pol = rng.dirichlet(np.ones(2), size=(2, 2))
        red = FixedStrategy("r", "red", pol)
        fixed = slow_identical_value(game, blue, red, 2, 3, (1, 1), (2, 1))
        assert br.value <= fixed + 1e-9


def slow_identical_value(
    game: CompiledGame,
    blue: FixedStrategy,
    red: FixedStrategy,
    n1: int,
    n2: int,
    blue0: tuple[int, ...],
    red0: tuple[int, ...],
) -> float:
    """Exact value of two identical strategies by enumerating every agent's next state."""

    def value(t: int, b: tuple[int, ...], r: tuple[int, ...]) -> float:
        mu, nu = np.array(b, float)[None] / n1, np.array(r, float)[None] / n2
        rew = float(game.reward(t, mu, nu)[0])
        if t == game.horizon:
            return rew
        qb = np.einsum("sa,saz->sz", blue(t, mu[0], nu[0]), game.blue_kernel(t, mu, nu)[0])
        qr = np.einsum("sa,saz->sz", red(t, mu[0], nu[0]), game.red_kernel(t, mu, nu)[0])
        rows = [qb[s] for s in range(len(b)) for _ in range(b[s])]
        rows += [qr[s] for s in range(len(r)) for _ in range(r[s])]
        e = 0.0
        for nxt in itertools.product(*[range(len(row)) for row in rows]):
            p = float(np.prod([rows[i][z] for i, z in enumerate(nxt)]))
            nb = tuple(int(np.sum(np.array(nxt[:n1]) == z)) for z in range(len(b)))
            nr = tuple(int(np.sum(np.array(nxt[n1:]) == z)) for z in range(len(r)))
            e += p * value(t + 1, nb, nr)
        return rew + e

    return value(0, tuple(blue0), tuple(red0))


# --------------------------------------------------------------------------- sizes, limits
def test_estimate_size_example1_n40() -> None:
    game = random_game(0)  # 2 states and 2 actions per team, like Example 1
    est = estimate_size(game, "red", 24, 16)
    assert est.own_states == 17 and est.opp_states == 25 and est.joint_states == 425
    assert est.allocations == math.comb(16 + 3, 3)  # 969
    assert est.max_allocations == 81  # 8 agents per state, 9 splits each


def test_limits_raise_resource_error() -> None:
    game = example2()
    # Example 2: Red is frozen at t=0, so only 31 joint states are reachable at t=1
    assert best_response(game, paper_blue(), "red", 30, 50, max_states=31).reachable[:2] == [1, 31]
    with pytest.raises(ResourceError, match="reachable at t=1"):
        best_response(game, paper_blue(), "red", 30, 50, max_states=30)
    with pytest.raises(ResourceError, match="operations"):
        best_response(game, paper_blue(), "blue", 30, 50, max_work=10.0)
    with pytest.raises(UserError):
        best_response(game, paper_blue(), "red", 0, 5)


# --------------------------------------------------------------------------- as a strategy
def test_registered_as_strategy() -> None:
    game = example2()
    blue = paper_blue()
    strat = make_strategy("best-response", "red", game, None, n1=3, n2=5, opponent=blue)
    assert isinstance(strat, BestResponseStrategy)
    alloc = strat.allocate(0, np.array([3, 0]), np.array([3, 2]))
    assert alloc.sum() == 5
    alloc1 = strat.allocate(1, np.array([2, 1]), np.array([3, 2]))
    assert alloc1[1].tolist() == [0, 2]
    pol = strat(1, np.array([2 / 3, 1 / 3]), np.array([0.6, 0.4]))
    assert pol[1].tolist() == [0.0, 1.0]
    # a state the first DP did not reach triggers a new DP from there
    alloc2 = strat.allocate(1, np.array([2, 1]), np.array([1, 4]))
    assert alloc2[1].tolist() == [0, 4]
    with pytest.raises(UserError, match="other team"):
        make_strategy("best-response", "red", game, None, n1=3, n2=5)
