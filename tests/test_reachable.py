"""Reachable sets: vertices, vertex policies and grid runs, checked three independent ways."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mftg_cli.coordinator.reachable import (
    _sets_1d,
    _sets_2d,
    _sets_2d_fast,
    _sets_general,
    candidate_mask,
    reachable_sets,
)
from mftg_cli.coordinator.simplex import grid_size, simplex_grid


def _random(S: int, A: int, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random kernels with degenerate cases mixed in: a state with zero mass, duplicated
    actions, and single-action states (lower-dimensional and single-point sets)."""
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(S) * 0.7, size=(n, S, A))
    avail = np.ones((S, A), bool)
    if A > 2:
        avail[0, 1] = False
    P = np.where(avail[None, :, :, None], P, 0.0)
    m = rng.dirichlet(np.ones(S), size=n)
    m[: n // 10, 0] = 0.0
    m[: n // 10] /= m[: n // 10].sum(axis=1, keepdims=True)
    P[n // 10 : n // 5, :, 1] = P[n // 10 : n // 5, :, 0]
    P[n // 5 : n // 4] = P[n // 5 : n // 4, :, :1]
    return P, m, avail


@pytest.mark.parametrize(
    ("S", "A", "R"), [(2, 2, 20), (2, 3, 17), (3, 2, 12), (3, 3, 15), (3, 4, 9)]
)
def test_structured_sets_match_qhull(S: int, A: int, R: int) -> None:
    """The Minkowski-structure sets (interval for 2 states, critical directions for 3) have the
    same vertices and the same grid candidates as qhull on all pure-policy images; every vertex
    is the image of its recorded pure policy."""
    P, m, avail = _random(S, A, 300, seed=S * 10 + A)
    fast = _sets_1d(P, m, avail, R, 1e-9) if S == 2 else _sets_2d(P, m, avail, R, 1e-9)
    ref = _sets_general(P, m, avail, R, 1e-9)
    G = grid_size(S, R)
    pure = np.array(list(itertools.product(*[np.flatnonzero(avail[s]) for s in range(S)])))
    for b in range(len(m)):
        va = {tuple(v) for v in np.round(fast.vertices[b, : fast.n_vertices[b]], 9)}
        vb = {tuple(v) for v in np.round(ref.vertices[b, : ref.n_vertices[b]], 9)}
        assert va == vb
        np.testing.assert_array_equal(candidate_mask(fast, b, G), candidate_mask(ref, b, G))
        for v, k in zip(fast.vertices[b], fast.vertex_policy[b], strict=True):
            img = m[b] @ P[b][np.arange(S), pure[k]]
            np.testing.assert_allclose(img, v, atol=1e-12)


@pytest.mark.parametrize("A", [2, 3, 4])
def test_compiled_3_state_sets_equal_numpy(A: int) -> None:
    """The numba 3-state sets are the numpy ones exactly: same vertices in the same order, same
    vertex policies, same runs."""
    P, m, avail = _random(3, A, 2000, seed=A)
    a = _sets_2d(P, m, avail, 13, 1e-9)
    b = _sets_2d_fast(P, m, avail, 13, 1e-9)
    np.testing.assert_array_equal(a.n_vertices, b.n_vertices)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.vertex_policy, b.vertex_policy)
    np.testing.assert_array_equal(a.runs, b.runs)


def test_grid_point_on_boundary_is_a_candidate() -> None:
    """Deterministic kernels put vertices exactly on grid points; those count as inside (the
    1e-9 tolerance absorbs rounding), and a single-point set has one vertex and one grid point."""
    S = 3
    P = np.zeros((1, S, 2, S))
    for s in range(S):
        P[0, s, 0, s] = 1.0  # stay
        P[0, s, 1, (s + 1) % S] = 1.0  # move on
    m = np.array([[0.5, 0.25, 0.25]])
    sets = reachable_sets(P, m, np.ones((S, 2), bool), 4)
    mask = candidate_mask(sets, 0, grid_size(S, 4))
    grid = simplex_grid(3, 4)
    # the set contains m itself (everyone stays) and the images of every pure policy, which
    # are all grid points here: each must be a candidate
    pure_images = [
        m[0] @ P[0][np.arange(S), np.array(pi)] for pi in itertools.product(*[[0, 1]] * S)
    ]
    for x in [m[0], *pure_images]:
        assert mask[int(np.flatnonzero(np.all(np.isclose(grid, x), axis=1))[0])]
    one = reachable_sets(P[:, :, :1], m, np.ones((S, 1), bool), 4)
    assert one.n_vertices[0] == 1
    assert candidate_mask(one, 0, grid_size(S, 4)).sum() == 1
