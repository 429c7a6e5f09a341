"""Linear-quadratic mean-field team games (issue 30): the closed forms against references that
share none of the solver's code.

References written here:

- the coordinator game by *nested* elimination on the stacked quadratic form of ``(m, u, v)``
  (max over ``u`` for fixed ``v`` by a Schur complement, then min over ``v``; and the other
  order), not the solver's joint linear solve, and the deviation LQRs by the same elimination
  (finite horizon) or ``scipy.linalg.solve_discrete_are`` (discounted);
- the finite-N game as one linear system on the joint state of all ``N1 + N2`` agents
  (``Z = (x_1..x_N1, y_1..y_N2)``), its Gaussian law propagated exactly (no mean/deviation
  split), and the best response as one LQR on that joint state.

Tolerances: 1e-9 relative (the issue's) where both sides are exact closed forms in floating
point with condition numbers of order 1e2 (so rounding is ~1e-13); Monte Carlo within 4 standard
errors.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from mftg_cli.errors import GameError, UserError
from mftg_cli.linear_quadratic import (
    LinearStrategy,
    LQGame,
    best_response,
    exact_return,
    is_lq,
    load_lq,
    make_game,
    moments,
    monte_carlo,
    solve,
)

# the LQ example lives here until every command takes linear-quadratic games (issue 30);
# games/ holds what every command runs today (make examples solves each of them)
GAMES = Path(__file__).resolve().parents[1] / "games"


def close(a: float, b: float, tol: float = 1e-9) -> bool:
    return abs(a - b) <= tol * (1.0 + abs(a) + abs(b))


# ---------------------------------------------------------------------------------------------
# Random games


def _psd(rng: np.random.Generator, n: int, scale: float = 1.0) -> np.ndarray:
    X = rng.normal(size=(n, n))
    return scale * X @ X.T / n


def _team(rng: np.random.Generator, n: int, p: int, n_other: int) -> dict[str, object]:
    A = rng.normal(size=(n, n))
    A *= 0.9 / max(1e-9, float(np.max(np.abs(np.linalg.eigvals(A)))))
    return {
        "A": A,
        "A_mean": 0.1 * rng.normal(size=(n, n)),
        "B": rng.normal(size=(n, p)),
        "coupling": 0.1 * rng.normal(size=(n, n_other)),
        "noise": _psd(rng, n, 0.1),
        "initial": {"mean": rng.normal(size=n), "covariance": _psd(rng, n, 0.3)},
        "state_cost": _psd(rng, n) + 0.1 * np.eye(n),
        "control_cost": _psd(rng, p) + 0.5 * np.eye(p),
        "terminal_cost": _psd(rng, n) + 0.5 * np.eye(n),
    }


def random_game(seed: int, horizon: int | None, discount: float = 1.0,
                dims: tuple[int, int, int, int] = (2, 1, 2, 2)) -> LQGame:  # fmt: skip
    """Small mean rewards: the stage stays concave in Blue's mean and convex in Red's, so the
    mean game has a saddle point (the solver checks it; a refusal would fail the test)."""
    rng = np.random.default_rng(seed)
    n1, p1, n2, p2 = dims
    d = n1 + n2
    M = 0.03 * rng.normal(size=(d, d))
    MT = 0.03 * rng.normal(size=(d, d))
    blue, red = _team(rng, n1, p1, n2), _team(rng, n2, p2, n1)
    if horizon is None:  # no terminal terms without a deadline
        del blue["terminal_cost"], red["terminal_cost"]
    return make_game(
        blue, red, horizon, discount, mean_reward=M + M.T,
        terminal_mean_reward=None if horizon is None else MT + MT.T,
    )  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Reference 1: the coordinator game by nested elimination


def _eliminate(Phi: np.ndarray, k: int, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Optimize the quadratic form ``z'Phi z`` over its last ``k`` coordinates (``max`` needs
    that block negative definite, ``min`` positive definite): ``(the reduced form, the gain)``
    with the optimizer ``-Phi_kk^-1 Phi_k. z_rest``."""
    a, c = Phi[:-k, :-k], Phi[-k:, -k:]
    b = Phi[-k:, :-k]
    eig = np.linalg.eigvalsh(c)
    assert (eig < 0).all() if kind == "max" else (eig > 0).all()
    gain = -np.linalg.solve(c, b)
    return a + b.T @ gain, gain


