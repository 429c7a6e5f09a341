"""Local policies that reach a target mean field (paper: appendix "Policy Extraction").

A target in a reachable set is a convex combination of the set's vertices, each the image of a
pure local policy, so the same combination of those pure policies reaches it (the mean-field
dynamics are linear in the policy). The weights are read off the target's position:

- 2 states: the target's position on the segment between the two vertices;
- 3 states: barycentric coordinates in a fan triangle ``(v_0, v_k, v_{k+1})`` of the polygon;
- 4 or more (compiled, :func:`_ray_decompose`): from the image ``p`` of a pure policy of the
  current face, shoot the ray from ``p`` through the target to the face's boundary: the target is
  a convex combination of ``p`` and the exit point, which lies on a lower-dimensional face (the
  Minkowski sum of the per-state faces maximizing the exit facet's normal); repeat there. At most
  ``k + 1 <= S`` pure policies. (:func:`_delaunay`, barycentric coordinates in a Delaunay simplex
  of the vertices with an LP for targets outside by rounding, is kept as a reference.)

Shapes: ``N`` targets, ``S`` states, ``A`` actions, ``K`` pure policies, ``W`` weights per target.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from ..arrays import FloatArray, IntArray
from .reachable import (
    TIGHT_TOL,
    ReachableSets,
    _support,
    face_frame,
    hull_of_points,
    kept_actions,
    pure_index_table,
)

#: A local policy must reproduce its target to this L1 distance.
REPRODUCE_TOL = 1e-9
#: A policy missing its target by more than this (L1) is refused (``solver._policy``): exact
#: targets are met to rounding, and a grid point admitted within the candidate tolerance just
#: outside a set is within a few of it (two states: ``2 * TOL``; three: ``4 * TOL``, ``tol`` in
#: each of two coordinates; four or more: ``TOL`` per facet, more only next to a sharp corner
#: of a thin set). :func:`local_policies_checked` repairs a decomposition missing by more than
#: this by LP.
ACCEPT_TOL = 10 * REPRODUCE_TOL


def target_points(
    sets: ReachableSets, set_id: IntArray, code: IntArray, grid: FloatArray
) -> FloatArray:
    """``(N, S)``: the candidate points coded as grid index ``g < G`` or ``G + vertex slot``."""
    G = grid.shape[0]
    on_grid = code < G
    out = np.empty((code.shape[0], grid.shape[1]))
    out[on_grid] = grid[code[on_grid]]
    off = ~on_grid
    out[off] = sets.vertices[set_id[off], code[off] - G]
    return out


def decompose(
    sets: ReachableSets,
    set_id: IntArray,
    code: IntArray,
    grid: FloatArray,
    kernels: tuple[FloatArray, FloatArray, NDArray[np.bool_]] | None = None,
) -> tuple[IntArray, FloatArray]:
    """Convex weights over pure policies: ``(policy (N, W), weight (N, W))``.

    ``kernels = (P: (n_sets, S, A, S'), m: (n_sets, S), available: (S, A))`` selects the compiled
    ray decomposition for 4 or more states (else the Delaunay reference)."""
    G = grid.shape[0]
    N = code.shape[0]
    S = grid.shape[1]
    W = max(2, S)
    pol = np.zeros((N, W), dtype=np.int64)
    wt = np.zeros((N, W))
    vert = code >= G
    # a vertex target is reached by its own pure policy
    pol[vert, 0] = sets.vertex_policy[set_id[vert], code[vert] - G]
    wt[vert, 0] = 1.0
    g = np.flatnonzero(~vert)
    if g.size:
        p, w = _decompose_points(sets, set_id[g], grid[code[g]], kernels)
        pol[g, : p.shape[1]] = p
        wt[g, : w.shape[1]] = w
    return pol, wt


def _decompose_points(
    sets: ReachableSets,
    sid: IntArray,
    x: FloatArray,
    kernels: tuple[FloatArray, FloatArray, NDArray[np.bool_]] | None = None,
) -> tuple[IntArray, FloatArray]:
    S = x.shape[1]
    nv = sets.n_vertices[sid]
    V = sets.vertices[sid]  # (N, Vmax, S)
    VP = sets.vertex_policy[sid]
    if V.shape[1] == 1:  # every set is a single point
        return VP[:, :1], np.ones((x.shape[0], 1))
    if S <= 2 or V.shape[1] == 2:
        return _segment(V, VP, nv, x)
    if S == 3:
        return _fan(V, VP, nv, x)
    if kernels is None:
        return _delaunay(V, VP, nv, x)
    P, m, available = kernels
    return ray_decompose(P, m, available, sid, x)


def _fan(V: FloatArray, VP: IntArray, nv: IntArray, x: FloatArray) -> tuple[IntArray, FloatArray]:
    N, Vmax, _ = V.shape
    a = V[:, 0, :2]
    b = V[:, 1:-1, :2]  # (N, Vmax-2, 2): v_k
    c = V[:, 2:, :2]  # v_{k+1}
    e1 = b - a[:, None]
    e2 = c - a[:, None]
    r = x[:, None, :2] - a[:, None]
    det = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
    ok = (np.arange(1, Vmax - 1)[None, :] + 1 < nv[:, None]) & (np.abs(det) > 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (r[..., 0] * e2[..., 1] - r[..., 1] * e2[..., 0]) / det
        l2 = (e1[..., 0] * r[..., 1] - e1[..., 1] * r[..., 0]) / det
    l0 = 1.0 - l1 - l2
    score = np.where(ok, np.minimum(np.minimum(l0, l1), l2), -np.inf)
    # the first triangle containing x (score >= 0 up to rounding), else the least-violated one
    inside = score >= -1e-12
    k = np.where(inside.any(axis=1), np.argmax(inside, axis=1), np.argmax(score, axis=1))
    ar = np.arange(N)
    lam = np.stack([l0[ar, k], l1[ar, k], l2[ar, k]], axis=1)
    lam = np.clip(lam, 0.0, None)
    lam /= lam.sum(axis=1, keepdims=True)
    pol = np.stack([VP[:, 0], VP[ar, k + 1], VP[ar, k + 2]], axis=1)
    # sets with fewer than three vertices: segment or point
    small = nv < 3
    if small.any():
        p2, w2 = _segment(V[small], VP[small], nv[small], x[small])
        pol[small] = 0
        lam[small] = 0.0
        pol[small, :2] = p2
        lam[small, :2] = w2
    return pol, lam


def _segment(
    V: FloatArray, VP: IntArray, nv: IntArray, x: FloatArray
) -> tuple[IntArray, FloatArray]:
    """Position along the segment ``v_0 -> v_1`` (a single point when ``nv == 1``)."""
    d = V[:, 1] - V[:, 0]
    den = np.einsum("ns,ns->n", d, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(den > 0, np.einsum("ns,ns->n", x - V[:, 0], d) / den, 0.0)
    lam = np.clip(np.where(nv > 1, lam, 0.0), 0.0, 1.0)
    return VP[:, :2], np.stack([1.0 - lam, lam], axis=1)


def _delaunay(
    V: FloatArray, VP: IntArray, nv: IntArray, x: FloatArray
) -> tuple[IntArray, FloatArray]:
    """General dimension: group targets by identical vertex sets, one triangulation per group."""
    N, _, S = V.shape
    pol = np.zeros((N, S), dtype=np.int64)
    wt = np.zeros((N, S))
    key = np.concatenate([V.reshape(N, -1), nv[:, None].astype(np.float64)], axis=1)
    _, group = np.unique(key, axis=0, return_inverse=True)
    for gidx in np.unique(group):
        rows = np.flatnonzero(group == gidx)
        k = int(nv[rows[0]])
        pts = V[rows[0], :k]
        vp = VP[rows[0], :k]
        p, w = _simplex_weights(pts, x[rows])
        pol[rows, : p.shape[1]] = vp[p]
        wt[rows, : w.shape[1]] = w
    return pol, wt


def _simplex_weights(pts: FloatArray, x: FloatArray) -> tuple[IntArray, FloatArray]:
    """Barycentric weights of ``x: (n, S)`` in a triangulation of ``conv(pts)``."""
    n = x.shape[0]
    _, center, basis, _ = hull_of_points(pts)
    r = basis.shape[0]
    if r == 0:
        return np.zeros((n, 1), dtype=np.int64), np.ones((n, 1))
    z = (pts - center) @ basis.T
    zx = (x - center) @ basis.T
    if r == 1:
        i0, i1 = int(np.argmin(z[:, 0])), int(np.argmax(z[:, 0]))
        lam = np.clip((zx[:, 0] - z[i0, 0]) / (z[i1, 0] - z[i0, 0]), 0.0, 1.0)
        return np.tile([i0, i1], (n, 1)), np.stack([1 - lam, lam], axis=1)
    from scipy.spatial import Delaunay, QhullError  # the reference path only (slow import)

    try:
        tri = Delaunay(z)
    except QhullError:
        tri = Delaunay(z, qhull_options="QJ")
    simp = tri.find_simplex(zx)
    pol = np.zeros((n, r + 1), dtype=np.int64)
    wt = np.zeros((n, r + 1))
    ok = simp >= 0
    if ok.any():
        T = tri.transform[simp[ok]]  # (m, r+1, r)
        b = np.einsum("mij,mj->mi", T[:, :r], zx[ok] - T[:, r])
        wt[ok, :r] = b
        wt[ok, r] = 1.0 - b.sum(axis=1)
        pol[ok] = tri.simplices[simp[ok]]
    for i in np.flatnonzero(~ok):  # just outside by rounding: nearest combination by LP
        lam = _lp_weights(pts, x[i])
        top = np.argsort(-lam)[: r + 1]
        pol[i, : top.size] = top
        wt[i, : top.size] = lam[top]
    wt = np.clip(wt, 0.0, None)
    wt /= wt.sum(axis=1, keepdims=True)
    return pol, wt


def _lp_weights(pts: FloatArray, x: FloatArray) -> FloatArray:
    """min ||pts^T lam - x||_1 over the probability simplex (HiGHS)."""
    from scipy.optimize import linprog  # only for the rare targets outside by rounding

    k, S = pts.shape
    c = np.concatenate([np.zeros(k), np.ones(2 * S)])
    A_eq = np.zeros((S + 1, k + 2 * S))
    A_eq[:S, :k] = pts.T
    A_eq[:S, k : k + S] = np.eye(S)
    A_eq[:S, k + S :] = -np.eye(S)
    A_eq[S, :k] = 1.0
    b_eq = np.concatenate([x, [1.0]])
    res = linprog(c, A_eq=A_eq, b_eq=b_eq, bounds=(0, None), method="highs")
    lam = np.clip(res.x[:k], 0.0, None) if res.success else np.eye(k)[0]
    return np.asarray(lam / lam.sum())


@njit(cache=True, parallel=True, nogil=True)
def _local_and_error(pure, pol, wt, P, m, ids, target, out_local, out_err):  # type: ignore[no-untyped-def]
    N, W = pol.shape
    S, A = out_local.shape[1], out_local.shape[2]
    Y = P.shape[3]
    for n in prange(N):
        for s in range(S):
            for a in range(A):
                out_local[n, s, a] = 0.0
        for w in range(W):
            if wt[n, w] != 0.0:
                for s in range(S):
                    out_local[n, s, pure[pol[n, w], s]] += wt[n, w]
        k = ids[n]
        err = 0.0
        for y in range(Y):
            acc = 0.0
            for s in range(S):
                ms = m[k, s]
                if ms != 0.0:
                    for a in range(A):
                        acc += ms * out_local[n, s, a] * P[k, s, a, y]
            err += abs(acc - target[n, y])
        out_err[n] = err


def local_policies_checked(
    pure: IntArray,
    pol: IntArray,
    wt: FloatArray,
    P: FloatArray,
    m: FloatArray,
    ids: IntArray,
    target: FloatArray,
    n_actions: int,
) -> tuple[FloatArray, FloatArray]:
    """Local policies ``(N, S, A)`` from convex weights over pure policies ``pure: (K, S)``, and
    each one's L1 distance from its target: ``| m F(pi) - target |_1`` with the set ``ids[n]``'s
    kernel ``P: (n_sets, S, A, S')`` and mean field ``m: (n_sets, S)``. A target missed by more
    than :data:`ACCEPT_TOL` gets :func:`lp_local_policy` instead when that does better."""
    N, S = pol.shape[0], pure.shape[1]
    local = np.empty((N, S, n_actions))
    err = np.empty(N)
    _local_and_error(
        np.ascontiguousarray(pure), np.ascontiguousarray(pol), np.ascontiguousarray(wt),
        np.ascontiguousarray(P), np.ascontiguousarray(m), np.ascontiguousarray(ids),
        np.ascontiguousarray(target), local, err,
    )  # fmt: skip
    # the degenerate fallback: a target the decomposition misses by more than ACCEPT_TOL (a grid
    # point admitted just outside a thin set, where barycentric weights clipped to the set or a
    # ray's exit point are far from it) gets the policy of least L1 error by LP, kept when it
    # does better; the decomposition meets the others to rounding or to their distance from the
    # set, so the hot path stays compiled
    miss = np.flatnonzero(err > ACCEPT_TOL)
    if miss.size:
        available = np.zeros((S, n_actions), dtype=bool)
        for s in range(S):
            available[s, pure[:, s]] = True
        for n in miss:
            k = int(ids[n])
            loc, e = lp_local_policy(P[k], m[k], available, target[n])
            if e < err[n]:
                local[n], err[n] = loc, e
    return local, err


def lp_local_policy(
    P: FloatArray, m: FloatArray, available: NDArray[np.bool_], target: FloatArray
) -> tuple[FloatArray, float]:
    """The local policy ``(S, A)`` whose image ``sum_x m(x) sum_u pi(u|x) P[x, u]`` is nearest
    ``target: (S',)`` in L1, and that distance (recomputed from the returned policy, so it is an
    upper bound whatever the LP's tolerances), for one kernel ``P: (S, A, S')`` and mean field
    ``m: (S,)``: min ``sum_y (s+_y + s-_y)`` subject to ``image - target = s+ - s-``,
    ``sum_u pi(u|x) = 1``, all variables ``>= 0`` (HiGHS, feasibility tolerances 1e-10).
    A state without mass gets its first available action."""
    from scipy.optimize import linprog  # only for the rare targets the decomposition misses

    S, A, Y = P.shape
    xs, us = np.nonzero(available & (m[:, None] > 0.0))
    local = np.zeros((S, A))
    local[np.arange(S), np.argmax(available, axis=1)] = 1.0
    live = np.unique(xs)
    local[live] = 0.0
    k = xs.size
    c = np.concatenate([np.zeros(k), np.ones(2 * Y)])
    A_eq = np.zeros((Y + live.size, k + 2 * Y))
    A_eq[:Y, :k] = (m[xs, None] * P[xs, us]).T
    A_eq[:Y, k : k + Y] = -np.eye(Y)
    A_eq[:Y, k + Y :] = np.eye(Y)
    A_eq[Y + np.searchsorted(live, xs), np.arange(k)] = 1.0
    b_eq = np.concatenate([target, np.ones(live.size)])
    res = linprog(
        c, A_eq=A_eq, b_eq=b_eq, bounds=(0, None), method="highs",
        options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
    )  # fmt: skip
    if res.x is None:  # not reached: the LP is feasible and bounded by construction
        return local, float("inf")
    pi = np.clip(res.x[:k], 0.0, None)
    local[xs, us] = pi
    tot = local[live].sum(axis=1, keepdims=True)
    local[live] = np.where(tot > 0, local[live] / np.where(tot > 0, tot, 1.0), 0.0)
    bad = live[tot[:, 0] <= 0]
    local[bad, np.argmax(available[bad], axis=1)] = 1.0
    image = np.einsum("x,xu,xuy->y", m, local, P)
    return local, float(np.abs(image - target).sum())


def reproduce(P: FloatArray, m: FloatArray, local: FloatArray) -> FloatArray:
    """``(N, S')``: the next mean field ``m F(pi)`` for ``P: (N, S, A, S')``, ``m: (N, S)``."""
    return np.sum((m[:, :, None] * local)[..., None] * P, axis=(1, 2))


@njit(cache=True, parallel=True, nogil=True)
def _ray_kernel(P, m, avail, pos, stride, sid, x, out_pol, out_wt):  # type: ignore[no-untyped-def]
    N, S = x.shape
    A = P.shape[2]
    Wn = out_pol.shape[1]
    for n in prange(N):
        Pb = P[sid[n]]
        mb = m[sid[n]]
        # the actions the set was computed on (reachable.kept_actions): the faces walked below
        # are faces of that polytope, so every exit point found lies in it
        mask = kept_actions(Pb, mb, avail)
        cur = x[n].copy()
        omega = 1.0
        cnt = 0
        p = np.empty(S)
        d = np.empty(S)
        for _level in range(S + 1):
            # p: the image of the first action of the face in every state
            pidx = 0
            p[:] = 0.0
            for s in range(S):
                for u in range(A):
                    if mask[s, u]:
                        pidx += pos[s, u] * stride[s]
                        for y in range(S):
                            p[y] += mb[s] * Pb[s, u, y]
                        break
            k, _, W = face_frame(Pb, mb, mask)
            dmax = 0.0
            for y in range(S):
                d[y] = cur[y] - p[y]
                dmax = max(dmax, abs(d[y]))
            best = -1
            lam = np.inf
            if k > 0 and dmax > 1e-15 and cnt < Wn - 1:
                h, Mx = _support(Pb, mb, mask, W)
                for i in range(W.shape[0]):
                    wd = 0.0
                    wp = 0.0
                    for y in range(S):
                        wd += W[i, y] * d[y]
                        wp += W[i, y] * p[y]
                    if wd > 1e-15:
                        t = (h[i] - wp) / wd
                        if t < lam:
                            lam = t
                            best = i
            if best < 0:
                out_pol[n, cnt] = pidx
                out_wt[n, cnt] = omega
                cnt += 1
                break
            lam = max(lam, 1.0)
            w0 = omega * (1.0 - 1.0 / lam)
            if w0 > 0.0:
                out_pol[n, cnt] = pidx
                out_wt[n, cnt] = w0
                cnt += 1
            omega /= lam
            for y in range(S):
                cur[y] = p[y] + lam * d[y]
            # the exit point's face: per state, the actions maximizing the exit normal
            for s in range(S):
                first = True
                for u in range(A):
                    if not mask[s, u]:
                        continue
                    if mb[s] > 0.0:
                        v = 0.0
                        for y in range(S):
                            v += W[best, y] * Pb[s, u, y]
                        mask[s, u] = v >= Mx[best, s] - TIGHT_TOL
                    else:
                        mask[s, u] = first
                    first = False
        for c in range(cnt, Wn):
            out_pol[n, c] = out_pol[n, 0]
            out_wt[n, c] = 0.0


def ray_decompose(
    P: FloatArray, m: FloatArray, available: NDArray[np.bool_], sid: IntArray, x: FloatArray
) -> tuple[IntArray, FloatArray]:
    """Convex weights over pure policies ``(policy (N, S), weight (N, S))`` reaching the targets
    ``x: (N, S)`` in the sets ``sid: (N,)`` with kernels ``P: (n_sets, S, A, S')`` and own mean
    fields ``m: (n_sets, S)`` (see the module docstring)."""
    N, S = x.shape
    pos, stride = pure_index_table(available)
    pol = np.zeros((N, max(2, S)), dtype=np.int64)
    wt = np.zeros((N, max(2, S)))
    if N:
        _ray_kernel(
            np.ascontiguousarray(P, dtype=np.float64), np.ascontiguousarray(m, dtype=np.float64),
            np.ascontiguousarray(available), pos, stride, np.ascontiguousarray(sid, dtype=np.int64),
            np.ascontiguousarray(x, dtype=np.float64), pol, wt,
        )  # fmt: skip
    return pol, wt
