"""The game's expressions reach JAX through the one safe expression compiler (issue 29).

:class:`~mftg_cli.learned.jaxgame.JaxGame` rebuilds a compiled game file's parsed expressions
over ``JAX_OPS`` (:meth:`~mftg_cli.game.expressions.Scope.with_ops`); these tests hold its kernels,
rewards, gradients and one step of the dynamics against the numpy game the file compiled to, on
every shipped finite-state game and on random game files written from the draws of
``tests/randgames.py`` (whose Python kernels give a second, independent computation).

Tolerances: kernels and rewards are float64 on both sides and computed by the same closures in
the same order, elementwise, so they agree to rounding (1e-12, absolute and relative; only
``einsum``/summation order and an ulp of a transcendental function may differ). Gradients are
compared with central differences of the numpy functions at ``h = 1e-6``: the truncation error is
``h^2 |f'''| / 6 ~ 1e-12`` and the rounding error ``~ 1e-16 |f| / h ~ 1e-10`` for ``|f| <~ 1``,
so 1e-6 leaves four orders of margin; coordinates within 1e-4 of a kink (``clip``, ``min``,
``where``) are set aside, detected by a central difference at step 1e-4 disagreeing with the
one at 1e-6 by more than 1e-5 (a smooth function's two differ by ``~ 1e-8 |f'''|``).
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

jax = pytest.importorskip("jax")
import jax.numpy as jnp  # noqa: E402

from mftg_cli.errors import UserError  # noqa: E402
from mftg_cli.game.compile import compile_game, load_game  # noqa: E402
from mftg_cli.game.compiled import CompiledGame, Team  # noqa: E402
from mftg_cli.game.expressions import NUMPY_OPS, Scope  # noqa: E402
from mftg_cli.learned.jaxgame import JAX_OPS, JaxGame, enable_x64  # noqa: E402
from tests.randgames import _stoch, random_game  # noqa: E402

enable_x64()

GAMES = Path(__file__).resolve().parents[1] / "games"
SHIPPED = sorted(p.name for p in GAMES.glob("*.yaml") if p.name != "lq_pursuit.yaml")
N_PAIRS = 64
TOL = 1e-12
H, H_KINK, FD_TOL, KINK_TOL = 1e-6, 1e-4, 1e-6, 1e-5


# --- random game files, from the draws of tests/randgames.py ---------------------------------


def _f(v: float) -> str:
    """A float as the shortest text that reads back to the same float64."""
    return repr(float(v))


def _team_yaml(
    rng: np.random.Generator, name: str, S: int, A: int, n_own: int, n_other: int,
    own: str, other: str, own_states: list[str], other_states: list[str], restrict: bool,
) -> tuple[list[str], np.ndarray]:  # fmt: skip
    """The lines of one team, drawn as :func:`tests.randgames.random_team` draws (coupled):
    ``f(y | x, u) = (1-w) A[x,u,y] + w (c sum_z own_z Bo[x,u,z,y] + (1-c) sum_z other_z
    Bx[x,u,z,y])``, written term by term; returns the lines and ``available: (S, A)``."""
    Ak = _stoch(rng, S, A, S)
    Bo = _stoch(rng, S, A, n_own, S)
    Bx = _stoch(rng, S, A, n_other, S)
    w = float(rng.uniform(0.2, 0.8))
    c = float(rng.uniform(0.0, 1.0))
    available = np.ones((S, A), dtype=bool)
    if restrict and A > 1:
        for s in range(S):
            k = int(rng.integers(1, A + 1))
            avail = rng.permutation(A)[:k]
            available[s] = False
            available[s, avail] = True
    init = _stoch(rng, S)
    st = [f"{name[0]}{i + 1}" for i in range(S)]
    ac = [f"{name[0]}a{i + 1}" for i in range(A)]
    lines = [f"{name}:", f"  states: [{', '.join(st)}]", f"  actions: [{', '.join(ac)}]",
             "  initial: {" + ", ".join(f"{s}: {_f(v)}" for s, v in zip(st, init, strict=True))
             + "}", "  kernel:"]  # fmt: skip
    for x in range(S):
        lines.append(f"    {st[x]}:")
        for u in range(A):
            if not available[x, u]:
                continue
            lines.append(f"      {ac[u]}:")
            for y in range(S):
                mo = " + ".join(
                    f"{own}[{own_states[z]}]*{_f(Bo[x, u, z, y])}" for z in range(n_own)
                )
                mx = " + ".join(
                    f"{other}[{other_states[z]}]*{_f(Bx[x, u, z, y])}" for z in range(n_other)
                )
                mix = f"{_f(c)}*({mo}) + (1 - {_f(c)})*({mx})"
                e = f"(1 - {_f(w)})*{_f(Ak[x, u, y])} + {_f(w)}*({mix})"
                lines.append(f'        {st[y]}: "{e}"')
    return lines, available


def random_game_file(
    seed: int, nx: int = 2, nu_: int = 2, ny: int = 2, nv: int = 2, horizon: int | None = 2,
    restrict_actions: bool = False, discount: float = 1.0,
) -> str:  # fmt: skip
    """The game file of ``random_game(seed, ...)`` (coupled): the same draws in the same order,
    the kernels and the bilinear reward written as expressions."""
    rng = np.random.default_rng(seed)
    bs = [f"b{i + 1}" for i in range(nx)]
    rs = [f"r{i + 1}" for i in range(ny)]
    blue, _ = _team_yaml(rng, "blue", nx, nu_, nx, ny, "mu", "nu", bs, rs, restrict_actions)
    red, _ = _team_yaml(rng, "red", ny, nv, ny, nx, "nu", "mu", rs, bs, restrict_actions)
    steps = 1 if horizon is None else horizon + 1
    Q = rng.normal(size=(steps, nx, ny))
    a = rng.normal(size=(steps, nx))
    b = rng.normal(size=(steps, ny))
    rho = float(rng.uniform(0.2, 0.8))

    def r(k: int) -> str:
        terms = [f"mu[{bs[x]}]*{_f(Q[k, x, y])}*nu[{rs[y]}]" for x in range(nx) for y in range(ny)]
        terms += [f"mu[{bs[x]}]*{_f(a[k, x])}" for x in range(nx)]
        terms += [f"nu[{rs[y]}]*{_f(b[k, y])}" for y in range(ny)]
        return '"' + " + ".join(terms) + '"'

    head = ["format: 1", f"name: random{seed}", f"rho: {_f(rho)}"]
    if horizon is None:
        head += ["horizon: infinite", f"discount: {_f(discount)}", f"reward: {r(0)}"]
    else:
        head += [f"horizon: {horizon}", "reward:"] + [f"  {k}: {r(k)}" for k in range(steps)]
    return "\n".join(head + blue + red) + "\n"


RANDOM: dict[str, dict[str, Any]] = {
    "rand1": dict(seed=1),
    "rand2_3x2_2x3": dict(seed=2, nx=3, nu_=2, ny=2, nv=3, horizon=3),
    "rand3_restricted": dict(seed=3, nx=3, nu_=3, ny=3, nv=2, restrict_actions=True),
    "rand4_infinite": dict(seed=4, horizon=None, discount=0.9),
}


def _game(name: str) -> CompiledGame:
    if name in RANDOM:
        return compile_game(random_game_file(**RANDOM[name]), f"<{name}>")
    return load_game(GAMES / name)


ALL = SHIPPED + sorted(RANDOM)


# --- helpers -----------------------------------------------------------------------------------


def _sample(team: Team, rng: np.random.Generator, n: int) -> np.ndarray:
    """``(n, S)``: each sub-population's block Dirichlet(1) on its simplex (a block vector)."""
    return np.concatenate([rng.dirichlet(np.ones(p.n_states), n) for p in team.populations],
                          axis=1)  # fmt: skip


