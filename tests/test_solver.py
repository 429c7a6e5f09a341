"""The coordinator DP against the paper's numbers, derived exact solutions, and a slow reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mftg_cli.coordinator.dpkernel import maxmin, maxmin_numpy
from mftg_cli.coordinator.policies import reproduce
from mftg_cli.coordinator.reachable import reachable_sets
from mftg_cli.coordinator.simplex import grid_size, kuhn_weights, simplex_grid
from mftg_cli.coordinator.solver import _side, one_step, solve, trajectory
from mftg_cli.game.compile import load_game
from mftg_cli.game.compiled import CompiledGame, Team
from tests.randgames import random_game
from tests.reference_solver import reference_solve

GAMES = Path(__file__).resolve().parent.parent / "games"


@pytest.fixture(scope="module")
def example1_r500():  # type: ignore[no-untyped-def]
    game = load_game(GAMES / "example1.yaml")
    return game, solve(game, 500, 500)


def test_example1_paper_values(example1_r500) -> None:  # type: ignore[no-untyped-def]
    """Paper, "Numerical Example 1": at mu0 = [0.96, 0.04], nu0 = [0.04, 0.96] with 500 bins the
    lower value is 0.5298 and the upper 0.5384 (they differ: no Nash equilibrium). The paper's
    published code, re-run, gives 0.529925 / 0.538529; with the same conventions (grid points in
    the hull plus its vertices, bilinear interpolation) we must match those to 1e-6."""
    game, sol = example1_r500
    mu0, nu0 = np.array([0.96, 0.04]), np.array([0.04, 0.96])
    lo = one_step(game, sol, 0, mu0, nu0, "lower")
    up = one_step(game, sol, 0, mu0, nu0, "upper")
    assert abs(lo.value - 0.5298) < 2e-3 and abs(up.value - 0.5384) < 2e-3
    assert abs(lo.value - 0.529925) < 1e-6
    assert abs(up.value - 0.538529) < 1e-6
    assert up.value - lo.value > 5e-3
    # mu0, nu0 are grid points at R = 500 (indices 480 and 20): the tables agree with the one-step
    assert sol.lower[0, 480, 20] == pytest.approx(lo.value, abs=1e-12)
    assert sol.upper[0, 480, 20] == pytest.approx(up.value, abs=1e-12)
    # "the Blue coordinator announces its first move from [0.96, 0.04] to [0.4172, 0.5828]"
    np.testing.assert_allclose(lo.blue_target, [0.4172, 0.5828], atol=1e-4)
    # "... the Red coordinator ... toward [0.3160, 0.6840] in the max-min trajectory"
    np.testing.assert_allclose(lo.red_target, [0.3160, 0.6840], atol=1e-4)


def test_example1_r100_published_code() -> None:
    """The published code at R = 100: 0.529932 / 0.538536 (issue 3, re-run of the paper's code)."""
    game = load_game(GAMES / "example1.yaml")
    sol = solve(game, 100, 100)
    mu0, nu0 = np.array([0.96, 0.04]), np.array([0.04, 0.96])
    assert one_step(game, sol, 0, mu0, nu0, "lower").value == pytest.approx(0.529932, abs=1e-6)
    assert one_step(game, sol, 0, mu0, nu0, "upper").value == pytest.approx(0.538536, abs=1e-6)
    # grid tables at a grid point equal the one-step there: mu = [0.96, .04] is grid index 96
    assert sol.lower[0, 96, 4] == pytest.approx(0.529932, abs=1e-6)
    assert sol.upper[0, 96, 4] == pytest.approx(0.538536, abs=1e-6)


@pytest.mark.parametrize("R", [50, 100])
def test_example2_value_is_minus_nu_y1(R: int) -> None:
    """Paper, "Numerical Example 2": J_0 = -nu(y1) for the infinite population.

    Derivation of the discretized value: Red is frozen at t=0, and at t=1 only y2 agents can
    move (to y1 with probability leak(mu_1) under v2, dominant), so on the grid
    J_1(mu, nu) = -(nu(y1) + nu(y2) leak(mu)) (J_2 = -nu(y1) is linear, so interpolating it at
    Red's off-grid vertex is exact). Blue reaches the whole simplex at t=0, so J_0 maximizes over
    all grid points and the two simplex vertices: J_0 = -nu(y1) - nu(y2) * 10 d^2, with d the
    distance from 1/sqrt 2 to the nearest k/R (leak = 5 * 2 d^2 there). Both tables."""
    game = load_game(GAMES / "example2.yaml")
    sol = solve(game, R, R)
    c = 1 / np.sqrt(2)
    d = np.min(np.abs(np.arange(R + 1) / R - c))
    nu = sol.grid_red
    expect = -nu[:, 0] - nu[:, 1] * min(10 * d * d, 1.0)
    for table in (sol.lower, sol.upper):
        np.testing.assert_allclose(table[0], np.broadcast_to(expect, table[0].shape), atol=1e-12)
        assert np.all(np.abs(table[0] + nu[None, :, 0]) <= 2.5 / R**2 + 1e-12)


def _single_team_game(seed: int, S: int, A: int, T: int) -> tuple[CompiledGame, np.ndarray]:
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(S), size=(S, A))
    c = rng.normal(size=(T + 1, S))

    def blue_kernel(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        return np.broadcast_to(P, (mu.shape[0], *P.shape))

    def red_kernel(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        return np.ones((mu.shape[0], 1, 1, 1))

    states, actions = tuple(f"x{i}" for i in range(S)), tuple(f"u{i}" for i in range(A))
    blue = Team("blue", states, actions, np.ones((S, A), bool), blue_kernel,
                uses_mu=False, uses_nu=False, uses_t=False)  # fmt: skip
    red = Team("red", ("y",), ("v",), np.ones((1, 1), bool), red_kernel,
               uses_mu=False, uses_nu=False)  # fmt: skip
    game = CompiledGame("single", T, 0.5, blue, red, lambda t, mu, nu: mu @ c[t])
    # per-state DP: V_T = c_T, V_t(x) = c_t(x) + max_u sum_x' P[x,u,x'] V_{t+1}(x')
    V = np.zeros((T + 1, S))
    V[T] = c[T]
    for t in range(T - 1, -1, -1):
        V[t] = c[t] + (P @ V[t + 1]).max(axis=1)
    return game, V


@pytest.mark.parametrize(("S", "A", "R"), [(2, 3, 40), (3, 3, 12), (4, 2, 5)])
def test_single_team_linear_reward_is_per_state_dp(S: int, A: int, R: int) -> None:
    """Exact special case. Red has one state and one action, so nu = [1] always; Blue's kernel
    ignores the mean fields and the reward r_t(mu) = mu . c_t is linear. Then J_t(mu) = mu . V_t
    with the per-state DP V_t(x) = c_t(x) + max_u P[x, u] . V_{t+1}: J_{t+1} linear makes the
    interpolation exact, and a linear function's max over the reachable polytope sits at a vertex
    (a pure policy, always a candidate), the one choosing the best action in every state."""
    game, V = _single_team_game(S * 10 + A, S, A, T=3)
    sol = solve(game, R, 1)
    grid = sol.grid_blue
    for t in range(4):
        np.testing.assert_allclose(sol.lower[t, :, 0], grid @ V[t], atol=1e-9)
        np.testing.assert_allclose(sol.upper[t, :, 0], grid @ V[t], atol=1e-9)


@pytest.mark.parametrize(
    ("seed", "dims", "R"),
    [
        (1, (2, 2, 2, 2), (5, 4)),
        # the other cases take 5-40 s each against the slow reference: `make test-slow`
        pytest.param(2, (2, 3, 2, 2), (6, 3), marks=pytest.mark.slow),
        pytest.param(3, (3, 2, 2, 2), (3, 4), marks=pytest.mark.slow),
        pytest.param(4, (2, 2, 3, 3), (4, 3), marks=pytest.mark.slow),
        pytest.param(5, (3, 3, 3, 2), (3, 2), marks=pytest.mark.slow),
        pytest.param(6, (3, 3, 3, 3), (3, 3), marks=pytest.mark.slow),
        pytest.param(7, (2, 3, 3, 2), (5, 3), marks=pytest.mark.slow),
    ],
)
def test_fast_solver_matches_reference(
    seed: int, dims: tuple[int, ...], R: tuple[int, int]
) -> None:
    """The fast solver agrees with the slow obvious one on random games: coupled kernels (the
    per-point kernel) and, for seeds >= 6, kernels ignoring the mean fields (the shared-inner
    path). Tolerance 1e-10: both compute the same max-min of the same interpolated values; only
    summation order and the hull tolerance convention differ, which for generic random kernels
    changes no candidate."""
    game = random_game(seed, *dims, horizon=2, coupled=seed < 6)
    sol = solve(game, *R)
    lo, up = reference_solve(game, *R)
    np.testing.assert_allclose(sol.lower, lo, atol=1e-10)
    np.testing.assert_allclose(sol.upper, up, atol=1e-10)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1))
