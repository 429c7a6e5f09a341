"""Certificates of team strategies: what a strategy guarantees against a best response.

A team's *guaranteed value* is its strategy's value against the opponent's best response from
the initial pair: ``min_beta J(alpha, beta)`` for Blue's ``alpha`` (the most Blue's strategy
secures), ``max_alpha J(alpha, beta)`` for Red's ``beta`` (the most Red's concedes). For any
strategies ``G_blue(alpha) <= lower <= upper <= G_red(beta)`` (the coordinator game's values),
so ``exploitability = G_red - G_blue >= 0``, and each certificate's distance to a grid
solution's lower (Blue) or upper (Red) value says how far that strategy is from optimal.

Three methods, one strategy interface (:class:`~mftg_cli.finite.strategies.Strategy`: a grid
solution's own, ``uniform``, a policy, a Python callable, a learned one):

- ``grid`` (:mod:`.grid`): the best response by a DP over the joint grid; ``exact: true`` (the
  solver's own method, with its interpolation error measured at a second resolution);
- ``search`` (:mod:`.search`): a multi-start search over the responder's local-policy sequences
  through the dynamics, for teams whose grid does not fit; ``exact: false``, an upper bound on
  Blue's guarantee (a lower bound on Red's);
- ``finite``: the finite game at ``N1, N2``: the exact best response over counts
  (:func:`mftg_cli.finite.best_response.best_response`), the value the paper's theorem compares.

``bound`` is the guaranteed value moved by the stated errors in the direction that claims less
for the certified team: Blue's minus the interpolation and iteration errors, Red's plus them
(for ``search``, Blue's bound is the rollout plus the tail, which only ever claims less).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..arrays import FloatArray
from ..coordinator.product import default_team_resolution
from ..errors import UserError
from ..game.compiled import CompiledGame, TeamResolution
from ..game.kind import DEFAULT_TOLERANCE
from .dynamics import ProgressFn, other, reward_scale
from .grid import MAX_POINTS, MAX_WORK, LocalPolicies, check_resolution, grid_value, grid_work
from .search import search_value


def guarantee_words(side: str, exact: bool) -> str:
    """How a certificate's number reads. An exact one (grid DP, finite counts) is what the
    team's strategy secures at least (Blue) or concedes at most (Red). A search's number is the
    value of a response the opponent can play, so it bounds the guarantee from the other side:
    Blue's strategy secures at most that much, Red's concedes at least that much."""
    if side == "blue":
        return "secures at least" if exact else "secures at most: a search bound"
    return "concedes at most" if exact else "concedes at least: a search bound"


def exploitability_words(blue_exact: bool, red_exact: bool) -> str:
    """``red - blue`` is the exploitability when both certificates are exact (up to their
    stated errors); with a search bound on either side it is a lower bound on it."""
    return "exploitability (red - blue)" + ("" if blue_exact and red_exact
                                            else ", at least: search bounds")  # fmt: skip


METHODS = ("auto", "grid", "search")
#: the search's defaults: starts, Adam iterations per start, and the tail tolerance of an
#: infinite horizon cut after H steps
DEFAULT_STARTS = 32
DEFAULT_ITERATIONS = 200
DEFAULT_TAIL = 1e-4



@dataclass
class Certificate:
    """One team's certificate: ``side`` (``"blue"`` or ``"red"``), ``strategy`` (its name),
    ``guaranteed`` (the value against the best response found), ``exact``, ``method`` (how, in
    words), ``bound`` (moved by the stated errors to the safe side), ``details`` (resolution,
    interpolation error, iterations, horizon, tail, ...), ``finite`` (the finite-game
    certificate, when asked), ``seconds``."""

    side: str
    strategy: str
    guaranteed: float
    exact: bool
    method: str
    bound: float
    details: dict[str, Any] = field(default_factory=dict)
    finite: Certificate | None = None
    seconds: float = 0.0

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "strategy": self.strategy, "guaranteed": self.guaranteed, "exact": self.exact,
            "method": self.method, "bound": self.bound, **self.details,
            "seconds": self.seconds,
        }  # fmt: skip
        if self.finite is not None:
            out["finite"] = self.finite.to_json()
        return out

    def __repr__(self) -> str:
        return (f"<Certificate {self.side} {self.strategy}: guaranteed {self.guaranteed:.6f} "
                f"({'exact' if self.exact else 'a bound'}, {self.method[:60]})>")  # fmt: skip


@dataclass
class CertifyReport:
    """Both teams' certificates (either may be None) and, given a grid solution (``against``),
    its ``lower``/``upper`` values at the initial pair."""

    game: str
    mu0: FloatArray
    nu0: FloatArray
    blue: Certificate | None
    red: Certificate | None
    against: dict[str, Any] | None = None

    @property
    def exploitability(self) -> float | None:
        """``G_red - G_blue`` (>= 0 up to the stated errors), when both are certified."""
        if self.blue is None or self.red is None:
            return None
        return self.red.guaranteed - self.blue.guaranteed

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"game": self.game, "mu0": self.mu0.tolist(),
                               "nu0": self.nu0.tolist()}  # fmt: skip
        for side in ("blue", "red"):
            c = getattr(self, side)
            out[side] = None if c is None else c.to_json()
        out["exploitability"] = self.exploitability
        if self.against is not None:
            a = dict(self.against)
            if self.blue is not None:
                a["blue_below_lower"] = a["lower"] - self.blue.guaranteed
            if self.red is not None:
                a["red_above_upper"] = self.red.guaranteed - a["upper"]
            out["against"] = a
        return out


def default_resolution(game: CompiledGame) -> tuple[TeamResolution, TeamResolution]:
    """The game file's ``solver.resolution``, else each team's default."""
    if game.default_resolution is not None:
        return game.default_resolution
    return default_team_resolution(game.blue), default_team_resolution(game.red)


def grid_fits(game: CompiledGame, side: str, R: tuple[TeamResolution, TeamResolution]) -> bool:
    points, work = grid_work(game, side, R)
    return points <= MAX_POINTS and work <= MAX_WORK


def refuse_best_response(spec: object, side: str) -> None:
    """A best response over counts is the certificate's opponent, never what is certified."""
    if isinstance(spec, str) and spec.partition(":")[0] == "best-response":
        raise UserError(
            f"--{side} best-response: plays count allocations, not an identical team "
            "strategy; certify takes a strategy (t, mu, nu) -> local policy (the best response "
            "is what certify computes against it)"
        )


