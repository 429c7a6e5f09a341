"""Monte Carlo of the N-agent linear system, vectorized over episodes and agents.

Shapes and symbols as in :mod:`.model`; per chunk of ``E`` episodes the states are ``X: (E, N1,
n1)`` and ``Y: (E, N2, n2)``. Each step draws the agents' noise, applies the strategies with the
empirical means (``u_i = K_t (x_i - xbar) + L_t m``), adds Blue's reward ``-avg_i (x_i'Q1x_i +
u_i'R1u_i) + avg_j (y_j'Q2y_j + v_j'R2v_j) + m'Mm`` and moves every agent by
``x_i' = A x_i + A_mean xbar + B u_i + C ybar + w_i``. The returns of the episodes are i.i.d., so
the standard error is their sample standard deviation over ``sqrt(episodes)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import UserError
from .finite import _check_strategy, _counts
from .model import Array, LQGame, LQTeam
from .riccati import LinearStrategy

#: Floats held at once per team and chunk of episodes (states, controls, noise): ~32 MB.
CHUNK_FLOATS = 4_000_000
#: With ``horizon: infinite``, episodes stop at the first ``t`` with ``gamma^t <= TAIL``.
TAIL = 1e-10


@dataclass(frozen=True)
class MonteCarlo:
    """``mean`` and ``stderr`` of Blue's objective over ``episodes`` episodes of ``steps``
    decisions (the horizon, or the infinite horizon's cut)."""

    mean: float
    stderr: float
    episodes: int
    steps: int


def _factor(C: Array) -> Array:
    """``F`` with ``F F' = C`` for a positive semidefinite ``C`` (eigen-decomposition, so a
    singular ``C`` is fine)."""
    w, V = np.linalg.eigh(C)
    return V * np.sqrt(np.clip(w, 0.0, None))


def _noise(shape: tuple[int, ...], C: Array, rng: np.random.Generator) -> Array | float:
    """Draws of ``N(0, C)`` of ``shape`` (last axis ``n``): none for ``C = 0``, a scaling for a
    diagonal ``C``, a factor ``F`` (``F F' = C``) otherwise."""
    if not C.any():
        return 0.0
    if not (C - np.diag(np.diag(C))).any():
        return rng.standard_normal(shape) * np.sqrt(np.diag(C))
    return _mm(rng.standard_normal(shape), _factor(C).T)


def _agents_quad(Z: Array, Q: Array) -> Array:
    """``avg_i z_i'Q z_i`` per episode: ``Z: (E, N, n)`` -> ``(E,)``."""
    out: Array = np.einsum("eni,ij,enj->e", Z, Q, Z, optimize=True) / Z.shape[1]
    return out


def _mm(Z: Array, M: Array) -> Array:
    """``Z @ M`` over the last axis (einsum's loops: faster than BLAS for a few columns)."""
    return np.einsum("...i,ij->...j", Z, M)


def _quad(Z: Array, Q: Array) -> Array:
    """``z'Q z`` over the last axis."""
    return np.einsum("...i,...i->...", _mm(Z, Q), Z)


def monte_carlo(
    game: LQGame, blue: LinearStrategy, red: LinearStrategy, n1: int, n2: int,
    episodes: int, seed: int, steps: int | None = None,
) -> MonteCarlo:
    """Simulate ``episodes`` episodes with ``n1`` Blue and ``n2`` Red agents (seeded numpy
    Generator: the same seed gives the same numbers). ``steps``: the infinite horizon's cut
    (default: the first ``t`` with ``gamma^t <= TAIL``); ignored for a finite horizon."""
    _counts(n1, n2)
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 2:
        raise UserError(f"--episodes: should be an integer >= 2 (got {episodes!r})")
    _check_strategy(game, blue, game.blue, "--blue")
    _check_strategy(game, red, game.red, "--red")
    g = game.discount
    if game.horizon is not None:
        T, terminal = game.horizon, True
    else:
        T = steps if steps is not None else math.ceil(math.log(TAIL) / math.log(g))
        terminal = False
    rng = np.random.default_rng(seed)
    per = max(n1 * game.blue.n, n2 * game.red.n, 1)
    chunk = max(1, min(episodes, CHUNK_FLOATS // per))
    returns = np.empty(episodes)
    for start in range(0, episodes, chunk):
        E = min(chunk, episodes - start)
        returns[start:start + E] = _episodes(game, blue, red, n1, n2, E, T, terminal, rng)
    mean = float(returns.mean())
    return MonteCarlo(mean, float(returns.std(ddof=1) / math.sqrt(episodes)), episodes, T)


def _init(team: LQTeam, E: int, N: int, rng: np.random.Generator) -> Array:
    return team.mean0 + _noise((E, N, team.n), team.cov0, rng) + np.zeros((E, N, team.n))


def _episodes(
    game: LQGame, blue: LinearStrategy, red: LinearStrategy, n1: int, n2: int, E: int, T: int,
    terminal: bool, rng: np.random.Generator,
) -> Array:
    """Blue's returns of ``E`` episodes: ``(E,)``.

    Per realization (not in expectation) ``avg_i x_i'Q x_i = xbar'Q xbar + avg_i dx_i'Q dx_i`` and,
    with ``u_i = K dx_i + ubar``, ``avg_i u_i'R u_i = ubar'R ubar + avg_i dx_i'K'RK dx_i``, and
    ``x_i' = (A + BK) dx_i + [(A + A_mean) xbar + B ubar + C ybar] + w_i``: the same numbers as
    forming every ``u_i``, in about half the passes over the ``(E, N, n)`` arrays."""
    b, r, g = game.blue, game.red, game.discount
    F, G1, G2 = game.mean_dynamics()
    S, ST = game.mean_costs()
    X, Y = _init(b, E, n1, rng), _init(r, E, n2, rng)  # (E, N1, n1), (E, N2, n2)
    total = np.zeros(E)
    disc = 1.0
    for t in range(T):
        xbar, ybar = X.mean(axis=1), Y.mean(axis=1)  # (E, n1), (E, n2)
        m = np.concatenate([xbar, ybar], axis=1)  # (E, d)
        K, L = blue.at(t)
        G, H = red.at(t)
        ubar, vbar = m @ L.T, m @ H.T  # (E, p1), (E, p2)
        dX, dY = X - xbar[:, None], Y - ybar[:, None]
        rew = (
            _quad(m, S) - _quad(ubar, b.R) + _quad(vbar, r.R)
            - _agents_quad(dX, b.Q + K.T @ b.R @ K)
            + _agents_quad(dY, r.Q + G.T @ r.R @ G)
        )  # fmt: skip
        total += disc * rew
        mean_next = m @ F.T + ubar @ G1.T + vbar @ G2.T  # (E, d): the noiseless mean law
        X = _mm(dX, (b.A + b.B @ K).T) + mean_next[:, None, : b.n]
        X += _noise(X.shape, b.noise, rng)
        Y = _mm(dY, (r.A + r.B @ G).T) + mean_next[:, None, b.n :]
        Y += _noise(Y.shape, r.noise, rng)
        disc *= g
    if terminal:
        xbar, ybar = X.mean(axis=1), Y.mean(axis=1)
        m = np.concatenate([xbar, ybar], axis=1)
        total += disc * (_quad(m, ST) - _agents_quad(X - xbar[:, None], b.QT)
                         + _agents_quad(Y - ybar[:, None], r.QT))  # fmt: skip
    return total


__all__ = ["MonteCarlo", "monte_carlo"]
