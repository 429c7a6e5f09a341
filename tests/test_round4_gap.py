"""The gap study's fitted rate and its failures (issue 27, "Trust, round 4", helper D's part).

1. A rate is fitted to positive gaps above noise only: a gap at or below the reference (the team
   did at least as well) or within two standard errors of 0 is reported (table, ``--json``,
   CSV, figure) as such and left out; fewer than three fitted rows give no rate at all. The
   figure's data is the table's, and its fitted line is the printed rate's.
2. A study whose every default N is dropped is refused (exit 2, why per N, what to do), not an
   empty table with exit 0.
3. ``--reference finite`` never fails the study on memory: the estimate refuses before work,
   and a MemoryError is a reason like any other, the row keeping the coordinator reference.
4. ``--n`` has one grammar (:mod:`mftg_cli.lists`), strict about digits and size.

References: least squares on the positive points (``numpy.polyfit``), hand-built reports whose
gaps are given, so every status is known in advance.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mftg_cli.errors import UserError
from mftg_cli.finite import gap as gapmod
from mftg_cli.finite.gap import (
    OPPONENTS,
    GapReport,
    GapRow,
    OpponentValue,
    csv_rows,
    gap_study,
    parse_ns,
)
from mftg_cli.fits import BELOW, FITTED, NOISE, TOO_FEW, fit_gap_rate, fit_rate, point_status
from mftg_cli.lists import parse_int_list
from mftg_cli.plots import gap as pg
from tests.conftest import invoke

GAMES = Path(__file__).resolve().parents[1] / "games"

# The shape: a 3-state study whose gaps fall, then one row a hair below the reference.
XS = [4.0, 8.0, 20.0, 40.0, 80.0]
GAPS = [0.004, 0.011, 0.0031, 0.0012, -0.000179]


# --------------------------------------------------------------------------- 1. the fit
def test_a_negative_gap_is_not_fitted_by_its_size() -> None:
    """Fitting |gap| (the old rule, still the sweep's for |differences|) takes the -0.000179 as
    a small shortfall and calls slope -1.10 +- 0.39 reliable; the gap's rate leaves it out
    (status: at or below the reference) and fits the four positive gaps: slope -0.64 +- 0.45,
    unreliable (the error exceeds half the slope)."""
    old = fit_rate(XS, GAPS)
    assert old.used == 5 and old.reliable  # the false claim
    r = fit_gap_rate(XS, GAPS)
    assert r.status == (FITTED, FITTED, FITTED, FITTED, BELOW)
    assert r.used == 4 and r.total == 5
    coef = np.polyfit(np.log(XS[:4]), np.log(GAPS[:4]), 1)  # least squares on the positives
    assert r.slope == pytest.approx(coef[0], rel=1e-12)
    assert r.intercept == pytest.approx(coef[1], rel=1e-12)
    assert not r.reliable and "exceeds half its size" in (r.reason or "")
    # the line a figure draws is this fit
    np.testing.assert_allclose(r.line(XS), np.exp(np.polyval(coef, np.log(XS))), rtol=1e-12)


def test_fewer_than_three_positive_gaps_give_no_rate() -> None:
    r = fit_gap_rate(XS, [0.004, -0.011, 0.0031, -0.0012, -0.000179])
    assert r.slope is None and r.stderr is None and not r.reliable
    assert r.line(XS).size == 0
    assert r.status == (TOO_FEW, BELOW, TOO_FEW, BELOW, BELOW)  # no row is called "fitted"
    assert r.reason == ("no rate can be fitted: 2 of 5 rows qualify (3 at or below the "
                        "reference); a fit needs 3")  # fmt: skip
    # all at the reference (exact zeros: the coordinator strategies exactly optimal)
    r = fit_gap_rate(XS, [0.0] * 5)
    assert r.slope is None and r.status == (BELOW,) * 5


def test_point_status_with_monte_carlo_noise() -> None:
    """A positive gap within 2 standard errors is noise; so is a negative one within them; a
    negative gap beyond them is below the reference; an exact 0 is at it; NaN is not finite."""
    y = [0.01, 0.001, -0.001, -0.01, 0.0, 0.0, math.nan, 0.003]
    se = [1e-3, 1e-3, 1e-3, 1e-3, 0.0, 1e-3, 0.0, math.nan]
    got = point_status([8.0] * 8, y, se, signed=True)
    assert got == (FITTED, NOISE, NOISE, BELOW, BELOW, NOISE, "not finite", NOISE)
    # unsigned (the sweep's |differences|): the size counts, zero has no logarithm
    assert point_status([8.0] * 4, [-0.01, 0.0, 0.001, 0.01], [1e-3, 0, 1e-3, 0]) == (
        FITTED, "zero", NOISE, FITTED)  # fmt: skip


def _row(n: int, gap: float, se: float = 0.0, side: str = "blue") -> GapRow:
    n1 = n // 2
    ref = 0.5
    worst = ref - gap if side == "blue" else ref + gap
    results = [OpponentValue(o, worst, se, se == 0.0, 0.0) for o in OPPONENTS[side]]
    return GapRow(side, n, n1, n - n1, ref, worst, se, gap, OPPONENTS[side][0], results)


def _report(gaps: list[float], ses: list[float] | None = None) -> GapReport:
    ns = [int(2 * x) for x in XS[: len(gaps)]]
    ses = ses or [0.0] * len(gaps)
    rows = [_row(n, g, e) for n, g, e in zip(ns, gaps, ses, strict=True)]
    return GapReport(0.5, 0.6, rows, ("blue",), {}, fits={
        "blue": {k: gapmod.fit_series(rows, k) for k in gapmod.SERIES}})  # fmt: skip


def _table_of(rep: GapReport) -> tuple[list[dict[str, str]], list[str]]:
    from mftg_cli.cli.gap import _gap_table

    t = _gap_table(rep, "blue")
    heads = [h for h, _ in t.columns]
    return [dict(zip(heads, (c.line() for c in row), strict=True)) for row in t.rows], t.caption


def test_table_json_csv_and_figure_say_the_same(tmp_path: Path) -> None:
    """One report, four outputs: each row's fit status and gap, and the one slope, agree; the
    figure's data equals the table, its line is the printed fit, the negative row is not drawn
    (listed in the notes and the legend, never as |gap| beside the paper's rate)."""
    rep = _report(GAPS, [0.0, 0.0, 0.0, 1e-3, 0.0])  # N = 80: 0.0012 +- 0.001, noise
    rate = rep.rate("blue")
    assert rate.status == (FITTED, FITTED, FITTED, NOISE, BELOW)
    assert rate.slope is not None and rate.used == 3
    table, caption = _table_of(rep)
    assert [r["fit"] for r in table] == list(rate.status)
    assert [float(r["gap"].split()[0]) for r in table] == pytest.approx(GAPS, rel=1e-3)
    assert f"{rate.slope:.3f} ± {rate.stderr:.3f} (3 of 5 rows)" in caption[0]
    assert "gap > 0 and above 2 standard errors" in caption[0]
    js = json.loads(json.dumps(rep.to_json()))
    assert [r["fit"] for r in js["rows"]] == list(rate.status)
    assert js["slope"] == rate.slope and js["fits"]["blue"]["gap"]["point_status"] == list(
        rate.status)  # fmt: skip
    assert [r["fit"] for r in csv_rows(rep)] == list(rate.status)
    # the figure: the table's rows, statuses and fit
    data = pg.gap_data(rep)
    (panel,) = data.panels
    np.testing.assert_array_equal(panel.arrays["gap"], [r.gap for r in rep.rows])
    np.testing.assert_array_equal(panel.arrays["n"], [r.n for r in rep.rows])
    np.testing.assert_array_equal(panel.arrays["x"], XS)
    np.testing.assert_array_equal(panel.arrays["status"], [0, 0, 0, 1, 2])
    np.testing.assert_array_equal(panel.arrays["drawn"], [1, 1, 1, 1, 0])
    assert [m.label for m in panel.marks] == [
        f"blue N={r.n}: {s}" for r, s in zip(rep.rows, rate.status, strict=True)]  # fmt: skip
    x, fit = panel.arrays["x"], panel.arrays["fit_line"]
    np.testing.assert_allclose(np.diff(np.log(fit)) / np.diff(np.log(x)), rate.slope,
                               rtol=1e-12)  # fmt: skip
    np.testing.assert_allclose(fit, rate.line(x), rtol=0)
    # the paper's rate through the first fitted point
    np.testing.assert_allclose(panel.arrays["reference_line"], GAPS[0] * (x / x[0]) ** -0.5)
    assert data.notes == ["blue N=160: gap -0.000179 at or below the reference, not drawn (a "
                          "log axis shows positive gaps only)"]  # fmt: skip
    out = pg.draw_gap(data, tmp_path / "g.png", rep)
    legend = " ".join(" ".join(out.legend).split())  # entries are wrapped to a width
    assert "Blue: gap (fitted)" in legend and "Blue: gap (within noise, not fitted)" in legend
    assert "not drawn (at or below the reference): N=160 (-0.000179)" in legend
    assert f"Blue fit: slope {rate.slope:.3f}" in legend and "hollow: < 0" not in legend
    assert not [n for n in out.notes if n.startswith("warning:")]
    assert (tmp_path / "g.png").read_bytes()[:4] == b"\x89PNG"


def test_no_rate_in_the_table_and_the_figure(tmp_path: Path) -> None:
    rep = _report([0.004, -0.011, 0.0031, -0.0012, -0.000179])
    table, caption = _table_of(rep)
    assert [r["fit"] for r in table] == [TOO_FEW, BELOW, TOO_FEW, BELOW, BELOW]
    assert caption[0].endswith("no rate can be fitted: 2 of 5 rows qualify (3 at or below the "
                               "reference); a fit needs 3")  # fmt: skip
    assert "paper: -0.5" not in caption[0]  # no number to set beside it
    data = pg.gap_data(rep)
    assert data.panels[0].arrays["fit_line"].size == 0
    out = pg.draw_gap(data, tmp_path / "n.png", rep)
    legend = [" ".join(e.split()) for e in out.legend]
    assert legend == ["Blue: gap (too few to fit a rate)",
                      "Blue: no rate can be fitted: 2 of 5 rows qualify (3 at or below the "
                      "reference); a fit needs 3",
                      "Blue: paper's rate $\\min(N_1, N_2)^{-0.5}$",
                      "Blue, not drawn (at or below the reference): N=16 (-0.011), N=80 "
                      "(-0.0012), N=160 (-0.000179)"]  # fmt: skip


def test_monte_carlo_noise_is_not_fitted_in_a_real_study(tmp_path: Path) -> None:
    """Example 1 by Monte Carlo only (200 episodes): every row's fit status is what its gap
    and standard error say, in the CLI's JSON and table."""
    from mftg_cli.coordinator.solver import solve
    from mftg_cli.game.compile import load_game
    from mftg_cli.runtime.results_file import write_solution

    game = load_game(GAMES / "example1.yaml")
    path = write_solution(solve(game, 10, 10), game, tmp_path / "e1.h5")
    args = (path, "--n", "8,16,40", "--exact-up-to", "0", "--episodes", "200")
    code, out, err = invoke("gap", *args, "--json")
    assert code == 0, err
    js = json.loads(out)
    for r in js["rows"]:
        g, se = r["gap"], r["stderr"]
        want = FITTED if g > 2 * se else (NOISE if abs(g) <= 2 * se else BELOW)
        assert r["fit"] == want, r
    code, out, _ = invoke("gap", *args)
    assert code == 0 and " fit " in out.splitlines()[1]


# --------------------------------------------------------------------------- 2. every N dropped
@pytest.fixture(scope="module")
def tiny_share(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object, object]:
    """two_kinds with a fast share of 0.0005: N1 = 0.6 N fast agents round to 0 for every
    default N (at N = 800, 480 * 0.0005 = 0.24)."""
    from mftg_cli.coordinator.solver import solve
    from mftg_cli.game.compile import load_game
    from mftg_cli.runtime.results_file import write_solution

    text = (GAMES / "two_kinds.yaml").read_text()
    assert text.count("share: 0.3\n") == 1 and text.count("share: 0.7\n") == 1
    d = tmp_path_factory.mktemp("tiny")
    game_path = d / "tiny.yaml"
    game_path.write_text(text.replace("share: 0.3\n", "share: 0.0005\n")
                         .replace("share: 0.7\n", "share: 0.9995\n"))  # fmt: skip
    game = load_game(game_path)
    sol = solve(game, (4, 4), 8)
    return write_solution(sol, game, d / "tiny.h5"), game, sol


def test_every_default_n_dropped_is_refused(tiny_share) -> None:  # type: ignore[no-untyped-def]
    path, game, sol = tiny_share
    with pytest.raises(UserError) as e:
        gap_study(game, sol, None, episodes=100)
    lines = e.value.problems
    assert lines[0].startswith("--n: none of the default population sizes 8, 16, 40, 80, 160, "
                               "400, 800 can be used")  # fmt: skip
    assert len(lines) == 2 + len(gapmod.DEFAULT_NS)  # a line per N, and what to do
    assert lines[1].startswith("--n 8 (N1 = 5, N2 = 3): ")
    assert lines[-1].startswith("--n: give larger populations, e.g. --n ")
    n = int(lines[-1].split("e.g. --n ")[1].split()[0])
    rep = gap_study(game, sol, [n], episodes=20, exact_up_to=0)  # the advice works
    assert min(rep.rows[0].blue_sizes) >= 1
    code, out, err = invoke("gap", path, "--episodes", "100")
    assert code == 2 and out == "" and err.strip().splitlines() == lines


def test_every_bad_n_of_a_list_is_named(tiny_share) -> None:  # type: ignore[no-untyped-def]
    _, game, sol = tiny_share
    with pytest.raises(UserError) as e:
        gap_study(game, sol, [8, 16], episodes=100)
    assert [p.split(":")[0] for p in e.value.problems] == ["--n 8 (N1 = 5, N2 = 3)",
                                                           "--n 16 (N1 = 10, N2 = 6)"]


# --------------------------------------------------------------------------- 3. memory
@pytest.fixture(scope="module")
def example2():  # type: ignore[no-untyped-def]
    from mftg_cli.coordinator.solver import solve
    from mftg_cli.game.compile import load_game

    game = load_game(GAMES / "example2.yaml")
    return game, solve(game, 10, 10)


def test_a_memory_error_of_the_finite_reference_falls_back(example2, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A MemoryError inside the finite game at N = 16 (as at N1 = 60000, N2 = 40000 of the
    discounted Example 1: 'Unable to allocate 17.9 GiB', measured) is the row's reason, the
    coordinator reference kept; the study's other rows are unaffected."""
    game, sol = example2

    def boom(*args: object, **kwargs: object) -> None:
        raise MemoryError("Unable to allocate 17.9 GiB")

    real = gapmod.finite_value
    monkeypatch.setattr(gapmod, "finite_value",
                        lambda g, n1, n2, *a, **k: boom() if n1 > 3 else real(g, n1, n2, *a, **k))
    rep = gap_study(game, sol, [8, 16], episodes=50, reference="finite")
    small, big = rep.rows
    assert small.reference_kind == "finite" and small.reference_skipped is None
    assert big.reference_kind == "coordinator"
    assert big.reference_skipped == ("finite game (N1=6, N2=10): ran out of memory (Unable to "
                                     "allocate 17.9 GiB); use fewer agents or --reference "
                                     "coordinator")  # fmt: skip
    assert big.gap == big.coordinator_gap


def test_the_finite_reference_is_estimated_before_work(example2, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Value tables over the memory limit: refused from the estimate, finite_value never
    called."""
    game, _ = example2

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("finite_value called")

    monkeypatch.setattr(gapmod, "finite_value", never)
    limits = gapmod._Limits(20_000, gapmod.DEFAULT_MAX_WORK, 1000)
    k = np.array([4, 4])
    why = gapmod._finite(game, 8, 8, k, k, limits)
    assert isinstance(why, str)
    assert why.startswith("its value tables need about ") and "(--max-memory)" in why


# --------------------------------------------------------------------------- 4. the N list
@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("8,²", "--n: '²' is not a whole number (e.g. --n 8,16,40)"),  # isdigit, int() fails
        ("1_000", "--n: '1_000' is not a whole number (e.g. --n 8,16,40)"),
        ("٣", "--n: '٣' is not a whole number (e.g. --n 8,16,40)"),
        ("8, 1e3", "--n: '1e3' is not a whole number (e.g. --n 8,16,40)"),
        ("9" * 5000, "--n: " + "9" * 24 + "... (5000 characters) is too large (at most "
                     "9,223,372,036,854,775,807)"),
        ("9223372036854775808", "--n: '9223372036854775808' is above 9,223,372,036,854,775,807"),
        ("8,,16", "--n: an empty item in '8,,16'"),
        ("8,8", "--n: '8' is repeated in '8,8'"),
        ("-4", "--n: '-4' is below 1"),
    ],
)
def test_one_n_grammar(text: str, message: str) -> None:
    from mftg_cli.cli.app import parse_int_list as cli_parse

    for parse in (parse_ns, lambda t: parse_int_list(t, "--n"), lambda t: cli_parse(t, "--n")):
        with pytest.raises(UserError) as e:
            parse(text)
        assert e.value.problems == [message]
    assert parse_ns(" 8, +16 ,040") == [8, 16, 40]


def test_bad_n_through_the_cli_exits_2(tmp_path: Path) -> None:
    code, _, err = invoke("gap", tmp_path / "missing.h5", "--n", "8,²")
    assert code == 2 and err.strip() == "--n: '²' is not a whole number (e.g. --n 8,16,40)"


def test_a_negative_gap_within_noise_is_listed_as_noise(tmp_path: Path) -> None:
    """A Monte Carlo gap -0.0046 +- 0.008 is "within noise" in the table; the figure cannot
    draw it (a log axis) and lists it under that same status, not "below the reference"."""
    rep = _report([0.005, -0.0046, 0.0049, -0.02], [0.01, 0.008, 0.005, 0.001])
    assert rep.rate("blue").status == (NOISE, NOISE, NOISE, BELOW)
    out = pg.draw_gap(pg.gap_data(rep), tmp_path / "m.png", rep)
    legend = [" ".join(e.split()) for e in out.legend]
    assert "Blue, not drawn (within noise, gap <= 0): N=16 (-0.0046)" in legend
    assert "Blue, not drawn (at or below the reference): N=80 (-0.02)" in legend
    assert "Blue: gap (within noise, not fitted)" in legend


def test_a_memory_error_of_the_best_response_skips_it(example2, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    game, sol = example2

    def boom(*args: object, **kwargs: object) -> None:
        raise MemoryError("Unable to allocate 9 GiB")

    monkeypatch.setattr(gapmod, "best_response", boom)
    rep = gap_study(game, sol, [8], episodes=50)
    (br,) = [r for r in rep.rows[0].results if r.opponent == "best-response"]
    assert br.value is None and br.skipped == (
        "best response (red, N1=3, N2=5): ran out of memory (Unable to allocate 9 GiB); use "
        "fewer agents or a lower --exact-up-to")  # fmt: skip
