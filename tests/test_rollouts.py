"""Finite-population rollouts: the paper's finite examples, Monte Carlo against exact mode,
seeding, strategies and policy files.

Games are built in Python here (the paper's two-node example and Numerical Example 2) so these
tests do not depend on the game-file layer; tests/test_evaluate_cli.py runs the same numbers
through `mftg evaluate` on solved results files.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from mftg_cli.coordinator.solution import Solution
from mftg_cli.errors import ResourceError, UserError
from mftg_cli.finite.rollouts import (
    BLOCK,
    evaluate,
    exact_cost,
    parse_distribution,
    simulate,
)
from mftg_cli.finite.strategies import (
    FixedStrategy,
    Strategy,
    load_policy_file,
    make_strategy,
    strategy_names,
)
from mftg_cli.finite.teamspace import split_population
from mftg_cli.game.compiled import CompiledGame, FloatArray, IntArray, Team
from tests.randgames import random_game

C = 1 / math.sqrt(2)


# --------------------------------------------------------------------------- games
def two_node_game() -> CompiledGame:
    """Paper, "Examples", two-node example: rho = 0.5, T = 1, r_t = mu(x2).

    Only f(.|x1, u2) is given in the paper; u1 stays and u2 at x2 moves back (as in the text:
    u1 "stay", u2 "move"); Red moves deterministically the same way.
    """
    rho = 0.5

    def blue_kernel(t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        F = np.zeros((mu.shape[0], 2, 2, 2))
        adv = rho * mu[:, 0] - (1 - rho) * nu[:, 0]
        F[:, 0, 0, 0] = 1.0
        F[:, 0, 1, 0] = 0.5 * (1 - adv)
        F[:, 0, 1, 1] = 0.5 * (1 + adv)
        F[:, 1, 0, 1] = 1.0
        F[:, 1, 1, 0] = 1.0
        return F

    def red_kernel(t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        G = np.zeros((mu.shape[0], 2, 2, 2))
        G[:, 0, 0, 0] = G[:, 0, 1, 1] = G[:, 1, 0, 1] = G[:, 1, 1, 0] = 1.0
        return G

    avail = np.ones((2, 2), dtype=bool)
    blue = Team("blue", ("x1", "x2"), ("u1", "u2"), avail, blue_kernel, np.array([1.0, 0.0]))
    red = Team("red", ("y1", "y2"), ("v1", "v2"), avail, red_kernel, np.array([0.5, 0.5]))
    return CompiledGame("two_node", 1, rho, blue, red, lambda t, mu, nu: mu[:, 1])


def example2_game() -> CompiledGame:
    """Paper, "Numerical Example 2": rho = 0.375, T = 2, r_2 = -nu(y1), mu0 = [1, 0],
    nu0 = [0.6, 0.4]. Blue: u1 stay, u2 switch (deterministic). Red frozen at t = 0 and at y1;
    at t = 1, v2 at y2 reaches y1 with probability leak(mu) = min(5 |mu - (c, 1-c)|^2, 1)."""

    def blue_kernel(t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        F = np.zeros((mu.shape[0], 2, 2, 2))
        F[:, 0, 0, 0] = F[:, 0, 1, 1] = F[:, 1, 0, 1] = F[:, 1, 1, 0] = 1.0
        return F

    def red_kernel(t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        G = np.zeros((mu.shape[0], 2, 2, 2))
        G[:, 0, :, 0] = 1.0
        G[:, 1, 0, 1] = 1.0
        leak = np.minimum(5 * ((mu[:, 0] - C) ** 2 + (mu[:, 1] - (1 - C)) ** 2), 1.0)
        leak = leak if t == 1 else np.zeros_like(leak)
        G[:, 1, 1, 0] = leak
        G[:, 1, 1, 1] = 1 - leak
        return G

    def reward(t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        return -nu[:, 0] if t == 2 else np.zeros(mu.shape[0])

    avail = np.ones((2, 2), dtype=bool)
    blue = Team("blue", ("x1", "x2"), ("u1", "u2"), avail, blue_kernel, np.array([1.0, 0.0]))
    red = Team("red", ("y1", "y2"), ("v1", "v2"), avail, red_kernel, np.array([0.6, 0.4]))
    return CompiledGame("example2", 2, 0.375, blue, red, reward)


def write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


EX2_BLUE = f"""\
0: {{x1: {{u1: {C!r}, u2: {1 - C!r}}}, x2: u1}}
1: {{x1: u1, x2: u1}}
"""
EX2_RED = """\
default: {y1: v1, y2: v2}
"""
#: Numerical Example 2, N1 = 3, Blue mixing u1 w.p. c = 1/sqrt2 at t = 0: k = #agents at x1 at
#: t = 1 is Binomial(3, c) and leak(k/3) = min(10 (k/3 - c)^2, 1). With c^2 = 1/2:
#:   k=3: c^3 * 10 (1-c)^2            = 7.5c - 5
#:   k=2: 3c^2(1-c) * 10 (2/3 - c)^2  = (435 - 615c)/18
#:   k<=1 (leak = 1): 3c(1-c)^2 + (1-c)^3 = c - 1/2
#: E[leak] = (56 - 77c)/3 = 0.51759 (paper: 0.518). Red's dominant reply moves every y2 agent
#: with probability leak, so J = -nu0(y1) - E[leak] nu0(y2) (linear, exact for any N2).
EX2_LEAK = (56 - 77 * C) / 3
EX2_J = -0.6 - EX2_LEAK * 0.4


# --------------------------------------------------------------------------- paper numbers
def test_two_node_example_exact(tmp_path: Path) -> None:
    """Paper, "Examples": both Blue agents use u2 at x1: J = 0.14*0 + 0.47*0.5 + 0.39*1 = 0.63
    (rounded); exactly 0.625^2 * 1 + 2*0.625*0.375 * 0.5 = 0.625."""
    g = two_node_game()
    pol = write(tmp_path, "u2.yaml", "x1: u2\nx2: u1\n")
    r = evaluate(g, None, 2, 2, f"policy:{pol}", "uniform", exact=True)
    assert r.exact and r.stderr == 0.0
    assert r.mean == pytest.approx(0.625, abs=1e-12)
    assert r.mu0.tolist() == [1.0, 0.0] and r.nu0.tolist() == [0.5, 0.5]
    mc = evaluate(g, None, 2, 2, f"policy:{pol}", "uniform", episodes=20_000, seed=1)
    assert abs(mc.mean - 0.625) < 4 * mc.stderr


def test_example2_finite_population_exact_and_mc(tmp_path: Path) -> None:
    """Paper, "Numerical Example 2", finite-population case with N1 = 3: 0.518 and
    J = -nu0(y1) - 0.518 nu0(y2)."""
    g = example2_game()
    b = f"policy:{write(tmp_path, 'b.yaml', EX2_BLUE)}"
    r_ = f"policy:{write(tmp_path, 'r.yaml', EX2_RED)}"
    n1, n2 = split_population(g.rho, 8)
    assert (n1, n2) == (3, 5)
    ex = evaluate(g, None, n1, n2, b, r_, exact=True)
    assert ex.nu0_counts.tolist() == [3, 2]
    assert ex.mean == pytest.approx(EX2_J, abs=1e-12)
    assert round(EX2_LEAK, 3) == 0.518
    assert abs(ex.mean - (-0.6 - 0.518 * 0.4)) < 5e-4  # the paper's three digits
    mc = evaluate(g, None, n1, n2, b, r_, episodes=40_000, seed=3)
    assert mc.ci95[0] - 1.5 * mc.stderr < EX2_J < mc.ci95[1] + 1.5 * mc.stderr  # 4 sigma
    # Red's other choice (stay) cannot do better for Red: the reply is dominant
    stay = f"policy:{write(tmp_path, 's.yaml', 'default: {y1: v1, y2: v1}')}"
    assert evaluate(g, None, n1, n2, b, stay, exact=True).mean == pytest.approx(-0.6)


class AllocationStrategy(Strategy):
    """Paper, Numerical Example 2: the non-identical deterministic Blue strategy (agents 1, 2
    use u1, agent 3 uses u2), played as a count allocation: k[x1] = (2, 1) at t = 0."""

    allocation = True
    name = "two-stay-one-moves"

    def batch(self, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        raise AssertionError("an allocation strategy is played by its counts")

    def allocate_batch(self, t: int, blue_counts: IntArray, red_counts: IntArray) -> IntArray:
        out = np.zeros((blue_counts.shape[0], 2, 2), dtype=np.int64)
        out[:, :, 0] = blue_counts  # everybody stays ...
        if t == 0:  # ... except one agent at x1 at t = 0
            out[:, 0] = [blue_counts[0, 0] - 1, 1]
        return out


def test_example2_non_identical_blue_allocation(tmp_path: Path) -> None:
    """Paper: mu^3_1 = [2/3, 1/3] surely, Red's transition probability 0.016 and
    J^{3*} = -nu0(y1) - 0.016 nu0(y2); here leak(2/3) = 10 (2/3 - c)^2 exactly."""
    g = example2_game()
    r_ = f"policy:{write(tmp_path, 'r.yaml', EX2_RED)}"
    leak = 10 * (2 / 3 - C) ** 2
    assert round(leak, 3) == 0.016
    ex = evaluate(g, None, 3, 5, AllocationStrategy(), r_, exact=True)
    assert ex.mean == pytest.approx(-0.6 - leak * 0.4, abs=1e-12)
    mc = evaluate(g, None, 3, 5, AllocationStrategy(), r_, episodes=20_000, seed=2)
    assert abs(mc.mean - ex.mean) < 4 * mc.stderr


# --------------------------------------------------------------------------- MC versus exact
class SmoothStrategy(Strategy):
    """A state-dependent strategy (policy varies with mu, nu and t): exercises the grouping of
    episodes by distinct count pairs."""

    def __init__(self, side: str, team: Team, seed: int) -> None:
        self.name, self.side = f"smooth{seed}", side
        rng = np.random.default_rng(seed)
        self.avail = team.available
        self.W = rng.normal(size=(4, team.n_states, team.n_actions))

    def batch(self, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        z = self.W[0] + 3 * mu[:, :1, None] * self.W[1] - 2 * nu[:, -1:, None] * self.W[2]
        z = z + t * self.W[3]
        w = np.where(self.avail, np.exp(z), 0.0)
        return w / w.sum(axis=-1, keepdims=True)


@pytest.mark.parametrize("seed", range(5))
def test_monte_carlo_agrees_with_exact_on_random_games(seed: int) -> None:
    """Tolerance: |MC - exact| < 4 standard errors (fixed seeds, so deterministic)."""
    g = random_game(seed, nx=2 + seed % 2, ny=2, horizon=2 + seed % 2, restrict_actions=True)
    rng = np.random.default_rng(100 + seed)
    n1, n2 = int(rng.integers(1, 5)), int(rng.integers(1, 5))
    blue: Strategy = SmoothStrategy("blue", g.blue, seed)
    red: Strategy = make_strategy("uniform", "red", g, None)
    if seed % 2:
        blue, red = make_strategy("uniform", "blue", g, None), SmoothStrategy("red", g.red, seed)
    mu0 = rng.dirichlet(np.ones(g.blue.n_states))
    ex = evaluate(g, None, n1, n2, blue, red, exact=True, mu0=mu0)
    mc = evaluate(g, None, n1, n2, blue, red, episodes=20_000, seed=seed, mu0=mu0)
    assert mc.mu0_counts.tolist() == ex.mu0_counts.tolist()
    assert abs(mc.mean - ex.mean) < 4 * mc.stderr, (mc.mean, ex.mean, mc.stderr)


def test_exact_mode_matches_brute_force_over_agents() -> None:
    """Exact mode against an obvious recursion over individual agents' states (N1 = N2 = 2)."""
    g = random_game(9, horizon=2)
    blue = SmoothStrategy("blue", g.blue, 1)
    red = SmoothStrategy("red", g.red, 2)
    ex = evaluate(g, None, 2, 2, blue, red, exact=True, mu0=np.array([0.5, 0.5]))

    def value(t: int, xs: tuple[int, ...], ys: tuple[int, ...]) -> float:
        mu = np.bincount(xs, minlength=2)[None] / 2.0
        nu = np.bincount(ys, minlength=2)[None] / 2.0
        r = float(g.reward(t, mu, nu)[0])
        if t == g.horizon:
            return r
        qb = np.einsum("sa,saz->sz", blue.batch(t, mu, nu)[0], g.blue_kernel(t, mu, nu)[0])
        qr = np.einsum("sa,saz->sz", red.batch(t, mu, nu)[0], g.red_kernel(t, mu, nu)[0])
        tot = 0.0
        for a in range(2):
            for b in range(2):
                for c in range(2):
                    for d in range(2):
                        p = qb[xs[0], a] * qb[xs[1], b] * qr[ys[0], c] * qr[ys[1], d]
                        tot += p * value(t + 1, (a, b), (c, d))
        return r + tot

    init_red = tuple(int(v) for v in np.repeat(np.arange(2), ex.nu0_counts))
    assert ex.mean == pytest.approx(value(0, (0, 1), init_red), abs=1e-12)


