"""Reachable sets of mean fields (paper: "Reachable Sets", appendix "convex hull" proposition).

From mean field ``m: (S,)`` under kernel ``P: (S, A, S')`` a team reaches
``R = { m P(pi) : pi local policy } = conv{ m P(pi_k) : pi_k pure } = sum_s m_s conv{P[s, a]}``
(a Minkowski sum of per-state polytopes). For the solver a reachable set is described by

- its vertices (extreme points, duplicates removed) and, for each, a pure local policy reaching it;
- the grid points inside it, as one run of consecutive lexicographic grid indices per *row*
  (a row fixes all counts but the last two, so it is a line on which a convex set is an interval).

A grid point counts as inside when it is within ``tol = 1e-9`` of the set, measured along the
grid's coordinate directions (``mu(x1)`` for two states; within ``tol`` of the polygon in both
``mu(x1)`` and ``mu(x2)`` for three; within ``tol`` of every facet's half-space, and of the affine
hull for a flat set, for four or more). An admitted point is then within a few ``tol`` (L1) of
the set, except next to a sharp corner of a thin set, where a point within ``tol`` of each
facet can be further: the policy reconstruction (:mod:`.policies`) falls back on an LP there
and the solver refuses a policy missing its target by more than ``10 * REPRODUCE_TOL``.

Degenerate mean fields (4 or more states, :func:`kept_actions`): a set is computed on the
actions whose scaled images ``m(x) P[x, u]`` are more than ``EDGE_TOL = 1e-12`` apart, per state
(one action for a state without mass or of negligible mass, one per repeated image): the
polytope found is inside the true set and within ``S * EDGE_TOL`` of it (Euclidean), so every
candidate is reached by a policy on those actions and no point of the true set is missed (the
loss is far below ``tol``). Flat sets (dimension below ``S - 1``) are handled in their affine
hull (its dimension from the independent scaled edges; qhull, in the reference, on the
projection onto it).

Shapes (``n`` sets, ``V`` padded vertex slots, ``S`` states, ``L`` rows):
``vertices: (n, V, S)``, ``n_vertices: (n,)``, ``vertex_policy: (n, V)`` (index into
``Team.pure_policies``), ``runs: (n, L, 2)`` inclusive ``[lo, hi]`` grid-index ranges, empty when
``hi < lo``. Unused vertex slots repeat vertex 0, so maxima and minima over slots are unaffected.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from .simplex import grid_counts

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

TOL = 1e-9  # a grid point this close to a reachable set is a candidate
DUP_TOL = 1e-12  # vertices closer than this are one vertex


@dataclass
class ReachableSets:
    """A batch of reachable sets; see the module docstring for shapes."""

    vertices: FloatArray
    n_vertices: IntArray
    vertex_policy: IntArray
    runs: IntArray

    def __len__(self) -> int:
        return int(self.vertices.shape[0])


def pure_index_table(available: BoolArray) -> tuple[IntArray, IntArray]:
    """``(pos, stride)``: pure policy index ``k = sum_s pos[s, a_s] * stride[s]``.

    The same order as ``Team.pure_policies``."""
    S, A = available.shape
    pos = np.full((S, A), -1, dtype=np.int64)
    sizes = available.sum(axis=1)
    for s in range(S):
        pos[s, available[s]] = np.arange(int(sizes[s]))
    stride = np.ones(S, dtype=np.int64)
    for s in range(S - 2, -1, -1):
        stride[s] = stride[s + 1] * sizes[s + 1]
    return pos, stride


def _pure_index(choice: IntArray, available: BoolArray) -> IntArray:
    """``choice: (..., S)`` action per state -> pure policy index ``(...)``."""
    pos, stride = pure_index_table(available)
    S = available.shape[0]
    return np.sum(pos[np.arange(S), choice] * stride, axis=-1)


@lru_cache(maxsize=16)
def row_layout(n_states: int, resolution: int) -> tuple[IntArray, IntArray]:
    """Rows of the grid: ``(start, length)`` per row, rows in lexicographic order.

    A row fixes the first ``S - 2`` counts; its points, with the second-to-last count ascending,
    are consecutive grid indices. One row for ``S <= 2``.
    """
    if n_states <= 2:
        return np.zeros(1, dtype=np.int64), np.array([resolution + 1 if n_states == 2 else 1])
    k = grid_counts(n_states, resolution)
    prefix_start = np.flatnonzero(k[:, -2] == 0)
    lengths = resolution - k[prefix_start, :-2].sum(axis=1) + 1
    return prefix_start.astype(np.int64), lengths.astype(np.int64)


def reachable_sets(
    P: FloatArray, m: FloatArray, available: BoolArray, resolution: int, tol: float = TOL
) -> ReachableSets:
    """Reachable sets for a batch: ``P: (n, S, A, S')`` kernels, ``m: (n, S)`` own mean fields."""
    S = P.shape[1]
    if S <= 2:
        return _sets_1d(P, m, available, resolution, tol)
    if S == 3:
        return _sets_2d_fast(P, m, available, resolution, tol)
    return _sets_nd(P, m, available, resolution, tol)


# ----------------------------------------------------------------------------- 1 and 2 states
def _sets_1d(
    P: FloatArray, m: FloatArray, available: BoolArray, R: int, tol: float
) -> ReachableSets:
    n, S = m.shape
    if S == 1:
        vert = np.ones((n, 1, 1))
        choice = np.argmax(available, axis=1)[None, :].repeat(n, axis=0)
        return ReachableSets(
            vert,
            np.ones(n, dtype=np.int64),
            _pure_index(choice, available)[:, None],
            np.zeros((n, 1, 2), dtype=np.int64),
        )
    x = P[:, :, :, 0]  # (n, S, A): probability of landing in state 0
    lo_c = np.argmin(np.where(available, x, np.inf), axis=2)  # (n, S)
    hi_c = np.argmax(np.where(available, x, -np.inf), axis=2)
    ar = np.arange(S)
    lo_pt = np.einsum("ns,nsy->ny", m, P[np.arange(n)[:, None], ar, lo_c])
    hi_pt = np.einsum("ns,nsy->ny", m, P[np.arange(n)[:, None], ar, hi_c])
    two = (hi_pt[:, 0] - lo_pt[:, 0]) > DUP_TOL
    vert = np.stack([lo_pt, np.where(two[:, None], hi_pt, lo_pt)], axis=1)
    pol = np.stack(
        [_pure_index(lo_c, available), _pure_index(np.where(two[:, None], hi_c, lo_c), available)],
        axis=1,
    )
    lo = np.ceil(R * (lo_pt[:, 0] - tol)).astype(np.int64)
    hi = np.floor(R * (hi_pt[:, 0] + tol)).astype(np.int64)
    runs = np.stack([np.clip(lo, 0, R), np.clip(hi, 0, R)], axis=1)[:, None, :]
    return ReachableSets(vert, 1 + two.astype(np.int64), pol, runs)


# ----------------------------------------------------------------------------- 3 states
def _sets_2d(
    P: FloatArray, m: FloatArray, available: BoolArray, R: int, tol: float
) -> ReachableSets:
    """Polygon vertices from the Minkowski structure: between consecutive critical directions
    (normals of the per-state edges) the support point is a fixed pure combination."""
    n, S = P.shape[:2]
    q = P[..., :2]  # (n, S, A, 2) planar coordinates (p0, p1)
    angles = []
    for s in range(S):
        acts = np.flatnonzero(available[s])
        for i, a in enumerate(acts):
            for b in acts[i + 1 :]:
                d = q[:, s, b] - q[:, s, a]
                ok = np.hypot(d[:, 0], d[:, 1]) > 1e-15
                th = np.arctan2(d[:, 1], d[:, 0]) + np.pi / 2
                angles.append(np.where(ok, np.mod(th, 2 * np.pi), np.nan))
                angles.append(np.where(ok, np.mod(th + np.pi, 2 * np.pi), np.nan))
    if angles:
        ang = np.sort(np.stack(angles, axis=1), axis=1)  # NaN last
    else:
        ang = np.full((n, 0), np.nan)
    M = ang.shape[1]
    n_valid = np.sum(~np.isnan(ang), axis=1)
    # arcs: (ang[k], ang[k+1]) and the wrap-around arc; a zero-width arc is no arc
    if M:
        nxt = np.concatenate([ang[:, 1:], np.full((n, 1), np.nan)], axis=1)
        last = np.clip(n_valid - 1, 0, None)
        wrap_end = ang[:, 0] + 2 * np.pi
        nxt[np.arange(n), last] = wrap_end
        arc_ok = (~np.isnan(ang)) & (~np.isnan(nxt)) & (nxt - ang > 1e-12)
        mid = 0.5 * (ang + nxt)
    else:
        arc_ok = np.zeros((n, 0), dtype=bool)
        mid = np.zeros((n, 0))
    # a set with no valid arc is a single point: use one arbitrary direction
    none = ~arc_ok.any(axis=1)
    mid = np.concatenate([mid, np.zeros((n, 1))], axis=1)
    arc_ok = np.concatenate([arc_ok, none[:, None]], axis=1)
    u = np.stack([np.cos(mid), np.sin(mid)], axis=-1)  # (n, M+1, 2)
    score = np.einsum("nsad,nkd->nksa", q, u)
    score = np.where(available[None, None], score, -np.inf)
    choice = np.argmax(score, axis=3)  # (n, M+1, S)
    pts = np.einsum(
        "ns,nksy->nky", m, P[np.arange(n)[:, None, None], np.arange(S)[None, None, :], choice]
    )
    pol = _pure_index(choice, available)
    # compact: keep valid arcs, drop consecutive (cyclic) duplicates
    verts, pols, counts = _compact_cyclic(pts, pol, arc_ok)
    runs = _runs_2d(verts, counts, R, tol)
    return ReachableSets(verts, counts, pols, runs)


def _compact_cyclic(
    pts: FloatArray, pol: IntArray, ok: BoolArray
) -> tuple[FloatArray, IntArray, IntArray]:
    n, K = pts.shape[:2]
    order = np.argsort(~ok, axis=1, kind="stable")  # valid first, in angular order
    pts = np.take_along_axis(pts, order[..., None], axis=1)
    pol = np.take_along_axis(pol, order, axis=1)
    nv = ok.sum(axis=1)
    keep = np.arange(K)[None, :] < nv[:, None]
    prev = np.roll(pts, 1, axis=1)
    # the cyclic predecessor of slot 0 is slot nv-1
    prev[:, 0] = pts[np.arange(n), np.clip(nv - 1, 0, None)]
    dup = np.max(np.abs(pts - prev), axis=2) <= DUP_TOL
    dup[:, 0] &= nv > 1
    keep &= ~dup
    # a set whose vertices were all duplicates of each other keeps its first
    keep[:, 0] |= ~keep.any(axis=1)
    counts = keep.sum(axis=1).astype(np.int64)
    order = np.argsort(~keep, axis=1, kind="stable")
    pts = np.take_along_axis(pts, order[..., None], axis=1)
    pol = np.take_along_axis(pol, order, axis=1)
    V = int(counts.max())
    pts, pol = pts[:, :V].copy(), pol[:, :V].copy()
    pad = np.arange(V)[None, :] >= counts[:, None]
    pts[pad] = np.broadcast_to(pts[:, :1], pts.shape)[pad]
    pol[pad] = np.broadcast_to(pol[:, :1], pol.shape)[pad]
    return pts, pol, counts


def _runs_2d(verts: FloatArray, counts: IntArray, R: int, tol: float) -> IntArray:
    """Grid runs of convex polygons (vertices in cyclic order, padded by repeating vertex 0)."""
    n, V, _ = verts.shape
    x, y = verts[..., 0], verts[..., 1]
    c = (np.arange(R + 1) / R)[None, :, None]  # (1, L, 1) row coordinate p0 = k0 / R
    nxt = (np.arange(V)[None, :] + 1) % counts[:, None]  # cyclic successor among real vertices
    ax, ay = x[:, None, :], y[:, None, :]
    bx = np.take_along_axis(x, nxt, axis=1)[:, None, :]
    by = np.take_along_axis(y, nxt, axis=1)[:, None, :]
    # each edge clipped to the row's slab |p0 - c| <= tol (as the compiled kernel)
    x1 = np.maximum(np.minimum(ax, bx), c - tol)
    x2 = np.minimum(np.maximum(ax, bx), c + tol)
    spans = x1 <= x2
    dx = bx - ax
    slanted = np.abs(dx) > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        y1 = np.where(slanted, ay + (x1 - ax) * (by - ay) / dx, np.minimum(ay, by))
        y2 = np.where(slanted, ay + (x2 - ax) * (by - ay) / dx, np.maximum(ay, by))
    ylo = np.where(spans, np.minimum(y1, y2), np.inf).min(axis=2)
    yhi = np.where(spans, np.maximum(y1, y2), -np.inf).max(axis=2)
    in_rows = np.isfinite(ylo)
    k0 = np.arange(R + 1)
    lo = np.maximum(np.ceil(R * (ylo - tol)), 0)
    hi = np.minimum(np.floor(R * (yhi + tol)), (R - k0)[None, :])
    ok = in_rows & np.isfinite(ylo) & (hi >= lo)
    start, _ = row_layout(3, R)
    runs = np.empty((n, R + 1, 2), dtype=np.int64)
    runs[..., 0] = np.where(ok, start[None, :] + np.where(ok, lo, 0), 0).astype(np.int64)
    runs[..., 1] = np.where(ok, start[None, :] + np.where(ok, hi, 0), -1).astype(np.int64)
    return runs


# ----------------------------------------------------------------------------- general
def hull_of_points(pts: FloatArray) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """Extreme points of ``pts: (K, S)`` (all on the simplex), handling lower-dimensional hulls.

    Returns ``(vertex_rows, center, basis, equations)``: indices into ``pts`` of the extreme
    points, the affine hull as ``center + span(basis)`` (``basis: (r, S)`` orthonormal), and the
    facet inequalities ``equations @ [z, 1] <= 0`` in the basis coordinates ``z`` (``r >= 2``),
    or the interval ``[zmin, zmax]`` as two rows for ``r == 1``.
    """
    center = pts.mean(axis=0)
    _, sv, vt = np.linalg.svd(pts - center, full_matrices=False)
    r = int(np.sum(sv > 1e-10))
    basis = vt[:r]
    z = (pts - center) @ basis.T
    if r == 0:
        return np.array([0]), center, basis, np.zeros((0, 1))
    if r == 1:
        i0, i1 = int(np.argmin(z[:, 0])), int(np.argmax(z[:, 0]))
        eq = np.array([[-1.0, z[i0, 0]], [1.0, -z[i1, 0]]])
        return np.array([i0, i1]), center, basis, eq
    from scipy.spatial import ConvexHull, QhullError  # the reference path only (slow import)

    try:
        hull = ConvexHull(z)
    except QhullError:  # numerically flat beyond the SVD's judgement: joggle
        hull = ConvexHull(z, qhull_options="QJ")
    return np.asarray(hull.vertices, dtype=np.int64), center, basis, hull.equations


def _sets_general(
    P: FloatArray, m: FloatArray, available: BoolArray, R: int, tol: float
) -> ReachableSets:
    n, S = P.shape[:2]
    choices = [np.flatnonzero(available[s]) for s in range(S)]
    # the same order as Team.pure_policies, so a row index is a pure-policy index
    pure = np.array(list(itertools.product(*choices)), dtype=np.int64)  # (K, S)
    grid = grid_counts(S, R) / R
    start, length = row_layout(S, R)
    row_of = np.repeat(np.arange(start.size), length)
    verts_l: list[FloatArray] = []
    pol_l: list[IntArray] = []
    runs = np.zeros((n, start.size, 2), dtype=np.int64)
    runs[..., 1] = -1
    for b in range(n):
        imgs = np.einsum("s,ksy->ky", m[b], P[b][np.arange(S)[None, :], pure])  # (K, S)
        # duplicates first (e.g. states with zero mass): keep the first pure policy of each point
        _, first = np.unique(np.round(imgs / DUP_TOL).astype(np.int64), axis=0, return_index=True)
        first = np.sort(first)
        vrows, center, basis, eq = hull_of_points(imgs[first])
        vidx = first[vrows]
        order = np.lexsort(imgs[vidx].T[::-1])
        vidx = vidx[order]
        verts_l.append(imgs[vidx])
        pol_l.append(vidx)
        # membership of grid points
        d = grid - center
        zg = d @ basis.T
        resid = np.linalg.norm(d - zg @ basis, axis=1) if basis.size else np.linalg.norm(d, axis=1)
        inside = resid <= tol
        if eq.shape[0]:
            inside &= np.all(zg @ eq[:, :-1].T + eq[:, -1] <= tol, axis=1)
        hits = np.flatnonzero(inside)
        if hits.size:
            rows = row_of[hits]
            lo = np.full(start.size, np.iinfo(np.int64).max)
            hi = np.full(start.size, -1)
            np.minimum.at(lo, rows, hits)
            np.maximum.at(hi, rows, hits)
            has = hi >= 0
            runs[b, has, 0] = lo[has]
            runs[b, has, 1] = hi[has]
    V = max(v.shape[0] for v in verts_l)
    verts = np.empty((n, V, S))
    pols = np.empty((n, V), dtype=np.int64)
    counts = np.empty(n, dtype=np.int64)
    for b, (v, p) in enumerate(zip(verts_l, pol_l, strict=True)):
        k = v.shape[0]
        counts[b] = k
        verts[b, :k], pols[b, :k] = v, p
        verts[b, k:], pols[b, k:] = v[0], p[0]
    return ReachableSets(verts, counts, pols, runs)


def candidate_mask(sets: ReachableSets, b: int, n_grid: int) -> BoolArray:
    """``(G,)`` the grid candidates of set ``b`` (for tests and references)."""
    mask = np.zeros(n_grid, dtype=bool)
    for lo, hi in sets.runs[b]:
        if hi >= lo:
            mask[lo : hi + 1] = True
    return mask


__all__ = [
    "TOL",
    "ReachableSets",
    "candidate_mask",
    "hull_of_points",
    "pure_index_table",
    "reachable_sets",
    "row_layout",
]


# ----------------------------------------------------------------------------- 3 states, compiled
#: sets per chunk of the parallel loop of :func:`_sets_2d_kernel` (scratch arrays per chunk)
SETS_CHUNK = 256


@njit(cache=True, parallel=True, nogil=True)
def _sets_2d_kernel(  # type: ignore[no-untyped-def]
    P, m, acts, n_acts, pos, stride, R, tol, row_start, out_v, out_pol, out_nv, out_runs
):  # fmt: skip
    n, S = m.shape
    Vmax = out_v.shape[1]
    n_chunks = (n + SETS_CHUNK - 1) // SETS_CHUNK
    for ch in prange(n_chunks):
        ang = np.empty(Vmax)
        mids = np.empty(Vmax + 1)
        pts = np.empty((Vmax + 1, S))
        pidx = np.empty(Vmax + 1, dtype=np.int64)
        choice = np.empty(S, dtype=np.int64)
        ylo_r = np.empty(R + 1)
        yhi_r = np.empty(R + 1)
        for b in range(ch * SETS_CHUNK, min(n, (ch + 1) * SETS_CHUNK)):
            _one_set_2d(
                P, m, acts, n_acts, pos, stride, R, tol, row_start, out_v, out_pol, out_nv,
                out_runs, b, ang, mids, pts, pidx, choice, ylo_r, yhi_r,
            )  # fmt: skip


@njit(cache=True, inline="always")
def _one_set_2d(  # type: ignore[no-untyped-def]
    P, m, acts, n_acts, pos, stride, R, tol, row_start, out_v, out_pol, out_nv, out_runs, b,
    ang, mids, pts, pidx, choice, ylo_r, yhi_r,
):  # fmt: skip
    """Set ``b`` of :func:`_sets_2d_kernel` (the rest: scratch arrays)."""
    S = m.shape[1]
    Vmax = out_v.shape[1]
    cnt = 0
    for s in range(S):
        for i in range(n_acts[s]):
            for j in range(i + 1, n_acts[s]):
                a, c = acts[s, i], acts[s, j]
                dx = P[b, s, c, 0] - P[b, s, a, 0]
                dy = P[b, s, c, 1] - P[b, s, a, 1]
                if np.hypot(dx, dy) > 1e-15:
                    th = np.arctan2(dy, dx) + np.pi / 2
                    ang[cnt] = th % (2 * np.pi)
                    ang[cnt + 1] = (th + np.pi) % (2 * np.pi)
                    cnt += 2
    # ascending (insertion sort: the same values as np.sort)
    for k in range(1, cnt):
        x = ang[k]
        q = k
        while q > 0 and ang[q - 1] > x:
            ang[q] = ang[q - 1]
            q -= 1
        ang[q] = x
    srt = ang
    nm = 0
    for k in range(cnt):
        a1 = srt[k + 1] if k + 1 < cnt else srt[0] + 2 * np.pi
        if a1 - srt[k] > 1e-12:
            mids[nm] = 0.5 * (srt[k] + a1)
            nm += 1
    if nm == 0:
        mids[0] = 0.0
        nm = 1
    # support points of the arcs, in angular order
    for k in range(nm):
        ux, uy = np.cos(mids[k]), np.sin(mids[k])
        idx = 0
        for s in range(S):
            best = -np.inf
            ba = acts[s, 0]
            for i in range(n_acts[s]):
                a = acts[s, i]
                sc = P[b, s, a, 0] * ux + P[b, s, a, 1] * uy
                if sc > best:
                    best = sc
                    ba = a
            choice[s] = ba
            idx += pos[s, ba] * stride[s]
        for y in range(S):
            acc = 0.0
            for s in range(S):
                acc += m[b, s] * P[b, s, choice[s], y]
            pts[k, y] = acc
        pidx[k] = idx
    # drop each point equal to its cyclic predecessor (as _compact_cyclic does)
    nv = 0
    for k in range(nm):
        prev = k - 1 if k > 0 else nm - 1
        d = 0.0
        for y in range(S):
            d = max(d, abs(pts[k, y] - pts[prev, y]))
        if d <= 1e-12 and not (k == 0 and nm == 1):
            continue
        for y in range(S):
            out_v[b, nv, y] = pts[k, y]
        out_pol[b, nv] = pidx[k]
        nv += 1
    if nv == 0:
        for y in range(S):
            out_v[b, 0, y] = pts[0, y]
        out_pol[b, 0] = pidx[0]
        nv = 1
    out_nv[b] = nv
    for k in range(nv, Vmax):
        for y in range(S):
            out_v[b, k, y] = out_v[b, 0, y]
        out_pol[b, k] = out_pol[b, 0]
    # grid runs, one per row k0 (p0 = k0 / R): per row, the extent in p1 of the polygon's part
    # in the slab |p0 - k0 / R| <= tol, over the edges, each clipped to the slab (a nearly
    # vertical edge, e.g. from a state of tiny mass, then counts in full: a row within tol of
    # it sees its whole height). Each edge visits only the rows its p0-range reaches (with one
    # row of slack each side), so the extremes are over the same edges as a scan of all.
    for k0 in range(R + 1):
        out_runs[b, k0, 0] = 0
        out_runs[b, k0, 1] = -1
        ylo_r[k0] = np.inf
        yhi_r[k0] = -np.inf
    for e in range(nv):
        f = (e + 1) % nv
        ax, ay = out_v[b, e, 0], out_v[b, e, 1]
        bx, by = out_v[b, f, 0], out_v[b, f, 1]
        ex_lo, ex_hi = min(ax, bx), max(ax, bx)
        k_first = max(0, int(np.floor((ex_lo - tol) * R)) - 1)
        k_last = min(R, int(np.ceil((ex_hi + tol) * R)) + 1)
        for k0 in range(k_first, k_last + 1):
            c = k0 / R
            x1 = max(ex_lo, c - tol)
            x2 = min(ex_hi, c + tol)
            if x1 > x2:
                continue
            dx = bx - ax
            if abs(dx) > 0:
                y1 = ay + (x1 - ax) * (by - ay) / dx
                y2 = ay + (x2 - ax) * (by - ay) / dx
                ylo_r[k0] = min(ylo_r[k0], min(y1, y2))
                yhi_r[k0] = max(yhi_r[k0], max(y1, y2))
            else:
                ylo_r[k0] = min(ylo_r[k0], min(ay, by))
                yhi_r[k0] = max(yhi_r[k0], max(ay, by))
    for k0 in range(R + 1):
        ylo, yhi = ylo_r[k0], yhi_r[k0]
        if not np.isfinite(ylo):
            continue
        lo = max(np.ceil(R * (ylo - tol)), 0.0)
        hi = min(np.floor(R * (yhi + tol)), float(R - k0))
        if hi >= lo:
            out_runs[b, k0, 0] = row_start[k0] + int(lo)
            out_runs[b, k0, 1] = row_start[k0] + int(hi)


def _sets_2d_fast(
    P: FloatArray, m: FloatArray, available: BoolArray, R: int, tol: float
) -> ReachableSets:
    """Compiled twin of :func:`_sets_2d` (same vertices, order and runs)."""
    n, S, A, _ = P.shape
    n_acts = available.sum(axis=1).astype(np.int64)
    acts = np.zeros((S, A), dtype=np.int64)
    for s in range(S):
        acts[s, : n_acts[s]] = np.flatnonzero(available[s])
    pos, stride = pure_index_table(available)
    vmax = int(sum(k * (k - 1) for k in n_acts)) + 1
    out_v = np.empty((n, vmax, S))
    out_pol = np.empty((n, vmax), dtype=np.int64)
    out_nv = np.empty(n, dtype=np.int64)
    out_runs = np.empty((n, R + 1, 2), dtype=np.int64)
    start, _ = row_layout(3, R)
    _sets_2d_kernel(
        np.ascontiguousarray(P), np.ascontiguousarray(m), acts, n_acts, pos, stride, R, tol,
        start, out_v, out_pol, out_nv, out_runs,
    )  # fmt: skip
    V = int(out_nv.max()) if n else 1
    return ReachableSets(out_v[:, :V].copy(), out_nv, out_pol[:, :V].copy(), out_runs)


# ----------------------------------------------------------------------------- 4+ states, compiled
# The set is the Minkowski sum over states x of m(x) conv{P[x, u, .]}. Inside the affine hull
# (dimension k, spanned by the per-state edges P[x, u] - P[x, u'] of states with mass) every facet
# normal is orthogonal to k - 1 independent edges, so the generalized cross products of all
# (k - 1)-tuples of edges (both signs) contain every facet normal; each candidate w gives the valid
# inequality w.g <= h(w) with the support function h(w) = sum_x m(x) max_u w.P[x, u]. A pure
# image is a vertex iff the candidates tight at it span the hull's directions (a point inside a
# face of dimension >= 1 is tight only for normals orthogonal to that face).

#: edges shorter than this (after scaling by the state's mass) are no edges: duplicate points
EDGE_TOL = DUP_TOL
#: an edge direction is independent of earlier ones when its residual exceeds this
RANK_TOL = 1e-10
#: an action attains the per-state maximum of w.P when within this (w is a unit vector)
TIGHT_TOL = 1e-12


@njit(cache=True)
def _det(M, a):  # type: ignore[no-untyped-def]
    """Determinant of a small square matrix ``M`` by Gaussian elimination with partial pivoting
    (``a``: scratch of the same shape)."""
    n = M.shape[0]
    a[:, :] = M
    d = 1.0
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(a[r, c]) > abs(a[p, c]):
                p = r
        if a[p, c] == 0.0:
            return 0.0
        if p != c:
            for j in range(n):
                a[c, j], a[p, j] = a[p, j], a[c, j]
            d = -d
        d *= a[c, c]
        for r in range(c + 1, n):
            f = a[r, c] / a[c, c]
            for j in range(c, n):
                a[r, j] -= f * a[c, j]
    return d


@njit(cache=True)
def kept_actions(P, m, avail):  # type: ignore[no-untyped-def]
    """``(S, A)`` the actions a set is computed on: ``P: (S, A, S')``, ``m: (S,)``.

    Per state, in action order, an available action is kept unless its scaled image
    ``m(x) P[x, u]`` is within :data:`EDGE_TOL` (Euclidean) of a kept one; a state without mass
    keeps its first available action. So a state of negligible mass (``m(x) |P[x, u] - P[x, v]|
    <= EDGE_TOL`` for all its actions) keeps one action and contributes a point, and repeated
    images are one action. The polytope ``Q`` of the kept actions is inside the true set (fewer
    actions), and every dropped scaled image is within ``EDGE_TOL`` of a kept one, so the true
    set is within Hausdorff distance ``sum_x EDGE_TOL <= S * EDGE_TOL`` (Euclidean) of ``Q``: a
    point of ``Q`` is reached exactly by a policy on kept actions, and a point inside the true
    set by a margin above ``S * EDGE_TOL`` is inside ``Q``."""
    S, A, Y = P.shape
    keep = np.zeros((S, A), dtype=np.bool_)
    for x in range(S):
        for u in range(A):
            if not avail[x, u]:
                continue
            ok = True
            for v in range(u):
                if keep[x, v]:
                    if m[x] <= 0.0:
                        ok = False
                        break
                    nrm = 0.0
                    for y in range(Y):
                        nrm += (P[x, u, y] - P[x, v, y]) ** 2
                    if m[x] * np.sqrt(nrm) <= EDGE_TOL:
                        ok = False
                        break
            keep[x, u] = ok
    return keep


@njit(cache=True, inline="always")
def _project_out(r: FloatArray, basis: FloatArray, rank: int) -> None:
    """``r`` minus its components along the orthonormal rows ``basis[:rank]``, in place (one
    Gram-Schmidt pass)."""
    n = r.shape[0]
    for j in range(rank):
        d = 0.0
        for y in range(n):
            d += r[y] * basis[j, y]
        for y in range(n):
            r[y] -= d * basis[j, y]


@njit(cache=True, inline="always")
def _extend_basis(r: FloatArray, basis: FloatArray, rank: int, tol: float) -> bool:
    """Gram-Schmidt, twice for stability: ``r`` (overwritten) made orthogonal to the
    orthonormal rows ``basis[:rank]``; when what is left has norm above ``tol`` it becomes
    ``basis[rank]``, normalized, and the answer is True (the rank grew)."""
    n = r.shape[0]
    _project_out(r, basis, rank)
    _project_out(r, basis, rank)
    nrm = np.sqrt(np.sum(r * r))
    if nrm <= tol:
        return False
    for y in range(n):
        basis[rank, y] = r[y] / nrm
    return True


@njit(cache=True)
def face_frame(P, m, mask):  # type: ignore[no-untyped-def]
    """The face ``sum_x m(x) conv{P[x, u] : mask[x, u]}`` of one set: ``P: (S, A, S')``,
    ``m: (S,)``, ``mask: (S, A)``.

    Returns ``(k, Q, W)``: its dimension ``k``, an orthonormal basis ``Q: (k, S')`` of its
    directions and the candidate normals ``W: (n_w, S')`` (unit, in ``span Q``, both signs)."""
    S, A, Y = P.shape
    cap = 0
    for x in range(S):
        c = 0
        for u in range(A):
            if mask[x, u]:
                c += 1
        cap += c * (c - 1) // 2
    E = np.empty((max(cap, 1), Y))
    nE = 0
    for x in range(S):
        if m[x] <= 0.0:
            continue
        for u in range(A):
            if not mask[x, u]:
                continue
            for v in range(u + 1, A):
                if not mask[x, v]:
                    continue
                nrm = 0.0
                for y in range(Y):
                    nrm += (P[x, v, y] - P[x, u, y]) ** 2
                nrm = np.sqrt(nrm)
                if m[x] * nrm <= EDGE_TOL:
                    continue
                for y in range(Y):
                    E[nE, y] = (P[x, v, y] - P[x, u, y]) / nrm
                nE += 1
    # Gram-Schmidt (twice) over the unit edges
    Q = np.empty((min(nE, Y), Y))
    k = 0
    r = np.empty(Y)
    for e in range(nE):
        if k == Y - 1:
            break
        for y in range(Y):
            r[y] = E[e, y]
        if _extend_basis(r, Q, k, RANK_TOL):
            k += 1
    if k == 0:
        return 0, np.empty((0, Y)), np.empty((0, Y))
    if k == 1:
        W = np.empty((2, Y))
        for y in range(Y):
            W[0, y] = Q[0, y]
            W[1, y] = -Q[0, y]
        return 1, Q[:1].copy(), W
    Z = np.zeros((nE, k))  # edge coordinates in the face's basis
    for e in range(nE):
        for j in range(k):
            for y in range(Y):
                Z[e, j] += E[e, y] * Q[j, y]
    t = k - 1
    n_tup = 1
    for i in range(t):
        n_tup = n_tup * (nE - i) // (i + 1)
    W = np.empty((2 * n_tup, Y))
    nw = 0
    idx = np.arange(t)
    M = np.empty((t, t))
    scratch = np.empty((t, t))
    nvec = np.empty(k)
    while True:
        if k == 2:
            nvec[0] = Z[idx[0], 1]
            nvec[1] = -Z[idx[0], 0]
        elif k == 3:
            e, f = idx[0], idx[1]
            nvec[0] = Z[e, 1] * Z[f, 2] - Z[e, 2] * Z[f, 1]
            nvec[1] = Z[e, 2] * Z[f, 0] - Z[e, 0] * Z[f, 2]
            nvec[2] = Z[e, 0] * Z[f, 1] - Z[e, 1] * Z[f, 0]
        else:
            for j in range(k):
                for a in range(t):
                    cc = 0
                    for b in range(k):
                        if b != j:
                            M[a, cc] = Z[idx[a], b]
                            cc += 1
                dj = _det(M, scratch)
                nvec[j] = dj if j % 2 == 0 else -dj
        nrm = np.sqrt(np.sum(nvec * nvec))
        if nrm > 1e-12:
            for y in range(Y):
                acc = 0.0
                for j in range(k):
                    acc += nvec[j] * Q[j, y]
                W[nw, y] = acc / nrm
                W[nw + 1, y] = -acc / nrm
            nw += 2
        # next (k-1)-subset of range(nE) in lexicographic order
        i = t - 1
        while i >= 0 and idx[i] == nE - t + i:
            i -= 1
        if i < 0:
            break
        idx[i] += 1
        for j in range(i + 1, t):
            idx[j] = idx[j - 1] + 1
    return k, Q[:k].copy(), W[:nw].copy()


@njit(cache=True)
def _support(P, m, mask, W):  # type: ignore[no-untyped-def]
    """``h: (n_w,)`` support values and ``M: (n_w, S)`` per-state maxima of ``w.P[x, u]``."""
    S, A, Y = P.shape
    nw = W.shape[0]
    h = np.zeros(nw)
    Mx = np.full((nw, S), -np.inf)
    for i in range(nw):
        for x in range(S):
            best = -np.inf
            for u in range(A):
                if mask[x, u]:
                    d = 0.0
                    for y in range(Y):
                        d += W[i, y] * P[x, u, y]
                    if d > best:
                        best = d
            Mx[i, x] = best
            if m[x] > 0.0:
                h[i] += m[x] * best
    return h, Mx


@njit(cache=True)
def _lex_less(a, b):  # type: ignore[no-untyped-def]
    for y in range(a.shape[0]):
        if a[y] < b[y]:
            return True
        if a[y] > b[y]:
            return False
    return False


@njit(cache=True, parallel=True, nogil=True)
def _sets_nd_kernel(  # type: ignore[no-untyped-def]
    P, m, avail, pos, stride, tol, row_start, row_len, row_prefix, R, out_pidx, out_nv, out_runs
):  # fmt: skip
    for b in prange(m.shape[0]):
        _one_set_nd(
            P, m, avail, pos, stride, tol, row_start, row_len, row_prefix, R, out_pidx, out_nv,
            out_runs, b,
        )  # fmt: skip


@njit(cache=True)
def _one_set_nd(  # type: ignore[no-untyped-def]
    P, m, avail, pos, stride, tol, row_start, row_len, row_prefix, R, out_pidx, out_nv, out_runs, b
):  # fmt: skip
    """Set ``b`` of :func:`_sets_nd_kernel` (a plain function: keeps the parallel one small)."""
    S = m.shape[1]
    A = P.shape[2]
    L = row_start.shape[0]
    Pb = P[b]
    mb = m[b]
    # the set is computed on the actions kept_actions keeps (one per negligible state, one per
    # repeated image): the face, the support values and the tight bits below all see the same
    # mask, so every vertex and facet found is one of the same polytope Q (inside the true set)
    keep = kept_actions(Pb, mb, avail)
    k, Q, W = face_frame(Pb, mb, keep)
    nw = W.shape[0]
    D = np.empty((S, A, nw))  # D[x, u, i] = w_i . P[x, u]
    Mx = np.full((S, nw), -np.inf)
    h = np.zeros(nw)
    for x in range(S):
        for u in range(A):
            if keep[x, u]:
                for i in range(nw):
                    d = 0.0
                    for y in range(S):
                        d += W[i, y] * Pb[x, u, y]
                    D[x, u, i] = d
                    if d > Mx[x, i]:
                        Mx[x, i] = d
        if mb[x] > 0.0:
            for i in range(nw):
                h[i] += mb[x] * Mx[x, i]
    # tight[x, u]: bitset of the normals w_i for which action u attains max w_i.P[x, .]
    nwd = (nw + 63) // 64
    tight = np.zeros((S, A, max(nwd, 1)), dtype=np.uint64)
    for x in range(S):
        for u in range(A):
            if keep[x, u]:
                for i in range(nw):
                    if D[x, u, i] >= Mx[x, i] - TIGHT_TOL:
                        tight[x, u, i >> 6] |= np.uint64(1) << np.uint64(i & 63)
    # enumerate pure combinations of kept actions (odometer in pure-policy order)
    choice = np.empty(S, dtype=np.int64)
    for x in range(S):
        for u in range(A):
            if keep[x, u]:
                choice[x] = u
                break
    nv = 0
    verts = np.empty((out_pidx.shape[1], S))
    basis = np.empty((max(k, 1), S))
    r = np.empty(S)
    acc = np.empty(max(nwd, 1), dtype=np.uint64)
    n_at = np.zeros(nw, dtype=np.int64)  # vertices on each candidate's hyperplane
    while True:
        # rank of the tight normals, up to k
        rank = 0
        if k > 0:
            for wi in range(nwd):
                a = ~np.uint64(0)
                for x in range(S):
                    if mb[x] > 0.0:
                        a &= tight[x, choice[x], wi]
                acc[wi] = a
            for wi in range(nwd):
                word = acc[wi]
                i = wi * 64
                while word != np.uint64(0) and rank < k:
                    if word & np.uint64(1):
                        for y in range(S):
                            r[y] = W[i, y]
                        if _extend_basis(r, basis, rank, 1e-9):
                            rank += 1
                    word >>= np.uint64(1)
                    i += 1
                if rank == k:
                    break
        if rank == k:
            for wi in range(nwd):
                word = acc[wi]
                i = wi * 64
                while word != np.uint64(0):
                    if word & np.uint64(1):
                        n_at[i] += 1
                    word >>= np.uint64(1)
                    i += 1
            pidx = 0
            for x in range(S):
                pidx += pos[x, choice[x]] * stride[x]
            pt = np.zeros(S)
            for x in range(S):
                for y in range(S):
                    pt[y] += mb[x] * Pb[x, choice[x], y]
            # insertion in lexicographic order of the coordinates
            j = nv
            while j > 0 and _lex_less(pt, verts[j - 1]):
                verts[j] = verts[j - 1]
                out_pidx[b, j] = out_pidx[b, j - 1]
                j -= 1
            verts[j] = pt
            out_pidx[b, j] = pidx
            nv += 1
        # next combination: last state fastest, as Team.pure_policies
        x = S - 1
        while x >= 0:
            u = choice[x] + 1
            while u < A and not keep[x, u]:
                u += 1
            if u < A:
                choice[x] = u
                break
            for u0 in range(A):
                if keep[x, u0]:
                    choice[x] = u0
                    break
            x -= 1
        if x < 0:
            break
    if nv == 0:  # not reached for exact arithmetic: keep the first combination's image
        pidx = 0
        for x in range(S):
            for u in range(A):
                if keep[x, u]:
                    pidx += pos[x, u] * stride[x]
                    break
        verts[0, :] = 0.0
        for x in range(S):
            for u in range(A):
                if keep[x, u]:
                    for y in range(S):
                        verts[0, y] += mb[x] * Pb[x, u, y]
                    break
        out_pidx[b, 0] = pidx
        nv = 1
    out_nv[b] = nv
    # grid runs: on row row the points are prefix / R + (j, len - 1 - j) / R in the last two
    # coordinates, j = 0..len-1; each candidate normal bounds j from one side
    c = np.empty(S)
    for y in range(S):
        c[y] = verts[0, y]
    resid_dims = k < S - 1
    g = np.empty(S)
    for row in range(L):
        ln = row_len[row]
        rem = R
        for y in range(S - 2):
            rem -= row_prefix[row, y]
        lo = 0.0
        hi = float(ln - 1)
        for i in range(nw):
            if n_at[i] < k:  # not a facet (a facet holds at least k vertices)
                continue
            base = 0.0
            for y in range(S - 2):
                base += W[i, y] * row_prefix[row, y]
            base = (base + W[i, S - 1] * rem) / R
            a = (W[i, S - 2] - W[i, S - 1]) / R
            slack = h[i] + tol - base
            if a > 0.0:
                hi = min(hi, np.floor(slack / a))
            elif a < 0.0:
                lo = max(lo, np.ceil(slack / a))
            elif slack < 0.0:
                hi = -1.0
            if hi < lo:
                break
        out_runs[b, row, 0] = 0
        out_runs[b, row, 1] = -1
        if hi < lo:
            continue
        jlo, jhi = int(lo), int(hi)
        if resid_dims:  # lower-dimensional set: also within tol of its affine hull
            first, last = -1, -1
            for j in range(jlo, jhi + 1):
                for y in range(S - 2):
                    g[y] = row_prefix[row, y] / R - c[y]
                g[S - 2] = j / R - c[S - 2]
                g[S - 1] = (rem - j) / R - c[S - 1]
                _project_out(g, Q, k)
                if np.sqrt(np.sum(g * g)) <= tol:
                    if first < 0:
                        first = j
                    last = j
            if first < 0:
                continue
            jlo, jhi = first, last
        out_runs[b, row, 0] = row_start[row] + jlo
        out_runs[b, row, 1] = row_start[row] + jhi


def _sets_nd(
    P: FloatArray, m: FloatArray, available: BoolArray, R: int, tol: float
) -> ReachableSets:
    """Compiled exact sets for 4 or more states (the same vertices, order, policies and runs as
    :func:`_sets_general` on all pure images, without qhull, whenever no two distinct scaled
    images ``m(x) P[x, u]`` of a state are within ``EDGE_TOL``: otherwise the set of the actions
    :func:`kept_actions` keeps, within ``S * EDGE_TOL`` of it)."""
    n, S = P.shape[:2]
    pos, stride = pure_index_table(available)
    n_pure = int(np.prod(available.sum(axis=1)))
    start, length = row_layout(S, R)
    prefix = np.ascontiguousarray(grid_counts(S, R)[start, : S - 2], dtype=np.int64)
    out_pidx = np.zeros((n, n_pure), dtype=np.int64)
    out_nv = np.empty(n, dtype=np.int64)
    out_runs = np.empty((n, start.size, 2), dtype=np.int64)
    Pc, mc = np.ascontiguousarray(P, dtype=np.float64), np.ascontiguousarray(m, dtype=np.float64)
    if n:
        _sets_nd_kernel(
            Pc, mc, np.ascontiguousarray(available), pos, stride, tol, start, length, prefix, R,
            out_pidx, out_nv, out_runs,
        )  # fmt: skip
    V = int(out_nv.max()) if n else 1
    pol = out_pidx[:, :V].copy()
    pad = np.arange(V)[None, :] >= out_nv[:, None]
    pol[pad] = np.broadcast_to(pol[:, :1], pol.shape)[pad]
    verts = np.empty((n, V, S))
    if n:
        _images(Pc, mc, _pure_table(available), pol, verts)
    return ReachableSets(verts, out_nv, pol, out_runs)


@njit(cache=True, parallel=True, nogil=True)
def _images(P, m, pure, pol, out):  # type: ignore[no-untyped-def]
    """``out[b, v] = sum_x m[b, x] P[b, x, pure[pol[b, v], x]]``."""
    n, V = pol.shape
    S, Y = m.shape[1], P.shape[3]
    for b in prange(n):
        for v in range(V):
            for y in range(Y):
                acc = 0.0
                for x in range(S):
                    acc += m[b, x] * P[b, x, pure[pol[b, v], x], y]
                out[b, v, y] = acc


def _pure_table(available: BoolArray) -> IntArray:
    """``(K, S)``: the pure local policies in ``Team.pure_policies`` order."""
    choices = [np.flatnonzero(available[s]) for s in range(available.shape[0])]
    return np.array(list(itertools.product(*choices)), dtype=np.int64).reshape(-1, len(choices))
