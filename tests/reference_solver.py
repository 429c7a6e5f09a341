"""A slow, obvious re-implementation of the coordinator DP, to check the fast solver against.

Everything is enumerated directly from the definitions, sharing no code with the fast path
except the grid listing and the Kuhn interpolation (tested on their own in test_simplex.py):

- the images of all pure local policies, ``mu F(pi_k)``;
- vertices: the images that are not convex combinations of the other distinct images (an LP
  feasibility problem per image, scipy HiGHS);
- grid candidates: grid points whose L1 distance to the hull is at most 1e-9 (an LP each);
- values: max over Blue candidates of min over Red candidates of the interpolated J_{t+1}.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.optimize import linprog

from mftg_cli.coordinator.simplex import interpolate, simplex_grid
from mftg_cli.game.compiled import CompiledGame, Team


def _images(team: Team, P: np.ndarray, m: np.ndarray) -> np.ndarray:
    choices = [np.flatnonzero(team.available[s]) for s in range(team.n_states)]
    imgs = []
    for pi in itertools.product(*choices):
        imgs.append(sum(m[s] * P[s, a] for s, a in enumerate(pi)))
    return np.array(imgs)


def _l1_distance(points: np.ndarray, x: np.ndarray) -> float:
    """min ||points^T lam - x||_1 over lam in the probability simplex."""
    k, S = points.shape
    c = np.concatenate([np.zeros(k), np.ones(2 * S)])
    A = np.zeros((S + 1, k + 2 * S))
    A[:S, :k] = points.T
    A[:S, k : k + S] = np.eye(S)
    A[:S, k + S :] = -np.eye(S)
    A[S, :k] = 1
    res = linprog(c, A_eq=A, b_eq=np.concatenate([x, [1]]), bounds=(0, None), method="highs")
    return float(res.fun)


def _vertices(imgs: np.ndarray) -> np.ndarray:
    uniq = np.unique(np.round(imgs, 12), axis=0)
    if len(uniq) <= 1:
        return uniq
    keep = [
        i for i in range(len(uniq)) if _l1_distance(np.delete(uniq, i, axis=0), uniq[i]) > 1e-11
    ]
    return uniq[keep]


def candidates(team: Team, P: np.ndarray, m: np.ndarray, grid: np.ndarray) -> np.ndarray:
    imgs = _images(team, P, m)
    verts = _vertices(imgs)
    inside = [g for g in grid if _l1_distance(verts, g) <= 1e-9]
    return np.concatenate([np.array(inside).reshape(-1, grid.shape[1]), verts])


def reference_solve(game: CompiledGame, Rb: int, Rr: int) -> tuple[np.ndarray, np.ndarray]:
    gb, gr = simplex_grid(game.blue.n_states, Rb), simplex_grid(game.red.n_states, Rr)
    T = game.horizon
    lower = np.zeros((T + 1, len(gb), len(gr)))
    upper = np.zeros_like(lower)
    for i, j in itertools.product(range(len(gb)), range(len(gr))):
        lower[T, i, j] = upper[T, i, j] = game.reward(T, gb[i][None], gr[j][None])[0]
    for t in range(T - 1, -1, -1):
        for i, j in itertools.product(range(len(gb)), range(len(gr))):
            mu, nu = gb[i][None], gr[j][None]
            F = game.blue_kernel(t, mu, nu)[0]
            G = game.red_kernel(t, mu, nu)[0]
            cb = candidates(game.blue, F, gb[i], gb)
            cr = candidates(game.red, G, gr[j], gr)
            r = game.reward(t, mu, nu)[0]
            for table, out, sign in ((lower, lower, 1), (upper, upper, -1)):
                J = table[t + 1]
                # M[a, b] = Jhat(cb[a], cr[b]): interpolate along Red, then along Blue
                along_red = np.array(
                    [interpolate(J[k], cr, Rr) for k in range(len(gb))]
                )  # (Gm, Cr)
                M = np.array([interpolate(along_red[:, b], cb, Rb) for b in range(len(cr))]).T
                if sign == 1:
                    out[t, i, j] = r + M.min(axis=1).max()
                else:
                    out[t, i, j] = r + M.max(axis=0).min()
    return lower, upper


# ----------------------------------------------------------------------------- sub-populations
def _factor_team(team: Team, k: int) -> Team:
    """Sub-population ``k`` of ``team`` as a team of its own (for :func:`candidates`)."""
    p = team.populations[k]
    return Team(f"{team.name}.{p.name}", team.states[p.states], team.actions[p.actions],
                team.available[p.states, p.actions], team.kernel)  # fmt: skip


def product_points(team: Team, Rs: tuple[int, ...]) -> np.ndarray:
    """The team's grid listed directly: every tuple of sub-population grid points,
    lexicographic (the first sub-population slowest), as block vectors."""
    grids = [simplex_grid(p.n_states, r) for p, r in zip(team.populations, Rs, strict=True)]
    return np.array([np.concatenate(c) for c in itertools.product(*grids)])


def product_stencil(team: Team, Rs: tuple[int, ...], x: np.ndarray) -> list[tuple[int, float]]:
    """``[(product-grid index, weight)]`` of the tensor product of the sub-populations' Kuhn
    interpolations at the block vector ``x``, by enumerating every combination."""
    from mftg_cli.coordinator.simplex import grid_size, kuhn_weights

    sizes = [grid_size(p.n_states, r) for p, r in zip(team.populations, Rs, strict=True)]
    per = []
    for p, r in zip(team.populations, Rs, strict=True):
        idx, w = kuhn_weights(x[p.states], r)
        per.append(list(zip(idx.tolist(), w.tolist(), strict=True)))
    out = []
    for combo in itertools.product(*per):
        g, w = 0, 1.0
        for (i, wi), G in zip(combo, sizes, strict=True):
            g, w = g * G + i, w * wi
        out.append((g, w))
    return out


def product_candidates(team: Team, P: np.ndarray, m: np.ndarray, Rs: tuple[int, ...]) -> np.ndarray:
    """Every tuple of one candidate per sub-population (:func:`candidates` of each, with its
    block of the kernel ``P: (X, U, X)`` and of ``m``), as block vectors."""
    per = []
    for k, (p, r) in enumerate(zip(team.populations, Rs, strict=True)):
        sub = _factor_team(team, k)
        per.append(candidates(sub, P[p.states, p.actions, p.states], m[p.states],
                              simplex_grid(p.n_states, r)))  # fmt: skip
    return np.array([np.concatenate(c) for c in itertools.product(*per)])


def reference_solve_product(
    game: CompiledGame, Rb: tuple[int, ...], Rr: tuple[int, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`reference_solve` for teams of sub-populations (either team may have one): the
    max over every Blue candidate tuple of the min over every Red candidate tuple of the
    tensor-product interpolation of ``J_{t+1}``, everything enumerated."""
    gb, gr = product_points(game.blue, Rb), product_points(game.red, Rr)
    T = game.horizon
    assert T is not None
    lower = np.zeros((T + 1, len(gb), len(gr)))
    upper = np.zeros_like(lower)
    for i, j in itertools.product(range(len(gb)), range(len(gr))):
        lower[T, i, j] = upper[T, i, j] = game.reward(T, gb[i][None], gr[j][None])[0]
    for t in range(T - 1, -1, -1):
        for i, j in itertools.product(range(len(gb)), range(len(gr))):
            mu, nu = gb[i][None], gr[j][None]
            cb = product_candidates(game.blue, game.blue_kernel(t, mu, nu)[0], gb[i], Rb)
            cr = product_candidates(game.red, game.red_kernel(t, mu, nu)[0], gr[j], Rr)
            sb = [product_stencil(game.blue, Rb, x) for x in cb]
            sr = [product_stencil(game.red, Rr, y) for y in cr]
            r = game.reward(t, mu, nu)[0]
            for table, sign in ((lower, 1), (upper, -1)):
                J = table[t + 1]
                M = np.array([[sum(wa * sum(wb * J[a, b] for b, wb in y) for a, wa in x)
                               for y in sr] for x in sb])  # fmt: skip
                table[t, i, j] = r + (M.min(axis=1).max() if sign == 1 else M.max(axis=0).min())
    return lower, upper
