"""Count-vector state spaces: enumeration, rounding, and the law of the next count vector.

The exact transition law is checked against a brute-force enumeration over individual agents
(every joint next state of every agent), and the sampler against the exact law.
"""

from __future__ import annotations

import itertools
from math import comb, prod

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import multinomial

from mftg_cli.finite.counts import (
    count_index,
    enumerate_counts,
    multinomial_pmf,
    n_count_states,
    next_state_probs,
    round_to_counts,
    sample_action_counts,
    sample_next_counts,
    transition_pmf,
)


@pytest.mark.parametrize(("n", "s"), [(0, 2), (1, 1), (3, 2), (4, 3), (5, 4)])
def test_enumeration_size_order_and_index(n: int, s: int) -> None:
    c = enumerate_counts(n, s)
    assert c.shape == (comb(n + s - 1, s - 1), s) == (n_count_states(n, s), s)
    assert np.all(c.sum(axis=1) == n) and np.all(c >= 0)
    # ascending lexicographic, no repeats
    assert [tuple(r) for r in c] == sorted({tuple(r) for r in c})
    np.testing.assert_array_equal(count_index(c, n), np.arange(c.shape[0]))


def test_round_to_counts_examples_and_tie_rule() -> None:
    assert round_to_counts(np.array([0.6, 0.4]), 5).tolist() == [3, 2]
    assert round_to_counts(np.array([1.0, 0.0]), 3).tolist() == [3, 0]
    # remainders 0.5, 0.5: the first-listed state gets the extra agent
    assert round_to_counts(np.array([0.5, 0.5]), 3).tolist() == [2, 1]
    assert round_to_counts(np.array([1, 1, 1]) / 3, 2).tolist() == [1, 1, 0]
    assert round_to_counts(np.array([1, 1, 1]) / 3, 4).tolist() == [2, 1, 1]
    # largest remainder wins regardless of position
    assert round_to_counts(np.array([0.1, 0.2, 0.7]), 4).tolist() == [0, 1, 3]
    # floating noise: 0.7 * 10 = 7.000000000000001, 0.1 * 30 = 3.0000000000000004
    assert round_to_counts(np.array([0.3, 0.7]), 10).tolist() == [3, 7]
    assert round_to_counts(np.array([0.1, 0.9]), 30).tolist() == [3, 27]


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(0.0, 1.0), min_size=1, max_size=5).filter(lambda v: sum(v) > 0.1),
    st.integers(0, 200),
)
def test_round_to_counts_properties(w: list[float], n: int) -> None:
    p = np.array(w) / sum(w)
    k = round_to_counts(p, n)
    assert k.sum() == n and np.all(k >= 0)
    assert np.all(np.abs(k - n * p) < 1 + 1e-9)  # each state within one agent
    # no other count vector is closer in total variation (largest remainder is L1-optimal)
    if n <= 12 and p.size <= 4:
        best = np.abs(enumerate_counts(n, p.size) - n * p).sum(axis=1).min()
        assert np.abs(k - n * p).sum() <= best + 1e-9


def test_round_to_counts_keeps_grid_points() -> None:
    for k in enumerate_counts(7, 3):
        assert round_to_counts(k / 7, 7).tolist() == k.tolist()


def test_multinomial_pmf_matches_scipy() -> None:
    p = np.array([[0.2, 0.5, 0.3], [0.0, 1.0, 0.0], [0.5, 0.0, 0.5]])
    got = multinomial_pmf(4, p)
    c = enumerate_counts(4, 3)
    for b in range(p.shape[0]):
        np.testing.assert_allclose(got[b], multinomial.pmf(c, 4, p[b]), atol=1e-14)
        assert got[b].sum() == pytest.approx(1.0)


def _brute_force_pmf(counts: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Law of the next counts by enumerating every agent's next state (slow, obvious)."""
    agents = [s for s, k in enumerate(counts) for _ in range(int(k))]
    n, n_next = len(agents), q.shape[1]
    out = np.zeros(n_count_states(n, n_next))
    for nxt in itertools.product(range(n_next), repeat=n):
        pr = prod(q[a, z] for a, z in zip(agents, nxt, strict=True))
        c = np.bincount(np.array(nxt, dtype=np.int64), minlength=n_next)
        out[int(count_index(c, n))] += pr
    return out


@pytest.mark.parametrize("seed", range(6))
def test_transition_pmf_matches_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    s = int(rng.integers(1, 4))
    n = int(rng.integers(1, 6))
    counts = round_to_counts(rng.dirichlet(np.ones(s)), n)
    q = rng.dirichlet(np.ones(s), size=(2, s))  # (B=2, S, S')
    q[1, 0] = np.eye(s)[0]  # a deterministic row
    got = transition_pmf(counts, q)
    for b in range(2):
        np.testing.assert_allclose(got[b], _brute_force_pmf(counts, q[b]), atol=1e-13)


def test_next_state_probs_marginalizes_actions() -> None:
    rng = np.random.default_rng(3)
    pi = rng.dirichlet(np.ones(2), size=(4, 3))  # (B, S, A)
    F = rng.dirichlet(np.ones(3), size=(4, 3, 2))  # (B, S, A, S')
    q = next_state_probs(pi, F)
    assert q.shape == (4, 3, 3)
    np.testing.assert_allclose(q.sum(-1), 1.0)
    np.testing.assert_allclose(q[1, 2], pi[1, 2, 0] * F[1, 2, 0] + pi[1, 2, 1] * F[1, 2, 1])


def test_sampler_follows_the_exact_law() -> None:
    rng = np.random.default_rng(7)
    counts = np.array([3, 2, 1])
    q = rng.dirichlet(np.ones(3), size=3)
    E = 200_000
    draws = sample_next_counts(rng, np.broadcast_to(counts, (E, 3)), q)
    assert np.all(draws.sum(axis=1) == 6)
    freq = np.bincount(count_index(draws, 6), minlength=n_count_states(6, 3)) / E
    exact = transition_pmf(counts, q)[0]
    # binomial standard errors per cell; 5 sigma
    np.testing.assert_array_less(np.abs(freq - exact), 5 * np.sqrt(exact * (1 - exact) / E) + 1e-9)


def test_two_stage_sampling_has_the_same_mean() -> None:
    """Actions first, then next states per (state, action): same law as sampling from q."""
    rng = np.random.default_rng(11)
    pi = np.array([[0.3, 0.7], [1.0, 0.0]])
    F = rng.dirichlet(np.ones(2), size=(2, 2))  # (S, A, S')
    E = 100_000
    counts = np.broadcast_to(np.array([5, 3]), (E, 2))
    acts = sample_action_counts(rng, counts, pi)  # (E, S, A)
    assert np.all(acts.sum(axis=2) == counts)
    nxt = np.zeros((E, 2), dtype=np.int64)
    for s in range(2):
        for a in range(2):
            nxt += rng.multinomial(acts[:, s, a], F[s, a])
    q = next_state_probs(pi[None], F[None])[0]
    mean_exact = counts[0] @ q
    np.testing.assert_allclose(nxt.mean(axis=0), mean_exact, atol=0.02)


def test_large_team_sampling_is_cheap() -> None:
    """A step at N = 10^6 costs the same as at N = 10: one multinomial per state."""
    rng = np.random.default_rng(0)
    counts = np.broadcast_to(np.array([600_000, 400_000]), (1000, 2))
    out = sample_next_counts(rng, counts, np.array([[0.5, 0.5], [0.1, 0.9]]))
    assert np.all(out.sum(axis=1) == 1_000_000)
    assert abs(out[:, 0].mean() - 340_000) < 100
