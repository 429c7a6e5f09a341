"""Learned coordination strategies (issue 29, items 2 and 4): ``mftg learn`` trains both teams'
networks by robust policy optimization, and their certificates judge them.

References, each independent of the training code:

- the grid's values (``mftg solve``, the paper's dynamic program over reachable sets): no Blue
  strategy can guarantee more than the lower value ``J_lower`` (max-min) and no Red strategy
  less than the upper value, so an exact certificate of a learned strategy must lie on the safe
  side of them up to the stated interpolation errors of both; how close it comes is the quality
  target of the issue (example 1: Blue >= 0.5279 with the lower value 0.529925 at R = 500,
  Red <= 0.5395 with the upper value 0.538529; the paper's Numerical Example 1, Section 6);
- constrained rock-paper-scissors' closed-form value 1/3 (games/rps.yaml's comment);
- a brute-force best response written in tests/test_certify.py (open-loop local-policy sequences
  on a lattice and at random through the plain dynamics): every one is a response the opponent
  can play, so none may beat a certificate by more than its stated error.

Every test here trains (JAX compiles the training step first, 20-40 s each): all are ``slow``.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

import mftg_cli as mftg
from mftg_cli.coordinator.solver import one_step, solve
from mftg_cli.finite.strategies import learned_strategy, make_strategy
from mftg_cli.game.compile import load_game
from mftg_cli.game.compiled import CompiledGame
from mftg_cli.learned.solution import LearnedSolution
from tests.test_certify import _brute_force, _rollout

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
GAMES = ROOT / "games"


def _reward_range(game: CompiledGame) -> float:
    """The return's range, the scale the issue's 1% and 2% are relative to
    (:func:`mftg_cli.certificates.dynamics.return_range`: the stage reward's range over pure and
    random pairs at every t, times the rewards summed), as bench/bench_learn.py reads it."""
    from mftg_cli.certificates.dynamics import return_range

    return return_range(game)


@pytest.fixture(scope="module")
def e1() -> tuple[CompiledGame, LearnedSolution]:
    g = load_game(GAMES / "example1.yaml")
    return g, mftg.learn(g, seed=0)


def test_example1_meets_the_targets(e1: tuple[CompiledGame, LearnedSolution]) -> None:
    _g, sol = e1
    c = sol.certificates
    blue, red = c["blue"], c["red"]
    assert blue["exact"] and red["exact"]  # two states per team: the grid fits
    # the certificates are feedback-strategy checks: the grid DP's best response may steer to
    # any pair reachable from the initial one, and the strategy must be good there too
    # the targets (the paper's Numerical Example 1: lower 0.529925, upper 0.538529 at
    # R = 500); uniform strategies would concede 0.5409 (Red) and secure 0.4736 (Blue)
    assert blue["guaranteed"] >= 0.5279
    assert red["guaranteed"] <= 0.5395
    # honesty against the grid's values at R = 500 (interpolation error there ~1e-6; the
    # certificates' own errors are stated): Blue cannot beat the max-min, Red the min-max
    assert blue["bound"] <= 0.529925 + 1e-5
    assert red["bound"] >= 0.538529 - 1e-5
    assert c["exploitability"] == pytest.approx(red["guaranteed"] - blue["guaranteed"])


def test_no_brute_force_response_beats_the_learned_certificates(
    e1: tuple[CompiledGame, LearnedSolution],
) -> None:
    g, sol = e1
    for side in ("blue", "red"):
        cert = sol.certificates[side]
        s = learned_strategy(sol, side)
        best = _brute_force(g, s, side, levels=5, samples=4000)
        err = cert["interpolation_error"] + 1e-9  # the certificate's stated error, and rounding
        if side == "blue":  # Red's best brute-force reply concedes at least the guarantee
            assert best >= cert["guaranteed"] - err
        else:
            assert best <= cert["guaranteed"] + err


def test_the_same_seed_gives_the_same_file(tmp_path: Path) -> None:
    g = load_game(GAMES / "rps.yaml")
    a, b, c = (mftg.learn(g, seed=s, iterations=3, certify=False) for s in (5, 5, 6))
    for side in ("blue", "red"):
        for name, w in a.params[side].items():
            assert np.array_equal(w, b.params[side][name]), (side, name)
        assert not np.array_equal(a.params[side]["W1"], c.params[side]["W1"])
    # the files agree in every dataset and attribute but the recorded wall-clock times
    paths = [mftg.write_solution(s, tmp_path / f"{i}.h5", g) for i, s in enumerate((a, b))]
    contents = []
    for p in paths:
        got: dict[str, object] = {}
        with h5py.File(p, "r") as f:
            def visit(name: str, obj: object, got: dict[str, object] = got) -> None:
                if isinstance(obj, h5py.Dataset):
                    v = obj[()]
                    if name.endswith("curve"):
                        v = np.delete(v, 1, axis=1)  # column 1: seconds since the start
                    got[name] = v.tolist() if isinstance(v, np.ndarray) else v
                attrs = getattr(obj, "attrs", {})
                got[name + "@"] = {k: str(attrs[k]) for k in attrs if "seconds" not in k
                                   and k not in ("created", "time")}  # fmt: skip
            f.visititems(visit)
            got["@"] = {k: str(f.attrs[k]) for k in f.attrs if "seconds" not in k
                        and k not in ("created", "time")}  # fmt: skip
        contents.append(got)
    assert contents[0] == contents[1]


def test_rps_learned_certificates_reach_the_closed_form() -> None:
    # games/rps.yaml: value 1/3 from the initial pair (its comment derives it); at R = 30 the
    # grid is exact there (divisible by 3), so the certificates are exact and honest to 1e-9
    g = load_game(GAMES / "rps.yaml")
    sol = mftg.learn(g, seed=0)
    blue, red = sol.certificates["blue"], sol.certificates["red"]
    assert blue["exact"] and red["exact"]
    assert blue["guaranteed"] <= 1 / 3 + blue["interpolation_error"] + 1e-9
    assert red["guaranteed"] >= 1 / 3 - red["interpolation_error"] - 1e-9
    # quality: within 0.2% of the reward range 1 (measured: 0.333273 and 0.333737)
    assert blue["guaranteed"] >= 1 / 3 - 2e-3
    assert red["guaranteed"] <= 1 / 3 + 2e-3


def test_three_state_coupled_within_one_percent_of_the_grid() -> None:
    g = load_game(ROOT / "bench" / "games" / "three_state_coupled.yaml")
    grid = solve(g, 40, 40)
    mu0, nu0 = g.blue.initial, g.red.initial
    lower = one_step(g, grid, 0, mu0, nu0, "lower").value
    upper = one_step(g, grid, 0, mu0, nu0, "upper").value
    sol = mftg.learn(g, seed=0)
    rr = _reward_range(g)
    blue, red = sol.certificates["blue"], sol.certificates["red"]
    assert blue["exact"] and red["exact"]
    assert abs(blue["guaranteed"] - lower) <= 0.01 * rr, (blue["guaranteed"], lower, rr)
    assert abs(red["guaranteed"] - upper) <= 0.01 * rr, (red["guaranteed"], upper, rr)


@pytest.mark.parametrize("name", ["example1_discounted.yaml", "two_kinds.yaml"])
def test_discounted_and_sub_population_games_learn(name: str) -> None:
    # every kind of game the format accepts: a short training must already beat uniform play
    # by the exact certificates, and stay on the safe side of the grid's values
    g = load_game(GAMES / name)
    sol = mftg.learn(g, seed=1, iterations=40)
    assert sol.stationary == (g.horizon is None)
    for side in ("blue", "red"):
        cert = sol.certificates[side]
        assert cert["exact"], side
        uni = mftg.certify(g, make_strategy("uniform", side, g, None), side, check=False)
        if side == "blue":
            assert cert["guaranteed"] > uni.guaranteed
        else:
            assert cert["guaranteed"] < uni.guaranteed


def test_the_battlefield_learns_and_is_certified_by_search_and_in_the_finite_game() -> None:
    # 8 states per team: past the grid, so the certificate is the search's bound (exact:
    # false); a short training (the full run is make bench's row) already beats uniform Blue's
    # bound, and the finite game's exact best response at small N is computed for it
    g = load_game(GAMES / "battlefield.yaml")
    sol = mftg.learn(g, seed=0, iterations=10, certify=False)
    s = learned_strategy(sol, "blue")
    c = mftg.certify(g, s, "blue", starts=2, iterations=10, seed=0, n1=2, n2=2)
    assert not c.exact and c.method.startswith("search")
    # the search's bound is a response Red can play: at most the value against uniform Red
    uni = np.broadcast_to(g.red.uniform_local(), (1, g.horizon, 8, 3)).copy()
    mu0, nu0 = np.asarray(g.blue.initial), np.asarray(g.red.initial)
    assert c.guaranteed <= float(_rollout(g, s, "blue", uni, mu0, nu0)[0]) + 1e-12
    # the finite game's certificate is the exact best response over counts: the rollouts'
    # exact expectation against it (another code path) agrees
    assert c.finite is not None and c.finite.exact
    ref = mftg.evaluate(g, sol, n1=2, n2=2, blue="learned", red="best-response", exact=True)
    assert c.finite.guaranteed == pytest.approx(ref.mean, abs=1e-12)
    # no strategy secures more than the finite game's value, 0 at N1 = N2 in closed form (the
    # game file derives it; tests/test_certify.py checks the gathering strategies reach it)
    assert c.finite.guaranteed <= 1e-12


def test_sweep_learns_each_variant_and_its_rows_are_the_files_certificates(
    tmp_path: Path,
) -> None:
    """``mftg sweep --learn``: each variant learned into its own file; each row's guarantees are
    that file's strategies certified again here through the API (``mftg.certify``, a second
    computation of the same exact grid best response); a second run reads them back."""
    import csv

    from tests.conftest import invoke

    out = tmp_path / "sw"
    args = ("sweep", GAMES / "example1.yaml", "--learn", "--iterations", 3, "--set",
            "rho=0.4,0.6", "-o", out, "--plot", tmp_path / "sw.png")  # fmt: skip
    code, _, err = invoke(*args)
    assert code == 0, err
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [r["rho"] for r in rows] == ["0.4", "0.6"] and all(r["status"] == "ok" for r in rows)
    for r in rows:
        sol, game = mftg.read_solution(Path(r["output"]))
        assert isinstance(sol, LearnedSolution)
        for side in ("blue", "red"):
            again = mftg.certify(game, "learned", side, solution=sol)  # type: ignore[operator]
            assert r[f"{side}_exact"] == "True" and again.exact
            assert float(r[f"{side}_guaranteed"]) == pytest.approx(again.guaranteed, abs=1e-12)
        assert float(r["exploitability"]) == pytest.approx(
            float(r["red_guaranteed"]) - float(r["blue_guaranteed"]), abs=1e-12)
        assert r["lower_value"] == "" and r["upper_value"] == ""  # not the grid's values
    assert (tmp_path / "sw.png").stat().st_size > 0
    code, _, err = invoke(*args)  # current: read back, not learned again
    assert code == 0, err
    again_rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [r["status"] for r in again_rows] == ["skipped", "skipped"]
    assert [r["blue_guaranteed"] for r in again_rows] == [r["blue_guaranteed"] for r in rows]
