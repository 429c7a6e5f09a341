"""The one-step max-min over candidate sets: ``max_{a in C_A} min_{b in C_B} Jhat(a, b)``.

Used for the lower value (A = Blue, B = Red, ``J = J_{t+1}``) and, transposed and negated, for
the upper value. Candidates of a set are its grid points (runs of consecutive grid indices) and
its vertices (off-grid points, valued by Kuhn interpolation, see
:mod:`mftg_cli.coordinator.simplex`).

Inputs (``P`` points to evaluate, ``nA``/``nB`` sets, ``L`` rows, ``V`` vertex slots, ``S``
interpolation weights per vertex):

- ``J: (G_A, G_B)`` values on the product grid
- ``a_set, b_set: (P,)`` which A set and which B set belong to each point
- ``A_runs: (nA, L_A, 2)``, ``A_nv: (nA,)``, ``A_vidx, A_vw: (nA, V_A, S_A)``; likewise for B

Outputs: ``val: (P,)``, and the chosen candidates ``arg_a, arg_b: (P,)`` coded as a grid index
``g < G`` or ``G + slot`` for vertex ``slot``.

A team of several sub-populations comes in the same layout: its product sets' grid tuples as
runs of consecutive product-grid indices and every other tuple as a "vertex" slot whose stencil
is the tensor product of its factors' (:mod:`mftg_cli.coordinator.product`).

Tie rule (deterministic, documented in the README): candidates are ordered grid points first,
ascending grid index, then vertices in their stored order; the max-min target is the first A
candidate attaining the maximum of the inner minima, and the reply is the first B candidate
attaining the minimum for that target. Values are compared exactly as computed.

The numba kernel prunes: a candidate ``a`` cannot beat the current best if
``Jhat(a, b*) <= best`` for the reply ``b*`` to the current best, and an inner minimum stops as
soon as it drops to ``best``; a segment of a grid run is pruned at once when the range maximum of
its values at ``b*`` fails the same test (halving segments that do not). Grid-grid minima over
runs come from a sparse table in O(1); a vertex's minimum over a long grid run is a branch and
bound on lower bounds from the same table (:func:`_row_bound`), started from the vertex's
values at nearby replies. Every bound is exact in floating point, so the results are the plain
scan's bit for bit.
:func:`maxmin_numpy` is the plain reference the kernel is tested against.

Compilation: the per-point search (:func:`_maxmin_chunks`) is one serial function without
numba's reference counting, run on chunks of points by a small parallel loop; it is compiled
once per stencil width in :data:`CONSTANT_WIDTHS` (the width a constant, the stencil sums
unrolled) and once for every other width. The results are the same bits in every compilation.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


#: tables of fewer entries are built serially (the same numbers)
SMALL_TABLE = 1 << 15


def _levels(n: int) -> int:
    """Levels of a range table over ``n`` entries: ``floor(log2 n) + 1`` (at least 1)."""
    return max(1, int(np.floor(np.log2(max(n, 1)))) + 1)


def _reuse(out: np.ndarray | None, shape: tuple[int, ...], dtype: type) -> np.ndarray:
    """``out`` when it has this shape and dtype (a buffer filled again in place), else a new
    array; a buffer of another shape is a caller's error."""
    if out is None:
        return np.empty(shape, dtype=dtype)
    if out.shape != shape or out.dtype != dtype or not out.flags.c_contiguous:
        raise ValueError(f"table buffer {out.shape} {out.dtype} does not fit {shape} {dtype}")
    return out


def sparse_table_min(
    J: FloatArray, out: tuple[FloatArray, NDArray[np.int32]] | None = None
) -> tuple[FloatArray, NDArray[np.int32]]:
    """Range-minimum tables of ``J: (G_A, G_B)`` along its B axis, stored B-major so that
    consecutive A indices are contiguous: ``val[k, b, a] = min J[a, b : b + 2**k]`` and
    ``arg[k, b, a]`` the first ``b'`` attaining it (the left one on ties). Shapes
    ``(K, G_B, G_A)``, ``K = floor(log2 G_B) + 1``; entries past the end are ``inf`` and -1.
    ``out``: the two arrays of an earlier call on a ``J`` of this shape, filled in place."""
    JT = np.ascontiguousarray(J.T, dtype=np.float64)
    G_B, G_A = JT.shape
    K = _levels(G_B)
    val = _reuse(None if out is None else out[0], (K, G_B, G_A), np.float64)
    arg = _reuse(None if out is None else out[1], (K, G_B, G_A), np.int32)
    # a small table (a one-step max-min's rows) is built faster than a parallel region starts
    (_sparse_min_kernel if JT.size >= SMALL_TABLE else _sparse_min_serial)(JT, val, arg)
    return val, arg


@njit(inline="always")
def _min_entry(JT, val, arg, k, b):  # type: ignore[no-untyped-def]
    """Level ``k`` of the range-minimum table at B index ``b`` (every A), from level ``k - 1``."""
    _, G_B, G_A = val.shape
    if k == 0:
        for a in range(G_A):
            val[0, b, a] = JT[b, a]
            arg[0, b, a] = b
    elif b < G_B - (1 << k) + 1:
        h = 1 << (k - 1)
        for a in range(G_A):
            left = val[k - 1, b, a]
            right = val[k - 1, b + h, a]
            if right < left:
                val[k, b, a] = right
                arg[k, b, a] = arg[k - 1, b + h, a]
            else:
                val[k, b, a] = left
                arg[k, b, a] = arg[k - 1, b, a]
    else:
        for a in range(G_A):
            val[k, b, a] = np.inf
            arg[k, b, a] = -1


@njit(cache=True, parallel=True, nogil=True)
def _sparse_min_kernel(JT, val, arg):  # type: ignore[no-untyped-def]
    K, G_B, _ = val.shape
    for k in range(K):
        for b in prange(G_B):
            _min_entry(JT, val, arg, k, b)


@njit(cache=True, nogil=True)
def _sparse_min_serial(JT, val, arg):  # type: ignore[no-untyped-def]
    K, G_B, _ = val.shape
    for k in range(K):
        for b in range(G_B):
            _min_entry(JT, val, arg, k, b)


