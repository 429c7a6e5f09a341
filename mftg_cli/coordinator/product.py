"""Teams of several sub-populations: product grids, product candidate sets and tensor-product
interpolation (issue 18; paper, Conclusion: heterogeneous sub-populations).

A team of sub-populations ``1..P`` (:attr:`mftg_cli.game.compiled.Team.populations`) has the
mean field ``mu = (mu^1, ..., mu^P)``, a block vector whose block ``p`` is a distribution over
``p``'s own states. The coordinator layer sees its grid as the product of the sub-populations'
simplex grids (:mod:`mftg_cli.coordinator.simplex`), ``G = G_1 ... G_P`` points (``G_p`` at
resolution ``R_p``), listed in lexicographic order of the factor indices ``(i_1, ..., i_P)``:
``g = (...(i_1 G_2 + i_2) G_3 + ...) G_P + i_P``. A team of one sub-population is a product of
one factor: its grid, sets and interpolation are exactly those of a single simplex.

**Reachable sets.** Each agent stays in its sub-population, so a team's reachable set is the
product of its sub-populations' sets, each computed with the team's kernel restricted to that
block (evaluated at everyone's current mean fields). Its candidates are the tuples of one
candidate per sub-population (grid points within 1e-9 of the factor's set, and its vertices).

**Candidate codes** (what :mod:`mftg_cli.coordinator.dpkernel` walks): a tuple of grid points
is the product-grid point ``g < G``, and these come as runs of consecutive indices (one per
grid tuple of the first ``P - 1`` factors and run of the last factor); every other tuple is a
"vertex" slot ``G + s`` valued through its stencil, the tensor product of the factors' stencils
(a factor grid point is itself with weight 1; a factor vertex its Kuhn weights), ``S = S_1 ...
S_P`` entries (``S_p`` the states of factor ``p``). Exact for functions affine in each factor.

**Order of the candidates** (the tie rule's, see the README): grid tuples first, ascending
product-grid index; then the other tuples in lexicographic order of their positions (each
factor's candidates in its own order: grid points ascending, then vertices), the product being
taken two factors at a time: for three or more sub-populations ``(A x B) x C``, so the pairs of
``A x B`` count as one factor, in their own order, before ``C``.

Shapes (``n`` sets, ``L`` runs, ``V`` slots, ``S`` stencil entries): ``runs: (n, L, 2)``,
``nv: (n,)``, ``vidx, vw: (n, V, S)``, ``pair: (n, V, 2)`` (the two factors' codes of each slot).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from ..game.compiled import Team, TeamResolution
from .simplex import default_resolution, grid_size, kuhn_weights, simplex_grid

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: ``(runs, nv, vidx, vw)``: a batch of candidate sets as the max-min kernel reads them
Packed = tuple[IntArray, IntArray, IntArray, FloatArray]


# ----------------------------------------------------------------------------- resolutions
def resolutions(team: Team, R: TeamResolution) -> tuple[int, ...]:
    """One resolution per sub-population: ``R`` for each, or the tuple as given (checked)."""
    P = len(team.populations)
    if isinstance(R, int | np.integer):
        return (int(R),) * P
    Rs = tuple(int(r) for r in R)
    if len(Rs) != P:
        raise ValueError(f"{team.name}: {len(Rs)} resolutions for {P} sub-populations")
    return Rs


def default_team_resolution(team: Team) -> int:
    """The resolution of every sub-population of a team when nothing sets one: the per-size
    default of one simplex of the team's dimension (:func:`default_resolution` of
    ``1 + sum_p (S_p - 1)`` states: two 2-state sub-populations get 20, as three states do), so a
    product grid costs about what a simplex grid of its dimension does. A team of one
    population: the default of its states."""
    return default_resolution(1 + sum(p.n_states - 1 for p in team.populations))


def solver_resolution(team: Team, R: TeamResolution) -> TeamResolution:
    """What the solver passes around: the int of a one-population team (today's code path,
    unchanged), the per-sub-population tuple of a product team."""
    Rs = resolutions(team, R)
    return Rs[0] if len(Rs) == 1 else Rs


def team_resolution(team: Team, R: TeamResolution) -> int:
    """The team's one resolution number: ``R`` when every sub-population has it, else the
    finest (largest) of theirs (``Solution.resolution_blue``; the rest is in the tuple)."""
    return max(resolutions(team, R))


def describe(team: Team, R: TeamResolution) -> str:
    """``"20"``, or ``"A=10,B=20"`` when the sub-populations' resolutions differ."""
    Rs = resolutions(team, R)
    if len(set(Rs)) == 1:
        return str(Rs[0])
    return ",".join(f"{p.name}={r}" for p, r in zip(team.populations, Rs, strict=True))


