"""Count-vector state spaces of finite teams.

A team of ``N`` exchangeable agents over ``S`` states is, under an identical team strategy,
fully described by its *count vector* ``k: (S,)``, non-negative integers with ``sum k = N``
(the empirical distribution is ``k / N``). This module enumerates count vectors, indexes them,
rounds a mean field to counts, and gives the law of the next count vector.

Symbols: ``S`` the team's states, ``A`` its actions, ``S'`` next states (``S' = S``), ``B`` a
batch. ``C(N, S) = binom(N + S - 1, S - 1)`` count vectors; they are listed in ascending
lexicographic order of ``k`` (the order of :func:`mftg_cli.coordinator.simplex.grid_counts`, so the
count vectors of ``N`` agents *are* the simplex grid of resolution ``N``).

Transitions. Given the empirical pair at ``t``, agents move independently: an agent at ``s``
draws ``a ~ pi(.|s)`` and then ``s' ~ f(.|s, a, mu, nu)``. The action is never observed by
anyone else, so an agent at ``s`` lands at ``s'`` with probability
``q[s, s'] = sum_a pi(a|s) f(s'|s, a)`` (:func:`next_state_probs`) and the next count vector is
a sum over ``s`` of independent ``Multinomial(k_s, q[s])`` vectors. Sampling the action counts
per state and then the next-state counts per (state, action) has exactly the same law; drawing
from ``q`` directly is cheaper (one multinomial per state instead of one per state and action).
A team played by a count *allocation* ``k[s, a]`` (how many agents at ``s`` take ``a``, e.g. a
centralized best response) moves as ``sum_{s,a} Multinomial(k[s, a], f(.|s, a))``. Both are
sums of independent multinomials: :func:`sum_multinomials_pmf` gives the exact law,
:func:`sample_sum_multinomials` draws from it.

API: :func:`n_count_states`, :func:`enumerate_counts`, :func:`count_index`,
:func:`round_to_counts`, :func:`next_state_probs`, :func:`sample_next_counts`,
:func:`sample_action_counts`, :func:`sample_sum_multinomials`, :func:`multinomial_pmf`,
:func:`convolve_counts`, :func:`sum_multinomials_pmf`, :func:`transition_pmf`,
:func:`allocation_pmf`.
"""

from __future__ import annotations

from functools import lru_cache
from math import comb, lgamma

import numpy as np

from ..arrays import FloatArray, IntArray
from ..coordinator.simplex import grid_counts, grid_index

#: Remainders closer than this count as equal in :func:`round_to_counts` (so that a mean field
#: like ``[1/3, 1/3, 1/3]`` rounds the same whatever the floating-point noise in ``N * p``).
TIE_TOL = 1e-9


def n_count_states(n_agents: int, n_states: int) -> int:
    """``C(N, S) = binom(N + S - 1, S - 1)``: the number of count vectors of ``N`` agents."""
    return comb(n_agents + n_states - 1, n_states - 1)


def enumerate_counts(n_agents: int, n_states: int) -> IntArray:
    """``(C, S)``: every count vector of ``N`` agents over ``S`` states, ascending lexicographic.

    The array is read-only (it is cached).
    """
    return grid_counts(n_states, n_agents)


def count_index(counts: IntArray, n_agents: int) -> IntArray:
    """Position of ``counts: (..., S)`` (each summing to ``N``) in :func:`enumerate_counts`.

    Shape ``(...)``.
    """
    return grid_index(np.asarray(counts, dtype=np.int64), n_agents)


def round_to_counts(p: FloatArray, n_agents: int) -> IntArray:
    """Largest-remainder rounding of a mean field ``p: (S,)`` to a count vector ``k: (S,)``.

    ``k_s = floor(N p_s)`` plus one extra agent for the ``N - sum floor(N p)`` states with the
    largest remainders ``N p_s - floor(N p_s)``. Ties (remainders within :data:`TIE_TOL`) go to
    the state listed first. ``k / N`` is then a closest empirical distribution to ``p`` in
    total variation, and ``p`` already on the ``1/N`` grid is kept exactly.
    """
    p = np.asarray(p, dtype=np.float64)
    if p.ndim != 1 or np.any(p < -TIE_TOL) or abs(float(p.sum()) - 1.0) > 1e-6:
        raise ValueError(f"not a probability vector: {p}")
    if n_agents < 0:
        raise ValueError(f"negative number of agents: {n_agents}")
    p = np.clip(p, 0.0, None)
    x = p / p.sum() * n_agents
    # Snap values within TIE_TOL of an integer so that 2.9999999999999996 counts as 3.
    near = np.abs(x - np.round(x)) <= TIE_TOL
    x = np.where(near, np.round(x), x)
    k = np.floor(x).astype(np.int64)
    deficit = n_agents - int(k.sum())  # in 0..S-1 since sum x = N
    rem = np.round((x - k) / TIE_TOL) * TIE_TOL  # quantized: near-equal remainders tie
    order = np.lexsort((np.arange(p.size), -rem))  # largest remainder first, then lower index
    k[order[:deficit]] += 1
    return k


