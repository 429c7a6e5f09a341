"""The suboptimality-versus-N study (paper, "Performance Guarantees", Theorem: the coordinator's
identical team strategy is ``O(1/sqrt(min(N1, N2)))``-optimal in the finite game).

For each total population ``N`` (``N1 = round(rho N)``, ``N2 = N - N1``) the deployed team plays
its coordination strategy and meets several opponents:

- Blue's side: Blue plays ``maxmin``; Red plays ``minmax``, ``response`` and ``best-response``
  (the exact finite-population best response, :mod:`mftg_cli.finite.best_response`). The lowest
  value is Blue's worst case and ``gap = reference - worst`` its shortfall, ``reference`` being the
  coordinator's lower value at that ``N``'s initial empirical pair.
- Red's side (mirror): Red plays ``minmax`` against Blue's ``maxmin``, ``reply`` and
  ``best-response``; ``gap = best - reference`` with the upper value as reference.

The reference is taken at the rounded initial counts ``(k0 / N1, l0 / N2)`` so that rounding the
initial mean fields (an ``O(1/N)`` effect unrelated to the policies) is not counted as a gap; it
equals the study's ``lower_value`` / ``upper_value`` (at the game's initial mean fields) whenever
those are on the ``1/N1``, ``1/N2`` grids. Values are exact (rollouts' exact mode, and the best
response's DP) when the joint count states are at most ``exact_up_to``; else the rollouts use
Monte Carlo and the best response is skipped (the row says why). The rate is the least-squares
slope of ``log|gap|`` against ``log min(N1, N2)``, with its standard error.

``reference="finite"`` (issue 12) measures against the finite game's own value instead
(:mod:`mftg_cli.finite.value`): where the finite game at ``N`` fits ``exact_up_to`` reachable
joint count states and the memory limit, the row's ``reference`` is its matrix-game ``value``, and
``gap_bracket`` brackets the paper's ``J^{N*} - worst``: ``[pure_lower - worst, value - worst]``
for Blue (``J^{N*}`` lies in ``[pure_lower, value]``) and ``[worst - pure_upper, worst - value]``
for Red. ``gap`` is the bracket's upper end (``value - worst``, ``worst - value``): an upper
bound on the true shortfall, so a fitted slope never flatters the strategy, and for the paper's
examples the bracket's ends coincide. Rows that do not fit keep the coordinator reference and say
why (``reference_skipped``); ``reference_kind`` tells which each row has.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..coordinator.solution import Solution
from ..errors import ResourceError, UserError
from ..game.compiled import CompiledGame, Team
from ..memory import memory_limit
from . import rollouts
from .best_response import DEFAULT_MAX_WORK, best_response, estimate_size
from .counts import n_count_states, round_to_counts
from .strategies import StepCache, StepFn, Strategy, make_strategy
from .value import FiniteValue, blue_suboptimality, finite_value, red_suboptimality

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

DEFAULT_NS = (8, 16, 40, 80, 160, 400, 800)
DEFAULT_EPISODES = rollouts.DEFAULT_EPISODES
#: Exact values up to this many joint count states (rollouts' exact mode, best response).
DEFAULT_EXACT_UP_TO = rollouts.DEFAULT_MAX_STATES
#: The paper's rate: the gap is O(min(N1, N2) ** -0.5).
PAPER_RATE = -0.5
DEPLOYED = {"blue": "maxmin", "red": "minmax"}
OPPONENTS = {
    "blue": ("minmax", "response", "best-response"),
    "red": ("maxmin", "reply", "best-response"),
}
SIDE_CHOICES = ("blue", "red", "both")
REFERENCE_CHOICES = ("coordinator", "finite")

#: ``progress(done, total, label)`` after each opponent evaluated.
Progress = Callable[[int, int, str], None]


@dataclass
class OpponentValue:
    """One deployed-team-versus-opponent value; ``value`` is None when ``skipped`` says why."""

    opponent: str
    value: float | None
    stderr: float
    exact: bool
    seconds: float
    skipped: str | None = None
    #: best response only: sizes (``joint_states``, ``allocations`` before pruning, ``reachable``
    #: joint count states per t, allocations ``evaluated``)
    info: dict[str, object] = field(default_factory=dict)


@dataclass
class GapRow:
    """One ``N`` and side. ``value``: the deployed team's worst value (attained by ``opponent``),
    ``stderr`` its standard error (0 when exact), ``gap`` its shortfall from ``reference``."""

    side: str
    n: int
    n1: int
    n2: int
    reference: float
    value: float
    stderr: float
    gap: float
    opponent: str
    results: list[OpponentValue]
    #: what ``reference`` is: ``"coordinator"`` (the coordinator value at this N's initial
    #: counts) or ``"finite"`` (the finite game's own value J^{N*}, issue 12)
    reference_kind: str = "coordinator"
    #: ``reference_kind == "finite"``: the bracket of ``J^{N*} - worst`` (Blue; the mirror for
    #: Red) whose upper end is ``gap``, and the three finite values
    gap_bracket: tuple[float, float] | None = None
    finite_values: dict[str, float] | None = None
    #: ``--reference finite`` asked but this row's finite game too large: why
    reference_skipped: str | None = None

    @property
    def values(self) -> dict[str, float]:
        return {r.opponent: r.value for r in self.results if r.value is not None}

    def to_json(self) -> dict[str, object]:
        return {
            "side": self.side,
            "n": self.n,
            "n1": self.n1,
            "n2": self.n2,
            "value": self.value,
            "stderr": self.stderr,
            "gap": self.gap,
            "opponent": self.opponent,
            "values": self.values,
            "stderrs": {r.opponent: r.stderr for r in self.results if r.value is not None},
            "exact": {r.opponent: r.exact for r in self.results if r.value is not None},
            "skipped": {r.opponent: r.skipped for r in self.results if r.skipped is not None},
            "reference": self.reference,
            "reference_kind": self.reference_kind,
            "gap_bracket": None if self.gap_bracket is None else list(self.gap_bracket),
            "finite_values": self.finite_values,
            "reference_skipped": self.reference_skipped,
            "best_response": next(
                (r.info for r in self.results if r.opponent == "best-response"), {}
            ),
        }


@dataclass
class GapReport:
    """The whole study; ``slope``/``red_slope`` are fitted on the rows of each side."""

    lower_value: float
    upper_value: float
    rows: list[GapRow]
    sides: tuple[str, ...]
    slopes: dict[str, tuple[float | None, float | None]]
    options: dict[str, object] = field(default_factory=dict)
    seconds: float = 0.0

    def side_rows(self, side: str) -> list[GapRow]:
        return [r for r in self.rows if r.side == side]

    def to_json(self) -> dict[str, object]:
        main = "blue" if "blue" in self.sides else "red"
        slope, se = self.slopes[main]
        out: dict[str, object] = {
            "lower_value": self.lower_value,
            "upper_value": self.upper_value,
            "rows": [r.to_json() for r in self.rows],
            "slope": slope,
            "slope_stderr": se,
        }
        if "red" in self.sides:
            out["red_slope"], out["red_slope_stderr"] = self.slopes["red"]
        out["paper_rate"] = PAPER_RATE
        out["options"] = self.options
        out["seconds"] = self.seconds
        return out


# --------------------------------------------------------------------------- the study
def fit_slope(x: Sequence[float], y: Sequence[float]) -> tuple[float | None, float | None]:
    """Least-squares slope of ``log y`` on ``log x`` and its standard error.

    Points with ``y`` zero or not finite are left out; None when fewer than two points remain
    (the standard error needs three).
    """
    xs = np.asarray(x, dtype=np.float64)
    ys = np.abs(np.asarray(y, dtype=np.float64))
    ok = np.isfinite(ys) & (ys > 0) & (xs > 0)
    lx, ly = np.log(xs[ok]), np.log(ys[ok])
    if lx.size < 2 or np.ptp(lx) == 0:
        return None, None
    dx = lx - lx.mean()
    sxx = float(dx @ dx)
    slope = float(dx @ (ly - ly.mean()) / sxx)
    if lx.size < 3:
        return slope, None
    resid = ly - ly.mean() - slope * dx
    return slope, math.sqrt(float(resid @ resid) / (lx.size - 2) / sxx)


def _initial(team: Team, given: FloatArray | None) -> FloatArray:
    if given is not None:
        return np.asarray(given, dtype=np.float64)
    if team.initial is None:
        raise UserError(f"gap: the game has no {team.name}.initial mean field")
    return np.asarray(team.initial, dtype=np.float64)


def gap_study(
    game: CompiledGame,
    solution: Solution,
    ns: Sequence[int] = DEFAULT_NS,
    episodes: int = DEFAULT_EPISODES,
    seed: int = 0,
    side: str = "blue",
    exact_up_to: int = DEFAULT_EXACT_UP_TO,
    mu0: FloatArray | None = None,
    nu0: FloatArray | None = None,
    *,
    max_work: float = DEFAULT_MAX_WORK,
    progress: Progress | None = None,
    step_fn: StepFn | None = None,
    max_memory: int | None = None,
    reference: str = "coordinator",
) -> GapReport:
    """Run the study for total populations ``ns`` (see the module docstring).

    ``side``: ``"blue"``, ``"red"`` or ``"both"``. ``mu0: (X,)``, ``nu0: (Y,)``: initial mean
    fields (default: the game's). ``step_fn`` replaces ``solver.one_step`` (tests). Monte Carlo
    values use ``episodes`` episodes and ``seed`` for every evaluation. ``max_memory`` (bytes;
    default 80% of the free memory) bounds exact values and best responses by their memory
    estimates: above it a value is Monte Carlo and a best response is skipped. ``reference``:
    ``"coordinator"`` or ``"finite"`` (the finite game's value where it fits; module docstring).
    """
    start = time.perf_counter()
    if side not in SIDE_CHOICES:
        raise UserError(f"--side: must be blue, red or both, not {side!r}")
    if not ns:
        raise UserError("--n: give at least one population size")
    if episodes < 2:
        raise UserError(f"--episodes: must be at least 2, not {episodes}")
    if exact_up_to < 0:
        raise UserError(f"--exact-up-to: must be >= 0, not {exact_up_to}")
    if seed < 0:
        raise UserError(f"--seed: must be a non-negative integer, not {seed}")
    if reference not in REFERENCE_CHOICES:
        raise UserError(f"--reference: must be coordinator or finite, not {reference!r}")
    limit = memory_limit(max_memory)
    sides = ("blue", "red") if side == "both" else (side,)
    p_mu, p_nu = _initial(game.blue, mu0), _initial(game.red, nu0)
    cache = StepCache(game, solution, step_fn)
    lower = float(cache.get(0, "lower", p_mu, p_nu).value)
    upper = float(cache.get(0, "upper", p_mu, p_nu).value)
    splits = [rollouts.split_population(game.rho, int(n)) for n in ns]
    total = len(ns) * sum(len(OPPONENTS[s]) for s in sides)
    done = 0
    rows: list[GapRow] = []
    finite: dict[int, FiniteValue | str] = {}  # per N: the finite game, or why not
    for s in sides:
        other = "red" if s == "blue" else "blue"
        deployed = make_strategy(DEPLOYED[s], s, game, solution, cache=cache)
        for n, (n1, n2) in zip(ns, splits, strict=True):
            k0, l0 = round_to_counts(p_mu, n1), round_to_counts(p_nu, n2)
            kind = "lower" if s == "blue" else "upper"
            ref = float(cache.get(0, kind, k0 / n1, l0 / n2).value)
            results = []
            for opp in OPPONENTS[s]:
                results.append(
                    _one(game, solution, cache, s, other, deployed, opp, n1, n2, k0, l0,
                         episodes, seed, exact_up_to, max_work, limit)
                )  # fmt: skip
                done += 1
                if progress is not None:
                    progress(done, total, f"{s} N={n} vs {opp}")
            row = _row(s, int(n), n1, n2, ref, results)
            if reference == "finite":
                if int(n) not in finite:
                    finite[int(n)] = _finite(game, n1, n2, k0, l0, exact_up_to, limit)
                _against_finite(row, finite[int(n)])
            rows.append(row)
    slopes = {
        s: fit_slope([min(r.n1, r.n2) for r in rows if r.side == s],
                     [r.gap for r in rows if r.side == s])
        for s in sides
    }  # fmt: skip
    options: dict[str, object] = {
        "n": [int(n) for n in ns],
        "episodes": episodes,
        "seed": seed,
        "side": side,
        "exact_up_to": exact_up_to,
        "reference": reference,
    }
    return GapReport(
        lower, upper, rows, sides, slopes, options, seconds=time.perf_counter() - start
    )


def _one(
    game: CompiledGame,
    solution: Solution,
    cache: StepCache,
    side: str,
    other: str,
    deployed: Strategy,
    opp: str,
    n1: int,
    n2: int,
    k0: IntArray,
    l0: IntArray,
    episodes: int,
    seed: int,
    exact_up_to: int,
    max_work: float,
    max_memory: int,
) -> OpponentValue:
    t0 = time.perf_counter()
    if opp == "best-response":
        est = estimate_size(game, other, n1, n2)
        info: dict[str, object] = {
            "joint_states": est.joint_states,
            "allocations": est.allocations,
        }
        try:
            br = best_response(
                game, deployed, other, n1, n2, k0, l0, exact_up_to, max_work=max_work,
                max_memory=max_memory,
            )  # fmt: skip
        except ResourceError as e:
            return OpponentValue(opp, None, 0.0, False, time.perf_counter() - t0, str(e), info)
        info |= {"reachable": br.reachable, "evaluated": br.evaluated}
        return OpponentValue(opp, br.value, 0.0, True, time.perf_counter() - t0, None, info)
    strat = make_strategy(opp, other, game, solution, cache=cache)
    blue, red = (deployed, strat) if side == "blue" else (strat, deployed)
    states = n_count_states(n1, game.blue.n_states) * n_count_states(n2, game.red.n_states)
    exact = states <= exact_up_to and rollouts.exact_memory(game, n1, n2) <= max_memory
    res = rollouts.evaluate(
        game, solution, n1, n2, blue, red, episodes, seed, exact,
        k0 / n1, l0 / n2, max_states=max(exact_up_to, 1), max_memory=max_memory,
    )  # fmt: skip
    return OpponentValue(opp, res.mean, res.stderr, res.exact, time.perf_counter() - t0)


def _row(
    side: str, n: int, n1: int, n2: int, reference: float, results: list[OpponentValue]
) -> GapRow:
    have = [r for r in results if r.value is not None]
    certified = [r for r in have if r.opponent == "best-response"]
    if certified:
        # The best response is exact and optimizes over a superset of the other opponents, so it
        # *is* the worst case; a Monte Carlo value beyond it is sampling noise.
        worst = certified[0]
    else:
        pick = min if side == "blue" else max
        worst = pick(have, key=lambda r: float(r.value))  # type: ignore[arg-type]
    assert worst.value is not None
    gap = reference - worst.value if side == "blue" else worst.value - reference
    return GapRow(side, n, n1, n2, reference, worst.value, worst.stderr, gap, worst.opponent,
                  results)  # fmt: skip


def _finite(
    game: CompiledGame,
    n1: int,
    n2: int,
    k0: IntArray,
    l0: IntArray,
    exact_up_to: int,
    max_memory: int,
) -> FiniteValue | str:
    """The finite game at these sizes, or the reason it is too large."""
    try:
        return finite_value(game, n1, n2, k0, l0, max_states=max(exact_up_to, 1),
                            max_memory=max_memory)  # fmt: skip
    except ResourceError as e:
        return str(e)


def _against_finite(row: GapRow, fv: FiniteValue | str) -> None:
    """Re-measure ``row`` against the finite game's value (module docstring), in place."""
    if isinstance(fv, str):
        row.reference_skipped = fv
        return
    # a rounding-size difference is 0 there, so left out of the slope fit like any zero gap
    row.gap_bracket = (blue_suboptimality if row.side == "blue" else red_suboptimality)(
        fv, row.value
    )
    row.reference, row.reference_kind = fv.value, "finite"
    row.gap = row.gap_bracket[1]
    row.finite_values = {
        "pure_lower": fv.pure_lower, "value": fv.value, "pure_upper": fv.pure_upper
    }  # fmt: skip


# --------------------------------------------------------------------------- outputs
def csv_rows(report: GapReport) -> list[dict[str, object]]:
    """The table as flat rows: fixed columns, then ``<opponent>`` and ``<opponent>_stderr``."""
    out = []
    for r in report.rows:
        row: dict[str, object] = {
            "side": r.side, "n": r.n, "n1": r.n1, "n2": r.n2, "opponent": r.opponent,
            "value": r.value, "stderr": r.stderr, "gap": r.gap, "reference": r.reference,
            "reference_kind": r.reference_kind,
            "gap_lo": "" if r.gap_bracket is None else r.gap_bracket[0],
            "gap_hi": "" if r.gap_bracket is None else r.gap_bracket[1],
        }  # fmt: skip
        for o in r.results:
            row[o.opponent] = "" if o.value is None else o.value
            row[f"{o.opponent}_stderr"] = "" if o.value is None else o.stderr
        out.append(row)
    return out


def parse_ns(text: str) -> list[int]:
    """``"8,16,40"`` -> ``[8, 16, 40]``; a :class:`UserError` naming ``--n`` otherwise."""
    out = []
    for part in [p.strip() for p in text.split(",")]:
        if not part:
            continue
        try:
            v = int(part)
        except ValueError:
            raise UserError(
                f"--n: {part!r} is not a whole number (expected e.g. 8,16,40)"
            ) from None
        if v <= 0:
            raise UserError(f"--n: {v} must be a positive number of agents")
        out.append(v)
    if not out:
        raise UserError("--n: give at least one population size, e.g. 8,16,40")
    if len(set(out)) != len(out):
        raise UserError(f"--n: {text!r} repeats a population size")
    return out
