"""Exact returns and exact best responses with N1 Blue and N2 Red agents, for any N.

Shapes and symbols as in :mod:`.model`; strategies are :class:`LinearStrategy` (``u_i = K_t
(x_i - xbar) + L_t m`` with the *empirical* means). Cost: O(T d^3), independent of N.

Derivation. With ``N`` agents of a team (Blue shown), the empirical mean follows
``xbar' = (A + A_mean) xbar + B ubar + C ybar + wbar`` exactly, ``wbar = avg_i w_i ~ N(0, W/N)``,
and ``ubar = L m`` (the deviation terms ``K dx_i`` average to 0). The deviations follow
``dx_i' = (A + B K) dx_i + (w_i - wbar)``. Define ``D = (1/N) sum_i E[dx_i dx_i']``:

- initially ``x_i`` i.i.d. ``N(mu, Sigma)``: ``Cov(xbar) = Sigma/N`` and
  ``E (1/N) sum_i dx_i dx_i' = Sigma - Sigma/N = (N-1)/N Sigma``;
- ``Cov(w_i - wbar) = W - 2W/N + W/N = (N-1)/N W`` and the noise is independent of the current
  states, so ``D' = (A + BK) D (A + BK)' + (N-1)/N W``; the mean's covariance
  ``Sigma_m' = Acl Sigma_m Acl' + diag(W1/N1, W2/N2)``, ``Acl = F + G1 L + G2 H``.

The reward splits exactly as in :mod:`.riccati` (item 1), so the expected stage reward is
``E m'(S - L'R1L + H'R2H) m - tr((Q1 + K'R1K) D1) + tr((Q2 + G'R2G) D2)``, with
``E m'X m = mu_m'X mu_m + tr(X Sigma_m)``: a forward recursion in ``(mu_m, Sigma_m, D1, D2)``.
With ``horizon: infinite`` and stationary gains, the discounted sums are quadratic forms of
discounted Lyapunov solutions ``P = X + g Acl'P Acl``: ``sum_t g^t E z_t'X z_t = mu'P mu +
tr(P Sigma_0) + g/(1-g) tr(P W)`` for ``z' = Acl z + noise(W)``.

Best response (the responder controls all its agents, seeing all their states, and the means;
the other team plays a fixed linear strategy). In the coordinates ``(xbar, dx_1..dx_N)`` the
dynamics and the reward are block-separable, so the optimal control is ``ubar`` from an LQR on the
mean (the opponent's ``H`` closes its part of the loop: ``m' = (F + G2 H) m + G1 ubar + noise``,
stage ``m'(S + H'R2H) m - ubar'R1 ubar``, maximized) and ``du_i = K dx_i`` from the team's own
deviation LQR (the same ``K`` as the mean-field strategy: certainty equivalence, the noise
``(N-1)/N W`` changes only the constants). The mean LQR maximizes ``m'S_r m - c'R_r c + g E
V(m')``: ``Lam = R_r - g G'P G`` must be positive definite (else the best response is unbounded:
refused), ``c = Lam^-1 g G'P F_o m`` and ``P_t = S_r + g F_o'P F_o + g F_o'P G Lbr_t``, with
the noise constant ``k_t = g (tr(P_{t+1} W_m) + k_{t+1})``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import GameError, UserError
from .model import Array, LQGame, LQTeam
from .riccati import (
    FIXED_POINT_TOL,
    MAX_ITERATIONS,
    SADDLE_TOL,
    LinearStrategy,
    _check_finite,
    _converged,
    _solve,
    _sym,
    deviation_lqr,
)


def _counts(n1: int | None, n2: int | None) -> None:
    """``n1, n2``: agents per team (integers >= 1), or both None: the infinite population (the
    coordinator game's limit: deterministic means, each agent's deviation of covariance
    ``Sigma`` and noise ``W``)."""
    if n1 is None and n2 is None:
        return
    for name, n in (("--n1", n1), ("--n2", n2)):
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise UserError(f"{name}: should be an integer >= 1 (got {n!r})")


def _check_strategy(game: LQGame, s: LinearStrategy, team: LQTeam, name: str) -> None:
    steps = 1 if game.horizon is None else game.horizon
    if game.horizon is None and not s.stationary:
        raise UserError(f"{name}: an infinite-horizon game needs stationary gains")
    want_k, want_l = (team.p, team.n), (team.p, game.d)
    if s.K.shape[1:] != want_k or s.L.shape[1:] != want_l or (
        not s.stationary and (s.K.shape[0] < steps or s.L.shape[0] < steps)
    ):
        raise UserError(
            f"{name}: gains of shapes {s.K.shape}, {s.L.shape}; the game needs ({steps}, "
            f"{want_k[0]}, {want_k[1]}) and ({steps}, {want_l[0]}, {want_l[1]})"
        )


def _lyapunov(Acl: Array, X: Array, g: float, what: str) -> Array:
    """``P = X + g Acl'P Acl`` (the discounted sum of ``z_t'X z_t`` along ``z' = Acl z``);
    refused when ``sqrt(g) Acl`` is not stable (the sum may diverge)."""
    rad = float(np.max(np.abs(np.linalg.eigvals(np.sqrt(g) * Acl)))) if Acl.size else 0.0
    if rad >= 1.0:
        raise UserError(
            f"{what}: the discounted return is not finite (sqrt(gamma) times the closed loop has "
            f"spectral radius {rad:.6g} >= 1)"
        )
    return _sym(scipy.linalg.solve_discrete_lyapunov(np.sqrt(g) * Acl.T, X))


def _scaled(team: LQTeam, N: int | None) -> tuple[Array, Array, Array, Array]:
    """``(Cov(xbar_0), Cov(wbar), D_0, Cov(w_i - wbar))`` for a team of ``N`` agents (None: the
    infinite population, whose mean is deterministic: ``(0, 0, Sigma, W)``)."""
    if N is None:
        z = np.zeros_like(team.cov0)
        return z, z, team.cov0, team.noise
    f = (N - 1) / N
    return team.cov0 / N, team.noise / N, f * team.cov0, f * team.noise


def deviation_cost(game: LQGame, team: LQTeam, K: Array, stationary: bool, N: int | None
                   ) -> float:  # fmt: skip
    """``E sum_t g^t avg_i (dx_i'Q dx_i + du_i'R du_i) + g^T E avg_i dx_i'Q_T dx_i`` with
    ``du_i = K_t dx_i``, ``K: (T, p, n)`` or ``(1, p, n)`` stationary; ``N`` agents (None: the
    infinite population)."""
    if N == 1:
        return 0.0  # one agent is its own mean: no deviation
    _, _, D, Wd = _scaled(team, N)
    g = game.discount
    if game.horizon is None:
        Acl = team.A + team.B @ K[0]
        P = _lyapunov(Acl, team.Q + K[0].T @ team.R @ K[0], g, "deviations")
        return float(np.trace(P @ D)) + g / (1.0 - g) * float(np.trace(P @ Wd))
    total, disc = 0.0, 1.0
    for t in range(game.horizon):
        Kt = K[0 if stationary else t]
        total += disc * float(np.trace((team.Q + Kt.T @ team.R @ Kt) @ D))
        Acl = team.A + team.B @ Kt
        D = Acl @ D @ Acl.T + Wd
        disc *= g
    return total + disc * float(np.trace(team.QT @ D))


def _mean_start(game: LQGame, n1: int | None, n2: int | None) -> tuple[Array, Array, Array]:
    """``(mu_m, Sigma_m, W_m)``: the empirical mean state's initial law and noise."""
    b, r = game.blue, game.red
    c1, w1, _, _ = _scaled(b, n1)
    c2, w2, _, _ = _scaled(r, n2)
    mu = np.concatenate([b.mean0, r.mean0])
    return mu, scipy.linalg.block_diag(c1, c2), scipy.linalg.block_diag(w1, w2)