def test_lower_le_upper_and_policies_reproduce_targets(seed: int) -> None:
    """Invariants on random games: lower <= upper everywhere (max-min <= min-max at every step,
    and both are monotone in J_{t+1}); every stored local policy is a probability row over the
    available actions and drives the mean field to its stored target to 1e-9 in L1."""
    rng = np.random.default_rng(seed)
    dims = tuple(int(x) for x in rng.integers(2, 4, size=4))
    game = random_game(seed, *dims, horizon=2, coupled=bool(seed % 2),
                       restrict_actions=bool(seed % 3 == 0))  # fmt: skip
    Rb, Rr = (6, 5) if max(dims[0], dims[2]) == 2 else (4, 4)
    sol = solve(game, Rb, Rr)
    assert np.all(sol.lower <= sol.upper + 1e-12)
    gb, gr = sol.grid_blue, sol.grid_red
    for t in range(game.horizon):
        mu = np.repeat(gb, len(gr), axis=0)
        nu = np.tile(gr, (len(gb), 1))
        F, G = game.blue_kernel(t, mu, nu), game.red_kernel(t, mu, nu)
        for name, P, m, team in (
            ("blue_maxmin", F, mu, game.blue), ("blue_minmax_reply", F, mu, game.blue),
            ("red_maxmin_reply", G, nu, game.red), ("red_minmax", G, nu, game.red),
        ):  # fmt: skip
            pol = sol.policies[name]
            local = pol.local[t].reshape(len(mu), team.n_states, team.n_actions)
            target = pol.target[t].reshape(len(mu), team.n_states)
            assert np.all(local >= -1e-15)
            np.testing.assert_allclose(local.sum(axis=2), 1.0, atol=1e-12)
            assert np.all(local[:, ~team.available] == 0)
            err = np.abs(reproduce(P, m, local) - target).sum(axis=1)
            assert err.max() <= 1e-9