def _pairs(game: CompiledGame, seed: int, n: int = N_PAIRS) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return _sample(game.blue, rng, n), _sample(game.red, rng, n)


def _steps(game: CompiledGame) -> list[int]:
    return [0] if game.horizon is None else list(range(game.horizon + 1))


def _central(f: Callable[[np.ndarray], np.ndarray], z: np.ndarray, h: float) -> np.ndarray:
    """``(B, K, Z)``: ``(f(z + h e_j) - f(z - h e_j)) / 2h`` for each coordinate ``j``, ``f``
    mapping ``(B, Z) -> (B, K)`` row by row (each row's values depend on its own row only)."""
    cols = []
    for j in range(z.shape[1]):
        e = np.zeros_like(z)
        e[:, j] = h
        cols.append((f(z + e) - f(z - e)) / (2 * h))
    return np.stack(cols, axis=-1)


def _check_gradient(
    grad: np.ndarray, f: Callable[[np.ndarray], np.ndarray], z: np.ndarray, what: str
) -> tuple[int, int]:
    """Compare ``grad: (B, K, Z)`` with central differences of ``f: (B, Z) -> (B, K)`` where
    ``f`` is smooth within ``H_KINK``; returns (compared, all) coordinate counts."""
    fd = _central(f, z, H)
    smooth = np.abs(_central(f, z, H_KINK) - fd) < KINK_TOL
    np.testing.assert_allclose(grad[smooth], fd[smooth], rtol=0, atol=FD_TOL, err_msg=what)
    return int(smooth.sum()), smooth.size