def factor_sizes(team: Team, R: TeamResolution) -> tuple[int, ...]:
    """``(G_1, ..., G_P)``: each sub-population's grid size."""
    Rs = resolutions(team, R)
    return tuple(grid_size(p.n_states, r) for p, r in zip(team.populations, Rs, strict=True))


def team_grid_size(team: Team, R: TeamResolution) -> int:
    """``G = G_1 ... G_P`` (an exact Python integer, however large)."""
    return math.prod(factor_sizes(team, R))


def product_grid(blocks: Sequence[int], Rs: Sequence[int]) -> FloatArray:
    """``(G, X)``: the product of the simplex grids of ``blocks[p]`` states at ``Rs[p]``, in
    lexicographic order of the factor indices (one factor: :func:`simplex_grid` itself)."""
    grids = [simplex_grid(n, r) for n, r in zip(blocks, Rs, strict=True)]
    if len(grids) == 1:
        return grids[0]
    sizes = [g.shape[0] for g in grids]
    idx = np.indices(sizes).reshape(len(sizes), -1)  # C order: the last factor fastest
    return np.concatenate([g[i] for g, i in zip(grids, idx, strict=True)], axis=1)


def team_grid(team: Team, R: TeamResolution) -> FloatArray:
    """``(G, X)``: the team's grid (see the module docstring)."""
    return product_grid([p.n_states for p in team.populations], resolutions(team, R))


def factor_indices(team: Team, R: TeamResolution, g: IntArray) -> IntArray:
    """``(..., P)``: the factor grid indices of product-grid indices ``g: (...)``."""
    sizes = factor_sizes(team, R)
    return np.stack(np.unravel_index(np.asarray(g, dtype=np.int64), sizes), axis=-1)


# ----------------------------------------------------------------------------- interpolation
def product_kuhn(
    points: FloatArray, team: Team, R: TeamResolution
) -> tuple[IntArray, FloatArray]:
    """Tensor-product Kuhn interpolation on the team's grid: ``points: (..., X)`` block vectors
    -> product-grid indices and weights ``(..., S)``, ``S = S_1 ... S_P``, entries in
    lexicographic order of the factors' stencil entries, weights multiplied left to right (one
    factor: :func:`~mftg_cli.coordinator.simplex.kuhn_weights` itself)."""
    p = np.asarray(points, dtype=np.float64)
    Rs = resolutions(team, R)
    parts = [kuhn_weights(p[..., q.states], r) for q, r in zip(team.populations, Rs, strict=True)]
    if len(parts) == 1:
        return parts[0]
    sizes = factor_sizes(team, R)
    idx, w = parts[0]
    for (i2, w2), G2 in zip(parts[1:], sizes[1:], strict=True):
        idx = (idx[..., :, None] * G2 + i2[..., None, :]).reshape(*p.shape[:-1], -1)
        w = (w[..., :, None] * w2[..., None, :]).reshape(*p.shape[:-1], -1)
    return idx, w


def interpolate(
    values: FloatArray, points: FloatArray, team: Team, R: TeamResolution
) -> FloatArray:
    """Values ``(G,)`` on the team's grid interpolated at ``points: (..., X)``; ``(...)``."""
    idx, w = product_kuhn(points, team, R)
    return np.sum(np.asarray(values)[idx] * w, axis=-1)


# ----------------------------------------------------------------------------- product sets
def _counts(runs: IntArray, nv: IntArray) -> tuple[IntArray, IntArray, IntArray]:
    """Per set: grid candidates, non-empty runs and candidates in all."""
    width = runs[..., 1] - runs[..., 0] + 1
    n_grid = np.where(width > 0, width, 0).sum(axis=-1)
    n_runs = (width > 0).sum(axis=-1)
    return n_grid, n_runs, n_grid + nv


#: product sets per chunk of :func:`_combine_kernel`'s parallel loop (scratch arrays per chunk)
COMBINE_CHUNK = 64