def sparse_table_max_a(J: FloatArray, out: FloatArray | None = None) -> FloatArray:
    """Range-maximum tables of ``J: (G_A, G_B)`` along its A axis, B-major:
    ``val[k, b, a] = max J[a : a + 2**k, b]``, shape ``(K, G_B, G_A)``,
    ``K = floor(log2 G_A) + 1`` (entries past the end are ``-inf``). They bound a whole run of A
    grid candidates at one reply in O(1) (the kernel's segment pruning). ``out``: as for
    :func:`sparse_table_min`."""
    JT = np.ascontiguousarray(J.T, dtype=np.float64)
    G_B, G_A = JT.shape
    K = _levels(G_A)
    val = _reuse(out, (K, G_B, G_A), np.float64)
    (_sparse_max_kernel if JT.size >= SMALL_TABLE else _sparse_max_serial)(JT, val)
    return val


@njit(inline="always")
def _max_column(JT, val, b):  # type: ignore[no-untyped-def]
    """Every level of the range-maximum table along A at B index ``b``."""
    K, _, G_A = val.shape
    for a in range(G_A):
        val[0, b, a] = JT[b, a]
    for k in range(1, K):
        h = 1 << (k - 1)
        w = G_A - (1 << k) + 1
        for a in range(G_A):
            if a < w:
                val[k, b, a] = max(val[k - 1, b, a], val[k - 1, b, a + h])
            else:
                val[k, b, a] = -np.inf


@njit(cache=True, parallel=True, nogil=True)
def _sparse_max_kernel(JT, val):  # type: ignore[no-untyped-def]
    for b in prange(val.shape[1]):
        _max_column(JT, val, b)


@njit(cache=True, nogil=True)
def _sparse_max_serial(JT, val):  # type: ignore[no-untyped-def]
    for b in range(val.shape[1]):
        _max_column(JT, val, b)


#: ``(J.T, range-min values, range-min indices, range-max values along A)`` for one table ``J``.
Tables = tuple[FloatArray, FloatArray, NDArray[np.int32], FloatArray]


def prepare(J: FloatArray, out: Tables | None = None) -> Tables:
    """The lookup tables of :func:`maxmin` for ``J``: its transpose, the range-minimum sparse
    table along B and the range-maximum table along A. ``out``: the tables of an earlier call
    on a ``J`` of the same shape, filled in place and returned (a stationary solve reuses one
    set across its sweeps: fresh pages cost more than the filling)."""
    if out is None:
        spv, spi = sparse_table_min(J)
        return np.ascontiguousarray(J.T), spv, spi, sparse_table_max_a(J)
    JT = _reuse(out[0], (J.shape[1], J.shape[0]), np.float64)
    np.copyto(JT, J.T)
    spv, spi = sparse_table_min(J, (out[1], out[2]))
    return JT, spv, spi, sparse_table_max_a(J, out[3])


#: numba's option for a function compiled without its runtime's reference counting (below)
_NO_REFCOUNT: dict[str, Any] = {"_nrt": False}


@njit(cache=True, inline="always")
def _log2(n: int) -> int:
    k = 0
    while (1 << (k + 1)) <= n:
        k += 1
    return k


#: stencils of at most this many entries are summed without testing for zero weights (their
#: zeros are rare, and a loop without branches is faster); longer ones (a product team's,
#: many zeros) skip them. The bits are the same either way (see :func:`_value`).
DENSE = 3
#: stencil widths for which :func:`maxmin` compiles the kernel with the width as a constant
#: (both teams' stencils this wide: one population of 2 or 3 states each), so that the
#: compiler unrolls the stencil sums (20-30% faster); other widths share one generic
#: compilation. Each compiled width costs a numba compile of a few minutes, once per machine.
CONSTANT_WIDTHS = (2, 3)


@njit(cache=True, inline="always")
def _at(M, i, j, tr):  # type: ignore[no-untyped-def]
    """``M[i, j]``, or ``M[j, i]`` when ``tr`` (a constant at every call site: no view)."""
    return M[j, i] if tr else M[i, j]


@njit(cache=True, inline="always")
def _width(St, vidx):  # type: ignore[no-untyped-def]
    """The stencil width of ``vidx``: ``len(St)``, a constant of the compiled kernel, when the
    tuple ``St`` is not empty (:func:`_widths`), else read from the array."""
    return len(St) if len(St) > 0 else vidx.shape[2]


@njit(cache=True, inline="always")
def _wrow(M, i, vidx, vw, st, slot, tr, St):  # type: ignore[no-untyped-def]
    """``sum_l vw[st, slot, l] * M[i, vidx[st, slot, l]]`` in order from +0.0 (``M`` read
    transposed when ``tr``: a column sum)."""
    S = _width(St, vidx)
    acc = 0.0
    if S <= DENSE:
        for li in range(S):
            acc += vw[st, slot, li] * _at(M, i, vidx[st, slot, li], tr)
    else:
        for li in range(S):
            w = vw[st, slot, li]
            if w != 0.0:
                acc += w * _at(M, i, vidx[st, slot, li], tr)
    return acc


@njit(cache=True, inline="always")
def _value(  # type: ignore[no-untyped-def]
    J, ca, cb, G_A, G_B, sa, sb, A_vidx, A_vw, B_vidx, B_vw, tr, SAt, SBt
):  # fmt: skip
    """Jhat at candidate pair (ca, cb) from ``J`` (from ``J.T`` when ``tr``); for a vertex
    pair, the sum over A's stencil of its weights times the rows' sums over B's stencil
    (:func:`_wrow`). Terms of weight 0 may be skipped or not (:data:`DENSE`): ``J`` is finite,
    so such a term adds a zero to a sum that is never -0.0 (it starts at +0.0), which leaves it
    unchanged; the values are the full sums' bit for bit either way (a product team's stencils
    have many such entries, :mod:`mftg_cli.coordinator.product`)."""
    if ca < G_A:
        if cb < G_B:
            return _at(J, ca, cb, tr)
        return _wrow(J, ca, B_vidx, B_vw, sb, cb - G_B, tr, SBt)
    s = ca - G_A
    if cb < G_B:
        return _wrow(J, cb, A_vidx, A_vw, sa, s, not tr, SAt)
    s2 = cb - G_B
    S = _width(SAt, A_vidx)
    acc = 0.0
    for li in range(S):
        wa = A_vw[sa, s, li]
        if S <= DENSE or wa != 0.0:
            acc += wa * _wrow(J, A_vidx[sa, s, li], B_vidx, B_vw, sb, s2, tr, SBt)
    return acc