def next_state_probs(pi: FloatArray, F: FloatArray) -> FloatArray:
    """``q[b, s, s'] = sum_a pi[b, s, a] F[b, s, a, s']``: where one agent at ``s`` lands.

    ``pi: (B, S, A)``, ``F: (B, S, A, S')`` -> ``(B, S, S')``. Rows are clipped to be
    non-negative and renormalized (kernels are stochastic only to 1e-9), so they can be handed to
    a sampler that insists on sums <= 1.
    """
    q = np.einsum("bsa,bsaz->bsz", pi, F)
    q = np.clip(q, 0.0, None)
    tot = q.sum(axis=-1, keepdims=True)
    return np.divide(q, tot, out=np.zeros_like(q), where=tot > 0)


def sample_next_counts(rng: np.random.Generator, counts: IntArray, q: FloatArray) -> IntArray:
    """One random step of a batch of teams.

    ``counts: (E, S)`` current count vectors, ``q: (E, S, S')`` from :func:`next_state_probs`
    (or ``(S, S')``, broadcast). Returns ``(E, S')``: the sum over ``s`` of independent
    ``Multinomial(counts[:, s], q[:, s])`` draws. Cost is independent of ``N`` (numpy draws a
    multinomial as a chain of binomials, each in O(1) expected time).
    """
    counts = np.asarray(counts, dtype=np.int64)
    return sample_sum_multinomials(rng, counts, np.broadcast_to(q, (*counts.shape, q.shape[-1])))


def sample_action_counts(rng: np.random.Generator, counts: IntArray, pi: FloatArray) -> IntArray:
    """Action counts per state: ``(E, S, A)`` with ``Multinomial(counts[:, s], pi[:, s])``.

    ``counts: (E, S)``, ``pi: (E, S, A)`` or ``(S, A)``. For callers that need the actions (the
    rollouts use :func:`sample_next_counts`, which has the same law for the states).
    """
    counts = np.asarray(counts, dtype=np.int64)
    pi = np.broadcast_to(pi, (*counts.shape, pi.shape[-1]))
    pi = np.clip(pi, 0.0, None)
    pi = pi / pi.sum(axis=-1, keepdims=True)
    return np.stack([rng.multinomial(counts[:, s], pi[:, s, :]) for s in range(counts.shape[1])], 1)


@lru_cache(maxsize=256)
def _log_multinomial_coef(n_agents: int, n_states: int) -> FloatArray:
    c = enumerate_counts(n_agents, n_states)
    lg = np.array([lgamma(v + 1) for v in range(n_agents + 1)])
    out = lg[n_agents] - lg[c].sum(axis=-1)
    out.setflags(write=False)
    return out


def multinomial_pmf(n_agents: int, p: FloatArray) -> FloatArray:
    """Law of ``Multinomial(N, p)`` on :func:`enumerate_counts` ``(N, S)``.

    ``p: (B, S)`` -> ``(B, C(N, S))``; each row sums to 1 (when ``p``'s rows do).
    """
    p = np.atleast_2d(np.asarray(p, dtype=np.float64))
    c = enumerate_counts(n_agents, p.shape[-1])  # (C, S)
    with np.errstate(divide="ignore", invalid="ignore"):
        logp = np.log(np.clip(p, 0.0, None))  # (B, S); -inf where p = 0
        # 0 * log 0 = 0: a state nobody lands in contributes factor 1
        terms = np.where(c[None, :, :] > 0, c[None, :, :] * logp[:, None, :], 0.0)  # (B, C, S)
    return np.exp(_log_multinomial_coef(n_agents, p.shape[-1])[None, :] + terms.sum(axis=-1))


