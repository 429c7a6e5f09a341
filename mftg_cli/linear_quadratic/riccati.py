"""The coordinator game of an LQ mean-field team game in closed form: Riccati recursions.

Shapes and symbols as in :mod:`.model` (``n1, p1`` Blue's state and control dimensions, ``n2, p2``
Red's, ``d = n1 + n2``, mean state ``m = (xbar, ybar)``).

Derivation (Arabneydi and Mahajan 2015 for the mean/deviation split; Basar and Olsder, ch. 6,
for the feedback saddle point of a zero-sum LQ game):

1. **The reward splits exactly.** With deviations ``dx_i = x_i - xbar`` (so ``avg_i dx_i = 0``),
   ``avg_i x_i'Q x_i = xbar'Q xbar + avg_i dx_i'Q dx_i`` and likewise for controls with
   ``du_i = u_i - ubar``. Hence ``r_t = [m'S m - ubar'R1 ubar + vbar'R2 vbar]
   - avg_i [dx_i'Q1 dx_i + du_i'R1 du_i] + avg_j [dy_j'Q2 dy_j + dv_j'R2 dv_j]`` with
   ``S = M + diag(-Q1, Q2)`` (:meth:`LQGame.mean_costs`), and ``S_T`` at ``T``.
2. **The dynamics split too.** Averaging the agents' law, ``m' = F m + G1 ubar + G2 vbar`` plus the
   averaged noise, which vanishes in the infinite-population limit (:meth:`LQGame.mean_dynamics`).
   Subtracting, ``dx_i' = A1 dx_i + B1 du_i + w_i`` (the mean terms ``A_mean xbar`` and
   ``C ybar`` are common to all agents and cancel); the deviations of both teams are driven by
   their own noise only and never by the means or the other team.
3. **So the coordinator game is a zero-sum LQ game on the mean plus one LQR per team.** The mean
   part depends only on ``(m, ubar, vbar)``; Blue's deviation part only on Blue's deviation
   policy, entering Blue's reward with a minus sign, so Blue minimizes its own deviation cost (a
   standard LQR with ``Q1, R1, Q1T``, noise ``W1``) and Red, who minimizes Blue's reward in which
   its deviation cost enters with a plus sign, also minimizes its own.
4. **Mean game, backward.** With ``V_{t+1}(m) = m'P_{t+1} m``, the stage to be max-min-ed is
   ``q(m, w) = m'(S + g F'PF) m + 2g m'F'P Gc w + w' Lam w``, ``w = (ubar, vbar)``,
   ``Gc = [G1 G2]``, ``Lam = diag(-R1, R2) + g Gc'P Gc``, ``g`` the discount. It has a (unique)
   saddle point for every ``m`` iff it is strictly concave in ``ubar`` and strictly convex in
   ``vbar``: ``Lam_uu = -R1 + g G1'P G1`` negative definite and ``Lam_vv = R2 + g G2'P G2``
   positive definite (then ``Lam`` is invertible: it is congruent to ``diag(Lam_uu, Lam_vv -
   Lam_vu Lam_uu^-1 Lam_uv)``, both blocks definite). Otherwise one side's payoff is unbounded
   and the game has no value; we refuse. The saddle point solves ``Lam w = -g Gc'P F m``:
   ``(L; H) = -Lam^-1 g Gc'P F`` and ``P_t = S + g F'PF + g F'P Gc (L; H)`` (substituting,
   ``w'Lam w + 2 g m'F'PGc w = -g^2 m'F'PGc Lam^-1 Gc'PF m``). ``P_T = S_T``.
5. **Deviation LQR, backward** (minimizing ``sum_t g^t E[dx'Q dx + du'R du] + g^T E dx'Q_T dx``):
   ``K_t = -(R + g B'P B)^-1 g B'P A``, ``P_t = Q + g A'P A + g A'P B K_t``, ``P_T = Q_T``, and
   the noise constant ``c_t = g (tr(P_{t+1} W) + c_{t+1})``, ``c_T = 0``: the cost to go of a
   deviation distribution of covariance ``D`` is ``tr(P_t D) + c_t`` (the mean of ``dx`` is 0).
6. **Value.** ``V = m0'P_0 m0 - (tr(P1_0 Sigma1) + c1_0) + (tr(P2_0 Sigma2) + c2_0)`` at the
   initial means ``m0`` and covariances ``Sigma1, Sigma2``; the mean-field strategies are
   ``u_i = K_t dx_i + L_t m`` and ``v_j = G_t dy_j + H_t m`` (``G_t``: Red's deviation gain).
   The saddle point is a feedback saddle point of the coordinator game, so its lower and upper
   values coincide.
7. **Infinite horizon** (``g < 1``): the same one-step maps iterated from ``P = 0`` (the
   horizon-k games) to a fixed point: ``|P_{k+1} - P_k|_max <= tol * (1 + |P_k|_max)``; the
   residual of the returned matrices is stated; the noise constants are ``c = g tr(P W)/(1-g)``.
   The saddle conditions are checked at every iterate.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import GameError
from .model import Array, LQGame, LQTeam

#: Stop of the infinite-horizon iterations: ``|P_{k+1} - P_k|_max <= TOL * (1 + |P_k|_max)``.
FIXED_POINT_TOL = 1e-12
#: Most iterations before an infinite-horizon recursion is refused as not converging.
MAX_ITERATIONS = 200_000
#: Strictness of the saddle conditions: an eigenvalue must be beyond ``SADDLE_TOL * scale`` of 0
#: (``scale``: the norms of the two terms), so that rounding cannot pass a singular stage.
SADDLE_TOL = 1e-12
#: Matrices beyond this magnitude mean the recursion diverges (the values are unbounded).
DIVERGED = 1e150


@dataclass(frozen=True)
class LinearStrategy:
    """One team's linear feedback strategy ``u_i = K_t (x_i - xbar) + L_t m``.

    ``K: (T, p, n)``, ``L: (T, p, d)`` for a finite horizon; ``(1, p, n)``, ``(1, p, d)`` when
    ``stationary`` (the same gains at every ``t``). ``xbar``, ``m`` are the empirical means with
    finitely many agents."""

    K: Array
    L: Array
    stationary: bool = False

    def at(self, t: int) -> tuple[Array, Array]:
        """``(K_t, L_t)``."""
        i = 0 if self.stationary else t
        return self.K[i], self.L[i]

    @staticmethod
    def zero(team: LQTeam, d: int, horizon: int | None) -> LinearStrategy:
        """The strategy ``u = 0``."""
        steps = 1 if horizon is None else horizon
        return LinearStrategy(
            np.zeros((steps, team.p, team.n)), np.zeros((steps, team.p, d)), horizon is None
        )


@dataclass(frozen=True)
class LQSolution:
    """The coordinator game's feedback saddle point: the mean-field strategies ``blue`` (``K``,
    ``L``) and ``red`` (Red's ``G`` as ``K``, ``H`` as ``L``), :class:`LinearStrategy` each;

    ``P: (T+1, d, d)`` (mean game, ``V_t(m) = m'P_t m``); ``P1: (T+1, n1, n1)``, ``c1: (T+1,)``
    (Blue's deviation cost to go ``tr(P1_t D) + c1_t``), ``P2``, ``c2`` Red's; with an infinite
    horizon every one of them has a leading axis of length 1 (stationary). ``value`` is Blue's
    expected objective at the initial means and covariances (``lower_value == upper_value``);
    ``mean_value`` its mean part ``m0'P_0 m0``. ``residual``/``iterations``: the infinite-horizon
    fixed points' relative residual ``|T(P) - P|_max / (1 + |P|_max)`` (largest of the three) and
    iteration count (None for a finite horizon); ``game``: the game solved."""

    value: float
    mean_value: float
    blue: LinearStrategy
    red: LinearStrategy
    P: Array
    P1: Array
    c1: Array
    P2: Array
    c2: Array
    residual: float | None = None
    iterations: int | None = None
    #: the game solved (its text embedded in a results file; the API pairs games and solutions
    #: by it)
    game: LQGame | None = field(default=None, repr=False, compare=False)

    def __repr__(self) -> str:
        name = "?" if self.game is None else self.game.name
        kind = "stationary" if self.blue.stationary else f"T={self.blue.K.shape[0]}"
        return f"<LQSolution {name} {kind}: value {self.value:.6g}>"

    @property
    def lower_value(self) -> float:
        return self.value

    @property
    def upper_value(self) -> float:
        return self.value


def _sym(a: Array) -> Array:
    return 0.5 * (a + a.T)


def _solve(a: Array, b: Array) -> Array:
    """``a^-1 b`` for a symmetric definite (or, for the saddle, invertible) ``a``."""
    return np.asarray(np.linalg.solve(_sym(a), b), dtype=np.float64)


def saddle_step(
    P: Array, S: Array, F: Array, G1: Array, G2: Array, R1: Array, R2: Array, g: float,
    where: str,
) -> tuple[Array, Array, Array]:
    """One backward step of the mean game (item 4 of the module docstring): ``P_{t+1} -> (P_t,
    L_t, H_t)``; ``P, S, F: (d, d)``, ``L: (p1, d)``, ``H: (p2, d)``. ``where`` (the file and
    the step) starts the refusal when a saddle condition fails."""
    p1 = G1.shape[1]
    Guu = g * G1.T @ P @ G1
    Gvv = g * G2.T @ P @ G2
    hi = float(np.linalg.eigvalsh(_sym(Guu - R1))[-1])
    if not hi < -SADDLE_TOL * (np.abs(R1).max() + np.abs(Guu).max()):
        raise GameError(
            f"{where}: no saddle point: the mean game is not strictly concave in Blue's mean "
            f"control (largest eigenvalue of -R1 + gamma B1'P B1 is {hi:.6g}, needs < 0), so "
            "the values are unbounded"
        )
    lo = float(np.linalg.eigvalsh(_sym(R2 + Gvv))[0])
    if not lo > SADDLE_TOL * (np.abs(R2).max() + np.abs(Gvv).max()):
        raise GameError(
            f"{where}: no saddle point: the mean game is not strictly convex in Red's mean "
            f"control (smallest eigenvalue of R2 + gamma B2'P B2 is {lo:.6g}, needs > 0), so "
            "the values are unbounded"
        )
    Gc = np.hstack([G1, G2])
    Lam = g * Gc.T @ P @ Gc
    Lam[:p1, :p1] -= R1
    Lam[p1:, p1:] += R2
    PF = P @ F
    W = -_solve(Lam, g * Gc.T @ PF)  # (p1 + p2, d): rows (L; H)
    Pn = _sym(S + g * F.T @ PF + g * PF.T @ Gc @ W)
    return Pn, W[:p1], W[p1:]


def lqr_step(P: Array, Q: Array, A: Array, B: Array, R: Array, g: float) -> tuple[Array, Array]:
    """One backward step of a minimizing LQR (item 5): ``P_{t+1} -> (P_t, K_t)``,
    ``K_t = -(R + g B'PB)^-1 g B'P A``; ``P, Q, A: (n, n)``, ``B: (n, p)``, ``K: (p, n)``."""
    PA = P @ A
    K = -_solve(R + g * B.T @ P @ B, g * B.T @ PA)
    return _sym(Q + g * A.T @ PA + g * PA.T @ B @ K), K


def _converged(P: Array, Pn: Array) -> float:
    return float(np.abs(Pn - P).max() / (1.0 + np.abs(P).max()))


def _fixed_point(step: Callable[[int, Array], Array], n: int, what: str, path: str
                 ) -> tuple[Array, int]:  # fmt: skip
    """``P_k = step(k, P_{k-1})`` from ``P_0 = 0: (n, n)`` until two iterates are within
    :data:`FIXED_POINT_TOL` (:func:`_converged`): the last iterate and ``k``. A non-finite
    iterate, or none converged in :data:`MAX_ITERATIONS`, is a GameError naming ``what``."""
    Pk = np.zeros((n, n))
    for k in range(1, MAX_ITERATIONS + 1):
        Pn = step(k, Pk)
        _check_finite(Pn, what, path)
        done = _converged(Pk, Pn) <= FIXED_POINT_TOL
        Pk = Pn
        if done:
            return Pk, k
    raise GameError(f"{path}: linear_quadratic: {what} did not converge in {MAX_ITERATIONS} "
                    "iterations")


def _check_finite(P: Array, what: str, path: str) -> None:
    if not np.all(np.isfinite(P)) or np.abs(P).max() > DIVERGED:
        raise GameError(f"{path}: linear_quadratic: {what} diverges (the values are unbounded)")


def deviation_lqr(team: LQTeam, horizon: int | None, g: float, path: str = "<game>",
                  name: str = "blue") -> tuple[Array, Array, Array, float | None, int]:
    """The team's deviation LQR (item 5): ``(P: (T+1, n, n), c: (T+1,), K: (T, p, n), residual,
    iterations)``; stationary (leading axis 1) for an infinite horizon."""
    A, B, Q, R, W = team.A, team.B, team.Q, team.R, team.noise
    if horizon is not None:
        T = horizon
        P = np.empty((T + 1, team.n, team.n))
        K = np.empty((T, team.p, team.n))
        c = np.zeros(T + 1)
        P[T] = team.QT
        for t in range(T - 1, -1, -1):
            P[t], K[t] = lqr_step(P[t + 1], Q, A, B, R, g)
            c[t] = g * (float(np.trace(P[t + 1] @ W)) + c[t + 1])
        _check_finite(P[0], f"{name}'s deviation Riccati recursion", path)
        return P, c, K, None, T
    Pk, k = _fixed_point(lambda k, P: lqr_step(P, Q, A, B, R, g)[0], team.n,
                         f"{name}'s deviation Riccati iteration", path)  # fmt: skip
    Pr, Kk = lqr_step(Pk, Q, A, B, R, g)
    res = _converged(Pk, Pr)
    c_inf = g * float(np.trace(Pk @ W)) / (1.0 - g)  # c = g (tr(P W) + c)
    return Pk[None], np.array([c_inf]), Kk[None], res, k


def solve(game: LQGame) -> LQSolution:
    """The coordinator game's feedback saddle point (module docstring). Refuses (GameError
    naming ``t`` and the eigenvalue) a game whose mean game has no saddle point."""
    F, G1, G2 = game.mean_dynamics()
    S, ST = game.mean_costs()
    g, R1, R2 = game.discount, game.blue.R, game.red.R
    d, path = game.d, game.path
    T = game.horizon
    P1, c1, K, res1, it1 = deviation_lqr(game.blue, T, g, path, "blue")
    P2, c2, G, res2, it2 = deviation_lqr(game.red, T, g, path, "red")
    if T is not None:
        P = np.empty((T + 1, d, d))
        L = np.empty((T, game.blue.p, d))
        H = np.empty((T, game.red.p, d))
        P[T] = ST
        for t in range(T - 1, -1, -1):
            P[t], L[t], H[t] = saddle_step(P[t + 1], S, F, G1, G2, R1, R2, g,
                                           f"{path}: linear_quadratic: at t = {t}")  # fmt: skip
            _check_finite(P[t], f"the mean game's Riccati recursion (at t = {t})", path)
        residual, iterations = None, None
    else:
        Pk, k = _fixed_point(
            lambda k, P: saddle_step(P, S, F, G1, G2, R1, R2, g,
                                     f"{path}: linear_quadratic: at value-iteration step {k} "
                                     f"(the horizon-{k} game)")[0],
            d, "the mean game's Riccati iteration", path,
        )  # fmt: skip
        Pr, Lk, Hk = saddle_step(Pk, S, F, G1, G2, R1, R2, g,
                                 f"{path}: linear_quadratic: at the fixed point")
        P, L, H = Pk[None], Lk[None], Hk[None]
        residual = max(_converged(Pk, Pr), res1 or 0.0, res2 or 0.0)
        iterations = max(k, it1, it2)
    m0 = np.concatenate([game.blue.mean0, game.red.mean0])
    mean_value = float(m0 @ P[0] @ m0)
    value = (
        mean_value
        - (float(np.trace(P1[0] @ game.blue.cov0)) + float(c1[0]))
        + (float(np.trace(P2[0] @ game.red.cov0)) + float(c2[0]))
    )
    stationary = T is None
    return LQSolution(
        value=value, mean_value=mean_value,
        blue=LinearStrategy(K, L, stationary), red=LinearStrategy(G, H, stationary),
        P=P, P1=P1, c1=c1, P2=P2, c2=c2, residual=residual, iterations=iterations, game=game,
    )  # fmt: skip