# --- kernels and rewards -----------------------------------------------------------------------


@pytest.mark.parametrize("name", ALL)
def test_kernel_and_reward_equal_numpy(name: str) -> None:
    game = _game(name)
    jg = JaxGame.of(game)
    mu, nu = _pairs(game, 11)
    for t in _steps(game):
        for side, team in (("blue", game.blue), ("red", game.red)):
            P = jg.kernel(side, t, mu, nu)
            assert P.dtype == jnp.float64 and P.shape == (
                N_PAIRS,
                team.n_states,
                team.n_actions,
                team.n_states,
            )
            want = game.kernel(team, t, mu, nu, check=False)
            np.testing.assert_allclose(np.asarray(P), want, rtol=TOL, atol=TOL)
        r = jg.reward(t, mu, nu)
        assert r.dtype == jnp.float64
        np.testing.assert_allclose(np.asarray(r), game.reward(t, mu, nu), rtol=TOL, atol=TOL)


@pytest.mark.parametrize("name", sorted(RANDOM))
def test_random_files_are_the_random_games(name: str) -> None:
    """The file written from randgames' draws compiles to randgames' own Python game: the
    independent check that the random files mean what they were drawn to mean (the reward and
    the available rows of the kernels; 1e-12: the same sums in another order)."""
    kw = dict(RANDOM[name])
    game, ref = _game(name), random_game(**kw)
    mu, nu = _pairs(game, 12)
    for t in _steps(game):
        for a, b in ((game.blue, ref.blue), (game.red, ref.red)):
            np.testing.assert_array_equal(a.available, b.available)
            np.testing.assert_allclose(
                game.kernel(a, t, mu, nu, check=False),
                ref.kernel(b, t, mu, nu, check=False),
                rtol=0,
                atol=TOL,
            )
        np.testing.assert_allclose(game.reward(t, mu, nu), ref.reward(t, mu, nu),
                                   rtol=TOL, atol=TOL)  # fmt: skip


def test_kernel_traces_under_jit() -> None:
    """The kernel is traceable (no in-place numpy writes): jit with ``side`` and ``t`` static
    gives the eager numbers."""
    game = load_game(GAMES / "two_kinds.yaml")
    jg = JaxGame.of(game)
    mu, nu = _pairs(game, 13, 8)
    k = jax.jit(jg.kernel, static_argnums=(0, 1))
    r = jax.jit(jg.reward, static_argnums=(0,))
    for t in range(3):
        np.testing.assert_allclose(
            np.asarray(k("blue", t, mu, nu)),
            np.asarray(jg.kernel("blue", t, mu, nu)),
            rtol=TOL,
            atol=TOL,
        )
        np.testing.assert_allclose(np.asarray(r(t, mu, nu)), np.asarray(jg.reward(t, mu, nu)),
                                   rtol=TOL, atol=TOL)  # fmt: skip