@lru_cache(maxsize=1024)
def _sum_index(m: int, k: int, n_states: int) -> IntArray:
    """``(C(m, S), C(k, S))``: index in ``enumerate_counts(m + k, S)`` of ``a + b``."""
    a = enumerate_counts(m, n_states)
    b = enumerate_counts(k, n_states)
    idx = count_index(a[:, None, :] + b[None, :, :], m + k)
    idx.setflags(write=False)
    return idx


def convolve_counts(pa: FloatArray, m: int, pb: FloatArray, k: int, n_states: int) -> FloatArray:
    """Law of ``a + b`` for independent count vectors ``a`` (``m`` agents) and ``b`` (``k``).

    ``pa: (B, C(m, S))``, ``pb: (B, C(k, S))`` -> ``(B, C(m + k, S))``.
    """
    idx = _sum_index(m, k, n_states)
    size = n_count_states(m + k, n_states)
    nb = pa.shape[0]
    w = (pa[:, :, None] * pb[:, None, :]).reshape(nb, -1)
    flat = (np.arange(nb)[:, None] * size + idx.reshape(1, -1)).ravel()
    out = np.bincount(flat, weights=w.ravel(), minlength=nb * size).astype(np.float64, copy=False)
    return out.reshape(nb, size)


def sum_multinomials_pmf(sizes: IntArray, probs: FloatArray) -> FloatArray:
    """Exact law of ``sum_m Multinomial(sizes[m], probs[:, m])`` (independent terms).

    ``sizes: (M,)`` (``N = sum sizes`` agents), ``probs: (B, M, S')`` -> ``(B, C(N, S'))`` over
    :func:`enumerate_counts`. Work: about ``C(N, S')`` times the largest ``C(sizes[m], S')``.
    """
    sizes = np.asarray(sizes, dtype=np.int64)
    probs = np.asarray(probs, dtype=np.float64)
    if probs.ndim == 2:
        probs = probs[None]
    nb, n_next = probs.shape[0], probs.shape[-1]
    acc = np.ones((nb, 1))  # the law of the empty team: 0 agents, one count vector
    m = 0
    for j in range(sizes.shape[0]):
        k = int(sizes[j])
        if k == 0:
            continue
        acc = convolve_counts(acc, m, multinomial_pmf(k, probs[:, j, :]), k, n_next)
        m += k
    return acc


def transition_pmf(counts: IntArray, q: FloatArray) -> FloatArray:
    """Exact law of the next count vector from one current count vector.

    ``counts: (S,)`` (``N`` agents), ``q: (B, S, S')`` a batch of per-agent transition matrices
    (one per mean-field pair / strategy) -> ``(B, C(N, S'))`` over :func:`enumerate_counts`.
    """
    return sum_multinomials_pmf(counts, q)


def allocation_pmf(alloc: IntArray, F: FloatArray) -> FloatArray:
    """Exact law of the next count vector when ``alloc[s, a]`` agents at ``s`` take ``a``.

    ``alloc: (S, A)``, ``F: (B, S, A, S')`` -> ``(B, C(N, S'))``.
    """
    alloc = np.asarray(alloc, dtype=np.int64)
    F = np.asarray(F, dtype=np.float64)
    return sum_multinomials_pmf(alloc.reshape(-1), F.reshape(F.shape[0], -1, F.shape[-1]))


def sample_sum_multinomials(
    rng: np.random.Generator, sizes: IntArray, probs: FloatArray
) -> IntArray:
    """``sizes: (E, M)``, ``probs: (E, M, S')`` -> ``(E, S')``: one draw of
    ``sum_m Multinomial(sizes[:, m], probs[:, m])`` per row (rows of ``probs`` are clipped and
    renormalized)."""
    sizes = np.asarray(sizes, dtype=np.int64)
    probs = np.clip(probs, 0.0, None)
    tot = probs.sum(axis=-1, keepdims=True)
    probs = np.divide(probs, tot, out=np.zeros_like(probs), where=tot > 0)
    out = np.zeros((sizes.shape[0], probs.shape[-1]), dtype=np.int64)
    for j in range(sizes.shape[1]):
        n = sizes[:, j]
        if n.any():
            out += rng.multinomial(n, probs[:, j, :])
    return out