@njit(cache=True, inline="always")
def _probe(  # type: ignore[no-untyped-def]
    JT, ca, cb, G_A, G_B, sa, sb, A_vidx, A_vw, B_vidx, B_vw, SAt, SBt
):  # fmt: skip
    """Jhat(ca, cb) read from ``JT = J.T`` (for grid ``ca``, consecutive ``ca`` are
    contiguous)."""
    return _value(JT, ca, cb, G_A, G_B, sa, sb, A_vidx, A_vw, B_vidx, B_vw, True, SAt, SBt)


@njit(cache=True, inline="always")
def _row_bound(spv, s0, s1, s, sa, A_vidx, A_vw, SAt):  # type: ignore[no-untyped-def]
    """A lower bound of ``Jhat(a, q)`` over the B grid indices ``q = s0..s1`` for vertex slot
    ``s`` of A set ``sa``: the same weighted sum as :func:`_value` of its stencil rows' range
    minima. IEEE rounding is monotone and the sum is taken in the same order (zero weights
    skipped alike), so the bound is <= every value as computed (ties stay exact)."""
    k = _log2(s1 - s0 + 1)
    h2 = s1 - (1 << k) + 1
    acc = 0.0
    for li in range(_width(SAt, A_vidx)):
        w = A_vw[sa, s, li]
        if w != 0.0:
            row = A_vidx[sa, s, li]
            acc += w * min(spv[k, s0, row], spv[k, h2, row])
    return acc


# Not inlined (compiled once as its own function, without reference counting like its caller):
# inlined at its three call sites it tripled numba's compile of the max-min kernel (105 s of CPU
# against 63 s per stencil width, measured 2026-12-22) for no measurable speed (example 1 R=500,
# the 3- and 4-state bench games at one thread: within 3%, the same bits).
@njit(cache=True, nogil=True, **_NO_REFCOUNT)
def _inner(  # type: ignore[no-untyped-def]
    J, JT, spv, spi, ca, m, thr, G_A, G_B, sa, sb, B_runs, r_lo, r_hi, B_nv, A_vidx, A_vw,
    B_vidx, B_vw, st_lo, st_hi, qh, SAt, SBt,
):  # fmt: skip
    """Inner minimum over B candidates for A candidate ``ca``, starting from the upper bound
    ``m`` (a probe value, or +inf); stops early once the minimum is ``<= thr``. Only the rows
    ``r_lo..r_hi`` of B's runs can be non-empty. Without an early stop the result is the exact
    minimum and the first B candidate attaining it (canonical order). ``qh``: a B grid index
    where the minimum may be (the reply that gave ``m``), or -1.

    For a grid ``ca`` a run's minimum is two lookups in the range-minimum table. For a vertex
    ``ca`` a run is searched by branch and bound: segments in canonical order (``st_lo``,
    ``st_hi``: a scratch stack), one skipped when the lower bound of :func:`_row_bound` shows
    that none of its values would replace the current minimum under the rule of the plain scan
    (``v < m``, or ``v == m`` while no candidate is held), halved down to ``SEGMENT`` and then
    scanned. The skipped values are exactly those the plain scan would pass over, so the
    result (early stop included) is the plain scan's."""
    mq = -1
    for r in range(r_lo, r_hi + 1):
        lo = B_runs[sb, r, 0]
        hi = B_runs[sb, r, 1]
        if hi < lo:
            continue
        if ca < G_A:
            k = _log2(hi - lo + 1)
            h2 = hi - (1 << k) + 1
            v1 = spv[k, lo, ca]
            v2 = spv[k, h2, ca]
            if v2 < v1:
                v, q = v2, spi[k, h2, ca]
            else:
                v, q = v1, spi[k, lo, ca]
            if v < m or (v == m and mq < 0):
                m = v
                mq = q
                if m <= thr:
                    return m, mq
        else:
            top = 0
            if lo <= qh <= hi:  # the hint on a segment of its own, searched second
                if qh < hi:
                    top = _push(st_lo, st_hi, top, qh + 1, hi)
                top = _push(st_lo, st_hi, top, qh, qh)
                if lo < qh:
                    top = _push(st_lo, st_hi, top, lo, qh - 1)
            else:
                top = _push(st_lo, st_hi, 0, lo, hi)
            while top > 0:
                top -= 1
                s0 = st_lo[top]
                s1 = st_hi[top]
                if s1 - s0 + 1 > SEGMENT:
                    lb = _row_bound(spv, s0, s1, ca - G_A, sa, A_vidx, A_vw, SAt)
                    if lb > m or (lb == m and mq >= 0):
                        continue
                    mid = (s0 + s1) // 2
                    top = _push(st_lo, st_hi, top, mid + 1, s1)
                    top = _push(st_lo, st_hi, top, s0, mid)
                    continue
                for q in range(s0, s1 + 1):
                    v = _value(J, ca, q, G_A, G_B, sa, sb, A_vidx, A_vw, B_vidx, B_vw, False,
                               SAt, SBt)  # fmt: skip
                    if v < m or (v == m and mq < 0):
                        m = v
                        mq = q
                        if m <= thr:
                            return m, mq
    for s in range(B_nv[sb]):
        cb = G_B + s
        v = _probe(JT, ca, cb, G_A, G_B, sa, sb, A_vidx, A_vw, B_vidx, B_vw, SAt, SBt)
        if v < m or (v == m and mq < 0):
            m = v
            mq = cb
            if m <= thr:
                return m, mq
    return m, mq