# --------------------------------------------------------------------------- seeding
def test_same_seed_same_numbers_and_blocks() -> None:
    g = random_game(4, horizon=3)
    blue = SmoothStrategy("blue", g.blue, 0)
    e = BLOCK + 123  # two blocks, the second partial
    a = evaluate(g, None, 50, 70, blue, "uniform", seed=5, episodes=e)
    b = evaluate(g, None, 50, 70, SmoothStrategy("blue", g.blue, 0), "uniform", seed=5, episodes=e)
    c = evaluate(g, None, 50, 70, blue, "uniform", seed=6, episodes=e)
    assert (a.mean, a.stderr) == (b.mean, b.stderr)
    assert a.mean != c.mean


def test_more_episodes_extend_the_complete_blocks() -> None:
    g = random_game(6, horizon=2)
    blue, red = SmoothStrategy("blue", g.blue, 3), SmoothStrategy("red", g.red, 4)
    k0, l0 = np.array([3, 4]), np.array([5, 1])
    short = simulate(g, blue, red, k0, l0, BLOCK, seed=9)
    long = simulate(g, blue, red, k0, l0, 2 * BLOCK + 10, seed=9)
    np.testing.assert_array_equal(short, long[:BLOCK])


def test_cost_independent_of_population_size() -> None:
    """10^6 agents per team cost about as much as 10 (one multinomial per state and step)."""
    import time

    g = random_game(2, horizon=3)
    blue = make_strategy("uniform", "blue", g, None)
    times = []
    for n in (10, 10**6):
        t0 = time.perf_counter()
        evaluate(g, None, n, n, blue, "uniform", episodes=20_000)
        times.append(time.perf_counter() - t0)
    assert times[1] < 5 * times[0] + 0.5


