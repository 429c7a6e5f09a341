"""Teams of several sub-populations (issue 18): the format, the compiled team, the product
grids, sets and interpolation of the coordinator game, the results file, the options.

References: the existing solver itself (a team written with ``populations:`` of one entry is
the same team, bit for bit); the sum of separate single-population solves (derived below);
the slow enumeration of :func:`tests.reference_solver.reference_solve_product` on random small
games; the plain numpy max-min over the same candidate sets; closed forms of the tensor-product
interpolation (exact for functions affine in each sub-population's distribution).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from mftg_cli.coordinator import product
from mftg_cli.coordinator.dpkernel import maxmin, maxmin_numpy
from mftg_cli.coordinator.policies import reproduce
from mftg_cli.coordinator.simplex import kuhn_weights
from mftg_cli.coordinator.solver import _grids, _side, one_step, solve, solver_resolutions
from mftg_cli.coordinator.stationary import solve_stationary
from mftg_cli.errors import GameError, UserError
from mftg_cli.game.compile import compile_game, load_game
from mftg_cli.game.compiled import CompiledGame
from mftg_cli.runtime.results_file import describe, read_solution, write_solution

from .conftest import invoke, invoke_json, team_split
from .randgames import random_product_game
from .reference_solver import product_candidates, product_stencil, reference_solve_product

ROOT = Path(__file__).resolve().parents[1]
GAMES = ROOT / "games"
PATH = "g.yaml"

#: Blue of two kinds (A acts, B drifts towards A's first state), Red of Example 2's shape
SUB = """\
name: sub
horizon: 2
rho: 0.5
blue:
  populations:
    A:
      share: 0.4
      states: [a1, a2]
      actions: [u1, u2]
      initial: {a1: 1}
      kernel:
        a1: {u1: {a1: 1}, u2: {a2: "0.5 + 0.3*nu[y1]", a1: "0.5 - 0.3*nu[y1]"}}
        a2: {u1: {a2: 1}}
    B:
      share: 0.6
      states: [b1, b2]
      actions: [u1]
      initial: {b1: 0.5, b2: 0.5}
      kernel:
        b1: {u1: {b1: "0.5 + 0.5*mu[a1]", b2: "0.5 - 0.5*mu[a1]"}}
        b2: {u1: {b2: 1}}
red:
  states: [y1, y2]
  actions: [v1, v2]
  initial: {y1: 0.5, y2: 0.5}
  kernel:
    y1: {v1: {y1: 1}, v2: {y2: 1}}
    y2: {v1: {y2: 1}, v2: {y1: "mu[b1]", y2: "1 - mu[b1]"}}
reward:
  default: 0
  2: "0.4*mu[a2] + 0.6*mu[b2] - nu[y1]"