def test_sub_populations_cover_every_block() -> None:
    """two_kinds' Blue has two blocks (fast f1 f2 with actions 0-1, slow s1 s2 with 2-3): the
    kernel is block-diagonal, a slow agent keeps its state w.p. 1/2 + 0.25 (1 + adv1) at s1, u1,
    with ``adv1 = rho m1 - (1 - rho) nu[y1]``, ``m1 = 0.3 mu[f1] + 0.7 mu[s1]`` (the file)."""
    game = load_game(GAMES / "two_kinds.yaml")
    jg = JaxGame.of(game)
    mu, nu = _pairs(game, 14, 16)
    P = np.asarray(jg.kernel("blue", 0, mu, nu))
    assert P.shape == (16, 4, 4, 4)
    assert not P[:, 0:2, 2:4].any() and not P[:, 2:4, 0:2].any()  # other slots' rows: 0
    assert not P[:, 0:2, 0:2, 2:4].any() and not P[:, 2:4, 2:4, 0:2].any()  # no block jumps
    adv1 = 0.6 * (0.3 * mu[:, 0] + 0.7 * mu[:, 2]) - 0.4 * nu[:, 0]
    np.testing.assert_allclose(P[:, 2, 2, 2], 0.5 + 0.25 * (1 + adv1), rtol=0, atol=TOL)


def test_reward_outside_the_horizon_and_python_games_refused() -> None:
    game = load_game(GAMES / "example1.yaml")
    jg = JaxGame.of(game)
    mu, nu = _pairs(game, 15, 2)
    for t in (-1, 3):
        with pytest.raises(ValueError, match=r"outside 0\.\.2"):
            jg.reward(t, mu, nu)
        with pytest.raises(ValueError, match=r"outside 0\.\.2"):
            game.reward(t, mu, nu)
    with pytest.raises(UserError, match="learn needs a game compiled from a game file"):
        JaxGame.of(random_game(1))
    stationary = JaxGame.of(load_game(GAMES / "example1_discounted.yaml"))
    assert [stationary.kernel_time(t) for t in (0, 5)] == [0, 0]
    assert [jg.kernel_time(t) for t in (0, 1)] == [0, 1]


# --- gradients ----------------------------------------------------------------------------------


#: the gradient checks of 3 to 4.5 s each (in the quick suite's slowest list): `make test-slow`
#: runs them, the quick suite keeps every other game
GRADIENT_SLOW = {"battlefield.yaml", "rand2_3x2_2x3", "rand3_restricted"}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in GRADIENT_SLOW
                                  else n for n in ALL])  # fmt: skip
def test_gradients_equal_finite_differences(name: str) -> None:
    """``d sum_b r_t(mu_b, nu_b) / d mu`` and ``d F[b, x, u, x'] / d nu`` (every dynamic entry
    of each team's kernel, summed over b) by jax.grad equal central differences of the numpy
    functions: each pair's value depends on its own pair only, so the gradient of the sum is
    the pair's gradient."""
    game = _game(name)
    jg = JaxGame.of(game)
    # interior points: every block at least 0.05 from the faces of its simplex
    mu, nu = _pairs(game, 16, 16)
    mu = 0.8 * mu + 0.2 * _centre(game.blue)
    nu = 0.8 * nu + 0.2 * _centre(game.red)
    compared = total = 0
    for t in _steps(game):
        # d sum_b r_t / d mu: (B, Z), as (B, 1, Z)

        def total_reward(m: Any, t: int = t) -> Any:
            return jnp.sum(jg.reward(t, m, nu))

        def r_np(m: np.ndarray, t: int = t) -> np.ndarray:
            return game.reward(t, m, nu)[:, None]

        g = jax.jit(jax.grad(total_reward))(mu)
        c = _check_gradient(np.asarray(g)[:, None], r_np, mu, f"r_{t}")
        compared, total = compared + c[0], total + c[1]
        if game.horizon is not None and t == game.horizon:
            continue  # kernels are read at t = 0..T-1
        for side, team in (("blue", game.blue), ("red", game.red)):
            S, A = team.n_states, team.n_actions

            def f_np(v: np.ndarray, team: Team = team, t: int = t) -> np.ndarray:
                return game.kernel(team, t, mu, v, check=False).reshape(len(v), -1)

            def f_jax(v: Any, side: str = side, t: int = t) -> Any:
                return jnp.sum(jg.kernel(side, t, mu, v), axis=0).reshape(-1)  # (S A S',)

            J = np.asarray(jax.jit(jax.jacrev(f_jax))(nu))  # (S A S', B, Y)
            c = _check_gradient(J.transpose(1, 0, 2), f_np, nu, f"{side} kernel at t={t}")
            compared, total = compared + c[0], total + c[1]
            assert J.shape == (S * A * S, *nu.shape)
    assert compared >= 0.9 * total  # kinks set aside only near a few coordinates


