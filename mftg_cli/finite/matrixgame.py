"""Zero-sum matrix games ``M: (nA, nB)`` (rows maximize): the stage games of the finite game.

- :func:`matrix_game`: the value and optimal mixtures by one LP (scipy's HiGHS), skipped at a
  pure saddle point (the backward induction of a finite horizon; the value is within the LP's
  tolerance, about 1e-9).
- :func:`certified_game`: the same with a certified error, for Shapley's value iteration of the
  discounted infinite horizon, whose stop needs each stage value to far better than the LP's
  tolerance and which solves the same states' games over and over. Any pair of mixtures ``x, y``
  brackets the value: ``min_j (x^T M)_j <= val(M) <= max_i (M y)_i``. Optimal mixtures equalize
  the opponent's payoffs on the other's support, so on a guessed support pair ``(I, J)`` the
  linear systems ``M[I, J]^T x = v 1, sum x = 1`` and ``M[I, J] y = w 1, sum y = 1`` give
  candidate mixtures whose bracket is the error (0 up to rounding when the guess is right). The
  guess is the previous iteration's supports (a warm start: the stage matrices change little
  between iterations, their supports rarely); only when its bracket is not tight is an LP
  solved, and its supports are then polished the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..arrays import FloatArray, IntArray

#: Stage matrices with ``min max - max min`` at most this (relative to ``1 + max |M|``) are
#: treated as having a pure saddle point (no LP).
SADDLE_TOL = 1e-12
#: A certified bracket at most this wide (relative to ``1 + max |M|``) is accepted without an
#: LP: rounding of the equalizing solve is ~1e-16 relative, so a right support guess lands far
#: below it and a wrong one far above.
ACCEPT = 1e-13
#: Mixture weights above this count as in the support of an LP's solution.
SUPPORT_TOL = 1e-12


@dataclass
class MatrixGame:
    """The value of a matrix game ``M: (nA, nB)`` (row player maximizes) and optimal mixtures
    ``x: (nA,)``, ``y: (nB,)``; ``lp`` whether an LP was needed (no pure saddle)."""

    value: float
    x: FloatArray
    y: FloatArray
    lp: bool


def _lp(M: FloatArray, lo: float, hi: float) -> tuple[FloatArray, FloatArray, float]:
    """HiGHS on ``max v`` s.t. ``x^T M[:, j] >= v``, ``sum x = 1``, ``x >= 0`` after dropping
    rows whose maximum is below the max-min and columns whose minimum is above the min-max (never
    in an optimal support). Returns ``x``, Red's ``y`` (the constraints' dual) and ``v``."""
    from scipy.optimize import linprog

    nA, nB = M.shape
    rows = np.flatnonzero(M.max(axis=1) >= lo)
    cols = np.flatnonzero(M.min(axis=0) <= hi)
    sub = M[np.ix_(rows, cols)]
    a, b = sub.shape
    c = np.zeros(a + 1)
    c[-1] = -1.0  # minimize -v
    A_ub = np.hstack([-sub.T, np.ones((b, 1))])  # v - x^T M[:, j] <= 0
    A_eq = np.zeros((1, a + 1))
    A_eq[0, :a] = 1.0
    bounds = [(0.0, None)] * a + [(None, None)]
    res = linprog(c, A_ub=A_ub, b_ub=np.zeros(b), A_eq=A_eq, b_eq=[1.0], bounds=bounds,
                  method="highs")  # fmt: skip
    if res.status != 0:
        raise RuntimeError(f"matrix game LP failed: {res.message}")
    x, y = np.zeros(nA), np.zeros(nB)
    x[rows] = np.clip(res.x[:a], 0.0, None)
    x /= x.sum()
    dual = np.clip(-np.asarray(res.ineqlin.marginals), 0.0, None)
    y[cols] = dual / dual.sum() if dual.sum() > 0 else 1.0 / b
    return x, y, float(-res.fun)


def matrix_game(M: FloatArray) -> MatrixGame:
    """Value and optimal mixed strategies of the zero-sum matrix game ``M`` (rows maximize).

    A pure saddle point (``max_i min_j == min_j max_i`` within :data:`SADDLE_TOL`) is returned
    without an LP (the first maximin row, the first minimax column). Otherwise HiGHS solves the
    LP of :func:`_lp`. The value is clipped to ``[max min, min max]`` (LP tolerance, about 1e-9).
    """
    rowmin, colmax = M.min(axis=1), M.max(axis=0)
    i, j = int(np.argmax(rowmin)), int(np.argmin(colmax))
    lo, hi = float(rowmin[i]), float(colmax[j])
    nA, nB = M.shape
    if hi - lo <= SADDLE_TOL * (1.0 + float(np.abs(M).max())):
        x, y = np.zeros(nA), np.zeros(nB)
        x[i], y[j] = 1.0, 1.0
        return MatrixGame(lo, x, y, False)
    x, y, v = _lp(M, lo, hi)
    return MatrixGame(float(np.clip(v, lo, hi)), x, y, True)


# --------------------------------------------------------------------------- certified
@dataclass
class CertifiedGame:
    """``value`` with ``|value - val(M)| <= error``; ``x, y`` mixtures certifying it
    (``min(x^T M) >= value - error``, ``max(M y) <= value + error``); ``rows, cols`` their
    supports (the next warm start); ``lp`` whether an LP was solved."""

    value: float
    error: float
    x: FloatArray
    y: FloatArray
    rows: IntArray
    cols: IntArray
    lp: bool


def _equalize(A: FloatArray) -> FloatArray | None:
    """Mixture ``z`` over the rows of ``A: (k, l)`` making ``z^T A`` constant: solves
    ``[A^T, -1; 1^T, 0] [z; v] = [0; 1]`` (least squares when ``k != l``); None if singular or
    ``z`` is not a mixture (a weight below ``-1e-12``)."""
    k, m = A.shape
    S = np.zeros((m + 1, k + 1))
    S[:m, :k] = A.T
    S[:m, k] = -1.0
    S[m, :k] = 1.0
    rhs = np.zeros(m + 1)
    rhs[m] = 1.0
    try:
        if k == m:
            sol = np.linalg.solve(S, rhs)
        else:
            sol = np.linalg.lstsq(S, rhs, rcond=None)[0]
    except np.linalg.LinAlgError:
        return None
    z = sol[:k]
    if not np.all(np.isfinite(z)) or np.min(z) < -1e-12:
        return None
    z = np.clip(z, 0.0, None)
    tot = z.sum()
    return None if tot <= 0 else z / tot


def _bracket(M: FloatArray, rows: IntArray, cols: IntArray) -> CertifiedGame | None:
    """The equalizing mixtures on ``(rows, cols)`` and their certified bracket, or None."""
    x_s = _equalize(M[np.ix_(rows, cols)])
    y_s = _equalize(M[np.ix_(rows, cols)].T)
    if x_s is None or y_s is None:
        return None
    x, y = np.zeros(M.shape[0]), np.zeros(M.shape[1])
    x[rows], y[cols] = x_s, y_s
    lo, hi = float(np.min(x @ M)), float(np.max(M @ y))
    if hi < lo:  # rounding at an exact solution
        lo = hi = 0.5 * (lo + hi)
    return CertifiedGame(0.5 * (lo + hi), 0.5 * (hi - lo), x, y, rows, cols, False)


def certified_game(M: FloatArray, warm: tuple[IntArray, IntArray] | None = None) -> CertifiedGame:
    """The value of ``M`` with a certified error (module docstring): a pure saddle, else the
    equalizing mixtures on the ``warm`` supports, else an LP polished on its supports."""
    rowmin, colmax = M.min(axis=1), M.max(axis=0)
    i, j = int(np.argmax(rowmin)), int(np.argmin(colmax))
    lo, hi = float(rowmin[i]), float(colmax[j])
    nA, nB = M.shape
    scale = 1.0 + float(np.abs(M).max())
    if hi - lo <= SADDLE_TOL * scale:
        x, y = np.zeros(nA), np.zeros(nB)
        x[i], y[j] = 1.0, 1.0
        one_i, one_j = np.array([i]), np.array([j])
        return CertifiedGame(lo, hi - lo, x, y, one_i, one_j, False)
    if warm is not None:
        rows, cols = warm
        if rows.size and cols.size and rows.max() < nA and cols.max() < nB:
            got = _bracket(M, rows, cols)
            if got is not None and got.error <= ACCEPT * scale:
                return got
    x, y, v = _lp(M, lo, hi)
    rows, cols = np.flatnonzero(x > SUPPORT_TOL), np.flatnonzero(y > SUPPORT_TOL)
    best = CertifiedGame(float(np.clip(v, lo, hi)), 0.0, x, y, rows, cols, True)
    lo_c, hi_c = float(np.min(x @ M)), float(np.max(M @ y))
    best.value, best.error = 0.5 * (lo_c + hi_c), 0.5 * max(hi_c - lo_c, 0.0)
    got = _bracket(M, rows, cols)
    if got is not None and got.error < best.error:
        got.lp = True
        return got
    return best