"""


def problems(text: str) -> list[str]:
    with pytest.raises(GameError) as e:
        compile_game(text, PATH)
    return e.value.problems


def line_of(text: str, fragment: str) -> int:
    return text.splitlines().index(next(x for x in text.splitlines() if fragment in x)) + 1


# --------------------------------------------------------------------------- the compiled team
def test_a_team_of_sub_populations_compiles_to_one_block_team() -> None:
    g = compile_game(SUB, PATH)
    b = g.blue
    assert b.states == ("a1", "a2", "b1", "b2") and b.actions == ("u1", "u2", "u1")
    assert b.written_populations and b.is_product and not g.red.written_populations
    A, B = b.populations
    assert (A.name, A.share, A.states, A.actions) == ("A", 0.4, slice(0, 2), slice(0, 2))
    assert (B.name, B.share, B.states, B.actions) == ("B", 0.6, slice(2, 4), slice(2, 3))
    np.testing.assert_array_equal(b.initial, [1, 0, 0.5, 0.5])
    # availability is block-diagonal: B's states have only B's slot
    assert b.available.tolist() == [[1, 1, 0], [1, 0, 0], [0, 0, 1], [0, 0, 1]]
    mu = np.array([[0.3, 0.7, 0.2, 0.8]])  # a block vector: each block sums to 1
    F = g.blue_kernel(0, mu, np.array([[0.25, 0.75]]))[0]
    assert np.allclose(F[2, 2], [0, 0, 0.65, 0.35]) and np.allclose(F[0, 1], [0.425, 0.575, 0, 0])
    assert not F[:2, :, 2:].any() and not F[2:, :, :2].any() and not F[:2, 2].any()
    # a team's own key paths name its sub-population
    assert b.kernel_key(2, 2) == "blue.populations.B.kernel.b1.u1"
    assert g.red.populations[0].name == "red" and g.red.kernel_key(1, 1) == "red.kernel.y2.v2"


def test_split_is_the_largest_remainder_ties_to_the_first() -> None:
    b = compile_game(SUB, PATH).blue  # shares 0.4, 0.6
    assert [team_split(b, n) for n in (1, 2, 5, 10, 3)] == [(0, 1), (1, 1), (2, 3), (4, 6), (1, 2)]
    half = compile_game(SUB.replace("0.4", "0.5", 1).replace("share: 0.6", "share: 0.5"), PATH)
    assert team_split(half.blue, 3) == (2, 1)  # remainders 0.5 and 0.5: the first written wins


def test_a_stochasticity_violation_names_the_sub_populations_row() -> None:
    text = SUB.replace('b2: "0.5 - 0.5*mu[a1]"', 'b2: "0.6 - 0.5*mu[a1]"')
    (p,) = problems(text)
    assert p.startswith(f"{PATH}:{line_of(text, 'b1: {u1')}: blue.populations.B.kernel.b1.u1: ")
    assert "sums to" in p


@pytest.mark.parametrize(
    ("old", "new", "fragment", "where", "message"),
    [
        ("share: 0.4", "share: 0.5", "populations:", "blue.populations",
         "the shares sum to 1.1 (0.5 + 0.6), not 1 (tolerance 1e-9)"),
        ("share: 0.4", "share: 0", "share: 0", "blue.populations.A.share",
         "should be a number in (0, 1] (got 0) (a sub-population of no agents: leave it out)"),
        ("share: 0.6", "share: 1.6", "share: 1.6", "blue.populations.B.share",
         "should be a number in (0, 1] (got 1.6)"),
        ("share: 0.6", "share: '0.6'", "share: '0.6'", "blue.populations.B.share",
         "should be a number in (0, 1] (got '0.6')"),
        ("states: [b1, b2]", "states: [b1, a2]", "states: [b1, a2]", "blue.populations.B.states[1]",
         "'a2' is also a state of sub-population A (state names are unique within the team)"),
        ("a2: {u1: {a2: 1}}", "a2: {u1: {b2: 1}}", "a2: {u1: {b2: 1}}",
         "blue.populations.A.kernel.a2.u1.b2", "'b2' is a state of sub-population B, not of "
         "blue.A (an agent cannot move to another sub-population)"),
        ("        b2: {u1: {b2: 1}}", "        b2: {u1: {b2: 1}}\n        a1: {u1: {a1: 1}}",
         "        a1: {u1: {a1: 1}}", "blue.populations.B.kernel.a1",
         "'a1' is a state of sub-population A, not of blue.B"),
        ("initial: {b1: 0.5, b2: 0.5}", "initial: {b1: 0.5, b2: 0.4}", "b2: 0.4",
         "blue.populations.B.initial", "sums to 0.9, not 1 (tolerance 1e-9)"),
        ("blue:\n  populations:", "blue:\n  states: [z]\n  populations:", "states: [z]",
         "blue.states", "a team written with populations: has no states of its own (give it "
         "under each sub-population)"),
        ("      share: 0.4", "      share: 0.4\n      colour: red", "colour: red",
         "blue.populations.A.colour",
         "unknown key (allowed here: states, actions, initial, kernel, share)"),
        ("reward:", "solver: {resolution: {blue: {A: 3, C: 4}, red: 3}}\nreward:",
         "solver:", "solver.resolution.blue.C", "'C' is not a sub-population of blue (A, B)"),
        ("reward:", "solver: {resolution: {blue: {A: 3}, red: 3}}\nreward:",
         "solver:", "solver.resolution.blue",
         "no resolution for B (give every sub-population, or one R for the team)"),
        ("reward:", "solver: {resolution: {blue: 3, red: {y: 3}}}\nreward:",
         "solver:", "solver.resolution.red", "red has no sub-populations: give one resolution R"),
        ("reward:", "solver: {resolution: {blue: {A: 0, B: 3}, red: 3}}\nreward:",
         "solver:", "solver.resolution.blue.A", "should be greater than or equal to 1"),
    ],
)  # fmt: skip
def test_format_refusals_name_the_place(
    old: str, new: str, fragment: str, where: str, message: str
) -> None:
    text = SUB.replace(old, new, 1)
    want = f"{PATH}:{line_of(text, fragment)}: {where}: {message}"
    got = problems(text)
    assert any(p.startswith(want) for p in got), (want, got)


def test_an_empty_map_of_sub_populations_is_refused() -> None:
    text = SUB[: SUB.index("blue:")] + "blue:\n  populations: {}\n" + SUB[SUB.index("red:") :]
    assert problems(text) == [f"{PATH}:5: blue.populations: needs at least one sub-population"]


def test_plain_teams_keep_their_messages() -> None:
    plain = "blue:\n  states: [x]\n  colour: 1\n"
    text = SUB[: SUB.index("blue:")] + plain + SUB[SUB.index("red:") :]
    got = problems(text)
    allowed = "populations, states, actions, initial, kernel"
    assert f"{PATH}:6: blue.colour: unknown key (allowed here: {allowed})" in got
    assert f"{PATH}:4: blue.actions: required key is missing" in got


def test_validate_lists_the_sub_populations(write_game) -> None:  # type: ignore[no-untyped-def]
    code, out, _ = invoke("validate", write_game(SUB))
    assert code == 0
    assert "blue: 2 sub-populations (shares A 0.4, B 0.6), 4 states in all" in out
    assert "  A (share 0.4): 2 states (a1, a2), 2 actions (u1, u2), 2 pure local policies" in out
    assert "    initial mu0[B] = [0.5, 0.5]; grid: resolution 20, 21 points" in out
    assert "  grid: 21 x 21 = 441 points (the product of the sub-populations' grids)" in out
    assert "joint grid: 441 x 101 = 44541 mean-field pairs (resolution 20/100" in out


# --------------------------------------------------------------------------- grids, interpolation
def test_product_grid_is_lexicographic_in_the_factors() -> None:
    b = compile_game(SUB, PATH).blue
    grid = product.team_grid(b, (2, 3))
    assert grid.shape == (12, 4)
    want = [[*a, *c] for a in [[0, 1], [0.5, 0.5], [1, 0]] for c in
            [[0, 1], [1 / 3, 2 / 3], [2 / 3, 1 / 3], [1, 0]]]  # fmt: skip
    np.testing.assert_allclose(grid, want, atol=0)
    np.testing.assert_array_equal(product.factor_indices(b, (2, 3), np.arange(12))[5], [1, 1])
    assert product.team_grid_size(b, 4) == 25 and product.describe(b, (2, 3)) == "A=2,B=3"


def test_tensor_product_interpolation_is_exact_for_multi_affine_functions() -> None:
    # f(mu_A, mu_B) = (a . mu_A)(b . mu_B) + c . mu_A + d . mu_B is affine in each block, so
    # the Kuhn interpolation of each factor (exact for affine functions) and their tensor
    # product reproduce it at every point up to rounding.
    rng = np.random.default_rng(0)
    g = random_product_game(0, [(3, 1), (2, 1)], [(2, 1)])
    team, Rs = g.blue, (4, 5)
    a, b, c, d = rng.normal(size=3), rng.normal(size=2), rng.normal(size=3), rng.normal(size=2)

    def f(x: np.ndarray) -> np.ndarray:
        return (x[..., :3] @ a) * (x[..., 3:] @ b) + x[..., :3] @ c + x[..., 3:] @ d

    grid = product.team_grid(team, Rs)
    pts = np.concatenate([rng.dirichlet(np.ones(3), 50), rng.dirichlet(np.ones(2), 50)], axis=1)
    idx, w = product.product_kuhn(pts, team, Rs)
    assert idx.shape == (50, 6) and (w >= 0).all() and np.allclose(w.sum(axis=1), 1, atol=1e-15)
    np.testing.assert_allclose(product.interpolate(f(grid), pts, team, Rs), f(pts), atol=1e-13)
    # the reference's enumeration of the stencil gives the same entries
    ref = product_stencil(team, Rs, pts[7])
    assert [(int(i), float(x)) for i, x in zip(idx[7], w[7], strict=True)] == ref
    # one factor: the simplex's own interpolation
    one = random_product_game(1, [(3, 1)], [(2, 1)]).blue
    i1, w1 = product.product_kuhn(pts[:, :3], one, 4)
    i2, w2 = kuhn_weights(pts[:, :3], 4)
    assert np.array_equal(i1, i2) and np.array_equal(w1, w2)


# --------------------------------------------------------------------------- (a) one sub-population
def _as_one_population(text: str, team: str) -> str:
    """``text`` with ``team`` written as ``populations: {only: {share: 1, ...}}``: the same
    team, its keys moved one level down."""
    lines = text.splitlines()
    start = lines.index(f"{team}:")
    end = next(i for i in range(start + 1, len(lines)) if lines[i] and not lines[i][0].isspace())
    body = ["    " + x if x.strip() else x for x in lines[start + 1 : end]]
    head = [f"{team}:", "  populations:", "    only:", "      share: 1"]
    return "\n".join([*lines[:start], *head, *body, *lines[end:]]) + "\n"


@pytest.mark.parametrize(
    ("game", "R"),
    [("games/example1.yaml", 12), ("bench/games/three_state_coupled.yaml", 5),
     ("bench/games/three_state_independent.yaml", 5), ("games/example2.yaml", 9)],
)  # fmt: skip
def test_one_sub_population_is_todays_solver_bit_for_bit(game: str, R: int) -> None:
    text = (ROOT / game).read_text()
    both = _as_one_population(_as_one_population(text, "blue"), "red")
    plain, written = compile_game(text, "a.yaml"), compile_game(both, "b.yaml")
    assert written.blue.written_populations and not written.blue.is_product
    s1, s2 = solve(plain, R, R), solve(written, R, R)
    for a, b in ((s1.lower, s2.lower), (s1.upper, s2.upper), (s1.grid_blue, s2.grid_blue)):
        assert np.array_equal(a, b)
    for name, p in s1.policies.items():
        assert np.array_equal(p.target, s2.policies[name].target)
        assert np.array_equal(p.local, s2.policies[name].local)  # type: ignore[arg-type]
    assert s2.resolutions_blue == (R,) and s1.resolutions_blue is None


def test_one_sub_population_is_todays_stationary_solver_bit_for_bit() -> None:
    text = (GAMES / "example1_discounted.yaml").read_text()
    written = compile_game(_as_one_population(text, "blue"), "b.yaml")
    s1, s2 = solve(compile_game(text, "a.yaml"), 10, 10), solve(written, 10, 10)
    assert np.array_equal(s1.lower, s2.lower) and np.array_equal(s1.upper, s2.upper)
    assert s1.convergence is not None and s2.convergence is not None
    assert s1.convergence.iterations == s2.convergence.iterations


# --------------------------------------------------------------------------- (b) separable games
SEPARABLE = """\
name: separable
horizon: 3
rho: 0.5
blue:
  populations:
    A:
      share: 0.3
      states: [a1, a2]
      actions: [u1, u2]
      kernel:
        a1: {u1: {a1: "0.6 + 0.3*mu[a2]", a2: "0.4 - 0.3*mu[a2]"}, u2: {a2: 1}}
        a2: {u1: {a2: "0.8", a1: "0.2"}, u2: {a1: "0.5*mu[a1]", a2: "1 - 0.5*mu[a1]"}}
    B:
      share: 0.7
      states: [b1, b2, b3]
      actions: [w1, w2]
      kernel:
        b1: {w1: {b2: 1}, w2: {b1: "0.5 + 0.4*mu[b3]", b3: "0.5 - 0.4*mu[b3]"}}
        b2: {w1: {b3: 1}, w2: {b1: 0.3, b2: 0.7}}
        b3: {w1: {b1: "mu[b2]", b3: "1 - mu[b2]"}, w2: {b3: 1}}
