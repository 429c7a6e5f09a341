"""The compiled game: vectorized kernels and rewards of a ZS-MFTG.

Symbols (the paper's): Blue states ``X`` and actions ``U``, Red states ``Y`` and actions ``V``;
``B`` is a batch of mean-field pairs ``(mu, nu)``, ``mu: (B, |X|)``, ``nu: (B, |Y|)``.

- ``F = game.blue_kernel(t, mu, nu)``: ``(B, X, U, X')``,
  ``F[b, x, u, x'] = f_t(x' | x, u, mu_b, nu_b)``
- ``G = game.red_kernel(t, mu, nu)``: ``(B, Y, V, Y')``
- ``r = game.reward(t, mu, nu)``: ``(B,)``, ``r_t(mu_b, nu_b)`` for ``t = 0..T``

What kind of game it is (finite horizon ``T`` with a discount, or the discounted infinite horizon
with stationary kernels and reward, where ``t`` is ignored) is ``game.kind``
(:class:`~mftg_cli.game.kind.GameKind`); ``game.horizon`` is ``T`` or None.

Rows of actions that are not available in a state are all zero; local policies put no mass there.
A *pure local policy* picks one available action per state; ``Team.pure_policies()`` lists them.

**Sub-populations** (issue 18; paper, Conclusion: heterogeneous sub-populations as future work).
A team is one object over the union of its sub-populations' states, in the order written, and
its action *slots* (each sub-population's actions, one after another: the same name may be a
slot of several sub-populations). ``Team.populations`` describes them (:class:`Population`: name,
share, its slice of the states and of the action slots, its initial distribution); every layer
asks it. A team written without ``populations:`` has one population covering everything.

- A mean field ``mu: (B, X)`` is a *block vector*: sub-population ``p``'s block
  ``mu[:, p.states]`` is the distribution of that sub-population's agents (it sums to 1), so the
  whole vector sums to the number of sub-populations.
- The kernel is block-diagonal: an agent of ``p`` in state ``x`` (in ``p.states``) may use only
  ``p``'s action slots and moves to states of ``p`` (``F[:, p.states, p.actions, p.states]`` is
  ``p``'s own kernel; every other entry of its rows is 0). Kernels and rewards may depend on
  every block of both teams.
- A local policy ``(X, U)`` is the block local policy: row ``x`` of ``p`` has its mass on
  ``p``'s slots only.

A game is usually built from a game file (:func:`mftg_cli.game.compile.load_game`), but any Python
callables with these shapes make a valid game (the tests build random games that way).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..arrays import BoolArray, FloatArray, IntArray
from ..errors import KernelError, UserError
from .kind import GameKind

#: ``(t, mu: (B, X), nu: (B, Y)) -> (B, S, A, S')`` for the team's own states S and actions A.
KernelFn = Callable[[int, FloatArray, FloatArray], FloatArray]
#: ``(t, mu: (B, X), nu: (B, Y)) -> (B,)``.
RewardFn = Callable[[int, FloatArray, FloatArray], FloatArray]

#: A team's grid resolution: one ``R`` for every sub-population, or one per sub-population in
#: the order written (``solver.resolution: {blue: {A: R1, B: R2}}``)
TeamResolution = int | tuple[int, ...]

#: Tolerance of the stochasticity check (format page: entries >= 0, rows sum to 1, within 1e-9).
ROW_TOL = 1e-9
#: Largest reward magnitude: ``|r_t(mu, nu)| <= REWARD_BOUND`` wherever a reward is computed
#: (load-time sample, solver grids, rollouts). With the horizon at most
#: ``schema.MAX_HORIZON = 10^6`` every return, value table entry and sum over ``t`` stays below
#: ``1.000001e306``, below float overflow (1.8e308), so no result is ever inf or nan.
REWARD_BOUND = 1e300


def pure_policies_of(available: BoolArray) -> IntArray:
    """``(K, S)``: every choice of one available action per state of ``available: (S, A)``.

    Order: lexicographic in the action indices, state 0 varying slowest."""
    S = available.shape[0]
    choices = [np.flatnonzero(available[s]) for s in range(S)]
    return np.array(list(itertools.product(*choices)), dtype=np.int64).reshape(-1, S)


@dataclass(frozen=True, eq=False)
class Population:
    """One sub-population of a team (see the module docstring).

    ``states``/``actions``: its contiguous slices of ``Team.states`` and of the action slots
    ``Team.actions``; ``share``: its fraction of the team's agents, in (0, 1] (the shares of a
    team sum to 1); ``initial: (S_p,)``, its own initial distribution, or None."""

    name: str
    share: float
    states: slice
    actions: slice
    initial: FloatArray | None = None

    @property
    def n_states(self) -> int:
        return int(self.states.stop - self.states.start)

    @property
    def n_actions(self) -> int:
        return int(self.actions.stop - self.actions.start)


@dataclass(frozen=True, eq=False)
class BlockKernel:
    """One sub-population's own kernel: ``fn(t, mu, nu) -> (B, S_p, A_p, S_p)`` (its block of
    the team's kernel, in its own indices) and the mean-field coordinates it reads (``mu_cols``
    of Blue's, ``nu_cols`` of Red's, through defines too), so the solver evaluates it once per
    distinct value of those coordinates."""

    fn: KernelFn
    mu_cols: tuple[int, ...]
    nu_cols: tuple[int, ...]


@dataclass(frozen=True, eq=False)
class Team:
    """One team: its states, actions, available actions, initial mean field and kernel.

    ``name``: ``"blue"`` or ``"red"``; ``states: (S,)`` and ``actions: (A,)`` names;
    ``available: (S, A)`` bool; ``initial: (S,)`` or None; ``kernel`` as :data:`KernelFn`.
    ``uses_mu``/``uses_nu``/``uses_t`` say whether the kernel may depend on Blue's mean field, on
    Red's and on ``t`` (conservatively True when unknown); the solver exploits a False.
    ``populations``: its sub-populations (default: one, named after the team, covering every
    state and action); ``written_populations``: the game file gave them (``populations:``);
    ``block_kernels``: each sub-population's own kernel (:class:`BlockKernel`; optional, else
    its block is cut out of ``kernel``).
    """

    def __repr__(self) -> str:
        return f"<Team {self.name}: states {', '.join(self.states)}; actions " \
               f"{', '.join(self.actions)}>"

    name: str
    states: tuple[str, ...]
    actions: tuple[str, ...]
    available: BoolArray
    kernel: KernelFn
    initial: FloatArray | None = None
    uses_mu: bool = True
    uses_nu: bool = True
    uses_t: bool = True
    populations: tuple[Population, ...] = ()
    written_populations: bool = False
    block_kernels: tuple[BlockKernel, ...] = ()

    def __post_init__(self) -> None:
        S, A = len(self.states), len(self.actions)
        # the one population of a team written without populations: is rebuilt from the team's
        # own fields, so dataclasses.replace(team, initial=...) cannot leave a stale copy
        if not self.populations or (not self.written_populations and len(self.populations) == 1):
            one = Population(self.name, 1.0, slice(0, S), slice(0, A), self.initial)
            object.__setattr__(self, "populations", (one,))
            return
        s0 = a0 = 0
        for p in self.populations:
            if p.states.start != s0 or p.actions.start != a0 or p.n_states < 1:
                raise ValueError(f"{self.name}: sub-populations must tile the states in order")
            outside = np.ones(A, dtype=bool)
            outside[p.actions] = False
            if self.available[p.states][:, outside].any():
                raise ValueError(f"{self.name}.{p.name}: an action slot of another sub-population")
            s0, a0 = p.states.stop, p.actions.stop
        if (s0, a0) != (S, A):
            raise ValueError(f"{self.name}: sub-populations must cover every state and action")

    @property
    def is_product(self) -> bool:
        """Several sub-populations: the coordinator's grid is a product of simplex grids."""
        return len(self.populations) > 1

    def population_of(self, state: int) -> int:
        """The index of the sub-population that state index ``state`` belongs to."""
        for k, p in enumerate(self.populations):
            if p.states.start <= state < p.states.stop:
                return k
        raise IndexError(state)

    def population_available(self, k: int) -> BoolArray:
        """``(S_p, A_p)``: sub-population ``k``'s available actions."""
        p = self.populations[k]
        return self.available[p.states, p.actions]

    @cached_property
    def population_pure_policies(self) -> tuple[IntArray, ...]:
        """Per sub-population, ``(K_p, S_p)``: its pure local policies in its own indices (the
        order of :func:`pure_policies_of`)."""
        return tuple(pure_policies_of(self.population_available(k))
                     for k in range(len(self.populations)))  # fmt: skip

    def kernel_key(self, state: int, action: int) -> str:
        """The key path of kernel row ``(state, action)``: ``blue.kernel.x1.u2``, or
        ``blue.populations.A.kernel.a1.u2`` for a team written with sub-populations."""
        if not self.written_populations:
            return f"{self.name}.kernel.{self.states[state]}.{self.actions[action]}"
        p = self.populations[self.population_of(state)]
        row = f"{self.states[state]}.{self.actions[action]}"
        return f"{self.name}.populations.{p.name}.kernel.{row}"

    def block_sums(self, mu: FloatArray) -> FloatArray:
        """``(..., P)``: the sum of each sub-population's block of ``mu: (..., X)``."""
        m = np.asarray(mu, dtype=np.float64)
        return np.stack([m[..., p.states].sum(axis=-1) for p in self.populations], axis=-1)

    @property
    def n_states(self) -> int:
        return len(self.states)

    @property
    def n_actions(self) -> int:
        return len(self.actions)

    @cached_property
    def pure_policies(self) -> IntArray:
        """``(K, S)``: every choice of one available action per state.

        Order: lexicographic in the action indices, state 0 varying slowest.
        """
        return pure_policies_of(self.available)

    def uniform_local(self) -> FloatArray:
        """``(S, A)``: uniform over the available actions of each state."""
        a = self.available.astype(np.float64)
        return a / a.sum(axis=1, keepdims=True)

    def index_of_state(self, name: str) -> int:
        return self.states.index(name)


