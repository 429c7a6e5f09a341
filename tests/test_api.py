"""The Python API (issue 9): the README's example runs as written, and the package face exports
what it documents."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mftg_cli as mftg

ROOT = Path(__file__).resolve().parent.parent


def _readme_example() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Python API") :]
    m = re.search(r"```python\n(.*?)```", section, re.S)
    assert m is not None, "README: no python block under 'Python API'"
    return m.group(1)


def test_readme_example_runs_as_written(tmp_path: Path) -> None:
    # in a copy of the project root's layout: games/ beside a results/ folder
    shutil.copytree(ROOT / "games", tmp_path / "games")
    (tmp_path / "results").mkdir()
    code = _readme_example()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
        timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    # the numbers the README's comments promise (paper, Numerical Example 1, R = 100)
    assert "(3, 101, 101) (3, 101, 101)" in r.stdout
    assert "0.529932 [0.4172 0.5828]" in r.stdout
    assert (tmp_path / "results" / "e1.h5").exists()


def test_package_face_exports_documented_names() -> None:
    for name in ("load_game", "compile_game", "solve", "write_solution", "read_solution",
                 "one_step", "evaluate", "gap_study"):  # fmt: skip
        assert name in mftg.__all__
        assert callable(getattr(mftg, name))
        assert getattr(mftg, name).__doc__
    for name in mftg.__all__:
        getattr(mftg, name)
    with pytest.raises(AttributeError):
        mftg.no_such_name  # noqa: B018


def test_api_matches_the_core(tmp_path: Path) -> None:
    from mftg_cli.coordinator.solver import one_step, solve

    game = mftg.load_game(ROOT / "games" / "example2.yaml")
    sol = mftg.solve(game, resolution=20)
    ref = solve(game, 20, 20)
    assert np.array_equal(sol.lower, ref.lower) and np.array_equal(sol.upper, ref.upper)
    out = mftg.write_solution(sol, tmp_path / "e2.h5")
    back, g2 = mftg.read_solution(out)
    assert np.array_equal(back.lower, sol.lower)
    a = mftg.one_step(g2, back, t=1, mu=[0.3, 0.7], nu=[0.5, 0.5], kind="upper")
    b = one_step(game, sol, 1, np.array([0.3, 0.7]), np.array([0.5, 0.5]), "upper")
    assert a.value == b.value and np.array_equal(a.red_target, b.red_target)
    sep = mftg.solve(game, blue_resolution=10, red_resolution=5)
    assert sep.lower.shape == (game.horizon + 1, 11, 6)


def test_api_refuses_bad_arguments_with_user_errors() -> None:
    game = mftg.load_game(ROOT / "games" / "example2.yaml")
    sol = mftg.solve(game, resolution=10)
    with pytest.raises(mftg.UserError, match="mu: expected 2 probabilities"):
        mftg.one_step(game, sol, t=0, mu=[1.0], nu=[0.5, 0.5])
    with pytest.raises(mftg.UserError, match="nu: must be >= 0 and sum to 1"):
        mftg.one_step(game, sol, t=0, mu=[1.0, 0.0], nu=[0.5, 0.6])
    with pytest.raises(mftg.UserError, match=r"t: must be in 0\.\.1"):
        mftg.one_step(game, sol, t=2, mu=[1.0, 0.0], nu=[0.5, 0.5])
    with pytest.raises(mftg.UserError, match="kind"):
        mftg.one_step(game, sol, t=0, mu=[1.0, 0.0], nu=[0.5, 0.5], kind="middle")
    with pytest.raises(mftg.UserError, match="give either n or both"):
        mftg.evaluate(game, sol, n=10, n1=3)
    with pytest.raises(mftg.UserError, match="resolution: must be at least 1"):
        mftg.solve(game, resolution=0)


def test_api_sweep_equals_the_solves_it_gathers(tmp_path: Path) -> None:
    # issue 14 through the API: two values of rho, each row's values are the one-step values of
    # a plain solve of the substituted game (Example 1 at R = 20)
    rep = mftg.sweep(ROOT / "games" / "example1.yaml", {"rho": [0.4, 0.6]}, resolution=[20],
                     output=tmp_path / "sw")  # fmt: skip
    assert [r["status"] for r in rep.rows] == ["ok", "ok"]
    for row in rep.rows:
        sol, game = mftg.read_solution(str(row["output"]))
        assert game.rho == row["values"]["rho"]  # type: ignore[index]
        assert game.blue.initial is not None and game.red.initial is not None
        low = mftg.one_step(game, sol, t=0, mu=game.blue.initial, nu=game.red.initial)
        assert low.value == row["lower_value"]
    assert (tmp_path / "sw" / "sweep.csv").exists()
