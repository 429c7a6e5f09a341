"""The Python API (issue 9): the example of docs/python-api.md runs as written, and the package
face exports what it documents."""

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
    """Every python block of the Python API page (docs/python-api.md, linked from the README),
    in order (later blocks use the names of earlier ones)."""
    text = (ROOT / "docs" / "python-api.md").read_text(encoding="utf-8")
    section = text[text.index("# Python API") :]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) >= 2, "docs/python-api.md: the python blocks of 'Python API'"
    return "\n".join(blocks)


@pytest.mark.slow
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
    out = r.stdout
    assert "<CompiledGame example1 2x2 vs 2x2, T=2>" in out
    assert "<Solution example1 R=100x100 T=2 lower/upper, policies full>" in out
    assert "(3, 101, 101) (3, 101, 101)" in out
    assert "0.529932 [0.4172 0.5828]" in out
    assert "[0.4172 0.776 ]" in out and "[ True False]" in out  # Blue's reachable set
    assert "<EvalResult callable:<lambda> vs minmax, N1=6 N2=4: mean " in out
    assert (tmp_path / "results" / "e1.h5").exists()
    assert (tmp_path / "results" / "e1-reachable.png").read_bytes()[:4] == b"\x89PNG"
    assert r.stderr == "", r.stderr  # no warning with package paths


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


@pytest.mark.slow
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


# --------------------------------------------------------------------------- issue 19, item 1
@pytest.fixture(scope="module")
def ex1() -> tuple[mftg.CompiledGame, mftg.Solution]:
    game = mftg.load_game(ROOT / "games" / "example1.yaml")
    return game, mftg.solve(game, resolution=20)


def test_reachable_set_of_example1_from_mu0(ex1: tuple[mftg.CompiledGame, mftg.Solution]) -> None:
    """Paper, "Numerical Example 1": from mu0 = [0.96, 0.04], nu0 = [0.04, 0.96] Blue's set spans
    mu(x1) in [0.4172, 0.776]. By hand: a1 = rho mu(x1) - (1-rho) nu(y1) = 0.56 and
    a2 = rho mu(x2) - (1-rho) nu(y2) = -0.36, so x1 keeps 0.5(1 + a1) = 0.78 (u1) or
    0.5(1 - 0.3 a1) = 0.416 (u2) of its mass and x2 sends 0.5(1 - a2) = 0.68 (u1) or
    0.5(1 + 0.3 a2) = 0.446 (u2) to x1: mu'(x1) in [0.96*0.416 + 0.04*0.446, 0.96*0.78 +
    0.04*0.68] = [0.4172, 0.776]. Exact arithmetic up to rounding: 1e-12."""
    game, sol = ex1
    rs = mftg.reachable_set(game, "blue", 0, [0.96, 0.04], [0.04, 0.96], sol=sol)
    assert isinstance(rs, mftg.ReachableSet) and rs.resolution == 20
    np.testing.assert_allclose(rs.vertices, [[0.4172, 0.5828], [0.776, 0.224]], atol=1e-12)
    # grid candidates: the grid points k/20 inside the segment (0.45 .. 0.75), in grid order
    np.testing.assert_allclose(rs.grid_candidates[:, 0], np.arange(9, 16) / 20, atol=1e-15)
    np.testing.assert_array_equal(rs.candidates[-2:], rs.vertices)
    assert rs.contains([0.4172, 0.5828]) and rs.contains([0.6, 0.4])
    np.testing.assert_array_equal(rs.contains([[0.41, 0.59], [0.78, 0.22], [0.7, 0.3]]),
                                  [False, False, True])  # fmt: skip
    assert not rs.contains([0.5, 0.6])  # off the simplex
    # Red's set and the max-min step agree: the reply is in Red's set, the target in Blue's
    red = mftg.reachable_set(game, "red", 0, {"x1": 0.96, "x2": 0.04}, [0.04, 0.96], sol=sol)
    step = mftg.one_step(game, sol, 0, [0.96, 0.04], [0.04, 0.96])
    assert rs.contains(step.blue_target) and red.contains(step.red_target)
    assert "ReachableSet blue t=0: 2 vertices, 7 grid candidates at R=20" in repr(rs)
    with pytest.raises(mftg.UserError, match="team: must be 'blue' or 'red'"):
        mftg.reachable_set(game, "green", 0, [0.96, 0.04], [0.04, 0.96])
    with pytest.raises(mftg.UserError, match=r"t: must be in 0\.\.1, not 2"):
        mftg.reachable_set(game, "blue", 2, [0.96, 0.04], [0.04, 0.96])


