"""What ``mftg evaluate``, ``gap``, ``finite`` and ``certify`` compute for an LQ game (plain
functions; the CLI and the API render them).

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
- :func:`finite_value`: the N-agent game's value ``J^{N*}`` (the mean-field strategies' exact
  return, with both teams' exact best responses as the saddle check);
- :func:`certify`: each team's strategy against the other's exact best response, in the
  coordinator game and at N1, N2, as :mod:`mftg_cli.certificates.core`'s report.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..errors import UserError
from ..finite.gap import DEFAULT_NS, GapReport, GapRow, OpponentValue, fit_series
from ..finite.teamspace import split_population
from .finite import best_response, exact_return
from .model import LQGame
from .montecarlo import monte_carlo
from .riccati import LinearStrategy, LQSolution
from .strategies import name_of, resolve, strategy_of

if TYPE_CHECKING:
    from ..certificates.core import CertifyReport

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


@dataclass
class LQFiniteValue:
    """The finite game's value ``J^{N*}`` with ``n1`` Blue and ``n2`` Red agents
    (:func:`finite_value`): ``value`` the return of the mean-field strategies at ``(n1, n2)``;
    ``blue_worst`` (``red_worst``) Blue's (Red's) mean-field strategy against the other team's
    exact best response, which bracket it: ``blue_worst <= J^{N*} <= red_worst``, equal up to
    rounding (the saddle point check); ``coordinator`` the coordinator value ``V``."""

    n1: int
    n2: int
    value: float
    blue_worst: float
    red_worst: float
    coordinator: float
    horizon: int | None
    discount: float
    seconds: float

    def to_json(self) -> dict[str, object]:
        v = self.value
        return {
            "kind": "linear-quadratic", "n1": self.n1, "n2": self.n2,
            "pure_lower": v, "value": v, "pure_upper": v,
            "blue_worst": self.blue_worst, "red_worst": self.red_worst,
            "blue_suboptimality": [v - self.blue_worst] * 2,
            "red_suboptimality": [self.red_worst - v] * 2,
            "lower_value": self.coordinator, "upper_value": self.coordinator,
            "value_minus_lower": v - self.coordinator,
            "horizon": "infinite" if self.horizon is None else self.horizon,
            "discount": self.discount, "seconds": self.seconds,
        }  # fmt: skip


def finite_value(game: LQGame, sol: LQSolution, n1: int, n2: int) -> LQFiniteValue:
    """``J^{N*}``, the value of the zero-sum LQ game of ``n1`` Blue and ``n2`` Red agents,
    each team's controller seeing all its agents' states (and both teams' means).

    Why it is the return of the mean-field strategies at ``(n1, n2)``: in the coordinates
    (the mean state ``m = (xbar, ybar)``, the deviations ``x_i - xbar``, ``y_j - ybar``) the
    dynamics and the reward separate exactly (:mod:`.finite`): (a) a zero-sum LQ game on ``m``
    driven by the mean controls ``(ubar, vbar)`` with noise ``diag(W1/n1, W2/n2)``, whose stage
    ``m'S m - ubar'R1 ubar + vbar'R2 vbar`` is the coordinator's; a feedback saddle point's
    gains do not depend on additive noise (certainty equivalence: the Riccati recursion never
    sees it, the noise only adds ``g tr(P W)`` constants), so they are the coordinator's
    ``L_t``, ``H_t``; (b) one LQR per team on its deviations, internal to the team (the other
    team's controls do not enter it), with the noise ``(N-1)/N W``: its gain is the coordinator's
    ``K_t`` (``G_t``) for every N, and ``du_i = K_t dx_i`` sums to 0 as the deviations do, so
    the constraint ``sum_i du_i = 0`` never binds. So the N-agent game's saddle point is the
    mean-field strategy pair and ``J^{N*} = exact_return(mf, mf, n1, n2)``. Both teams' exact
    best responses are computed beside it: their values bracket ``J^{N*}`` whatever the theory
    says, and meet it (tests/test_lq_finite_certify.py checks the value against a Riccati
    saddle recursion on the joint state of all agents)."""
    start = time.perf_counter()
    value = exact_return(game, sol.blue, sol.red, n1, n2)
    blue_worst = best_response(game, "red", sol.blue, n1, n2).value
    red_worst = best_response(game, "blue", sol.red, n1, n2).value
    return LQFiniteValue(n1, n2, value, blue_worst, red_worst, sol.value, game.horizon,
                         game.discount, time.perf_counter() - start)  # fmt: skip


#: how the certificates' best responses are computed (``mftg certify`` of an LQ game)
COORDINATOR_METHOD = "closed form (Riccati)"
FINITE_METHOD = "exact best response over all agents' states"


def _guaranteed(game: LQGame, strategy: LinearStrategy, side: str, n1: int | None,
                n2: int | None) -> float:  # fmt: skip
    """``side``'s strategy against the other team's exact best response (Blue's objective)."""
    return best_response(game, "red" if side == "blue" else "blue", strategy, n1, n2).value


def certify(
    game: LQGame, sol: LQSolution, blue: str | LinearStrategy | None = "mean-field",
    red: str | LinearStrategy | None = "mean-field", n1: int | None = None,
    n2: int | None = None,
) -> CertifyReport:
    """Each team's certificate (:mod:`mftg_cli.certificates.core`'s report): its strategy's
    value against the opponent's exact best response, in the coordinator game (the infinite
    population) and, with ``n1, n2``, in the finite game (the responder sees all its agents'
    states); ``blue``/``red`` None: not certified; ``best-response`` is refused (it is what the
    certificate computes). Exact: the best response to a linear strategy is an LQR on the mean
    plus the responder's own deviation LQR (:func:`.finite.best_response`). For the mean-field
    strategies the coordinator certificates are both the value ``V`` (the mean-field pair is the
    mean game's saddle point and the deviations' LQR is internal to each team) and the finite
    ones both ``J^{N*}`` (:func:`finite_value`): the exploitability is 0 at every N."""
    import numpy as np

    from ..certificates.core import Certificate, CertifyReport

    if (n1 is None) != (n2 is None):
        raise UserError("--n1: give both --n1 and --n2 for the finite game's certificate")
    certs: dict[str, Certificate | None] = {}
    for side, spec in (("blue", blue), ("red", red)):
        if spec is None:
            certs[side] = None
            continue
        t0 = time.perf_counter()
        s = strategy_of(game, sol, spec, side)  # best-response: refused, it is the opponent
        g = _guaranteed(game, s, side, None, None)
        cert = Certificate(side, name_of(spec, side), g, True, COORDINATOR_METHOD, g)
        if n1 is not None and n2 is not None:
            t1 = time.perf_counter()
            gf = _guaranteed(game, s, side, n1, n2)
            cert.finite = Certificate(side, cert.strategy, gf, True,
                                      f"finite game N1={n1}, N2={n2}: {FINITE_METHOD}", gf,
                                      {"n1": n1, "n2": n2},
                                      seconds=time.perf_counter() - t1)  # fmt: skip
        cert.seconds = time.perf_counter() - t0
        certs[side] = cert
    return CertifyReport(game.name, np.asarray(game.blue.mean0), np.asarray(game.red.mean0),
                         certs["blue"], certs["red"])  # fmt: skip


__all__ = ["BEST_RESPONSE_NOTE", "LQEvaluation", "LQFiniteValue", "certify", "evaluate",
           "finite_value", "gap_study", "population"]  # fmt: skip