def _centre(team: Team) -> np.ndarray:
    return np.concatenate([np.full(p.n_states, 1.0 / p.n_states) for p in team.populations])


def test_gradient_is_not_trivially_zero() -> None:
    """example1's ``F[x1, u1, x1] = 0.5 (1 + rho mu[x1] - (1 - rho) nu[y1])`` (the file): its
    derivative in ``nu[y1]`` is ``-0.5 (1 - rho) = -0.2`` at rho = 0.6, in ``nu[y2]`` 0."""
    game = load_game(GAMES / "example1.yaml")
    jg = JaxGame.of(game)
    mu, nu = _pairs(game, 17, 4)
    g = jax.grad(lambda v: jnp.sum(jg.kernel("blue", 0, mu, v)[:, 0, 0, 0]))(nu)
    np.testing.assert_allclose(np.asarray(g), np.tile([-0.2, 0.0], (4, 1)), rtol=0, atol=1e-15)


# --- the whole language ------------------------------------------------------------------------

LANGUAGE_DEFINES = {
    "d1": "2*mu[x1] - nu[y1] + share",
    "d2": "exp(d1) + t*rho - d1",  # a define using a define
}
LANGUAGE = (
    "min(d2, 3, mu[x2] + 1) + max(d1, nu[y2], 0.1) + abs(-d1) + sqrt(mu[x1]) + log(1 + nu[y2])"
    " + clip(d1, -0.5, 0.5) + where(mu[x1] > nu[y1], d1, -d2) + (0.2 < mu[x1] <= 0.7)"
    " + (mu[x1] < nu[y1]) + (mu[x1] >= 0.5) + 2*(nu[y1] != 0.25) + (mu[x2] == 1 - mu[x1])"
    " + mu[x1]**2.5 - -nu[y1] / (1 + mu[x2]) + e + pi/2 + +mu[x1]"
)


def _language_by_hand(mu: np.ndarray, nu: np.ndarray, t: int, rho: float) -> np.ndarray:
    """LANGUAGE written out with numpy, term by term (the format page's meaning of each)."""
    x1, x2, y1, y2 = mu[:, 0], mu[:, 1], nu[:, 0], nu[:, 1]
    d1 = 2 * x1 - y1 + 0.125
    d2 = np.exp(d1) + t * rho - d1
    return (
        np.minimum(np.minimum(d2, 3.0), x2 + 1) + np.maximum(np.maximum(d1, y2), 0.1)
        + np.abs(-d1) + np.sqrt(x1) + np.log(1 + y2) + np.minimum(np.maximum(d1, -0.5), 0.5)
        + np.where(x1 > y1, d1, -d2) + ((0.2 < x1) & (x1 <= 0.7)) + (x1 < y1) + (x1 >= 0.5)
        + 2.0 * (y1 != 0.25) + (x2 == 1 - x1) + x1**2.5 + y1 / (1 + x2) + np.e + np.pi / 2 + x1
    )  # fmt: skip


