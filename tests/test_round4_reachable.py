"""Reachable sets at degenerate mean fields (issue 27, "Trust, round 4", class 2): masses near 0,
repeated transition rows, actions with identical or nearly identical images, flat sets, 4 to 8
states. Checked against an LP membership test written here, independent of the code under test:
a point ``y`` is in the set at ``(P, m)`` iff some local policy ``pi`` has
``y = sum_x m(x) sum_u pi(u|x) P[x, u]`` (:func:`_lp_distance`).

The promises checked (:mod:`mftg_cli.coordinator.reachable`, ``kept_actions``):

- sound: every grid point the code admits is within ``SOUND_TOL`` (L1) of the true set, and the
  solver's policy reconstruction reaches it within that (the check of ``blocks._policy``);
- complete: every grid point within ``1e-10`` (L1, so also Euclidean) of the true set is
  admitted: the code's polytope is within ``S * EDGE_TOL <= 8e-12`` of the true set and a point
  within ``1e-10 + 8e-12`` of it is within the ``1e-9`` candidate tolerance of every facet;
- ``one_step`` on an 8-state game at off-grid pairs with near-zero masses (the reported failure:
  "local policy misses its target by 1.57 (L1)") returns local policies reaching their targets.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linprog

from mftg_cli.coordinator.policies import REPRODUCE_TOL, decompose, local_policies_checked
from mftg_cli.coordinator.reachable import TOL, candidate_mask, reachable_sets
from mftg_cli.coordinator.simplex import grid_size, simplex_grid
from tests.randgames import random_game

#: the solver's acceptance of a reconstructed policy (``blocks._policy``): L1 distance
SOUND_TOL = 10 * REPRODUCE_TOL
#: a grid point this close (certified L1) to the true set must be admitted
COMPLETE_TOL = 1e-10
#: masses put on some states: exactly zero, below and above the negligible-state threshold
TINY = (0.0, 1e-15, 2.5e-14, 1e-12, 1e-9, 1e-6, 6.8e-6)


def _near_degenerate(
    S: int, A: int, n: int, R: int, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` sets ``(P: (n, S, A, S), m: (n, S), available)``: kernels close to deterministic
    (large sets), and in every set one or more states given a mass from :data:`TINY`; mixed in:
    grid-point mean fields with deterministic kernels (flat sets whose vertices are on or within
    a tiny mass of grid points), a repeated transition row (two states with the same kernel),
    two actions with identical images in every state, an action within 1e-13 of another, and an
    unavailable action."""
    rng = np.random.default_rng(seed)
    hot = np.eye(S)[rng.integers(0, S, size=(n, S, A))]
    P = 0.8 * hot + 0.2 * rng.dirichlet(np.full(S, 0.5), size=(n, S, A))
    m = rng.dirichlet(np.ones(S), size=n)
    grid = simplex_grid(S, R)
    for b in range(n):
        ks = rng.choice(S, size=int(rng.integers(1, max(2, S // 2))), replace=False)
        if b % 3 == 2:  # a grid point, tiny masses taken from its largest state
            m[b] = grid[rng.integers(0, grid.shape[0])]
            m[b, ks] = rng.choice(TINY, size=ks.size)
            top = int(np.argmax(m[b]))
            m[b, top] += 1.0 - m[b].sum()
            P[b] = hot[b]  # deterministic: vertices on (or next to) grid points
        else:
            m[b, ks] = rng.choice(TINY, size=ks.size)
            m[b] /= m[b].sum()
        if b % 4 == 0:
            P[b, 1] = P[b, 0]  # a repeated transition row
        if b % 4 == 1:
            P[b, :, A - 1] = P[b, :, 0]  # identical images
        if b % 4 == 3:
            e = rng.normal(size=S) * 1e-13
            P[b, :, A - 1] = P[b, :, 0] + e - e.mean()  # nearly identical images
    avail = np.ones((S, A), dtype=bool)
    if A > 2:
        avail[S - 1, 1] = False
    P = np.where(avail[None, :, :, None], P, 0.0)
    return P, m, avail


def _lp_distance(P: np.ndarray, m: np.ndarray, avail: np.ndarray, y: np.ndarray) -> float:
    """min over local policies of ``|sum_x m(x) sum_u pi(u|x) P[x, u] - y|_1``, certified: the
    distance of the image of the LP's policy (clipped and normalized), an upper bound whatever
    HiGHS's tolerances. Variables ``pi(u|x)`` for every available pair, ``s+, s- >= 0``."""
    S, A, Y = P.shape
    pairs = [(x, u) for x in range(S) for u in range(A) if avail[x, u]]
    k = len(pairs)
    A_eq = np.zeros((Y + S, k + 2 * Y))
    for j, (x, u) in enumerate(pairs):
        A_eq[:Y, j] = m[x] * P[x, u]
        A_eq[Y + x, j] = 1.0
    A_eq[:Y, k : k + Y] = np.eye(Y)
    A_eq[:Y, k + Y :] = -np.eye(Y)
    b_eq = np.concatenate([y, np.ones(S)])
    c = np.concatenate([np.zeros(k), np.ones(2 * Y)])
    res = linprog(
        c, A_eq=A_eq, b_eq=b_eq, bounds=(0, None), method="highs",
        options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
    )  # fmt: skip
    assert res.status == 0, res.message
    pi = np.zeros((S, A))
    for j, (x, u) in enumerate(pairs):
        pi[x, u] = max(res.x[j], 0.0)
    pi /= pi.sum(axis=1, keepdims=True)
    image = np.einsum("x,xu,xuy->y", m, pi, P)
    return float(np.abs(image - y).sum())


CASES = [(2, 3, 30), (3, 3, 14), (3, 2, 14), (4, 3, 7), (5, 2, 6), (6, 3, 4), (7, 2, 4), (8, 2, 3)]


@pytest.mark.parametrize(("S", "A", "R"), CASES)
def test_membership_agrees_with_lp(S: int, A: int, R: int) -> None:
    """Every admitted grid point is within SOUND_TOL of the set (LP), every grid point within
    COMPLETE_TOL of it (LP) is admitted, and every vertex is its pure policy's image."""
    n = 24
    P, m, avail = _near_degenerate(S, A, n, R, seed=100 * S + A)
    sets = reachable_sets(P, m, avail, R)
    G = grid_size(S, R)
    grid = simplex_grid(S, R)
    pure = np.array(list(itertools.product(*[np.flatnonzero(avail[s]) for s in range(S)])))
    admitted = inside = 0
    for b in range(n):
        mask = candidate_mask(sets, b, G)
        # the set's bounding box (exact: coordinate y ranges over sum_x m(x) [min_u, max_u]
        # P[x, u, y]); a grid point outside it by more than TOL is neither inside nor admitted
        Pm = np.where(avail[:, :, None], P[b], np.nan)
        lo = m[b] @ np.nanmin(Pm, axis=1)
        hi = m[b] @ np.nanmax(Pm, axis=1)
        near = np.all((grid >= lo - TOL) & (grid <= hi + TOL), axis=1)
        assert not (mask & ~near).any(), b
        for g in np.flatnonzero(near):
            d = _lp_distance(P[b], m[b], avail, grid[g])
            if mask[g]:
                assert d <= SOUND_TOL, (b, g, d, m[b])
                admitted += 1
            else:
                assert d > COMPLETE_TOL, (b, g, d, m[b])
            inside += d <= COMPLETE_TOL
        nv = int(sets.n_vertices[b])
        img = np.einsum("x,vxy->vy", m[b], P[b][np.arange(S), pure[sets.vertex_policy[b, :nv]]])
        np.testing.assert_allclose(img, sets.vertices[b, :nv], atol=1e-12)
    assert admitted >= 5 and inside >= 5  # the cases have grid points inside


@pytest.mark.parametrize(("S", "A", "R"), CASES)
def test_every_candidate_gets_a_policy(S: int, A: int, R: int) -> None:
    """Every candidate (admitted grid point or vertex) of every near-degenerate set gets a local
    policy (a probability vector per state with mass, zero on unavailable actions) reaching it
    within SOUND_TOL, the solver's acceptance; vertices to rounding."""
    n = 24
    P, m, avail = _near_degenerate(S, A, n, R, seed=100 * S + A + 1)
    sets = reachable_sets(P, m, avail, R)
    G = grid_size(S, R)
    grid = simplex_grid(S, R)
    pure = np.array(list(itertools.product(*[np.flatnonzero(avail[s]) for s in range(S)])))
    ids, codes = [], []
    for b in range(n):
        g = np.flatnonzero(candidate_mask(sets, b, G))
        v = G + np.arange(int(sets.n_vertices[b]))
        ids += [b] * (g.size + v.size)
        codes += [*g, *v]
    sid, code = np.array(ids, dtype=np.int64), np.array(codes, dtype=np.int64)
    pol, wt = decompose(sets, sid, code, grid, (P, m, avail))
    target = np.where(
        (code < G)[:, None], grid[np.clip(code, 0, G - 1)],
        sets.vertices[sid, np.clip(code - G, 0, None)],
    )  # fmt: skip
    local, err = local_policies_checked(pure, pol, wt, P, m, sid, target, A)
    assert err.max() <= SOUND_TOL, (err.max(), m[sid[np.argmax(err)]])
    assert err[code >= G].max() <= 1e-12
    assert (local >= 0).all() and not local[:, ~avail].any()
    np.testing.assert_allclose(local.sum(axis=2), 1.0, atol=1e-12)
    image = np.einsum("nx,nxu,nxuy->ny", m[sid], local, P[sid])
    np.testing.assert_allclose(np.abs(image - target).sum(axis=1), err, atol=1e-12)


def test_one_step_at_near_zero_masses_on_8_states() -> None:
    """The reported failure: ``one_step`` on an 8-state game at off-grid pairs with near-zero
    masses (2.5e-14, 6.8e-6 and the like) raised "local policy misses its target by 1.57 (L1)"
    (a state of negligible mass made the set's facets unfindable, so every grid point was
    admitted). Now every step returns local policies whose image is the target within
    SOUND_TOL."""
    from mftg_cli.coordinator import solver

    game = random_game(1, nx=8, nu_=2, ny=2, nv=2, horizon=1)
    sol = solver.solve(game, 2, 2)
    rng = np.random.default_rng(7)
    for trial in range(12):
        mu = rng.dirichlet(np.ones(8))
        k = rng.choice(8, size=int(rng.integers(1, 6)), replace=False)
        mu[k] = rng.choice(TINY, size=k.size)
        if trial == 0:
            mu[:2] = (2.5e-14, 6.8e-6)
        mu /= mu.sum()
        nu = rng.dirichlet(np.ones(2))
        P = game.kernel(game.blue, 0, mu[None], nu[None])[0]
        for kind in ("lower", "upper"):
            s = solver.one_step(game, sol, 0, mu, nu, kind)
            image = np.einsum("x,xu,xuy->y", mu, s.blue_local, P)
            assert np.abs(image - s.blue_target).sum() <= SOUND_TOL, (trial, kind)


def test_lp_fallback_repairs_a_missed_target() -> None:
    """Three states, a grid point admitted within the tolerance just outside a set a state of
    tiny mass makes thin: the fan triangle's barycentric weights, clipped, miss it by ~2e-7
    (more than SOUND_TOL); the LP fallback finds a policy within SOUND_TOL (the point's own
    distance from the set, 2e-9)."""
    from mftg_cli.coordinator.policies import _local_and_error

    S, A, R, n = 3, 3, 14, 60
    P, m, avail = _near_degenerate(S, A, n, R, seed=1002)
    sets = reachable_sets(P, m, avail, R)
    G = grid_size(S, R)
    grid = simplex_grid(S, R)
    pure = np.array(list(itertools.product(*[np.flatnonzero(avail[s]) for s in range(S)])))
    ids, codes = [], []
    for b in range(n):
        g = np.flatnonzero(candidate_mask(sets, b, G))
        ids += [b] * g.size
        codes += list(g)
    sid, code = np.array(ids, dtype=np.int64), np.array(codes, dtype=np.int64)
    pol, wt = decompose(sets, sid, code, grid, (P, m, avail))
    raw_local = np.empty((sid.size, S, A))
    raw = np.empty(sid.size)
    _local_and_error(pure, pol, wt, P, m, sid, grid[code], raw_local, raw)
    assert raw.max() > SOUND_TOL  # the decomposition alone misses
    _, err = local_policies_checked(pure, pol, wt, P, m, sid, grid[code], A)
    assert err.max() <= SOUND_TOL
    np.testing.assert_array_equal(err[raw <= SOUND_TOL], raw[raw <= SOUND_TOL])