def test_three_state_reachable_set_contains_its_candidates() -> None:
    game = mftg.load_game(ROOT / "games" / "pairwise.yaml")
    rs = mftg.reachable_set(game, "blue", 0, game.blue.initial, game.red.initial, resolution=8)
    assert rs.vertices.shape[1] == 3 and rs.grid_candidates.shape[1] == 3
    assert rs.contains(rs.candidates).all()
    # the vertices' centroid is inside; a grid point that is not a candidate is outside
    assert rs.contains(rs.vertices.mean(axis=0))
    from mftg_cli.coordinator.simplex import simplex_grid

    grid = simplex_grid(3, 8)
    outside = [p for p in grid if not any(np.allclose(p, c) for c in rs.grid_candidates)]
    assert outside and not rs.contains(np.array(outside)).any()


def test_value_at_is_the_solvers_interpolation(
    ex1: tuple[mftg.CompiledGame, mftg.Solution],
) -> None:
    """At grid points value_at is the table entry itself; between them it is the bilinear
    interpolation of the four neighbours (two two-state teams: the Kuhn interpolation is linear
    on each team's segment), computed here by hand. Tolerance 1e-12: a sum of four products of
    numbers in [0, 1] in another order."""
    game, sol = ex1
    R = 20
    for t in range(game.horizon + 1):
        for i in (0, 7, 20):
            for j in (0, 13, 20):
                mu, nu = [i / R, 1 - i / R], [j / R, 1 - j / R]
                for kind, table in (("lower", sol.lower), ("upper", sol.upper)):
                    assert mftg.value_at(sol, t, mu, nu, kind) == table[t][i, j]
    # grid index i is mu(x1) = i/R (README: the grid lists mu(x1) = 0, 1/R, ..., 1)
    np.testing.assert_array_equal(sol.grid_blue[7], [7 / R, 1 - 7 / R])
    a, b = 0.3, 0.25  # weights toward the next grid point
    x, y = (7 + a) / R, (13 + b) / R
    lo = sol.lower[0]
    ref = ((1 - a) * (1 - b) * lo[7, 13] + a * (1 - b) * lo[8, 13]
           + (1 - a) * b * lo[7, 14] + a * b * lo[8, 14])  # fmt: skip
    got = mftg.value_at(sol, 0, [x, 1 - x], {"y1": y, "y2": 1 - y})
    assert got == pytest.approx(ref, abs=1e-12)
    with pytest.raises(mftg.UserError, match=r"t: must be in 0\.\.2, not 3"):
        mftg.value_at(sol, 3, [0.5, 0.5], [0.5, 0.5])
    with pytest.raises(mftg.UserError, match="kind"):
        mftg.value_at(sol, 0, [0.5, 0.5], [0.5, 0.5], kind="both")


@pytest.mark.parametrize("what,options", [
    ("values", {"t": [0, 2]}), ("values", {"slice": ("x1", 0.5)}),
    ("reachable", {"t": 1, "mu": [0.5, 0.5]}), ("trajectory", {}), ("gap", {"n": [4, 8]}),
])  # fmt: skip
def test_plot_returns_a_figure_for_every_kind(
    ex1: tuple[mftg.CompiledGame, mftg.Solution], what: str, options: dict[str, object],
    tmp_path: Path,
) -> None:  # fmt: skip
    from matplotlib.figure import Figure

    _, sol = ex1
    fig = mftg.plot(sol, what, **options)
    assert isinstance(fig, Figure) and fig.axes
    data = fig.mftg_data
    assert isinstance(data, mftg.FigureData) and data.what == what and data.panels
    assert data.arrays() and all(isinstance(v, np.ndarray) for v in data.arrays().values())
    if what == "values":  # the arrays behind the heat maps are the tables themselves
        for p in data.panels:
            if p.kind in ("lower", "value"):
                np.testing.assert_array_equal(p.arrays["z"], sol.lower[p.t])
    same = mftg.plot_data(sol, what, **options)
    assert [p.title for p in same.panels] == [p.title for p in data.panels]
    if what == "trajectory":  # output= saves it too (one format here; every format: test_plots)
        out = mftg.plot(sol, what, output=tmp_path / f"{what}.svg", **options).mftg_data.file
        assert out == tmp_path / f"{what}.svg" and b"<svg" in out.read_bytes()[:1000]