def test_every_function_and_operator_through_both_backends() -> None:
    scope = Scope(["x1", "x2"], ["y1", "y2"], {"share": 0.125})
    scope.declare(LANGUAGE_DEFINES)
    for k, v in LANGUAGE_DEFINES.items():
        scope.define(k, v)
    expr = scope.compile(LANGUAGE)
    rng = np.random.default_rng(18)
    mu, nu = rng.dirichlet([1, 1], 64), rng.dirichlet([1, 1], 64)
    mu[:3] = [[0.5, 0.5], [0.7, 0.3], [0.2, 0.8]]  # the comparisons' edges
    nu[:2] = [[0.25, 0.75], [0.5, 0.5]]
    jnp_scope = scope.with_ops(JAX_OPS)
    for t in (0, 3):
        old = scope.evaluate(expr, mu, nu, t, 0.6)
        np.testing.assert_allclose(old, _language_by_hand(mu, nu, t, 0.6), rtol=1e-14, atol=1e-14)
        # the same closures over NUMPY_OPS: the same bits
        np.testing.assert_array_equal(scope.with_ops(NUMPY_OPS).evaluate(expr, mu, nu, t, 0.6),
                                      old)  # fmt: skip
        # over JAX: float64 both, the same operations in the same order; exp/log/pow of XLA
        # may differ from numpy's by an ulp (2.2e-16 relative), hence 1e-14 rather than ==
        new = jnp_scope.evaluate(expr, jnp.asarray(mu), jnp.asarray(nu), t, 0.6)
        assert new.dtype == jnp.float64 and new.shape == (64,)
        np.testing.assert_allclose(np.asarray(new), old, rtol=1e-14, atol=1e-14)


def test_numpy_path_bits_unchanged() -> None:
    """example1's kernel through the compiler equals, bit for bit, the file's formulas written
    as numpy closures in the same order (the compiler's numbers did not move)."""
    game = load_game(GAMES / "example1.yaml")
    mu, nu = _pairs(game, 19)
    rho = 0.6

    def adv(i: int) -> np.ndarray:  # the file's (rho*mu[x_i] - (1-rho)*nu[y_i])
        return rho * mu[:, i] - (1 - rho) * nu[:, i]

    a1, a2 = adv(0), adv(1)
    want = {  # (x, u, x'): the file's entries
        (0, 0, 0): 0.5 * (1 + a1), (0, 0, 1): 0.5 * (1 - a1),
        (0, 1, 0): 0.5 * (1 - 0.3 * a1), (0, 1, 1): 0.5 * (1 + 0.3 * a1),
        (1, 0, 0): 0.5 * (1 - a2), (1, 0, 1): 0.5 * (1 + a2),
        (1, 1, 0): 0.5 * (1 + 0.3 * a2), (1, 1, 1): 0.5 * (1 - 0.3 * a2),
    }  # fmt: skip
    F = game.kernel(game.blue, 0, mu, nu)
    for (x, u, z), v in want.items():
        np.testing.assert_array_equal(F[:, x, u, z], v)
    np.testing.assert_array_equal(game.reward(2, mu, nu), mu[:, 1])


def test_game_layer_does_not_import_jax() -> None:
    code = "import sys, mftg_cli.game.compile; sys.exit('jax' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


# --- one step of the dynamics ------------------------------------------------------------------


def _policy(team: Team, rng: np.random.Generator, b: int) -> np.ndarray:
    """``(b, S, A)``: random row-stochastic local policies on the available actions."""
    w = rng.random((b, team.n_states, team.n_actions)) * team.available
    return w / w.sum(axis=2, keepdims=True)


@pytest.mark.parametrize("name", ALL)
def test_step_conserves_mass_and_is_the_einsum(name: str) -> None:
    game = _game(name)
    jg = JaxGame.of(game)
    mu, nu = _pairs(game, 20)
    rng = np.random.default_rng(21)
    pi, sigma = _policy(game.blue, rng, N_PAIRS), _policy(game.red, rng, N_PAIRS)
    T = 1 if game.horizon is None else game.horizon
    for t in range(T):
        m2, n2 = (np.asarray(v) for v in jg.step(t, mu, nu, pi, sigma))
        F = game.kernel(game.blue, t, mu, nu, check=False)
        G = game.kernel(game.red, t, mu, nu, check=False)
        np.testing.assert_allclose(m2, np.einsum("bx,bxu,bxuz->bz", mu, pi, F), rtol=0, atol=TOL)
        np.testing.assert_allclose(n2, np.einsum("by,byv,byvw->bw", nu, sigma, G), rtol=0,
                                   atol=TOL)  # fmt: skip
        for team, new in ((game.blue, m2), (game.red, n2)):
            assert (new >= -TOL).all()
            np.testing.assert_allclose(team.block_sums(new), 1.0, rtol=0, atol=1e-12)