def ref_mean_step(game: LQGame, P: np.ndarray, order: str) -> tuple[np.ndarray, ...]:
    """One step of the mean game on ``z = (m, u, v)``: ``order = "maxmin"`` eliminates ``v``
    first (Red answers every ``u``, minimizing), then ``u``; ``"minmax"`` the other way."""
    b, r, g = game.blue, game.red, game.discount
    d, p1, p2 = game.d, b.p, r.p
    F = np.block([[b.A + b.A_mean, b.coupling], [r.coupling, r.A + r.A_mean]])
    Gu = np.vstack([b.B, np.zeros((r.n, p1))])
    Gv = np.vstack([np.zeros((b.n, p2)), r.B])
    z = np.zeros
    S = game.M + np.block([[-b.Q, z((b.n, r.n))], [z((r.n, b.n)), r.Q]])
    Ab = np.hstack([F, Gu, Gv])  # next mean state from z
    Phi = g * Ab.T @ P @ Ab
    Phi[:d, :d] += S
    Phi[d:d + p1, d:d + p1] -= b.R
    Phi[d + p1:, d + p1:] += r.R
    if order == "maxmin":
        # z = (m, u, v): min over v (last), then max over u.
        Phi1, gv = _eliminate(Phi, p2, "min")  # v = gv (m, u)
        P_new, gu = _eliminate(Phi1, p1, "max")  # u = gu m
        L = gu
        H = gv[:, :d] + gv[:, d:] @ gu
    else:
        perm = np.r_[np.arange(d), d + p1 + np.arange(p2), d + np.arange(p1)]
        Phi = Phi[np.ix_(perm, perm)]  # z = (m, v, u)
        Phi1, gu = _eliminate(Phi, p1, "max")
        P_new, gv = _eliminate(Phi1, p2, "min")
        H = gv
        L = gu[:, :d] + gu[:, d:] @ gv
    return P_new, L, H


def ref_lqr_finite(A, B, Q, R, QT, W, T, g):  # type: ignore[no-untyped-def]
    P, c, Ks = QT, 0.0, []
    for _ in range(T):
        c = g * (np.trace(P @ W) + c)
        Phi = g * np.hstack([A, B]).T @ P @ np.hstack([A, B])
        Phi[: A.shape[0], : A.shape[0]] += Q
        Phi[A.shape[0]:, A.shape[0]:] += R
        P, K = _eliminate(Phi, B.shape[1], "min")
        Ks.append(K)
    return P, c, Ks[::-1]