def _random_sides(
    rng: np.random.Generator, n: int, *specs: tuple[int, int]
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Kernel inputs ``(runs, nv, vidx, vw)`` of ``n`` random reachable sets (3 actions, random
    kernels and mean fields) for each ``(S, R)`` of ``specs``, drawn in that order."""
    sides = []
    for S, R in specs:
        P = rng.dirichlet(np.ones(S) * 0.7, size=(n, S, 3))
        m = rng.dirichlet(np.ones(S), size=n)
        rs = reachable_sets(P, m, np.ones((S, 3), bool), R)
        vi, vw = kuhn_weights(rs.vertices, R)
        sides.append((rs.runs, rs.n_vertices, vi, vw))
    return sides


def test_kernel_matches_numpy_reference_with_ties() -> None:
    """The pruned numba max-min equals the plain full-matrix one, including which candidates it
    picks when values tie (J rounded to one decimal makes ties common)."""
    rng = np.random.default_rng(7)
    for (SA, RA), (SB, RB) in [
        ((2, 9), (2, 7)),
        ((3, 5), (2, 6)),
        ((3, 4), (3, 4)),
        ((1, 1), (3, 5)),
    ]:
        n = 60
        sides = _random_sides(rng, n, (SA, RA), (SB, RB))
        J = np.round(rng.normal(size=(grid_size(SA, RA), grid_size(SB, RB))), 1)
        a, b = rng.integers(0, n, 200), rng.integers(0, n, 200)
        v1, a1, b1 = maxmin(J, a, b, sides[0], sides[1])
        v2, a2, b2 = maxmin_numpy(J, a, b, sides[0], sides[1])
        np.testing.assert_allclose(v1, v2, atol=1e-14)
        np.testing.assert_array_equal(a1, a2)
        np.testing.assert_array_equal(b1, b2)


def test_kernel_matches_numpy_reference_on_long_runs() -> None:
    """The branch and bound over long grid runs (an A vertex's inner minimum, runs longer than
    ``SEGMENT``) equals the plain full-matrix max-min, chosen candidates included, cold and
    warm-started. Three kinds of ``J``: smooth (the bounds prune most segments), smooth rounded
    to 0.05 (a bound equal to the running minimum, the tie case of the skip rule) and three
    values only (ties everywhere)."""
    from mftg_cli.coordinator.dpkernel import SEGMENT

    rng = np.random.default_rng(11)
    for (SA, RA), (SB, RB) in [((2, 60), (2, 50)), ((3, 14), (2, 40)), ((2, 30), (3, 36))]:
        n = 30
        sides = _random_sides(rng, n, (SA, RA), (SB, RB))
        runs_b = sides[1][0]
        assert (runs_b[:, :, 1] - runs_b[:, :, 0] + 1).max() > 2 * SEGMENT  # the path is run
        assert sides[0][1].max() > 0  # A has vertices
        ga, gb = simplex_grid(SA, RA), simplex_grid(SB, RB)
        c = rng.normal(size=(SA, SB))
        smooth = np.sin(3.0 * ga @ c @ gb.T) + (ga[:, :1] - gb[:, 0]) ** 2
        for J in (smooth, np.round(smooth / 0.05) * 0.05,
                  rng.integers(0, 3, size=smooth.shape).astype(float)):  # fmt: skip
            a, b = rng.integers(0, n, 120), rng.integers(0, n, 120)
            v2, a2, b2 = _maxmin_in_kernel_order(J, a, b, sides[0], sides[1])
            v3 = maxmin_numpy(J, a, b, sides[0], sides[1])[0]
            np.testing.assert_allclose(v2, v3, rtol=0, atol=1e-14)  # the reference's reference
            for init in (None, a2, rng.integers(-1, J.shape[0], a.size)):
                v1, a1, b1 = maxmin(J, a, b, sides[0], sides[1], init=init)
                np.testing.assert_array_equal(v1, v2)
                np.testing.assert_array_equal(a1, a2)
                np.testing.assert_array_equal(b1, b2)


def test_kernel_constant_width_compilation_is_the_generic_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The kernel compiled with the stencil width as a constant (both teams of 2, or of 3,
    states: :data:`~mftg_cli.coordinator.dpkernel.CONSTANT_WIDTHS`) returns the bits of the
    generic compilation, which reads the width from the arrays: the same sums in the same
    order, only unrolled. Smooth and tie-heavy ``J``, short and long runs, cold and warm."""
    from mftg_cli.coordinator import dpkernel

    rng = np.random.default_rng(5)
    for S, RA, RB in ((2, 40, 30), (3, 6, 5), (3, 14, 12)):
        n = 40
        sides = _random_sides(rng, n, (S, RA), (S, RB))
        assert dpkernel._widths(sides[0][2], sides[1][2])[0] == (0,) * S
        ga, gb = simplex_grid(S, RA), simplex_grid(S, RB)
        smooth = np.sin(3.0 * ga @ rng.normal(size=(S, S)) @ gb.T)
        for J in (smooth, np.round(smooth, 1)):
            a, b = rng.integers(0, n, 150), rng.integers(0, n, 150)
            const = maxmin(J, a, b, sides[0], sides[1])
            warm = maxmin(J, a, b, sides[0], sides[1], init=const[1])
            with monkeypatch.context() as m:
                m.setattr(dpkernel, "_widths", lambda A, B: ((), ()))
                generic = maxmin(J, a, b, sides[0], sides[1])
            for x, y, z in zip(const, generic, warm, strict=True):
                np.testing.assert_array_equal(x, y)
                np.testing.assert_array_equal(x, z)


def _maxmin_in_kernel_order(J, a_set, b_set, A, B):  # type: ignore[no-untyped-def]
    """The full value matrix at every point, each entry summed exactly as the kernel sums it
    (``sum_i [wa_i != 0] wa_i * sum_j [wb_j != 0] wb_j * J[ia_i, ib_j]``, left to right, from
    +0.0; IEEE arithmetic element by element gives the same bits), then the tie rule: the first
    A candidate with the largest row minimum, the first B candidate attaining it. With weight 1
    at a grid candidate this is ``J`` itself and the kernel's one-sided sums, so the kernel must
    match it bit for bit, ties included."""
    from mftg_cli.coordinator.dpkernel import _candidates

    G_A, G_B = J.shape
    out = np.empty(a_set.size), np.empty(a_set.size, np.int64), np.empty(a_set.size, np.int64)
    for k in range(a_set.size):
        ca, ia, wa = _candidates(*A, int(a_set[k]), G_A)
        cb, ib, wb = _candidates(*B, int(b_set[k]), G_B)
        M = np.zeros((ca.size, cb.size))
        for i in range(ia.shape[1]):
            row = np.zeros_like(M)
            for j in range(ib.shape[1]):
                wj = wb[None, :, j]
                row = row + np.where(wj != 0, wj * J[np.ix_(ia[:, i], ib[:, j])], 0.0)
            M = M + np.where(wa[:, i, None] != 0, wa[:, i, None] * row, 0.0)
        i_best = int(np.argmax(M.min(axis=1)))  # argmax/argmin: the first on ties
        j_best = int(np.argmin(M[i_best]))
        out[0][k], out[1][k], out[2][k] = M[i_best, j_best], ca[i_best], cb[j_best]
    return out


def test_independent_path_matches_per_point_kernel() -> None:
    """The shared-inner path (sets indexed by own grid point) equals the per-point kernel at every
    pair, including the chosen candidates under ties (J rounded to one decimal)."""
    from mftg_cli.coordinator.dpkernel import maxmin_independent

    rng = np.random.default_rng(5)

    def sets(S: int, R: int):  # type: ignore[no-untyped-def]
        g = simplex_grid(S, R)
        P = np.broadcast_to(rng.dirichlet(np.ones(S) * 0.7, size=(S, 3)), (len(g), S, 3, S))
        rs = reachable_sets(np.array(P), g, np.ones((S, 3), bool), R)
        vi, vw = kuhn_weights(rs.vertices, R)
        return (rs.runs, rs.n_vertices, vi, vw)

    for (SA, RA), (SB, RB) in [
        ((2, 9), (2, 7)),
        ((3, 6), (2, 8)),
        ((3, 5), (3, 6)),
        ((4, 3), (3, 4)),
    ]:
        A, B = sets(SA, RA), sets(SB, RB)
        GA, GB = grid_size(SA, RA), grid_size(SB, RB)
        J = np.round(rng.normal(size=(GA, GB)), 1)
        ii, jj = np.divmod(np.arange(GA * GB), GB)
        v1, a1, b1 = maxmin(J, ii, jj, A, B)
        v2, a2, b2 = maxmin_independent(J, A, B)
        np.testing.assert_allclose(v1, v2.ravel(), atol=1e-14)
        np.testing.assert_array_equal(a1, a2.ravel())
        np.testing.assert_array_equal(b1, b2.ravel())


def test_one_step_at_grid_points_equals_tables() -> None:
    game = random_game(11, 3, 2, 2, 2, horizon=2)
    sol = solve(game, 4, 5)
    mu = np.repeat(sol.grid_blue, len(sol.grid_red), axis=0)
    nu = np.tile(sol.grid_red, (len(sol.grid_blue), 1))
    from mftg_cli.coordinator.solver import one_step_batch

    for t in range(2):
        lo = one_step_batch(game, sol, t, mu, nu, "lower")
        up = one_step_batch(game, sol, t, mu, nu, "upper")
        np.testing.assert_allclose(lo.value, sol.lower[t].ravel(), atol=1e-13)
        np.testing.assert_allclose(up.value, sol.upper[t].ravel(), atol=1e-13)
        np.testing.assert_allclose(
            lo.blue_target, sol.policies["blue_maxmin"].target[t].reshape(len(mu), -1)
        )


def test_trajectory_follows_targets() -> None:
    game = load_game(GAMES / "example1.yaml")
    sol = solve(game, 100, 100)
    traj = trajectory(game, sol, np.array([0.96, 0.04]), np.array([0.04, 0.96]), "lower")
    assert [s["t"] for s in traj] == [0, 1, 2]
    np.testing.assert_allclose(traj[1]["mu"], [0.4172, 0.5828], atol=1e-4)
    # the last value is the terminal reward mu(x2)
    assert traj[-1]["value"] == pytest.approx(traj[-1]["mu"][1])  # type: ignore[index]


def test_side_sets_shared_when_kernel_ignores_opponent() -> None:
    """A kernel that ignores the opponent gives the same sets whatever the opponent's mean field,
    which is what lets the solver compute them once per own grid point."""
    game = random_game(3, 3, 3, 3, 3, coupled=False)
    gb, gr = simplex_grid(3, 4), simplex_grid(3, 4)
    a = _side(game, game.blue, 0, gb, gr[:1], 4)
    b = _side(game, game.blue, 0, gb, np.broadcast_to(gr[5], gb.shape), 4)
    np.testing.assert_array_equal(a.sets.runs, b.sets.runs)
    np.testing.assert_allclose(a.sets.vertices, b.sets.vertices)


def test_compiled_sparse_tables_match_their_definitions() -> None:
    """The compiled range-minimum (first index on ties) and range-maximum tables against the
    definitions, on tables with many ties (values rounded to one decimal)."""
    from mftg_cli.coordinator.dpkernel import sparse_table_max_a, sparse_table_min

    rng = np.random.default_rng(3)
    for shape in [(1, 1), (3, 7), (50, 3), (1, 9), (17, 33)]:
        J = np.round(rng.random(shape), 1)
        val, arg = sparse_table_min(J)
        vmax = sparse_table_max_a(J)
        G_A, G_B = shape
        for k in range(val.shape[0]):
            for b in range(G_B - (1 << k) + 1):
                seg = J[:, b : b + (1 << k)]
                np.testing.assert_array_equal(val[k, b], seg.min(axis=1))
                np.testing.assert_array_equal(arg[k, b], b + seg.argmin(axis=1))
        for k in range(vmax.shape[0]):
            for a in range(G_A - (1 << k) + 1):
                np.testing.assert_array_equal(vmax[k, :, a], J[a : a + (1 << k)].max(axis=0))