def exact_return(game: LQGame, blue: LinearStrategy, red: LinearStrategy, n1: int | None,
                 n2: int | None) -> float:  # fmt: skip
    """Blue's expected objective with ``n1`` Blue and ``n2`` Red agents playing ``blue`` and
    ``red`` (module docstring), exact, in O(T d^3) for any ``n1, n2`` (both None: the infinite
    population, :func:`_counts`)."""
    _counts(n1, n2)
    _check_strategy(game, blue, game.blue, "--blue")
    _check_strategy(game, red, game.red, "--red")
    F, G1, G2 = game.mean_dynamics()
    S, ST = game.mean_costs()
    R1, R2, g = game.blue.R, game.red.R, game.discount
    mu, Sig, Wm = _mean_start(game, n1, n2)
    dev = -deviation_cost(game, game.blue, blue.K, blue.stationary, n1) + deviation_cost(
        game, game.red, red.K, red.stationary, n2
    )
    if game.horizon is None:
        _, L = blue.at(0)
        _, H = red.at(0)
        Acl = F + G1 @ L + G2 @ H
        P = _lyapunov(Acl, S - L.T @ R1 @ L + H.T @ R2 @ H, g, "the mean state")
        mean = float(mu @ P @ mu + np.trace(P @ Sig)) + g / (1 - g) * float(np.trace(P @ Wm))
        return mean + dev
    total, disc = 0.0, 1.0
    for t in range(game.horizon):
        _, L = blue.at(t)
        _, H = red.at(t)
        X = S - L.T @ R1 @ L + H.T @ R2 @ H
        total += disc * float(mu @ X @ mu + np.trace(X @ Sig))
        Acl = F + G1 @ L + G2 @ H
        mu, Sig = Acl @ mu, Acl @ Sig @ Acl.T + Wm
        disc *= g
    total += disc * float(mu @ ST @ mu + np.trace(ST @ Sig))
    return total + dev