def _check_strategy(strategy: object, side: str) -> LocalPolicies:
    if getattr(strategy, "allocation", False):
        raise UserError(
            f"--{side}: {getattr(strategy, 'name', 'the strategy')} plays count allocations, "
            "not an identical team strategy; certify takes a strategy (t, mu, nu) -> local policy"
        )
    if not callable(getattr(strategy, "batch", None)):
        raise UserError(f"--{side}: expected a strategy with batch(t, mu, nu)")
    return strategy  # type: ignore[return-value]


def certify_strategy(
    game: CompiledGame, strategy: LocalPolicies, side: str, mu0: FloatArray, nu0: FloatArray,
    *, method: str = "auto", resolution: tuple[TeamResolution, TeamResolution] | None = None,
    check: bool = True, seed: int = 0, starts: int = DEFAULT_STARTS,
    iterations: int = DEFAULT_ITERATIONS, tail: float = DEFAULT_TAIL,
    tolerance: float = DEFAULT_TOLERANCE, n1: Any = None, n2: Any = None,
    max_states: int | None = None, warm: Sequence[LocalPolicies] = (),
    progress: ProgressFn | None = None,
) -> Certificate:  # fmt: skip
    """Team ``side``'s certificate for ``strategy`` from ``(mu0, nu0)`` (see the module
    docstring). ``method``: ``auto`` (the grid where the joint grid at ``resolution`` fits,
    else the search), ``grid`` or ``search``; ``check``: also measure the grid's interpolation
    error at a second resolution; ``n1, n2``: also the finite game's certificate; ``warm``: the
    responder's strategies the search also starts from (e.g. a learned opponent's network)."""
    if method not in METHODS:
        raise UserError(f"--method: must be one of {', '.join(METHODS)}, not {method!r}")
    strategy = _check_strategy(strategy, side)
    name = str(getattr(strategy, "name", "strategy"))
    t0 = time.perf_counter()
    R = default_resolution(game) if resolution is None else resolution
    if method == "auto":
        method = "grid" if grid_fits(game, side, R) else "search"
    if game.horizon is None and method == "grid":
        # a tolerance the float64 rounding of a sweep cannot certify would never stop
        from ..coordinator.stationary import check_tolerance

        check_tolerance(game, tolerance, reward_scale(game))
    if method == "grid":
        cert = _grid(game, strategy, side, name, mu0, nu0, R, check, tolerance, progress)
    else:
        sv = search_value(game, strategy, side, mu0, nu0, starts=starts, iterations=iterations,
                          seed=seed, tail=tail, warm=warm, progress=progress)  # fmt: skip
        how = f"search: {sv.starts} starts x {sv.iterations} Adam steps, seed {seed}"
        if warm:
            how += f" ({len(warm)} from the opponent's strategy)"
        if sv.tail:
            how += f", H = {sv.horizon} steps + tail {sv.tail:.2g}"
        details: dict[str, Any] = {
            "starts": sv.starts, "iterations": sv.iterations, "seed": seed,
            "evaluations": sv.evaluations, "horizon": sv.horizon, "tail_bound": sv.tail,
            "rollout": sv.rollout,
        }  # fmt: skip
        if sv.tail:
            details["reward_bound"] = sv.reward_bound
        cert = Certificate(side, name, sv.value, False, how, sv.value, details)
    if n1 is not None and n2 is not None:
        cert.finite = finite_certificate(game, strategy, side, name, n1, n2, mu0, nu0,
                                         tolerance, max_states, progress)  # fmt: skip
    cert.seconds = time.perf_counter() - t0
    return cert


