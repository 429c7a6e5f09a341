"""The gap study (``mftg_cli.finite.gap``): Example 2 of the paper, random small games, outputs."""

from __future__ import annotations

import csv
import itertools
import math
import os
from pathlib import Path

import numpy as np
import pytest

from mftg_cli.coordinator.solution import Solution
from mftg_cli.coordinator.solver import solve
from mftg_cli.errors import UserError
from mftg_cli.finite.gap import (
    OPPONENTS,
    PAPER_RATE,
    GapReport,
    csv_rows,
    fit_slope,
    gap_study,
    parse_ns,
)
from mftg_cli.finite.strategies import StepCache
from mftg_cli.game.compile import load_game
from mftg_cli.game.compiled import CompiledGame
from mftg_cli.plots.gap import write_plot
from mftg_cli.runtime.outputs import write_csv
from tests.randgames import random_game

GAMES = Path(__file__).resolve().parent.parent / "games"
S2 = 1 / math.sqrt(2)


@pytest.fixture(scope="module")
def example2() -> tuple[CompiledGame, Solution]:
    game = load_game(GAMES / "example2.yaml")
    return game, solve(game, 100, 100)


def leak(m1: float) -> float:
    """Example 2: probability that a Red agent at y2 playing v2 at t=1 reaches y1."""
    return min(5 * ((m1 - S2) ** 2 + ((1 - m1) - (1 - S2)) ** 2), 1.0)


# --------------------------------------------------------------------------- Example 2
def test_example2_gap_rate_and_values(example2: tuple[CompiledGame, Solution]) -> None:
    # Paper, Numerical Example 2 (mu0 = [1, 0], nu0 = [0.6, 0.4]): Blue's max-min policy at
    # t=0 sends each agent to x2 with probability ~ 1 - 1/sqrt 2; Red's dominant policy (v2 at
    # y2 at t=1) is what minmax, response and the best response all play, so the three values
    # agree. N = 8, 16, 40, 80, 160 (N1 = 3, 6, 15, 30, 60): every value is exact.
    game, sol = example2
    ns = [8, 16, 40, 80, 160]
    rep = gap_study(game, sol, ns)
    assert [r.n1 for r in rep.rows] == [3, 6, 15, 30, 60]
    assert [r.n2 for r in rep.rows] == [5, 10, 25, 50, 100]
    for r in rep.rows:
        v = r.values
        assert set(v) == set(OPPONENTS["blue"])
        assert all(o.exact for o in r.results)
        assert v["best-response"] <= min(v["minmax"], v["response"]) + 1e-9
        assert v["best-response"] == pytest.approx(v["minmax"], abs=1e-9)
        assert r.opponent == "best-response" and r.stderr == 0.0
        assert r.gap == pytest.approx(r.reference - r.value)
    # N = 8: the value follows from Blue's actual t=0 policy p = pi(u1 | x1): the number M of
    # agents staying at x1 is Binomial(3, p) and the leak at t=1 is g(M/3).
    pi = StepCache(game, sol).get(0, "lower", np.array([1.0, 0.0]), np.array([0.6, 0.4]))
    p = float(pi.blue_local[0, 0])
    eg = sum(math.comb(3, m) * p**m * (1 - p) ** (3 - m) * leak(m / 3) for m in range(4))
    assert rep.rows[0].value == pytest.approx(-0.6 - 0.4 * eg, abs=1e-12)
    assert round(eg, 2) == 0.52  # the paper's 0.518, with p on the solver's grid (0.71)
    gaps = [r.gap for r in rep.rows]
    assert all(a > b for a, b in itertools.pairwise(gaps))
    slope, se = rep.slopes["blue"]
    assert slope is not None and se is not None
    assert slope <= PAPER_RATE  # about -0.95: the binomial variance decays like 1/N1
    assert rep.to_json()["slope"] == slope


def test_example2_red_side_mirror(example2: tuple[CompiledGame, Solution]) -> None:
    game, sol = example2
    rep = gap_study(game, sol, [8, 16], side="both")
    assert rep.sides == ("blue", "red")
    red = rep.side_rows("red")
    assert [r.side for r in rep.rows] == ["blue", "blue", "red", "red"]
    for r in red:
        v = r.values
        assert set(v) == set(OPPONENTS["red"])
        assert v["best-response"] >= max(v["maxmin"], v["reply"]) - 1e-9
        assert r.gap == pytest.approx(r.value - r.reference)
    # N1 = 3: Blue's best response sends 2 of 3 agents to stay (paper: leak 0.016)
    assert red[0].values["best-response"] == pytest.approx(-0.6 - 0.4 * leak(2 / 3), abs=1e-12)
    js = rep.to_json()
    assert js["slope"] == rep.slopes["blue"][0]
    assert js["red_slope"] == rep.slopes["red"][0]
    assert "red_slope_stderr" in js


