"""The Python API under misuse (issue 20, items 1 and 5): a solution paired with another game,
non-integers where whole numbers are meant, and arguments of the wrong type are each one
``UserError`` line naming the argument, never numbers from the wrong source, a silent
truncation or an internal error."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import mftg_cli as mftg

ROOT = Path(__file__).resolve().parent.parent
GAMES = ROOT / "games"


@pytest.fixture(scope="module")
def solved() -> dict[str, tuple[mftg.CompiledGame, mftg.Solution]]:
    out = {}
    for name, r in (("example1", 10), ("example2", 10), ("pairwise", 2)):
        game = mftg.load_game(GAMES / f"{name}.yaml")
        out[name] = (game, mftg.solve(game, resolution=r))
    return out


def _one_line(call: Callable[[], object], start: str) -> str:
    with pytest.raises(mftg.UserError) as e:
        call()
    assert len(e.value.problems) == 1, e.value.problems
    line = e.value.problems[0]
    assert "\n" not in line and line.startswith(start), line
    return line


def test_a_solution_is_refused_with_another_game(
    solved: dict[str, tuple[mftg.CompiledGame, mftg.Solution]], tmp_path: Path
) -> None:
    """Example 2's game on Example 1's solution: same shapes (two two-state teams, T = 2), so
    only the embedded text's sha256 tells them apart; each call names the mismatch."""
    g1, s1 = solved["example1"]
    g2, _ = solved["example2"]
    mu, nu = [0.5, 0.5], [0.5, 0.5]
    calls = {
        "one_step": lambda: mftg.one_step(g2, s1, 0, mu, nu),
        "evaluate": lambda: mftg.evaluate(g2, s1, n=4, exact=True),
        "gap_study": lambda: mftg.gap_study(g2, s1, [4]),
        "trajectory": lambda: mftg.trajectory(g2, s1),
        "reachable_set": lambda: mftg.reachable_set(g2, "blue", 0, mu, nu, sol=s1),
        "write_solution": lambda: mftg.write_solution(s1, tmp_path / "x.h5", game=g2),
    }
    for name, call in calls.items():
        line = _one_line(call, "sol: was not solved from game 'example2'")
        assert "another game text" in line, (name, line)
    assert list(tmp_path.iterdir()) == []  # nothing written under another game's name
    # the right pairs work, also a game compiled again from the same text (equal hash)
    again = mftg.compile_game(g1.source_text)
    assert mftg.one_step(again, s1, 0, mu, nu).value == mftg.one_step(g1, s1, 0, mu, nu).value
    out = mftg.write_solution(s1, tmp_path / "ok.h5", game=again)
    back, game = mftg.read_solution(out)
    assert game.name == "example1" and np.array_equal(back.lower, s1.lower)


def test_a_three_state_game_on_a_two_state_solution(
    solved: dict[str, tuple[mftg.CompiledGame, mftg.Solution]],
) -> None:
    g3, _ = solved["pairwise"]
    _, s1 = solved["example1"]
    _one_line(lambda: mftg.trajectory(g3, s1), "sol: was not solved from game 'pairwise'")
    # two games built in Python (no text): the shapes are still compared
    from tests.randgames import random_game

    a = random_game(1, nx=2, nu_=2, ny=2, nv=2, horizon=2)
    b = random_game(2, nx=3, nu_=2, ny=2, nv=2, horizon=2)
    sol = mftg.solve(a, resolution=4)
    line = _one_line(lambda: mftg.one_step(b, sol, 0, [1, 0, 0], [1, 0]), "sol: was not solved")
    assert "2 Blue and 2 Red states, T = 2" in line
    assert mftg.one_step(a, sol, 0, [1, 0], [1, 0]).value == pytest.approx(
        float(sol.lower[0][-1, -1]), abs=1e-9
    )  # a grid point: the table's own value


