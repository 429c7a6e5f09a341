"""Fitted rates that say when they are noise (issue 19, item 3): mftg_cli.fits, the gap study's
slope and the sweep figure's order."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mftg_cli.coordinator.solver import solve
from mftg_cli.finite.gap import GapReport, GapRow, gap_study
from mftg_cli.fits import fit_rate
from mftg_cli.game.compile import load_game
from mftg_cli.plots.sweep import fitted_rate
from mftg_cli.runtime.results_file import write_solution
from tests.conftest import invoke, invoke_json

GAMES = Path(__file__).resolve().parents[1] / "games"


def test_an_exact_power_law_is_a_reliable_rate() -> None:
    x = [4.0, 8.0, 16.0, 32.0]
    r = fit_rate(x, [2 * v**-0.5 for v in x])
    assert r.reliable and r.reason is None and r.used == 4
    assert r.slope == pytest.approx(-0.5, abs=1e-12) and r.stderr == pytest.approx(0, abs=1e-12)


def test_two_points_or_noise_are_flagged() -> None:
    r = fit_rate([1.0, 2.0], [1.0, 0.5])
    assert r.slope == pytest.approx(-1.0) and r.stderr is None and not r.reliable
    assert r.reason == "only 2 of 2 points qualify; a fit needs 3"
    # gaps within two standard errors of 0 are left out, and said to be
    r = fit_rate([8, 16, 40, 80], [1e-3, -2e-4, 5e-4, 1e-4], [1e-3, 1e-3, 1e-3, 1e-3],
                 what="rows")  # fmt: skip
    assert r.used == 0 and r.slope is None and not r.reliable
    assert r.reason == "0 of 4 rows qualify (4 within 2 standard errors of 0); a fit needs 3"
    # scattered points: a slope whose standard error exceeds half its size
    x = np.array([2.0, 4, 8, 16, 32])
    r = fit_rate(x, x**-0.3 * np.array([1, 3, 0.4, 2, 0.5]))
    assert r.used == 5 and r.stderr is not None and r.stderr > 0.5 * abs(r.slope or 0)
    assert not r.reliable and "exceeds half its size" in (r.reason or "")
    # zeros (exact rounding-free agreements) are left out and counted
    r = fit_rate([1, 2, 4, 8], [0.0, 1.0, 0.5, 0.25])
    assert r.used == 3 and r.reliable and "1 zero" not in (r.reason or "")


def _mc_row(n: int, gap: float, se: float) -> GapRow:
    n1 = n // 2
    return GapRow("blue", n, n1, n - n1, 0.5, 0.5 - gap, se, gap, "minmax", [])


def test_a_noise_dominated_study_is_flagged_in_the_json() -> None:
    """The issue's 3-state game: gaps of 1e-5..1e-3 against standard errors of 1e-3, signs
    flipping. The old fit gave a slope of 0.42 +- 0.39 next to the paper's -0.5; now no row
    qualifies and the report says so."""
    rows = [_mc_row(n, g, 1e-3) for n, g in
            ((8, 1e-3), (16, -4e-4), (40, 2e-5), (80, -6e-4), (160, 9e-4))]  # fmt: skip
    js = GapReport(0.5, 0.5, rows, ("blue",), {}).to_json()
    assert js["slope_reliable"] is False and js["slope"] is None
    assert js["slope_reason"] == (
        "no rate can be fitted: 0 of 5 rows qualify (5 within 2 standard errors of 0); a fit "
        "needs 3"
    )
    assert js["slope_rows_used"] == 0
    assert js["fits"]["blue"]["gap"]["reliable"] is False  # type: ignore[index]


@pytest.mark.slow
def test_a_real_monte_carlo_study_of_a_noisy_game(tmp_path: Path) -> None:
    """Example 1 with Monte Carlo only (--exact-up-to 0) and 200 episodes: standard errors of
    0.008 to 0.015 (measured, seed 0) swamp gaps of 0.009 to 0.025, so the slope is flagged,
    table and JSON (with 10^4 episodes the same rows would carry a slope)."""
    game = load_game(GAMES / "example1.yaml")
    path = write_solution(solve(game, 20, 20), game, tmp_path / "e1.h5")
    args = (path, "--n", "8,16,40", "--exact-up-to", "0", "--episodes", "200")
    data = invoke_json("gap", *args)
    assert data["slope_reliable"] is False, data
    # every row is noise: its gap within two of its standard errors
    assert all(abs(r["gap"]) <= 2 * r["stderr"] for r in data["rows"])  # type: ignore[union-attr]
    code, out, _ = invoke("gap", *args)
    assert code == 0 and "no rate can be fitted" in out and "within 2 standard errors of 0" in out


def test_the_default_populations_fit_the_exact_best_response() -> None:
    """A three-state game (pairwise, R = 4) with --exact-up-to 300: the exact best response
    does not fit the default N = 16 and above (1,188 joint count states reachable at t = 1), so
    the defaults are replaced by smaller N whose best response fits, and the rows say they are
    exact."""
    game = load_game(GAMES / "pairwise.yaml")
    sol = solve(game, 4, 4)
    rep = gap_study(game, sol, None, episodes=200, exact_up_to=300)
    ns = [r.n for r in rep.rows]
    assert ns == [2, 3, 4, 6, 8] and all(r.exact for r in rep.rows)
    assert all(r.results[-1].skipped is None for r in rep.rows)  # every best response ran
    note = rep.options["n_chosen"]
    assert isinstance(note, str) and "dropped, their exact best response does not fit" in note
    # what `mftg gap` prints first (cli/gap.py), from this note
    assert note.startswith("N = 2, 3, 4, 6, 8: the defaults' N = 16, 40, 80, 160, 400, 800")


def test_the_choice_of_populations() -> None:
    """_choose_ns with a stand-in best response that fits up to a largest N: the defaults are
    kept when all fit (Example 2: N = 8 .. 800, README), else cut at the first that does not
    and completed from the ladder below it, largest first."""
    from mftg_cli.finite.gap import DEFAULT_NS, OpponentValue, _choose_ns

    def fits_up_to(top: int):  # type: ignore[no-untyped-def]
        asked: list[int] = []

        def response(side: str, n: int) -> OpponentValue:
            asked.append(n)
            why = None if n <= top else f"N={n} too large"
            return OpponentValue("best-response", None if why else 0.0, 0.0, why is None, 0.0,
                                 why)  # fmt: skip

        return response, asked

    response, asked = fits_up_to(10**6)
    assert _choose_ns(("blue",), response) == (list(DEFAULT_NS), None)
    assert asked == list(DEFAULT_NS)  # each once, ascending: the study reuses them
    response, _ = fits_up_to(20)
    ns, note = _choose_ns(("blue", "red"), response)
    # 8, 16 fit; below 40 the ladder gives 12, 6, 4, 3, 2 (32 and 24 do not fit): seven rows
    assert ns == [2, 3, 4, 6, 8, 12, 16], ns
    assert note is not None and note.startswith("N = ") and "(at N = 40: N=40 too large)" in note
    response, _ = fits_up_to(1)
    ns, note = _choose_ns(("blue",), response)
    assert ns == list(DEFAULT_NS) and note is not None and note.startswith("no N of 2, 3")


def test_rounding_size_gaps_are_zero() -> None:
    """Two exact values agreeing but for the last bits (pairwise: the coordinator strategies
    are exactly optimal there) are a zero gap, not a 1e-16 "rate" of -1."""
    game = load_game(GAMES / "pairwise.yaml")
    rep = gap_study(game, solve(game, 4, 4), [4, 8])
    assert all(r.gap == 0.0 for r in rep.rows), [r.gap for r in rep.rows]
    assert rep.rate("blue").slope is None and not rep.rate("blue").reliable


def test_the_sweep_order_is_flagged_like_a_rate() -> None:
    assert fitted_rate([25, 50], [1e-3, 2.5e-4]).reliable is False  # two resolutions
    r = fitted_rate([25, 50, 100], [1e-3, 2.5e-4, 6.25e-5])  # exactly R^-2
    assert r.reliable and r.slope is not None and math.isclose(-r.slope, 2.0)
