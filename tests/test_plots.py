"""Figures (mftg_cli.plots, `mftg plot`): every plot function returns the arrays it drew, and
these are checked against the results they come from — the heat maps are the stored tables, the
marked values are ``one_step``'s, the segment ends and polygons are the reachable sets computed
here again from the pure local policies' images, the trajectories are ``trajectory()``'s. The
files are checked to be real images of the requested format and size and not blank, and bad
requests to exit 2 with one line and leave no file.

Games: the paper's Examples 1 and 2 (games/), at low resolutions so the suite stays fast, the
shipped three-state game ``pairwise``, random small games (tests/randgames.py) and the
four-state benchmark game.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from mftg_cli.coordinator.simplex import simplex_grid
from mftg_cli.coordinator.solution import Solution
from mftg_cli.coordinator.solver import one_step, solve, trajectory
from mftg_cli.finite.gap import GapReport, GapRow
from mftg_cli.game.compile import load_game
from mftg_cli.game.compiled import CompiledGame
from mftg_cli.plots import gap as pg
from mftg_cli.plots import reachable as pr
from mftg_cli.plots import trajectory as ptr
from mftg_cli.plots import values as pv
from mftg_cli.runtime.results_file import write_solution
from tests.conftest import invoke, invoke_json
from tests.randgames import random_game

ROOT = Path(__file__).resolve().parents[1]
GAMES = ROOT / "games"

#: values are compared to what they are drawn from: equal arrays, or one interpolation apart
#: (1e-12: sums of two or four products of numbers below 10 in another order)
TOL = 1e-12


def _solved(path: Path, r: int) -> tuple[CompiledGame, Solution]:
    game = load_game(path)
    return game, solve(game, r, r)


@pytest.fixture(scope="module")
def ex1() -> tuple[CompiledGame, Solution]:
    return _solved(GAMES / "example1.yaml", 50)


@pytest.fixture(scope="module")
def ex2() -> tuple[CompiledGame, Solution]:
    return _solved(GAMES / "example2.yaml", 40)


@pytest.fixture(scope="module")
def pairwise() -> tuple[CompiledGame, Solution]:
    return _solved(GAMES / "pairwise.yaml", 8)


@pytest.fixture(scope="module")
def files(
    tmp_path_factory: pytest.TempPathFactory,
    ex1: tuple[CompiledGame, Solution],
    pairwise: tuple[CompiledGame, Solution],
) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("plots")
    out = {}
    for name, (game, sol) in (("ex1", ex1), ("pairwise", pairwise)):
        out[name] = write_solution(sol, game, d / f"{name}.h5")
    four = load_game(ROOT / "bench" / "games" / "four_state_independent.yaml")
    out["four"] = write_solution(solve(four, 2, 2), four, d / "four.h5")
    return out


# ----------------------------------------------------------------------------- values
def test_heatmaps_are_the_tables_and_marks_are_one_step(ex1: tuple[CompiledGame, Solution]) -> None:
    game, sol = ex1
    fig = pv.values_data(game, sol)
    mu0, nu0 = np.asarray(game.blue.initial), np.asarray(game.red.initial)
    # Example 1 (paper, "Numerical Example 1"): no saddle point at t = 0, a value at t = 1, 2
    assert [(p.kind, p.t) for p in fig.panels] == [
        ("lower", 0), ("upper", 0), ("difference", 0), ("value", 1), ("value", 2)
    ]  # fmt: skip
    for p in fig.panels:
        assert p.t is not None
        np.testing.assert_array_equal(p.arrays["x"], sol.grid_blue[:, 0])
        np.testing.assert_array_equal(p.arrays["y"], sol.grid_red[:, 0])
        ref = {"lower": sol.lower, "upper": sol.upper, "value": sol.lower}
        if p.kind == "difference":
            np.testing.assert_array_equal(p.arrays["z"], sol.upper[p.t] - sol.lower[p.t])
        else:
            np.testing.assert_array_equal(p.arrays["z"], ref[p.kind][p.t])
        if p.kind == "value":
            assert np.max(np.abs(sol.upper[p.t] - sol.lower[p.t])) <= pv.DIFF_TOL
    lo = one_step(game, sol, 0, mu0, nu0, "lower").value
    up = one_step(game, sol, 0, mu0, nu0, "upper").value
    (m_lo,), (m_up,) = fig.panel("lower", 0).marks, fig.panel("upper", 0).marks
    assert (m_lo.value, m_up.value) == (lo, up)
    assert m_lo.mu == mu0.tolist() and m_lo.nu == nu0.tolist()
    assert fig.panel("difference", 0).marks[0].value == pytest.approx(up - lo, abs=TOL)
    assert up - lo > 1e-3  # the gap the paper reports (0.5384 - 0.5298) survives at R = 50


def test_time_selection(ex1: tuple[CompiledGame, Solution]) -> None:
    game, sol = ex1
    fig = pv.values_data(game, sol, ts=[2, 1])
    assert [(p.kind, p.t) for p in fig.panels] == [("value", 2), ("value", 1)]
    assert all(not p.marks for p in fig.panels)  # the initial pair is marked at t = 0 only


def test_slice_is_the_table_along_the_line(ex2: tuple[CompiledGame, Solution]) -> None:
    """Example 2's middle panel: the value along mu_1(x^1) = 1/sqrt 2. Reference: numpy's
    linear interpolation of every column of the table (the solver's interpolation for two
    states is linear between neighbouring grid points)."""
    game, sol = ex2
    level = 1 / np.sqrt(2)
    fig = pv.values_data(game, sol, slice_=pv.parse_slice(f"x1={level}", game))
    p = fig.panel("slice")
    x = sol.grid_blue[:, 0]
    np.testing.assert_array_equal(p.arrays["coord"], sol.grid_red[:, 0])
    for t in range(game.horizon + 1):
        ref = np.array([np.interp(level, x, sol.lower[t][:, j]) for j in range(x.size)])
        np.testing.assert_allclose(p.arrays[f"lower_t{t}"], ref, rtol=0, atol=TOL)
    # the same line given by the other state (x2 = 1 - 1/sqrt 2), and a line of Red's
    other = pv.values_data(game, sol, slice_=pv.parse_slice(f"x2={1 - level}", game))
    np.testing.assert_allclose(other.panel("slice").arrays["lower_t1"],
                               p.arrays["lower_t1"], atol=1e-9)  # fmt: skip
    red = pv.values_data(game, sol, slice_=pv.parse_slice("y1=0.5", game)).panel("slice")
    j = int(np.flatnonzero(np.isclose(sol.grid_red[:, 0], 0.5))[0])
    np.testing.assert_array_equal(red.arrays["lower_t1"], sol.lower[1][:, j])
    # Example 2 (paper): J_0 = -nu_0(y^1) everywhere, so on the line too
    np.testing.assert_allclose(p.arrays["lower_t0"], -sol.grid_red[:, 0], atol=1e-3)


def test_triangle_at_the_nearest_grid_point(pairwise: tuple[CompiledGame, Solution]) -> None:
    game, sol = pairwise
    nu = np.array([0.33, 0.33, 0.34])  # off the 1/8 grid
    fig = pv.values_data(game, sol, fix=("red", nu))
    j = int(np.argmin(np.linalg.norm(sol.grid_red - nu, axis=1)))
    assert "nearest grid point" in fig.title
    for p in fig.panels:
        assert p.t is not None
        np.testing.assert_array_equal(p.arrays["points"], sol.grid_blue)
        np.testing.assert_array_equal(p.arrays["z"], sol.lower[p.t][:, j])
    # default: Red fixed at its initial (on the grid), the marks one_step's there
    fig = pv.values_data(game, sol)
    nu0 = np.asarray(game.red.initial)
    j0 = int(np.argmin(np.linalg.norm(sol.grid_red - nu0, axis=1)))
    lo = one_step(game, sol, 0, np.asarray(game.blue.initial), sol.grid_red[j0], "lower").value
    assert fig.panels[0].marks[0].value == lo
    # the mirror: Red's simplex at a fixed Blue point
    fig = pv.values_data(game, sol, fix=("blue", sol.grid_blue[3]))
    np.testing.assert_array_equal(fig.panels[0].arrays["z"], sol.lower[0][3, :])


def test_four_states_say_what_can_be_drawn() -> None:
    game = load_game(ROOT / "bench" / "games" / "four_state_independent.yaml")
    sol = solve(game, 2, 2)
    with pytest.raises(pv.UserError, match=r"4 and Red 4 states.*'trajectory' draws any game"):
        pv.values_data(game, sol)


# ----------------------------------------------------------------------------- reachable
def _pure_images(game: CompiledGame, team_is_blue: bool, t: int, mu: np.ndarray,
                 nu: np.ndarray) -> np.ndarray:  # fmt: skip
    """``(K, S)``: ``m P(pi_k)`` for every pure local policy, straight from the kernel."""
    team = game.blue if team_is_blue else game.red
    P = (game.blue_kernel if team_is_blue else game.red_kernel)(t, mu[None], nu[None])[0]
    m = mu if team_is_blue else nu
    S = team.n_states
    return np.array([sum(m[s] * P[s, pol[s]] for s in range(S)) for pol in team.pure_policies])


@pytest.mark.parametrize("seed", [3, 11])
def test_segments_are_the_reachable_sets(seed: int) -> None:
    """Random two-state games: the segment ends are the extreme images of the pure policies,
    the grid candidates the grid points between them, the marks one_step's, and the box's
    marginal functions attain the lower and upper values (less r_t)."""
    game = random_game(seed, nx=2, nu_=3, ny=2, nv=2, horizon=2)
    sol = solve(game, 24, 20)
    mu, nu = np.array([0.3, 0.7]), np.array([0.55, 0.45])
    for t in (0, 1):
        fig = pr.reachable_data(game, sol, t, mu, nu)
        for side, blue, grid in (("blue", True, sol.grid_blue), ("red", False, sol.grid_red)):
            p = fig.panel(f"set_{side}")
            img = _pure_images(game, blue, t, mu, nu)[:, 0]
            v = p.arrays["vertices"][:, 0]
            assert v.min() == pytest.approx(img.min(), abs=TOL)
            assert v.max() == pytest.approx(img.max(), abs=TOL)
            inside = (grid[:, 0] >= img.min() - 1e-9) & (grid[:, 0] <= img.max() + 1e-9)
            np.testing.assert_array_equal(p.arrays["grid_candidates"], grid[inside])
        lo = one_step(game, sol, t, mu, nu, "lower")
        up = one_step(game, sol, t, mu, nu, "upper")
        labels = {m.label: m for p in fig.panels[:2] for m in p.marks}
        assert labels["max-min target"].mu == lo.blue_target.tolist()
        assert labels["Red's reply (max-min)"].nu == lo.red_target.tolist()
        assert labels["min-max target"].nu == up.red_target.tolist()
        assert labels["Blue's reply (min-max)"].mu == up.blue_target.tolist()
        r = float(game.reward(t, mu[None], nu[None])[0])
        box = fig.panel("box")
        assert box.arrays["maxmin_marginal"].max() == pytest.approx(lo.value - r, abs=TOL)
        assert box.arrays["minmax_marginal"].min() == pytest.approx(up.value - r, abs=TOL)
        # at grid candidate pairs the box is the stored table J_{t+1}
        x, y = box.arrays["x"], box.arrays["y"]
        i = int(np.flatnonzero(np.isclose(x, np.round(x * 24) / 24, atol=1e-13))[0])
        j = int(np.flatnonzero(np.isclose(y, np.round(y * 20) / 20, atol=1e-13))[0])
        gi, gj = round(x[i] * 24), round(y[j] * 20)
        assert box.arrays["z"][i, j] == pytest.approx(sol.lower[t + 1][gi, gj], abs=TOL)
        assert box.marks[0].value == pytest.approx(lo.value - r, abs=TOL)


def test_example1_reachable_sets_and_moves(ex1: tuple[CompiledGame, Solution]) -> None:
    """Paper, Example 1: from mu0 = [0.96, 0.04], nu0 = [0.04, 0.96] Blue's max-min move is
    to [0.4172, 0.5828] (a vertex of its set, so exact at any resolution)."""
    game, sol = ex1
    fig = pr.reachable_data(game, sol, 0, np.array([0.96, 0.04]), np.array([0.04, 0.96]))
    m = {k.label: k for k in fig.panel("set_blue").marks}
    assert m["max-min target"].mu == pytest.approx([0.4172, 0.5828], abs=1e-12)
    assert fig.panel("set_blue").arrays["vertices"][:, 0].min() == pytest.approx(0.4172, abs=TOL)


@pytest.mark.slow
def test_polygons_are_the_reachable_sets() -> None:
    """Random three-state games: the polygon is the convex hull of the pure images (scipy's
    qhull as the reference) and every grid candidate lies in it (within 1e-9)."""
    game = random_game(5, nx=3, nu_=2, ny=3, nv=2, horizon=1)
    sol = solve(game, 20, 20)  # 231 grid points a team: enough candidates, a quarter of R=40's work
    mu, nu = np.array([0.2, 0.5, 0.3]), np.array([0.6, 0.1, 0.3])
    fig = pr.reachable_data(game, sol, 0, mu, nu)
    assert "box" not in {p.kind for p in fig.panels}
    for side, blue, grid in (("blue", True, sol.grid_blue), ("red", False, sol.grid_red)):
        p = fig.panel(f"set_{side}")
        img = _pure_images(game, blue, 0, mu, nu)[:, :2]  # two coordinates fix a point
        hull = ConvexHull(img)
        ref = np.unique(np.round(img[hull.vertices], 12), axis=0)
        got = np.unique(np.round(p.arrays["vertices"][:, :2], 12), axis=0)
        np.testing.assert_allclose(got, ref, atol=1e-11)
        g = p.arrays["grid_candidates"][:, :2]
        dist = g @ hull.equations[:, :2].T + hull.equations[:, 2]
        assert g.shape[0] > 0 and dist.max() <= 1e-9
        # and every grid point well inside is a candidate
        d_all = (grid[:, :2] @ hull.equations[:, :2].T + hull.equations[:, 2]).max(axis=1)
        inside = {tuple(q) for q in np.round(grid[d_all < -1e-7, :2], 12)}
        assert inside <= {tuple(q) for q in np.round(g, 12)}


def test_reachable_t_range(ex1: tuple[CompiledGame, Solution]) -> None:
    game, sol = ex1
    with pytest.raises(pv.UserError, match=r"--t: reachable sets are drawn at t in 0\.\.1"):
        pr.reachable_data(game, sol, 2, np.array([0.5, 0.5]), np.array([0.5, 0.5]))


# ----------------------------------------------------------------------------- trajectory
def test_trajectory_is_trajectory(ex1: tuple[CompiledGame, Solution]) -> None:
    game, sol = ex1
    mu0, nu0 = np.asarray(game.blue.initial), np.asarray(game.red.initial)
    fig = ptr.trajectory_data(game, sol, mu0, nu0)
    for name, kind in ptr.KINDS:
        steps = trajectory(game, sol, mu0, nu0, kind)
        np.testing.assert_array_equal(fig.panel("blue").arrays[name], [s["mu"] for s in steps])
        np.testing.assert_array_equal(fig.panel("red").arrays[name], [s["nu"] for s in steps])
        np.testing.assert_array_equal(fig.panel("value").arrays[name],
                                      [s["value"] for s in steps])  # fmt: skip
    # paper: Blue's first max-min move [0.4172, 0.5828] (a vertex: exact at any resolution)
    np.testing.assert_allclose(fig.panel("blue").arrays["maxmin"][1], [0.4172, 0.5828], atol=1e-12)
    assert len(fig.panel("value").marks) == 2 * (game.horizon + 1)


# ----------------------------------------------------------------------------- gap
def _row(side: str, n: int, gap: float, kind: str = "coordinator", coord_gap: float = 0.0,
         stderr: float = 0.0) -> GapRow:  # fmt: skip
    n1 = n // 2
    sign = 1.0 if side == "blue" else -1.0  # Blue: gap = reference - worst; Red: worst - reference
    row = GapRow(side=side, n=n, n1=n1, n2=n - n1, reference=0.5, value=0.5 - sign * gap,
                 stderr=stderr, gap=gap, opponent="best-response", results=[],
                 reference_kind=kind)  # fmt: skip
    if kind == "finite":  # measured against J^{N*} = 0.5; the coordinator value is elsewhere
        row.coordinator_gap = coord_gap
        row.coordinator_reference = row.value + sign * coord_gap
    return row


@pytest.mark.slow
def test_gap_figure_series_signs_and_fits(tmp_path: Path) -> None:
    """A GapReport built by hand. The figure shows the table's gap column per side (issue 27):
    the axis is min(N1, N2), the fit's variable; a negative gap (Example 1's Blue side) stays
    negative in the data but is not drawn (a log axis; |gap| would read as a shortfall), and the
    legend lists it; against J^{N*} (issue 12) the rows' own gaps, the same as the table's; a
    zero gap is at the reference, listed, not drawn."""
    rows = [_row("blue", 8, -0.02), _row("blue", 16, 0.01), _row("blue", 40, 0.0),
            _row("red", 8, 0.03, "finite", 0.05), _row("red", 16, 0.01, "finite", 0.02),
            _row("red", 32, 0.004, "finite", 0.01)]  # fmt: skip
    rep = GapReport(0.5, 0.6, rows, ("blue", "red"), {}, {"reference": "finite"})
    data = pg.gap_data(rep)
    assert [p.title for p in data.panels] == ["blue gap", "red gap"]
    blue, red = data.panels
    np.testing.assert_array_equal(blue.arrays["gap"], [-0.02, 0.01, 0.0])
    np.testing.assert_array_equal(blue.arrays["n"], [8, 16, 40])
    np.testing.assert_array_equal(blue.arrays["x"], [4, 8, 20])  # min(N1, N2), as the fit
    np.testing.assert_array_equal(blue.arrays["drawn"], [0, 1, 0])
    # the paper's rate through the first drawn point (none is fitted: one positive gap)
    np.testing.assert_allclose(blue.arrays["reference_line"],
                               0.01 * (np.array([4, 8, 20]) / 8) ** -0.5)  # fmt: skip
    np.testing.assert_array_equal(red.arrays["gap"], [0.03, 0.01, 0.004])
    np.testing.assert_array_equal(red.arrays["finite"], [1, 1, 1])
    # the fitted line is the fit the report gives, drawn by Rate.line
    rate = rep.rate("red")
    assert rate.slope is not None and rate.used == 3
    fit = red.arrays["fit_line"]
    np.testing.assert_allclose(np.diff(np.log(fit)) / np.diff(np.log(red.arrays["x"])),
                               rate.slope)  # fmt: skip
    assert blue.arrays["fit_line"].size == 0 and rep.rate("blue").slope is None
    assert data.notes == [
        "blue N=8: gap -0.02 at or below the reference, not drawn (a log axis shows positive "
        "gaps only)",
        "blue N=40: gap 0 at or below the reference, not drawn (a log axis shows positive gaps "
        "only)",
    ]
    out = pg.draw_gap(data, tmp_path / "g.png", rep)
    legend = " ".join(" ".join(out.legend).split())
    assert "Blue: gap against $\\underline{J}_{\\mathrm{cor}}$ (too few to fit a rate)" in legend
    assert "Red: gap against $J^{N*}$ (fitted)" in legend
    assert "Blue: no rate can be fitted: 1 of 3 rows qualify (2 at or below the reference)" in (
        legend
    )
    assert "Blue, not drawn (at or below the reference): N=8 (-0.02), N=40 (0)" in legend
    assert not [n for n in out.notes if n.startswith("warning:")]
    _check_image(tmp_path / "g.png", "png", (10.4, 5.2))


def test_gap_figure_with_nothing_to_draw(tmp_path: Path) -> None:
    """Every gap 0 (a game whose coordinator strategies are exactly optimal): a readable
    figure saying so, and no matplotlib warning (an empty legend, a log axis without data) on
    stderr or in the notes."""
    rep = GapReport(0.5, 0.5, [_row("blue", 8, 0.0), _row("blue", 16, 0.0)], ("blue",), {})
    out = pg.draw_gap(pg.gap_data(rep), tmp_path / "z.png", rep)
    assert [" ".join(e.split()) for e in out.legend] == [
        "Blue: no rate can be fitted: 0 of 2 rows qualify (2 at or below the reference); a fit "
        "needs 3", "Blue, not drawn (at or below the reference): N=8 (0), N=16 (0)"]  # fmt: skip
    assert not [n for n in out.notes if n.startswith("warning:")]
    assert (tmp_path / "z.png").read_bytes()[:4] == b"\x89PNG"


# ----------------------------------------------------------------------------- files and CLI
def _check_image(path: Path, fmt: str, size_in: tuple[float, float] | None = None) -> None:
    data = path.read_bytes()
    if fmt == "png":
        import matplotlib.image as mpimg

        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        img = mpimg.imread(path)
        if size_in is not None:  # pixels = inches * dpi (120)
            assert img.shape[:2] == (round(size_in[1] * 120), round(size_in[0] * 120))
        assert img[..., :3].std() > 0.05  # not blank: a white image has std 0
        assert (img[..., :3] < 0.5).mean() > 0.01  # dark ink somewhere (text, lines, maps)
    elif fmt == "svg":
        assert b"<svg" in data[:1000] and len(data) > 10_000
    else:
        assert data[:5] == b"%PDF-" and len(data) > 5_000


@pytest.mark.parametrize("what,fmt,extra", [
    ("values", "png", []),
    pytest.param("values", "svg", ["--t", "0", "--surface"], marks=pytest.mark.slow),
    pytest.param("reachable", "pdf", [], marks=pytest.mark.slow), ("trajectory", "png", []),
])  # fmt: skip
def test_cli_writes_images(files: dict[str, Path], tmp_path: Path, what: str, fmt: str,
                           extra: list[str]) -> None:  # fmt: skip
    out = tmp_path / f"fig.{fmt}"
    data = invoke_json("plot", files["ex1"], what, "-o", out, *extra)
    assert data["file"] == str(out) and data["what"] == what
    _check_image(out, fmt)
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]  # no temporaries left
    points = [pt for p in data["panels"] for pt in p["points"]]  # type: ignore[attr-defined]
    assert points and all("value" in pt and ("mu" in pt or "nu" in pt) for pt in points)


def test_cli_values_json_marks(files: dict[str, Path], ex1: tuple[CompiledGame, Solution],
                               tmp_path: Path) -> None:  # fmt: skip
    game, sol = ex1
    data = invoke_json("plot", files["ex1"], "values", "--t", "0", "-o", tmp_path / "v.png")
    pts = {pt["label"]: pt for p in data["panels"] for pt in p["points"]}  # type: ignore[attr-defined]
    mu0, nu0 = np.asarray(game.blue.initial), np.asarray(game.red.initial)
    assert pts["lower"]["value"] == one_step(game, sol, 0, mu0, nu0, "lower").value
    assert pts["upper"]["mu"] == mu0.tolist()
    _check_image(tmp_path / "v.png", "png", (4.4 * 3, 3.6 + 0.6))


@pytest.mark.slow  # long-running (make test-slow, CI): keeps make test within its 3 minutes
def test_cli_three_states(files: dict[str, Path], tmp_path: Path) -> None:
    for what, extra in (("values", ["--nu", "y1=0.33,y2=0.33,y3=0.34"]), ("reachable", []),
                        ("values", ["--mu", "x1=0.5,x2=0.5"])):  # fmt: skip
        out = tmp_path / f"{what}.png"
        data = invoke_json("plot", files["pairwise"], what, "-o", out, *extra)
        _check_image(out, "png")
        if extra and extra[0] == "--nu":
            assert "nearest grid point to [0.3300, 0.3300, 0.3400]" in str(data["title"])


def test_default_output(files: dict[str, Path], tmp_path: Path,
                        monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results").mkdir()
    code, _, err = invoke("plot", files["ex1"], "trajectory")
    assert code == 0, err
    assert (tmp_path / "results" / "ex1-trajectory.png").exists()
    assert "wrote results/ex1-trajectory.png" in err


@pytest.mark.parametrize("args,message", [
    (["values", "--t", "3"], "--t: 3 is out of range: values is drawn at t in 0..2"),
    (["reachable", "--t", "2"], "--t: 2 is out of range: reachable is drawn at t in 0..1"),
    (["values", "--t", "x"], "--t: 'x' is not an integer"),
    (["values", "--slice", "z1=0.5"], "--slice: 'z1' is not a state of either team"),
    (["values", "--slice", "x1=1.5"], "--slice: x1=1.5 must be a probability in [0, 1]"),
    (["heatmap"], "WHAT: 'heatmap' is not a figure; choose one of values, reachable"),
    (["values", "-o", "/nonexistent-folder/v.png"], "--output: folder /nonexistent-folder does"),
    (["values", "-o", "{tmp}/v.jpg"], "--output: {tmp}/v.jpg: the format follows the extension"),
    (["trajectory", "--surface"], "--surface: not used by trajectory (only by values)"),
    (["values", "--mu", "x1=1", "--nu", "y1=1"], "--mu, --nu: give one"),
    (["values", "--surface", "--slice", "x1=0.5"], "--surface: not with --slice"),
    (["values", "--surface", "--nu", "y1=1"], "--surface: 3-D surfaces are drawn for two"),
    (["reachable", "--mu", "x3=1"], "--mu: 'x3' is not a blue state"),
])  # fmt: skip
def test_bad_requests_exit_2(files: dict[str, Path], tmp_path: Path, args: list[str],
                             message: str) -> None:  # fmt: skip
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if "-o" not in args:
        args += ["-o", str(tmp_path / "fig.png")]
    code, _, err = invoke("plot", files["ex1"], *args)
    assert code == 2
    assert err.strip().count("\n") == 0, err  # one line
    assert err.startswith(message.replace("{tmp}", str(tmp_path))), err
    assert list(tmp_path.iterdir()) == []  # no file, no temporary


@pytest.mark.slow  # long-running (make test-slow, CI): keeps make test within its 3 minutes
def test_four_states_exit_2(files: dict[str, Path], tmp_path: Path) -> None:
    for what in ("values", "reachable"):
        code, _, err = invoke("plot", files["four"], what, "-o", tmp_path / "f.png")
        assert code == 2 and err.count("\n") == 1, err
        assert "states" in err and "'trajectory' draws any game" in err
    assert list(tmp_path.iterdir()) == []
    invoke_json("plot", files["four"], "trajectory", "-o", tmp_path / "f.png")
    _check_image(tmp_path / "f.png", "png")


def test_matplotlib_is_imported_lazily() -> None:
    code = ("import sys, mftg_cli, mftg_cli.cli, mftg_cli.plots.values, mftg_cli.plots.gap; "
            "print('matplotlib' in sys.modules)")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout  # fmt: skip
    assert out.strip() == "False"


@pytest.mark.slow
def test_json_is_plain(files: dict[str, Path], tmp_path: Path) -> None:
    code, out, err = invoke("plot", files["ex1"], "reachable", "--json", "-o", tmp_path / "r.png")
    assert code == 0, err
    data = json.loads(out)
    kinds = [p["kind"] for p in data["panels"]]
    assert kinds == ["set_blue", "set_red", "box"]


def test_grid_helper_sanity() -> None:
    # nearest_grid_point: ties go to the lower index (documented in plots/values.py)
    g = simplex_grid(2, 2)  # [0,1], [0.5,0.5], [1,0]
    assert pv.nearest_grid_point(g, np.array([0.25, 0.75])) == 0


def test_gap_plot_extension_checked_before_the_study(
    files: dict[str, Path], tmp_path: Path
) -> None:
    code, _, err = invoke("gap", files["ex1"], "--n", "8", "--plot", tmp_path / "g.txt")
    assert code == 2 and err.startswith("--plot: ") and "the format follows the extension" in err
    assert list(tmp_path.iterdir()) == []
    invoke_json("gap", files["ex1"], "--n", "8", "--plot", tmp_path / "g.svg")
    _check_image(tmp_path / "g.svg", "svg")


# ----------------------------------------------------------------------------- issue 20, item 3
LONG_GAME = """\
name: long
horizon: {T}
rho: 0.5
blue:
  states: [x1, x2]
  actions: [u1, u2]
  initial: {{x1: 0.9, x2: 0.1}}
  kernel:
    x1: {{u1: {{x1: 1}}, u2: {{x1: 0.5, x2: 0.5}}}}
    x2: {{u1: {{x2: 1}}, u2: {{x1: 0.5, x2: 0.5}}}}