@njit(cache=True, parallel=True, nogil=True)
def _combine_kernel(  # type: ignore[no-untyped-def]
    ia, ib, a_runs, a_nv, a_vidx, a_vw, b_runs, b_nv, b_vidx, b_vw, G_A, G_B, na_max, nb_max,
    out_runs, out_nv, out_vidx, out_vw, out_pair,
):  # fmt: skip
    """The product of A set ``ia[k]`` and B set ``ib[k]`` for every ``k`` (module docstring):
    runs, then the other tuples in lexicographic order of positions with their stencils.
    ``na_max``/``nb_max``: the most grid candidates of an A / B set (scratch sizes)."""
    n = ia.shape[0]
    n_chunks = (n + COMBINE_CHUNK - 1) // COMBINE_CHUNK
    for c in prange(n_chunks):
        ga = np.empty(max(na_max, 1), dtype=np.int64)
        gb = np.empty(max(nb_max, 1), dtype=np.int64)
        for k in range(c * COMBINE_CHUNK, min(n, (c + 1) * COMBINE_CHUNK)):
            _combine_one(
                ia[k], ib[k], a_runs, a_nv, a_vidx, a_vw, b_runs, b_nv, b_vidx, b_vw, G_A, G_B,
                ga, gb, k, out_runs, out_nv, out_vidx, out_vw, out_pair,
            )  # fmt: skip


@njit(cache=True, inline="always")
def _stencil_entry(  # type: ignore[no-untyped-def]
    i, n_grid, grid, vidx, vw, s, e
):  # fmt: skip
    """Entry ``e`` of one factor's stencil at its position ``i`` in set ``s``: a grid
    candidate (``i < n_grid``) is itself with weight 1 at ``e = 0`` (0 elsewhere), a vertex
    ``i - n_grid`` its interpolation stencil's ``(index, weight)``."""
    if i < n_grid:
        return grid[i], 1.0 if e == 0 else 0.0
    return vidx[s, i - n_grid, e], vw[s, i - n_grid, e]


@njit(cache=True, inline="always")
def _combine_one(  # type: ignore[no-untyped-def]
    sa, sb, a_runs, a_nv, a_vidx, a_vw, b_runs, b_nv, b_vidx, b_vw, G_A, G_B, ga, gb, k,
    out_runs, out_nv, out_vidx, out_vw, out_pair,
):  # fmt: skip
    """Product set ``k`` of :func:`_combine_kernel` (``ga``, ``gb``: scratch)."""
    SA = a_vidx.shape[2]
    SB = b_vidx.shape[2]
    L = out_runs.shape[1]
    V = out_vidx.shape[1]
    # each factor's grid candidates in order (runs are ascending and disjoint)
    na = 0
    for r in range(a_runs.shape[1]):
        for g in range(a_runs[sa, r, 0], a_runs[sa, r, 1] + 1):
            ga[na] = g
            na += 1
    nb = 0
    for r in range(b_runs.shape[1]):
        for g in range(b_runs[sb, r, 0], b_runs[sb, r, 1] + 1):
            gb[nb] = g
            nb += 1
    # grid tuples: per A grid point, B's runs shifted into the product index
    nr = 0
    for i in range(na):
        base = ga[i] * G_B
        for r in range(b_runs.shape[1]):
            lo = b_runs[sb, r, 0]
            hi = b_runs[sb, r, 1]
            if hi >= lo:
                out_runs[k, nr, 0] = base + lo
                out_runs[k, nr, 1] = base + hi
                nr += 1
    for r in range(nr, L):
        out_runs[k, r, 0] = 0
        out_runs[k, r, 1] = -1
    # the other tuples: positions (i, j) in lexicographic order, not both on the grid; a grid
    # candidate's stencil is itself with weight 1 (the other entries weight 0)
    s = 0
    for i in range(na + a_nv[sa]):
        for j in range(nb + b_nv[sb]):
            if i < na and j < nb:
                continue
            for ea in range(SA):
                xa, wa = _stencil_entry(i, na, ga, a_vidx, a_vw, sa, ea)
                for eb in range(SB):
                    xb, wb = _stencil_entry(j, nb, gb, b_vidx, b_vw, sb, eb)
                    out_vidx[k, s, ea * SB + eb] = xa * G_B + xb
                    out_vw[k, s, ea * SB + eb] = wa * wb
            out_pair[k, s, 0] = ga[i] if i < na else G_A + (i - na)
            out_pair[k, s, 1] = gb[j] if j < nb else G_B + (j - nb)
            s += 1
    out_nv[k] = s
    # unused slots repeat slot 0 (as a single set's padded vertices do)
    for s2 in range(s, V):
        for e in range(SA * SB):
            out_vidx[k, s2, e] = out_vidx[k, 0, e]
            out_vw[k, s2, e] = out_vw[k, 0, e]
        out_pair[k, s2, 0] = out_pair[k, 0, 0]
        out_pair[k, s2, 1] = out_pair[k, 0, 1]