def _grid(
    game: CompiledGame, strategy: LocalPolicies, side: str, name: str, mu0: FloatArray,
    nu0: FloatArray, R: tuple[TeamResolution, TeamResolution], check: bool, tolerance: float,
    progress: ProgressFn | None,
) -> Certificate:  # fmt: skip
    gv = grid_value(game, strategy, side, R, mu0, nu0, tolerance=tolerance, progress=progress)
    details: dict[str, Any] = {"resolution": _res_json(gv.resolution), "grid_points": gv.points}
    interp = 0.0
    R2 = check_resolution(game, side, gv.resolution) if check else None
    if R2 is not None:
        g2 = grid_value(game, strategy, side, R2, mu0, nu0, tolerance=tolerance,
                        progress=progress)  # fmt: skip
        finer = grid_work(game, side, g2.resolution)[0] > gv.points
        # first-order convergence in 1/R: err(R) ~ 2 |W(R) - W(2R)| ~ |W(R) - W(R/2)|
        interp = (2.0 if finer else 1.0) * abs(gv.value - g2.value)
        details["interpolation_error"] = interp
        details["interpolation_check"] = {
            "resolution": _res_json(g2.resolution), "value": g2.value,
            "how": ("measured (an estimate, not a bound): 2 |W(R) - W(2R)|" if finer else
                    "measured (an estimate, not a bound): |W(R) - W(R/2)|"),
        }  # fmt: skip
    if game.horizon is None:
        details["iterations"] = gv.iterations
        details["error_bound"] = gv.error_bound
    err = interp + gv.error_bound
    bound = gv.value - err if side == "blue" else gv.value + err
    how = f"grid DP, R={_res_text(gv.resolution)}"
    return Certificate(side, name, gv.value, True, how, bound, details)