@njit(cache=True, inline="always")
def _push(st_lo, st_hi, top, lo, hi):  # type: ignore[no-untyped-def]
    """Push segment ``lo..hi`` on the split stack ``(st_lo, st_hi)`` of height ``top``; the new
    height."""
    st_lo[top] = lo
    st_hi[top] = hi
    return top + 1


@njit(cache=True, inline="always")
def _candidate(  # type: ignore[no-untyped-def]
    J, JT, spv, spi, g, thr, G_A, G_B, sa, sb, B_runs, b_lo, b_hi, B_nv, A_vidx, A_vw, B_vidx,
    B_vw, in_lo, in_hi, wit, nw, SAt, SBt,
):  # fmt: skip
    """The inner minimum of A candidate ``g`` and its reply, searched only when it may beat
    ``thr``: its values at the ``nw`` witnesses bound it first, and when one is ``<= thr`` the
    candidate is pruned (that value and reply -1: the other witnesses are not probed, nothing is
    searched); else :func:`_inner` from the smallest of them."""
    m = np.inf
    for wi in range(nw):
        pv = _probe(JT, g, wit[wi], G_A, G_B, sa, sb, A_vidx, A_vw, B_vidx, B_vw, SAt, SBt)
        if pv < m:
            m = pv
            if m <= thr:
                return m, -1
    return _inner(J, JT, spv, spi, g, m, thr, G_A, G_B, sa, sb, B_runs, b_lo, b_hi, B_nv,
                  A_vidx, A_vw, B_vidx, B_vw, in_lo, in_hi, -1, SAt, SBt)  # fmt: skip


@njit(cache=True, inline="always")
def _try(  # type: ignore[no-untyped-def]
    J, JT, spv, spi, g, idx, inc, best, thr_lo, ba, bb, G_A, G_B, sa, sb, B_runs, b_lo, b_hi,
    B_nv, A_vidx, A_vw, B_vidx, B_vw, in_lo, in_hi, wit, nw, SAt, SBt,
):  # fmt: skip
    """A candidate ``g`` at canonical position ``idx`` against the incumbent (at ``inc``, worth
    ``best``; ``ba``, ``bb`` its pair): before the incumbent a tie wins (threshold ``thr_lo``,
    the float below ``best``), after it a tie loses. Its reply joins the witnesses. Returns the
    new ``(best, thr_lo, ba, bb, inc, nw)``."""
    thr = thr_lo if idx < inc else best
    m, mq = _candidate(J, JT, spv, spi, g, thr, G_A, G_B, sa, sb, B_runs, b_lo, b_hi, B_nv,
                       A_vidx, A_vw, B_vidx, B_vw, in_lo, in_hi, wit, nw, SAt, SBt)  # fmt: skip
    nw = _witness(wit, nw, mq)
    if m > thr:
        return m, np.nextafter(m, -np.inf), g, mq, idx, nw
    return best, thr_lo, ba, bb, inc, nw


@njit(cache=True, inline="always")
def _row_range(runs, s):  # type: ignore[no-untyped-def]
    """First and last non-empty row of set ``s``'s runs (``(0, -1)`` when all are empty)."""
    L = runs.shape[1]
    r_lo = 0
    while r_lo < L and runs[s, r_lo, 1] < runs[s, r_lo, 0]:
        r_lo += 1
    r_hi = L - 1
    while r_hi >= r_lo and runs[s, r_hi, 1] < runs[s, r_hi, 0]:
        r_hi -= 1
    if r_lo == L:
        return 0, -1
    return r_lo, r_hi


@njit(cache=True, inline="always")
def _in_runs(runs, s, r_lo, r_hi, g):  # type: ignore[no-untyped-def]
    """Position of grid index ``g`` among set ``s``'s grid candidates (canonical order), or -1
    when ``g`` is not one of them."""
    pos = 0
    for r in range(r_lo, r_hi + 1):
        lo = runs[s, r, 0]
        hi = runs[s, r, 1]
        if hi < lo:
            continue
        if lo <= g <= hi:
            return pos + g - lo
        pos += hi - lo + 1
    return -1


@njit(cache=True, inline="always")
def _seg_bound(smax, s0, s1, cb, G_B, sb, B_vidx, B_vw, SBt):  # type: ignore[no-untyped-def]
    """An upper bound of ``Jhat(a, cb)`` over the A grid indices ``a = s0..s1``: the range
    maximum of column ``cb`` (a grid reply), or for a vertex reply the same weighted sum as
    :func:`_probe` of its columns' range maxima. IEEE rounding is monotone and the sum is taken
    in the same order, so the bound is >= every probe value as computed (ties stay exact)."""
    k = _log2(s1 - s0 + 1)
    h2 = s1 - (1 << k) + 1
    if cb < G_B:
        return max(smax[k, cb, s0], smax[k, cb, h2])
    s = cb - G_B
    acc = 0.0
    for li in range(_width(SBt, B_vidx)):
        col = B_vidx[sb, s, li]
        acc += B_vw[sb, s, li] * max(smax[k, col, s0], smax[k, col, h2])
    return acc


@njit(cache=True, inline="always")
def _witness(wit, nw, q):  # type: ignore[no-untyped-def]
    """Add reply ``q`` (a B candidate of this point) to the witnesses unless present; when full,
    the oldest gives way. Returns the new count."""
    if q < 0:
        return nw
    for wi in range(nw):
        if wit[wi] == q:
            return nw
    if nw < wit.shape[0]:
        wit[nw] = q
        return nw + 1
    for wi in range(wit.shape[0] - 1):
        wit[wi] = wit[wi + 1]
    wit[wit.shape[0] - 1] = q
    return nw


#: points per chunk of the parallel loop; each chunk walks its points in order and starts each
#: point's search from the previous point's winner (only the speed depends on it)
CHUNK = 256
#: runs of A grid candidates are bounded as a whole (range maxima at the current reply) and
#: split in halves down to this length, then walked one by one
SEGMENT = 8
#: deepest split stack of one run (halving a run of at most 2**62 candidates)
_STACK = 130
#: replies kept per point as witnesses: every candidate's inner minimum is at most its value at
#: each of them, so the smallest such value (or range maximum, for a segment) bounds it
WITNESSES = 4
#: int64 scratch entries of one chunk: four split stacks and two witness lists
SCRATCH = 4 * _STACK + 2 * WITNESSES


