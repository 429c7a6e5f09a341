"""Fitted power laws (rates and orders) that say when they can be trusted (issues 19 and 27).

A rate is the least-squares slope of ``log y`` on ``log x``: the gap study's
``gap ~ min(N1, N2)^slope`` (paper, "Performance Guarantees": slope <= -1/2) and the sweep's
discretization order ``|value(R) - value(R_max)| ~ R^-p``. Such a fit is only as good as its
points, and each point gets a status (:func:`point_status`, one function for the fit, the table
and the figure):

- *signed* fits (the gap study, :func:`fit_gap_rate`): a gap is a shortfall, so only a
  **positive** gap can follow the paper's rate. A gap at or below zero (the deployed team did
  at least as well as the reference) is :data:`BELOW`, a positive gap within two of its standard
  errors of zero (a Monte Carlo gap lost in sampling noise; exact values have standard error 0)
  is :data:`NOISE`; neither is fitted (fitting ``|gap|`` of a negative gap reads "better than the
  reference" as a shortfall shrinking at some rate).
- *unsigned* fits (:func:`fit_rate`, the sweep's order of ``|difference|``): ``|y|`` is fitted,
  except zeros and points within two standard errors of zero;
- non-finite values are never fitted.

A fit is **unreliable** when fewer than :data:`MIN_POINTS` points remain (two points always fit
a line exactly, so they carry no evidence of a power law; a signed fit then has no slope at all:
no rate can be fitted) or when the slope's standard error exceeds half the slope's size (the
data do not pin the rate down).

Every consumer (tables, ``--json``, figure legends) shows the flag and its reason next to the
number, so a noise-dominated study is never read as a confirmed rate; a figure draws its fitted
line with :meth:`Rate.line`, the fit itself.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: fewest points of a fit that may be called reliable (three: the residual has a degree of
#: freedom, so the slope has a standard error at all)
MIN_POINTS = 3
#: points with ``|y| <= NOISE_Z * stderr`` are noise and left out of the fit
NOISE_Z = 2.0
#: a fit whose slope's standard error exceeds this fraction of ``|slope|`` is unreliable
MAX_RELATIVE_STDERR = 0.5

#: a point's status (:func:`point_status`): in the fit
FITTED = "fitted"
#: signed fits: positive and above noise, but too few such points for a rate (no fit made)
TOO_FEW = "too few to fit"
#: within :data:`NOISE_Z` standard errors of 0 (a positive gap, or any point of an unsigned fit)
NOISE = "within noise"
#: signed fits: a gap at or below 0 (at or below the reference)
BELOW = "at or below the reference"
#: unsigned fits: exactly 0 (no logarithm)
ZERO = "zero"
#: not a finite number (or ``x`` not a finite positive number)
NOT_FINITE = "not finite"


@dataclass(frozen=True)
class Rate:
    """A fitted power law ``y ~ C x^slope`` (``|y|`` for unsigned fits).

    ``slope`` (None when fewer than two points qualify, or fewer than :data:`MIN_POINTS` in a
    signed fit), ``stderr`` its standard error (None below three points), ``used`` of ``total``
    points in the fit, ``reliable`` and, when not, ``reason`` (one line); ``intercept`` the
    fit's ``log C`` and ``status`` each point's :func:`point_status`, in the order given.
    """

    slope: float | None
    stderr: float | None
    used: int
    total: int
    reliable: bool
    reason: str | None
    #: what the points are, in messages (``"rows"`` of the gap study)
    what: str = "points"
    intercept: float | None = None
    status: tuple[str, ...] = ()

    def line(self, x: Sequence[float] | np.ndarray) -> np.ndarray:
        """The fitted power law ``exp(intercept) x^slope`` at ``x`` (empty when no slope): the
        line a figure draws, so it is the fit the table reports."""
        xs = np.asarray(x, dtype=np.float64)
        if self.slope is None or self.intercept is None:
            return np.zeros(0)
        return np.exp(self.intercept + self.slope * np.log(xs))

    def to_json(self) -> dict[str, object]:
        return {
            "slope": self.slope,
            "stderr": self.stderr,
            "points_used": self.used,
            "points": self.total,
            "reliable": self.reliable,
            "reason": self.reason,
            "point_status": list(self.status),
        }

    def describe(self, value: str = "slope", sign: float = 1.0, short: bool = False) -> str:
        """``-0.952 ± 0.031 (7 of 7 rows)`` and, when unreliable, ``; unreliable: reason``
        (``short``: the word only, for a legend). ``sign = -1`` shows ``-slope`` (an order ``p``
        of ``R^-p``)."""
        if self.slope is None:
            text = f"no {value}"
        else:
            text = f"{_num(sign * self.slope, '.3f')}"
            if self.stderr is not None:
                text += f" ± {self.stderr:.3f}"
        text += f" ({self.used} of {self.total} {self.what})"
        if not self.reliable:
            text += ", unreliable" if short else f"; unreliable: {self.reason}"
        return text


def _num(v: float, spec: str) -> str:
    text = format(v, spec)
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text




def point_status(
    x: Sequence[float], y: Sequence[float], stderr: Sequence[float] | None = None, *,
    signed: bool = False,
) -> tuple[str, ...]:  # fmt: skip
    """Each point's status in a fit (module docstring): :data:`FITTED`, :data:`NOISE`,
    :data:`BELOW` (signed), :data:`ZERO` (unsigned) or :data:`NOT_FINITE` (a signed fit with
    too few :data:`FITTED` points then makes them :data:`TOO_FEW`). ``stderr``: each
    ``y``'s standard error (0 for an exact value; NaN: unknown, so never above noise)."""
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    se = np.zeros_like(ys) if stderr is None else np.asarray(stderr, dtype=np.float64)
    if not xs.shape == ys.shape == se.shape or xs.ndim != 1:
        raise ValueError(f"x, y and stderr must be 1-d of one length, not {xs.shape}, "
                         f"{ys.shape}, {se.shape}")  # fmt: skip
    out = []
    for xi, yi, ei in zip(xs.tolist(), ys.tolist(), se.tolist(), strict=True):
        noise = NOISE_Z * (ei if math.isfinite(ei) else math.inf)
        if not (math.isfinite(yi) and math.isfinite(xi) and xi > 0):
            out.append(NOT_FINITE)
        elif signed:
            if yi > noise:
                out.append(FITTED)
            elif ei != 0 and abs(yi) <= noise:  # e.g. a Monte Carlo gap -1e-4 +- 1e-3
                out.append(NOISE)
            else:  # 0 exactly, or below 0 by more than the noise
                out.append(BELOW)
        elif yi == 0:
            out.append(ZERO)
        else:
            out.append(FITTED if abs(yi) > noise else NOISE)
    return tuple(out)


