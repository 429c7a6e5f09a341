"""Simplex grids, their index, and the Kuhn interpolation the solver evaluates J_{t+1} with."""

from __future__ import annotations

from itertools import pairwise
from math import comb

import numpy as np
import pytest

from mftg_cli.coordinator.simplex import (
    _kuhn_general,
    grid_counts,
    grid_index,
    grid_size,
    interpolate,
    kuhn_weights,
    simplex_grid,
)

SHAPES = [(1, 3), (2, 1), (2, 5), (2, 500), (3, 1), (3, 4), (4, 3), (5, 2)]


@pytest.mark.parametrize(("n", "R"), SHAPES)
def test_grid_is_lexicographic_and_indexed(n: int, R: int) -> None:
    k = grid_counts(n, R)
    assert k.shape == (comb(R + n - 1, n - 1), n) == (grid_size(n, R), n)
    assert np.all(k.sum(axis=1) == R) and np.all(k >= 0)
    # ascending lexicographic order, no repeats
    assert all(tuple(a) < tuple(b) for a, b in pairwise(k))
    np.testing.assert_array_equal(grid_index(k, R), np.arange(len(k)))
    np.testing.assert_allclose(simplex_grid(n, R), k / R)


def test_two_state_grid_is_mu_x1_ascending() -> None:
    """For two states the grid is mu(x1) = 0, 1/R, ..., 1, as in the paper's code."""
    np.testing.assert_allclose(simplex_grid(2, 4)[:, 0], [0, 0.25, 0.5, 0.75, 1])


@pytest.mark.parametrize(("n", "R"), [s for s in SHAPES if s[0] > 1])
def test_kuhn_weights_reproduce_points_and_are_exact_for_affine(n: int, R: int) -> None:
    rng = np.random.default_rng(n * 100 + R)
    q = np.vstack([rng.dirichlet(np.ones(n), size=500), np.eye(n), simplex_grid(n, R)])
    idx, w = kuhn_weights(q, R)
    grid = simplex_grid(n, R)
    assert np.all(w >= -1e-15) and np.allclose(w.sum(axis=1), 1.0)
    assert np.all((idx >= 0) & (idx < len(grid)))
    np.testing.assert_allclose(np.einsum("bk,bkn->bn", w, grid[idx]), q, atol=1e-12)
    a, b0 = rng.normal(size=n), rng.normal()
    np.testing.assert_allclose(interpolate(grid @ a + b0, q, R), q @ a + b0, atol=1e-12)
    # a grid point interpolates to its own value
    f = rng.normal(size=len(grid))
    np.testing.assert_allclose(interpolate(f, grid, R), f, atol=1e-12)


def test_kuhn_triangles_of_three_states_are_the_natural_triangulation() -> None:
    """For three states the simplex containing a point has vertices among the three corners of
    the grid triangle cut by lines parallel to the sides: every vertex differs from the point by
    less than 1/R in each coordinate, and the vertices are grid neighbours (L1 distance 2/R)."""
    R = 6
    rng = np.random.default_rng(1)
    q = rng.dirichlet(np.ones(3), size=300)
    idx, _ = kuhn_weights(q, R)
    grid = simplex_grid(3, R)
    verts = grid[idx]  # (B, 3, 3)
    assert np.all(np.abs(verts - q[:, None, :]) < 1 / R + 1e-12)
    for a, b in ((0, 1), (1, 2), (0, 2)):
        np.testing.assert_allclose(np.abs(verts[:, a] - verts[:, b]).sum(axis=1), 2 / R)


def test_two_state_shortcut_equals_general_kuhn() -> None:
    rng = np.random.default_rng(2)
    q = np.vstack([rng.dirichlet([1, 1], size=1000), [[0, 1], [1, 0], [0.5, 0.5], [0.25, 0.75]]])
    for R in (1, 3, 500):
        i1, w1 = kuhn_weights(q, R)
        i2, w2 = _kuhn_general(q, R)
        # the same interpolant (vertex order may differ)
        f = rng.normal(size=R + 1)
        np.testing.assert_allclose((f[i1] * w1).sum(1), (f[i2] * w2).sum(1), atol=1e-12)


def test_points_slightly_off_the_simplex_are_clipped() -> None:
    idx, w = kuhn_weights(np.array([[1.0 + 1e-13, -1e-13, 0.0], [-1e-13, 0.5, 0.5 + 1e-13]]), 4)
    assert np.all(w >= 0) and np.all(idx >= 0) and np.all(idx < grid_size(3, 4))