# Compiled without numba's reference counting (``_nrt=False``): serially compiled, the arrays
# handed to the inlined helpers are counted in and out at every call, which made this loop 5x
# slower than the same code in a parallel region; the scratch stacks come from the caller.
@njit(cache=True, nogil=True, **_NO_REFCOUNT)
def _maxmin_chunks(  # type: ignore[no-untyped-def]
    J, JT, spv, spi, smax, a_set, b_set,
    A_runs, A_nv, A_vidx, A_vw,
    B_runs, B_nv, B_vidx, B_vw,
    init, out_val, out_a, out_b, c0, c1, scratch, SAt, SBt,
):  # fmt: skip
    """The max-min at the points of chunks ``c0..c1-1`` (:data:`CHUNK` points each; see the
    module docstring for the tie rule). ``scratch``: :data:`SCRATCH` int64 entries (the split
    stacks and the witnesses); ``SAt, SBt``: the stencil widths as tuples (:func:`_widths`).

    Each point starts from an incumbent: ``init[k]`` when it is a candidate of this point's A set
    (a warm start, e.g. the previous iteration's winner), else the previous point's winner (of
    the same chunk) when it is one, valued exactly. The walk in canonical order then keeps the
    tie rule: a candidate before the incumbent replaces it when its inner minimum is ``>=`` the
    incumbent's, one after it when ``>``; a candidate is pruned when an upper bound of its inner
    minimum (its value at the incumbent's reply, or a partial minimum) already fails that test,
    and a whole segment of a grid run when the range maximum of its values at the reply does.
    Inner minima are exact functions of (candidate, B set), so the result does not depend on the
    incumbent (only the work does)."""
    G_A, G_B = J.shape
    n = a_set.shape[0]
    for c in range(c0, c1):
        prev = -1
        st_lo = scratch[0:_STACK]
        st_hi = scratch[_STACK : 2 * _STACK]
        in_lo = scratch[2 * _STACK : 3 * _STACK]  # the inner searches' stack
        in_hi = scratch[3 * _STACK : 4 * _STACK]
        wit = scratch[4 * _STACK : 4 * _STACK + WITNESSES]
        pwit = scratch[4 * _STACK + WITNESSES : SCRATCH]
        npw = 0
        for k in range(c * CHUNK, min(n, (c + 1) * CHUNK)):
            sa = a_set[k]
            sb = b_set[k]
            a_lo, a_hi = _row_range(A_runs, sa)
            b_lo, b_hi = _row_range(B_runs, sb)
            n_grid_cand = 0
            for r in range(a_lo, a_hi + 1):
                lo = A_runs[sa, r, 0]
                hi = A_runs[sa, r, 1]
                if hi >= lo:
                    n_grid_cand += hi - lo + 1
            total = n_grid_cand + A_nv[sa]
            best = -np.inf
            ba = -1
            bb = -1
            # the incumbent's canonical position (total: none); the warm start first
            inc = total
            start = -1
            for cand in (init[k], prev):
                if cand < 0 or inc < total:
                    continue
                if cand < G_A:
                    pos = _in_runs(A_runs, sa, a_lo, a_hi, cand)
                    if pos >= 0:
                        inc = pos
                        start = cand
                elif cand - G_A < A_nv[sa]:
                    inc = n_grid_cand + cand - G_A
                    start = cand
            nw = 0
            if inc < total:
                # with a B run long enough for the branch and bound, the incumbent's inner
                # minimum starts from an upper bound: its values at the previous point's grid
                # witnesses that are candidates here (the smallest is the search's hint) and at
                # this point's B vertices (short runs are scanned whole: nothing to gain)
                m0 = np.inf
                qh = -1
                long_run = False
                for r in range(b_lo, b_hi + 1):
                    if B_runs[sb, r, 1] - B_runs[sb, r, 0] + 1 > SEGMENT:
                        long_run = True
                        break
                for wi in range(npw if long_run else 0):
                    q = pwit[wi]
                    if q < G_B and _in_runs(B_runs, sb, b_lo, b_hi, q) >= 0:
                        pv = _probe(JT, start, q, G_A, G_B, sa, sb, A_vidx, A_vw, B_vidx, B_vw,
                                    SAt, SBt)  # fmt: skip
                        if pv < m0:
                            m0 = pv
                            qh = q
                for vs in range(B_nv[sb] if long_run else 0):
                    pv = _probe(JT, start, G_B + vs, G_A, G_B, sa, sb, A_vidx, A_vw, B_vidx,
                                B_vw, SAt, SBt)  # fmt: skip
                    m0 = min(m0, pv)
                best, bb = _inner(
                    J, JT, spv, spi, start, m0, -np.inf, G_A, G_B, sa, sb, B_runs, b_lo,
                    b_hi, B_nv, A_vidx, A_vw, B_vidx, B_vw, in_lo, in_hi, qh, SAt, SBt,
                )  # fmt: skip
                ba = start
                wit[0] = bb
                nw = 1
            # the previous point's grid witnesses that are candidates of this point's B set
            # (neighbouring points' replies are good bounds here too)
            for wi in range(npw):
                q = pwit[wi]
                if q < G_B and _in_runs(B_runs, sb, b_lo, b_hi, q) >= 0:
                    nw = _witness(wit, nw, q)
            # walk the A candidates in canonical order: grid runs (a segment at a time), then
            # vertices; before the incumbent a tie wins (prune only below best: thr_lo), after
            # it a tie loses
            thr_lo = np.nextafter(best, -np.inf)
            base = 0  # canonical position of the current run's first grid point
            for r in range(a_lo, a_hi + 1):
                lo = A_runs[sa, r, 0]
                hi = A_runs[sa, r, 1]
                if hi < lo:
                    continue
                top = _push(st_lo, st_hi, 0, lo, hi)
                while top > 0:
                    top -= 1
                    s0 = st_lo[top]
                    s1 = st_hi[top]
                    p0 = base + s0 - lo
                    p1 = base + s1 - lo
                    if p0 <= inc <= p1:  # never bound a segment holding the incumbent
                        g_inc = lo + inc - base
                        if g_inc + 1 <= s1:
                            top = _push(st_lo, st_hi, top, g_inc + 1, s1)
                        if s0 <= g_inc - 1:
                            top = _push(st_lo, st_hi, top, s0, g_inc - 1)
                        continue
                    thr = thr_lo if p1 < inc else best
                    if nw > 0 and s1 > s0:
                        pruned = False
                        for wi in range(nw):
                            ub = _seg_bound(smax, s0, s1, wit[wi], G_B, sb, B_vidx, B_vw, SBt)
                            if ub <= thr:
                                pruned = True
                                if wi > 0:  # the witness that pruned is tried first next time
                                    wit[0], wit[wi] = wit[wi], wit[0]
                                break
                        if pruned:
                            continue
                    if s1 - s0 + 1 > SEGMENT:
                        mid = (s0 + s1) // 2
                        top = _push(st_lo, st_hi, top, mid + 1, s1)
                        top = _push(st_lo, st_hi, top, s0, mid)
                        continue
                    for g in range(s0, s1 + 1):
                        idx = base + g - lo
                        if idx == inc:
                            continue
                        best, thr_lo, ba, bb, inc, nw = _try(
                            J, JT, spv, spi, g, idx, inc, best, thr_lo, ba, bb, G_A, G_B, sa,
                            sb, B_runs, b_lo, b_hi, B_nv, A_vidx, A_vw, B_vidx, B_vw, in_lo,
                            in_hi, wit, nw, SAt, SBt,
                        )  # fmt: skip
                base += hi - lo + 1
            for vs in range(A_nv[sa]):
                idx = n_grid_cand + vs
                if idx == inc:
                    continue
                g = G_A + vs
                best, thr_lo, ba, bb, inc, nw = _try(
                    J, JT, spv, spi, g, idx, inc, best, thr_lo, ba, bb, G_A, G_B, sa, sb,
                    B_runs, b_lo, b_hi, B_nv, A_vidx, A_vw, B_vidx, B_vw, in_lo, in_hi, wit, nw,
                    SAt, SBt,
                )  # fmt: skip
            out_val[k] = best
            out_a[k] = ba
            out_b[k] = bb
            prev = ba
            for wi in range(nw):
                pwit[wi] = wit[wi]
            npw = nw


