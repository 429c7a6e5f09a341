"""The shipped games load and match the paper; random valid game files compile to stochastic
kernels equal to a direct numpy computation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mftg_cli.coordinator.simplex import simplex_grid
from mftg_cli.game.compile import compile_game, load_game
from mftg_cli.game.compiled import CompiledGame, check_stochastic

from .conftest import FINITE_GAMES, GAMES_DIR

SHIPPED = FINITE_GAMES


def test_the_paper_games_are_shipped() -> None:
    names = {p.stem for p in SHIPPED}
    assert {"example1", "example2", "two_node", "pairwise", "discontinuous"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_game_loads(path: Path) -> None:
    g = load_game(path)
    assert g.name == path.stem and g.description and g.default_resolution is not None
    assert g.blue.initial is not None and g.red.initial is not None
    assert g.source_text == path.read_text()


def _at(g: CompiledGame, mu: list[float], nu: list[float], t: int = 0) -> tuple[np.ndarray, ...]:
    m, n = np.array([mu]), np.array([nu])
    return g.blue_kernel(t, m, n)[0], g.red_kernel(t, m, n)[0]


def test_two_node_move_probability_is_0625() -> None:
    # Paper, section "Examples": both Blue agents apply u2 at mu = [1, 0], nu = [0.5, 0.5];
    # "the probability of an individual Blue agent transitioning to node 2 is 0.625".
    g = load_game(GAMES_DIR / "two_node.yaml")
    F, _ = _at(g, [1, 0], [0.5, 0.5])
    assert F[0, 1, 1] == pytest.approx(0.625, abs=1e-12)
    # ... and the next empirical distribution of N1 = 2 agents: 0.14, 0.47, 0.39; value 0.63.
    p = F[0, 1, 1]
    probs = [(1 - p) ** 2, 2 * p * (1 - p), p**2]
    np.testing.assert_allclose(probs, [0.14, 0.47, 0.39], atol=0.005)
    value = 0.5 * probs[1] + probs[2]  # = p: the paper's 0.63 is 0.625 rounded half up
    assert value == pytest.approx(p) and abs(value - 0.63) <= 0.005 + 1e-12
    assert g.horizon == 1 and g.rho == 0.5


@pytest.mark.parametrize(("mu1", "nu1"), [(0.96, 0.04), (0.3, 0.8), (0.0, 1.0), (0.5, 0.5)])
def test_example1_kernels_match_the_paper(mu1: float, nu1: float) -> None:
    # Paper, section "Numerical Example 1", rho = 0.6; formulas typed here from the text.
    g = load_game(GAMES_DIR / "example1.yaml")
    rho, mu2, nu2 = 0.6, 1 - mu1, 1 - nu1
    F, G = _at(g, [mu1, mu2], [nu1, nu2])
    a1, a2 = rho * mu1 - (1 - rho) * nu1, rho * mu2 - (1 - rho) * nu2
    b1, b2 = (1 - rho) * nu1 - rho * mu1, (1 - rho) * nu2 - rho * mu2
    want_F = [
        [[0.5 * (1 + a1), 0.5 * (1 - a1)], [0.5 * (1 - 0.3 * a1), 0.5 * (1 + 0.3 * a1)]],
        [[0.5 * (1 - a2), 0.5 * (1 + a2)], [0.5 * (1 + 0.3 * a2), 0.5 * (1 - 0.3 * a2)]],
    ]
    want_G = [
        [[0.5 * (1 + b1), 0.5 * (1 - b1)], [0.5 * (1 - 0.3 * b1), 0.5 * (1 + 0.3 * b1)]],
        [[0.5 * (1 - b2), 0.5 * (1 + b2)], [0.5 * (1 + 0.3 * b2), 0.5 * (1 - 0.3 * b2)]],
    ]
    np.testing.assert_allclose(F, want_F, atol=1e-14)
    np.testing.assert_allclose(G, want_G, atol=1e-14)
    m, n = np.array([[mu1, mu2]]), np.array([[nu1, nu2]])
    assert [float(g.reward(t, m, n)[0]) for t in range(3)] == [0.0, 0.0, pytest.approx(mu2)]
    assert g.rho == rho and g.default_resolution == (500, 500)
    assert g.blue.initial is not None and g.red.initial is not None
    np.testing.assert_allclose(g.blue.initial, np.array([0.96, 0.04]))
    np.testing.assert_allclose(g.red.initial, np.array([0.04, 0.96]))


def test_example2_red_leak_is_time_dependent() -> None:
    # Paper, section "Numerical Example 2" (with the README's fix: g_1(y1 | y2, v2) = leak).
    g = load_game(GAMES_DIR / "example2.yaml")
    c = 1 / np.sqrt(2)
    _, G0 = _at(g, [1, 0], [0.6, 0.4], t=0)
    _, G1 = _at(g, [1, 0], [0.6, 0.4], t=1)
    _, G1c = _at(g, [c, 1 - c], [0.6, 0.4], t=1)
    leak = min(5 * ((1 - c) ** 2 + (0 - (1 - c)) ** 2), 1)
    np.testing.assert_allclose(G0[1, 1], [0, 1], atol=1e-15)
    np.testing.assert_allclose(G1[1, 1], [leak, 1 - leak], atol=1e-14)
    np.testing.assert_allclose(G1c[1, 1], [0, 1], atol=1e-14)
    assert not (g.blue.uses_mu or g.blue.uses_nu or g.blue.uses_t)
    assert g.red.uses_mu and g.red.uses_t and not g.red.uses_nu
    assert float(g.reward(2, np.array([[1, 0]]), np.array([[0.6, 0.4]]))[0]) == -0.6


def test_discontinuous_reward_is_never_attained_on_a_grid() -> None:
    # Paper, appendix "Discontinuous Reward Example": the indicator of (1/sqrt 3, 1 - 1/sqrt 3).
    g = load_game(GAMES_DIR / "discontinuous.yaml")
    target = np.array([[1 / np.sqrt(3), 1 - 1 / np.sqrt(3)]])
    assert float(g.reward(1, target, np.array([[1.0]]))[0]) == 1.0
    grid = simplex_grid(2, 200)
    assert not g.reward(1, grid, np.ones((len(grid), 1))).any()
    assert not g.reward(0, target, np.array([[1.0]])).any()
    assert g.blue.available.tolist() == [[True, True, False, False], [False, False, True, True]]
    assert len(g.blue.pure_policies) == 4 and g.red.n_states == g.red.n_actions == 1


def _pairwise_tables() -> tuple[np.ndarray, np.ndarray]:
    """``herd[x, u, z, x']`` and ``block[x, u, w, x']`` as the pairwise game's description says."""
    herd, block = np.zeros((3, 2, 3, 3)), np.zeros((3, 2, 3, 3))
    for x in range(3):
        for u in range(2):
            target = x if u == 0 else (x + 1) % 3
            for z in range(3):
                herd[x, u, z, target] += 0.8
                herd[x, u, z, z] += 0.2
                if u == 1 and z == target:
                    block[x, u, z, [target, x]] = 0.5
                else:
                    block[x, u, z, target] = 1.0
    return herd, block


