"""mftg's games as learning environments (issue: interop for learning researchers).

Imported on demand only (``from mftg_cli.envs import finite_env``): nothing else in the package
imports this module, so gymnasium and pettingzoo are imported at its top. Layer: above
``finite/`` and ``certificates/`` (it imports ``game/``, ``finite/`` and
``certificates/dynamics.py``), below ``api.py`` and ``cli/``. See ``docs/envs.md``.

- :func:`finite_env` / :class:`FiniteGameEnv`: the finite game as a PettingZoo parallel
  environment. ``N1`` Blue agents ``blue_0..blue_{N1-1}`` and ``N2`` Red agents
  ``red_0..red_{N2-1}``; under mean-field sharing each agent observes its own state, ``t`` and
  both teams' empirical mean fields ``(mu^N_t, nu^N_t)``.
- :func:`coordinator_env` / :class:`CoordinatorEnv`: the coordinator game of one team against a
  fixed opponent strategy as a Gymnasium environment (deterministic mean-field dynamics).
- :func:`as_strategy`: a Python callable ``(t, mu, nu) -> (S, A)`` (a policy trained elsewhere)
  as a checked :class:`~mftg_cli.finite.strategies.Strategy`, for ``mftg.certify`` and
  ``mftg.evaluate`` (which also take the callable itself).

Reward convention (both environments): the objective is ``sum_{t=0..T} gamma^t r_t`` with
decisions at ``t = 0..T-1``. The step taken at ``t`` pays ``gamma^t r_t`` at the pair *before*
moving (``discount_rewards=False``: ``r_t``), and the last step of a finite horizon also pays
the terminal ``gamma^T r_T`` at the pair reached, so an episode's sum of Blue rewards is the
game's return. Red's rewards are the negatives. A ``horizon: infinite`` game (kernels and
rewards read at ``t = 0``, :func:`~mftg_cli.certificates.dynamics.kernel_time`) needs
``max_steps``: its episodes are truncated after that many steps, with no tail added.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from .arrays import FloatArray, IntArray
from .certificates.dynamics import checked_policies, kernel_time, next_mean_field, other, team_of
from .errors import UserError
from .finite.strategies import CallableStrategy, Strategy, make_strategy
from .finite.teamspace import Agents, TeamSpace
from .game.compiled import CompiledGame, Team

__all__ = [
    "CallableStrategy",
    "CoordinatorEnv",
    "FiniteGameEnv",
    "action_to_local",
    "as_strategy",
    "coordinator_env",
    "finite_env",
]

SIDES = ("blue", "red")
#: most empirical pairs whose kernels and reward a finite environment keeps
STAGE_CACHE = 4096
#: a fixed opponent: a Strategy, a callable ``(t, mu, nu) -> (S, A)``, or a strategy spec
#: (``"uniform"``, ``"policy:FILE"``)
Opponent = Strategy | Callable[..., Any] | str


def _episode_steps(game: CompiledGame, max_steps: int | None, where: str) -> int:
    """The decisions of an episode: ``T`` (or ``min(T, max_steps)``), or ``max_steps`` for a
    discounted infinite horizon, where it is required (UserError otherwise)."""
    if max_steps is not None:
        if isinstance(max_steps, bool) or not isinstance(max_steps, int | np.integer) \
                or max_steps < 1:  # fmt: skip
            raise UserError(f"{where}: max_steps must be a whole number >= 1, not {max_steps!r}")
        max_steps = int(max_steps)
    if game.horizon is None:
        if max_steps is None:
            raise UserError(f"{where}: {game.name} has horizon: infinite; give max_steps (the "
                            "steps after which an episode is truncated)")  # fmt: skip
        return max_steps
    return game.horizon if max_steps is None else min(game.horizon, max_steps)


def _initial(team: Team, where: str) -> FloatArray:
    if team.initial is None:
        raise UserError(f"{where}: the game file has no {team.name}.initial")
    return np.asarray(team.initial, dtype=np.float64)


# --------------------------------------------------------------------------- strategies
def as_strategy(fn: Callable[..., Any], side: str, game: CompiledGame) -> Strategy:
    """``fn(t, mu, nu) -> (S, A)`` local policies (e.g. a policy trained with another tool) as
    team ``side``'s checked :class:`~mftg_cli.finite.strategies.Strategy`, which
    ``mftg.certify``, ``mftg.evaluate`` and :class:`CoordinatorEnv` take (the same
    :class:`~mftg_cli.finite.strategies.CallableStrategy` those take ``fn`` itself as: ``{state:
    {action: p}}`` answers accepted too)."""
    if side not in SIDES:
        raise UserError(f"side: must be 'blue' or 'red', not {side!r}")
    if not callable(fn):
        raise UserError(f"{side}: expected a callable (t, mu, nu) -> (S, A), not "
                        f"{type(fn).__name__}")  # fmt: skip
    return CallableStrategy(fn, side, team_of(game, side))


def _opponent(spec: object, side: str, game: CompiledGame) -> Strategy:
    if isinstance(spec, Strategy):
        if spec.allocation:
            raise UserError(f"opponent: {spec.name} plays count allocations, not a strategy "
                            "(t, mu, nu) -> local policy")  # fmt: skip
        return spec
    if isinstance(spec, str):
        got = make_strategy(spec, side, game, None)
        if got.allocation:
            raise UserError(f"opponent: {spec} plays count allocations, not a strategy "
                            "(t, mu, nu) -> local policy")  # fmt: skip
        return got
    if callable(spec):
        return CallableStrategy(spec, side, team_of(game, side), f"opponent ({side})")
    raise UserError(f"opponent: expected 'uniform', a strategy spec, a Strategy or a callable "
                    f"(t, mu, nu) -> (S, A), not {type(spec).__name__}")  # fmt: skip


def action_to_local(team: Team, action: object) -> FloatArray:
    """A coordinator action ``(S * A,)`` (row-major ``(S, A)``) -> the local policy ``(S, A)``:
    negative entries read as 0, entries off the available actions dropped, each row normalized
    over the state's available actions; a row with no positive weight is uniform over them.
    A wrong shape or a non-finite entry is a ValueError."""
    S, A = team.n_states, team.n_actions
    a = np.asarray(action, dtype=np.float64)
    if a.size != S * A:
        raise ValueError(f"{team.name}: the action has {a.size} entries, not S*A = {S * A}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{team.name}: the action has a non-finite entry: {a.tolist()}")
    avail = team.available.astype(np.float64)
    w = np.maximum(a.reshape(S, A), 0.0) * avail
    sums = w.sum(axis=1, keepdims=True)
    uniform = avail / avail.sum(axis=1, keepdims=True)
    out: FloatArray = np.where(sums > 0, w / np.where(sums > 0, sums, 1.0), uniform)
    return out


# --------------------------------------------------------------------------- the finite game
class _Side:
    """One team of the finite environment: its agents' names, sizes and states."""

    def __init__(self, game: CompiledGame, side: str, n: Agents) -> None:
        self.side = side
        self.team = team_of(game, side)
        option = "n1" if side == "blue" else "n2"
        self.space = TeamSpace.of(self.team, n, option)
        self.initial_counts: IntArray = self.space.round(_initial(self.team, option))
        self.n = self.space.n
        self.agents = [f"{side}_{i}" for i in range(self.n)]
        # agents in order, state by state: agent i's sub-population never changes
        self.initial_states: IntArray = np.repeat(np.arange(self.team.n_states),
                                                  self.initial_counts)  # fmt: skip
        self.states: IntArray = self.initial_states.copy()

    def mean_field(self) -> FloatArray:
        """``(S,)``: the empirical block mean field ``c^p / N_p`` (as ``finite/`` computes it)."""
        counts = np.bincount(self.states, minlength=self.team.n_states)
        return np.asarray(self.space.mean_field(counts), dtype=np.float64)