@njit(cache=True, parallel=True, nogil=True)
def maxmin_kernel(  # type: ignore[no-untyped-def]
    J, JT, spv, spi, smax, a_set, b_set,
    A_runs, A_nv, A_vidx, A_vw,
    B_runs, B_nv, B_vidx, B_vw,
    init, out_val, out_a, out_b, SAt, SBt,
):  # fmt: skip
    """:func:`_maxmin_chunks` on every chunk, in parallel: each chunk on one thread with its
    own scratch (the results do not depend on how chunks are shared out)."""
    n = a_set.shape[0]
    n_chunks = (n + CHUNK - 1) // CHUNK
    for c in prange(n_chunks):
        scratch = np.empty(SCRATCH, dtype=np.int64)
        c0 = np.int64(c)  # one signature (a prange index may be typed unsigned)
        _maxmin_chunks(J, JT, spv, spi, smax, a_set, b_set, A_runs, A_nv, A_vidx, A_vw,
                       B_runs, B_nv, B_vidx, B_vw, init, out_val, out_a, out_b, c0, c0 + 1,
                       scratch, SAt, SBt)  # fmt: skip


#: a team's candidate sets as the kernel takes them: ``(runs, nv, vidx, vw)``
Packed = tuple[IntArray, IntArray, IntArray, FloatArray]


def _widths(A_vidx: IntArray, B_vidx: IntArray) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The stencil widths as the kernel's types: tuples of that many zeros when both teams'
    widths are one of :data:`CONSTANT_WIDTHS` and equal (the kernel is compiled for that
    width), else empty tuples (the generic compilation reads the widths from the arrays)."""
    SA, SB = int(A_vidx.shape[2]), int(B_vidx.shape[2])
    if SA == SB and SA in CONSTANT_WIDTHS:
        return (0,) * SA, (0,) * SB
    return (), ()


def maxmin(
    J: FloatArray, a_set: IntArray, b_set: IntArray, A: Packed, B: Packed,
    tables: Tables | None = None, init: IntArray | None = None,
) -> tuple[FloatArray, IntArray, IntArray]:  # fmt: skip
    """Run the kernel. ``A = (runs, nv, vidx, vw)`` for the maximizing side; likewise ``B``.
    ``tables`` (from :func:`prepare`) may be passed to reuse them across calls on one ``J``;
    ``init: (P,)`` optional warm-start incumbents (candidate codes as returned in ``arg_a``, -1
    for none): the same results, less work when they are the winners."""
    JT, spv, spi, smax = prepare(J) if tables is None else tables
    n = a_set.shape[0]
    val, arg_a, arg_b = np.empty(n), np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    if init is None:
        init = np.full(n, -1, dtype=np.int64)
    maxmin_kernel(
        np.ascontiguousarray(J), JT, spv, spi, smax,
        np.ascontiguousarray(a_set, dtype=np.int64), np.ascontiguousarray(b_set, dtype=np.int64),
        A[0], A[1], A[2], A[3], B[0], B[1], B[2], B[3],
        np.ascontiguousarray(init, dtype=np.int64), val, arg_a, arg_b, *_widths(A[2], B[2]),
    )  # fmt: skip
    return val, arg_a, arg_b


def _candidates(
    runs: IntArray, nv: IntArray, vidx: IntArray, vw: FloatArray, s: int, G: int
) -> tuple[IntArray, IntArray, FloatArray]:
    """Codes, interpolation indices ``(C, S)`` and weights ``(C, S)`` of set ``s``'s candidates."""
    grid = [np.arange(lo, hi + 1) for lo, hi in runs[s] if hi >= lo]
    g = np.concatenate(grid) if grid else np.zeros(0, dtype=np.int64)
    S = vidx.shape[2]
    gi = np.repeat(g[:, None], S, axis=1)
    gw = np.zeros((g.size, S))
    gw[:, 0] = 1.0
    k = int(nv[s])
    codes = np.concatenate([g, G + np.arange(k)])
    return codes, np.concatenate([gi, vidx[s, :k]]), np.concatenate([gw, vw[s, :k]])


