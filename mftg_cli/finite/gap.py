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
slope of ``log gap`` against ``log min(N1, N2)``, with its standard error, over the rows whose
gap is positive and above noise (:func:`mftg_cli.fits.fit_gap_rate`): a gap at or below zero
(the team did at least as well as the reference) or within two standard errors of zero is no
evidence of a rate, and each row's status (``fit`` in the table and ``--json``) says which.

Teams of several sub-populations (issue 18): each team's ``N1`` (``N2``) agents are split into
its sub-populations by the largest remainder of ``share * N1`` (ties to the first written), and
the rate is fitted against the smallest sub-population size over both teams, ``min_p N_p``
(``min(N1, N2)`` for plain teams): the paper's bound comes from the binomial fluctuation of each
empirical distribution, ``O(1/sqrt(N_p))`` for a sub-population of ``N_p`` agents, so the
smallest one sets the rate. An ``N`` that leaves a sub-population without an agent is dropped
from the default populations (and refused when given).

``reference="finite"`` (issue 12) measures against the finite game's own value instead
(:mod:`mftg_cli.finite.value`): where the finite game at ``N`` fits ``exact_up_to`` reachable
joint count states and the memory limit, the row's ``reference`` is its matrix-game ``value``, and
``gap_bracket`` brackets the paper's ``J^{N*} - worst``: ``[pure_lower - worst, value - worst]``
for Blue (``J^{N*}`` lies in ``[pure_lower, value]``) and ``[worst - pure_upper, worst - value]``
for Red. ``gap`` is the bracket's upper end (``value - worst``, ``worst - value``): an upper
bound on the true shortfall, so a fitted slope never flatters the strategy, and for the paper's
examples the bracket's ends coincide. Rows that do not fit keep the coordinator reference and say
why (``reference_skipped``); ``reference_kind`` tells which each row has.

A learned solution (:class:`~mftg_cli.learned.solution.LearnedSolution`, issue 29) deploys its
networks (``learned``, :data:`LEARNED_OPPONENTS`: each team meets the other's learned strategy
and the exact best response) and has no coordinator value: the reference of every row
(``reference_kind = "certificate"``) is the deployed strategy's certified guaranteed value in
the infinite-population game, ``solution.certificates[side]["guaranteed"]`` (its value against
the opponent's best response found by the certificate's ``method``: the grid DP, exact, or the
search, a bound), which is what the paper's theorem compares the finite game with for a fixed
strategy. It is the value at the game's exact initial pair (the certificate's ``mu0``, ``nu0``),
not at each ``N``'s rounded initial counts, so the ``O(1/N)`` rounding of the initial mean
fields is part of each gap; ``--mu0``/``--nu0`` other than the certificate's pair are refused.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..arrays import FloatArray, IntArray
from ..coordinator.solution import Solution
from ..errors import ResourceError, UserError
from ..fits import Rate, fit_gap_rate, fit_rate
from ..game.compiled import CompiledGame, Team
from ..learned.solution import LearnedSolution
from ..lists import parse_int_list
from ..memory import format_bytes, memory_limit
from . import rollouts
from .best_response import DEFAULT_MAX_WORK, best_response, estimate_size
from .strategies import StepCache, StepFn, Strategy, make_strategy
from .teamspace import TeamSpace, empirical, populations_json, split_population
from .value import (
    FiniteValue,
    blue_suboptimality,
    estimate,
    finite_value,
    red_suboptimality,
)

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
#: a learned solution's study: both teams deploy their networks and meet these opponents
LEARNED_DEPLOYED = {"blue": "learned", "red": "learned"}
LEARNED_OPPONENTS = {"blue": ("learned", "best-response"), "red": ("learned", "best-response")}
SIDE_CHOICES = ("blue", "red", "both")
REFERENCE_CHOICES = ("coordinator", "finite")
SIDES_ALL = ("blue", "red")