red:
  states: [y]
  actions: [v]
  kernel:
    y: {v: {y: 1}}
reward:
  default: "RA + RB"
  3: "2*(RA + RB)"
define:
  RA: "(mu[a1] - 0.3)**2 - 0.5*mu[a2]"
  RB: "mu[b2]*mu[b3] + 0.2*sqrt(mu[b1] + 0.01)"
"""


def _alone(text: str, keep: str) -> str:
    """The single-population game of sub-population ``keep`` (the other's reward part 0)."""
    lines = text.splitlines()
    a = lines.index(f"    {keep}:")
    rows = []
    for x in lines[a + 1 :]:
        if not x.startswith("      "):
            break
        rows.append(x[4:])
    rows = [x for x in rows if not x.strip().startswith("share:")]
    head = text[: text.index("blue:")]
    tail = text[text.index("red:") :]
    other = "RB" if keep == "A" else "RA"
    tail = "\n".join(f'  {other}: "0"' if x.startswith(f"  {other}:") else x
                     for x in tail.splitlines())  # fmt: skip
    return head + "blue:\n" + "\n".join(rows) + "\n" + tail + "\n"


def test_independent_sub_populations_against_a_team_that_cannot_act_sum_up() -> None:
    # The reward is r_t = a_t(mu_A) + b_t(mu_B), A's kernel depends on mu_A only and B's on mu_B
    # only, and Red has one state and one action (C_nu = {nu}: its grid point and its vertex,
    # the same point). Claim: J_t(mu_A, mu_B) = J^A_t(mu_A) + J^B_t(mu_B), with J^A, J^B the
    # solves of A alone (reward a_t) and of B alone (reward b_t), lower = upper.
    # Induction from t = T (J_T = r_T splits). At t < T a candidate of the product team is a
    # pair (x, y) of a candidate x of A's set at mu_A and y of B's at mu_B, those sets being the
    # single-population solves' own (each block's kernel and distribution are the same). The
    # tensor-product interpolation of J_{t+1} at (x, y) is
    #   sum_i sum_j wA_i wB_j (J^A(i) + J^B(j)) = sum_i wA_i J^A(i) + sum_j wB_j J^B(j)
    # because each factor's weights sum to 1: Jhat(x, y) = Jhat^A(x) + Jhat^B(y). The max over a
    # product of candidate sets of a sum of a function of x and one of y is the sum of the
    # maxes, and the min over Red's single point changes nothing: the claim at t. So the
    # tables agree up to floating-point rounding only (the weights' products and sums in
    # another order, and sum-to-1 within a few ulp): 1e-12 on values of order 1 over T = 3.
    g = compile_game(SEPARABLE, "s.yaml")
    gA = compile_game(_alone(SEPARABLE, "A"), "a.yaml")
    gB = compile_game(_alone(SEPARABLE, "B"), "b.yaml")
    RA, RB = 9, 5
    sol = solve(g, (RA, RB), 1)
    sA, sB = solve(gA, RA, 1), solve(gB, RB, 1)
    GA, GB = sA.grid_blue.shape[0], sB.grid_blue.shape[0]
    assert sol.lower.shape == (4, GA * GB, 1)
    want = sA.lower[:, :, None, 0] + sB.lower[:, None, :, 0]  # (T+1, GA, GB)
    np.testing.assert_allclose(sol.lower[..., 0].reshape(4, GA, GB), want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sol.upper, sol.lower, rtol=0, atol=1e-12)
    # and off the grid: the one-step values at an exact pair add up too
    mu = np.array([0.37, 0.63, 0.2, 0.5, 0.3])
    v = one_step(g, sol, 0, mu, np.ones(1), "lower").value
    va = one_step(gA, sA, 0, mu[:2], np.ones(1), "lower").value
    vb = one_step(gB, sB, 0, mu[2:], np.ones(1), "lower").value
    assert abs(v - (va + vb)) <= 1e-12


# --------------------------------------------------------------------------- (c) the reference
@pytest.mark.parametrize(
    ("seed", "blue", "red", "Rb", "Rr", "T", "coupled"),
    [
        (3, [(2, 2), (2, 2)], [(2, 2)], (2, 2), (1,), 2, True),
        pytest.param(4, [(2, 2), (2, 1)], [(2, 1), (2, 2)], (2, 2), (2, 1), 1, True,
                     marks=pytest.mark.slow),
        (5, [(3, 2), (2, 2)], [(2, 2)], (2, 1), (2,), 1, True),
        pytest.param(6, [(2, 2), (2, 2), (2, 2)], [(2, 2)], (1, 2, 1), (2,), 1, True,
                     marks=pytest.mark.slow),
        # kernels that ignore the opponent: the shared whole-grid max-min on product sets
        pytest.param(7, [(2, 2), (3, 2)], [(2, 2), (2, 2)], (2, 1), (2, 1), 1, False,
                     marks=pytest.mark.slow),
    ],
)  # fmt: skip
def test_product_solver_matches_the_slow_reference(
    seed: int, blue: list[tuple[int, int]], red: list[tuple[int, int]], Rb: tuple[int, ...],
    Rr: tuple[int, ...], T: int, coupled: bool,
) -> None:  # fmt: skip
    g = random_product_game(seed, blue, red, horizon=T, coupled=coupled)
    assert coupled == (g.blue.uses_nu or g.red.uses_mu)
    lo, up = reference_solve_product(g, Rb, Rr)
    sol = solve(g, Rb, Rr)
    # the same candidate tuples and interpolation; the reference finds vertices by LPs on
    # images rounded to 12 decimals (as tests/test_solver.py's reference check), hence 1e-10
    np.testing.assert_allclose(sol.lower, lo, rtol=0, atol=1e-10)
    np.testing.assert_allclose(sol.upper, up, rtol=0, atol=1e-10)


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_product_properties_on_random_games(seed: int) -> None:
    """lower <= upper; every local policy is a block policy on its sub-population's own
    action slots and reproduces its target's block of every sub-population (to 1e-9 in L1)."""
    g = random_product_game(seed, [(2, 2), (3, 2)], [(2, 2), (2, 1)], horizon=2)
    Rb, Rr = (3, 2), (2, 3)
    sol = solve(g, Rb, Rr)
    assert (sol.lower <= sol.upper + 1e-12).all()
    gb, gr = sol.grid_blue, sol.grid_red
    i, j = np.divmod(np.arange(gb.shape[0] * gr.shape[0]), gr.shape[0])
    for t in range(2):
        F = g.blue_kernel(t, gb[i], gr[j])
        G = g.red_kernel(t, gb[i], gr[j])
        for name, P, m, team in (("blue_maxmin", F, gb[i], g.blue),
                                 ("blue_minmax_reply", F, gb[i], g.blue),
                                 ("red_minmax", G, gr[j], g.red),
                                 ("red_maxmin_reply", G, gr[j], g.red)):  # fmt: skip
            tab = sol.policies[name]
            target = tab.target[t].reshape(i.size, -1)
            local = tab.local[t].reshape(i.size, team.n_states, team.n_actions)  # type: ignore[union-attr]
            assert (local[~team.available[None].repeat(i.size, 0)] == 0).all()
            assert np.allclose(local.sum(axis=2), 1, atol=1e-12)
            for p in team.populations:
                np.testing.assert_allclose(target[:, p.states].sum(axis=1), 1, atol=1e-12)
                block = P[:, p.states][:, :, p.actions][..., p.states]
                reached = reproduce(block, m[:, p.states], local[:, p.states][:, :, p.actions])
                err = np.abs(reached - target[:, p.states]).sum(axis=1)
                assert err.max() <= 1e-9, (name, t, p.name, err.max())


def test_kernel_matches_the_numpy_reference_on_product_sets() -> None:
    g = random_product_game(21, [(2, 2), (3, 2)], [(2, 2), (2, 2)], horizon=2)
    sol = solve(g, (4, 3), (3, 4), policies="none")
    Rb, Rr = solver_resolutions(g, (4, 3), (3, 4))
    gb, gr = _grids(g, Rb, Rr)
    i, j = np.divmod(np.arange(gb.shape[0] * gr.shape[0]), gr.shape[0])
    sb = _side(g, g.blue, 1, gb[i], gr[j], Rb)
    sr = _side(g, g.red, 1, gb[i], gr[j], Rr)
    ids = np.arange(i.size)
    J = np.ascontiguousarray(sol.lower[2])
    JU = np.ascontiguousarray(-sol.upper[2].T)
    for Jx, A, B in ((J, sb, sr), (JU, sr, sb)):
        fast = maxmin(Jx, ids, ids, A.packed(), B.packed())
        ref = maxmin_numpy(Jx, ids, ids, A.packed(), B.packed())
        np.testing.assert_allclose(fast[0], ref[0], rtol=0, atol=1e-14)
        np.testing.assert_array_equal(fast[1], ref[1])
        np.testing.assert_array_equal(fast[2], ref[2])


def test_one_step_at_an_exact_pair_is_the_enumeration_there() -> None:
    g = random_product_game(31, [(2, 2), (2, 2)], [(2, 2)], horizon=1)
    Rb, Rr = (3, 4), (5,)
    sol = solve(g, Rb, Rr)
    mu = np.array([0.31, 0.69, 0.77, 0.23])
    nu = np.array([0.42, 0.58])
    for kind in ("lower", "upper"):
        step = one_step(g, sol, 0, mu, nu, kind)
        cb = product_candidates(g.blue, g.blue_kernel(0, mu[None], nu[None])[0], mu, Rb)
        cr = product_candidates(g.red, g.red_kernel(0, mu[None], nu[None])[0], nu, Rr)
        J = sol.lower[1] if kind == "lower" else sol.upper[1]
        M = np.array([[sum(wa * sum(wb * J[a, b] for b, wb in product_stencil(g.red, Rr, y))
                           for a, wa in product_stencil(g.blue, Rb, x)) for y in cr]
                      for x in cb])  # fmt: skip
        inner = M.min(axis=1).max() if kind == "lower" else M.max(axis=0).min()
        r = g.reward(0, mu[None], nu[None])[0]
        assert abs(step.value - (r + inner)) <= 1e-10  # vertices rounded by the reference
        # the chosen pair is a candidate pair attaining it
        reached = reproduce(g.blue_kernel(0, mu[None], nu[None]), mu[None], step.blue_local[None])
        np.testing.assert_allclose(reached[0], step.blue_target, atol=1e-9)
    traj = mftg_trajectory(g, sol, mu, nu)
    assert len(traj) == 2 and np.allclose(np.add.reduceat(traj[1]["mu"], [0, 2]), 1)


def mftg_trajectory(g: CompiledGame, sol: object, mu: np.ndarray, nu: np.ndarray) -> list:  # type: ignore[type-arg]
    from mftg_cli.coordinator.solver import trajectory

    return trajectory(g, sol, mu, nu, "lower")  # type: ignore[arg-type]


# --------------------------------------------------------------------------- the infinite horizon
def test_a_discounted_game_of_sub_populations_needs_no_code_of_its_own() -> None:
    # plain value iteration from J = r is, sweep for sweep, the finite game with the discount
    # (tests/test_stationary.py's identity), here through the product sets
    g = random_product_game(41, [(2, 2), (2, 2)], [(2, 2)], horizon=1)
    base = g.reward_fn
    inf = dataclasses.replace(g, horizon=None, discount=0.6,
                              reward_fn=lambda t, mu, nu: base(0, mu, nu))  # fmt: skip
    sol = solve_stationary(inf, (3, 4), 5, tolerance=1e-4, evaluations=False)
    assert sol.convergence is not None and sol.resolutions_blue == (3, 4)
    k = sol.convergence.iterations
    fin = solve(dataclasses.replace(inf, horizon=k), (3, 4), 5)
    np.testing.assert_array_equal(fin.lower[0], sol.lower)
    np.testing.assert_array_equal(fin.upper[0], sol.upper)
    fast = solve(inf, (3, 4), 5, tolerance=1e-9)
    assert fast.policies["blue_maxmin"].target.shape == (20, 6, 4)


# --------------------------------------------------------------------------- results file
@pytest.fixture(scope="module")
def sub_result(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("sub") / "sub.h5"
    g = compile_game(SUB, "sub.yaml")
    write_solution(solve(g, (4, 3), 5), g, path)
    return path


def test_results_file_round_trip(sub_result: Path) -> None:
    sol, g = read_solution(sub_result)
    assert sol.resolutions_blue == (4, 3) and sol.resolution_blue == 4
    assert sol.resolutions_red is None and sol.resolution_red == 5
    assert sol.grid_blue.shape == (20, 4)
    with h5py.File(sub_result) as f:
        pops = json.loads(f.attrs["populations"])
    assert pops == {"blue": [
        {"name": "A", "share": 0.4, "states": ["a1", "a2"], "resolution": 4},
        {"name": "B", "share": 0.6, "states": ["b1", "b2"], "resolution": 3},
    ]}  # fmt: skip
    info = describe(sub_result)
    assert info["populations"]["blue"][1]["grid_points"] == 4  # type: ignore[index]
    assert info["grid_points"] == {"blue": 20, "red": 6}
    again = solve(g, sol.team_resolution("blue"), sol.team_resolution("red"))
    assert np.array_equal(again.lower, sol.lower)


def _tampered(src: Path, dst: Path, change: object) -> Path:
    dst.write_bytes(src.read_bytes())
    with h5py.File(dst, "r+") as f:
        change(f)  # type: ignore[operator]
    return dst


def _set_pops(f: h5py.File, edit: object) -> None:
    pops = json.loads(f.attrs["populations"])
    edit(pops)  # type: ignore[operator]
    f.attrs["populations"] = json.dumps(pops)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda f: f.attrs.__delitem__("populations"),
         "attribute 'populations' is missing or lacks blue"),
        (lambda f: _set_pops(f, lambda p: p["blue"][1].__setitem__("resolution", 2)),
         "/grid/blue has shape (20, 4), but its sub-populations (attribute 'populations') give "
         "(15, 4)"),
        (lambda f: _set_pops(f, lambda p: p["blue"][0].__setitem__("resolution", 5)),
         "blue's largest resolution is 5, but resolution_blue is 4"),
        (lambda f: _set_pops(f, lambda p: p["blue"][0].__setitem__("name", "Z")),
         "attribute 'populations' does not match its game's sub-populations of blue (A 0.4, "
         "B 0.6)"),
        (lambda f: _set_pops(f, lambda p: p["blue"][0].__setitem__("resolution", True)),
         "attribute 'populations': blue[0] is not {name, share in (0, 1], states, resolution"),
        (lambda f: _set_pops(f, lambda p: p.__setitem__("red", p["blue"])),
         "red's largest resolution is 4, but resolution_red is 5"),
        (lambda f: f.attrs.__setitem__("populations", "[1, 2]"),
         "attribute 'populations' is not a JSON object"),
        (lambda f: f.attrs.__setitem__("populations", 7),
         "attribute 'populations' is 7, not text"),
        (lambda f: f["grid/blue"].__setitem__((3, 0), 0.123),
         "/grid/blue is not the product of the sub-populations' grids of resolutions 4, 3"),
    ],
)  # fmt: skip
def test_a_damaged_populations_record_is_refused(
    sub_result: Path, tmp_path: Path, change: object, message: str
) -> None:
    """Every damage is refused by the full read and by ``mftg inspect`` (exit 2, one line
    each): inspect, too, compares the record with the embedded game (issue 27)."""
    bad = _tampered(sub_result, tmp_path / "bad.h5", change)
    with pytest.raises(UserError) as e:
        read_solution(bad)
    seen = list(e.value.problems)
    code, _, err = invoke("inspect", bad)
    assert "Traceback" not in err and code == 2, err
    seen += err.splitlines()
    assert any(message in p for p in seen), seen