def maxmin_numpy(
    J: FloatArray, a_set: IntArray, b_set: IntArray, A: Packed, B: Packed
) -> tuple[FloatArray, IntArray, IntArray]:
    """Reference for :func:`maxmin`: the full value matrix at every point, no pruning."""
    G_A, G_B = J.shape
    n = a_set.shape[0]
    val, arg_a, arg_b = np.empty(n), np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    for k in range(n):
        ca, ia, wa = _candidates(*A, int(a_set[k]), G_A)
        cb, ib, wb = _candidates(*B, int(b_set[k]), G_B)
        # M[i, j] = sum_l wa[i, l] * sum_l2 wb[j, l2] * J[ia[i, l], ib[j, l2]]
        inner = np.einsum("jm,iljm->ilj", wb, J[ia[:, :, None, None], ib[None, None, :, :]])
        M = np.einsum("il,ilj->ij", wa, inner)
        mins = M.min(axis=1)
        i = int(np.argmax(mins))
        j = int(np.argmin(M[i]))
        val[k], arg_a[k], arg_b[k] = mins[i], ca[i], cb[j]
    return val, arg_a, arg_b


# ----------------------------------------------------------------------------- independent sets
# When each team's sets depend only on its own grid point (kernels that ignore the opponent),
# the inner minimum ``inner(a, j) = min_{b in C_B(j)} Jhat(a, b)`` is shared by every A set that
# has candidate ``a``; we compute it once per candidate row ``a`` (every A grid point, every A
# vertex) and every B set ``j``, then take range maxima over the A sets' grid runs.


