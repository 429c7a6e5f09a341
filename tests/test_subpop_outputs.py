"""Teams of sub-populations in everything else (issue 18, item 4): the gap study's rate against
the smallest sub-population, the figures (values on a slice, reachable sets and trajectories per
sub-population; the data behind each checked against the tables and the coordinator), and the
Python API's block mean fields (checked per block wherever a mean field is taken) and sizes per
sub-population.

References: value-table entries at grid points (the slice's values through grid points are the
stored numbers, found by matching grid rows), ``one_step`` at the exact pair, the images of a
sub-population's pure local policies (the extremes of its reachable set), the coordinator's
trajectory.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

import mftg_cli as mftg
from mftg_cli.coordinator.solver import one_step, solve, trajectory
from mftg_cli.errors import UserError
from mftg_cli.finite.gap import _choose_ns, gap_study, series_points
from mftg_cli.game.compile import load_game
from mftg_cli.plots.figures import figure_for
from mftg_cli.runtime.results_file import write_solution

from .conftest import invoke, invoke_json, team_split
from .randgames import random_product_game

ROOT = Path(__file__).resolve().parents[1]
TWO_KINDS = ROOT / "games" / "two_kinds.yaml"


@pytest.fixture(scope="module")
def solved(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object, object]:
    """two_kinds at fast = slow = 4, red = 8 (grids on which 0.75 and 0.5 are grid points)."""
    game = load_game(TWO_KINDS)
    sol = solve(game, (4, 4), 8)
    path = tmp_path_factory.mktemp("tk") / "two_kinds.h5"
    write_solution(sol, game, path)
    sol.cache["game"] = game
    return path, sol, game


def _grid_index(grid: np.ndarray, p: np.ndarray) -> int:
    hit = np.flatnonzero(np.all(np.abs(grid - p[None]) < 1e-12, axis=1))
    assert hit.size == 1, p
    return int(hit[0])


# --------------------------------------------------------------------------- the gap study
def test_gap_rate_is_fitted_against_the_smallest_sub_population(solved) -> None:  # type: ignore[no-untyped-def]
    _, sol, game = solved
    rep = gap_study(game, sol, [8, 16], exact_up_to=2000)
    for row in rep.rows:
        n1, n2 = row.n1, row.n2
        assert row.blue_sizes == team_split(game.blue, n1) and row.red_sizes == (n2,)
        assert row.n_min == min(*row.blue_sizes, n2)
        assert [p["agents"] for p in row.populations["blue"]] == list(row.blue_sizes)
    x, _, _ = series_points(rep.rows, "gap")
    assert x == [2.0, 3.0]  # N = 8: 5 Blue (fast 2, slow 3), 3 Red; N = 16: (3, 7), 6
    from mftg_cli.plots.gap import gap_data

    np.testing.assert_array_equal(gap_data(rep).panels[0].arrays["x"], [2.0, 3.0])
    js = json.loads(json.dumps(rep.to_json()))
    assert js["rows"][0]["n_min"] == 2 and js["rows"][0]["populations"]["blue"][0]["agents"] == 2
    with pytest.raises(UserError, match=r"--n 2 \(N1 = 1, N2 = 1\): 1 blue agent split by the "
                                        r"shares give fast=0, slow=1"):
        gap_study(game, sol, [2])


def test_default_populations_leave_out_an_n_without_agents_in_a_sub_population() -> None:
    def response(side: str, n: int) -> object:
        class Fits:
            skipped = None

        return Fits()

    kept, note = _choose_ns(("blue",), response, lambda n: n >= 16)  # type: ignore[arg-type]
    assert kept == [16, 40, 80, 160, 400, 800]
    assert note is not None and "N = 8 dropped, a sub-population would have no agent" in note


def test_gap_command_names_the_sub_populations(solved, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path, _, _ = solved
    png = tmp_path / "gap.png"
    code, out, err = invoke("gap", path, "--n", "8,16", "--exact-up-to", "2000", "--plot", png)
    assert code == 0, err
    assert "sub-populations" in out and "min N_p" in out and "blue fast 2 slow 3" in out
    assert "against log min N_p (the smallest sub-population of both teams)" in out
    assert png.stat().st_size > 0


# --------------------------------------------------------------------------- values on a slice
def test_values_slice_through_grid_points_is_the_table(solved) -> None:  # type: ignore[no-untyped-def]
    _, sol, game = solved
    mu = np.array([0.96, 0.04, 0.75, 0.25])  # slow on its grid (R = 4); fast drawn
    data, _ = figure_for(game, sol, "values", mu=mu, over="f1,y1")
    assert [p.kind for p in data.panels][:3] == ["lower", "upper", "difference"]
    p = data.panel("lower", 0)
    np.testing.assert_array_equal(p.arrays["x"], np.arange(5) / 4)  # fast's grid
    np.testing.assert_array_equal(p.arrays["y"], np.arange(9) / 8)  # red's
    for t in range(3):
        for kind in ("lower", "upper"):
            try:
                z = data.panel(kind, t).arrays["z"]
            except KeyError:
                z = data.panel("value", t).arrays["z"]
            table = sol.value_table(kind, t)
            for i, j in itertools.product(range(5), range(9)):
                m = np.array([i / 4, 1 - i / 4, 0.75, 0.25])
                n = np.array([j / 8, 1 - j / 8])
                want = table[_grid_index(sol.grid_blue, m), _grid_index(sol.grid_red, n)]
                assert abs(z[i, j] - want) <= 1e-12, (kind, t, i, j)
    # the base pair's marks: the one-step values at that exact pair
    lo, up = data.panel("lower", 0).marks[0], data.panel("upper", 0).marks[0]
    nu0 = np.asarray(game.red.initial)
    assert lo.value == one_step(game, sol, 0, mu, nu0, "lower").value
    assert up.value == one_step(game, sol, 0, mu, nu0, "upper").value


def test_values_line_and_off_grid_points_are_the_solvers_interpolation(solved) -> None:  # type: ignore[no-untyped-def]
    _, sol, _ = solved
    mu = np.array([0.5, 0.5, 0.3, 0.7])
    nu = np.array([0.3, 0.7])  # off Red's grid (R = 8)
    data = mftg.plot_data(sol, "values", over=["s1"], mu=mu, nu=nu)
    (p,) = data.panels
    assert p.kind == "line" and {"x", "lower_t0", "lower_t1", "lower_t2"} <= set(p.arrays)
    np.testing.assert_array_equal(p.arrays["x"], np.arange(5) / 4)  # slow's grid
    for k, s in enumerate(p.arrays["x"]):
        m = np.array([0.5, 0.5, s, 1 - s])
        for t in range(3):
            for kind in ("lower", "upper"):
                # an upper curve is drawn only where it differs from the lower one
                got = p.arrays.get(f"{kind}_t{t}", p.arrays[f"lower_t{t}"])[k]
                want = mftg.value_at(sol, t, m, nu, kind)
                assert abs(got - want) <= (1e-12 if f"{kind}_t{t}" in p.arrays else 1e-9)
    assert "base: mu = [0.5000, 0.5000, 0.3000, 0.7000], nu = [0.3000, 0.7000]" in " ".join(
        data.notes)


@pytest.mark.slow  # long-running (make test-slow, CI): keeps make test within its 3 minutes
def test_values_of_a_game_of_sub_populations_default_to_a_slice_and_render(solved,
                                                                           tmp_path: Path) -> None:  # type: ignore[no-untyped-def]  # fmt: skip
    path, sol, game = solved
    default = invoke_json("plot", path, "values", "-o", tmp_path / "d.png")
    assert default["panels"][0]["arrays"]["z"] == [5, 9]  # over (f1, y1): fast's and Red's grids
    line = invoke_json("plot", path, "values", "-o", tmp_path / "l.png", "--over", "f1")
    assert [p["kind"] for p in line["panels"]] == ["line"]
    assert (tmp_path / "d.png").stat().st_size > 0 and (tmp_path / "l.png").stat().st_size > 0
    swapped, _ = figure_for(game, sol, "values", over="s1,f1", t=[0])
    assert swapped.panels[0].arrays["z"].shape == (5, 5) and "over:s1,f1" in swapped.notes


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--over", "f1,f2"], "--over: f1 and f2 are the two states of one block"),
        (["--over", "f1,s1,y1"], "--over: 3 states given; a slice is drawn over one"),
        (["--over", "zz"], "--over: 'zz' is not a state of either team"),
        (["--slice", "f1=0.5"], "--slice: not for a slice of the values"),
        (["--surface"], "--surface: not for a slice of the values"),
        (["--over", "f1", "--mu", "f1=0.5,f2=0.5,s1=0.4"], "--mu: sub-population slow's "
                                                            "probabilities sum to 0.4, not 1"),
    ],
)  # fmt: skip
def test_values_slice_refusals_are_one_line(solved, tmp_path: Path, args: list[str],  # type: ignore[no-untyped-def]
                                            message: str) -> None:  # fmt: skip
    path, _, _ = solved
    code, _, err = invoke("plot", path, "values", "-o", tmp_path / "x.png", *args)
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err, err


def test_a_three_state_sub_population_is_refused_as_a_coordinate_and_drawn_as_a_polygon(
    tmp_path: Path,
) -> None:  # fmt: skip
    g = random_product_game(2, [(3, 2), (2, 2)], [(2, 2)], horizon=1)
    sol = solve(g, (2, 3), 3)
    with pytest.raises(UserError, match=r"--over: b1 is a state of blue\.P0, which has 3 states"):
        figure_for(g, sol, "values", over="b1")
    data, render = figure_for(g, sol, "values")  # default: P1's first state and Red's
    assert data.notes[1] == "over:b4,r1"
    data, render = figure_for(g, sol, "reachable")
    assert [p.kind for p in data.panels] == ["set_blue.P0", "set_blue.P1", "set_red.P0"]
    fig = render()
    fig.savefig(tmp_path / "r.png")
    g4 = random_product_game(2, [(4, 1), (2, 2)], [(2, 2)], horizon=1)
    with pytest.raises(UserError, match=r"reachable: blue\.P0 has 4 states"):
        figure_for(g4, solve(g4, (1, 2), 2), "reachable")


# --------------------------------------------------------------------------- reachable, trajectory
def test_reachable_sets_per_sub_population_are_the_images_of_its_pure_policies(solved) -> None:  # type: ignore[no-untyped-def]
    _, sol, game = solved
    mu, nu = np.asarray(game.blue.initial), np.asarray(game.red.initial)
    data, _ = figure_for(game, sol, "reachable", t=[0])
    assert [p.kind for p in data.panels] == ["set_blue.fast", "set_blue.slow", "set_red"]
    F = game.blue_kernel(0, mu[None], nu[None])[0]
    lo, up = one_step(game, sol, 0, mu, nu, "lower"), one_step(game, sol, 0, mu, nu, "upper")
    for k, p in enumerate(data.panels[:2]):
        q = game.blue.populations[k]
        block = F[q.states][:, q.actions][..., q.states]
        # each pure local policy of the sub-population sends mu^p to sum_s mu^p(s) F[s, pi(s)]
        images = [sum(mu[q.states][s] * block[s, pi[s]] for s in range(2))
                  for pi in game.blue.population_pure_policies[k]]  # fmt: skip
        xs = [float(v[0]) for v in images]
        assert np.allclose(sorted(p.arrays["vertices"][:, 0]), [min(xs), max(xs)], atol=1e-12)
        np.testing.assert_array_equal(p.arrays["current"], mu[q.states])
        assert p.marks[1].mu == lo.blue_target[q.states].tolist()
        assert p.marks[2].mu == up.blue_target[q.states].tolist()
        api = mftg.reachable_set(game, "blue", 0, mu, nu, sol=sol).factors[k]
        np.testing.assert_array_equal(api.grid_candidates, p.arrays["grid_candidates"])


def test_trajectories_per_sub_population_are_the_coordinators_blocks(solved) -> None:  # type: ignore[no-untyped-def]
    _, sol, game = solved
    mu, nu = np.asarray(game.blue.initial), np.asarray(game.red.initial)
    data, _ = figure_for(game, sol, "trajectory")
    assert [p.kind for p in data.panels] == ["blue.fast", "blue.slow", "red", "value"]
    for name, kind in (("maxmin", "lower"), ("minmax", "upper")):
        path = trajectory(game, sol, mu, nu, kind)
        whole = np.array([s["mu"] for s in path])
        for k, p in enumerate(data.panels[:2]):
            np.testing.assert_array_equal(p.arrays[name], whole[:, game.blue.populations[k].states])
            np.testing.assert_allclose(p.arrays[name].sum(axis=1), 1.0, atol=1e-12)


# --------------------------------------------------------------------------- the Python API
def test_api_checks_block_mean_fields_everywhere(solved) -> None:  # type: ignore[no-untyped-def]
    _, sol, game = solved
    bad = [0.5, 0.5, 0.5, 0.4]  # slow's block sums to 0.9
    nu = [0.5, 0.5]
    calls = {
        "one_step": lambda: mftg.one_step(game, sol, 0, bad, nu),
        "trajectory": lambda: mftg.trajectory(game, sol, bad, nu),
        "value_at": lambda: mftg.value_at(sol, 0, bad, nu),
        "reachable_set": lambda: mftg.reachable_set(game, "blue", 0, bad, nu, sol=sol),
        "evaluate": lambda: mftg.evaluate(game, sol, n=8, mu0=bad, exact=True),
        "finite_value": lambda: mftg.finite_value(game, n=8, mu0=bad),
        "gap_study": lambda: mftg.gap_study(game, sol, [8], mu0=bad),
        "plot_data": lambda: mftg.plot_data(sol, "trajectory", mu=bad),
    }
    for name, call in calls.items():
        with pytest.raises(UserError, match=r"sub-population slow's probabilities sum to 0\.9"):
            call()
        assert name
    # the flat vector, {state: p} and {sub-population: {state: p}} are the same mean field
    flat = [0.25, 0.75, 0.5, 0.5]
    nested = {"fast": {"f1": 0.25, "f2": 0.75}, "slow": {"s1": 0.5, "s2": 0.5}}
    named = {"f1": 0.25, "f2": 0.75, "s1": 0.5, "s2": 0.5}
    v = mftg.value_at(sol, 1, flat, nu)
    assert mftg.value_at(sol, 1, nested, nu) == v == mftg.value_at(sol, 1, named, nu)
    with pytest.raises(UserError, match=r"mu: slow\.f1: not a state of sub-population slow"):
        mftg.value_at(sol, 1, {"slow": {"f1": 1.0}, "fast": {"f1": 1.0}}, nu)


def test_api_takes_sizes_per_sub_population(solved) -> None:  # type: ignore[no-untyped-def]
    _, sol, game = solved
    by_name = mftg.evaluate(game, sol, n1={"slow": 3, "fast": 2}, n2=3, exact=True)
    by_list = mftg.evaluate(game, sol, n1=[2, 3], n2=3, exact=True)
    by_team = mftg.evaluate(game, sol, n={"blue": {"fast": 2, "slow": 3}, "red": 3}, exact=True)
    assert by_name.mean == by_list.mean == by_team.mean
    assert [p["agents"] for p in by_name.populations["blue"]] == [2, 3]
    fv = mftg.finite_value(game, n1={"fast": 2, "slow": 3}, n2=3)
    assert fv.space.teams[0].sizes == (2, 3) and fv.n1 == 5
    for kwargs, message in (
        ({"n1": {"fast": 2}, "n2": 3}, "n1: give every sub-population of blue its agents"),
        ({"n1": {"fast": 2, "slow": 2.5}, "n2": 3}, "n1.slow: expected a whole number"),
        ({"n1": 5, "n2": {"x": 3}}, "n2: red has no sub-populations"),
        ({"n": 2}, "n: 1 blue agent split by the shares give fast=0, slow=1"),
    ):
        with pytest.raises(UserError, match=message):
            mftg.finite_value(game, **kwargs)  # type: ignore[arg-type]


def test_a_stationary_slice_names_what_it_fixes_on_a_line_of_its_own() -> None:
    # a one-panel figure is narrow: the fixed coordinates go on the title's second line
    text = TWO_KINDS.read_text().replace("horizon: 2", "horizon: infinite\ndiscount: 0.8")
    text = text.replace('reward:\n  default: 0\n  2: "m2"\n', 'reward: "m2"\n')
    game = mftg.compile_game(text)
    assert game.kind.stationary
    sol = solve(game, (2, 2), 4)
    data, _ = figure_for(game, sol, "values", over="f1,y1")
    first, second = data.title.split("\n")
    assert first == r"two_kinds: stationary values ($\gamma = 0.8$) over $\mu(f^{1})$, $\nu(y^{1})$"
    assert second == "the rest at blue.slow [0.9600, 0.0400]"