# --------------------------------------------------------------------------- commands, API
def test_solve_command_resolutions_per_sub_population(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "tk.h5"
    data = invoke_json("solve", GAMES / "two_kinds.yaml", "-r", "blue.fast=4,blue.slow=3,red=5",
                       "-o", out)  # fmt: skip
    assert data["resolution"] == {"blue": 4, "red": 5}
    assert data["grid_points"] == {"blue": 20, "red": 6}
    assert [(p["name"], p["resolution"], p["grid_points"]) for p in data["populations"]["blue"]] \
        == [("fast", 4, 5), ("slow", 3, 4)]  # type: ignore[index]
    assert abs(sum(data["trajectories"]["maxmin"][1]["mu"][:2]) - 1) < 1e-12  # type: ignore[index]
    code, text, _ = invoke("inspect", out)
    assert code == 0 and "blue populations  fast (share 0.3, 2 states f1, f2, resolution 4" in text
    # a team not named keeps the file's resolution; a sub-population not named too
    data = invoke_json("solve", GAMES / "two_kinds.yaml", "-r", "blue.slow=2,red=3", "-o", out)
    assert [p["resolution"] for p in data["populations"]["blue"]] == [40, 2]  # type: ignore[index]
    monkeypatch.chdir(tmp_path)  # the default output goes to results/ of the working folder
    code, _, _ = invoke("solve", GAMES / "two_kinds.yaml", "-r", "blue.slow=2,red=3", "-q")
    assert code == 0 and (tmp_path / "results" / "two_kinds-rfast40.slow2-3.h5").exists()


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("blue.fast=4,blue.medium=3", "--resolution: 'medium' is not a sub-population of blue "
         "(fast, slow)"),
        ("red.y=3", "--resolution: red has no sub-populations (give one resolution R)"),
        ("green=3", "--resolution: 'green' is not a team (blue or red) in 'green=3'"),
        ("blue.fast=0", "--resolution: blue.fast: must be a positive integer, not 0"),
        ("blue.fast=x", "--resolution: 'x' is not a positive integer in 'blue.fast=x'"),
        ("blue=3,blue=4", "--resolution: blue is given a resolution twice"),
        ("blue.fast=3,blue.fast=4", "--resolution: blue.fast is given twice"),
        ("blue", "--resolution/-r: invalid value: 'blue' is not a positive integer or "
         "TEAM[.SUBPOPULATION]=R"),
    ],
)  # fmt: skip
def test_bad_resolution_options_are_one_line(value: str, message: str, tmp_path: Path) -> None:
    code, _, err = invoke("solve", GAMES / "two_kinds.yaml", "-r", value, "-o", tmp_path / "x.h5")
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err, err


