"""Uniform simplex grids, their lexicographic index, and Freudenthal/Kuhn interpolation.

The grid of resolution ``R`` on the simplex of ``n`` states is every point ``k / R`` with
non-negative integers ``k`` summing to ``R``, listed in ascending lexicographic order of ``k``
(for two states: ``mu(x1) = 0, 1/R, ..., 1``). ``G = C(R + n - 1, n - 1)`` points.

Interpolation is barycentric on the Freudenthal (Kuhn) triangulation, in cumulative coordinates
``c_l = R * (p_0 + ... + p_l)``, ``l = 0..n-2``: grid points are the integer ``c`` with
``0 <= c_0 <= ... <= c_{n-2} <= R``; a point's simplex has vertices ``floor(c)`` plus the unit
vectors added in decreasing order of the fractional parts. It is exact for affine functions and,
for 2 and 3 states, is the grid's natural triangulation (the segments, resp. the triangles cut by
lines parallel to the sides).
"""

from __future__ import annotations

from functools import lru_cache
from math import comb

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Default resolution by number of states: solves in seconds for the shipped kinds of games.
DEFAULT_RESOLUTION = {1: 1, 2: 100, 3: 20, 4: 8}


def default_resolution(n_states: int) -> int:
    """The resolution used when neither the command line nor the game file sets one."""
    return DEFAULT_RESOLUTION.get(n_states, 4)


def grid_size(n_states: int, resolution: int) -> int:
    """``G = C(R + n - 1, n - 1)``: the number of points of the grid."""
    return comb(resolution + n_states - 1, n_states - 1)


@lru_cache(maxsize=32)
def _grid_counts(n_states: int, resolution: int) -> IntArray:
    if n_states == 1:
        return np.array([[resolution]], dtype=np.int64)
    if n_states == 2:  # (k, R - k), k = 0..R: at once (a team of 600,000 agents has 600,001)
        k = np.arange(resolution + 1, dtype=np.int64)
        out = np.column_stack([k, resolution - k])
        out.setflags(write=False)
        return out
    rows = []
    for first in range(resolution + 1):
        rest = _grid_counts(n_states - 1, resolution - first)
        rows.append(np.column_stack([np.full(rest.shape[0], first, dtype=np.int64), rest]))
    out = np.concatenate(rows)
    out.setflags(write=False)
    return out


def grid_counts(n_states: int, resolution: int) -> IntArray:
    """``(G, n)`` integer vectors ``k`` with ``sum k = R``, ascending lexicographic order."""
    return _grid_counts(n_states, resolution)


def simplex_grid(n_states: int, resolution: int) -> FloatArray:
    """``(G, n)`` grid points ``k / R`` in ascending lexicographic order of ``k``."""
    return grid_counts(n_states, resolution) / float(resolution)


@lru_cache(maxsize=32)
def _count_table(n_states: int, resolution: int) -> IntArray:
    # table[m, s] = number of vectors of length m (m = 0..n) with non-negative entries summing to s
    table = np.zeros((n_states + 1, resolution + 1), dtype=np.int64)
    table[0, 0] = 1
    for m in range(1, n_states + 1):
        for s in range(resolution + 1):
            table[m, s] = comb(s + m - 1, m - 1)
    return table


def grid_index(counts: IntArray, resolution: int) -> IntArray:
    """Index of integer vectors ``counts: (..., n)`` (summing to ``R``) in the lexicographic grid.

    The index counts the vectors that precede ``k``: for each position ``l``, those sharing
    ``k_0..k_{l-1}`` with a smaller ``k_l``. Shape ``(...)``.
    """
    counts = np.asarray(counts, dtype=np.int64)
    n = counts.shape[-1]
    if n == 1:
        return np.zeros(counts.shape[:-1], dtype=np.int64)
    table = _count_table(n, resolution)
    # cum[m, s] = sum_{v < s} table[m, R_rem - v] depends on the remaining sum; build prefix sums
    # of "vectors of length m summing to exactly s": preceding(v < k_l) = sum_{v=0}^{k_l-1}
    # table[m, rem - v] = F[m, rem] - F[m, rem - k_l], with F[m, s] = sum_{w<=s} table[m, w].
    F = np.concatenate([np.zeros((n + 1, 1), dtype=np.int64), np.cumsum(table, axis=1)], axis=1)
    idx = np.zeros(counts.shape[:-1], dtype=np.int64)
    rem = np.full(counts.shape[:-1], resolution, dtype=np.int64)
    for pos in range(n - 1):
        m = n - 1 - pos  # remaining positions after this one
        k = counts[..., pos]
        idx += F[m, rem + 1] - F[m, rem - k + 1]
        rem = rem - k
    return idx