def ref_value(game: LQGame, order: str) -> tuple[float, list[np.ndarray], list[np.ndarray]]:
    """The coordinator value and the mean gains by the nested elimination (finite horizon)."""
    b, r, g, T = game.blue, game.red, game.discount, game.horizon
    assert T is not None
    d = game.d
    z = np.zeros
    P = game.MT + np.block([[-b.QT, z((b.n, r.n))], [z((r.n, b.n)), r.QT]])
    Ls, Hs = [], []
    for _ in range(T):
        P, L, H = ref_mean_step(game, P, order)
        Ls.append(L)
        Hs.append(H)
    m0 = np.concatenate([b.mean0, r.mean0])
    P1, c1, _ = ref_lqr_finite(b.A, b.B, b.Q, b.R, b.QT, b.noise, T, g)
    P2, c2, _ = ref_lqr_finite(r.A, r.B, r.Q, r.R, r.QT, r.noise, T, g)
    value = m0 @ P @ m0 - np.trace(P1 @ b.cov0) - c1 + np.trace(P2 @ r.cov0) + c2
    assert P.shape == (d, d)
    return float(value), Ls[::-1], Hs[::-1]


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("order", ["maxmin", "minmax"])
def test_finite_value_and_gains_match_nested_elimination(seed: int, order: str) -> None:
    game = random_game(seed, horizon=6, discount=[1.0, 0.9][seed % 2],
                       dims=[(2, 1, 2, 2), (3, 2, 1, 1), (1, 1, 3, 2)][seed % 3])  # fmt: skip
    sol = solve(game)
    value, Ls, Hs = ref_value(game, order)
    assert close(sol.value, value) and sol.lower_value == sol.upper_value
    for t in range(6):
        assert np.allclose(sol.blue.L[t], Ls[t], rtol=1e-9, atol=1e-10)
        assert np.allclose(sol.red.L[t], Hs[t], rtol=1e-9, atol=1e-10)
    # Deviation gains: the minimizing LQRs.
    b = game.blue
    _, _, Ks = ref_lqr_finite(b.A, b.B, b.Q, b.R, b.QT, b.noise, 6, game.discount)
    assert np.allclose(sol.blue.K, np.array(Ks), rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("seed", range(4))
def test_discounted_fixed_point_matches_references(seed: int) -> None:
    g = 0.85
    game = random_game(100 + seed, horizon=None, discount=g)
    sol = solve(game)
    assert sol.residual is not None and sol.residual <= 1e-11
    # The mean game: the solver's stationary P is a fixed point of the *nested* step.
    P = sol.P[0]
    Pn, L, H = ref_mean_step(game, P, "maxmin")
    assert np.allclose(Pn, P, rtol=1e-9, atol=1e-9)
    assert np.allclose(sol.blue.L[0], L, atol=1e-9) and np.allclose(sol.red.L[0], H, atol=1e-9)
    # Deviation LQRs: scipy's DARE with sqrt(gamma)-scaled A and B (P = Q + g A'PA - ...).
    for team, P_dev, c_dev, K in ((game.blue, sol.P1, sol.c1, sol.blue.K),
                                  (game.red, sol.P2, sol.c2, sol.red.K)):  # fmt: skip
        X = scipy.linalg.solve_discrete_are(math.sqrt(g) * team.A, math.sqrt(g) * team.B,
                                            team.Q, team.R)  # fmt: skip
        assert np.allclose(P_dev[0], X, rtol=1e-9, atol=1e-9)
        Kref = -np.linalg.solve(team.R + g * team.B.T @ X @ team.B, g * team.B.T @ X @ team.A)
        assert np.allclose(K[0], Kref, atol=1e-9)
        assert close(float(c_dev[0]), g * np.trace(X @ team.noise) / (1 - g))
    # The discounted value is the limit of the finite horizons' (contraction: g^T -> 0).
    # (The finite games' terminal costs are then the state costs, the file's default.)
    long = solve(LQGame(**{**game.__dict__, "horizon": 400}))
    assert close(long.value, sol.value, 1e-8)


def test_one_team_game_is_scipy_dare() -> None:
    """Red frozen at 0 with no costs (A2 = 0, B2 = 0, Q2 = 0) and M = 0: the mean game is
    Blue's LQR on xbar with A + A_mean."""
    rng = np.random.default_rng(7)
    blue = _team(rng, 2, 1, 1)
    del blue["terminal_cost"]
    red = {"A": [[0.0]], "B": [[0.0]], "initial": {"mean": [0.0]}, "state_cost": [[0.0]],
           "control_cost": [[1.0]]}  # fmt: skip
    g = 0.9
    game = make_game(blue, red, None, g)
    sol = solve(game)
    b = game.blue
    X = scipy.linalg.solve_discrete_are(math.sqrt(g) * (b.A + b.A_mean), math.sqrt(g) * b.B,
                                        b.Q, b.R)  # fmt: skip
    assert np.allclose(sol.P[0][:2, :2], -X, rtol=1e-9, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# Reference 2: the joint linear system of all N1 + N2 agents


def joint_system(game: LQGame, n1: int, n2: int):  # type: ignore[no-untyped-def]
    """Operators on ``Z = (x_1..x_N1, y_1..y_N2)``: ``(Pi, Dev_x, Dev_y, A_Z, B_u, B_v, W_Z,
    mu_Z, Sigma_Z, Cx, Cy, Rx, Ry)`` with ``m = Pi Z``, ``Z' = A_Z Z + B_u U + B_v V + noise``,
    and the state/control cost operators (averages over the agents)."""
    b, r = game.blue, game.red
    N = n1 * b.n + n2 * r.n
    one1, one2 = np.ones((n1, 1)), np.ones((n2, 1))
    Ex = np.hstack([np.kron(one1.T / n1, np.eye(b.n)), np.zeros((b.n, n2 * r.n))])
    Ey = np.hstack([np.zeros((r.n, n1 * b.n)), np.kron(one2.T / n2, np.eye(r.n))])
    Pi = np.vstack([Ex, Ey])
    Sx = np.hstack([np.eye(n1 * b.n), np.zeros((n1 * b.n, n2 * r.n))])
    Sy = np.hstack([np.zeros((n2 * r.n, n1 * b.n)), np.eye(n2 * r.n)])
    Dev_x = Sx - np.kron(one1, np.eye(b.n)) @ Ex
    Dev_y = Sy - np.kron(one2, np.eye(r.n)) @ Ey
    A_Z = np.vstack([
        np.kron(np.eye(n1), b.A) @ Sx + np.kron(one1, b.A_mean) @ Ex
        + np.kron(one1, b.coupling) @ Ey,
        np.kron(np.eye(n2), r.A) @ Sy + np.kron(one2, r.A_mean) @ Ey
        + np.kron(one2, r.coupling) @ Ex,
    ])  # fmt: skip
    B_u = np.vstack([np.kron(np.eye(n1), b.B), np.zeros((n2 * r.n, n1 * b.p))])
    B_v = np.vstack([np.zeros((n1 * b.n, n2 * r.p)), np.kron(np.eye(n2), r.B)])
    W_Z = scipy.linalg.block_diag(np.kron(np.eye(n1), b.noise), np.kron(np.eye(n2), r.noise))
    mu = np.concatenate([np.tile(b.mean0, n1), np.tile(r.mean0, n2)])
    Sig = scipy.linalg.block_diag(np.kron(np.eye(n1), b.cov0), np.kron(np.eye(n2), r.cov0))
    assert A_Z.shape == (N, N)
    return dict(Pi=Pi, Dx=Dev_x, Dy=Dev_y, A=A_Z, Bu=B_u, Bv=B_v, W=W_Z, mu=mu, Sig=Sig, Sx=Sx,
                Sy=Sy, n1=n1, n2=n2)  # fmt: skip


def feedback(game: LQGame, J: dict, s: LinearStrategy, t: int, team: str) -> np.ndarray:
    """The joint feedback ``U = Kz Z`` of a team's linear strategy at ``t``."""
    K, L = s.at(t)
    n = J["n1"] if team == "blue" else J["n2"]
    Dev = J["Dx"] if team == "blue" else J["Dy"]
    return np.kron(np.eye(n), K) @ Dev + np.kron(np.ones((n, 1)), L) @ J["Pi"]


def stage_form(game: LQGame, J: dict, Ku: np.ndarray, Kv: np.ndarray, terminal: bool
               ) -> np.ndarray:  # fmt: skip
    """Blue's reward as ``Z'Omega Z`` given the joint feedbacks."""
    b, r, n1, n2 = game.blue, game.red, J["n1"], J["n2"]
    Qx, Qy = (b.QT, r.QT) if terminal else (b.Q, r.Q)
    M = game.MT if terminal else game.M
    Om = (-J["Sx"].T @ np.kron(np.eye(n1), Qx) @ J["Sx"] / n1
          + J["Sy"].T @ np.kron(np.eye(n2), Qy) @ J["Sy"] / n2 + J["Pi"].T @ M @ J["Pi"])
    if not terminal:
        Om = (Om - Ku.T @ np.kron(np.eye(n1), b.R) @ Ku / n1
              + Kv.T @ np.kron(np.eye(n2), r.R) @ Kv / n2)
    return Om


def joint_gaussian_return(game: LQGame, blue: LinearStrategy, red: LinearStrategy, n1: int,
                          n2: int, steps: int | None = None) -> float:  # fmt: skip
    J = joint_system(game, n1, n2)
    mu, Sig, g = J["mu"], J["Sig"], game.discount
    T = game.horizon if steps is None else steps
    assert T is not None
    total, disc = 0.0, 1.0
    for t in range(T):
        Ku, Kv = feedback(game, J, blue, t, "blue"), feedback(game, J, red, t, "red")
        Om = stage_form(game, J, Ku, Kv, False)
        total += disc * (mu @ Om @ mu + np.trace(Om @ Sig))
        Acl = J["A"] + J["Bu"] @ Ku + J["Bv"] @ Kv
        mu, Sig = Acl @ mu, Acl @ Sig @ Acl.T + J["W"]
        disc *= g
    if steps is None:
        Om = stage_form(game, J, np.zeros(0), np.zeros(0), True)
        total += disc * (mu @ Om @ mu + np.trace(Om @ Sig))
    return float(total)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("n1,n2", [(1, 1), (2, 3), (4, 2)])
def test_exact_return_matches_joint_gaussian(seed: int, n1: int, n2: int) -> None:
    game = random_game(200 + seed, horizon=5, discount=[1.0, 0.8][seed % 2])
    sol = solve(game)
    rng = np.random.default_rng(seed)
    # Mean-field strategies, and arbitrary time-varying linear ones.
    other_b = LinearStrategy(rng.normal(size=sol.blue.K.shape) * 0.3,
                             rng.normal(size=sol.blue.L.shape) * 0.3)  # fmt: skip
    for blue, red in ((sol.blue, sol.red), (other_b, sol.red)):
        assert close(exact_return(game, blue, red, n1, n2),
                     joint_gaussian_return(game, blue, red, n1, n2))  # fmt: skip


def test_moments_match_joint_gaussian() -> None:
    """The empirical mean's law and the average deviation second moment, against the joint
    Gaussian: ``m = Pi Z``, ``D = (1/N) sum_i`` of the diagonal blocks of ``Dev Sigma_Z Dev'``
    (``E dx_i = 0``: every agent starts with the same mean and moves by the same law)."""
    game = random_game(250, horizon=4, discount=0.9)
    sol = solve(game)
    n1, n2 = 3, 2
    mom = moments(game, sol.blue, sol.red, n1, n2)
    J = joint_system(game, n1, n2)
    mu, Sig = J["mu"], J["Sig"]
    b = game.blue
    for t in range(5):
        assert np.allclose(mom.mean[t], J["Pi"] @ mu, atol=1e-12)
        assert np.allclose(mom.mean_cov[t], J["Pi"] @ Sig @ J["Pi"].T, atol=1e-12)
        Dz = J["Dx"] @ Sig @ J["Dx"].T
        D = sum(Dz[i * b.n:(i + 1) * b.n, i * b.n:(i + 1) * b.n] for i in range(n1)) / n1
        assert np.allclose(mom.dev_blue[t], D, atol=1e-12)
        if t < 4:
            Acl = (J["A"] + J["Bu"] @ feedback(game, J, sol.blue, t, "blue")
                   + J["Bv"] @ feedback(game, J, sol.red, t, "red"))  # fmt: skip
            mu, Sig = Acl @ mu, Acl @ Sig @ Acl.T + J["W"]


def test_exact_return_discounted_matches_truncated_joint_gaussian() -> None:
    """Infinite horizon: the Lyapunov closed form against the joint propagation cut at 600
    steps (the tail is ~ g^600 = 1e-42 of the value)."""
    game = random_game(300, horizon=None, discount=0.85)
    sol = solve(game)
    assert close(exact_return(game, sol.blue, sol.red, 2, 3),
                 joint_gaussian_return(game, sol.blue, sol.red, 2, 3, steps=600))  # fmt: skip


def test_exact_return_tends_to_the_coordinator_value() -> None:
    """Every finite-N correction is a multiple of 1/N1 or 1/N2 (noise/N on the mean, (N-1)/N on
    the deviations), so |J_N - V| = O(1/N)."""
    game = load_lq((GAMES / "lq_pursuit.yaml").read_text(), "lq_pursuit.yaml")
    sol = solve(game)
    gaps = [abs(exact_return(game, sol.blue, sol.red, N, N) - sol.value) for N in (10, 100, 1000)]
    assert gaps[0] > 0 and 9 < gaps[0] / gaps[1] < 11 and 9 < gaps[1] / gaps[2] < 11
    assert close(exact_return(game, sol.blue, sol.red, 10**6, 10**6), sol.value, 1e-5)


# ---------------------------------------------------------------------------------------------
# Monte Carlo


@pytest.mark.parametrize("horizon", [4, None])
def test_monte_carlo_within_four_standard_errors(horizon: int | None) -> None:
    game = random_game(400, horizon=horizon, discount=0.7)
    sol = solve(game)
    mc = monte_carlo(game, sol.blue, sol.red, 3, 2, episodes=4000, seed=5)
    exact = exact_return(game, sol.blue, sol.red, 3, 2)
    assert mc.stderr > 0 and abs(mc.mean - exact) <= 4 * mc.stderr
    again = monte_carlo(game, sol.blue, sol.red, 3, 2, episodes=4000, seed=5)
    assert again.mean == mc.mean  # seeded


# ---------------------------------------------------------------------------------------------
# Best responses: the decomposition against one LQR on the joint state


def joint_best_response(game: LQGame, team: str, opp: LinearStrategy, n1: int, n2: int
                        ) -> tuple[float, list[np.ndarray]]:  # fmt: skip
    """The responder's optimal Blue objective and joint feedback gains by an LQR on ``Z`` with
    the responder's controls of all its agents (maximize for Blue, minimize for Red)."""
    J = joint_system(game, n1, n2)
    g, T = game.discount, game.horizon
    assert T is not None
    sign = 1.0 if team == "blue" else -1.0
    Bc = J["Bu"] if team == "blue" else J["Bv"]
    Bo = J["Bv"] if team == "blue" else J["Bu"]
    me = game.blue if team == "blue" else game.red
    n_me = n1 if team == "blue" else n2
    Rc = np.kron(np.eye(n_me), me.R) / n_me  # the responder's control cost, its own sign
    P = sign * stage_form(game, J, np.zeros(0), np.zeros(0), True)
    c, gains = 0.0, []
    for t in range(T - 1, -1, -1):
        Ko = feedback(game, J, opp, t, "red" if team == "blue" else "blue")
        zero = np.zeros((Bc.shape[1], Bc.shape[0]))
        Ku, Kv = (zero, Ko) if team == "blue" else (Ko, zero)
        # Stage with the responder's own control cost removed (zero gain), added back via Rc.
        Om = sign * stage_form(game, J, Ku, Kv, False)
        Ao = J["A"] + Bo @ Ko
        c = g * (np.trace(P @ J["W"]) + c)
        Lam = Rc - g * Bc.T @ P @ Bc
        assert (np.linalg.eigvalsh(Lam) > 0).all()
        Kc = np.linalg.solve(Lam, g * Bc.T @ P @ Ao)
        P = Om + g * Ao.T @ P @ Ao + g * Ao.T @ P @ Bc @ Kc
        gains.append(Kc)
    v = J["mu"] @ P @ J["mu"] + np.trace(P @ J["Sig"]) + c
    return float(sign * v), gains[::-1]


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("team", ["blue", "red"])
@pytest.mark.parametrize("n1,n2", [(1, 2), (3, 2)])
def test_best_responses_agree(seed: int, team: str, n1: int, n2: int) -> None:
    game = random_game(500 + seed, horizon=5, discount=[1.0, 0.9, 0.95][seed])
    sol = solve(game)
    rng = np.random.default_rng(seed)
    mf_opp = sol.red if team == "blue" else sol.blue
    # Small perturbations: large ones can make the responder's problem unbounded (refused).
    perturbed = LinearStrategy(mf_opp.K + 0.3 * rng.normal(size=mf_opp.K.shape),
                               mf_opp.L + 0.05 * rng.normal(size=mf_opp.L.shape))  # fmt: skip
    for opp in (mf_opp, perturbed):
        br = best_response(game, team, opp, n1, n2)
        ref, gains = joint_best_response(game, team, opp, n1, n2)
        assert close(br.value, ref)
        J = joint_system(game, n1, n2)
        for t in range(5):
            assert np.allclose(feedback(game, J, br.strategy, t, team), gains[t], atol=1e-9)
        # The best response's value is its strategy's exact return, and beats the mean-field
        # strategy of the responder against the same opponent (Blue: >=, Red: <=).
        pair = (br.strategy, opp) if team == "blue" else (opp, br.strategy)
        assert close(exact_return(game, *pair, n1, n2), br.value)
        mf_pair = (sol.blue, opp) if team == "blue" else (opp, sol.red)
        mf = exact_return(game, *mf_pair, n1, n2)
        tol = 1e-9 * (1 + abs(mf))
        assert (br.value >= mf - tol) if team == "blue" else (br.value <= mf + tol)
        if opp is perturbed:  # a strictly better answer exists to a non-equilibrium opponent
            assert abs(br.value - mf) > 1e-6


def test_best_response_to_mean_field_is_the_mean_field_strategy() -> None:
    """Against the other team's mean-field strategy, the centralized best response's value is
    the mean-field strategies' exact return for every N (certainty equivalence: noise/N only
    shifts constants), and both tend to the coordinator value."""
    game = load_lq((GAMES / "lq_pursuit.yaml").read_text(), "lq_pursuit.yaml")
    sol = solve(game)
    for N in (1, 2, 50, 10**6):
        mf = exact_return(game, sol.blue, sol.red, N, N)
        assert close(best_response(game, "blue", sol.red, N, N).value, mf)
        assert close(best_response(game, "red", sol.blue, N, N).value, mf)
    assert close(best_response(game, "blue", sol.red, 10**6, 10**6).value, sol.value, 1e-5)


def test_discounted_best_response() -> None:
    game = random_game(600, horizon=None, discount=0.8)
    sol = solve(game)
    opp = LinearStrategy(sol.red.K, sol.red.L + 0.03, True)
    br = best_response(game, "blue", opp, 2, 3)
    assert close(exact_return(game, br.strategy, opp, 2, 3), br.value)
    assert br.value > exact_return(game, sol.blue, opp, 2, 3) + 1e-6


# ---------------------------------------------------------------------------------------------
# Refusals


def _saddle_free(terminal: list[list[float]]) -> LQGame:
    one = {"A": [[1.0]], "B": [[1.0]], "initial": {"mean": [1.0]}, "state_cost": [[0.0]],
           "control_cost": [[1.0]]}  # fmt: skip
    return make_game(dict(one), dict(one), 3, terminal_mean_reward=terminal)


def test_no_saddle_point_is_refused() -> None:
    # Blue is rewarded 5 xbar^2 at T: at t = 2 the stage is -u^2 + 5 (.. + u)^2, convex in u.
    with pytest.raises(GameError, match=r"at t = 2: no saddle point.*Blue.*eigenvalue .* is 4"):
        solve(_saddle_free([[5.0, 0.0], [0.0, 0.0]]))
    with pytest.raises(GameError, match=r"at t = 2: no saddle point.*Red.*eigenvalue .* is -2"):
        solve(_saddle_free([[0.0, 0.0], [0.0, -3.0]]))
    # c (x + u)^2 - u^2 has max c/(1-c) x^2: 0.2 -> 0.25 -> 1/3 -> 1/2, concave at each step.
    ok = _saddle_free([[0.2, 0.0], [0.0, -0.2]])
    assert math.isfinite(solve(ok).value)


BASE = """\
name: lq
horizon: 3
rho: 0.5
linear_quadratic:
  blue:
    A: [[1.0, 0.1], [0.0, 1.0]]
    B: [[0.0], [1.0]]
    noise: [[0.1, 0.0], [0.0, 0.1]]
    initial: {mean: [1.0, 0.0], covariance: [[0.1, 0.0], [0.0, 0.1]]}
    state_cost: [[1.0, 0.0], [0.0, 1.0]]
    control_cost: [[1.0]]
  red:
    A: [[0.9]]
    B: [[1.0]]
    coupling: [[0.1, 0.0]]
    initial: {mean: [0.5]}
    state_cost: [[1.0]]
    control_cost: [[2.0]]
"""


def test_valid_file_loads() -> None:
    assert is_lq(BASE) and not is_lq("name: x\nblue: {}\n") and not is_lq("linear_quadratic: [")
    game = load_lq(BASE, "g.yaml")
    assert game.d == 3 and game.red.coupling.shape == (1, 2) and game.blue.coupling.shape == (2, 1)
    assert np.array_equal(game.blue.QT, game.blue.Q) and game.horizon == 3


@pytest.mark.parametrize("old,new,line", [
    ("    noise: [[0.1, 0.0], [0.0, 0.1]]", "    noise: [[0.1, 0.2], [0.0, 0.1]]",
     "g.yaml:8: linear_quadratic.blue.noise: should be symmetric"),
    ("    state_cost: [[1.0, 0.0], [0.0, 1.0]]", "    state_cost: [[1.0, 0.0], [0.0, -1.0]]",
     "g.yaml:10: linear_quadratic.blue.state_cost: should be positive semidefinite (smallest "
     "eigenvalue -1)"),
    ("    control_cost: [[2.0]]", "    control_cost: [[0.0]]",
     "g.yaml:18: linear_quadratic.red.control_cost: should be positive definite"),
    ("    B: [[0.0], [1.0]]", "    B: [[0.0], [1.0], [2.0]]",
     "g.yaml:7: linear_quadratic.blue.B: should be 2 x 1"),
    ("    coupling: [[0.1, 0.0]]", "    coupling: [[0.1]]",
     "g.yaml:15: linear_quadratic.red.coupling: should be 1 x 2"),
    ("    A: [[0.9]]", "    A: [[0.9, true]]",
     "g.yaml:13: linear_quadratic.red.A[0][1]: should be a finite number"),
    ("    initial: {mean: [0.5]}", "    initial: {mean: [0.5, 1.0]}",
     "g.yaml:16: linear_quadratic.red.initial.mean: should have 1 entries"),
    ("    initial: {mean: [0.5]}", "    inital: {mean: [0.5]}",
     "g.yaml:16: linear_quadratic.red.inital: unknown key; did you mean initial?"),
    ("horizon: 3", "horizon: infinite",
     "g.yaml:2: horizon: an infinite horizon needs 'discount: gamma'"),
    ("rho: 0.5", "rho: 1.5", "g.yaml:3: rho: should be a number in (0, 1)"),
])  # fmt: skip
def test_validation_names_the_key_path(old: str, new: str, line: str) -> None:
    assert old in BASE
    with pytest.raises(GameError) as e:
        load_lq(BASE.replace(old, new), "g.yaml")
    assert e.value.problems[0].startswith(line), e.value.problems
    assert len(e.value.problems) == 1, e.value.problems


def test_terminal_terms_are_refused_without_a_deadline() -> None:
    text = BASE.replace("horizon: 3\n", "horizon: infinite\ndiscount: 0.9\n").replace(
        "    control_cost: [[1.0]]\n",
        "    control_cost: [[1.0]]\n    terminal_cost: [[1.0, 0.0], [0.0, 1.0]]\n")
    with pytest.raises(GameError) as e:
        load_lq(text, "g.yaml")
    assert e.value.problems == [
        "g.yaml:13: linear_quadratic.blue.terminal_cost: a terminal term, but horizon: infinite "
        "has no terminal time"
    ]
    game = load_lq(text.replace("    terminal_cost: [[1.0, 0.0], [0.0, 1.0]]\n", ""), "g.yaml")
    assert game.infinite and game.discount == 0.9


def test_several_problems_one_line_each() -> None:
    text = BASE.replace("control_cost: [[1.0]]", "control_cost: [[-1.0]]").replace(
        "    A: [[0.9]]\n", "")
    with pytest.raises(GameError) as e:
        load_lq(text, "g.yaml")
    assert e.value.problems == [
        "g.yaml:11: linear_quadratic.blue.control_cost: should be positive definite (smallest "
        "eigenvalue -1, needs > 1e-09 * (1 + max|entry|))",
        "g.yaml:12: linear_quadratic.red.A: required key is missing",
    ]


def test_broken_a_still_checks_the_other_matrices() -> None:
    """With A not square, n is unknown: the other matrices are still checked, not crashed on."""
    text = BASE.replace("    A: [[1.0, 0.1], [0.0, 1.0]]", "    A: [[1.0, 0.1]]").replace(
        "    noise: [[0.1, 0.0], [0.0, 0.1]]", "    noise: [[0.1, 0.0]]")
    with pytest.raises(GameError) as e:
        load_lq(text, "g.yaml")
    assert e.value.problems == [
        "g.yaml:6: linear_quadratic.blue.A: should be square (got 1 x 2)",
        "g.yaml:8: linear_quadratic.blue.noise: should be square (got 1 x 2)",
    ]


def test_game_built_from_arrays_names_key_paths() -> None:
    with pytest.raises(GameError) as e:
        make_game({"A": [[1.0]], "B": [[1.0]], "initial": {"mean": [0.0]},
                   "state_cost": [[1.0]], "control_cost": [[1.0, 0.0]]},
                  {"A": [[1.0]], "B": [[1.0]], "initial": {"mean": [0.0]},
                   "state_cost": [[1.0]], "control_cost": [[1.0]]}, 3)  # fmt: skip
    assert e.value.problems == [
        "linear_quadratic.blue.control_cost: should be 1 x 1 (p x p, p the columns of B; got "
        "1 x 2)"
    ]


def test_strategy_and_count_misuse_is_a_user_error() -> None:
    game = load_lq(BASE, "g.yaml")
    sol = solve(game)
    with pytest.raises(UserError, match="--n1: should be an integer >= 1"):
        exact_return(game, sol.blue, sol.red, 0, 2)
    with pytest.raises(UserError, match="--blue: gains of shapes"):
        exact_return(game, sol.red, sol.red, 2, 2)


# ---------------------------------------------------------------------------------------------
# The example


def test_example_game_loads_and_solves() -> None:
    path = GAMES / "lq_pursuit.yaml"
    text = path.read_text()
    assert is_lq(text)
    game = load_lq(text, str(path))
    sol = solve(game)
    T = game.horizon
    assert T == 30 and sol.P.shape == (31, 4, 4) and sol.blue.K.shape == (30, 2, 2)
    assert sol.blue.L.shape == (30, 2, 4) and sol.red.L.shape == (30, 2, 4)
    assert math.isfinite(sol.value) and sol.value < 0
    # Pursuit: Blue's mean control moves xbar towards ybar, Red's ybar away from xbar.
    assert sol.blue.L[0][0, 2] > 0 and sol.red.L[0][0, 0] < 0