@dataclass
class DeployedStrategies:
    """Strategies deployed as they are (a user's Python callable, a policy, any
    :class:`~mftg_cli.finite.strategies.Strategy`; issue 29 item 1), each with the certificate
    that is its row's reference: ``certificates`` as a learned solution stores them (the JSON
    of :meth:`~mftg_cli.certificates.CertifyReport.to_json`: ``{side: {"guaranteed", "exact",
    "method", ...}, "mu0", "nu0"}``). Each deployed team meets the other's deployed strategy,
    when there is one, and the exact best response."""

    strategies: dict[str, Strategy]
    certificates: dict[str, object]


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
    #: counts), ``"finite"`` (the finite game's own value J^{N*}, issue 12) or
    #: ``"certificate"`` (a learned strategy's certified guaranteed value at the initial pair)
    reference_kind: str = "coordinator"
    #: ``reference_kind == "finite"``: the bracket of ``J^{N*} - worst`` (Blue; the mirror for
    #: Red) whose upper end is ``gap``, and the three finite values
    gap_bracket: tuple[float, float] | None = None
    finite_values: dict[str, float] | None = None
    #: ``--reference finite`` asked but this row's finite game too large: why
    reference_skipped: str | None = None
    #: the coordinator value at this N's initial counts and the gap against it, whatever
    #: ``reference_kind`` (the figure draws both references as their own series)
    coordinator_reference: float = math.nan
    coordinator_gap: float = math.nan
    #: each team's sizes per sub-population (``(n1,)``, ``(n2,)`` for plain teams) and, for
    #: the teams written with sub-populations, their names (``{team: [{name, ..., agents}]}``)
    blue_sizes: tuple[int, ...] = ()
    red_sizes: tuple[int, ...] = ()
    populations: dict[str, list[dict[str, object]]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if math.isnan(self.coordinator_reference) and self.reference_kind == "coordinator":
            self.coordinator_reference, self.coordinator_gap = self.reference, self.gap
        if not self.blue_sizes:
            self.blue_sizes = (self.n1,)
        if not self.red_sizes:
            self.red_sizes = (self.n2,)

    @property
    def n_min(self) -> int:
        """The smallest sub-population over both teams, the rate's variable (``min(N1, N2)``
        for plain teams)."""
        return min(*self.blue_sizes, *self.red_sizes)

    @property
    def values(self) -> dict[str, float]:
        return {r.opponent: r.value for r in self.results if r.value is not None}

    @property
    def exact(self) -> bool:
        """Every opponent's value exact, the best response included (no Monte Carlo, none
        skipped): the row's worst value is certified."""
        return all(r.value is not None and r.exact for r in self.results)

    @property
    def reference_gap(self) -> float | None:
        """``J_cor - J^{N*}`` (Blue; ``J^{N*} - J_cor`` for Red, so both are the coordinator
        value's optimism) when the row has the finite game's value, else None."""
        if self.reference_kind != "finite":
            return None
        d = self.coordinator_reference - self.reference
        return _snap(d if self.side == "blue" else -d, self.reference)  # rounding-size: 0

    def to_json(self) -> dict[str, object]:
        sizes: dict[str, object] = {}
        if self.populations:
            sizes = {"populations": self.populations, "n_min": self.n_min}
        return {
            "side": self.side,
            "n": self.n,
            "n1": self.n1,
            "n2": self.n2,
            **sizes,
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
            "coordinator_reference": self.coordinator_reference,
            "coordinator_gap": self.coordinator_gap,
            "all_exact": self.exact,
            "best_response": next(
                (r.info for r in self.results if r.opponent == "best-response"), {}
            ),
        }


#: the fitted series of a side: the rows' own gap (against each row's reference), the gap
#: against the coordinator value on every row, against ``J^{N*}`` on the rows that have it, and
#: the difference of the two references there
SERIES = ("gap", "coordinator", "finite", "coordinator_minus_finite")


def series_points(rows: Sequence[GapRow], series: str) -> tuple[list[float], list[float],
                                                                  list[float]]:  # fmt: skip
    """``(x, y, stderr)`` of one :data:`SERIES` over ``rows``: ``x = min(N1, N2)`` (the paper's
    rate variable, the axis of the fit and of the figure), the smallest sub-population size
    ``min_p N_p`` over both teams for teams of sub-populations (:attr:`GapRow.n_min`)."""
    if series == "gap":
        pts = [(r, r.gap, r.stderr) for r in rows]
    elif series == "coordinator":
        pts = [(r, r.coordinator_gap, r.stderr) for r in rows]
    elif series == "finite":
        pts = [(r, r.gap, r.stderr) for r in rows if r.reference_kind == "finite"]
    elif series == "coordinator_minus_finite":
        pts = [(r, r.reference_gap, 0.0) for r in rows if r.reference_gap is not None]
    else:
        raise ValueError(f"series must be one of {SERIES}, not {series!r}")
    return ([float(r.n_min) for r, _, _ in pts], [float(y) for _, y, _ in pts],
            [float(e) for _, _, e in pts])  # fmt: skip


#: the series whose sign matters: a shortfall, fitted over its positive values above noise
#: only (:func:`mftg_cli.fits.fit_gap_rate`). ``coordinator_minus_finite`` is the coordinator
#: value's error against J^{N*}, whose size the paper bounds in both directions, so it is fitted
#: by its size (:func:`mftg_cli.fits.fit_rate`).
SIGNED_SERIES = ("gap", "coordinator", "finite")


def fit_series(rows: Sequence[GapRow], series: str) -> Rate:
    """The fitted rate of one :data:`SERIES` over ``rows`` (one side's): the one function the
    table, ``--json`` and the figure take their slope, line and point statuses from."""
    x, y, se = series_points(rows, series)
    if series in SIGNED_SERIES:
        return fit_gap_rate(x, y, se, what="rows")
    return fit_rate(x, y, se, what="rows")


@dataclass
class GapReport:
    """The whole study.

    ``lower_value``, ``upper_value``: the coordinator values at the initial mean fields;
    ``rows``: one :class:`GapRow` per ``N`` and side (``side_rows(side)``); ``sides``: the
    deployed teams; ``fits[side][series]``: a :class:`~mftg_cli.fits.Rate` per :data:`SERIES`
    (``rate(side)`` is the rows' own gap), fitted on ``min(N1, N2)`` over the rows whose gap
    is positive and exceeds two standard errors (:func:`fit_series`), with its reliability;
    ``slopes[side]``: ``(slope, stderr)`` of ``rate(side)``; ``options``: what the study was
    run with (``n``, ``episodes``, ``seed``, ``side``, ``exact_up_to``, ``reference``,
    ``n_chosen``); ``seconds``: its wall time.
    """

    lower_value: float
    upper_value: float
    rows: list[GapRow]
    sides: tuple[str, ...]
    slopes: dict[str, tuple[float | None, float | None]]
    options: dict[str, object] = field(default_factory=dict)
    seconds: float = 0.0
    fits: dict[str, dict[str, Rate]] = field(default_factory=dict)

    def __repr__(self) -> str:
        ns = sorted({r.n for r in self.rows})
        rates = ", ".join(f"{s} slope {self.rate(s).describe()}" for s in self.sides)
        return f"<GapReport N={ns} sides={'/'.join(self.sides)}: {rates}>"

    def side_rows(self, side: str) -> list[GapRow]:
        return [r for r in self.rows if r.side == side]

    def row_status(self, row: GapRow) -> str:
        """``row``'s status in its side's fitted rate (:func:`mftg_cli.fits.point_status`):
        ``fitted``, ``too few to fit``, ``within noise``, ``at or below the reference`` or
        ``not finite``."""
        rows = self.side_rows(row.side)
        i = next(i for i, r in enumerate(rows) if r is row)
        return self.rate(row.side).status[i]

    def rate(self, side: str, series: str = "gap") -> Rate:
        """The fitted rate of ``series`` on ``side`` (computed from the rows when not stored)."""
        got = self.fits.get(side, {}).get(series)
        if got is None:
            got = fit_series(self.side_rows(side), series)
        return got

    def to_json(self) -> dict[str, object]:
        main = "blue" if "blue" in self.sides else "red"
        out: dict[str, object] = {  # NaN (a learned side not certified) is no JSON: null
            "lower_value": None if math.isnan(self.lower_value) else self.lower_value,
            "upper_value": None if math.isnan(self.upper_value) else self.upper_value,
            "rows": [r.to_json() | {"fit": self.row_status(r)} for r in self.rows],
        }
        for prefix, side in (("", main), ("red_", "red")):
            if prefix and "red" not in self.sides:
                continue
            rate = self.rate(side)
            out[f"{prefix}slope"] = rate.slope
            out[f"{prefix}slope_stderr"] = rate.stderr
            out[f"{prefix}slope_reliable"] = rate.reliable
            out[f"{prefix}slope_reason"] = rate.reason
            out[f"{prefix}slope_rows_used"] = rate.used
        out["fits"] = {
            s: {k: self.rate(s, k).to_json() for k in SERIES} for s in self.sides
        }
        out["paper_rate"] = PAPER_RATE
        out["options"] = self.options
        out["seconds"] = self.seconds
        return out


# --------------------------------------------------------------------------- the study
def fit_slope(x: Sequence[float], y: Sequence[float]) -> tuple[float | None, float | None]:
    """Least-squares slope of ``log|y|`` on ``log x`` and its standard error, every point exact
    (:func:`mftg_cli.fits.fit_rate` gives the reliability too).

    Points with ``y`` zero or not finite are left out; None when fewer than two points remain
    (the standard error needs three).
    """
    r = fit_rate(x, y)
    return r.slope, r.stderr


def _initial(team: Team, given: FloatArray | None) -> FloatArray:
    if given is not None:
        return np.asarray(given, dtype=np.float64)
    if team.initial is None:
        raise UserError(f"gap: the game has no {team.name}.initial mean field")
    return np.asarray(team.initial, dtype=np.float64)


#: candidate N when the defaults' best response would not fit (a geometric ladder from 2)
N_LADDER = (2, 3, 4, 6, 8, 12, 16, 24, 32, 40, 60, 80, 120, 160, 240, 320, 400, 600, 800)
#: the automatic choice aims at this many rows (enough for a fit and a check of its residuals)
AUTO_ROWS = len(DEFAULT_NS)
#: gaps (and references' differences) at most this much relative to the reference are rounding
#: and count as 0 (as in ``mftg finite``), so two exact values agreeing to the last bits do not
#: make a 1e-16 "gap" that a fit would read as a rate
ROUNDING = 1e-12


def _snap(x: float, scale: float) -> float:
    return 0.0 if abs(x) <= ROUNDING * (1.0 + abs(scale)) else x


def _certified(
    solution: LearnedSolution | DeployedStrategies, side: str, p_mu: FloatArray, p_nu: FloatArray
) -> float:
    """A learned strategy's certified guaranteed value for ``side`` (module docstring), or a
    UserError when the file holds none, or holds it at another initial pair."""
    cert = solution.certificates.get(side) if isinstance(solution.certificates, dict) else None
    got = cert.get("guaranteed") if isinstance(cert, dict) else None
    if isinstance(got, bool) or not isinstance(got, int | float) or not math.isfinite(got):
        if isinstance(solution, DeployedStrategies):
            raise UserError(f"gap: no certificate for {side}'s deployed strategy")
        raise UserError(f"gap: learned solution has no certificate for {side} (learn without "
                        "--no-certify)")  # fmt: skip
    for key, p, opt in (("mu0", p_mu, "--mu0"), ("nu0", p_nu, "--nu0")):
        at: object = solution.certificates.get(key)
        if isinstance(at, list | tuple | np.ndarray) and (np.shape(at) != np.shape(p)
                               or not np.allclose(at, p, rtol=0.0, atol=1e-12)):  # fmt: skip
            raise UserError(f"{opt}: the learned solution's certificates are at {key} = "
                            f"{list(map(float, at))}, not {list(map(float, p))}: the gap's "
                            "reference is a certified value at the certificates' pair")  # fmt: skip
    return float(got)


def gap_study(
    game: CompiledGame,
    solution: Solution | LearnedSolution | DeployedStrategies,
    ns: Sequence[int] | None = None,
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

    ``ns=None`` chooses them: :data:`DEFAULT_NS` up to the first ``N`` whose exact best response
    does not fit the limits, completed from :data:`N_LADDER` below it when fewer than
    :data:`AUTO_ROWS` fit (``options["n_chosen"]`` says what was dropped and why).
    ``side``: ``"blue"``, ``"red"`` or ``"both"``. ``mu0: (X,)``, ``nu0: (Y,)``: initial mean
    fields (default: the game's). ``step_fn`` replaces ``solver.one_step`` (tests). Monte Carlo
    values use ``episodes`` episodes and ``seed`` for every evaluation. ``max_memory`` (bytes;
    default 80% of the free memory) bounds exact values and best responses by their memory
    estimates: above it a value is Monte Carlo and a best response is skipped.
    ``exact_up_to = 0`` computes nothing exactly (every value by Monte Carlo, no best response).
    ``reference``: ``"coordinator"`` or ``"finite"`` (the finite game's value where it fits;
    module docstring). A :class:`~mftg_cli.learned.solution.LearnedSolution` deploys its
    networks against :data:`LEARNED_OPPONENTS`, each row's reference its certified guaranteed
    value (``reference_kind = "certificate"``, module docstring; ``lower_value``/``upper_value``
    of the report are Blue's and Red's certified values, NaN for a side not certified); a
    missing certificate of a deployed side is a UserError. :class:`DeployedStrategies` (any
    strategy, e.g. a Python callable) the same way, each deployed side against the other's
    deployed strategy (when given) and the exact best response.
    """
    start = time.perf_counter()
    if side not in SIDE_CHOICES:
        raise UserError(f"--side: must be blue, red or both, not {side!r}")
    if ns is not None and not ns:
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
    learned = isinstance(solution, LearnedSolution | DeployedStrategies)
    cache: StepCache | None = None
    certified: dict[str, float] = {}
    opponents: Mapping[str, tuple[str, ...]]
    deploy: Mapping[str, str]
    if isinstance(solution, LearnedSolution | DeployedStrategies):
        missing = [s for s in sides if isinstance(solution, DeployedStrategies)
                   and s not in solution.strategies]  # fmt: skip
        if missing:
            raise UserError(f"side: {missing[0]} deploys no strategy (given: "
                            f"{', '.join(solution.strategies) or 'none'})")  # type: ignore[union-attr]
        certified = {s: _certified(solution, s, p_mu, p_nu) for s in sides}
        lower, upper = certified.get("blue", math.nan), certified.get("red", math.nan)
        for s in SIDES_ALL:  # the other side's, when certified, for the report's header
            if s not in certified:
                try:
                    v = _certified(solution, s, p_mu, p_nu)
                except UserError:
                    continue
                lower, upper = (v, upper) if s == "blue" else (lower, v)
        if isinstance(solution, DeployedStrategies):
            given = solution.strategies
            opponents = {s: (("deployed",) if ({"blue", "red"} - {s}) <= set(given) else ())
                         + ("best-response",) for s in SIDES_ALL}  # fmt: skip
            deploy = {s: "deployed" for s in solution.strategies}
        else:
            opponents, deploy = LEARNED_OPPONENTS, LEARNED_DEPLOYED
    else:
        cache = StepCache(game, solution, step_fn)
        lower = float(cache.get(0, "lower", p_mu, p_nu).value)
        upper = float(cache.get(0, "upper", p_mu, p_nu).value)
        opponents, deploy = OPPONENTS, DEPLOYED
    deployed = {s: solution.strategies[s] if isinstance(solution, DeployedStrategies)
                else make_strategy(deploy[s], s, game, solution, cache=cache)
                for s in sides}  # fmt: skip
    limits = _Limits(exact_up_to, max_work, limit)
    responses: dict[tuple[str, int], OpponentValue] = {}  # best responses already computed

    def split(n: int) -> tuple[int, int, TeamSpace, TeamSpace]:
        """``N1``, ``N2`` and each team's sizes per sub-population (a UserError naming
        ``--n`` when a sub-population has no agent)."""
        n1, n2 = split_population(game.rho, n)
        opt = f"--n {n} (N1 = {n1}, N2 = {n2})"
        return (n1, n2, TeamSpace.of(game.blue, n1, opt, hint=False),
                TeamSpace.of(game.red, n2, opt, hint=False))  # fmt: skip

    def populated(n: int) -> bool:
        try:
            split(n)
        except UserError:
            return False
        return True

    def response(s: str, n: int) -> OpponentValue:
        if (s, n) not in responses:
            n1, n2, sb, sr = split(n)
            k0, l0 = sb.round(p_mu), sr.round(p_nu)
            responses[(s, n)] = _best(game, deployed[s], s, n1, n2, k0, l0, limits)
        return responses[(s, n)]

    chosen = None
    if ns is None:
        ns, chosen = _choose_ns(sides, response, populated)
        if not ns:
            raise UserError(_no_population(split, populated))
    ns = [int(n) for n in ns]
    problems = []
    for n in ns:
        try:
            split(n)
        except UserError as e:
            problems += e.problems
    if problems:
        raise UserError(problems)
    splits = [split(n) for n in ns]
    total = len(ns) * sum(len(opponents[s]) for s in sides)
    done = 0
    rows: list[GapRow] = []
    finite: dict[int, FiniteValue | str] = {}  # per N: the finite game, or why not
    for s in sides:
        other = "red" if s == "blue" else "blue"
        for n, (n1, n2, sb, sr) in zip(ns, splits, strict=True):
            k0, l0 = sb.round(p_mu), sr.round(p_nu)
            kind = "lower" if s == "blue" else "upper"
            if cache is None:  # learned: the certified value at the initial pair, every N
                ref = certified[s]
            else:
                ref = float(cache.get(0, kind, sb.mean_field(k0), sr.mean_field(l0)).value)
            results = []
            for opp in opponents[s]:
                if opp == "best-response":
                    results.append(response(s, n))
                else:
                    results.append(
                        _one(game, solution, cache, s, other, deployed[s], opp, n1, n2, k0, l0,
                             episodes, seed, limits)
                    )  # fmt: skip
                done += 1
                if progress is not None:
                    progress(done, total, f"{s} N={n} vs {opp}")
            row = _row(s, n, n1, n2, ref, results)
            if learned:
                row.reference_kind = "certificate"
            row.blue_sizes, row.red_sizes = sb.sizes, sr.sizes
            row.populations = populations_json([(game.blue, sb), (game.red, sr)])
            if reference == "finite":
                if n not in finite:
                    finite[n] = _finite(game, n1, n2, k0, l0, limits)
                _against_finite(row, finite[n])
            rows.append(row)
    fits = {s: {k: fit_series([r for r in rows if r.side == s], k) for k in SERIES}
            for s in sides}  # fmt: skip
    slopes = {s: (fits[s]["gap"].slope, fits[s]["gap"].stderr) for s in sides}
    options: dict[str, object] = {
        "n": ns,
        "episodes": episodes,
        "seed": seed,
        "side": side,
        "exact_up_to": exact_up_to,
        "reference": reference,
        "n_chosen": chosen,
    }
    if isinstance(solution, DeployedStrategies):
        options["deployed"] = {s: st.name for s, st in solution.strategies.items()}
        options["opponents"] = list(dict.fromkeys(o for s in sides for o in opponents[s]))
        options["learned"] = {
            s: {k: c.get(k) for k in ("guaranteed", "exact", "method")}
            for s in SIDES_ALL if isinstance(c := solution.certificates.get(s), dict)
        }  # fmt: skip
    elif isinstance(solution, LearnedSolution):  # what the table names (cli/gap.py's _named)
        options["deployed"] = dict(LEARNED_DEPLOYED)
        options["opponents"] = list(LEARNED_OPPONENTS["blue"])
        options["learned"] = {
            s: {k: solution.certificates[s].get(k) for k in ("guaranteed", "exact", "method")}
            for s in SIDES_ALL if isinstance(solution.certificates.get(s), dict)
        }  # fmt: skip
    return GapReport(
        lower, upper, rows, sides, slopes, options, seconds=time.perf_counter() - start,
        fits=fits,
    )  # fmt: skip


def _no_population(split: Callable[[int], object], populated: Callable[[int], bool]) -> list[str]:
    """Why no default ``N`` could be used (each one left a sub-population without an agent,
    the only way :func:`_choose_ns` drops every one) and what to do: a line per ``N``."""
    lines = [f"--n: none of the default population sizes {', '.join(map(str, DEFAULT_NS))} "
             "can be used, each leaves a sub-population without an agent:"]  # fmt: skip
    for n in DEFAULT_NS:
        try:
            split(n)
        except UserError as e:
            lines += e.problems
    # the smallest power-of-two multiple of the largest default that populates every one
    n = 2 * DEFAULT_NS[-1]
    while n < 2**62 and not populated(n):
        n *= 2
    if n < 2**62:
        lines.append(f"--n: give larger populations, e.g. --n {n} (from about there every "
                     "sub-population has an agent; values that large are Monte Carlo)")
    else:
        lines.append("--n: no population size gives every sub-population an agent; raise the "
                     "smallest share")
    return lines


@dataclass(frozen=True)
class _Limits:
    """What decides between exact and Monte Carlo values and whether a best response runs."""

    exact_up_to: int
    max_work: float
    max_memory: int


def _choose_ns(
    sides: tuple[str, ...], response: Callable[[str, int], OpponentValue],
    populated: Callable[[int], bool] = lambda n: True,
) -> tuple[list[int], str | None]:  # fmt: skip
    """The default populations: :data:`DEFAULT_NS` while every side's exact best response fits
    (a larger N needs more states, so the first that does not fit ends the list), completed
    from :data:`N_LADDER` below it, largest first, up to :data:`AUTO_ROWS` rows. Returns the
    N values (ascending) and a note of what was changed (None when the defaults fit). An N
    that leaves a sub-population without an agent (``populated`` False) is left out of both
    lists."""

    def fits(n: int) -> str | None:  # None, or why the best response does not fit
        for s in sides:
            r = response(s, n)
            if r.skipped is not None:
                return r.skipped
        return None

    kept: list[int] = []
    why = None
    first_bad = None
    empty = [n for n in DEFAULT_NS if not populated(n)]
    for n in (n for n in DEFAULT_NS if populated(n)):
        why = fits(n)
        if why is not None:
            first_bad = n
            break
        kept.append(n)
    if first_bad is None:
        if empty:
            return kept, (f"N = {', '.join(map(str, kept))}: the defaults' N = "
                          f"{', '.join(map(str, empty))} dropped, a sub-population would have "
                          "no agent")  # fmt: skip
        return kept, None
    for n in sorted((n for n in N_LADDER if n < first_bad and n not in kept and populated(n)),
                    reverse=True):  # fmt: skip
        if len(kept) >= AUTO_ROWS:
            break
        if fits(n) is None:
            kept.append(n)
    kept.sort()
    dropped = [n for n in DEFAULT_NS if n >= first_bad]
    note = (
        f"N = {', '.join(map(str, kept))}: the defaults' N = {', '.join(map(str, dropped))} "
        f"dropped, their exact best response does not fit (at N = {first_bad}: {why})"
    )
    if empty:
        note += f"; N = {', '.join(map(str, empty))} dropped, a sub-population would have no agent"
    if not kept:
        note = f"no N of {', '.join(map(str, N_LADDER))} fits the exact best response ({why})"
        # nothing fits: the defaults (each sub-population populated), every value by Monte Carlo
        kept = [n for n in DEFAULT_NS if populated(n)]
    return kept, note


def _best(
    game: CompiledGame,
    deployed: Strategy,
    side: str,
    n1: int,
    n2: int,
    k0: IntArray,
    l0: IntArray,
    limits: _Limits,
) -> OpponentValue:
    """The exact best response to the deployed team of ``side``, or why it is skipped."""
    t0 = time.perf_counter()
    other = "red" if side == "blue" else "blue"
    opp = "best-response"
    est = estimate_size(game, other, n1, n2)
    info: dict[str, object] = {"joint_states": est.joint_states, "allocations": est.allocations}
    if limits.exact_up_to == 0:
        why = "--exact-up-to 0: no exact values"
        return OpponentValue(opp, None, 0.0, False, time.perf_counter() - t0, why, info)
    try:
        br = best_response(
            game, deployed, other, n1, n2, k0, l0, limits.exact_up_to,
            max_work=limits.max_work, max_memory=limits.max_memory,
        )  # fmt: skip
    except ResourceError as e:
        why = str(e)
        if why.endswith(f"exceed the limit {limits.exact_up_to:,}"):
            why += " (--exact-up-to)"  # the option this study's states limit comes from
        return OpponentValue(opp, None, 0.0, False, time.perf_counter() - t0, why, info)
    except MemoryError as e:  # a last resort, as for the finite reference (:func:`_finite`)
        why = (f"best response ({other}, N1={n1}, N2={n2}): ran out of memory"
               f"{f' ({e})' if str(e) else ''}; use fewer agents or a lower --exact-up-to")
        return OpponentValue(opp, None, 0.0, False, time.perf_counter() - t0, why, info)
    info |= {"reachable": br.reachable, "evaluated": br.evaluated}
    return OpponentValue(opp, br.value, 0.0, True, time.perf_counter() - t0, None, info)


def _one(
    game: CompiledGame,
    solution: Solution | LearnedSolution | DeployedStrategies,
    cache: StepCache | None,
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
    limits: _Limits,
) -> OpponentValue:
    t0 = time.perf_counter()
    if isinstance(solution, DeployedStrategies):  # "deployed": the other side's own strategy
        strat = solution.strategies[other]
        played: Solution | LearnedSolution | None = None
    else:
        strat = make_strategy(opp, other, game, solution, cache=cache)
        played = solution
    blue, red = (deployed, strat) if side == "blue" else (strat, deployed)
    # exact when every limit of the exact mode holds (states, work over the horizon, memory),
    # else Monte Carlo: the study chooses, so no limit message of `evaluate --exact` applies
    exact = False
    if limits.exact_up_to > 0:
        try:
            rollouts.check_exact_size(game, n1, n2, limits.exact_up_to, limits.max_memory)
            exact = True
        except ResourceError:
            exact = False
    res = rollouts.evaluate(
        game, played, n1, n2, blue, red, episodes, seed, exact,
        empirical(game.blue, k0[None])[0], empirical(game.red, l0[None])[0],
        max_states=max(limits.exact_up_to, 1), max_memory=limits.max_memory,
    )  # fmt: skip
    label = strat.name if isinstance(solution, DeployedStrategies) else opp
    return OpponentValue(label, res.mean, res.stderr, res.exact, time.perf_counter() - t0)


def _row(
    side: str, n: int, n1: int, n2: int, reference: float, results: list[OpponentValue]
) -> GapRow:
    have = [r for r in results if r.value is not None]
    if not have:  # a deployed strategy whose only opponent, the exact best response, was skipped
        why = "; ".join(f"{r.opponent}: {r.skipped}" for r in results) or "no opponent"
        other = "red" if side == "blue" else "blue"
        raise UserError(f"gap: N={n}: no opponent of {side}'s strategy could be evaluated ({why});"
                        f" deploy the other team's strategy too (--{other} SPEC), or choose N and "
                        "--exact-up-to where the best response fits")  # fmt: skip
    certified = [r for r in have if r.opponent == "best-response"]
    if certified:
        # The best response is exact and optimizes over a superset of the other opponents, so it
        # *is* the worst case; a Monte Carlo value beyond it is sampling noise.
        worst = certified[0]
    else:
        pick = min if side == "blue" else max
        worst = pick(have, key=lambda r: float(r.value))  # type: ignore[arg-type]
    assert worst.value is not None
    gap = _snap(reference - worst.value if side == "blue" else worst.value - reference, reference)
    return GapRow(side, n, n1, n2, reference, worst.value, worst.stderr, gap, worst.opponent,
                  results, coordinator_reference=reference, coordinator_gap=gap)  # fmt: skip


def _finite(
    game: CompiledGame,
    n1: int,
    n2: int,
    k0: IntArray,
    l0: IntArray,
    limits: _Limits,
) -> FiniteValue | str:
    """The finite game at these sizes, or the reason it is too large (the row then keeps the
    coordinator reference).

    Its size is estimated before any work (:func:`mftg_cli.finite.value.estimate`, the value
    tables against ``--max-memory``); :func:`finite_value` refuses the rest before it allocates.
    A ``MemoryError`` (an allocation no estimate foresaw) is caught as a last resort and is a
    reason like any other: a study never fails for its optional reference.
    """
    if limits.exact_up_to == 0:
        return "--exact-up-to 0: no exact values"
    try:
        est = estimate(game, n1, n2, limits.exact_up_to)
        if est.memory > limits.max_memory:
            return (f"its value tables need about {format_bytes(est.memory)} "
                    f"({est.describe()}), over the limit of "
                    f"{format_bytes(limits.max_memory)} (--max-memory)")  # fmt: skip
        return finite_value(game, n1, n2, k0, l0, max_states=limits.exact_up_to,
                            max_memory=limits.max_memory)  # fmt: skip
    except ResourceError as e:
        why = str(e)
        return why + (" (--exact-up-to)" if f"the limit {limits.exact_up_to:,} " in why else "")
    except MemoryError as e:
        # the estimates should have refused it (a bug to report): the study goes on without
        detail = f" ({e})" if str(e) else ""
        return (f"finite game (N1={n1}, N2={n2}): ran out of memory{detail}; use fewer agents "
                "or --reference coordinator")  # fmt: skip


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
            "fit": report.row_status(r),
        }  # fmt: skip
        for o in r.results:
            row[o.opponent] = "" if o.value is None else o.value
            row[f"{o.opponent}_stderr"] = "" if o.value is None else o.stderr
        out.append(row)
    return out


def parse_ns(text: str) -> list[int]:
    """``"8,16,40"`` -> ``[8, 16, 40]``; a :class:`UserError` naming ``--n`` otherwise (the one
    list grammar, :func:`mftg_cli.lists.parse_int_list`, that ``mftg`` options share)."""
    return parse_int_list(text, "--n")