def test_plot_takes_a_results_path_and_refuses_unused_options(
    ex1: tuple[mftg.CompiledGame, mftg.Solution], tmp_path: Path
) -> None:
    _, sol = ex1
    path = mftg.write_solution(sol, tmp_path / "e1.h5")
    data = mftg.plot_data(path, "values", t=0)
    np.testing.assert_array_equal(data.panel("upper", 0).arrays["z"], sol.upper[0])
    with pytest.raises(mftg.UserError, match=r"^surface: not used by trajectory"):
        mftg.plot(sol, "trajectory", surface=True)
    with pytest.raises(mftg.UserError, match=r"^t: expected a whole number in 0\.\.2, not 1\.5"):
        mftg.plot(sol, "values", t=1.5)
    with pytest.raises(mftg.UserError, match=r"^what: 'heat' is not a figure"):
        mftg.plot(sol, "heat")


def _policy_file(tmp_path: Path) -> Path:
    path = tmp_path / "blue.yaml"
    path.write_text("x1: {u1: 0.3, u2: 0.7}\nx2: u2\n", encoding="utf-8")
    return path


def test_policies_as_mappings_and_callables(
    ex1: tuple[mftg.CompiledGame, mftg.Solution], tmp_path: Path
) -> None:
    """A mapping is what a policy file holds, a callable is evaluated at every empirical pair:
    both give the file's numbers exactly (exact mode, no sampling)."""
    game, sol = ex1
    args = {"n1": 3, "n2": 2, "exact": True}
    ref = mftg.evaluate(game, sol, blue=f"policy:{_policy_file(tmp_path)}", **args)
    as_map = mftg.evaluate(game, sol, blue={"x1": {"u1": 0.3, "u2": 0.7}, "x2": "u2"}, **args)
    per_t = mftg.evaluate(game, sol, blue={0: {"x1": {"u1": 0.3, "u2": 0.7}, "x2": "u2"},
                                           "default": {"x1": {"u1": 0.3, "u2": 0.7}, "x2": "u2"}},
                          **args)  # fmt: skip
    calls: list[int] = []

    def policy(t: int, mu: np.ndarray, nu: np.ndarray) -> dict[str, object]:
        calls.append(t)
        return {"x1": {"u1": 0.3, "u2": 0.7}, "x2": "u2"}

    as_fn = mftg.evaluate(game, sol, blue=policy, **args)
    as_array = mftg.evaluate(game, sol, blue=lambda t, mu, nu: [[0.3, 0.7], [0.0, 1.0]], **args)
    assert ref.mean == as_map.mean == per_t.mean == pytest.approx(as_fn.mean, abs=1e-15)
    assert as_array.mean == pytest.approx(ref.mean, abs=1e-15) and calls


@pytest.mark.parametrize("blue,message", [
    ({"x1": {"u1": 0.5}, "x2": "u1"}, "blue: x1: probabilities sum to 0.5, not 1"),
    ({"x1": "u9", "x2": "u1"}, "blue: x1.u9: not a blue action"),
    (42, "blue: expected a strategy name"),
    (lambda t, mu, nu: {"x1": "u1"}, "blue (t=0, mu=[1.0, 0.0]): x2: missing"),
    (lambda t, mu, nu: None, "blue (t=0, mu=[1.0, 0.0]): the callable returned NoneType None"),
])  # fmt: skip
def test_bad_policies_are_one_line_user_errors(
    ex1: tuple[mftg.CompiledGame, mftg.Solution], blue: object, message: str
) -> None:
    game, sol = ex1
    with pytest.raises(mftg.UserError) as e:
        mftg.evaluate(game, sol, n1=3, n2=2, exact=True, blue=blue)
    assert len(e.value.problems) == 1 and e.value.problems[0].startswith(message), e.value