def test_skips_best_response_above_limit(example2: tuple[CompiledGame, Solution]) -> None:
    game, sol = example2
    rep = gap_study(game, sol, [40], episodes=200, seed=3, exact_up_to=10)
    row = rep.rows[0]
    br = next(o for o in row.results if o.opponent == "best-response")
    assert br.value is None and br.skipped is not None and "reachable" in br.skipped
    assert all(not o.exact for o in row.results if o.value is not None)
    assert row.opponent in ("minmax", "response") and row.stderr > 0
    js = row.to_json()
    assert "best-response" not in js["values"]  # type: ignore[operator]
    assert "best-response" in js["skipped"]  # type: ignore[operator]


# --------------------------------------------------------------------------- random games
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_best_response_never_better_for_the_deployed_team(seed: int) -> None:
    # The best response optimizes over a superset of the identical opponents (minmax and
    # response for Blue's side, maxmin and reply for Red's), so it is never better for the
    # deployed team. All values exact (small N).
    game = random_game(seed, horizon=2)
    sol = solve(game, 12, 12)
    rep = gap_study(game, sol, [4, 6], side="both")
    for r in rep.rows:
        v = r.values
        assert all(o.exact for o in r.results)
        if r.side == "blue":
            assert v["best-response"] <= min(v["minmax"], v["response"]) + 1e-9
        else:
            assert v["best-response"] >= max(v["maxmin"], v["reply"]) - 1e-9


# --------------------------------------------------------------------------- pieces
def test_fit_slope() -> None:
    x = [4.0, 8.0, 16.0, 32.0]
    slope, se = fit_slope(x, [3 * v**-0.5 for v in x])
    assert slope == pytest.approx(-0.5) and se == pytest.approx(0.0, abs=1e-12)
    rng = np.random.default_rng(0)
    xs = np.array([3.0, 6, 15, 30, 60, 150, 300])
    ys = 2 * xs**-0.7 * np.exp(rng.normal(0, 0.1, xs.size))
    slope, se = fit_slope(xs, ys)
    coef, cov = np.polyfit(np.log(xs), np.log(ys), 1, cov="unscaled")
    resid = np.log(ys) - np.polyval(coef, np.log(xs))
    assert slope == pytest.approx(coef[0])
    assert se == pytest.approx(math.sqrt(cov[0, 0] * (resid @ resid) / (xs.size - 2)))
    # negative gaps count by their size; zeros are left out
    assert fit_slope([1.0, 2.0, 4.0], [-1.0, 0.0, -0.25])[0] == pytest.approx(-1.0)
    assert fit_slope([1.0, 2.0], [1.0, 0.5]) == (pytest.approx(-1.0), None)
    assert fit_slope([1.0], [1.0]) == (None, None)


def test_parse_ns() -> None:
    assert parse_ns("8,16, 40") == [8, 16, 40]
    for bad in ["", "8,x", "0", "8,8", "-4"]:
        with pytest.raises(UserError, match=r"^--n: "):
            parse_ns(bad)


def test_bad_inputs(example2: tuple[CompiledGame, Solution]) -> None:
    game, sol = example2
    with pytest.raises(UserError, match="--side"):
        gap_study(game, sol, [8], side="green")
    with pytest.raises(UserError, match="--episodes"):
        gap_study(game, sol, [8], episodes=1)
    with pytest.raises(UserError, match="--n 1"):
        gap_study(game, sol, [1])


def _report(example2: tuple[CompiledGame, Solution]) -> GapReport:
    game, sol = example2
    return gap_study(game, sol, [8, 16, 40], side="both")


@pytest.mark.slow
def test_csv_and_plot_written_atomically(
    example2: tuple[CompiledGame, Solution], tmp_path: Path
) -> None:
    rep = _report(example2)
    out = write_csv(csv_rows(rep), tmp_path / "gap.csv")
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6
    assert {"side", "n", "n1", "n2", "value", "stderr", "gap", "opponent"} <= set(rows[0])
    assert float(rows[0]["best-response"]) == pytest.approx(rep.rows[0].values["best-response"])
    png = write_plot(rep, tmp_path / "gap.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gap.csv", "gap.png"]  # no temp files
    plain = tmp_path / "plain"
    plain.write_text("x")
    assert os.stat(out).st_mode & 0o777 == os.stat(plain).st_mode & 0o777  # umask applies


def test_failed_write_leaves_nothing(
    example2: tuple[CompiledGame, Solution], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    rep = _report(example2)
    target = tmp_path / "gap.csv"
    target.write_text("old")

    def boom(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(csv, "DictWriter", boom)
    with pytest.raises(UserError, match="cannot write: disk full"):  # exit 2, one line
        write_csv(csv_rows(rep), target)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["gap.csv"]
