"""The finite game's own value (``mftg_cli.finite.value``, ``mftg finite``, ``gap --reference``).

References: the paper's Numerical Example 2 (finite case, N1 = 3: the value -nu0(y1) -
0.016 nu0(y2)); a game without a pure saddle whose three values are derived by hand (matching
pennies); a brute force over every deterministic non-identical Blue team strategy of labeled
agents (N1, N2 <= 2) on random two-state games; an independent LP formulation on the same stage
matrices; exact multinomial laws from ``finite.counts``; and the exact best responses.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

from mftg_cli.coordinator.simplex import grid_counts
from mftg_cli.coordinator.solver import solve
from mftg_cli.errors import ResourceError
from mftg_cli.finite.best_response import _lattice, _merge_actions
from mftg_cli.finite.counts import allocation_pmf
from mftg_cli.finite.gap import gap_study
from mftg_cli.finite.value import (
    KINDS,
    allocation_laws,
    coordinator_worst,
    finite_value,
    matrix_game,
    stage_game,
)
from mftg_cli.game.compile import compile_game, load_game
from mftg_cli.game.compiled import CompiledGame
from mftg_cli.runtime.results_file import write_solution
from tests.conftest import invoke, invoke_json
from tests.randgames import random_game

GAMES = Path(__file__).resolve().parent.parent / "games"
C = 1.0 / math.sqrt(2.0)


def leak(mu: tuple[float, float]) -> float:
    """Example 2's t = 1 leak of Red's y2 agents under v2 (games/example2.yaml)."""
    return min(5 * ((mu[0] - C) ** 2 + (mu[1] - (1 - C)) ** 2), 1.0)


# Blue and Red each stay or switch between two states; Blue is paid 1 when they end apart:
# matching pennies. Red replying to a known Blue choice matches it (pure_lower 0), Blue replying
# to a known Red choice avoids it (pure_upper 1), and the mixed value is 1/2 with both teams
# choosing stay or switch with probability 1/2.
APART = """\
name: apart
horizon: 1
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
reward:
  default: 0
  1: "mu[x1]*nu[y2] + mu[x2]*nu[y1]"
