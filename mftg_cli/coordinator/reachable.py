"""Reachable sets of mean fields (paper: "Reachable Sets", appendix "convex hull" proposition).

From mean field ``m: (S,)`` under kernel ``P: (S, A, S')`` a team reaches
``R = { m P(pi) : pi local policy } = conv{ m P(pi_k) : pi_k pure } = sum_s m_s conv{P[s, a]}``
(a Minkowski sum of per-state polytopes). For the solver a reachable set is described by

- its vertices (extreme points, duplicates removed) and, for each, a pure local policy reaching it;
- the grid points inside it, as one run of consecutive lexicographic grid indices per *row*
  (a row fixes all counts but the last two, so it is a line on which a convex set is an interval).

A grid point counts as inside when it is within ``tol = 1e-9`` of the set, measured along the
grid's coordinate directions (``mu(x1)`` for two states; within a row, and across rows by the
set's extent, for three; facet distance for four or more).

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
from scipy.spatial import ConvexHull, QhullError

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
    return _sets_general(P, m, available, resolution, tol)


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
    xmin, xmax = x.min(axis=1), x.max(axis=1)
    c = np.arange(R + 1) / R  # (L,) row coordinate p0 = k0 / R
    in_rows = (c[None, :] >= xmin[:, None] - tol) & (c[None, :] <= xmax[:, None] + tol)
    cc = np.clip(c[None, :], xmin[:, None], xmax[:, None])[..., None]  # (n, L, 1)
    nxt = (np.arange(V)[None, :] + 1) % counts[:, None]  # cyclic successor among real vertices
    ax, ay = x[:, None, :], y[:, None, :]
    bx = np.take_along_axis(x, nxt, axis=1)[:, None, :]
    by = np.take_along_axis(y, nxt, axis=1)[:, None, :]
    spans = (np.minimum(ax, bx) <= cc) & (cc <= np.maximum(ax, bx))
    dx = bx - ax
    with np.errstate(divide="ignore", invalid="ignore"):
        yc = np.where(np.abs(dx) > 0, ay + (cc - ax) * (by - ay) / dx, np.nan)
    vert_edge = spans & ~(np.abs(dx) > 0)
    ylo = np.minimum(
        np.where(spans & (np.abs(dx) > 0), yc, np.inf).min(axis=2),
        np.where(vert_edge, np.minimum(ay, by), np.inf).min(axis=2),
    )
    yhi = np.maximum(
        np.where(spans & (np.abs(dx) > 0), yc, -np.inf).max(axis=2),
        np.where(vert_edge, np.maximum(ay, by), -np.inf).max(axis=2),
    )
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
@njit(cache=True, parallel=True)
def _sets_2d_kernel(  # type: ignore[no-untyped-def]
    P, m, acts, n_acts, pos, stride, R, tol, row_start, out_v, out_pol, out_nv, out_runs
):  # fmt: skip
    n, S = m.shape
    Vmax = out_v.shape[1]
    for b in prange(n):
        ang = np.empty(Vmax)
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
        srt = np.sort(ang[:cnt])
        mids = np.empty(cnt + 1)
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
        pts = np.empty((nm, S))
        pidx = np.empty(nm, dtype=np.int64)
        choice = np.empty(S, dtype=np.int64)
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
        # grid runs, one per row k0 (p0 = k0 / R)
        xmin, xmax = np.inf, -np.inf
        for k in range(nv):
            xmin = min(xmin, out_v[b, k, 0])
            xmax = max(xmax, out_v[b, k, 0])
        for k0 in range(R + 1):
            out_runs[b, k0, 0] = 0
            out_runs[b, k0, 1] = -1
            c = k0 / R
            if c < xmin - tol or c > xmax + tol:
                continue
            cc = min(max(c, xmin), xmax)
            ylo, yhi = np.inf, -np.inf
            for e in range(nv):
                f = (e + 1) % nv
                ax, ay = out_v[b, e, 0], out_v[b, e, 1]
                bx, by = out_v[b, f, 0], out_v[b, f, 1]
                if min(ax, bx) <= cc <= max(ax, bx):
                    dx = bx - ax
                    if abs(dx) > 0:
                        yc = ay + (cc - ax) * (by - ay) / dx
                        ylo = min(ylo, yc)
                        yhi = max(yhi, yc)
                    else:
                        ylo = min(ylo, min(ay, by))
                        yhi = max(yhi, max(ay, by))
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