def test_gap_study_reference_finite(ex1: tuple[mftg.CompiledGame, mftg.Solution]) -> None:
    game, sol = ex1
    rep = mftg.gap_study(game, sol, [8, 16], reference="finite")
    assert [r.reference_kind for r in rep.rows] == ["finite", "finite"]
    with pytest.raises(mftg.UserError, match="reference: must be 'coordinator' or 'finite'"):
        mftg.gap_study(game, sol, [8], reference="paper")


def test_gap_study_of_a_users_callable() -> None:
    # issue 29 item 1: gap takes a user's callable as it takes a solution. References: the
    # callable's certificate (mftg.certify, the rows' reference) and mftg.evaluate's exact
    # expectation against the exact best response (another path than the study's own).
    # Example 1 at solver.resolution 60 instead of 500: the certificates' grid DP is the cost
    text = (Path(__file__).resolve().parents[1] / "games" / "example1.yaml").read_text()
    assert "resolution: 500" in text
    game = mftg.compile_game(text.replace("resolution: 500", "resolution: 60"))

    def tilted(t: int, mu: np.ndarray, nu: np.ndarray) -> np.ndarray:  # a feedback strategy
        p = 0.25 + 0.5 * float(mu[0])
        return np.array([[p, 1 - p], [1 - p, p]])

    rep = mftg.gap_study(game, tilted, [4, 8], side="blue")
    cert = mftg.certify(game, tilted, "blue")
    assert cert.exact
    for row in rep.rows:
        assert row.reference_kind == "certificate"
        assert row.reference == pytest.approx(cert.guaranteed, abs=1e-12)
        assert [r.opponent for r in row.results] == ["best-response"]
        ref = mftg.evaluate(game, None, n1=row.n1, n2=row.n2, blue=tilted, red="best-response",
                            exact=True)  # fmt: skip
        assert row.value == pytest.approx(ref.mean, abs=1e-12)
        assert row.gap == pytest.approx(cert.guaranteed - ref.mean, abs=1e-12)
    # both teams' strategies: each meets the other's and the best response
    both = mftg.gap_study(game, {"blue": tilted, "red": "uniform"}, [4], side="both")
    assert {r.side for r in both.rows} == {"blue", "red"}
    for row in both.rows:
        assert len(row.results) == 2 and row.results[1].opponent == "best-response"
    with pytest.raises(mftg.UserError, match="side: 'both' needs a strategy per team"):
        mftg.gap_study(game, tilted, [4], side="both")


def test_reprs_are_short_and_classes_document_their_fields(
    ex1: tuple[mftg.CompiledGame, mftg.Solution], tmp_path: Path
) -> None:
    import dataclasses

    game, sol = ex1
    assert repr(game) == "<CompiledGame example1 2x2 vs 2x2, T=2>"
    assert repr(sol) == "<Solution example1 R=20x20 T=2 lower/upper, policies full>"
    back, _ = mftg.read_solution(mftg.write_solution(sol, tmp_path / "s.h5"))
    assert repr(back) == repr(sol)
    objects = [game, game.blue, sol, mftg.one_step(game, sol, 0, [0.5, 0.5], [0.5, 0.5]),
               mftg.evaluate(game, sol, n=5, exact=True), mftg.finite_value(game, n=5),
               mftg.gap_study(game, sol, [4, 8]),
               mftg.reachable_set(game, "red", 0, [0.5, 0.5], [0.5, 0.5], sol=sol),
               mftg.plot_data(sol, "trajectory")]  # fmt: skip
    for obj in objects:
        assert len(repr(obj)) < 200, (type(obj), repr(obj)[:300])
    for name in mftg.__all__:
        cls = getattr(mftg, name)
        if not isinstance(cls, type):
            continue
        doc = cls.__doc__ or ""
        assert doc and "see the module docstring" not in doc and "see docs/" not in doc, name
        if dataclasses.is_dataclass(cls):
            for f in dataclasses.fields(cls):
                if f.name not in ("cache", "info"):
                    assert f"``{f.name}" in doc or f"``{f.name}``" in doc, (name, f.name)