# --------------------------------------------------------------------------- coordinator
class FakeSolver:
    """Stands in for solver.one_step: policies depend smoothly on (mu, nu); counts calls."""

    def __init__(self, game: CompiledGame) -> None:
        self.game = game
        self.calls: list[tuple[int, str]] = []

    def __call__(
        self, game: CompiledGame, sol: Solution, t: int, mu: FloatArray, nu: FloatArray, kind: str
    ) -> SimpleNamespace:
        self.calls.append((t, kind))
        s = 0.2 if kind == "lower" else 0.8
        blue = np.array([[s * mu[0], 1 - s * mu[0]], [0.5, 0.5]])
        red = np.array([[1 - s * nu[1], s * nu[1]], [0.3, 0.7]])
        value = float(game.reward(t, mu[None], nu[None])[0]) + (0.1 if kind == "upper" else 0.0)
        return SimpleNamespace(
            value=value, blue_local=blue, red_local=red, blue_target=None, red_target=None
        )


def _dummy_solution() -> Solution:
    z = np.zeros((1, 1, 1))
    return Solution("", 1, 1, np.ones((1, 2)), np.ones((1, 2)), z, z, {})


def test_coordinator_strategies_use_one_step_and_cache() -> None:
    g = random_game(5, horizon=2)
    fake = FakeSolver(g)
    sol = _dummy_solution()
    mu0 = np.array([0.25, 0.75])
    r = evaluate(g, sol, 4, 4, "maxmin", "response", episodes=3000, mu0=mu0, step_fn=fake)
    # maxmin and response share one_step(kind="lower"): one call per distinct (t, counts pair)
    assert {k for _, k in fake.calls} == {"lower", "upper"}  # upper only for upper_value at t=0
    assert fake.calls.count((0, "upper")) == 1
    assert len(fake.calls) == r.one_step_calls <= 1 + 1 + 5 * 5  # t=0 lower+upper, t=1 pairs
    assert r.lower_value is not None
    assert r.lower_value == pytest.approx(float(g.reward(0, mu0[None], r.nu0[None])[0]))
    assert r.upper_value == pytest.approx(r.lower_value + 0.1)
    assert r.gap == pytest.approx(r.mean - r.lower_value)
    # the same run done exactly with explicit strategies agrees within 4 sigma
    ex = evaluate(g, sol, 4, 4, "maxmin", "response", exact=True, mu0=mu0, step_fn=fake)
    assert abs(ex.mean - r.mean) < 4 * r.stderr
    # reply/minmax read the upper step's locals
    up = evaluate(g, sol, 4, 4, "reply", "minmax", exact=True, mu0=mu0, step_fn=FakeSolver(g))
    assert up.mean != ex.mean