@dataclass(frozen=True)
class Moments:
    """The Gaussian law of the population along an episode, ``t = 0..steps``: ``mean: (steps+1,
    d)`` and ``mean_cov: (steps+1, d, d)`` of the empirical mean state ``m_t``; ``dev_blue:
    (steps+1, n1, n1)``, ``dev_red: (steps+1, n2, n2)`` the average deviation second moments
    ``D_t = (1/N) sum_i E dx_i dx_i'``. One agent's state has mean ``mean[t]`` (its team's part)
    and covariance ``mean_cov[t]`` (its team's block) ``+ D_t`` (for figures: ellipses, bands)."""

    mean: Array
    mean_cov: Array
    dev_blue: Array
    dev_red: Array


def moments(game: LQGame, blue: LinearStrategy, red: LinearStrategy, n1: int | None,
            n2: int | None, steps: int | None = None) -> Moments:  # fmt: skip
    """:class:`Moments` with ``n1`` Blue and ``n2`` Red agents playing ``blue`` and ``red``
    (module docstring's recursions) for ``steps`` steps (default: the horizon; required for
    ``horizon: infinite``). ``n1 = n2 = None``: the infinite population (the coordinator's
    limit: deterministic means, each agent's deviation of covariance ``D_t``)."""
    _counts(n1, n2)
    _check_strategy(game, blue, game.blue, "--blue")
    _check_strategy(game, red, game.red, "--red")
    T = game.horizon if steps is None else steps
    if T is None or (game.horizon is not None and T > game.horizon) or T < 0:
        raise UserError(f"steps: should be an integer in 0..{game.horizon or 'any'} (got {T})")
    F, G1, G2 = game.mean_dynamics()
    mu, Sig, Wm = _mean_start(game, n1, n2)
    out_mu, out_sig = np.empty((T + 1, game.d)), np.empty((T + 1, game.d, game.d))
    devs = []
    for team, s, N in ((game.blue, blue, n1), (game.red, red, n2)):
        _, _, D, Wd = _scaled(team, N)
        out = np.empty((T + 1, team.n, team.n))
        out[0] = D
        for t in range(T):
            Acl = team.A + team.B @ s.at(t)[0]
            out[t + 1] = D = Acl @ D @ Acl.T + Wd
        devs.append(out)
    out_mu[0], out_sig[0] = mu, Sig
    for t in range(T):
        Acl = F + G1 @ blue.at(t)[1] + G2 @ red.at(t)[1]
        mu, Sig = Acl @ mu, Acl @ Sig @ Acl.T + Wm
        out_mu[t + 1], out_sig[t + 1] = mu, Sig
    return Moments(out_mu, out_sig, devs[0], devs[1])


@dataclass(frozen=True)
class BestResponse:
    """``value``: Blue's expected objective when ``team`` best-responds with ``n1, n2`` agents;
    ``strategy``: the best response, of the linear form (``K`` the team's deviation LQR, ``L``
    the mean LQR's gains); ``P: (T+1, d, d)`` (or ``(1, d, d)``) the mean LQR's matrices, in the
    responder's own sign (its objective, maximized)."""

    team: str
    value: float
    strategy: LinearStrategy
    P: Array