def test_api_solve_takes_resolutions_per_sub_population() -> None:
    import mftg_cli as mftg

    g = load_game(GAMES / "two_kinds.yaml")
    sol = mftg.solve(g, blue_resolution={"fast": 4, "slow": 3}, red_resolution=5)
    assert sol.resolutions_blue == (4, 3) and sol.lower.shape == (3, 20, 6)
    sol2 = mftg.solve(g, resolution={"blue": {"fast": 4, "slow": 3}, "red": 5})
    assert np.array_equal(sol.lower, sol2.lower)
    with pytest.raises(mftg.UserError, match="not a sub-population of blue"):
        mftg.solve(g, blue_resolution={"fast": 4, "quick": 3})


@pytest.mark.slow
def test_sweep_sets_a_share_and_a_sub_populations_number(tmp_path: Path) -> None:
    from mftg_cli.runtime.variants import plan_sweep

    plan = plan_sweep(GAMES / "two_kinds.yaml",
                      ["blue.populations.fast.share=0.2,0.5", "blue.populations.slow.share=0.8,0.5",
                       "blue.populations.slow.initial.s1=0.9,0.5",
                       "blue.populations.slow.initial.s2=0.1,0.5"], zip_axes=True)  # fmt: skip
    assert len(plan.variants) == 2
    for v, (a, b, s1) in zip(plan.variants, [(0.2, 0.8, 0.9), (0.5, 0.5, 0.5)], strict=True):
        g = compile_game(v.text, "v.yaml")
        assert [p.share for p in g.blue.populations] == [a, b]
        assert g.blue.populations[1].initial is not None
        assert g.blue.populations[1].initial[0] == s1
    code, out, err = invoke("sweep", GAMES / "two_kinds.yaml", "--set",
                            "blue.populations.fast.share=0.2,0.5", "--set",
                            "blue.populations.slow.share=0.8,0.5", "--zip", "-r", "3,4",
                            "-o", tmp_path / "sw", "--json")  # fmt: skip
    assert code == 0, err
    rows = json.loads(out)["rows"]
    assert [r["status"] for r in rows] == ["ok", "ok"]
    # one share alone breaks the sum: that variant is refused where it is written
    code, out, err = invoke("sweep", GAMES / "two_kinds.yaml", "--set",
                            "blue.populations.fast.share=0.2", "-r", "3", "-o", tmp_path / "s2",
                            "--json")  # fmt: skip
    rows = json.loads(out)["rows"]
    assert rows[0]["status"] == "failed" and "the shares sum to 0.9" in rows[0]["message"]


