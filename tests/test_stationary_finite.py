"""Finite populations on a stationary (discounted infinite-horizon) coordinator solution
(issue 17, item 4): the coordinator strategies rolled out, exactly and by Monte Carlo, their
exact best responses, the finite game's own value and the gap study.

References: Monte Carlo against the exact linear solve within its confidence interval plus the
truncation's bias bound; the orderings that hold by definition (a best response is the worst
case of every opponent, the finite game's mixed value bounds every deployed strategy's worst).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mftg_cli.coordinator.solver import solve
from mftg_cli.finite.best_response import best_response
from mftg_cli.finite.gap import gap_study
from mftg_cli.finite.rollouts import evaluate
from mftg_cli.finite.value import coordinator_worst, finite_value
from mftg_cli.game.compile import load_game

from .conftest import invoke_json

GAMES = Path(__file__).resolve().parents[1] / "games"


@pytest.fixture(scope="module")
def discounted() -> tuple[object, object]:
    game = load_game(GAMES / "example1_discounted.yaml")
    return game, solve(game, 24, 24)


def test_monte_carlo_agrees_with_the_exact_linear_solve(discounted: tuple[object, object]) -> None:
    # |MC - exact| <= 4 standard errors (a 6e-5 chance of a false alarm for a normal mean) plus
    # the truncation's bias bound gamma^H max|r| / (1 - gamma) (at most 1e-9 * max(1, max|r|)).
    game, sol = discounted
    exact = evaluate(game, sol, 3, 2, exact=True)  # type: ignore[arg-type]
    mc = evaluate(game, sol, 3, 2, episodes=4000, seed=1)  # type: ignore[arg-type]
    assert exact.exact and exact.stderr == 0.0
    assert abs(mc.mean - exact.mean) <= 4 * mc.stderr + 1e-9
    assert mc.lower_value == exact.lower_value and mc.lower_value is not None


def test_best_responses_are_the_worst_opponents(discounted: tuple[object, object]) -> None:
    # Red's exact best response to Blue's maxmin does at least as well for Red as Red's minmax
    # and Red's response (centralized count allocations contain every identical policy).
    game, sol = discounted
    n1, n2 = 3, 2
    br = best_response(game, sol, "red", n1, n2)  # type: ignore[arg-type]
    assert br.error_bound is not None and br.error_bound <= 1e-9
    for red in ("minmax", "response", "uniform"):
        v = evaluate(game, sol, n1, n2, blue="maxmin", red=red, exact=True)  # type: ignore[arg-type]
        assert br.value <= v.mean + 1e-8, red
    brb = best_response(game, sol, "blue", n1, n2)  # type: ignore[arg-type]
    for blue in ("maxmin", "reply", "uniform"):
        v = evaluate(game, sol, n1, n2, blue=blue, red="minmax", exact=True)  # type: ignore[arg-type]
        assert brb.value >= v.mean - 1e-8, blue


def test_finite_game_value_brackets_the_deployed_strategies(
    discounted: tuple[object, object],
) -> None:
    # J^{N*}: pure_lower <= value <= pure_upper; the mixed value is at least Blue's worst (a team
    # randomizing jointly can play the identical maxmin policy) and at most Red's worst.
    game, sol = discounted
    fv = finite_value(game, 3, 2)  # type: ignore[arg-type]
    assert fv.pure_lower <= fv.value + 1e-12 <= fv.pure_upper + 2e-12
    assert fv.error_bound is not None and fv.error_bound <= 1e-9
    blue_worst, red_worst = coordinator_worst(game, sol, fv)  # type: ignore[arg-type]
    assert blue_worst <= fv.value + 1e-8
    assert red_worst >= fv.value - 1e-8


def test_gap_study_on_a_stationary_solution(discounted: tuple[object, object]) -> None:
    game, sol = discounted
    rep = gap_study(game, sol, [4, 8], episodes=500)  # type: ignore[arg-type]
    rows = rep.side_rows("blue")
    assert [r.n for r in rows] == [4, 8]
    for r in rows:
        assert np.isfinite(r.value) and np.isfinite(r.gap)
        # small N: every opponent exact (linear solves, exact best responses)
        assert all(o.exact for o in r.results if o.value is not None)
        assert any(o.opponent == "best-response" for o in r.results)


def test_commands_on_a_stationary_results_file(tmp_path: Path) -> None:
    out = tmp_path / "d.h5"
    invoke_json("solve", str(GAMES / "example1_discounted.yaml"), "-r", "16", "-o", out, "--json")
    ev = invoke_json("evaluate", out, "--n1", "2", "--n2", "2", "--exact", "--json")
    assert ev["exact"] is True and isinstance(ev["mean"], float)
    fin = invoke_json("finite", out, "--n1", "2", "--n2", "2", "--json")
    assert isinstance(fin["blue_worst"], float) and fin["pure_lower"] <= fin["pure_upper"]
    gap = invoke_json("gap", out, "--n", "4,8", "--episodes", "200", "--json")
    assert len(gap["rows"]) == 2
