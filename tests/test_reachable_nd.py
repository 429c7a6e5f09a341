"""Reachable sets for 4 and 5 states by the compiled Minkowski-sum method, against qhull on all
pure-policy images (the reference ``_sets_general``), degenerate sets included; and the ray
decomposition of grid targets into pure policies."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mftg_cli.coordinator.policies import REPRODUCE_TOL, decompose, local_policies_checked
from mftg_cli.coordinator.reachable import _sets_general, _sets_nd, candidate_mask
from mftg_cli.coordinator.simplex import grid_size, simplex_grid


def _random(S: int, A: int, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random kernels with degenerate sets mixed in: a state without mass, a grid-point mean
    field (zeros in several states: flat sets), a repeated action image, every action of a state
    equal (the state contributes a point), all states equal (a single-point set), deterministic
    kernels (vertices on grid points), and an unavailable action."""
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(S) * 0.7, size=(n, S, A))
    avail = np.ones((S, A), bool)
    if A > 2:
        avail[0, 1] = False
    P = np.where(avail[None, :, :, None], P, 0.0)
    m = rng.dirichlet(np.ones(S), size=n)
    k = n // 10
    m[:k, 0] = 0.0
    m[:k] /= m[:k].sum(axis=1, keepdims=True)
    P[k : 2 * k, :, -1] = P[k : 2 * k, :, 0]  # repeated image
    P[2 * k : 3 * k, 1:] = P[2 * k : 3 * k, 1:, :1]  # states 1.. contribute points: flat
    P[3 * k : 3 * k + 5] = P[3 * k : 3 * k + 5, :, :1]  # a single point
    grid = simplex_grid(S, 3)
    m[4 * k : 5 * k] = grid[rng.integers(0, grid.shape[0], k)]  # zeros in several states
    det = np.eye(S)[rng.integers(0, S, size=(k, S, A))]
    P[5 * k : 6 * k] = np.where(avail[None, :, :, None], det, 0.0)  # deterministic kernels
    return P, m, avail


@pytest.mark.parametrize(
    ("S", "A", "R"),
    [
        (4, 2, 9),
        (4, 3, 7),
        pytest.param(5, 2, 6, marks=pytest.mark.slow),
        pytest.param(5, 3, 4, marks=pytest.mark.slow),
    ],
)
def test_nd_sets_match_qhull(S: int, A: int, R: int) -> None:
    """Same vertices (to 1e-12), in the same (lexicographic) order with the same pure policies,
    and the same grid candidates (tolerance 1e-9 on both sides) as qhull on every pure image."""
    P, m, avail = _random(S, A, 300, seed=S * 10 + A)
    fast = _sets_nd(P, m, avail, R, 1e-9)
    ref = _sets_general(P, m, avail, R, 1e-9)
    G = grid_size(S, R)
    pure = np.array(list(itertools.product(*[np.flatnonzero(avail[s]) for s in range(S)])))
    flat = 0
    for b in range(len(m)):
        n = int(ref.n_vertices[b])
        assert fast.n_vertices[b] == n, b
        np.testing.assert_array_equal(fast.vertex_policy[b, :n], ref.vertex_policy[b, :n])
        np.testing.assert_allclose(fast.vertices[b, :n], ref.vertices[b, :n], atol=1e-12)
        np.testing.assert_array_equal(candidate_mask(fast, b, G), candidate_mask(ref, b, G))
        for v, k in zip(fast.vertices[b], fast.vertex_policy[b], strict=True):
            np.testing.assert_allclose(m[b] @ P[b][np.arange(S), pure[k]], v, atol=1e-12)
        span = ref.vertices[b, :n] - ref.vertices[b, :1]
        flat += int(np.linalg.matrix_rank(span, tol=1e-9) < S - 1)
    assert flat >= 30  # the degenerate cases were exercised
    assert (fast.n_vertices == 1).sum() >= 5


@pytest.mark.parametrize(("S", "A", "R"), [pytest.param(4, 3, 6, marks=pytest.mark.slow),
                                           (5, 2, 5), (5, 3, 3)])
def test_ray_decomposition_reaches_every_grid_candidate(S: int, A: int, R: int) -> None:
    """Every grid point inside a set is reached by the local policy built from the ray
    decomposition: at most S pure policies, weights a probability vector, L1 error within
    REPRODUCE_TOL (exact targets are met to rounding)."""
    P, m, avail = _random(S, A, 200, seed=S + A)
    sets = _sets_nd(P, m, avail, R, 1e-9)
    G = grid_size(S, R)
    grid = simplex_grid(S, R)
    ids, codes = [], []
    for b in range(len(m)):
        g = np.flatnonzero(candidate_mask(sets, b, G))
        ids += [b] * g.size
        codes += list(g)
    sid, code = np.array(ids, dtype=np.int64), np.array(codes, dtype=np.int64)
    assert sid.size >= 20
    pol, wt = decompose(sets, sid, code, grid, (P, m, avail))
    assert wt.shape[1] <= S and (wt >= 0).all()
    np.testing.assert_allclose(wt.sum(axis=1), 1.0, atol=1e-12)
    pure = np.array(list(itertools.product(*[np.flatnonzero(avail[s]) for s in range(S)])))
    _, err = local_policies_checked(pure, pol, wt, P, m, sid, grid[code], A)
    # a grid point admitted within the 1e-9 tolerance may sit that far outside its set
    inside = err <= REPRODUCE_TOL
    assert inside.mean() > 0.99 and err.max() <= 10 * REPRODUCE_TOL


@pytest.mark.parametrize(
    ("path", "R"),
    [("bench/games/three_state_coupled.yaml", 6), ("bench/games/four_state_coupled.yaml", 3)],
)
def test_small_one_step_batches_equal_full_tables(path: str, R: int) -> None:
    """One-step batches of up to SMALL_BATCH pairs use lookup tables over the rows their sets
    need only (bounded memory for the summary of a large solve); every output equals the
    whole-grid tables' exactly."""
    from pathlib import Path

    from mftg_cli.coordinator import solver
    from mftg_cli.game.compile import load_game

    game = load_game(Path(__file__).resolve().parents[1] / path)
    sol = solver.solve(game, R, R)
    rng = np.random.default_rng(1)
    mu = rng.dirichlet(np.ones(game.blue.n_states), 6)
    nu = rng.dirichlet(np.ones(game.red.n_states), 6)
    fields = ("value", "blue_target", "red_target", "blue_local", "red_local")
    for t in range(game.horizon):
        for kind in ("lower", "upper"):
            small = solver.one_step_batch(game, sol, t, mu, nu, kind)
            old = solver.SMALL_BATCH
            solver.SMALL_BATCH = 0
            try:
                full = solver.one_step_batch(game, sol, t, mu, nu, kind)
            finally:
                solver.SMALL_BATCH = old
            for f in fields:
                np.testing.assert_array_equal(getattr(small, f), getattr(full, f))