def test_shipped_two_kinds_game_solves() -> None:
    g = load_game(GAMES / "two_kinds.yaml")
    assert g.default_resolution == ((40, 40), 100)
    assert [p.name for p in g.blue.populations] == ["fast", "slow"]
    sol = solve(g, 6, 8)
    assert sol.lower.shape == (3, 49, 9) and (sol.lower <= sol.upper + 1e-12).all()
    assert g.blue.initial is not None and g.red.initial is not None
    lo = one_step(g, sol, 0, g.blue.initial, g.red.initial, "lower").value
    up = one_step(g, sol, 0, g.blue.initial, g.red.initial, "upper").value
    assert 0 < lo <= up < 1


def test_sub_populations_in_itertools_order() -> None:
    # the product grid's order is itertools.product's (the first sub-population slowest)
    b = compile_game(SUB, PATH).blue
    want = [np.concatenate(c) for c in itertools.product(
        product.product_grid([2], [2]), product.product_grid([2], [3]))]  # fmt: skip
    np.testing.assert_array_equal(product.team_grid(b, (2, 3)), want)


def test_a_plain_teams_one_population_follows_the_team() -> None:
    g = load_game(GAMES / "example1.yaml")
    (p,) = g.blue.populations
    assert (p.name, p.share, p.states, p.actions) == ("blue", 1.0, slice(0, 2), slice(0, 2))
    t = dataclasses.replace(g.blue, initial=np.array([0.5, 0.5]))
    assert t.populations[0].initial is not None and t.populations[0].initial.tolist() == [0.5, 0.5]
    assert team_split(g.blue, 7) == (7,) and not g.blue.is_product