@dataclass(frozen=True, eq=False)
class CompiledGame:
    """A ZS-MFTG ready for the solver and the rollouts.

    ``name``; ``horizon``: ``T``, or None for the discounted infinite horizon; ``discount``:
    ``gamma`` in (0, 1] (1: undiscounted; both summarized by :attr:`kind`); ``rho = N1 / N``;
    ``blue``, ``red``: the :class:`Team` s (``X``/``U`` Blue's states and actions, ``Y``/``V``
    Red's); ``reward_fn`` as :data:`RewardFn`, called through :meth:`reward` (``(B,)``);
    :meth:`blue_kernel` ``(B, X, U, X')`` and :meth:`red_kernel` ``(B, Y, V, Y')`` for
    ``mu: (B, X)``, ``nu: (B, Y)``; ``description``; ``source_text`` and ``source_path``: the
    game file's text and path (empty text for a game built in Python); ``default_resolution``:
    the file's ``solver.resolution`` as ``(R_blue, R_red)`` or None; ``extras``; ``line_of``.
    """

    def __repr__(self) -> str:
        b, r = self.blue, self.red
        kind = "infinite" if self.horizon is None else f"T={self.horizon}"
        disc = f", gamma={self.discount:g}" if self.discount < 1 else ""
        return f"<CompiledGame {self.name} {b.n_states}x{b.n_actions} vs " \
               f"{r.n_states}x{r.n_actions}, {kind}{disc}>"

    name: str
    horizon: int | None
    rho: float
    blue: Team
    red: Team
    reward_fn: RewardFn
    description: str = ""
    source_text: str = ""
    source_path: str = "<memory>"
    #: ``(R_blue, R_red)`` from the file's ``solver.resolution``, or None (a team of several
    #: sub-populations may have a tuple, one resolution per sub-population).
    default_resolution: tuple[TeamResolution, TeamResolution] | None = None
    extras: dict[str, object] = field(default_factory=dict)
    #: ``line_of("blue.kernel.x1.u2")`` -> the line of that key in the source, when known
    line_of: Callable[[str], int | None] | None = None
    #: ``gamma``: the objective is ``sum_t gamma**t r_t``
    discount: float = 1.0

    @cached_property
    def kind(self) -> GameKind:
        """Finite or infinite horizon, and the discount (:mod:`mftg_cli.game.kind`)."""
        return GameKind(self.horizon, self.discount)

    def finite_horizon(self, what: str) -> int:
        """``T``, or a UserError saying that ``what`` needs a finite horizon."""
        if self.horizon is None:
            raise UserError(f"{what}: needs a finite horizon; {self.name} has horizon: infinite")
        return self.horizon

    def where(self, key_path: str) -> str:
        """``FILE:LINE: key.path`` (``FILE: key.path`` when the line is unknown)."""
        line = self.line_of(key_path) if self.line_of is not None else None
        return f"{self.source_path}{'' if line is None else f':{line}'}: {key_path}"

    @property
    def T(self) -> int | None:
        return self.horizon

    def reward(self, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        """``r_t``: ``(B,)`` for ``mu: (B, X)``, ``nu: (B, Y)``; refuses (KernelError, exit 2)
        values that are not finite or exceed :data:`REWARD_BOUND` in magnitude."""
        mu, nu = _batch(mu, nu)
        r = np.broadcast_to(np.asarray(self.reward_fn(t, mu, nu), dtype=np.float64), mu.shape[:1])
        ok = np.abs(r) <= REWARD_BOUND  # False for nan too
        if not ok.all():
            b = int(np.flatnonzero(~ok)[0])
            what = (
                "not finite" if not np.isfinite(r[b]) else f"is {r[b]:.6g}, beyond |r_t| <= 1e300"
            )
            raise KernelError(
                f"{self.where('reward')}: {what} at t={t}, mu={_fmt(mu[b])}, nu={_fmt(nu[b])}"
            )
        return np.array(r)

    def blue_kernel(self, t: int, mu: FloatArray, nu: FloatArray, check: bool = True) -> FloatArray:
        """``F: (B, X, U, X')``, checked to be row-stochastic unless ``check=False``."""
        return self._kernel(self.blue, t, mu, nu, check)

    def red_kernel(self, t: int, mu: FloatArray, nu: FloatArray, check: bool = True) -> FloatArray:
        """``G: (B, Y, V, Y')``, checked to be row-stochastic unless ``check=False``."""
        return self._kernel(self.red, t, mu, nu, check)

    def kernel(
        self, team: Team, t: int, mu: FloatArray, nu: FloatArray, check: bool = True
    ) -> FloatArray:
        return self._kernel(team, t, mu, nu, check)

    def block_kernel(
        self, team: Team, k: int, t: int, mu: FloatArray, nu: FloatArray, check: bool = True
    ) -> FloatArray:
        """Sub-population ``k``'s own kernel ``(B, S_p, A_p, S_p)`` at the pairs ``(mu, nu)``
        (its block of :meth:`kernel`), checked to be row-stochastic unless ``check=False``."""
        mu, nu = _batch(mu, nu)
        p = team.populations[k]
        avail = team.population_available(k)
        if team.block_kernels:
            P = np.asarray(team.block_kernels[k].fn(t, mu, nu), dtype=np.float64)
            P = np.broadcast_to(P, (mu.shape[0], p.n_states, p.n_actions, p.n_states))
        else:
            X, U = team.n_states, team.n_actions
            full = np.broadcast_to(np.asarray(team.kernel(t, mu, nu), dtype=np.float64),
                                   (mu.shape[0], X, U, X))  # fmt: skip
            P = full[:, p.states, p.actions, p.states]
        P = np.where(avail[None, :, :, None], P, 0.0)
        if check:
            check_stochastic(self, team, t, mu, nu, P, k)
        return P

    def block_inputs(self, team: Team, k: int) -> tuple[tuple[int, ...], tuple[int, ...]] | None:
        """The Blue and Red coordinates sub-population ``k``'s kernel reads, or None when not
        known (a team built from a kernel function alone)."""
        if not team.block_kernels:
            return None
        b = team.block_kernels[k]
        return b.mu_cols, b.nu_cols

    def _kernel(
        self, team: Team, t: int, mu: FloatArray, nu: FloatArray, check: bool
    ) -> FloatArray:
        mu, nu = _batch(mu, nu)
        s, a = team.n_states, team.n_actions
        P = np.asarray(team.kernel(t, mu, nu), dtype=np.float64)
        P = np.broadcast_to(P, (mu.shape[0], s, a, s))
        P = np.where(team.available[None, :, :, None], P, 0.0)
        if check:
            check_stochastic(self, team, t, mu, nu, P)
        return P


def check_stochastic(
    game: CompiledGame, team: Team, t: int, mu: FloatArray, nu: FloatArray, P: FloatArray,
    population: int | None = None,
) -> None:  # fmt: skip
    """Raise :class:`KernelError` naming team, state, action, t and the mean fields of each bad row.

    ``P: (B, S, A, S')``, or with ``population`` that sub-population's block
    ``(B, S_p, A_p, S_p)``. Only available (state, action) rows are checked. At most one line
    per (state, action) is reported, at the first offending mean-field pair.
    """
    s0 = a0 = 0
    available = team.available
    if population is not None:
        pop = team.populations[population]
        s0, a0 = pop.states.start, pop.actions.start
        available = team.population_available(population)
    avail = available[None, :, :]
    finite = np.all(np.isfinite(P), axis=-1)
    neg = np.any(P < -ROW_TOL, axis=-1)
    sums = P.sum(axis=-1)
    bad_sum = np.abs(sums - 1.0) > ROW_TOL
    bad = avail & (~finite | neg | bad_sum)
    if not bad.any():
        return
    problems: list[str] = []
    for s, a in zip(*np.nonzero(bad.any(axis=0)), strict=True):
        b = int(np.flatnonzero(bad[:, s, a])[0])
        row = P[b, s, a]
        if not finite[b, s, a]:
            why = "is not finite"
        elif neg[b, s, a]:
            k = int(np.argmin(row))
            why = f"has a negative entry {team.states[s0 + k]}={row[k]:.12g}"
        else:
            why = f"sums to {sums[b, s, a]:.12g}, not 1"
        key = team.kernel_key(s0 + int(s), a0 + int(a))
        problems.append(
            f"{game.where(key)}: row {why} at t={t}, mu={_fmt(mu[b])}, nu={_fmt(nu[b])}"
        )
    raise KernelError(problems)


def _batch(mu: FloatArray, nu: FloatArray) -> tuple[FloatArray, FloatArray]:
    mu = np.atleast_2d(np.asarray(mu, dtype=np.float64))
    nu = np.atleast_2d(np.asarray(nu, dtype=np.float64))
    b = max(mu.shape[0], nu.shape[0])
    return np.broadcast_to(mu, (b, mu.shape[1])), np.broadcast_to(nu, (b, nu.shape[1]))


def _fmt(v: FloatArray) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"
