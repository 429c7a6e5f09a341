"""The deterministic mean-field dynamics of the coordinator game, in batches (numpy only).

Under local policies ``pi: (B, X, U)`` and ``sigma: (B, Y, V)`` the next mean fields are
``mu'_x' = sum_{x,u} mu_x pi[x, u] F[x, u, x']`` and likewise for Red (paper: "Coordinator
game", the mean-field dynamics); rewards and kernels of a ``horizon: infinite`` game are read
at ``t = 0`` (stationary), strategies at the true step ``t`` (a callable may read it).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..arrays import FloatArray
from ..errors import UserError
from ..game.compiled import CompiledGame, Team

#: ``progress(stage, done, total)``: called as long work advances (the CLI's bar on stderr)
ProgressFn = Callable[[str, int, int], None]


def kernel_time(game: CompiledGame, t: int) -> int:
    """The ``t`` kernels and rewards are read at: ``t``, or 0 for a stationary game."""
    return 0 if game.horizon is None else t


def team_of(game: CompiledGame, side: str) -> Team:
    return game.blue if side == "blue" else game.red


def other(side: str) -> str:
    return "red" if side == "blue" else "blue"


def next_mean_field(
    game: CompiledGame, side: str, t: int, mu: FloatArray, nu: FloatArray, local: FloatArray
) -> FloatArray:
    """``(B, S)``: team ``side``'s next mean field from the pairs ``mu: (B, X)``, ``nu: (B, Y)``
    under its local policies ``local: (B, S, A)``."""
    team = team_of(game, side)
    P = game.kernel(team, kernel_time(game, t), mu, nu, check=True)  # (B, S, A, S')
    own = mu if side == "blue" else nu
    return np.einsum("bs,bsa,bsat->bt", own, local, P)


def checked_policies(team: Team, local: object, n: int, where: str) -> FloatArray:
    """A strategy's ``(n, S, A)`` answer, checked: finite, >= 0, zero off the available
    actions, rows summing to 1 (tolerance 1e-9); else a UserError naming ``where``."""
    a = np.asarray(local, dtype=np.float64)
    S, A = team.n_states, team.n_actions
    ok = (a.shape == (n, S, A) and bool(np.all(np.isfinite(a))) and bool(np.all(a >= 0))
          and bool(np.all(a[:, ~team.available] == 0))
          and bool(np.allclose(a.sum(axis=-1), 1.0, rtol=0, atol=1e-9)))  # fmt: skip
    if not ok:
        raise UserError(
            f"{where}: the strategy returned local policies of shape {a.shape}, not ({n}, {S}, "
            f"{A}) row-stochastic arrays on the {team.name} team's available actions"
        )
    return a


def return_range(game: CompiledGame, samples: int = 4000, seed: int = 0) -> float:
    """The return's range, the scale percentages of a value are read against (issue 29's 1% and
    2%): the stage reward's range over the pure pairs (every state of each team) and
    ``samples`` random ones (Dirichlet, ``seed``), at every ``t``, times the rewards summed,
    ``T + 1`` (``1 / (1 - gamma)`` for an infinite horizon). An estimate from below of the range
    a value of the game can span (exact for rewards whose extremes are at pure pairs)."""
    X, Y = game.blue.n_states, game.red.n_states
    rng = np.random.default_rng(seed)
    pure = np.array([(i, j) for i in range(X) for j in range(Y)])
    mu = np.concatenate([np.eye(X)[pure[:, 0]], rng.dirichlet(np.ones(X), samples)])
    nu = np.concatenate([np.eye(Y)[pure[:, 1]], rng.dirichlet(np.ones(Y), samples)])
    T = 0 if game.horizon is None else game.horizon
    r = np.concatenate([game.reward(t, mu, nu) for t in range(T + 1)])
    steps = T + 1 if game.horizon is not None else 1.0 / (1.0 - game.discount)
    return float(r.max() - r.min()) * steps


def reward_scale(game: CompiledGame, points: int = 20) -> float:
    """``max |r|`` over every pair of the two teams' grids at a resolution giving about
    ``points`` points per team, and every ``t``: an estimate of the reward's bound (exact for
    rewards whose extremes are at those pairs, e.g. bilinear ones such as ``mu^T A nu``, whose
    extremes are at the vertices, which every grid contains)."""
    from ..coordinator.product import team_grid

    grids = []
    for team in (game.blue, game.red):
        R = 1
        while True:
            g = team_grid(team, R + 1)
            if g.shape[0] > points:
                break
            R += 1
        grids.append(team_grid(team, R))
    gb, gr = grids
    mu = np.repeat(gb, gr.shape[0], axis=0)
    nu = np.tile(gr, (gb.shape[0], 1))
    ts = [0] if game.horizon is None else range(game.horizon + 1)
    return max(float(np.max(np.abs(game.reward(t, mu, nu)))) for t in ts)