def kuhn_weights(points: FloatArray, resolution: int) -> tuple[IntArray, FloatArray]:
    """Barycentric interpolation on the Kuhn triangulation of the simplex grid.

    ``points: (..., n)`` on the simplex. Returns ``(index, weight)``, both ``(..., n)``: the grid
    indices of the ``n`` vertices of the containing simplex and their barycentric weights
    (non-negative, summing to 1), so ``f(p) ~= sum_a weight[a] * f_grid[index[a]]``.
    Points slightly off the simplex (rounding) are clipped into it first.
    """
    p = np.asarray(points, dtype=np.float64)
    n = p.shape[-1]
    if n == 1:
        return np.zeros(p.shape, dtype=np.int64), np.ones(p.shape)
    R = resolution
    if n == 2:  # the segment between neighbours; grid index k0 = R * p0 (ascending)
        c2 = np.clip(p[..., 0] * R, 0.0, float(R))
        lo = np.minimum(np.floor(c2), R - 1).astype(np.int64)
        f = c2 - lo
        return np.stack([lo, lo + 1], axis=-1), np.stack([1.0 - f, f], axis=-1)
    return _kuhn_general(p, R)


def _kuhn_general(p: FloatArray, R: int) -> tuple[IntArray, FloatArray]:
    """:func:`kuhn_weights` for any ``n >= 2`` states (the 2-state shortcut is tested on it)."""
    n = p.shape[-1]
    c = np.cumsum(p[..., :-1], axis=-1) * R  # (..., n-1)
    c = np.clip(c, 0.0, float(R))
    c = np.maximum.accumulate(c, axis=-1)  # monotone despite rounding
    base = np.floor(c)
    base = np.minimum(base, R - 1).astype(np.int64) if R > 0 else base.astype(np.int64)
    frac = c - base
    # Decreasing fractional parts; ties go to the higher coordinate first so that every vertex
    # keeps 0 <= c_0 <= ... <= c_{n-2} <= R (equal floors imply frac_l <= frac_{l+1}).
    d = n - 1
    order = d - 1 - np.argsort(-frac[..., ::-1], axis=-1, kind="stable")  # (..., n-1)
    fs = np.take_along_axis(frac, order, axis=-1)
    weights = np.empty((*p.shape[:-1], n))
    weights[..., 0] = 1.0 - fs[..., 0]
    for a in range(1, d):
        weights[..., a] = fs[..., a - 1] - fs[..., a]
    weights[..., d] = fs[..., d - 1]
    # vertex a = base + sum of the unit vectors of the a largest fractional parts
    verts = np.empty((*p.shape[:-1], n, d), dtype=np.int64)
    cur = base.copy()
    verts[..., 0, :] = cur
    for a in range(1, n):
        np.put_along_axis(
            cur,
            order[..., a - 1 : a],
            np.take_along_axis(cur, order[..., a - 1 : a], axis=-1) + 1,
            axis=-1,
        )
        verts[..., a, :] = cur
    # cumulative coordinates -> counts
    cnt = np.diff(verts, axis=-1, prepend=0, append=R)
    index = grid_index(cnt, R)
    return index, weights


def interpolate(values: FloatArray, points: FloatArray, resolution: int) -> FloatArray:
    """Interpolate grid values ``values: (G,)`` at ``points: (..., n)``; returns ``(...)``."""
    idx, w = kuhn_weights(points, resolution)
    return np.sum(values[idx] * w, axis=-1)