def test_coordinator_strategy_needs_a_solution() -> None:
    g = random_game(1)
    with pytest.raises(UserError, match="--blue maxmin: needs a solved game"):
        make_strategy("maxmin", "blue", g, None)


def test_strategy_registry_and_errors() -> None:
    g = random_game(1)
    assert "maxmin" in strategy_names("blue") and "minmax" not in strategy_names("blue")
    assert "policy:FILE" in strategy_names("red") and "response" in strategy_names("red")
    with pytest.raises(UserError, match=r"--red: unknown strategy 'maxmin'"):
        make_strategy("maxmin", "red", g, None)
    with pytest.raises(UserError, match="--blue: unknown strategy 'best'"):
        make_strategy("best", "blue", g, None)
    with pytest.raises(UserError, match="needs an argument"):
        make_strategy("policy", "blue", g, None)
    with pytest.raises(UserError, match="takes no argument"):
        make_strategy("uniform:x", "blue", g, None)
    u = make_strategy("uniform", "blue", g, None)
    assert isinstance(u, FixedStrategy)
    np.testing.assert_allclose(u(0, np.array([1.0, 0.0]), np.array([0.5, 0.5])), 0.5)


# --------------------------------------------------------------------------- policy files
def test_policy_file_formats(tmp_path: Path) -> None:
    team = two_node_game().blue
    stationary = load_policy_file(
        write(tmp_path, "a.yaml", "x1: {u1: 0.3, u2: 0.7}\nx2: u2\n"), team, 3
    )
    assert stationary.shape == (3, 2, 2)
    np.testing.assert_allclose(stationary[2], [[0.3, 0.7], [0.0, 1.0]])
    per_t = load_policy_file(
        write(tmp_path, "b.yaml", "0: {x1: u1, x2: u1}\ndefault: {x1: u2, x2: {u1: 1}}\n"),
        team,
        3,
    )
    np.testing.assert_allclose(per_t[0], [[1, 0], [1, 0]])
    np.testing.assert_allclose(per_t[1], [[0, 1], [1, 0]])
    np.testing.assert_allclose(per_t[2], per_t[1])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("x1: u1\nx3: u1\n", "p.yaml: x3: not a blue state (states: x1, x2)"),
        ("x1: u1\n", "p.yaml: x2: missing"),
        ("x1: u1\nx2: {u1: 0.5, u2: 0.4}\n", "p.yaml: x2: probabilities sum to 0.9, not 1"),
        ("x1: {u3: 1}\nx2: u1\n", "p.yaml: x1.u3: not a blue action"),
        ("x1: u1\nx2: {u1: -1, u2: 2}\n", "p.yaml: x2.u1: probability must be a number >= 0"),
        ("x1: {u1: abc}\nx2: u1\n", "p.yaml: x1.u1: probability must be a number >= 0"),
        ("x1: u2\nx2: u1\n", "p.yaml: x1.u2: action not available in x1 (available: u1)"),
        ("0: {x1: u1, x2: u1}\n", "p.yaml: no local policy for t = 1"),
        ("0: {x1: u1, x2: u1}\n1: {x1: u1, x2: u1}\n5: {}\n", "p.yaml: 5: time step out of range"),
        ("0: {x1: u1, x2: u1}\nx1: u1\n", "p.yaml: 0: mixes time steps and states"),
        ("x1: [u1\n", "p.yaml:2:"),
        ("- 1\n", "p.yaml: expected a map"),
    ],
)
def test_policy_file_errors(tmp_path: Path, text: str, message: str) -> None:
    avail = np.array([[True, False], [True, True]])
    team = Team("blue", ("x1", "x2"), ("u1", "u2"), avail, lambda t, m, n: np.zeros(1))
    with pytest.raises(UserError) as e:
        load_policy_file(write(tmp_path, "p.yaml", text), team, 2)
    assert any(message in line for line in e.value.problems), e.value.problems
    assert all("\n" not in line for line in e.value.problems)


