"""Fitted power laws (rates and orders) that say when they can be trusted (issue 19, item 3).

A rate is the least-squares slope of ``log|y|`` on ``log x``: the gap study's
``gap ~ min(N1, N2)^slope`` (paper, "Performance Guarantees": slope <= -1/2) and the sweep's
discretization order ``|value(R) - value(R_max)| ~ R^-p``. Such a fit is only as good as its
points:

- a point whose ``|y|`` is within two of its standard errors of zero (a Monte Carlo gap lost in
  sampling noise) is left out: its logarithm is noise;
- zeros and non-finite values are left out (no logarithm);
- the fit is **unreliable** when fewer than :data:`MIN_POINTS` points remain (two points always
  fit a line exactly, so they carry no evidence of a power law) or when the slope's standard
  error exceeds half the slope's size (the data do not pin the rate down).

Every consumer (tables, ``--json``, figure legends) shows the flag and its reason next to the
number, so a noise-dominated study is never read as a confirmed rate.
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


@dataclass(frozen=True)
class Rate:
    """A fitted power law ``|y| ~ C x^slope``.

    ``slope`` (None when fewer than two points qualify), ``stderr`` its standard error (None
    below three points), ``used`` of ``total`` points in the fit, ``reliable`` and, when not,
    ``reason`` (one line).
    """

    slope: float | None
    stderr: float | None
    used: int
    total: int
    reliable: bool
    reason: str | None
    #: what the points are, in messages (``"rows"`` of the gap study)
    what: str = "points"

    def to_json(self) -> dict[str, object]:
        return {
            "slope": self.slope,
            "stderr": self.stderr,
            "points_used": self.used,
            "points": self.total,
            "reliable": self.reliable,
            "reason": self.reason,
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


def fit_rate(
    x: Sequence[float],
    y: Sequence[float],
    stderr: Sequence[float] | None = None,
    *,
    what: str = "points",
) -> Rate:
    """Fit ``log|y| = a + slope log x`` over the qualifying points (module docstring).

    ``stderr``: each ``y``'s standard error (0 for an exact value; None: all exact). ``what``
    names the points in the reason (``"rows"``).
    """
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    se = np.zeros_like(ys) if stderr is None else np.asarray(stderr, dtype=np.float64)
    total = int(xs.size)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(ys) & (ys != 0) & (xs > 0) & np.isfinite(xs)
        noisy = ok & ~(np.abs(ys) > NOISE_Z * np.nan_to_num(se, nan=np.inf))
    ok &= ~noisy
    lx, ly = np.log(xs[ok]), np.log(np.abs(ys[ok]))
    used = int(lx.size)
    left_out = []
    if noisy.any():
        left_out.append(f"{int(noisy.sum())} within {NOISE_Z:g} standard errors of 0")
    zero = int(total - used - noisy.sum())
    if zero:
        left_out.append(f"{zero} zero or not finite")
    why_out = f" ({', '.join(left_out)})" if left_out else ""
    if used < 2 or np.ptp(lx) == 0:
        return Rate(None, None, used, total, False,
                    f"{used} of {total} {what} qualify{why_out}; a fit needs {MIN_POINTS}",
                    what)  # fmt: skip
    dx = lx - lx.mean()
    sxx = float(dx @ dx)
    slope = float(dx @ (ly - ly.mean()) / sxx)
    if used < MIN_POINTS:
        return Rate(slope, None, used, total, False,
                    f"only {used} of {total} {what} qualify{why_out}; a fit needs "
                    f"{MIN_POINTS}", what)  # fmt: skip
    resid = ly - ly.mean() - slope * dx
    s = math.sqrt(float(resid @ resid) / (used - 2) / sxx)
    if s > MAX_RELATIVE_STDERR * abs(slope):
        return Rate(slope, s, used, total, False,
                    f"the slope's standard error {s:.2g} exceeds half its size "
                    f"{abs(slope):.2g}", what)  # fmt: skip
    return Rate(slope, s, used, total, True, None, what)
