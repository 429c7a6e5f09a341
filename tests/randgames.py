"""Random small games built directly in Python, for property tests and reference comparisons.

Kernels are affine in the mean fields, ``f(.|x,u,mu,nu) = (1-w) A[x,u] + w (mu @ Bm[x,u] * c +
nu @ Bn[x,u] * (1-c))``, with every ``A[x,u]``, ``Bm[x,u,z]``, ``Bn[x,u,y]`` a probability vector,
so rows are stochastic at every mean-field pair. Rewards are bilinear plus linear terms.
"""

from __future__ import annotations

import numpy as np

from mftg_cli.game.compiled import CompiledGame, Population, Team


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


def random_product_team(
    rng: np.random.Generator,
    name: str,
    blocks: list[tuple[int, int]],
    n_other: int,
    coupled: bool,
    own_first: bool,
    independent: bool = False,
) -> Team:
    """A team of sub-populations ``blocks = [(states, actions), ...]``: each sub-population's
    rows are ``(1-w) A + w (c own @ Bo + (1-c) other @ Bx)`` on its own states, with ``own`` the
    team's block vector divided by the number of sub-populations (so it sums to 1) and
    ``other`` the opponent's mean field normalized the same way; with ``independent`` each
    sub-population sees only its own block (and nothing of the opponent)."""
    X = sum(s for s, _ in blocks)
    U = sum(a for _, a in blocks)
    parts = []
    pops = []
    s0 = a0 = 0
    shares = rng.dirichlet(np.ones(len(blocks)))
    for k, (S, A) in enumerate(blocks):
        n_own = S if independent else X
        parts.append((s0, a0, S, A, _stoch(rng, S, A, S), _stoch(rng, S, A, n_own, S),
                      _stoch(rng, S, A, n_other, S)))  # fmt: skip
        pops.append(Population(f"P{k}", float(shares[k]), slice(s0, s0 + S),
                               slice(a0, a0 + A), _stoch(rng, S)))  # fmt: skip
        s0, a0 = s0 + S, a0 + A
    w = float(rng.uniform(0.2, 0.8)) if coupled else 0.0
    c = 1.0 if independent else float(rng.uniform(0.0, 1.0))
    available = np.zeros((X, U), dtype=bool)
    for s0, a0, S, A, *_ in parts:
        available[s0 : s0 + S, a0 : a0 + A] = True
    n_pops = len(blocks)

    def kernel(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        own, other = (mu, nu) if own_first else (nu, mu)
        P = np.zeros((mu.shape[0], X, U, X))
        for s0, a0, S, A, Ab, Bo, Bx in parts:
            base = np.broadcast_to(Ab, (mu.shape[0], S, A, S))
            if w == 0.0:
                block = np.array(base)
            else:
                o = own[:, s0 : s0 + S] if independent else own / n_pops
                mix = c * np.einsum("bz,xuzy->bxuy", o, Bo)
                if c < 1.0:
                    x = other / other.sum(axis=1, keepdims=True)
                    mix = mix + (1 - c) * np.einsum("bz,xuzy->bxuy", x, Bx)
                block = (1 - w) * base + w * mix
            P[:, s0 : s0 + S, a0 : a0 + A, s0 : s0 + S] = block
        return P

    init = np.concatenate([p.initial for p in pops if p.initial is not None])
    return Team(
        name=name,
        states=tuple(f"{name[0]}{i + 1}" for i in range(X)),
        actions=tuple(f"{name[0]}a{i + 1}" for i in range(U)),
        available=available,
        kernel=kernel,
        initial=init,
        uses_mu=coupled and (own_first or not independent),
        uses_nu=coupled and (not own_first or not independent),
        uses_t=False,
        populations=tuple(pops),
        written_populations=True,
    )


def random_product_game(
    seed: int,
    blue: list[tuple[int, int]],
    red: list[tuple[int, int]],
    horizon: int = 2,
    coupled: bool = True,
) -> CompiledGame:
    """A random game between two teams of sub-populations (:func:`random_product_team`; a
    list of one block is a team of one sub-population), bilinear reward as
    :func:`random_game`'s."""
    rng = np.random.default_rng(seed)
    nx, ny = sum(s for s, _ in blue), sum(s for s, _ in red)
    b = random_product_team(rng, "blue", blue, ny, coupled, True)
    r = random_product_team(rng, "red", red, nx, coupled, False)
    Q = rng.normal(size=(horizon + 1, nx, ny))
    a = rng.normal(size=(horizon + 1, nx))
    c = rng.normal(size=(horizon + 1, ny))

    def reward(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:
        return np.einsum("bx,xy,by->b", mu, Q[t], nu) + mu @ a[t] + nu @ c[t]

    return CompiledGame(
        name=f"product{seed}", horizon=horizon, rho=float(rng.uniform(0.2, 0.8)), blue=b,
        red=r, reward_fn=reward,
    )  # fmt: skip