class FiniteGameEnv(ParallelEnv):
    """The finite game as a PettingZoo parallel environment (see :func:`finite_env`)."""

    metadata: ClassVar[dict[str, Any]] = {"name": "mftg_finite_v0", "render_modes": [],
                                          "is_parallelizable": True}

    def __init__(
        self, game: CompiledGame, n1: Agents, n2: Agents, *, seed: int | None = None,
        max_steps: int | None = None, discount_rewards: bool = True,
    ) -> None:  # fmt: skip
        self.game = game
        self.steps = _episode_steps(game, max_steps, "finite_env")
        self.discount_rewards = bool(discount_rewards)
        self.render_mode = None
        self._sides = {"blue": _Side(game, "blue", n1), "red": _Side(game, "red", n2)}
        self.possible_agents: list[str] = [*self._sides["blue"].agents,
                                           *self._sides["red"].agents]  # fmt: skip
        self.agents: list[str] = []
        self._of: dict[str, tuple[str, int]] = {}
        for side, s in self._sides.items():
            for i, a in enumerate(s.agents):
                self._of[a] = (side, i)
        X, Y = game.blue.n_states, game.red.n_states
        self._obs_spaces: dict[str, spaces.Dict] = {}
        self._act_spaces: dict[str, spaces.Discrete] = {}
        for a in self.possible_agents:
            team = self._sides[self._of[a][0]].team
            self._obs_spaces[a] = spaces.Dict({
                "state": spaces.Discrete(team.n_states),
                "t": spaces.Discrete(self.steps + 1),
                "mu": spaces.Box(0.0, 1.0, shape=(X,), dtype=np.float64),
                "nu": spaces.Box(0.0, 1.0, shape=(Y,), dtype=np.float64),
                "action_mask": spaces.MultiBinary(team.n_actions),
            })  # fmt: skip
            self._act_spaces[a] = spaces.Discrete(team.n_actions)
        self._rng = np.random.default_rng(seed)
        self._cache: dict[tuple[int, bool, bytes, bytes], tuple[float, dict[str, FloatArray]]] = {}
        self.t = 0

    def _stage(
        self, t: int, mu: FloatArray, nu: FloatArray, kernels: bool = True
    ) -> tuple[float, dict[str, FloatArray]]:
        """``(r_t(mu, nu), {side: cumulative kernel rows (S, A, S')})`` at the kernel time
        ``t``, cached per empirical pair (a finite population visits few of them; the cache is
        emptied beyond :data:`STAGE_CACHE` pairs)."""
        key = (t, kernels, mu.tobytes(), nu.tobytes())
        got = self._cache.get(key)
        if got is None:
            game = self.game
            r = float(game.reward(t, mu[None], nu[None])[0])
            ks = {side: np.cumsum(game.kernel(s.team, t, mu[None], nu[None])[0], axis=-1)
                  for side, s in self._sides.items()} if kernels else {}  # fmt: skip
            if len(self._cache) >= STAGE_CACHE:
                self._cache.clear()
            got = self._cache[key] = (r, ks)
        return got

    def observation_space(self, agent: str) -> spaces.Dict:
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self._act_spaces[agent]

    @property
    def mean_fields(self) -> tuple[FloatArray, FloatArray]:
        """``(mu^N_t: (X,), nu^N_t: (Y,))``."""
        return self._sides["blue"].mean_field(), self._sides["red"].mean_field()

    def _observations(self) -> dict[str, dict[str, Any]]:
        mu, nu = self.mean_fields
        out: dict[str, dict[str, Any]] = {}
        for s in self._sides.values():
            masks = s.team.available.astype(np.int8)
            for i, a in enumerate(s.agents):
                x = int(s.states[i])
                out[a] = {"state": x, "t": self.t, "mu": mu.copy(), "nu": nu.copy(),
                          "action_mask": masks[x].copy()}  # fmt: skip
        return out

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
        """Every agent at its initial state (the game's initial mean fields rounded to counts,
        largest remainder per sub-population), ``t = 0``; ``seed`` reseeds the generator."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        for s in self._sides.values():
            s.states = s.initial_states.copy()
        self.t = 0
        self.agents = list(self.possible_agents)
        return self._observations(), {a: {} for a in self.agents}

    def _actions(self, actions: dict[str, Any]) -> dict[str, IntArray]:
        missing = [a for a in self.agents if a not in actions]
        extra = [a for a in actions if a not in self._of or a not in self.agents]
        if missing or extra:
            raise ValueError(f"step: actions for every live agent and no other are needed "
                             f"(missing: {missing[:3]}, unknown: {extra[:3]})")  # fmt: skip
        out: dict[str, IntArray] = {}
        for side, s in self._sides.items():
            acts = np.empty(s.n, dtype=np.int64)
            for i, a in enumerate(s.agents):
                raw = actions[a]
                u = int(np.asarray(raw).reshape(()))
                x = int(s.states[i])
                if not (0 <= u < s.team.n_actions and s.team.available[x, u]):
                    name = s.team.actions[u] if 0 <= u < s.team.n_actions else str(u)
                    raise ValueError(f"{a}: action {u} ({name}) is not available in state "
                                     f"{s.team.states[x]}")  # fmt: skip
                acts[i] = u
            out[side] = acts
        return out

    def step(self, actions: dict[str, Any]) -> tuple[
        dict[str, dict[str, Any]], dict[str, float], dict[str, bool], dict[str, bool],
        dict[str, dict[str, Any]],
    ]:  # fmt: skip
        """Every agent moves by its team's kernel row at (its state, its action) at the
        empirical pair and ``t`` (Blue's draws first, then Red's); rewards as in the module
        docstring."""
        if not self.agents:
            raise ValueError("step: the episode is over; call reset()")
        acts = self._actions(actions)
        game, t = self.game, self.t
        mu, nu = self.mean_fields
        gamma = game.discount if self.discount_rewards else 1.0
        r_t, kernels = self._stage(kernel_time(game, t), mu, nu)
        r = gamma**t * r_t
        for side, s in self._sides.items():
            cum = kernels[side][s.states, acts[side]]  # (N, S'): the rows' cumulative sums
            u = self._rng.random(s.n) * cum[:, -1]
            s.states = np.minimum((u[:, None] >= cum).sum(axis=1), s.team.n_states - 1)
        self.t = t + 1
        done = self.t == self.steps
        terminal = done and game.horizon is not None and self.steps == game.horizon
        if terminal:
            m2, n2 = self.mean_fields
            assert game.horizon is not None
            r += gamma**game.horizon * self._stage(game.horizon, m2, n2, kernels=False)[0]
        obs = self._observations()
        agents = self.agents
        rewards = {a: (r if self._of[a][0] == "blue" else -r) for a in agents}
        terms = dict.fromkeys(agents, terminal)
        truncs = dict.fromkeys(agents, done and not terminal)
        infos: dict[str, dict[str, Any]] = {a: {} for a in agents}
        if done:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def render(self) -> None:
        return None

    def close(self) -> None:
        return None


def finite_env(
    game: CompiledGame, n1: Agents, n2: Agents, *, seed: int | None = None,
    max_steps: int | None = None, discount_rewards: bool = True,
) -> FiniteGameEnv:  # fmt: skip
    """The finite game with ``n1`` Blue and ``n2`` Red agents (a team of sub-populations: split
    by the shares, or sizes per sub-population) as a PettingZoo parallel environment.

    Agents ``blue_0..``, ``red_0..``; action space ``Discrete(A)`` (the team's action slots);
    observation ``Dict(state: Discrete(S), t: Discrete(steps + 1), mu: Box(X), nu: Box(Y),
    action_mask: MultiBinary(A))`` (the agent's state, the step, both empirical mean fields,
    its state's available actions as int8). An unavailable action is a ValueError naming the
    agent, its state and the action. Initial states: the game's initial mean fields rounded to
    counts by largest remainder (per sub-population), agents given states in order (an agent
    stays in its sub-population). ``seed`` seeds the generator (``reset(seed=...)`` reseeds);
    ``max_steps`` truncates (required for ``horizon: infinite``, UserError otherwise).
    Rewards: the module docstring."""
    return FiniteGameEnv(game, n1, n2, seed=seed, max_steps=max_steps,
                         discount_rewards=discount_rewards)  # fmt: skip


# --------------------------------------------------------------------------- the coordinator
class CoordinatorEnv(gymnasium.Env):
    """The coordinator game of team ``side`` against a fixed opponent (see
    :func:`coordinator_env`)."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (gymnasium.Env's own)

    def __init__(
        self, game: CompiledGame, side: str, opponent: Opponent = "uniform", *,
        max_steps: int | None = None, discount_rewards: bool = True,
    ) -> None:  # fmt: skip
        if side not in SIDES:
            raise UserError(f"side: must be 'blue' or 'red', not {side!r}")
        self.game, self.side = game, side
        self.team = team_of(game, side)
        self.opponent = _opponent(opponent, other(side), game)
        self.steps = _episode_steps(game, max_steps, "coordinator_env")
        self.discount_rewards = bool(discount_rewards)
        self.mu0 = _initial(game.blue, "coordinator_env")
        self.nu0 = _initial(game.red, "coordinator_env")
        X, Y = game.blue.n_states, game.red.n_states
        S, A = self.team.n_states, self.team.n_actions
        self.observation_space = spaces.Box(0.0, 1.0, shape=(X + Y + 1,), dtype=np.float64)
        self.action_space = spaces.Box(0.0, 1.0, shape=(S * A,), dtype=np.float32)
        self.mu, self.nu, self.t = self.mu0.copy(), self.nu0.copy(), 0
        self._done = True

    def _obs(self) -> FloatArray:
        return np.concatenate([self.mu, self.nu, [self.t / self.steps]])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """The game's initial pair at ``t = 0`` (the dynamics are deterministic: ``seed`` only
        seeds ``self.np_random``, as Gymnasium asks)."""
        super().reset(seed=seed)
        self.mu, self.nu, self.t = self.mu0.copy(), self.nu0.copy(), 0
        self._done = False
        return self._obs(), {"t": 0}

    def step(self, action: object) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        """``action`` read by :func:`action_to_local`; the opponent's local policy at the pair;
        both mean fields moved by ``next_mean_field`` at the same pair; reward ``gamma^t r_t``
        for Blue (``-`` for Red), plus the terminal ``gamma^T r_T`` at the last step."""
        if self._done:
            raise ValueError("step: the episode is over; call reset()")
        game, t, mu, nu = self.game, self.t, self.mu[None], self.nu[None]
        own = action_to_local(self.team, action)[None]
        opp_side = other(self.side)
        opp = checked_policies(team_of(game, opp_side), self.opponent.batch(t, mu, nu), 1,
                               f"opponent ({opp_side}, t={t})")  # fmt: skip
        gamma = game.discount if self.discount_rewards else 1.0
        r = gamma**t * float(game.reward(kernel_time(game, t), mu, nu)[0])
        blue, red = (own, opp) if self.side == "blue" else (opp, own)
        self.mu = next_mean_field(game, "blue", t, mu, nu, blue)[0]
        self.nu = next_mean_field(game, "red", t, mu, nu, red)[0]
        self.t = t + 1
        done = self.t == self.steps
        terminal = done and game.horizon is not None and self.steps == game.horizon
        if terminal:
            assert game.horizon is not None
            r += gamma**game.horizon * float(
                game.reward(game.horizon, self.mu[None], self.nu[None])[0])
        self._done = done
        sign = 1.0 if self.side == "blue" else -1.0
        return self._obs(), sign * r, terminal, done and not terminal, {"t": self.t}


def coordinator_env(
    game: CompiledGame, side: str, opponent: Opponent = "uniform", *,
    max_steps: int | None = None, discount_rewards: bool = True,
) -> CoordinatorEnv:  # fmt: skip
    """The coordinator game for team ``side`` (``"blue"``/``"red"``) against a fixed
    ``opponent`` (``"uniform"`` or another spec such as ``"policy:FILE"``, a Strategy, or a
    callable ``(t, mu, nu) -> (S, A)``) as a Gymnasium environment.

    Observation ``Box(0, 1, (X + Y + 1,), float64)``: ``concat(mu, nu, [t / steps])`` (``steps``
    = ``T``, or ``max_steps``). Action ``Box(0, 1, (S * A,), float32)``: nonnegative weights per
    (state, action), row-major, normalized over each state's available actions
    (:func:`action_to_local`; an all-zero row is uniform over them). Deterministic dynamics
    (:func:`~mftg_cli.certificates.dynamics.next_mean_field`); rewards: the module docstring."""
    return CoordinatorEnv(game, side, opponent, max_steps=max_steps,
                          discount_rewards=discount_rewards)  # fmt: skip