def test_pairwise_is_the_weakly_coupled_form_of_its_pairwise_kernels() -> None:
    # Paper, "Connections to the dynamics": f = rho sum_z mu(z) f1 + (1 - rho) sum_y nu(y) f2.
    g = load_game(GAMES_DIR / "pairwise.yaml")
    herd, block = _pairwise_tables()
    rng = np.random.default_rng(3)
    mu, nu = rng.dirichlet(np.ones(3), 10), rng.dirichlet(np.ones(3), 10)
    rho = g.rho
    F = rho * np.einsum("bz,xuzy->bxuy", mu, herd) + (1 - rho) * np.einsum(
        "bw,xuwy->bxuy", nu, block
    )
    G = rho * np.einsum("bz,xuzy->bxuy", mu, block) + (1 - rho) * np.einsum(
        "bw,xuwy->bxuy", nu, herd
    )
    np.testing.assert_allclose(g.blue_kernel(1, mu, nu), F, atol=1e-14)
    np.testing.assert_allclose(g.red_kernel(1, mu, nu), G, atol=1e-14)
    r1 = np.array([0, 0.5, 1])
    np.testing.assert_allclose(g.reward(0, mu, nu), rho * mu @ r1 - (1 - rho) * nu @ r1, atol=1e-14)


# --------------------------------------------------------------------------- property test
# Random game files whose kernels are affine in (mu, nu) and stochastic by construction:
# f(.|x,u) = (1-w) A[x,u] + w (c sum_z mu(z) Bo[x,u,z] + (1-c) sum_y nu(y) Bx[x,u,y]), with every
# A[x,u], Bo[x,u,z], Bx[x,u,y] a probability vector. The numbers are written with 17 significant
# digits, so the compiled kernel must equal the direct einsum up to rounding (atol 1e-12).