red:
  states: [y1, y2]
  actions: [v1]
  initial: {{y1: 0.5, y2: 0.5}}
  kernel:
    y1: {{v1: {{y1: 1}}}}
    y2: {{v1: {{y2: 1}}}}
reward: "mu[x1] - nu[y1]"
"""


@pytest.fixture(scope="module")
def long_game() -> tuple[CompiledGame, Solution]:
    from mftg_cli.game.compile import compile_game

    game = compile_game(LONG_GAME.format(T=14), "<long>")
    return game, solve(game, 2, 2)


def test_values_draw_at_most_a_dozen_panels_by_default(
    long_game: tuple[CompiledGame, Solution], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Horizon 14: one panel per t would be 15 panels (horizon 470 made a 1584 x 67896 image in
    151 s); by default at most 12, spread evenly from 0 to T and named in a note; --t chooses,
    up to MAX_PANELS (36; 10 here, so that a small game can exceed it)."""
    game, sol = long_game
    fig = pv.values_data(game, sol)
    ts = [p.t for p in fig.panels]
    assert ts == [0, 1, 3, 4, 5, 6, 8, 9, 10, 11, 13, 14]  # round(i * 14 / 11), i = 0..11
    assert any(n.startswith("t drawn: 0, ") and n.endswith("--t chooses the times)")
               for n in fig.notes)  # fmt: skip
    assert [p.t for p in pv.values_data(game, sol, ts=[5, 6]).panels] == [5, 6]
    monkeypatch.setattr(pv, "MAX_PANELS", 10)
    with pytest.raises(pv.UserError, match=r"^--t: 11 times make 11 panels, more than 10"):
        pv.values_data(game, sol, ts=list(range(11)))