def test_missing_policy_file(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="cannot read policy file"):
        load_policy_file(tmp_path / "nope.yaml", two_node_game().blue, 1)


# --------------------------------------------------------------------------- inputs
def test_split_population() -> None:
    assert split_population(0.375, 8) == (3, 5)
    assert split_population(0.5, 3) == (2, 1)  # halves round up
    assert split_population(0.6, 10_000) == (6000, 4000)
    with pytest.raises(UserError, match="--n 1: gives N1=1, N2=0"):
        split_population(0.5, 1)
    with pytest.raises(UserError, match="--n: must be a positive"):
        split_population(0.5, 0)


def test_parse_distribution() -> None:
    team = two_node_game().red
    np.testing.assert_allclose(parse_distribution("y1=0.25, y2=0.75", team, "--nu0"), [0.25, 0.75])
    np.testing.assert_allclose(parse_distribution("y2=1", team, "--nu0"), [0.0, 1.0])
    for bad, msg in [
        ("y3=1", "'y3' is not a red state"),
        ("y1=0.5", "sum to 0.5, not 1"),
        ("y1", "expected STATE=P"),
        ("y1=a,y2=1", "is not a number"),
        ("y1=-1,y2=2", "must be a number >= 0"),
        ("y1=1,y1=0", "given twice"),
        ("", "expected STATE=P"),
    ]:
        with pytest.raises(UserError, match=msg):
            parse_distribution(bad, team, "--nu0")


