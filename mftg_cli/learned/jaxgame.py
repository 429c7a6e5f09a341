"""A compiled game's kernels and reward as pure JAX functions (issue 29), for training
coordination strategies by gradients through the deterministic mean-field dynamics.

The game's expressions reach JAX through the one safe expression compiler: the parsed trees the
game file compiled to (``game.extras["expressions"]``, :class:`~mftg_cli.game.compile.
CompiledExpressions`) are rebuilt over :data:`JAX_OPS` by
:meth:`~mftg_cli.game.expressions.Scope.with_ops`, never parsed again. So a game built in Python
from kernel functions (no file) has no JAX form.

Symbols (the paper's): Blue states ``X``, actions ``U``; Red ``Y``, ``V``; ``B`` mean-field
pairs, ``mu: (B, X)``, ``nu: (B, Y)`` (a team of sub-populations: block vectors, each block
summing to 1). Every method is pure and traceable by ``jax.jit``/``jax.grad`` in ``mu``, ``nu``
and the local policies; ``t`` is a static Python int. All arithmetic is float64
(:func:`enable_x64`, called by :meth:`JaxGame.of`), so the numbers equal the numpy ones of
:class:`~mftg_cli.game.compiled.CompiledGame` up to summation order. No finiteness or
stochasticity check is made here (loading checked the file on its sample; the numpy path
checks at run time).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import UserError
from ..game.compile import CompiledExpressions, Entry
from ..game.compiled import CompiledGame, Team
from ..game.expressions import Expression, Ops, OpsScope, Value

SIDES = ("blue", "red")


def enable_x64() -> None:
    """Switch JAX to float64 (``jax_enable_x64``); idempotent. Arrays made before stay as made."""
    if not jax.config.read("jax_enable_x64"):
        jax.config.update("jax_enable_x64", True)


def _asfloat(x: Value) -> jax.Array:
    return jnp.asarray(x, dtype=jnp.float64)


def _batch(v: Value, b: int) -> jax.Array:
    return jnp.broadcast_to(jnp.asarray(v, dtype=jnp.float64), (b,))


#: The expression compiler's operations in ``jax.numpy`` (float64 once :func:`enable_x64`).
JAX_OPS = Ops(
    add=jnp.add, subtract=jnp.subtract, multiply=jnp.multiply, true_divide=jnp.true_divide,
    power=jnp.power, negative=jnp.negative, minimum=jnp.minimum, maximum=jnp.maximum,
    abs=jnp.abs, sqrt=jnp.sqrt, exp=jnp.exp, log=jnp.log, where=jnp.where, asfloat=_asfloat,
    batch=_batch,
)  # fmt: skip


@dataclass(frozen=True, eq=False)
class _TeamKernel:
    """One team's kernel in JAX: ``base: (S, A, S')`` numpy, the constant entries (evaluated
    once by numpy, as :func:`~mftg_cli.game.compile._kernel_fn` does) with unavailable rows 0;
    ``dynamic``: the other entries' expressions, at ``index = (x, u, x')`` (three ``(E,)``
    integer arrays); ``needs``: their defines."""

    base: np.ndarray
    available: np.ndarray  # (S, A) bool
    dynamic: tuple[Expression, ...]
    index: tuple[np.ndarray, np.ndarray, np.ndarray]
    needs: frozenset[str]


@dataclass(frozen=True, eq=False)
class JaxGame:
    """A compiled game's kernels, reward and one step of the mean-field dynamics in JAX.

    Build it with :meth:`of`. ``game``: the numpy game it mirrors; ``ops``: the game's
    expressions over :data:`JAX_OPS`; ``rho``: the game's ``rho``.
    """

    game: CompiledGame
    ops: OpsScope
    rho: float
    _kernels: dict[str, _TeamKernel]
    _reward: dict[int | str, Expression]

    @classmethod
    def of(cls, game: CompiledGame) -> JaxGame:
        """The JAX form of ``game`` (compiled from a game file); switches JAX to float64."""
        c = game.extras.get("expressions")
        if not isinstance(c, CompiledExpressions):
            raise UserError("learn needs a game compiled from a game file (its expressions)")
        enable_x64()
        rho = float(game.rho)
        kernels = {
            side: _team_kernel(team, c.kernels[side], c, rho)
            for side, team in zip(SIDES, (game.blue, game.red), strict=True)
        }
        reward = {k: e.expr for k, e in c.reward.items()}
        return cls(game, c.scope.with_ops(JAX_OPS), rho, kernels, reward)

    def team(self, side: str) -> Team:
        """The numpy :class:`Team` of ``side`` (``"blue"`` or ``"red"``)."""
        if side not in SIDES:
            raise ValueError(f"side must be 'blue' or 'red', not {side!r}")
        return self.game.blue if side == "blue" else self.game.red

    def kernel_time(self, t: int) -> int:
        """The ``t`` at which the kernels are read: 0 for an infinite horizon (stationary)."""
        return 0 if self.game.horizon is None else int(t)

    def kernel(self, side: str, t: int, mu: Value, nu: Value) -> jax.Array:
        """``(B, S, A, S')`` float64: ``side``'s kernel at ``mu: (B, X)``, ``nu: (B, Y)``, the
        numbers of ``game.kernel(team, t, mu, nu, check=False)`` (unavailable rows 0). A team
        of sub-populations: the full block-diagonal kernel over all its blocks."""
        self.team(side)
        k = self._kernels[side]
        mu, nu = jnp.asarray(mu, dtype=jnp.float64), jnp.asarray(nu, dtype=jnp.float64)
        b = max(mu.shape[0], nu.shape[0])
        mu = jnp.broadcast_to(mu, (b, mu.shape[1]))
        nu = jnp.broadcast_to(nu, (b, nu.shape[1]))
        P = jnp.broadcast_to(jnp.asarray(k.base), (b, *k.base.shape))
        if k.dynamic:
            values = self.ops.evaluate_defines(k.needs, mu, nu, t, self.rho)
            cols = [self.ops.evaluate(e, mu, nu, t, self.rho, values) for e in k.dynamic]
            s, a, n = k.index
            P = P.at[:, s, a, n].set(jnp.stack(cols, axis=1))  # (B, E) into (B, S, A, S')
            P = jnp.where(jnp.asarray(k.available)[None, :, :, None], P, 0.0)
        return P

    def reward(self, t: int, mu: Value, nu: Value) -> jax.Array:
        """``(B,)`` float64: ``r_t(mu, nu)``, the step's expression else ``default``, the
        numbers of ``game.reward(t, mu, nu)`` (unchecked); ``t`` outside ``0..T``: ValueError."""
        horizon = self.game.horizon
        expr = self._reward.get(t, self._reward.get("default"))
        if expr is None or t < 0 or (horizon is not None and t > horizon):
            raise ValueError(f"reward: t={t} is outside 0..{horizon}")
        mu, nu = jnp.asarray(mu, dtype=jnp.float64), jnp.asarray(nu, dtype=jnp.float64)
        b = max(mu.shape[0], nu.shape[0])
        mu = jnp.broadcast_to(mu, (b, mu.shape[1]))
        nu = jnp.broadcast_to(nu, (b, nu.shape[1]))
        return self.ops.evaluate(expr, mu, nu, t, self.rho)

    def step(
        self, t: int, mu: Value, nu: Value, pi: Value, sigma: Value
    ) -> tuple[jax.Array, jax.Array]:
        """One step of the deterministic dynamics: ``(mu', nu')``, ``(B, X)`` and ``(B, Y)``,
        ``mu'_{x'} = sum_{x,u} mu_x pi[x,u] F_t[x,u,x'](mu, nu)`` and Red's alike, the kernels
        read at :meth:`kernel_time` ``(t)``. ``pi: (B, X, U)`` and ``sigma: (B, Y, V)`` (or
        ``(X, U)``/``(Y, V)`` for every pair) are the local policies."""
        tk = self.kernel_time(t)
        mu, nu = jnp.asarray(mu, dtype=jnp.float64), jnp.asarray(nu, dtype=jnp.float64)
        F = self.kernel("blue", tk, mu, nu)
        G = self.kernel("red", tk, mu, nu)
        pi = jnp.broadcast_to(jnp.asarray(pi, dtype=jnp.float64), F.shape[:3])
        sigma = jnp.broadcast_to(jnp.asarray(sigma, dtype=jnp.float64), G.shape[:3])
        mu_next = jnp.einsum("bx,bxu,bxuz->bz", jnp.broadcast_to(mu, F.shape[:2]), pi, F)
        nu_next = jnp.einsum("by,byv,byvw->bw", jnp.broadcast_to(nu, G.shape[:2]), sigma, G)
        return mu_next, nu_next


def _team_kernel(
    team: Team, entries: list[tuple[int, int, int, Entry]], c: CompiledExpressions, rho: float
) -> _TeamKernel:
    S, A = team.n_states, team.n_actions
    base = np.zeros((S, A, S))
    one_mu, one_nu = np.ones((1, len(c.scope.blue_states))), np.ones((1, len(c.scope.red_states)))
    dynamic = []
    for s, a, n, e in entries:
        if e.expr.is_constant:
            base[s, a, n] = c.scope.evaluate(e.expr, one_mu, one_nu, 0, rho)[0]
        else:
            dynamic.append((s, a, n, e.expr))
    available = np.asarray(team.available, dtype=bool)
    base = np.where(available[:, :, None], base, 0.0)
    needs = frozenset().union(*(expr.defines for *_, expr in dynamic))
    index = tuple(np.array([d[k] for d in dynamic], dtype=np.int64) for k in range(3))
    return _TeamKernel(base, available, tuple(d[3] for d in dynamic), (index[0], index[1],
                       index[2]), needs)  # fmt: skip