def _mean_lqr_step(P: Array, Sr: Array, Fo: Array, Gr: Array, Rr: Array, g: float, where: str
                   ) -> tuple[Array, Array]:  # fmt: skip
    """``P_{t+1} -> (P_t, Lbr_t)`` of the maximizing mean LQR (module docstring)."""
    GPG = g * Gr.T @ P @ Gr
    lo = float(np.linalg.eigvalsh(_sym(Rr - GPG))[0])
    if not lo > SADDLE_TOL * (np.abs(Rr).max() + np.abs(GPG).max()):
        raise GameError(
            f"{where}: the best response is unbounded (smallest eigenvalue of R - gamma B'P B "
            f"is {lo:.6g}, needs > 0)"
        )
    PF = P @ Fo
    Lbr = _solve(Rr - GPG, g * Gr.T @ PF)
    return _sym(Sr + g * Fo.T @ PF + g * PF.T @ Gr @ Lbr), Lbr


def best_response(game: LQGame, team: str, opponent: LinearStrategy, n1: int | None,
                  n2: int | None) -> BestResponse:  # fmt: skip
    """The exact best response of ``team`` ("blue" or "red") to the other team's ``opponent``
    strategy with ``n1`` Blue and ``n2`` Red agents, the responder seeing all its agents'
    states (module docstring); O(T d^3) for any N; both None: in the coordinator game (the
    infinite population, :func:`_counts`)."""
    if team not in ("blue", "red"):
        raise UserError(f"team: should be 'blue' or 'red' (got {team!r})")
    _counts(n1, n2)
    me, other = (game.blue, game.red) if team == "blue" else (game.red, game.blue)
    _check_strategy(game, opponent, other, "--red" if team == "blue" else "--blue")
    F, G1, G2 = game.mean_dynamics()
    S, ST = game.mean_costs()
    g = game.discount
    sign = 1.0 if team == "blue" else -1.0
    Gr, Go = (G1, G2) if team == "blue" else (G2, G1)
    Rr, Ro = me.R, other.R
    mu, Sig, Wm = _mean_start(game, n1, n2)
    where = f"{game.path}: linear_quadratic: {team}'s best response"

    def stage(t: int) -> tuple[Array, Array]:
        # The opponent's mean control o = H m enters the dynamics through Go and the reward as
        # +o'R2 o (Red) or -o'R1 o (Blue); in the responder's sign: sign * (S +- H'R H).
        _, Ho = opponent.at(t)
        return sign * (S + sign * Ho.T @ Ro @ Ho), F + Go @ Ho

    T = game.horizon
    if T is not None:
        P = np.empty((T + 1, game.d, game.d))
        Lb = np.empty((T, me.p, game.d))
        k = np.zeros(T + 1)
        P[T] = sign * ST
        for t in range(T - 1, -1, -1):
            Sr, Fo = stage(t)
            P[t], Lb[t] = _mean_lqr_step(P[t + 1], Sr, Fo, Gr, Rr, g, f"{where} at t = {t}")
            k[t] = g * (float(np.trace(P[t + 1] @ Wm)) + k[t + 1])
        _check_finite(P[0], f"{team}'s best-response Riccati recursion", game.path)
        k0 = float(k[0])
    else:
        Sr, Fo = stage(0)
        Pk = np.zeros((game.d, game.d))
        for it in range(1, MAX_ITERATIONS + 1):
            Pn, Lk = _mean_lqr_step(Pk, Sr, Fo, Gr, Rr, g, f"{where} at iteration {it}")
            _check_finite(Pn, f"{team}'s best-response Riccati iteration", game.path)
            done = _converged(Pk, Pn) <= FIXED_POINT_TOL
            Pk = Pn
            if done:
                break
        else:
            raise GameError(f"{where}: the Riccati iteration did not converge")
        Pk, Lk = _mean_lqr_step(Pk, Sr, Fo, Gr, Rr, g, where)
        P, Lb = Pk[None], Lk[None]
        k0 = g * float(np.trace(Pk @ Wm)) / (1.0 - g)
    mean = float(mu @ P[0] @ mu + np.trace(P[0] @ Sig)) + k0  # in the responder's sign
    _, _, K, _, _ = deviation_lqr(me, T, g, game.path, team)
    N_me, N_other = (n1, n2) if team == "blue" else (n2, n1)
    own = deviation_cost(game, me, K, T is None, N_me)
    theirs = deviation_cost(game, other, opponent.K, opponent.stationary, N_other)
    # Blue's objective: the mean part, minus Blue's deviation cost, plus Red's.
    value = sign * mean - sign * own + sign * theirs
    return BestResponse(team, value, LinearStrategy(K, Lb, T is None), P)


__all__ = ["BestResponse", "Moments", "best_response", "deviation_cost", "exact_return", "moments"]