@pytest.mark.slow
def test_a_long_trajectory_is_drawn_without_a_label_per_point(
    long_game: tuple[CompiledGame, Solution],
) -> None:
    """Every point labelled up to T = 12 (the paper's T = 2); beyond, plain lines with a few
    integer ticks: horizon 2000 took over a minute to draw 8000 labels and 2001 ticks."""
    game, sol = long_game
    start = np.asarray(game.blue.initial), np.asarray(game.red.initial)
    data = ptr.trajectory_data(game, sol, *start)
    fig = ptr.render_trajectory(data, game)
    for ax in fig.axes[:3]:
        assert not ax.texts and len(ax.get_xticks()) <= 12
    short = load_game(GAMES / "example1.yaml")
    sol1 = solve(short, 10, 10)
    data1 = ptr.trajectory_data(short, sol1, np.asarray(short.blue.initial),
                                np.asarray(short.red.initial))  # fmt: skip
    fig1 = ptr.render_trajectory(data1, short)
    assert fig1.axes[2].texts and list(fig1.axes[2].get_xticks()) == [0, 1, 2]


@pytest.mark.filterwarnings("error::UserWarning")
def test_no_matplotlib_warning_escapes(files: dict[str, Path], tmp_path: Path) -> None:
    """pairwise's gaps are all 0 (its coordinator strategies are exactly optimal at these N):
    the empty log-log figure printed matplotlib's legend warning with its file path on stderr.
    Any matplotlib warning (a UserWarning) escaping the drawing would fail this command here."""
    code, _, err = invoke("gap", files["pairwise"], "--n", "4,8", "--plot", tmp_path / "g.png")
    assert code == 0 and "Warning" not in err, err