def combine(
    A: Packed, ia: IntArray, G_A: int, B: Packed, ib: IntArray, G_B: int
) -> tuple[Packed, IntArray]:
    """The product sets ``A[ia[k]] x B[ib[k]]`` on the ``G_A x G_B`` product grid:
    ``((runs, nv, vidx, vw), pair)`` in the layout of the module docstring."""
    a_runs, a_nv, a_vidx, a_vw = A
    b_runs, b_nv, b_vidx, b_vw = B
    ia = np.ascontiguousarray(ia, dtype=np.int64)
    ib = np.ascontiguousarray(ib, dtype=np.int64)
    ga, _, ca = _counts(a_runs, a_nv)
    gb, rb, cb = _counts(b_runs, b_nv)
    n = ia.shape[0]
    L = max(1, int((ga[ia] * rb[ib]).max(initial=0)))
    V = max(1, int((ca[ia] * cb[ib] - ga[ia] * gb[ib]).max(initial=0)))
    S = a_vidx.shape[2] * b_vidx.shape[2]
    runs = np.empty((n, L, 2), dtype=np.int64)
    nv = np.empty(n, dtype=np.int64)
    vidx = np.empty((n, V, S), dtype=np.int64)
    vw = np.empty((n, V, S))
    pair = np.empty((n, V, 2), dtype=np.int64)
    if n:
        _combine_kernel(
            ia, ib, np.ascontiguousarray(a_runs), np.ascontiguousarray(a_nv),
            np.ascontiguousarray(a_vidx), np.ascontiguousarray(a_vw),
            np.ascontiguousarray(b_runs), np.ascontiguousarray(b_nv),
            np.ascontiguousarray(b_vidx), np.ascontiguousarray(b_vw),
            int(G_A), int(G_B), int(ga.max(initial=0)), int(gb.max(initial=0)),
            runs, nv, vidx, vw, pair,
        )  # fmt: skip
    return (runs, nv, vidx, vw), pair


def product_sets(
    factors: Sequence[Packed], ids: IntArray, sizes: Sequence[int]
) -> tuple[Packed, list[IntArray]]:
    """The product sets of ``n`` tuples of factor sets ``ids: (n, P)`` (factor ``p``'s sets
    ``factors[p]``, grid sizes ``sizes``), two factors at a time: the packed sets and, per
    combination, its ``pair: (n, V_c, 2)`` (decoded by :func:`factor_codes`)."""
    cur, G = factors[0], int(sizes[0])
    cur_ids = np.ascontiguousarray(ids[:, 0])
    pairs: list[IntArray] = []
    for p in range(1, len(factors)):
        cur, pair = combine(cur, cur_ids, G, factors[p], ids[:, p], int(sizes[p]))
        pairs.append(pair)
        cur_ids = np.arange(ids.shape[0], dtype=np.int64)
        G *= int(sizes[p])
    return cur, pairs


def factor_codes(
    codes: IntArray, sets: IntArray, pairs: Sequence[IntArray], sizes: Sequence[int]
) -> IntArray:
    """``(N, P)``: each factor's candidate code (its grid index ``< G_p``, or ``G_p`` + its
    vertex slot) of the product candidates ``codes: (N,)`` of product sets ``sets: (N,)``."""
    P = len(sizes)
    N = codes.shape[0]
    out = np.empty((N, P), dtype=np.int64)
    cur = np.asarray(codes, dtype=np.int64).copy()
    G_total = math.prod(int(g) for g in sizes)
    for p in range(P - 1, 0, -1):
        G_left = G_total // int(sizes[p])
        G_p = int(sizes[p])
        grid = cur < G_total
        left = np.empty(N, dtype=np.int64)
        right = np.empty(N, dtype=np.int64)
        left[grid], right[grid] = np.divmod(cur[grid], G_p)
        off = ~grid
        if off.any():
            pr = pairs[p - 1][sets[off], cur[off] - G_total]
            left[off], right[off] = pr[:, 0], pr[:, 1]
        out[:, p] = right
        cur, G_total = left, G_left
    out[:, 0] = cur
    return out
