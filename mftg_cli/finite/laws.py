"""One team's next count vector: its law, its support and the team's allocations.

A team of ``N`` agents over ``S`` states is its count vector ``c: (S,)``
(:mod:`mftg_cli.finite.counts`). Its next count vector is a sum of independent multinomials, one
per *term*: a term is a group of ``sizes[m]`` agents that each land at ``s'`` with probability
``probs[m, s']`` (a state under an identical local policy, ``q = pi . f``; or a (state, action)
pair under a count allocation ``k[s, a]``, with ``f(.|s, a)``). This module gives

- the law of such a sum over :func:`~mftg_cli.coordinator.simplex.grid_counts` (``C`` count
  vectors): by direct convolution (:func:`grouped_pmf`, exact mode's method) or, for the
  ``prod C(c_s + A_s - 1, A_s - 1)`` allocations of a team at once, from the probability
  generating function on the count lattice ``{0..N}^(S-1)`` and one FFT
  (:func:`allocation_laws`);
- which next count vectors can occur (:func:`support`, Gale's transport condition) from where
  agents *may* move, without computing a law;
- the allocations of a team at a count vector with equal actions merged (:func:`merge_actions`)
  and the Fourier-domain expectation of a function under every allocation at once
  (:func:`expectations`), which the exact best response uses.

The count-space engine (:mod:`mftg_cli.finite.engine`) builds every stage from these.

Shapes: ``C = C(N + S - 1, S - 1)`` count vectors, ``M = (N + 1)^(S - 1)`` lattice points,
``B`` a batch of joint count states.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np

from ..arrays import BoolArray, ComplexArray, FloatArray, IntArray
from ..coordinator.simplex import grid_counts
from .counts import n_count_states, sum_multinomials_pmf

#: Elements per temporary block (support tests, batched expectations).
BLOCK = 4_000_000
#: Laws are rounded to this many decimals to find allocations with identical laws.
LAW_DECIMALS = 12


# --------------------------------------------------------------------------- lattices
def lattice_size(n: int, s: int) -> int:
    """``M = (N + 1)^(S - 1)``: points of the count lattice of ``N`` agents over ``S`` states."""
    return (n + 1) ** (s - 1)


@dataclass(frozen=True)
class Lattice:
    """The count lattice ``{0..N}^(S-1)`` of one team and its Fourier phases.

    ``counts: (C, S)``; ``index: (C,)`` flat lattice index of each count vector;
    ``phase: (M, S)`` with ``phase[l, s'] = exp(2 pi i l_s' / (N + 1))`` and 1 for the last state.
    ``half: (H,)`` the frequencies with last coordinate ``<= (N + 1) // 2`` and ``weight: (H,)``
    (2, or 1 on the self-conjugate slices): for real ``W`` and a real law ``p``,
    ``sum_l W^(l) p^(l) = sum_half weight * Re(W^(l) p^(l))``.
    """

    n: int
    n_states: int
    counts: IntArray
    shape: tuple[int, ...]
    index: IntArray
    phase: ComplexArray
    half: IntArray
    weight: FloatArray

    @property
    def size(self) -> int:
        return int(self.phase.shape[0])

    @property
    def ndim(self) -> int:
        """The lattice's axes: ``S - 1``, or ``sum_p (S_p - 1)`` for a product lattice (0: one
        point, the law is its generating function itself)."""
        return len(self.shape)


def lattice(n: int, n_states: int) -> Lattice:
    """The lattice of ``n`` agents over ``n_states`` states (``(M, S)`` phases: callers check
    :func:`lattice_size` against their memory first)."""
    counts = grid_counts(n_states, n)
    shape = (n + 1,) * (n_states - 1)
    if n_states == 1:
        index = np.zeros(counts.shape[0], dtype=np.int64)
        phase = np.ones((1, 1), dtype=np.complex128)
        half, weight = np.zeros(1, dtype=np.int64), np.ones(1)
    else:
        index = np.ravel_multi_index(tuple(counts[:, :-1].T), shape).astype(np.int64)
        ls = np.indices(shape).reshape(n_states - 1, -1).T  # (M, S-1)
        phase = np.ones((ls.shape[0], n_states), dtype=np.complex128)
        phase[:, :-1] = np.exp(2j * np.pi * ls / (n + 1))
        last = ls[:, -1]
        half = np.flatnonzero(2 * last <= n + 1)
        self_conj = (last[half] == 0) | (2 * last[half] == n + 1)
        weight = np.where(self_conj, 1.0, 2.0)
    return Lattice(n, n_states, counts, shape, index, phase, half, weight)


def product_lattice(sizes: tuple[int, ...], blocks: tuple[int, ...], counts: IntArray) -> Lattice:
    """The count lattice of a team of sub-populations: ``prod_p {0..N_p}^(S_p - 1)``, one axis
    per state but the last of each sub-population's block (``sizes[p] = N_p`` agents over
    ``blocks[p] = S_p`` states; ``counts: (C, X)`` the team's count vectors in
    :class:`~mftg_cli.finite.teamspace.TeamSpace` order).

    The generating function of the team's next counts at ``z_s = exp(2 pi i l_s / (N_p + 1))``
    (``s`` in ``p``'s block; 1 at the block's last state, whose count is ``N_p`` minus the
    others') is the multi-dimensional DFT of the law over the free counts, each below
    ``N_p + 1``: no aliasing, and one ``fftn`` over the axes recovers it, as for one population.
    The half spectrum is taken along the last axis, as in :func:`lattice`."""
    free: list[int] = []  # the state of each axis
    radix: list[int] = []
    s0 = 0
    for n, S in zip(sizes, blocks, strict=True):
        free += range(s0, s0 + S - 1)
        radix += [n + 1] * (S - 1)
        s0 += S
    X = s0
    shape = tuple(radix)
    if not shape:  # every sub-population has one state: one count vector, one lattice point
        return Lattice(sum(sizes), X, counts, shape, np.zeros(counts.shape[0], dtype=np.int64),
                       np.ones((1, X), dtype=np.complex128), np.zeros(1, dtype=np.int64),
                       np.ones(1))  # fmt: skip
    index = np.ravel_multi_index(tuple(counts[:, free].T), shape).astype(np.int64)
    ls = np.indices(shape).reshape(len(shape), -1).T  # (M, axes)
    phase = np.ones((ls.shape[0], X), dtype=np.complex128)
    for j, (s, r) in enumerate(zip(free, radix, strict=True)):
        phase[:, s] = np.exp(2j * np.pi * ls[:, j] / r)
    last, top = ls[:, -1], shape[-1]
    half = np.flatnonzero(2 * last <= top)
    self_conj = (last[half] == 0) | (2 * last[half] == top)
    weight = np.where(self_conj, 1.0, 2.0)
    return Lattice(sum(sizes), X, counts, shape, index, phase, half, weight)


def product_lattice_size(sizes: tuple[int, ...], blocks: tuple[int, ...]) -> int:
    """``M = prod_p (N_p + 1)^(S_p - 1)`` (an exact integer)."""
    m = 1
    for n, S in zip(sizes, blocks, strict=True):
        m *= lattice_size(n, S)
    return m


def product_lattice_bytes(sizes: tuple[int, ...], blocks: tuple[int, ...]) -> int:
    """Bytes :func:`product_lattice` allocates: phases ``(M, X)`` complex and the ``(M,
    axes)`` integer coordinates."""
    m = product_lattice_size(sizes, blocks)
    X, axes = sum(blocks), sum(S - 1 for S in blocks)
    return m * (16 * X + 8 * max(axes, 1))


def lattice_bytes(n: int, n_states: int) -> int:
    """Bytes :func:`lattice` allocates: the phases ``(M, S)`` complex and the ``(M, S - 1)``
    integer coordinates they come from."""
    m = lattice_size(n, n_states)
    return m * (16 * n_states + 8 * max(n_states - 1, 1))


def powers(z: ComplexArray, top: int) -> ComplexArray:
    """``z ** 0 .. z ** top``: ``z: (B, M)`` -> ``(B, top + 1, M)`` (repeated products)."""
    table = np.empty((z.shape[0], top + 1, z.shape[1]), dtype=np.complex128)
    table[:, 0] = 1.0
    if top >= 1:
        table[:, 1:] = z[:, None, :]
        np.cumprod(table[:, 1:], axis=1, out=table[:, 1:])
    return table


def pgf_laws(q: FloatArray, counts: IntArray, lat: Lattice) -> FloatArray:
    """The law of ``sum_s Multinomial(counts[b, s], q[b, s])`` from its generating function at
    the lattice phases and one FFT: ``q: (B, S, S')``, ``counts: (B, S)`` -> ``(B, C)`` (exact
    up to rounding, about 1e-16 absolute; tiny negative rounding clipped to 0). Cheaper than
    :func:`grouped_pmf` when the counts differ from state to state."""
    z = np.einsum("bsk,mk->bsm", q.astype(np.complex128), lat.phase)  # (B, S, M)
    k = counts[:, :, None]
    pgf = np.prod(np.power(np.abs(z), k) * np.exp(1j * k * np.angle(z)), axis=1)  # (B, M)
    if lat.ndim == 0:
        law = pgf.real.copy()
    else:
        axes = tuple(range(1, lat.ndim + 1))
        spec = np.fft.fftn(pgf.reshape(-1, *lat.shape), axes=axes).reshape(-1, lat.size)
        law = spec.real[:, lat.index] / lat.size
    out: FloatArray = np.clip(law, 0.0, None)
    return out


# --------------------------------------------------------------------------- supports
def _subsets(n: int) -> BoolArray:
    """``(2^n - 1, n)``: the non-empty subsets of ``range(n)`` as indicator rows."""
    ids = np.arange(1, 2**n)
    return ((ids[:, None] >> np.arange(n)[None, :]) & 1).astype(bool)


def support(counts: IntArray, edges: BoolArray, targets: IntArray) -> BoolArray:
    """Which next count vectors have positive probability (Gale's transport condition).

    ``counts: (B, S)`` agents now (per term), ``edges: (B, S, S')`` where an agent may move,
    ``targets: (C, S')`` -> ``(B, C)``. ``n'`` is reachable iff for every set ``U`` of next
    states, ``sum_{U} n' <= sum of c_s over terms s with an edge into U``.
    """
    subs = _subsets(targets.shape[1]).astype(np.int64)  # (U, S')
    demand = targets @ subs.T  # (C, U)
    touches = (edges.astype(np.int64) @ subs.T) > 0  # (B, S, U)
    supply = np.einsum("bs,bsu->bu", counts, touches.astype(np.int64))  # (B, U)
    out = np.empty((counts.shape[0], targets.shape[0]), dtype=bool)
    step = max(1, BLOCK // max(1, demand.size))
    for lo in range(0, counts.shape[0], step):
        hi = lo + step
        out[lo:hi] = np.all(demand[None, :, :] <= supply[lo:hi, None, :], axis=-1)
    return out


def support_bytes(n_terms: int, n_next: int, n_counts: int) -> int:
    """Bytes :func:`support` holds besides its output: the subsets and the demand table
    ``(C, 2^S' - 1)`` and one block of comparisons."""
    u = 2**n_next - 1
    return 8 * u * (n_next + n_counts + n_terms) + min(BLOCK, u * n_counts)


# --------------------------------------------------------------------------- fixed policies
def grouped_pmf(sizes: IntArray, probs: FloatArray) -> FloatArray:
    """``sizes: (P, M)``, ``probs: (P, M, S')`` -> ``(P, C(N, S'))``: the law of
    ``sum_m Multinomial(sizes[:, m], probs[:, m])``, one convolution per distinct size row."""
    n = int(sizes[0].sum())
    out = np.empty((sizes.shape[0], n_count_states(n, probs.shape[-1])))
    uniq, inv = np.unique(sizes, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    for u in range(uniq.shape[0]):
        rows = np.flatnonzero(inv == u)
        out[rows] = sum_multinomials_pmf(uniq[u], probs[rows])
    return out


# --------------------------------------------------------------------------- allocations
def merge_actions(K: FloatArray, available: BoolArray) -> IntArray:
    """``rep: (B, S, A)``: the first available action with the same kernel row, -1 if unavailable.

    ``K: (B, S, A, S')``. Agents taking actions with equal rows move alike, so how they split
    between them cannot matter: only representatives are allocated.
    """
    B, S, A, _ = K.shape
    rep = np.full((B, S, A), -1, dtype=np.int64)
    for s in range(S):
        for a in np.flatnonzero(available[s]):
            rep[:, s, a] = a
            for a2 in np.flatnonzero(available[s]):
                if a2 >= a:
                    break
                same = np.all(K[:, s, a, :] == K[:, s, a2, :], axis=-1) & (rep[:, s, a] == a)
                rep[same, s, a] = rep[same, s, a2]
    return rep


def classes(rep_row: IntArray) -> list[IntArray]:
    """Representative actions per state from one ``rep: (S, A)`` row."""
    return [np.unique(r[r >= 0]) for r in rep_row]


def n_allocations(c: IntArray, cls: list[IntArray]) -> int:
    """Allocations of ``c: (S,)`` agents over the merged actions ``cls``."""
    p = 1
    for s, cl in enumerate(cls):
        p *= comb(int(c[s]) + len(cl) - 1, len(cl) - 1)
    return p


def n_allocations_batch(counts: IntArray, rep: IntArray) -> FloatArray:
    """Allocations per state after merging equal actions: ``counts: (B, S)``, ``rep: (B, S, A)``
    -> ``(B,)``: ``prod_s C(c_s + A'_s - 1, A'_s - 1)`` with ``A'_s`` distinct representatives."""
    out = np.ones(counts.shape[0])
    for s in range(counts.shape[1]):
        row = rep[:, s, :]
        distinct = np.array([np.unique(x[x >= 0]).size for x in row])
        out *= np.array([comb(int(c) + d - 1, d - 1) for c, d in zip(counts[:, s], distinct,
                                                                       strict=True)])  # fmt: skip
    return out


def allocation_matrix(k: IntArray, cls: list[IntArray], comps: list[IntArray],
                      n_states: int, n_actions: int) -> IntArray:  # fmt: skip
    """``(B, S, A)`` action counts from flat allocation indices ``k: (B,)`` (C order over
    states, per state ``comps[s]``'s order)."""
    sizes = [x.shape[0] for x in comps]
    parts = np.unravel_index(k, sizes)
    out = np.zeros((k.shape[0], n_states, n_actions), dtype=np.int64)
    for s, cl in enumerate(cls):
        out[:, s, cl] = comps[s][parts[s]]
    return out


def allocation_laws(
    K: FloatArray, counts: IntArray, rep: IntArray, lat: Lattice, support: BoolArray | None = None
) -> tuple[IntArray, FloatArray]:
    """Every allocation of one team at one count vector and the law of its next counts.

    ``K: (S, A, S')`` the team's kernel at this state, ``counts: (S,)``, ``rep: (S, A)`` from
    :func:`merge_actions` (actions mapped to the first with the same row), ``lat`` the team's
    count lattice, ``support: (C,)`` where next counts can fall (entries elsewhere are rounding
    noise and set to 0). Returns ``alloc: (nA, S, A)`` and ``P: (nA, C)`` with allocations with
    equal laws merged (the first in order kept).
    """
    S, A = K.shape[0], K.shape[1]
    cls = classes(rep)
    comps = [grid_counts(len(cl), int(counts[s])) for s, cl in enumerate(cls)]
    m_lat = lat.size
    pgf = np.ones((1, m_lat), dtype=np.complex128)
    for s, cl in enumerate(cls):
        phi = K[s, cl, :].astype(np.complex128) @ lat.phase.T  # (A', M)
        c_s = int(counts[s])
        pw = powers(phi, c_s)  # (A', c_s + 1, M)
        a_s = np.ones((comps[s].shape[0], m_lat), dtype=np.complex128)
        for j in range(len(cl)):
            a_s *= pw[j, comps[s][:, j], :]
        pgf = (pgf[:, None, :] * a_s[None, :, :]).reshape(-1, m_lat)
    # PGF(l) = sum_c P(c) w^(l.c) with w = exp(2 pi i / (N + 1)), so P = FFT(PGF) / M.
    if lat.ndim == 0:
        law = pgf.real.copy()
    else:
        axes = tuple(range(1, lat.ndim + 1))
        spec = np.fft.fftn(pgf.reshape(-1, *lat.shape), axes=axes).reshape(-1, m_lat)
        law = spec.real[:, lat.index] / m_lat
    if support is not None:
        law[:, ~support] = 0.0
    np.clip(law, 0.0, None, out=law)
    keep = distinct_rows(law)
    alloc = allocation_matrix(keep, cls, comps, S, A)
    return alloc, law[keep]


def distinct_rows(P: FloatArray) -> IntArray:
    """Indices of the first row of each distinct row of ``P: (n, C)`` rounded to
    :data:`LAW_DECIMALS` decimals, ascending.

    Rows are grouped by a fixed random projection (a 1-d sort, much faster than sorting rows) and
    each row is then compared with its group's first; a row that differs (a projection collision)
    is kept as a class of its own, so merged rows are always equal.
    """
    R = np.round(P, LAW_DECIMALS) + 0.0  # + 0.0: -0.0 == 0.0 in the comparison
    w = np.random.default_rng(12).random(R.shape[1]) + 0.5
    _, first, inv = np.unique(R @ w, return_index=True, return_inverse=True)
    rep = first[inv.reshape(-1)]
    same = np.all(R == R[rep], axis=1)
    keep: IntArray = np.union1d(first, np.flatnonzero(~same))
    return keep


def expectations(
    K: FloatArray,
    cls: list[IntArray],
    comps: list[IntArray],
    what: ComplexArray,
    lat: Lattice,
) -> FloatArray:
    """``E[W(N')]`` for every allocation: ``(B, prod_s N_s)``, allocations in C order over states.

    ``K: (B, S, A, S')`` own kernels, ``comps[s]: (N_s, |cls[s]|)`` action counts at state
    ``s`` over its merged actions (lexicographic), ``what: (B, H)`` the FFT of the function
    ``W`` on the count lattice, on the half spectrum ``lat.half``. The law of an allocation is
    never formed: its generating function is a product over (state, action) of
    ``phi_{s,a}^{k[s,a]}`` and ``E[W] = Re sum_l W^(l) prod phi(l)^k / M``, tabulated per state
    and combined by products and one contraction over ``l``.
    """
    B = K.shape[0]
    phase = lat.phase[lat.half]  # (H, S')
    acc: ComplexArray = (what * lat.weight)[:, None, :]  # (B, 1, H): running product over states
    for s, cl in enumerate(cls):
        c_s = int(comps[s][0].sum())
        phi = np.einsum("bak,mk->bam", K[:, s, cl, :].astype(np.complex128), phase)  # (B, A', H)
        if len(cl) == 1:  # one allocation: only the c_s-th power is needed
            a_s = np.power(phi[:, :1], c_s)  # (B, 1, H)
        elif len(cl) == 2:  # comps are (0, c), (1, c - 1), ..., (c, 0)
            a_s = powers(phi[:, 0], c_s) * powers(phi[:, 1], c_s)[:, ::-1, :]
        else:
            a_s = np.ones((B, comps[s].shape[0], phase.shape[0]), dtype=np.complex128)
            for j in range(len(cl)):
                a_s *= powers(phi[:, j], c_s)[:, comps[s][:, j], :]
        if s == len(cls) - 1:
            e = np.matmul(acc, a_s.transpose(0, 2, 1))  # (B, P, N_s)
            return np.asarray(e.real.reshape(B, -1) / lat.size)
        acc = (acc[:, :, None, :] * a_s[:, None, :, :]).reshape(B, -1, phase.shape[0])
    raise AssertionError("a team has at least one state")