"""


def rough_game(seed: int, horizon: int = 2) -> CompiledGame:
    """A random game whose stage games often lack a pure saddle: ``tests.randgames``' kernels
    sharpened (entries to the 4th power, renormalized: nearly deterministic moves, so allocations
    matter) and a non-bilinear reward ``sum_k W_k cos(f_k . (mu, nu) + phase_k)``."""
    g = random_game(seed, horizon=horizon)
    rng = np.random.default_rng(1000 + seed)
    W = rng.normal(size=(horizon + 1, 4))
    freq = rng.normal(scale=6.0, size=(horizon + 1, 4, g.blue.n_states + g.red.n_states))
    phase = rng.uniform(0.0, 2 * math.pi, size=(horizon + 1, 4))

    def reward(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        z = np.concatenate([mu, nu], axis=1)
        out: np.ndarray = np.cos(z @ freq[t].T + phase[t]) @ W[t]
        return out

    def sharp(team):  # type: ignore[no-untyped-def]
        def kernel(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
            P = np.asarray(team.kernel(t, mu, nu)) ** 4
            out: np.ndarray = P / P.sum(axis=-1, keepdims=True)
            return out

        return dataclasses.replace(team, kernel=kernel)

    return dataclasses.replace(g, reward_fn=reward, blue=sharp(g.blue), red=sharp(g.red))


# --------------------------------------------------------------------------- paper and by hand
def test_example2_three_values_at_3_and_5_agents() -> None:
    # Paper, "Numerical Example 2" (finite population): with N1 = 3 Blue agents the closest
    # empirical distribution to (1/sqrt 2, 1 - 1/sqrt 2) is (2/3, 1/3), reached by 2 staying and 1
    # switching at t = 0; Red's y2 agents (2 of N2 = 5) all take v2 at t = 1 and each leaks to y1
    # with probability leak(2/3, 1/3); the terminal reward is -nu(y1). Red's t = 0 kernel is the
    # identity, so nothing else matters and the game has a pure saddle.
    game = load_game(GAMES / "example2.yaml")
    fv = finite_value(game, 3, 5)
    expected = -(3 + 2 * leak((2 / 3, 1 / 3))) / 5
    assert round(expected, 6) == -0.606542
    for v in (fv.pure_lower, fv.value, fv.pure_upper):
        assert v == pytest.approx(expected, abs=1e-12)
    assert fv.blue_first.tolist() == [[2, 1], [0, 0]]  # x1: 2 stay, 1 switch
    assert fv.blue0.tolist() == [3, 0] and fv.red0.tolist() == [3, 2]
    assert fv.lps == 0


def test_no_pure_saddle_matching_pennies() -> None:
    game = compile_game(APART)
    fv = finite_value(game, 1, 1)
    assert fv.pure_lower == pytest.approx(0.0, abs=1e-12)
    assert fv.value == pytest.approx(0.5, abs=1e-9)  # LP tolerance
    assert fv.pure_upper == pytest.approx(1.0, abs=1e-12)
    assert fv.lps == 1
    for mixed in (fv.blue_mixed, fv.red_mixed):
        assert sorted(p for p, _ in mixed) == pytest.approx([0.5, 0.5], abs=1e-9)
        assert sorted(a[0].tolist() for _, a in mixed) == [[0, 1], [1, 0]]


def test_no_pure_saddle_through_the_command(tmp_path: Path) -> None:
    path = tmp_path / "apart.yaml"
    path.write_text(APART, encoding="utf-8")
    data = invoke_json("finite", path, "--n1", "1", "--n2", "1")
    assert set(data) >= {"n1", "n2", "pure_lower", "value", "pure_upper", "states", "seconds"}
    assert "blue_worst" not in data
    assert (data["n1"], data["n2"]) == (1, 1)
    assert data["pure_lower"] == pytest.approx(0.0, abs=1e-12)
    assert data["value"] == pytest.approx(0.5, abs=1e-9)
    assert data["pure_upper"] == pytest.approx(1.0, abs=1e-12)
    code, out, err = invoke("finite", path, "--n1", "1", "--n2", "1")
    assert code == 0, err
    assert "0.500000" in out and "optimal mixture" in out


# --------------------------------------------------------------------------- brute force
def _labeled(game: CompiledGame, n1: int, n2: int, x0: tuple[int, ...], y0: tuple[int, ...]):
    """Labeled-agent primitives of a two-stage game: the t = 1 labeled states, and for each
    ``(state, Blue profile, Red profile)`` the law of the next labeled state and the rewards."""

    def pair(xs: tuple[int, ...], ys: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        mu = np.bincount(xs, minlength=game.blue.n_states) / n1
        nu = np.bincount(ys, minlength=game.red.n_states) / n2
        return mu[None], nu[None]

    states = [
        (xs, ys)
        for xs in itertools.product(range(game.blue.n_states), repeat=n1)
        for ys in itertools.product(range(game.red.n_states), repeat=n2)
    ]
    a_prof = list(itertools.product(range(game.blue.n_actions), repeat=n1))
    b_prof = list(itertools.product(range(game.red.n_actions), repeat=n2))

    def law(t: int, xs, ys, a, b) -> np.ndarray:
        """Probability of each labeled state in ``states`` next: agents move independently."""
        mu, nu = pair(xs, ys)
        F, G = game.blue_kernel(t, mu, nu)[0], game.red_kernel(t, mu, nu)[0]
        p = np.empty(len(states))
        for k, (xs2, ys2) in enumerate(states):
            p[k] = np.prod([F[xs[i], a[i], xs2[i]] for i in range(n1)]) * np.prod(
                [G[ys[j], b[j], ys2[j]] for j in range(n2)]
            )
        return p

    def reward(t: int, xs, ys) -> float:
        return float(game.reward(t, *pair(xs, ys))[0])

    r2 = np.array([reward(2, *s) for s in states])
    # e1[s, a, b]: reward at t = 1 plus the expected terminal reward, from labeled state s
    e1 = np.array(
        [[[reward(1, *s) + law(1, *s, a, b) @ r2 for b in b_prof] for a in a_prof] for s in states]
    )
    # p0[a, b, s]: law of the t = 1 labeled state from the start
    p0 = np.array([[law(0, x0, y0, a, b) for b in b_prof] for a in a_prof])
    return reward(0, x0, y0), e1, p0


@pytest.mark.parametrize("n1,n2", [(1, 1), (1, 2), (2, 1)])
@pytest.mark.parametrize("seed,rough", [(3, False), (8, False), (1, True), (3, True)])
def test_pure_lower_is_the_brute_force_over_deterministic_team_strategies(
    seed: int, rough: bool, n1: int, n2: int
) -> None:
    # Every deterministic non-identical Blue team strategy of labeled agents: an action profile
    # at the (fixed) start and one per labeled joint state at t = 1 (for N1, N2 <= 2 an agent's
    # own state and the counts determine its own team's labeled configuration, and conditioning on
    # the other team's labels cannot help since rewards and kernels see counts only). Red knows
    # the strategy and replies optimally: at t = 1 state by state, at t = 0 with the profile that
    # minimizes the expectation of its t = 1 replies. Blue's strategies are all enumerated.
    game = rough_game(seed) if rough else random_game(seed, horizon=2)
    x0, y0 = tuple(range(n1)), tuple(range(n2))  # agents spread over the states
    r0, e1, p0 = _labeled(game, n1, n2, x0, y0)
    W1 = e1.min(axis=2)  # (S1, A): Red's reply at t = 1 to each Blue profile
    S1, A = W1.shape
    phis = np.array(list(itertools.product(range(A), repeat=S1)))  # (A^S1, S1)
    vals = W1[np.arange(S1)[None, :], phis]  # (A^S1, S1)
    brute = -np.inf
    for a0 in range(A):
        v = (p0[a0] @ vals.T).min(axis=0)  # Red's t = 0 profile against each phi
        brute = max(brute, r0 + float(v.max()))
    blue0 = np.bincount(x0, minlength=2)
    red0 = np.bincount(y0, minlength=2)
    fv = finite_value(game, n1, n2, blue0, red0)
    assert fv.pure_lower == pytest.approx(brute, abs=1e-12)


def _independent_value(M: np.ndarray) -> float:
    """Matrix-game value by the classic positive-shift LP: with ``M' = M - min M + 1 > 0``,
    ``1 / value(M') = min sum(u)`` s.t. ``M'^T u >= 1``, ``u >= 0``."""
    shift = float(M.min()) - 1.0
    Mp = M - shift
    res = linprog(np.ones(M.shape[0]), A_ub=-Mp.T, b_ub=-np.ones(M.shape[1]), method="highs")
    assert res.status == 0
    return 1.0 / float(res.fun) + shift


@pytest.mark.parametrize("seed", [1, 3])
def test_all_three_values_equal_labeled_agent_backward_induction(seed: int) -> None:
    # N1 = N2 = 2: too many Blue strategies to enumerate, so the labeled-agent game is solved by
    # backward induction over labeled joint states instead (max over Blue's profiles of min over
    # Red's; the min-max; and the matrix-game value by an independent LP), with no counts,
    # multinomials, merged actions or FFTs. Duplicated profiles do not change any value.
    game = rough_game(seed)
    x0, y0 = (0, 1), (0, 1)
    r0, e1, p0 = _labeled(game, 2, 2, x0, y0)
    lo = r0 + (p0 @ e1.min(axis=2).max(axis=1)).min(axis=1).max()
    up = r0 + (p0 @ e1.max(axis=1).min(axis=1)).max(axis=0).min()
    w1 = np.array([_independent_value(e) for e in e1])
    val = r0 + _independent_value(p0 @ w1)
    fv = finite_value(game, 2, 2, np.array([1, 1]), np.array([1, 1]))
    assert fv.lps > 0 and lo < val < up  # no pure saddle at the start
    assert fv.pure_lower == pytest.approx(lo, abs=1e-12)
    assert fv.pure_upper == pytest.approx(up, abs=1e-12)
    assert fv.value == pytest.approx(val, abs=1e-8)  # two LPs' tolerances


# --------------------------------------------------------------------------- LP and laws
@pytest.mark.parametrize("seed", [1, 3, 6])
def test_lp_value_equals_an_independent_lp_on_the_stage_matrices(seed: int) -> None:
    game = rough_game(seed)
    fv = finite_value(game, 3, 2)
    assert fv.lps > 0  # the test is about LPs: these games have stage games without a saddle
    L1, L2 = _lattice(3, 2), _lattice(2, 2)
    checked = 0
    for t in range(game.horizon):
        for i, j in zip(*np.nonzero(np.isfinite(fv.values[1, t])), strict=True):
            st = stage_game(game, t, L1.counts[i], L2.counts[j], fv.values[:, t + 1])
            for k in range(3):  # the DP's tables are the stage games' values
                M = st.M[k]
                ref = {
                    0: M.min(axis=1).max(),
                    1: _independent_value(M),
                    2: M.max(axis=0).min(),
                }[k]
                tol = 1e-8 if k == 1 else 1e-12
                assert fv.values[k, t, i, j] == pytest.approx(ref, abs=tol), (KINDS[k], t)
            checked += 1
    assert checked == sum(fv.reachable[:-1])


@pytest.mark.parametrize("seed", range(6))
def test_matrix_game_mixtures_are_optimal(seed: int) -> None:
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(int(rng.integers(2, 7)), int(rng.integers(2, 7))))
    mg = matrix_game(M)
    assert mg.value == pytest.approx(_independent_value(M), abs=1e-8)
    assert np.all(mg.x @ M >= mg.value - 1e-8)  # Blue's mixture guarantees the value
    assert np.all(M @ mg.y <= mg.value + 1e-8)  # Red's holds Blue to it
    assert mg.x.sum() == pytest.approx(1.0) and mg.y.sum() == pytest.approx(1.0)


def test_allocation_laws_are_the_exact_multinomial_sums() -> None:
    game = random_game(7, nx=3, nu_=3, ny=2, nv=2, horizon=1)
    counts = np.array([2, 0, 3])
    lat = _lattice(5, 3)
    mu, nu = (counts / 5)[None], np.array([[0.5, 0.5]])
    F = game.blue_kernel(0, mu, nu)
    rep = _merge_actions(F, game.blue.available)[0]
    alloc, P = allocation_laws(F[0], counts, rep, lat)
    # no merging in a generic random game: every allocation is there, in order, once
    n_alloc = math.comb(2 + 2, 2) * 1 * math.comb(3 + 2, 2)
    assert alloc.shape[0] == n_alloc
    for a, p in zip(alloc, P, strict=True):
        assert a.sum(axis=1).tolist() == counts.tolist()
        assert p == pytest.approx(allocation_pmf(a, F)[0], abs=1e-13)
    # the tie order: per state grid_counts order, states in C order (the last varies fastest)
    assert alloc[0, 0].tolist() == grid_counts(3, 2)[0].tolist()
    assert alloc[-1, 0].tolist() == grid_counts(3, 2)[-1].tolist()
    assert alloc[1, 2].tolist() == grid_counts(3, 3)[1].tolist()


def test_equal_laws_are_merged_first_allocation_kept() -> None:
    # Example 2 at t = 0: Red's kernel is the identity, so all of Red's allocations have one law.
    game = load_game(GAMES / "example2.yaml")
    st = stage_game(game, 0, np.array([3, 0]), np.array([3, 2]), np.zeros((1, 4, 6)))
    assert st.red_alloc.tolist() == [[[3, 0], [2, 0]]]
    # Blue's deterministic moves: 4 allocations of the 3 agents at x1, 4 distinct next counts
    assert st.blue_alloc[:, 0].tolist() == [[0, 3], [1, 2], [2, 1], [3, 0]]


# --------------------------------------------------------------------------- invariants
@pytest.mark.parametrize("seed", range(4))
def test_order_at_every_reachable_state(seed: int) -> None:
    game = rough_game(seed, horizon=3)
    fv = finite_value(game, 2, 3)
    lo, val, up = fv.values
    ok = np.isfinite(val)
    assert np.array_equal(ok, np.isfinite(lo)) and np.array_equal(ok, np.isfinite(up))
    assert np.all(lo[ok] <= val[ok] + 1e-9) and np.all(val[ok] <= up[ok] + 1e-9)
    assert fv.reachable[0] == 1 and fv.states == int(ok.sum())


@pytest.fixture(scope="module")
def solved() -> tuple[CompiledGame, object]:
    game = rough_game(1)
    return game, solve(game, 12, 12)


def test_bracket_on_a_random_game(solved: tuple[CompiledGame, object]) -> None:
    # Blue's identical maxmin strategy is one mixture over allocations (its agents' independent
    # draws), so against Red's exact best response it gets at most the mixed value; Red's minmax
    # likewise concedes at least it. The suboptimality brackets are ordered and not negative at
    # their upper ends.
    game, sol = solved
    fv = finite_value(game, 3, 2)
    bw, rw = coordinator_worst(game, sol, fv)  # type: ignore[arg-type]
    assert bw <= fv.value + 1e-9 and rw >= fv.value - 1e-9
    rep = gap_study(game, sol, [5], side="both", reference="finite")  # type: ignore[arg-type]
    n1, n2 = rep.rows[0].n1, rep.rows[0].n2
    fv = finite_value(game, n1, n2)
    bw, rw = coordinator_worst(game, sol, fv)  # type: ignore[arg-type]
    blue, red = rep.side_rows("blue")[0], rep.side_rows("red")[0]
    for row, worst in ((blue, bw), (red, rw)):
        assert row.reference_kind == "finite" and row.reference == fv.value
        assert row.value == pytest.approx(worst, abs=1e-12)
        assert row.gap_bracket is not None
        lo, hi = row.gap_bracket
        assert lo <= hi and hi >= -1e-9 and row.gap == hi
    assert fv.pure_lower < fv.value < fv.pure_upper  # so the brackets have width
    assert blue.gap_bracket == pytest.approx((fv.pure_lower - bw, fv.value - bw), abs=1e-12)
    assert red.gap_bracket == pytest.approx((rw - fv.pure_upper, rw - fv.value), abs=1e-12)
    data = blue.to_json()
    assert data["reference_kind"] == "finite" and data["gap_bracket"] == list(blue.gap_bracket)


# --------------------------------------------------------------------------- sizes
def test_too_large_is_refused_with_the_estimate() -> None:
    game = load_game(GAMES / "example2.yaml")
    with pytest.raises(ResourceError, match="joint count states x up to"):
        finite_value(game, 30, 50, max_work=1e3)
    with pytest.raises(ResourceError, match=r"reachable at t=1 exceed the limit 5"):
        finite_value(game, 30, 50, max_states=5)
    with pytest.raises(ResourceError, match="--max-memory"):
        finite_value(game, 30, 50, max_memory=1000)
    code, _, err = invoke("finite", GAMES / "example2.yaml", "--n", "4000")
    assert code == 2 and "joint count states" in err and "Traceback" not in err


def test_gap_skips_the_finite_reference_with_the_reason(tmp_path: Path) -> None:
    game = load_game(GAMES / "example2.yaml")
    sol = solve(game, 20, 20)
    path = tmp_path / "e2.h5"
    write_solution(sol, game, path)
    rep = gap_study(game, sol, [8, 40], reference="finite", exact_up_to=10)
    small, large = rep.rows
    assert small.reference_kind == "finite" and large.reference_kind == "coordinator"
    assert large.reference_skipped is not None and "exceed the limit 10" in large.reference_skipped
    assert large.gap_bracket is None
    data = invoke_json("gap", path, "--n", "8,40", "--reference", "finite", "--exact-up-to", "10")
    kinds = [r["reference_kind"] for r in data["rows"]]  # type: ignore[index]
    assert kinds == ["finite", "coordinator"]
    code, _, err = invoke("gap", path, "--n", "8", "--reference", "nope")
    assert code == 2 and "--reference" in err
    # `mftg finite` on the results file: the coordinator strategies' worst values
    fin = invoke_json("finite", path, "--n", "8")
    assert set(fin) >= {"blue_worst", "red_worst", "blue_suboptimality", "red_suboptimality"}
    row = data["rows"][0]  # type: ignore[index]
    assert fin["blue_worst"] == pytest.approx(row["value"], abs=1e-12)
    assert fin["blue_suboptimality"] == pytest.approx(row["gap_bracket"], abs=1e-12)
