"""The count-space engine: one dynamic program over joint count states for every finite-population
computation (exact evaluation, the exact best response, the finite game's value).

A finite game of ``N1`` Blue and ``N2`` Red agents is, under count-based play, a Markov game on
joint count states ``s = (m, n)`` (``m: (X,)`` Blue counts summing to ``N1``, ``n: (Y,)`` Red's
summing to ``N2``; :mod:`mftg_cli.finite.counts`). Given ``s`` the teams move independently, so
a stage is described by each team's *choices* and the law of its next counts under each choice
(:mod:`mftg_cli.finite.laws`), and one *stage operator* turns a continuation table into this
stage's values (:mod:`mftg_cli.finite.operators`):

- fixed policies (both teams play strategies: exact evaluation) ``J = r + gamma E[J']``;
- one side optimizing (the exact best response) ``J = r + gamma opt_k E_k[J']``;
- both optimizing (the finite game: pure max-min, matrix-game value, pure min-max) ``J = r +
  gamma val(P_A J' P_B^T)``.

The engine owns what they share: the joint count space (:class:`CountSpace`), the states
reachable from the start (:class:`StateSet`, only those are ever stored), the sizes checked
before work is done, and two drivers over any operator:

- :func:`backward_induction` for a finite horizon ``T``: ``J_T = r_T``,
  ``J_t = r_t + gamma * op(J_{t+1})`` over the states reachable at each ``t`` (objective
  ``sum_{t=0..T} gamma^t r_t``; ``gamma = 1`` is the paper's game);
- exact evaluation of a finite horizon uses its adjoint, :func:`propagate` (the law of the
  joint count state carried forward, one ``t`` held at a time);
- :func:`value_iteration` for the discounted infinite horizon (stationary kernels and reward):
  the reachable states form one closed set, computed once, and so is every stage's data; the
  iteration ``J <- r + gamma op(J)`` stops on the certified bound: an iteration whose sup-norm
  change is ``delta`` and whose operator is exact to ``eps`` leaves ``|J - J*| <= (gamma delta +
  eps) / (1 - gamma)`` (``J* = T J*``, ``T`` a ``gamma``-contraction in sup norm:
  ``|J_{k+1} - J*| <= eps + gamma |J_k - J*| <= eps + gamma (delta + |J_{k+1} - J*|)``).
  Exact evaluation solves the linear system ``(I - gamma P) J = r`` instead
  (:func:`solve_linear`).

A stage operator plugs in through :class:`StageOperator`: ``expand`` evaluates kernels and
strategies at a batch of states and says where each team's agents can land (the engine builds
the next states from it), ``prepare`` builds the stage data against the next state set, and
``backup`` applies the operator to a continuation table.

Shapes: ``C1, C2`` count vectors of each team (:class:`~mftg_cli.finite.teamspace.TeamSpace`
order: :func:`~mftg_cli.coordinator.simplex.grid_counts` for a plain team, the product of its
sub-populations' for a team of several), keys ``ib * C2 + ir``; a state set of ``n`` states;
``K`` value tables iterated together (3 for the finite game); ``B`` a batch of states.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..arrays import BoolArray, FloatArray, IntArray
from ..errors import ResourceError, UserError, echo_number
from ..game.compiled import CompiledGame
from ..game.kind import DEFAULT_TOLERANCE
from .teamspace import Agents, TeamSpace

#: Most count vectors of one team the engine enumerates (a team's count space is listed once).
MAX_COUNT_VECTORS = 5_000_000
#: Elements per temporary block when a batch of states is gathered at once.
BLOCK = 4_000_000
#: Floating-point allowance of one backup, in units of ``max(1, max|J|)``: every stage value is
#: ``r`` plus a convex combination of table entries, whose rounding is a few ulps (16 ulps bound
#: sums of up to 65536 terms).
ROUNDING = 16 * float(np.finfo(np.float64).eps)

#: ``progress(done, total)``: finite horizon ``(t, T)`` after each backward step (``t`` counts
#: down to 0); infinite horizon ``(iteration, max_iterations)``.
Progress = Callable[[int, int], None]


# --------------------------------------------------------------------------- the space
def _of_team(i: int, attr: str, doc: str) -> Any:
    """A read-only property of :class:`CountSpace`: ``self.teams[i].<attr>``."""
    return property(lambda self: getattr(self.teams[i], attr), doc=doc)


@dataclass(frozen=True, eq=False)
class CountSpace:
    """The joint count states of a finite game: Blue's count vectors times Red's, ``C1 * C2`` of
    them, keyed ``ib * C2 + ir``. Each team's count vectors are its
    :class:`~mftg_cli.finite.teamspace.TeamSpace` (``teams``): the product of its
    sub-populations' count spaces, one factor for a plain team; that is how sub-populations
    enter the engine, in this one place."""

    teams: tuple[TeamSpace, TeamSpace]

    @classmethod
    def of(cls, game: CompiledGame, n1: Agents, n2: Agents) -> CountSpace:
        """``n1``, ``n2``: each team's agents (split by its shares) or sizes per sub-population
        (:func:`~mftg_cli.finite.teamspace.team_sizes`)."""
        return cls((TeamSpace.of(game.blue, n1, "--n1"), TeamSpace.of(game.red, n2, "--n2")))

    def team(self, side: str) -> TeamSpace:
        return self.teams[0] if side == "blue" else self.teams[1]

    # each team's sizes, read from its TeamSpace (teams[0] Blue, teams[1] Red)
    n1 = _of_team(0, "n", "Blue's agents ``N1``")
    n2 = _of_team(1, "n", "Red's agents ``N2``")
    X = _of_team(0, "X", "Blue's states (of every sub-population)")
    Y = _of_team(1, "X", "Red's states")
    C1 = _of_team(0, "size", "Blue's count vectors")
    C2 = _of_team(1, "size", "Red's count vectors")
    blue = _of_team(0, "counts", "``(C1, X)`` Blue count vectors (callers check "
                    ":data:`MAX_COUNT_VECTORS` first)")  # fmt: skip
    red = _of_team(1, "counts", "``(C2, Y)`` Red count vectors")

    @property
    def joint(self) -> int:
        return int(self.C1 * self.C2)

    def key(self, blue_counts: IntArray, red_counts: IntArray) -> int:
        """The key of one joint count state ``(m: (X,), n: (Y,))``."""
        ib = int(self.teams[0].index(np.asarray(blue_counts, dtype=np.int64)))
        ir = int(self.teams[1].index(np.asarray(red_counts, dtype=np.int64)))
        return ib * self.C2 + ir

    def pairs(self, ib: IntArray, ir: IntArray) -> tuple[FloatArray, FloatArray]:
        """The empirical mean fields (block vectors ``m^p / N_p``; ``m / N1`` for a plain
        team): ``(B, X)``, ``(B, Y)``."""
        return self.teams[0].mean_field(self.blue[ib]), self.teams[1].mean_field(self.red[ir])

    def label(self) -> str:
        """``N1=3, N2=5`` (with the sizes per sub-population of a team written with them)."""
        return f"N1={self.teams[0].describe()}, N2={self.teams[1].describe()}"

    def check(self, label: str) -> None:
        """Refuse a team whose count vectors are too many to list (:class:`ResourceError`)."""
        for name, ts in (("Blue", self.teams[0]), ("Red", self.teams[1])):
            if ts.size > MAX_COUNT_VECTORS:
                raise ResourceError(
                    f"{label}: {name} has {ts.size:,} count vectors ({ts.states_text()}), "
                    f"above {MAX_COUNT_VECTORS:,}; use fewer agents"
                )


@dataclass(frozen=True, eq=False)
class StateSet:
    """Joint count states in ascending key order: ``keys: (n,)``, ``ib: (n,)``, ``ir: (n,)``."""

    keys: IntArray
    ib: IntArray
    ir: IntArray

    @classmethod
    def of(cls, space: CountSpace, keys: IntArray) -> StateSet:
        k = np.unique(np.asarray(keys, dtype=np.int64))
        ib, ir = np.divmod(k, space.C2)
        return cls(k, ib, ir)

    @property
    def size(self) -> int:
        return int(self.keys.size)

    def find(self, keys: IntArray) -> IntArray:
        """Positions of ``keys`` (any shape; each in the set, or -1 for "none": then ``n``, the
        position of the zero appended to tables by :func:`extend`)."""
        keys = np.asarray(keys, dtype=np.int64)
        pos = np.searchsorted(self.keys, keys)
        pos = np.where(keys < 0, self.size, pos)
        return pos.astype(np.int64)

    def position(self, key: int) -> int:
        """The position of one key, or -1 when it is not in the set."""
        i = int(np.searchsorted(self.keys, key))
        return i if i < self.size and int(self.keys[i]) == key else -1


def extend(J: FloatArray) -> FloatArray:
    """``J: (K, n)`` -> ``(K, n + 1)`` with a 0 appended: the value of a padded (impossible)
    next state, which always has probability 0."""
    return np.concatenate([J, np.zeros((J.shape[0], 1))], axis=1)


# --------------------------------------------------------------------------- supports
def padded_indices(mask: BoolArray) -> IntArray:
    """``mask: (B, C)`` -> ``(B, w)``: each row's True columns ascending, -1 after (``w`` the
    most True in a row, at least 1)."""
    counts = mask.sum(axis=1)
    w = max(1, int(counts.max()) if counts.size else 1)
    out = np.full((mask.shape[0], w), -1, dtype=np.int64)
    rows, cols = np.nonzero(mask)
    slot = np.arange(rows.size) - np.repeat(np.cumsum(counts) - counts, counts)
    out[rows, slot] = cols
    return out


def pad_columns(a: np.ndarray, width: int, fill: float) -> np.ndarray:
    """``a: (B, w, ...)`` padded along axis 1 to ``width`` with ``fill``."""
    if a.shape[1] == width:
        return a
    pad = np.full((a.shape[0], width - a.shape[1], *a.shape[2:]), fill, dtype=a.dtype)
    return np.concatenate([a, pad], axis=1)


@dataclass
class Expansion:
    """What a stage operator computed at ``B`` joint count states.

    ``blue: (B, nb)`` / ``red: (B, nr)``: the next count indices each team can reach (ascending,
    -1 pads); ``blue_law`` / ``red_law``: the law there for a team playing a fixed strategy
    (None for a team that chooses); ``data``: the operator's own arrays, each with a leading
    ``B`` axis (kernels, merged actions, ...).
    """

    blue: IntArray
    red: IntArray
    blue_law: FloatArray | None = None
    red_law: FloatArray | None = None
    data: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def size(self) -> int:
        return int(self.blue.shape[0])

    def take(self, idx: IntArray) -> Expansion:
        return Expansion(
            self.blue[idx],
            self.red[idx],
            None if self.blue_law is None else self.blue_law[idx],
            None if self.red_law is None else self.red_law[idx],
            {k: v[idx] for k, v in self.data.items()},
        )

    @staticmethod
    def concat(parts: Sequence[Expansion]) -> Expansion:
        if len(parts) == 1:
            return parts[0]
        wb = max(p.blue.shape[1] for p in parts)
        wr = max(p.red.shape[1] for p in parts)

        def cat(get: Callable[[Expansion], np.ndarray | None], w: int, fill: float):  # type: ignore[no-untyped-def]
            arrs = [get(p) for p in parts]
            if arrs[0] is None:
                return None
            return np.concatenate([pad_columns(a, w, fill) for a in arrs])  # type: ignore[arg-type]

        return Expansion(
            cat(lambda p: p.blue, wb, -1),
            cat(lambda p: p.red, wr, -1),
            cat(lambda p: p.blue_law, wb, 0.0),
            cat(lambda p: p.red_law, wr, 0.0),
            {k: np.concatenate([p.data[k] for p in parts]) for k in parts[0].data},
        )


def pair_keys(space: CountSpace, blue: IntArray, red: IntArray) -> IntArray:
    """``blue: (B, nb)``, ``red: (B, nr)`` -> ``(B, nb, nr)`` keys of the next joint states
    (-1 where either is a pad)."""
    keys = blue[:, :, None] * space.C2 + red[:, None, :]
    return np.where((blue[:, :, None] < 0) | (red[:, None, :] < 0), -1, keys)


def next_keys(space: CountSpace, exp: Expansion) -> IntArray:
    """The distinct keys of every joint state some state of ``exp`` can move to (ascending)."""
    per = exp.blue.shape[1] * exp.red.shape[1]
    step = max(1, BLOCK // max(1, per))
    out: list[IntArray] = []
    for lo in range(0, exp.size, step):
        k = pair_keys(space, exp.blue[lo : lo + step], exp.red[lo : lo + step]).ravel()
        out.append(np.unique(k[k >= 0]))
    return np.unique(np.concatenate(out)) if out else np.zeros(0, dtype=np.int64)


# --------------------------------------------------------------------------- operators
@dataclass
class Backup:
    """One application of a stage operator: ``values: (K, B)``; ``choice``: what attained
    them (operator-specific, e.g. allocations ``(B, S, A)``), or None; ``eps: (K,)`` a bound on
    how far ``values`` may be from the exact operator's (0 unless a matrix game was solved
    numerically)."""

    values: FloatArray
    choice: np.ndarray | None = None
    eps: FloatArray | None = None


class StageOperator(Protocol):
    """What the drivers need from a stage operator (see the module docstring).

    ``K`` value tables are iterated together; ``label`` opens refusal messages (``"finite game
    (N1=3, N2=5)"``); ``overhead``: the fixed operations of one state in one step.
    ``expand(t, space, states)`` evaluates kernels and strategies at the states (t = 0 for a
    stationary game); ``work(exp)`` estimates the operations of one backup of these states (the
    unit of ``max_work``) and ``setup_work(exp)`` those of building their stage data once;
    ``memory(exp)`` the bytes of their stage data (the largest stage of a finite horizon, all of
    them for an infinite horizon); ``describe(exp)`` text appended to refusals;
    ``prepare(t, exp, nxt)`` builds the stage data against the next state set
    ``nxt`` (``nxt`` is the set itself for the infinite horizon); ``backup(stage, r, gamma, J)``
    applies the operator: ``r: (B,)``, ``J: (K, len(nxt) + 1)`` (:func:`extend`)."""

    K: int
    label: str
    overhead: float

    def expand(self, t: int, space: CountSpace, states: StateSet) -> Expansion: ...

    def work(self, exp: Expansion) -> float: ...

    def setup_work(self, exp: Expansion) -> float: ...

    def memory(self, exp: Expansion) -> float: ...

    def describe(self, exp: Expansion | None) -> str: ...

    def prepare(self, t: int, exp: Expansion, nxt: StateSet) -> object: ...

    def backup(self, stage: object, r: FloatArray, gamma: float, J: FloatArray) -> Backup: ...


@dataclass(frozen=True)
class Limits:
    """Refusal thresholds: joint count states reachable at one ``t`` (or in the closed set),
    operations (:meth:`StageOperator.work`), bytes of stored tables and stage data."""

    max_states: int
    max_work: float
    memory: int


def _refuse_states(op: StageOperator, n: int, t: int | None, limits: Limits,
                   exp: Expansion | None, at_least: bool = False) -> None:  # fmt: skip
    """Refuse ``n`` joint count states at ``t`` (None: the closed set) above ``max_states``;
    ``at_least``: ``n`` is a lower bound, found before the states are listed."""
    if n <= limits.max_states:
        return
    if t is None:
        found = "at least" if at_least else "found so far"
        raise ResourceError(
            f"{op.label}: more than {limits.max_states:,} joint count states are reachable from "
            f"the start (the infinite horizon's closed set: {n:,} {found}), above the "
            f"limit {limits.max_states:,}{op.describe(exp)}"
        )
    raise ResourceError(
        f"{op.label}: {'at least ' if at_least else ''}{n:,} joint count states reachable at "
        f"t={t} exceed the limit {limits.max_states:,}{op.describe(exp)}"
    )


def _refuse_next(op: StageOperator, exp: Expansion, t: int | None, decision: bool,
                 limits: Limits) -> None:  # fmt: skip
    """Refuse, before :func:`next_keys` lists them, next states that cannot fit: one state's
    next joint states are the pairs of its teams' next count vectors, all distinct, so the
    largest ``nb * nr`` over the states is a lower bound on the next set (``t``: its time, None
    in the closed set of an infinite horizon; ``decision``: it is capped by ``max_states``, as
    the states of a decision time and the closed set are). Its keys, their sorted copy and the
    set's two index arrays hold 32 bytes a state."""
    if exp.size == 0:
        return
    nb = (exp.blue >= 0).sum(axis=1).astype(np.int64)
    nr = (exp.red >= 0).sum(axis=1).astype(np.int64)
    least = int(np.max(nb * nr))
    if decision:
        _refuse_states(op, least, t, limits, exp, at_least=True)
    when = "in the closed set" if t is None else f"at t={t}"
    _refuse_memory(op, 32.0 * least, f"the joint count states reachable {when} (at least "
                   f"{least:,} from one state)", limits)  # fmt: skip


def _refuse_work(op: StageOperator, work: float, when: str, limits: Limits,
                 exp: Expansion | None) -> None:  # fmt: skip
    if work > limits.max_work:
        raise ResourceError(
            f"{op.label}: about {work:.3g} operations {when} exceed the limit "
            f"{limits.max_work:.3g}{op.describe(exp)}"
        )


def _refuse_memory(op: StageOperator, need: float, what: str, limits: Limits) -> None:
    from ..memory import format_bytes

    if need > limits.memory:
        raise ResourceError(
            f"{op.label}: {what} need about {format_bytes(int(need))} of memory, over the limit "
            f"of {format_bytes(limits.memory)} (--max-memory)"
        )


def rewards(game: CompiledGame, space: CountSpace, t: int, states: StateSet) -> FloatArray:
    """``r_t`` at the states: ``(n,)`` (``t = 0`` for a stationary game)."""
    return game.reward(t, *space.pairs(states.ib, states.ir))


# --------------------------------------------------------------------------- finite horizon
@dataclass
class Tables:
    """Value tables over reachable states: ``sets[t]`` and ``values[t]: (K, len(sets[t]))``,
    ``choices[t]`` what attained them (operator-specific, None at ``T``); one entry for the
    infinite horizon. ``t0``: the first decision time."""

    sets: list[StateSet]
    values: list[FloatArray]
    choices: list[np.ndarray | None]
    t0: int = 0

    def dense(self, space: CountSpace, t: int, k: int = 0) -> FloatArray:
        """``(C1, C2)``: table ``k`` at ``t`` with NaN where unreachable."""
        out = np.full(space.joint, np.nan)
        out[self.sets[t - self.t0].keys] = self.values[t - self.t0][k]
        return out.reshape(space.C1, space.C2)


def backward_induction(
    game: CompiledGame,
    space: CountSpace,
    op: StageOperator,
    start: int,
    limits: Limits,
    *,
    t0: int = 0,
    progress: Progress | None = None,
    keep_choices: bool = True,
) -> Tables:
    """Finite horizon: ``J_T = r_T`` and ``J_t = r_t + gamma * op(J_{t+1})`` for ``t = T-1..t0``
    over the joint states reachable from ``start`` (a key) at ``t0``.

    The forward pass visits ``t = t0..T-1`` (states, expansions, work and memory checked as it
    goes, before any stage is built); the backward pass builds each ``t``'s stage data, applies
    the operator and frees it. ``keep_choices=False`` drops what attained the values (only the
    tables are kept)."""
    T = game.finite_horizon(op.label)
    gamma = game.discount
    space.check(op.label)
    # The forward pass is one step per t: refuse a horizon whose fixed cost per state alone is
    # beyond the limit before any step runs (at least one state is reachable at every t).
    _refuse_work(op, (T - t0) * op.overhead, f"over {T - t0:,} steps", limits, None)
    sets = [StateSet.of(space, np.array([start]))]
    exps: list[Expansion | None] = []
    work = 0.0
    stored = 0.0
    for t in range(t0, T):
        states = sets[-1]
        _refuse_states(op, states.size, t, limits, None)
        exp = op.expand(t, space, states)
        work += op.work(exp)
        _refuse_work(op, work, f"by t={t}", limits, exp)
        stored += _expansion_bytes(exp) + 8.0 * op.K * states.size
        _refuse_memory(op, stored + op.memory(exp), f"the tables and stage data by t={t}", limits)
        _refuse_next(op, exp, t + 1, t + 1 < T, limits)
        sets.append(StateSet.of(space, next_keys(space, exp)))
        exps.append(exp)
    values: list[FloatArray] = [np.empty((0, 0))] * (T - t0 + 1)
    choices: list[np.ndarray | None] = [None] * (T - t0 + 1)
    last = sets[-1]
    values[-1] = np.repeat(rewards(game, space, T, last)[None, :], op.K, axis=0)
    for t in range(T - 1, t0 - 1, -1):
        i = t - t0
        here = exps[i]
        assert here is not None
        stage = op.prepare(t, here, sets[i + 1])
        b = op.backup(stage, rewards(game, space, t, sets[i]), gamma, extend(values[i + 1]))
        values[i] = b.values
        choices[i] = b.choice if keep_choices else None
        exps[i] = None  # the stage data of t are no longer needed
        if progress is not None:
            progress(t, T)
    return Tables(sets, values, choices, t0)


def _expansion_bytes(exp: Expansion) -> float:
    arrays = [exp.blue, exp.red, exp.blue_law, exp.red_law, *exp.data.values()]
    return float(sum(a.nbytes for a in arrays if a is not None))


def propagate(
    game: CompiledGame,
    space: CountSpace,
    op: StageOperator,
    start: int,
    *,
    chunk: int = 2048,
    progress: Progress | None = None,
    steps: int | None = None,
) -> tuple[float, int]:
    """Finite horizon, both teams fixed (an operator whose expansions carry both laws, e.g. the
    evaluation operator): ``(sum_t gamma^t E[r_t], support)`` by propagating the law of the joint
    count state forward from ``start``, ``support`` the most states with positive probability
    at one ``t``. The adjoint of :func:`backward_induction` (``p_0 J_0 = sum_t gamma^t p_t r_t``)
    that holds one ``t`` at a time instead of a table per ``t``: long horizons cost no memory.

    Given ``s_t`` the teams move independently, so the next joint law is ``sum_i p_i PB_i (x)
    PR_i``, i.e. ``PB^T diag(p) PR: (C1, C2)``, accumulated densely (callers bound ``C1 C2``)
    ``chunk`` states at a time.

    ``steps``: an infinite horizon cut after ``steps`` moves (rewards at ``t = 0..steps``, the
    stationary reward read at ``t = 0``; the operator is expanded at the true ``t``, so
    strategies that depend on ``t`` are honoured); the caller bounds what the cut leaves out.
    """
    if game.horizon is None:
        if steps is None or steps < 0:
            raise ValueError("propagate: an infinite horizon needs the steps it is cut at")
        T = steps
    else:
        T = game.finite_horizon(op.label)
    stationary = game.horizon is None
    gamma = game.discount
    C1, C2 = space.C1, space.C2
    states = StateSet.of(space, np.array([start]))
    p = np.ones(1)
    support = 1
    value = float(p @ rewards(game, space, 0, states))
    for t in range(T):
        exp = op.expand(t, space, states)
        assert exp.blue_law is not None and exp.red_law is not None
        nxt = np.zeros((C1, C2))
        for lo in range(0, p.size, chunk):
            sl = slice(lo, lo + chunk)
            PB = _dense(exp.blue[sl], exp.blue_law[sl], C1)  # (P, C1)
            PR = _dense(exp.red[sl], exp.red_law[sl], C2)  # (P, C2)
            nxt += (PB * p[sl, None]).T @ PR
        ib, ir = np.nonzero(nxt > 0)
        p = nxt[ib, ir]
        p = p / p.sum()  # drop the rounding drift of the products (sum is 1 up to ~1e-15)
        states = StateSet(ib * C2 + ir, ib, ir)  # row-major nonzeros: ascending keys
        support = max(support, int(p.size))
        # gamma = 1: 1.0 * x is x, so undiscounted values are unchanged bit for bit
        value += gamma ** (t + 1) * float(p @ rewards(game, space, 0 if stationary else t + 1,
                                                      states))  # fmt: skip
        if progress is not None:
            progress(t + 1, T)
    return value, support


def _dense(idx: IntArray, law: FloatArray, size: int) -> FloatArray:
    """Padded support indices ``idx: (P, w)`` and their law -> the dense law ``(P, size)``."""
    out = np.zeros((idx.shape[0], size + 1))
    np.put_along_axis(out, np.where(idx >= 0, idx, size), law, axis=1)
    return out[:, :size]


# --------------------------------------------------------------------------- infinite horizon
def closed_set(
    space: CountSpace, op: StageOperator, start: int, limits: Limits
) -> tuple[StateSet, Expansion]:
    """Every joint state reachable from ``start`` (keys), with the operator's expansion at each
    (aligned with the set): a breadth-first search whose frontier is expanded as one batch.
    Refuses (:class:`ResourceError`) as soon as more than ``limits.max_states`` are found."""
    seen = np.array([start], dtype=np.int64)
    frontier = seen
    parts: list[tuple[IntArray, Expansion]] = []
    while frontier.size:
        states = StateSet.of(space, frontier)
        exp = op.expand(0, space, states)
        parts.append((states.keys, exp))
        _refuse_next(op, exp, None, True, limits)
        nxt = next_keys(space, exp)
        frontier = np.setdiff1d(nxt, seen, assume_unique=True)
        seen = np.union1d(seen, frontier)
        _refuse_states(op, int(seen.size), None, limits, exp)
    keys = np.concatenate([k for k, _ in parts])
    exp = Expansion.concat([e for _, e in parts])
    order = np.argsort(keys, kind="stable")
    return StateSet.of(space, keys), exp.take(order)


def expected_iterations(game: CompiledGame, tolerance: float, reward_scale: float = 1.0) -> int:
    """About how many iterations the certified stop needs from ``J = 0``: the first change is
    ``max|r| <= R`` (``R = max(1, reward_scale)``) and it shrinks by ``gamma`` per iteration."""
    g = game.discount
    R = max(1.0, float(reward_scale))
    # delta_k <= gamma^(k-1) R from J = 0, and the stop needs gamma delta_k / (1 - gamma) <= tol
    need = math.log(max(tolerance, 1e-300) * (1.0 - g) / R) / math.log(g)
    return max(1, math.ceil(need))


@dataclass
class FixedPoint:
    """The result of :func:`value_iteration`: the closed set, ``values: (K, n)``, the last
    backup's ``choice``, ``iterations``, ``residual: (K,)`` the last sup-norm change per table,
    ``error_bound: (K,)`` the certified ``|J - J*|`` per table, ``eps`` the operator error
    included in it."""

    states: StateSet
    values: FloatArray
    choice: np.ndarray | None
    iterations: int
    residual: FloatArray
    error_bound: FloatArray
    stage: object
    rewards: FloatArray


#: Full backups between two policy evaluations of :func:`value_iteration`.
EVALUATE_EVERY = 4
#: The backups the work estimate counts for an accelerated iteration (policy evaluation reaches
#: the certified stop in 5 to 10 on the games measured; more are counted as they run).
ACCELERATED_BACKUPS = 20
#: Multiply-adds per unit of the operators' work (their units price a multiply-add of a Python
#: loop over states; a dense LU runs at BLAS speed, about 15 times faster on this machine).
BLAS_SPEEDUP = 15.0


def _solve_work(n: int) -> float:
    """Work units of one policy evaluation: ``n^3 / 3`` (dense LU) or 90 sparse sweeps."""
    dense = n**3 / 3.0 if n <= EVALUATE_DENSE else 90.0 * float(n) ** 2
    return dense / BLAS_SPEEDUP


#: Closed sets up to this many states evaluate a policy by a dense LU (``n^3 / 3``
#: multiply-adds, about 0.1 s at 1200); larger ones by a few GMRES sweeps.
EVALUATE_DENSE = 1200


def value_iteration(
    game: CompiledGame,
    space: CountSpace,
    op: StageOperator,
    start: int,
    limits: Limits,
    *,
    tolerance: float = DEFAULT_TOLERANCE,
    max_iterations: int | None = None,
    progress: Progress | None = None,
    closed: tuple[StateSet, Expansion] | None = None,
    accelerate: bool = True,
) -> FixedPoint:
    """Infinite horizon: ``J <- r + gamma * op(J)`` from ``J = 0`` on the closed set reachable
    from ``start``, until the certified bound ``(gamma delta + eps) / (1 - gamma)`` is at most
    ``tolerance`` for every table (module docstring). ``max_iterations`` (full backups) defaults
    to ``game.kind.default_max_iterations(tolerance)``; not converged within it:
    :class:`UserError` with the bound reached and what to raise. Work is refused up front from
    :func:`expected_iterations` times one backup's :meth:`StageOperator.work`.

    Acceleration (``accelerate``, for operators with ``policy_matrices``): every
    :data:`EVALUATE_EVERY` backups the selections of the last one (allocations, or the stage
    games' optimal mixtures) are held fixed and evaluated exactly, ``J_e = (I - gamma P)^-1 r``
    per table (policy iteration's step), and a full backup of ``J_e`` follows. It replaces the
    iterate only if its change is smaller; either way the certified bound is the one of the last
    full backup, which holds whatever table it started from, so the stop stays honest.
    """
    kind = game.kind
    if not kind.infinite:
        raise ValueError("value_iteration: the game has a finite horizon")
    _check_tolerance(tolerance, max_iterations)
    cap = kind.default_max_iterations(tolerance) if max_iterations is None else max_iterations
    gamma = game.discount
    space.check(op.label)
    states, exp = closed if closed is not None else closed_set(space, op, start, limits)
    r = rewards(game, space, 0, states)
    scale = float(np.max(np.abs(r))) if r.size else 0.0
    # what float64 can certify at this reward scale, refused before any iteration (the closed
    # set is bounded by max_states): below it the stop could never be reached
    check_tolerance(game, tolerance, scale)
    evaluate = getattr(op, "policy_matrices", None) if accelerate else None
    iters = min(cap, expected_iterations(game, tolerance, scale))
    if evaluate is not None:  # policy evaluation: a few backups, and a solve every few
        iters = min(iters, ACCELERATED_BACKUPS)
    per = op.work(exp)
    solve = op.K * _solve_work(states.size) if evaluate is not None else 0.0
    work = op.setup_work(exp) + iters * per + (iters // EVALUATE_EVERY) * solve
    _refuse_work(op, work, f"over about {iters:,} iterations", limits, exp)
    _refuse_memory(op, _expansion_bytes(exp) + op.memory(exp) + 32.0 * op.K * states.size,
                   "the stage data of the closed set", limits)  # fmt: skip
    stage = op.prepare(0, exp, states)
    done = work - iters * per - (iters // EVALUATE_EVERY) * solve  # the setup

    def full(J: FloatArray) -> tuple[Backup, FloatArray, FloatArray]:
        b = op.backup(stage, r, gamma, extend(J))
        delta = np.max(np.abs(b.values - J), axis=1) if J.size else np.zeros(op.K)
        eps = np.zeros(op.K) if b.eps is None else b.eps
        eps = eps + ROUNDING * max(1.0, float(np.max(np.abs(b.values))) if J.size else 1.0)
        return b, delta, (gamma * delta + eps) / (1.0 - gamma)

    J = np.zeros((op.K, states.size))
    bound = delta = np.full(op.K, np.inf)
    k = 0
    while k < cap:
        # Work beyond the estimate (acceleration slower than expected) is bounded too.
        if done + per > limits.max_work:
            raise ResourceError(
                f"{op.label}: about {done + per:.3g} operations after {k:,} iterations exceed "
                f"the limit {limits.max_work:.3g}; the error bound reached is "
                f"{float(np.max(bound)):.3g} (raise --tolerance)"
            )
        b, delta, bound = full(J)
        k += 1
        done += per
        J = b.values
        if progress is not None:
            progress(k, cap)
        if float(np.max(bound)) <= tolerance:
            return FixedPoint(states, J, b.choice, k, delta, bound, stage, r)
        if evaluate is not None and k % EVALUATE_EVERY == 0 and k < cap:
            done += solve + per
            Je = np.stack([_evaluate_policy(P, r, gamma, J[i])
                           for i, P in enumerate(evaluate(stage))])  # fmt: skip
            be, de, boe = full(Je)
            k += 1
            if float(np.max(de)) < float(np.max(delta)):
                b, J, delta, bound = be, be.values, de, boe
                if progress is not None:
                    progress(k, cap)
                if float(np.max(bound)) <= tolerance:
                    return FixedPoint(states, J, b.choice, k, delta, bound, stage, r)
    raise not_converged(op.label, cap, float(np.max(bound)), tolerance, gamma,
                        float(np.max(delta)))  # fmt: skip



def solve(
    game: CompiledGame,
    space: CountSpace,
    op: StageOperator,
    start: int,
    limits: Limits,
    *,
    t0: int = 0,
    tolerance: float = DEFAULT_TOLERANCE,
    max_iterations: int | None = None,
    progress: Progress | None = None,
    keep_choices: bool = True,
) -> tuple[Tables, FixedPoint | None]:
    """The tables of ``op`` from ``start`` (a key): :func:`backward_induction` from ``t0`` for a
    finite horizon, :func:`value_iteration` to the certified ``tolerance`` for an infinite one
    (one stationary table, with its :class:`FixedPoint`; None for a finite horizon)."""
    if game.horizon is None:
        fp = value_iteration(game, space, op, start, limits, tolerance=tolerance,
                             max_iterations=max_iterations, progress=progress)  # fmt: skip
        choice = fp.choice if keep_choices else None
        return Tables([fp.states], [fp.values], [choice]), fp
    tables = backward_induction(game, space, op, start, limits, t0=t0, progress=progress,
                                keep_choices=keep_choices)  # fmt: skip
    return tables, None


@dataclass(kw_only=True)
class Solved:
    """What a solve over the count space ends with (the finite game's value, a best response):
    the ``tables`` over the reachable states of the joint count ``space``, the game's
    ``horizon`` (``T``, None for infinite) and ``discount``, and for an infinite horizon the
    fixed point's ``iterations``, ``residual`` (the last sup-norm change) and ``error_bound``
    (certified ``|J - J*|``), each the largest over the tables; None for a finite horizon."""

    tables: Tables = field(repr=False)
    space: CountSpace = field(repr=False)
    horizon: int | None = None
    discount: float = 1.0
    iterations: int | None = None
    residual: float | None = None
    error_bound: float | None = None

    @property
    def stationary(self) -> bool:
        """True for the infinite horizon: one table (and choice) for every ``t``."""
        return self.horizon is None


def solved(
    game: CompiledGame, space: CountSpace, tables: Tables, fp: FixedPoint | None
) -> dict[str, Any]:
    """The :class:`Solved` fields of a :func:`solve` of ``game`` over ``space``, as keywords
    for the result's constructor."""
    stop: dict[str, Any] = {}
    if fp is not None:
        stop = {"iterations": fp.iterations, "residual": float(np.max(fp.residual)),
                "error_bound": float(np.max(fp.error_bound))}  # fmt: skip
    return {"tables": tables, "space": space, "horizon": game.horizon,
            "discount": game.discount, **stop}  # fmt: skip

def _evaluate_policy(P: object, r: FloatArray, gamma: float, x0: FloatArray) -> FloatArray:
    """``(I - gamma P)^-1 r`` for a sparse stochastic ``P: (n, n)``: dense LU up to
    :data:`EVALUATE_DENSE` states, else a few restarted GMRES sweeps from ``x0`` (any table will
    do: the full backup that follows certifies it)."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import gmres

    assert isinstance(P, sp.csr_matrix | sp.csr_array)
    n = r.size
    A = sp.identity(n, format="csr") - gamma * P
    if n <= EVALUATE_DENSE:
        return np.asarray(np.linalg.solve(A.toarray(), r), dtype=np.float64)
    x, _ = gmres(A, r, x0=x0, rtol=1e-13, atol=0.0, restart=30, maxiter=3)
    return np.asarray(x, dtype=np.float64)


def transition_matrix(n: int, pos: IntArray, pa: FloatArray, pb: FloatArray, lo: int = 0
                      ) -> tuple[IntArray, IntArray, FloatArray]:  # fmt: skip
    """The nonzeros ``(rows, cols, values)`` of the joint law ``pa (x) pb`` of states ``lo ..
    lo + B - 1`` of a closed set of ``n``: ``pos: (B, nb, nr)`` positions (``n`` for pads),
    ``pa: (B, nb)``, ``pb: (B, nr)``."""
    w = pa[:, :, None] * pb[:, None, :]
    ok = (pos < n) & (w > 0)
    rows = np.broadcast_to(np.arange(lo, lo + pos.shape[0])[:, None, None], pos.shape)
    return rows[ok], pos[ok], w[ok]


def csr(n: int, parts: list[tuple[IntArray, IntArray, FloatArray]]) -> object:
    """A ``scipy.sparse`` ``(n, n)`` matrix from :func:`transition_matrix` pieces."""
    import scipy.sparse as sp

    rows = np.concatenate([p[0] for p in parts])
    cols = np.concatenate([p[1] for p in parts])
    vals = np.concatenate([p[2] for p in parts])
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))


def least_tolerance(game: CompiledGame, reward_scale: float) -> float:
    """The smallest ``--tolerance`` the count-space iteration accepts: ``mftg solve``'s rule
    (:func:`mftg_cli.coordinator.stationary.least_tolerance`: twice the bound's floor ``eps /
    (1 - gamma)`` at the largest magnitude a value may have, ``reward_scale / (1 - gamma)``)
    with this engine's rounding: every certified bound adds ``eps = ROUNDING * max(1,
    max|J|)`` (:func:`value_iteration`), so it can never drop below that."""
    g = game.discount
    return 2 * ROUNDING * max(1.0, reward_scale / (1.0 - g)) / (1.0 - g)


def check_tolerance(game: CompiledGame, tolerance: float, reward_scale: float) -> None:
    """Refuse (UserError naming ``--tolerance``) a tolerance below :func:`least_tolerance`, in
    the words ``mftg solve`` uses."""
    from ..coordinator.stationary import _round_up

    least = least_tolerance(game, reward_scale)
    if tolerance < least:
        raise UserError(
            f"--tolerance: {tolerance:g} is below what float64 rounding certifies for this game "
            f"(about {least / 2:.1g} at gamma = {game.discount:g}); use at least "
            f"{_round_up(least)}"
        )


def _check_tolerance(tolerance: float, max_iterations: int | None) -> None:
    if not (isinstance(tolerance, int | float) and math.isfinite(tolerance) and tolerance > 0):
        raise UserError(f"--tolerance: must be a positive number, not {echo_number(tolerance)}")
    if max_iterations is not None and (
        isinstance(max_iterations, bool) or not isinstance(max_iterations, int)
        or max_iterations < 1
    ):  # fmt: skip
        raise UserError(f"--max-iterations: must be a positive integer, not {max_iterations!r}")


def not_converged(label: str, cap: int, bound: float, tolerance: float, gamma: float,
                  delta: float) -> UserError:  # fmt: skip
    """The refusal of a fixed-point iteration that hit ``--max-iterations``: the bound reached,
    and how many more iterations the contraction needs at this rate. The bound is ``(gamma
    delta + eps) / (1 - gamma)``: when its rounding part ``eps / (1 - gamma)`` alone (the bound
    less the contraction's part) is above the tolerance, no number of iterations can meet it,
    and the message says so instead of advising more iterations."""
    floor = bound - gamma * delta / (1.0 - gamma)
    if floor >= tolerance:
        from ..coordinator.stationary import _round_up

        return UserError(
            f"{label}: not converged within --max-iterations {cap:,}: the error bound "
            f"{bound:.3g} has stalled (its float64 rounding part alone is {floor:.3g}, above "
            f"--tolerance {tolerance:.3g}), so more iterations will not lower it; use "
            f"--tolerance {_round_up(bound)} or more"
        )
    more = 0
    if bound > tolerance and bound > 0 and delta > 0:
        more = math.ceil(math.log(tolerance / bound) / math.log(gamma))
    return UserError(
        f"{label}: not converged within --max-iterations {cap:,}: the error bound is "
        f"{bound:.3g}, above --tolerance {tolerance:.3g}; raise --max-iterations (about "
        f"{cap + max(more, 1):,}) or --tolerance"
    )


# --------------------------------------------------------------------------- linear systems
#: States up to which :func:`solve_linear` factors ``I - gamma P`` densely (LU: ``n^3 / 3``
#: multiply-adds, about 0.1 s at 2000); above, GMRES on the sparse matrix.
DENSE_SOLVE = 2500


@dataclass
class LinearSolution:
    """``J: (n,)`` solving ``(I - gamma P) J = r``, ``iterations`` (1 for a direct solve),
    ``residual`` the sup norm of ``r + gamma P J - J`` and ``error_bound = residual / (1 -
    gamma)``, a certified bound on ``|J - J*|`` (``(I - gamma P)^-1`` has sup norm at most
    ``1 / (1 - gamma)`` for a stochastic ``P``)."""

    J: FloatArray
    iterations: int
    residual: float
    error_bound: float


def solve_linear(P: object, r: FloatArray, gamma: float, tolerance: float,
                 label: str) -> LinearSolution:  # fmt: skip
    """``P``: a ``scipy.sparse`` ``(n, n)`` row-stochastic matrix (rows: states; columns: next
    states, the same set). Dense LU up to :data:`DENSE_SOLVE` states, else restarted GMRES until
    the certified bound is at most ``tolerance`` (a UserError if it cannot get there)."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import gmres

    assert isinstance(P, sp.csr_matrix | sp.csr_array)
    n = r.size
    A = sp.identity(n, format="csr") - gamma * P
    iterations = 1
    if n <= DENSE_SOLVE:
        J = np.linalg.solve(A.toarray(), r)
    else:
        J = r / (1.0 - gamma)  # a start within max|r| (1 + gamma) / (1 - gamma) of J*
        J = np.clip(J, r.min() / (1 - gamma), r.max() / (1 - gamma))
        for _ in range(50):
            J, _info = gmres(A, r, x0=J, rtol=1e-14, atol=0.0, restart=60, maxiter=20)
            iterations += 1
            res = float(np.max(np.abs(r - A @ J)))
            if res / (1.0 - gamma) <= tolerance:
                break
    res = float(np.max(np.abs(r + gamma * (P @ J) - J))) if n else 0.0
    res += ROUNDING * max(1.0, float(np.max(np.abs(J))) if n else 1.0)
    bound = res / (1.0 - gamma)
    if bound > tolerance:
        raise UserError(
            f"{label}: the linear system did not reach --tolerance {tolerance:.3g} (error bound "
            f"{bound:.3g}); use Monte Carlo (drop --exact)"
        )
    return LinearSolution(np.asarray(J, dtype=np.float64), iterations, res, bound)
