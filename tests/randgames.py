"""Random small games built directly in Python, for property tests and reference comparisons.

Kernels are affine in the mean fields, ``f(.|x,u,mu,nu) = (1-w) A[x,u] + w (mu @ Bm[x,u] * c +
nu @ Bn[x,u] * (1-c))``, with every ``A[x,u]``, ``Bm[x,u,z]``, ``Bn[x,u,y]`` a probability vector,
so rows are stochastic at every mean-field pair. Rewards are bilinear plus linear terms.
"""

from __future__ import annotations

import numpy as np

from mftg_cli.game.compiled import CompiledGame, Team


def _stoch(rng: np.random.Generator, *shape: int) -> np.ndarray:
    a = rng.random(shape) + 1e-3
    return a / a.sum(axis=-1, keepdims=True)


def random_team(
    rng: np.random.Generator,
    name: str,
    n_states: int,
    n_actions: int,
    n_own: int,
    n_other: int,
    coupled: bool,
    own_first: bool,
    restrict_actions: bool = False,
) -> Team:
    A = _stoch(rng, n_states, n_actions, n_states)
    Bo = _stoch(rng, n_states, n_actions, n_own, n_states)
    Bx = _stoch(rng, n_states, n_actions, n_other, n_states)
    w = float(rng.uniform(0.2, 0.8)) if coupled else 0.0
    c = float(rng.uniform(0.0, 1.0))
    available = np.ones((n_states, n_actions), dtype=bool)
    if restrict_actions and n_actions > 1:
        for s in range(n_states):
            k = int(rng.integers(1, n_actions + 1))
            avail = rng.permutation(n_actions)[:k]
            available[s] = False
            available[s, avail] = True

    def kernel(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        own, other = (mu, nu) if own_first else (nu, mu)
        base = np.broadcast_to(A, (mu.shape[0], *A.shape))
        if w == 0.0:
            return np.array(base)
        mix = c * np.einsum("bz,xuzy->bxuy", own, Bo) + (1 - c) * np.einsum(
            "bz,xuzy->bxuy", other, Bx
        )
        return (1 - w) * base + w * mix

    init = _stoch(rng, n_states)
    return Team(
        name=name,
        states=tuple(f"{name[0]}{i + 1}" for i in range(n_states)),
        actions=tuple(f"{name[0]}a{i + 1}" for i in range(n_actions)),
        available=available,
        kernel=kernel,
        initial=init,
        uses_mu=coupled,
        uses_nu=coupled,
        uses_t=False,
    )


def random_game(
    seed: int,
    nx: int = 2,
    nu_: int = 2,
    ny: int = 2,
    nv: int = 2,
    horizon: int | None = 2,
    coupled: bool = True,
    restrict_actions: bool = False,
    discount: float = 1.0,
) -> CompiledGame:
    """A random game; ``horizon=None`` (with ``discount < 1``) is the discounted infinite
    horizon: the kernels are stationary already and the reward is the one of ``t = 0`` at every
    ``t`` (the same draws as ``horizon=0``)."""
    rng = np.random.default_rng(seed)
    blue = random_team(rng, "blue", nx, nu_, nx, ny, coupled, True, restrict_actions)
    red = random_team(rng, "red", ny, nv, ny, nx, coupled, False, restrict_actions)
    steps = 1 if horizon is None else horizon + 1
    Q = rng.normal(size=(steps, nx, ny))
    a = rng.normal(size=(steps, nx))
    b = rng.normal(size=(steps, ny))

    def reward(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        k = 0 if horizon is None else t
        return np.einsum("bx,xy,by->b", mu, Q[k], nu) + mu @ a[k] + nu @ b[k]

    return CompiledGame(
        name=f"random{seed}",
        horizon=horizon,
        rho=float(rng.uniform(0.2, 0.8)),
        blue=blue,
        red=red,
        reward_fn=reward,
        discount=discount,
    )
