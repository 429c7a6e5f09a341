"""What ``mftg evaluate`` and ``mftg gap`` compute for an LQ game (plain functions; the CLI and
the API render them).

- :func:`evaluate`: Blue's expected objective with N1 Blue and N2 Red agents playing named
  strategies (:mod:`.strategies`), exactly (:func:`.finite.exact_return`, any N in O(T d^3)) or
  by Monte Carlo (:func:`.montecarlo.monte_carlo`), with the coordinator value beside it.
- :func:`gap_study`: per total N (``N1 = round(rho N)``, ``N2 = N - N1``) the value of the
  mean-field strategies and of each team's exact best response to the other's mean-field
  strategy, as a :class:`~mftg_cli.finite.gap.GapReport`, so that its fit, table, ``--json`` and
  figure are the finite-state study's own. The reference is the coordinator value ``V``. All
  values are exact. The best response to the mean-field strategy is the mean-field strategy
  itself at every N (certainty equivalence: the best response's deviation gain is the team's
  deviation LQR, and its mean gain solves the same Riccati recursion, whose noise only shifts
  constants), so the best-response columns equal the mean-field one and the gap is
  ``|J^N - V| = O(1/N)``: the means' noise ``W/N`` and the deviations' ``(N-1)/N`` factors.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ..errors import UserError
from ..finite.gap import DEFAULT_NS, GapReport, GapRow, OpponentValue, fit_series
from ..finite.teamspace import split_population
from .finite import best_response, exact_return
from .model import LQGame
from .montecarlo import monte_carlo
from .riccati import LinearStrategy, LQSolution
from .strategies import name_of, resolve

#: the 95% normal quantile (as :mod:`mftg_cli.finite.rollouts`)
Z95 = 1.959963984540054
#: what the deployed team plays and meets in the LQ gap study
DEPLOYED = "mean-field"
OPPONENTS = ("mean-field", "best-response")
#: the note beside every reported gap
BEST_RESPONSE_NOTE = (
    "the best response to the mean-field strategy is the mean-field strategy itself at every N "
    "(certainty equivalence), so the gap |J^N - V| is O(1/N): the averaged noise W/N and the "
    "deviations' (N-1)/N factors, not a strategic loss"
)


@dataclass
class LQEvaluation:
    """Blue's objective with ``n1``, ``n2`` agents playing ``blue`` and ``red`` (the
    strategies' names): ``mean`` (``exact``: ``stderr`` 0; else Monte Carlo over ``episodes``
    with ``seed``), ``ci95``; ``value`` the coordinator value ``V`` (``lower_value ==
    upper_value``); the game's ``horizon`` and ``discount``; ``steps`` the decisions per
    episode (an infinite horizon's Monte Carlo cut); ``seconds`` the time taken."""

    def __repr__(self) -> str:
        how = "exact" if self.exact else f"± {self.stderr:.2g} ({self.episodes} episodes)"
        return (f"<LQEvaluation {self.blue} vs {self.red}, N1={self.n1} N2={self.n2}: mean "
                f"{self.mean:.6f} {how}>")

    n1: int
    n2: int
    blue: str
    red: str
    exact: bool
    mean: float
    stderr: float
    ci95: tuple[float, float]
    episodes: int | None
    seed: int
    value: float
    horizon: int | None
    discount: float
    steps: int | None
    seconds: float

    @property
    def gap(self) -> float:
        """``mean - V``."""
        return self.mean - self.value

    def to_json(self) -> dict[str, object]:
        return {
            "kind": "linear-quadratic",
            "n1": self.n1, "n2": self.n2, "blue": self.blue, "red": self.red,
            "exact": self.exact, "mean": self.mean, "stderr": self.stderr,
            "ci95": list(self.ci95), "episodes": self.episodes, "seed": self.seed,
            "lower_value": self.value, "upper_value": self.value,
            "mean_minus_lower": self.gap,
            "horizon": "infinite" if self.horizon is None else self.horizon,
            "discount": self.discount, "steps": self.steps, "seconds": self.seconds,
        }  # fmt: skip


def population(game: LQGame, n: int | None, n1: int | None, n2: int | None) -> tuple[int, int]:
    """``(N1, N2)`` from ``--n`` (split by ``rho``) or ``--n1``/``--n2``."""
    if n is not None and (n1 is not None or n2 is not None):
        raise UserError("--n: give either --n or both --n1 and --n2, not both")
    if n is not None:
        return split_population(game.rho, n)
    if n1 is None or n2 is None:
        raise UserError("--n: give the population size: --n N, or --n1 N1 --n2 N2")
    return n1, n2


def evaluate(
    game: LQGame, sol: LQSolution, n1: int, n2: int, blue: str | LinearStrategy = "mean-field",
    red: str | LinearStrategy = "mean-field", episodes: int = 10_000, seed: int = 0,
    exact: bool = False, steps: int | None = None,
) -> LQEvaluation:
    """Blue's expected objective (module docstring); ``steps``: an infinite horizon's Monte
    Carlo cut (default: where ``gamma^t <= 1e-10``)."""
    start = time.perf_counter()
    bs, rs = resolve(game, sol, blue, red, n1, n2)
    if exact:
        mean, se, eps, used = exact_return(game, bs, rs, n1, n2), 0.0, None, game.horizon
    else:
        mc = monte_carlo(game, bs, rs, n1, n2, episodes, seed, steps)
        mean, se, eps, used = mc.mean, mc.stderr, mc.episodes, mc.steps
    return LQEvaluation(
        n1, n2, name_of(blue, "blue"), name_of(red, "red"), exact, mean, se,
        (mean - Z95 * se, mean + Z95 * se), eps, seed, sol.value, game.horizon,
        game.discount, used, time.perf_counter() - start,
    )  # fmt: skip


def gap_study(
    game: LQGame, sol: LQSolution, ns: Sequence[int] | None = None, side: str = "both",
    progress: Callable[[int, int, str], None] | None = None,
) -> GapReport:
    """The LQ gap study (module docstring) over the totals ``ns`` (default
    :data:`~mftg_cli.finite.gap.DEFAULT_NS`), for ``side`` ``blue``, ``red`` or ``both``."""
    if side not in ("blue", "red", "both"):
        raise UserError(f"--side: must be blue, red or both, not {side!r}")
    start = time.perf_counter()
    totals = list(DEFAULT_NS if ns is None else ns)
    sides = ("blue", "red") if side == "both" else (side,)
    V = sol.value
    rows: list[GapRow] = []
    done, total = 0, len(totals) * len(sides)
    for n in totals:
        n1, n2 = split_population(game.rho, n)
        t0 = time.perf_counter()
        mf = exact_return(game, sol.blue, sol.red, n1, n2)
        mf_s = time.perf_counter() - t0
        for s in sides:
            t0 = time.perf_counter()
            # the deployed team s plays its mean-field strategy; the other best-responds to it
            deployed = sol.blue if s == "blue" else sol.red
            br = best_response(game, "red" if s == "blue" else "blue", deployed, n1, n2).value
            results = [OpponentValue("mean-field", mf, 0.0, True, mf_s),
                       OpponentValue("best-response", br, 0.0, True,
                                     time.perf_counter() - t0)]  # fmt: skip
            sign = 1.0 if s == "blue" else -1.0  # Blue's worst is the lowest, Red's the highest
            # the best response is at least as good for its team as the mean-field strategy;
            # it attains the worst only when better beyond rounding (else the two are tied)
            gain = sign * (float(results[0].value or 0.0) - float(results[1].value or 0.0))
            worst = results[1] if gain > 1e-12 * (1.0 + abs(float(results[0].value or 0.0))) \
                else results[0]
            w = float(worst.value or 0.0)
            rows.append(GapRow(s, n, n1, n2, V, w, 0.0, sign * (V - w), worst.opponent, results))
            done += 1
            if progress is not None:
                progress(done, total, f"N={n} {s}")
    fits = {s: {"gap": fit_series([r for r in rows if r.side == s], "gap")} for s in sides}
    slopes = {s: (fits[s]["gap"].slope, fits[s]["gap"].stderr) for s in sides}
    options: dict[str, object] = {
        "n": totals, "side": side, "reference": "coordinator", "kind": "linear-quadratic",
        "deployed": {"blue": DEPLOYED, "red": DEPLOYED}, "opponents": list(OPPONENTS),
        "note": BEST_RESPONSE_NOTE,
    }  # fmt: skip
    return GapReport(V, V, rows, sides, slopes, options, time.perf_counter() - start, fits)


__all__ = ["BEST_RESPONSE_NOTE", "LQEvaluation", "evaluate", "gap_study", "population"]