def _res_json(R: tuple[TeamResolution, TeamResolution]) -> Any:
    b, r = (x if isinstance(x, int) else list(x) for x in R)
    return b if b == r else {"blue": b, "red": r}


def _res_text(R: tuple[TeamResolution, TeamResolution]) -> str:
    j = _res_json(R)
    return str(j) if not isinstance(j, dict) else f"{j['blue']} (blue), {j['red']} (red)"


def finite_certificate(
    game: CompiledGame, strategy: LocalPolicies, side: str, name: str, n1: Any, n2: Any,
    mu0: FloatArray, nu0: FloatArray, tolerance: float = DEFAULT_TOLERANCE,
    max_states: int | None = None, progress: ProgressFn | None = None,
) -> Certificate:  # fmt: skip
    """The finite game's certificate at ``n1, n2`` agents: the exact best response over counts
    to ``strategy`` (the initial mean fields rounded to counts by largest remainder)."""
    from ..finite.best_response import DEFAULT_MAX_STATES, best_response
    from ..finite.teamspace import TeamSpace

    t0 = time.perf_counter()
    k0 = TeamSpace.of(game.blue, n1).round(mu0)
    l0 = TeamSpace.of(game.red, n2).round(nu0)

    def step(done: int, total: int) -> None:
        if progress is not None:
            progress("finite best response", done, total)

    res = best_response(game, strategy, other(side), n1, n2, k0, l0,
                        DEFAULT_MAX_STATES if max_states is None else max_states,
                        tolerance=tolerance, progress=step)  # fmt: skip
    details: dict[str, Any] = {"n1": res.n1, "n2": res.n2, "mu0_counts": k0.tolist(),
                               "nu0_counts": l0.tolist()}  # fmt: skip
    bound = res.value
    if res.error_bound is not None:
        details["error_bound"] = res.error_bound
        bound = res.value - res.error_bound if side == "blue" else res.value + res.error_bound
    how = f"finite game N1={res.n1}, N2={res.n2}: exact best response over counts"
    return Certificate(side, name, res.value, True, how, bound, details,
                       seconds=time.perf_counter() - t0)  # fmt: skip


def against_values(game: CompiledGame, solution: Any, mu0: FloatArray,
                   nu0: FloatArray) -> dict[str, Any]:  # fmt: skip
    """A grid solution's lower and upper values at the exact initial pair (the one-step max-min
    and min-max on its ``J_1``, as ``one_step`` gives them); refuses a solution of another
    game."""
    from ..coordinator.solver import one_step

    if solution.game_yaml != game.source_text:
        raise UserError(f"--against: was not solved from {game.name!r} (another game text)")
    out: dict[str, Any] = {k: float(one_step(game, solution, 0, mu0, nu0, k).value)
                           for k in ("lower", "upper")}  # fmt: skip
    out["resolution"] = solution.resolution_blue
    return out


def certify_pair(
    game: CompiledGame, strategies: dict[str, LocalPolicies | None], mu0: FloatArray,
    nu0: FloatArray, against: Any = None,
    warm: Mapping[str, Sequence[LocalPolicies]] | None = None, **options: Any,
) -> CertifyReport:  # fmt: skip
    """Both teams' certificates (``strategies[side]`` None: not certified) and, with
    ``against`` (a grid solution of the same game), its values at the initial pair;
    ``warm[side]``: the responder's strategies a search certificate of ``side`` also starts
    from."""
    w = warm or {}
    certs = {side: None if s is None else certify_strategy(game, s, side, mu0, nu0,
                                                           warm=w.get(side, ()), **options)
             for side, s in strategies.items()}  # fmt: skip
    ag = None if against is None else against_values(game, against, mu0, nu0)
    return CertifyReport(game.name, np.asarray(mu0), np.asarray(nu0), certs.get("blue"),
                         certs.get("red"), ag)  # fmt: skip