def test_initial_counts_from_options_and_rounding() -> None:
    g = two_node_game()
    r = evaluate(g, None, 3, 3, "uniform", "uniform", exact=True, mu0={"x1": 0.5, "x2": 0.5})
    assert r.mu0_counts.tolist() == [2, 1]  # tie: the first-listed state gets the extra agent
    assert r.nu0_counts.tolist() == [2, 1]
    np.testing.assert_allclose(r.mu0, [2 / 3, 1 / 3])


def test_exact_refuses_large_state_spaces() -> None:
    g = random_game(0, nx=3, ny=3)
    states, _ = exact_cost(g, 30, 30)
    assert states == math.comb(32, 2) ** 2
    with pytest.raises(ResourceError, match=r"--exact: N1=30, N2=30 give 246,016 joint count"):
        evaluate(g, None, 30, 30, "uniform", "uniform", exact=True)
    evaluate(g, None, 3, 3, "uniform", "uniform", exact=True, max_states=100)
    with pytest.raises(ResourceError, match="above --max-states 99"):
        evaluate(g, None, 3, 3, "uniform", "uniform", exact=True, max_states=99)


def test_distinct_pairs_coding_and_fallback() -> None:
    """The integer coding of count pairs and the np.unique(axis=0) fallback group alike."""
    from mftg_cli.finite.rollouts import _distinct_pairs

    rng = np.random.default_rng(0)
    for n1, n2, nx in ((5, 7, 3), (10**7, 10**7, 6)):  # the second overflows the coding
        K = rng.multinomial(n1, np.ones(nx) / nx, size=300)
        K[::3] = K[0]
        L = rng.multinomial(n2, [0.5, 0.5], size=300)
        L[::3] = L[0]
        uniq, inv = _distinct_pairs(K, L)
        np.testing.assert_array_equal(uniq[inv], np.concatenate([K, L], axis=1))
        assert len({tuple(r) for r in uniq}) == uniq.shape[0]