@pytest.mark.parametrize("call,start", [
    (lambda g, s: mftg.evaluate(g, s, n=2.5), "n: expected a whole number, not 2.5"),
    (lambda g, s: mftg.evaluate(g, s, n1=3, n2=2.5), "n2: expected a whole number, not 2.5"),
    (lambda g, s: mftg.evaluate(g, s, n=10, episodes=2.5),
     "episodes: expected a whole number, not 2.5"),
    (lambda g, s: mftg.one_step(g, s, 1.5, [0.5, 0.5], [0.5, 0.5]),
     "t: expected a whole number in 0..1, not 1.5"),
    (lambda g, s: mftg.value_at(s, 0.5, [0.5, 0.5], [0.5, 0.5]),
     "t: expected a whole number in 0..2, not 0.5"),
    (lambda g, s: mftg.solve(g, resolution=2.5), "resolution: expected a whole number, not 2.5"),
    (lambda g, s: mftg.solve(g, blue_resolution=True), "blue_resolution: expected a whole number"),
    (lambda g, s: mftg.finite_value(g, n=7.5), "n: expected a whole number, not 7.5"),
    (lambda g, s: mftg.gap_study(g, s, [8, 16.5]), "ns: expected a whole number, not 16.5"),
    (lambda g, s: mftg.sweep(GAMES / "example1.yaml", {"rho": [0.4]}, resolution=[2.5]),
     "resolution: expected a whole number, not 2.5"),
])  # fmt: skip
def test_non_integers_are_refused_not_truncated(
    solved: dict[str, tuple[mftg.CompiledGame, mftg.Solution]],
    call: Callable[[mftg.CompiledGame, mftg.Solution], object],
    start: str,
) -> None:
    game, sol = solved["example1"]
    _one_line(lambda: call(game, sol), start)


def test_whole_floats_are_whole_numbers(
    solved: dict[str, tuple[mftg.CompiledGame, mftg.Solution]],
) -> None:
    game, sol = solved["example1"]
    a = mftg.evaluate(game, sol, n=10.0, exact=True)
    b = mftg.evaluate(game, sol, n=np.int64(10), exact=True)
    assert a.mean == b.mean and (a.n1, a.n2) == (6, 4)
    assert mftg.one_step(game, sol, 1.0, [0.5, 0.5], [0.5, 0.5]).value == mftg.one_step(
        game, sol, 1, [0.5, 0.5], [0.5, 0.5]
    ).value


@pytest.mark.parametrize("call,start", [
    (lambda g, s, h5: mftg.load_game(None), "path: expected the path of a game file"),
    (lambda g, s, h5: mftg.gap_study(g, s, ns="8,16"), "ns: expected a list of whole numbers"),
    (lambda g, s, h5: mftg.solve(g, max_memory="1G"), "max_memory: expected a number of bytes"),
    (lambda g, s, h5: mftg.solve(g, max_memory=-1), "max_memory: must be a positive number"),
    (lambda g, s, h5: mftg.sweep(GAMES / "example1.yaml", values=[0.4, 0.6]),
     "values: expected a mapping"),
    (lambda g, s, h5: mftg.sweep(GAMES / "example1.yaml", values={"rho": 0.4}),
     "values['rho']: expected a list of numbers"),
    (lambda g, s, h5: mftg.one_step(None, s, 0, [0.5, 0.5], [0.5, 0.5]),
     "game: expected a CompiledGame"),
    (lambda g, s, h5: mftg.one_step(g, "results.h5", 0, [0.5, 0.5], [0.5, 0.5]),
     "sol: expected a Solution"),
    (lambda g, s, h5: mftg.one_step(g, s, 0, "x1=1", [0.5, 0.5]), "mu: expected 2 probabilities"),
    (lambda g, s, h5: mftg.one_step(g, s, 0, {"x9": 1}, [0.5, 0.5]), "mu: 'x9' is not a blue"),
    (lambda g, s, h5: mftg.evaluate(g, s, n=4, exact="yes"), "exact: expected True or False"),
    (lambda g, s, h5: mftg.evaluate(g, s, n=4, seed=-1), "seed: must be at least 0"),
    (lambda g, s, h5: mftg.write_solution(s, None), "path: expected a path"),
])  # fmt: skip
def test_wrong_types_are_one_line_user_errors(
    solved: dict[str, tuple[mftg.CompiledGame, mftg.Solution]],
    call: Callable[..., object],
    start: str,
    tmp_path: Path,
) -> None:
    game, sol = solved["example1"]
    _one_line(lambda: call(game, sol, tmp_path), start)


def test_a_results_path_is_a_game_where_a_game_is_meant(
    solved: dict[str, tuple[mftg.CompiledGame, mftg.Solution]], tmp_path: Path
) -> None:
    """``finite_value(path)`` with a results file reads the game it embeds, as ``mftg finite
    RESULT.h5`` does (it was an internal error)."""
    game, sol = solved["example2"]
    h5 = mftg.write_solution(sol, tmp_path / "e2.h5")
    a, b = mftg.finite_value(h5, n1=3, n2=5), mftg.finite_value(game, n1=3, n2=5)
    assert (a.pure_lower, a.value, a.pure_upper) == (b.pure_lower, b.value, b.pure_upper)
    # Example 2 at N1 = 3, N2 = 5 (README, `mftg finite`): all three are -0.606542
    assert a.value == pytest.approx(-0.606542, abs=5e-7)
    _one_line(lambda: mftg.finite_value(tmp_path / "missing.yaml", n=4), f"{tmp_path}")