def fit_rate(
    x: Sequence[float],
    y: Sequence[float],
    stderr: Sequence[float] | None = None,
    *,
    what: str = "points",
    signed: bool = False,
) -> Rate:
    """Fit ``log|y| = a + slope log x`` over the qualifying points (module docstring).

    ``stderr``: each ``y``'s standard error (0 for an exact value; None: all exact). ``what``
    names the points in the reason (``"rows"``). ``signed``: only positive ``y`` above noise
    qualify and below :data:`MIN_POINTS` of them there is no slope (:func:`fit_gap_rate`).
    """
    status = point_status(x, y, stderr, signed=signed)
    ok = np.array([s == FITTED for s in status], dtype=bool)
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    total = int(xs.size)
    lx, ly = np.log(xs[ok]), np.log(np.abs(ys[ok]))
    used = int(lx.size)
    counts = {k: status.count(k) for k in (BELOW, NOISE, ZERO, NOT_FINITE)}
    words = {BELOW: BELOW, NOISE: f"within {NOISE_Z:g} standard errors of 0",
             ZERO: "zero or not finite", NOT_FINITE: "zero or not finite"}  # fmt: skip
    if signed:
        words[NOT_FINITE] = NOT_FINITE
    grouped: dict[str, int] = {}
    for k, c in counts.items():
        if c:
            grouped[words[k]] = grouped.get(words[k], 0) + c
    left_out = [f"{c} {w}" for w, c in grouped.items()]
    why_out = f" ({', '.join(left_out)})" if left_out else ""

    def rate(slope: float | None, se: float | None, reliable: bool, reason: str | None,
             intercept: float | None) -> Rate:  # fmt: skip
        return Rate(slope, se, used, total, reliable, reason, what, intercept, status)

    few = used < MIN_POINTS or (used and np.ptp(lx) == 0)
    if signed and few:
        n_x = len(set(lx.tolist()))
        distinct = f", at {n_x} distinct x" if used >= MIN_POINTS else ""
        status = tuple(TOO_FEW if s == FITTED else s for s in status)  # nothing was fitted
        return rate(None, None, False,
                    f"no rate can be fitted: {used} of {total} {what} qualify{why_out}"
                    f"{distinct}; a fit needs {MIN_POINTS}", None)  # fmt: skip
    if used < 2 or np.ptp(lx) == 0:
        return rate(None, None, False,
                    f"{used} of {total} {what} qualify{why_out}; a fit needs {MIN_POINTS}",
                    None)  # fmt: skip
    dx = lx - lx.mean()
    sxx = float(dx @ dx)
    slope = float(dx @ (ly - ly.mean()) / sxx)
    intercept = float(ly.mean() - slope * lx.mean())
    if used < MIN_POINTS:
        return rate(slope, None, False,
                    f"only {used} of {total} {what} qualify{why_out}; a fit needs "
                    f"{MIN_POINTS}", intercept)  # fmt: skip
    resid = ly - ly.mean() - slope * dx
    s = math.sqrt(float(resid @ resid) / (used - 2) / sxx)
    if s > MAX_RELATIVE_STDERR * abs(slope):
        return rate(slope, s, False,
                    f"the slope's standard error {s:.2g} exceeds half its size "
                    f"{abs(slope):.2g}", intercept)  # fmt: skip
    return rate(slope, s, True, None, intercept)


def fit_gap_rate(
    x: Sequence[float], y: Sequence[float], stderr: Sequence[float] | None = None, *,
    what: str = "rows",
) -> Rate:  # fmt: skip
    """The gap study's rate: :func:`fit_rate` over the positive gaps above noise only
    (``signed``), no slope with fewer than :data:`MIN_POINTS` of them."""
    return fit_rate(x, y, stderr, what=what, signed=True)