@njit(cache=True, parallel=True, nogil=True)
def _inner_rows(  # type: ignore[no-untyped-def]
    J, A_nv, A_vidx, A_vw, B_runs, B_nv, B_vidx, B_vw, r0, r1, thresh, probe, out_val, out_arg
):  # fmt: skip
    """Inner minima of candidate rows ``r0..r1`` over every B set. For vertex rows of A set
    ``i`` a pair ``(i, j)`` is skipped (its upper bound stored) when the value at the probe
    ``probe[i, j]`` is already ``<= thresh[i, j]``, the best grid candidate's value: such a
    vertex cannot be chosen (vertices must beat the grid strictly)."""
    G_A, G_B = J.shape
    VA = A_vidx.shape[1]
    K = _log2(G_B) + 1
    lg = np.zeros(G_B + 1, dtype=np.int64)
    for q in range(2, G_B + 1):
        lg[q] = lg[q // 2] + 1
    for r in prange(r0, r1):
        o = r - r0
        row = np.empty(G_B)
        if r < G_A:
            for q in range(G_B):
                row[q] = J[r, q]
        else:
            i = (r - G_A) // VA
            s = (r - G_A) % VA
            if s >= A_nv[i]:
                for j in range(B_runs.shape[0]):
                    out_val[o, j] = np.inf
                    out_arg[o, j] = -1
                continue
            for q in range(G_B):
                row[q] = 0.0
            for li in range(A_vidx.shape[2]):
                w = A_vw[i, s, li]
                src = A_vidx[i, s, li]
                for q in range(G_B):
                    row[q] += w * J[src, q]
        sp = np.empty((K, G_B))
        sa = np.empty((K, G_B), dtype=np.int32)
        for q in range(G_B):
            sp[0, q] = row[q]
            sa[0, q] = q
        for k in range(1, K):
            h = 1 << (k - 1)
            for q in range(G_B - (1 << k) + 1):
                if sp[k - 1, q + h] < sp[k - 1, q]:
                    sp[k, q] = sp[k - 1, q + h]
                    sa[k, q] = sa[k - 1, q + h]
                else:
                    sp[k, q] = sp[k - 1, q]
                    sa[k, q] = sa[k - 1, q]
        for j in range(B_runs.shape[0]):
            m = np.inf
            mq = -1
            pq = probe[(r - G_A) // VA, j] if r >= G_A else -1
            if pq >= 0:  # -1: the set has no grid candidate to beat
                if pq < G_B:
                    ub = row[pq]
                else:
                    ub = 0.0
                    for li in range(B_vidx.shape[2]):
                        ub += B_vw[j, pq - G_B, li] * row[B_vidx[j, pq - G_B, li]]
                if ub <= thresh[(r - G_A) // VA, j]:
                    out_val[o, j] = ub
                    out_arg[o, j] = pq
                    continue
            for rr in range(B_runs.shape[1]):
                lo = B_runs[j, rr, 0]
                hi = B_runs[j, rr, 1]
                if hi < lo:
                    break  # compacted: the non-empty runs come first
                k = lg[hi - lo + 1]
                h2 = hi - (1 << k) + 1
                if sp[k, h2] < sp[k, lo]:
                    v = sp[k, h2]
                    qq = sa[k, h2]
                else:
                    v = sp[k, lo]
                    qq = sa[k, lo]
                if v < m:
                    m = v
                    mq = qq
            for s in range(B_nv[j]):
                v = 0.0
                for li in range(B_vidx.shape[2]):
                    v += B_vw[j, s, li] * row[B_vidx[j, s, li]]
                if v < m:
                    m = v
                    mq = G_B + s
            out_val[o, j] = m
            out_arg[o, j] = mq


@njit(cache=True, parallel=True, nogil=True)
def _outer_grid(inner_val, inner_arg, spv, spi, A_runs, out_val, out_a, out_b):  # type: ignore[no-untyped-def]
    """Best grid candidate of every pair: range maxima of the grid rows' inner minima over each
    A set's runs (first index on ties); ``-inf`` and ``-1`` where a set has no grid point."""
    for i in prange(out_val.shape[0]):
        for j in range(inner_val.shape[1]):
            best = -np.inf
            ba = -1
            for rr in range(A_runs.shape[1]):
                lo = A_runs[i, rr, 0]
                hi = A_runs[i, rr, 1]
                if hi < lo:
                    continue
                k = _log2(hi - lo + 1)
                h2 = hi - (1 << k) + 1
                # spv holds -inner: its range minimum is the range maximum
                if spv[k, h2, j] < spv[k, lo, j]:
                    v = -spv[k, h2, j]
                    g = spi[k, h2, j]
                else:
                    v = -spv[k, lo, j]
                    g = spi[k, lo, j]
                if v > best:
                    best = v
                    ba = g
            out_val[i, j] = best
            out_a[i, j] = ba
            out_b[i, j] = inner_arg[ba, j] if ba >= 0 else -1


def compact_runs(runs: IntArray) -> IntArray:
    """Move each set's non-empty runs to the front (order kept), dropping all-empty columns."""
    nonempty = runs[..., 1] >= runs[..., 0]
    order = np.argsort(~nonempty, axis=1, kind="stable")
    out = np.take_along_axis(runs, order[..., None], axis=1)
    width = max(1, int(nonempty.sum(axis=1).max()))
    return np.ascontiguousarray(out[:, :width])


@njit(cache=True, parallel=True, nogil=True)
def _fold_vertices(inner_val, inner_arg, r0, G_A, VA, A_nv, out_val, out_a, out_b):  # type: ignore[no-untyped-def]
    """Fold the vertex rows ``r0..`` (a block of whole A sets) into the grid-only result, in
    vertex order with strict improvement: the same choice as a full outer pass."""
    i0 = (r0 - G_A) // VA
    n_sets = inner_val.shape[0] // VA
    for di in prange(n_sets):
        i = i0 + di
        for j in range(inner_val.shape[1]):
            for s in range(A_nv[i]):
                v = inner_val[di * VA + s, j]
                if v > out_val[i, j]:
                    out_val[i, j] = v
                    out_a[i, j] = G_A + s
                    out_b[i, j] = inner_arg[di * VA + s, j]


#: entries ``G_A x slab`` of one slab of :func:`maxmin_independent`'s range-maximum tables: their
#: ``floor(log2 G_A) + 1`` levels take 12 bytes an entry each (2^20 entries: about 140 MB at
#: G_A = 1820, the 5-state grid at R = 12; 2^22 made the 5-state solve's peak 0.4 GB higher)
SLAB_ENTRIES = 1 << 20


def maxmin_independent(
    J: FloatArray,
    A: tuple[IntArray, IntArray, IntArray, FloatArray],
    B: tuple[IntArray, IntArray, IntArray, FloatArray],
    rows_per_block: int = 4096,
) -> tuple[FloatArray, IntArray, IntArray]:
    """:func:`maxmin` at every pair ``(i, j)`` when A's sets are indexed by A's grid point ``i``
    and B's by B's grid point ``j``. Returns ``(G_A, G_B)`` arrays; the same tie rule.

    Memory: the grid rows' inner minima and their range-maximum tables (``G_A x G_B`` each, per
    level), plus one block of vertex rows at a time."""
    J = np.ascontiguousarray(J)
    G_A = J.shape[0]
    A_runs, A_nv, A_vidx, A_vw = A
    B_runs, B_nv, B_vidx, B_vw = B
    VA = A_vidx.shape[1]
    n_Bsets = B_runs.shape[0]
    B_runs = compact_runs(B_runs)
    val = np.empty((G_A, n_Bsets))
    arg_a = np.empty((G_A, n_Bsets), dtype=np.int64)
    arg_b = np.empty((G_A, n_Bsets), dtype=np.int64)

    def rows(r0: int, r1: int, thresh: FloatArray, probe: IntArray) -> tuple[FloatArray, IntArray]:
        v = np.empty((r1 - r0, n_Bsets))
        g = np.empty((r1 - r0, n_Bsets), dtype=np.int64)
        _inner_rows(J, A_nv, A_vidx, A_vw, B_runs, B_nv, B_vidx, B_vw, r0, r1, thresh, probe, v, g)
        return v, g

    # 1. grid rows; 2. the best grid candidate of every pair (range maxima over A's runs);
    # 3. vertex rows, a block of A sets at a time, skipping pairs whose vertex cannot beat the
    #    grid winner, folded in vertex order (strict improvement, as the per-point kernel does).
    no_prune = np.zeros((1, 1)), np.zeros((1, 1), dtype=np.int64)
    grid_val, grid_arg = rows(0, G_A, *no_prune)
    # range-maximum tables over A for a slab of B sets at a time (bounded memory; every pair's
    # result is the same as with one table for all B sets)
    slab = max(1, SLAB_ENTRIES // max(1, G_A))
    for j0 in range(0, n_Bsets, slab):
        j1 = min(n_Bsets, j0 + slab)
        spv, spi = sparse_table_min(np.ascontiguousarray(-grid_val[:, j0:j1].T))
        v_s = np.empty((G_A, j1 - j0))
        a_s = np.empty((G_A, j1 - j0), dtype=np.int64)
        b_s = np.empty((G_A, j1 - j0), dtype=np.int64)
        gv = np.ascontiguousarray(grid_val[:, j0:j1])
        ga = np.ascontiguousarray(grid_arg[:, j0:j1])
        _outer_grid(gv, ga, spv, spi, A_runs, v_s, a_s, b_s)
        val[:, j0:j1], arg_a[:, j0:j1], arg_b[:, j0:j1] = v_s, a_s, b_s
        del spv, spi
    thresh, probe = val.copy(), arg_b.copy()
    sets_per_block = max(1, rows_per_block // max(VA, 1))
    for i0 in range(0, G_A, sets_per_block):
        i1 = min(G_A, i0 + sets_per_block)
        r0, r1 = G_A + i0 * VA, G_A + i1 * VA
        v, g = rows(r0, r1, thresh, probe)
        _fold_vertices(v, g, r0, G_A, VA, A_nv, val, arg_a, arg_b)
    return val, arg_a, arg_b