def _stoch(rng: np.random.Generator, *shape: int) -> np.ndarray:
    a = rng.random(shape) + 1e-3
    return a / a.sum(axis=-1, keepdims=True)


def _team_yaml(
    rng: np.random.Generator, team: str, n: int, m: int, n_other: int
) -> tuple[str, dict]:
    s, a = ("x", "u") if team == "blue" else ("y", "v")
    own, other = ("mu", "nu") if team == "blue" else ("nu", "mu")
    o = "y" if team == "blue" else "x"
    A, Bo, Bx = _stoch(rng, n, m, n), _stoch(rng, n, m, n, n), _stoch(rng, n, m, n_other, n)
    w, c = float(rng.uniform(0, 1)), float(rng.uniform(0, 1))
    avail = rng.random((n, m)) < 0.7
    avail[np.arange(n), rng.integers(0, m, n)] = True
    lines = [
        f"{team}:",
        f"  states: [{', '.join(f'{s}{i}' for i in range(n))}]",
        f"  actions: [{', '.join(f'{a}{j}' for j in range(m))}]",
        "  kernel:",
    ]
    for i in range(n):
        lines.append(f"    {s}{i}:")
        for j in range(m):
            if not avail[i, j]:
                continue
            lines.append(f"      {a}{j}:")
            for k in range(n):
                mix_own = " + ".join(f"{Bo[i, j, z, k]:.17g}*{own}[{s}{z}]" for z in range(n))
                mix_other = " + ".join(
                    f"{Bx[i, j, y, k]:.17g}*{other}[{o}{y}]" for y in range(n_other)
                )
                base = f"{(1 - w) * A[i, j, k]:.17g}"
                expr = f"{base} + {w * c:.17g}*({mix_own}) + {w * (1 - c):.17g}*({mix_other})"
                lines.append(f'        {s}{k}: "{expr}"')
    return "\n".join(lines), {"A": A, "Bo": Bo, "Bx": Bx, "w": w, "c": c, "avail": avail}


def _direct(p: dict, own: np.ndarray, other: np.ndarray) -> np.ndarray:
    mix = p["c"] * np.einsum("bz,xuzy->bxuy", own, p["Bo"]) + (1 - p["c"]) * np.einsum(
        "bz,xuzy->bxuy", other, p["Bx"]
    )
    full = (1 - p["w"]) * p["A"][None] + p["w"] * mix
    return np.where(p["avail"][None, :, :, None], full, 0.0)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    nx=st.integers(1, 3),
    nu_=st.integers(1, 3),
    ny=st.integers(1, 3),
    nv=st.integers(1, 3),
    horizon=st.integers(1, 3),
)
def test_random_game_files_compile_to_stochastic_kernels(
    seed: int, nx: int, nu_: int, ny: int, nv: int, horizon: int
) -> None:
    rng = np.random.default_rng(seed)
    blue, pb = _team_yaml(rng, "blue", nx, nu_, ny)
    red, pr = _team_yaml(rng, "red", ny, nv, nx)
    text = f'name: random\nhorizon: {horizon}\nrho: 0.5\n{blue}\n{red}\nreward: "mu[x0] - nu[y0]"\n'
    g = compile_game(text)
    mu, nu = rng.dirichlet(np.ones(nx), 50), rng.dirichlet(np.ones(ny), 50)
    for t in range(horizon):
        F, G = g.blue_kernel(t, mu, nu, check=False), g.red_kernel(t, mu, nu, check=False)
        check_stochastic(g, g.blue, t, mu, nu, F)
        check_stochastic(g, g.red, t, mu, nu, G)
        np.testing.assert_allclose(F, _direct(pb, mu, nu), atol=1e-12)
        np.testing.assert_allclose(G, _direct(pr, nu, mu), atol=1e-12)
    np.testing.assert_array_equal(g.blue.available, pb["avail"])
