"""Team strategies for finite-population rollouts.

Under mean-field sharing every agent sees its own state and both teams' empirical distributions
``(mu^N_t, nu^N_t)``. An *identical team strategy* maps ``(t, mu, nu)`` to one local policy
``pi: (S, A)`` (rows stochastic over the available actions) that every agent of the team applies
to its own state. :class:`Strategy` is that map, evaluated in batches: ``batch(t, mu: (B, X),
nu: (B, Y)) -> (B, S, A)`` for ``t = 0..T-1`` (``S, A`` the team's states and actions).

Built-in strategy specs (``make_strategy(spec, side, game, solution)``):

| spec | side | local policy at ``(t, mu, nu)`` |
|---|---|---|
| ``maxmin`` | blue | ``one_step(kind="lower").blue_local``: Blue's max-min policy ``alpha*_t`` |
| ``reply`` | blue | ``one_step(kind="upper").blue_local``: Blue's reply inside the min-max |
| ``minmax`` | red | ``one_step(kind="upper").red_local``: Red's min-max policy ``beta*_t`` |
| ``response`` | red | ``one_step(kind="lower").red_local``: Red's reply inside the max-min |
| ``uniform`` | both | uniform over the available actions |
| ``policy:FILE`` | both | fixed local policies from a YAML file (:func:`load_policy_file`) |
| ``learned`` | both | a learned solution's network for the side (:class:`LearnedStrategy`) |
| ``python:FILE.py:NAME`` | both | NAME(t, mu, nu) of FILE.py (:class:`CallableStrategy`) |

With a learned solution (:class:`~mftg_cli.learned.solution.LearnedSolution`: networks, no
value tables) ``maxmin`` (Blue) and ``minmax`` (Red), the defaults, are that side's learned
strategy, as ``learned`` is; ``reply`` and ``response`` (replies inside the coordinator's
one-step max-min) do not exist there and are refused in one line.

The coordinator strategies call :func:`mftg_cli.coordinator.solver.one_step` at the exact empirical
pair (no nearest-grid lookup); a :class:`StepCache` keeps each ``Step`` per ``(t, kind, mu, nu)``
and is shared between the two teams of one evaluation (``maxmin`` and ``response`` reuse one call).

A discounted infinite horizon (``game.horizon is None``) is stationary: ``uniform`` and
``policy:FILE`` give one local policy for every ``t`` (:class:`FixedStrategy` with
``stationary``; a policy file keyed by time steps is refused), and a stationary solution
(``solution.stationary``) is asked at ``t = 0`` whatever ``t`` the caller passes, so each count
pair is solved once. Callers always pass the true step ``t`` (a Python callable may read it);
:meth:`Strategy.ignores_t` says which strategies are known not to, which the exact methods of
an infinite horizon need (``rollouts.exact_evaluation`` propagates the others over the steps
that matter; the best response to one is refused).

Policy files name actions per state within the state's own sub-population: sub-populations may
repeat each other's action names (``games/two_kinds.yaml``), each name then a different slot.

More strategies plug in with :func:`register_strategy` (the gap work adds ``best-response``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from importlib import import_module
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..arrays import FloatArray, IntArray
from ..coordinator.solution import Solution
from ..coordinator.solver import Step, StepBatch, one_step_batch
from ..errors import GameError, UserError
from ..game.compiled import CompiledGame, Team
from ..game.yamlload import duplicates, load_yaml, read_text
from ..learned.solution import LearnedSolution
from .teamspace import Agents

SIDES = ("blue", "red")
#: Tolerance on policy-file rows summing to 1 (as for kernel rows in the game format).
ROW_TOL = 1e-9
#: Modules imported on an unknown spec name, so that they can register more strategies.
PLUGIN_MODULES = ("mftg_cli.finite.best_response",)
#: why a grid coordinator's reply cannot be played from a learned solution (after ``--side spec: ``)
LEARNED_REFUSAL = ("a learned solution has no coordinator replies; use learned, uniform, "
                   "policy:FILE or best-response")  # fmt: skip


# --------------------------------------------------------------------------- strategies
class Strategy:
    """An identical team strategy: ``(t, mu, nu) -> pi_t: (S, A)``.

    Subclasses implement :meth:`batch`. ``state_dependent`` is False when the policy ignores the
    empirical distributions (then callers may evaluate it once per ``t``).
    """

    name: str = "strategy"
    side: str = "blue"
    state_dependent: bool = True
    #: True for a team played by count allocations (e.g. an exact best response): the rollouts
    #: then call :meth:`allocate_batch` and move exactly ``k[s, a]`` agents with action ``a``.
    allocation: bool = False

    def batch(self, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        """``mu: (B, X)``, ``nu: (B, Y)`` -> ``(B, S, A)`` local policies."""
        raise NotImplementedError

    def ignores_t(self) -> bool:
        """True when the policies are known not to depend on ``t`` (stationary). A discounted
        infinite horizon's exact methods evaluate such a strategy once per count state (a
        fixed point at ``t = 0``); any other, e.g. a Python callable, is called at every ``t``
        it is played at (``rollouts.exact_evaluation``), or refused where an exact method
        cannot (the best response to it). False unless a subclass knows better."""
        return False

    def allocate_batch(self, t: int, blue_counts: IntArray, red_counts: IntArray) -> IntArray:
        """Allocation strategies only: ``(B, X)``, ``(B, Y)`` counts -> ``(B, S, A)`` action
        counts (row ``s`` sums to the team's count at ``s``)."""
        raise NotImplementedError

    def __call__(self, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        """One pair: ``mu: (X,)``, ``nu: (Y,)`` -> ``(S, A)``."""
        return self.batch(t, np.asarray(mu, dtype=np.float64)[None], np.asarray(nu)[None])[0]


class FixedStrategy(Strategy):
    """Local policies that depend on ``t`` only: ``policies: (T, S, A)``; ``stationary``: one
    policy ``(1, S, A)`` for every ``t`` (an infinite horizon's, or a stationary policy file)."""

    state_dependent = False

    def __init__(
        self, name: str, side: str, policies: FloatArray, stationary: bool = False
    ) -> None:
        self.name, self.side = name, side
        self.policies = np.asarray(policies, dtype=np.float64)
        self.stationary = stationary
        if stationary and self.policies.shape[0] != 1:
            raise ValueError("a stationary FixedStrategy has one policy: (1, S, A)")

    def batch(self, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        pol = self.policies[0 if self.stationary else t]
        return np.broadcast_to(pol, (mu.shape[0], *self.policies.shape[1:]))

    def ignores_t(self) -> bool:
        return self.stationary or bool(np.all(self.policies == self.policies[:1]))


class StepFn(Protocol):
    def __call__(
        self, game: CompiledGame, sol: Solution, t: int, mu: FloatArray, nu: FloatArray, kind: str
    ) -> Any: ...


_STEP_FIELDS = ("value", "blue_target", "red_target", "blue_local", "red_local")


@dataclass
class _Table:
    """The solved pairs of one ``(t, kind)``: row ``index[key]`` of ``rows``."""

    index: dict[bytes, int] = field(default_factory=dict)
    rows: StepBatch | None = None


@dataclass
class StepCache:
    """``solver.one_step`` results per ``(t, kind, mu, nu)`` for one game and solution.

    Missing pairs of a batch are solved together by ``solver.one_step_batch``. ``step_fn``, when
    given, replaces it by a per-pair function with ``one_step``'s signature (tests). ``calls``
    counts the one-step problems actually solved. A pair's key is the bytes of ``(mu, nu)``, so
    callers should compute empirical distributions the same way (``counts / N``). A stationary
    solution (``solution.stationary``, the infinite horizon) has one policy for every ``t``:
    every ``t`` is read as 0, so each pair is solved once.
    """

    game: CompiledGame
    solution: Solution
    step_fn: StepFn | None = None
    tables: dict[tuple[int, str], _Table] = field(default_factory=dict)
    calls: int = 0

    def get(self, t: int, kind: str, mu: FloatArray, nu: FloatArray) -> Step:
        """One pair: ``mu: (X,)``, ``nu: (Y,)``."""
        mu = np.asarray(mu, dtype=np.float64)
        nu = np.asarray(nu, dtype=np.float64)
        r = self.get_many(t, kind, mu[None], nu[None])
        return Step(
            float(r.value[0]), r.blue_target[0], r.red_target[0], r.blue_local[0], r.red_local[0]
        )

    def get_many(self, t: int, kind: str, mu: FloatArray, nu: FloatArray) -> StepBatch:
        """``mu: (B, X)``, ``nu: (B, Y)`` -> the ``B`` steps as arrays."""
        if self.stationary:
            t = 0
        pair = np.ascontiguousarray(np.concatenate([mu, nu], axis=1), dtype=np.float64)
        keys: list[bytes] = pair.view(np.dtype((np.void, pair.shape[1] * 8))).ravel().tolist()  # type: ignore[assignment]
        table = self.tables.setdefault((t, kind), _Table())
        index = table.index
        found = list(map(index.get, keys))  # row of each pair, None when not solved yet
        if None in found:
            new: dict[bytes, int] = {}  # first position in the batch of each new key
            for b, (k, f) in enumerate(zip(keys, found, strict=True)):
                if f is None and k not in new:
                    new[k] = b
            rows = np.fromiter(new.values(), dtype=np.int64, count=len(new))
            nx = mu.shape[1]
            solved = self._solve(t, kind, pair[rows, :nx], pair[rows, nx:])
            base = 0 if table.rows is None else table.rows.value.shape[0]
            table.rows = solved if table.rows is None else StepBatch.concat([table.rows, solved])
            index.update(zip(new, range(base, base + len(new)), strict=True))
            self.calls += rows.size
            found = list(map(index.get, keys))
        assert table.rows is not None
        return table.rows.take(np.array(found, dtype=np.int64))

    @property
    def stationary(self) -> bool:
        """The solution has no ``t`` axis (``Solution.stationary``; False when absent)."""
        return bool(getattr(self.solution, "stationary", False))

    def _solve(self, t: int, kind: str, mu: FloatArray, nu: FloatArray) -> StepBatch:
        if self.step_fn is not None:
            steps = [
                self.step_fn(self.game, self.solution, t, mu[b], nu[b], kind)
                for b in range(mu.shape[0])
            ]
            return StepBatch(
                *(np.array([np.asarray(getattr(s, f)) for s in steps]) for f in _STEP_FIELDS)
            )
        sb = one_step_batch(self.game, self.solution, t, mu, nu, kind)
        return StepBatch(*(np.asarray(getattr(sb, f), dtype=np.float64) for f in _STEP_FIELDS))


class CoordinatorStrategy(Strategy):
    """A local policy read off ``one_step(kind)`` at the exact empirical pair."""

    def __init__(self, name: str, side: str, kind: str, cache: StepCache) -> None:
        self.name, self.side, self.kind, self.cache = name, side, kind, cache

    def batch(self, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        rows = self.cache.get_many(t, self.kind, mu, nu)
        return rows.blue_local if self.side == "blue" else rows.red_local

    def ignores_t(self) -> bool:
        return self.cache.stationary  # a stationary solution is asked at t = 0 for every t


def solution_strategy(
    game: CompiledGame, solution: Solution, side: str, cache: StepCache | None = None
) -> Strategy:
    """A grid solution as a coordination strategy: Blue's max-min (``maxmin``) or Red's
    min-max (``minmax``), the local policy of ``one_step`` at the exact pair (at ``t = 0`` for
    every ``t`` of a stationary solution). The one adapter from a solution to the interface."""
    spec = "maxmin" if side == "blue" else "minmax"
    return make_strategy(spec, side, game, solution, cache=cache)


class LearnedStrategy(Strategy):
    """A learned network's local policies at the exact pair (:mod:`mftg_cli.learned`): Blue's
    or Red's trained coordination strategy, ``t`` ignored when stationary."""

    def __init__(self, solution: LearnedSolution, side: str, name: str | None = None) -> None:
        self.solution, self.side = solution, side
        self.name = name or ("learned-blue" if side == "blue" else "learned-red")

    def batch(self, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        return self.solution.local_policies(self.side, t, mu, nu)

    def ignores_t(self) -> bool:
        return self.solution.stationary


def learned_strategy(solution: LearnedSolution, side: str) -> Strategy:
    """A learned solution's strategy for ``side``: the one adapter from its networks to the
    interface."""
    return LearnedStrategy(solution, side)


# --------------------------------------------------------------------------- registry
class CallableStrategy(Strategy):
    """A Python function ``fn(t, mu: (X,), nu: (Y,))`` as an identical team strategy, the
    third kind beside a grid solution's and a learned one's: its answer is a ``{state:
    {action: p}}`` mapping (a policy file's stationary form) or an ``(S, A)`` array, checked at
    every call (finite, >= 0, zero off the available actions, rows summing to 1 within
    :data:`ROW_TOL`); a wrong answer is a UserError naming ``where``, ``t`` and the pair.
    ``fn`` is called once per pair with copies of the mean fields; its own exceptions
    propagate (the ``python:FILE.py:NAME`` spec turns them into one-line errors)."""

    def __init__(self, fn: Callable[..., Any], side: str, team: Team, where: str = "",
                 name: str = "") -> None:  # fmt: skip
        self.fn, self.side, self.team = fn, side, team
        self.where = where or side
        self.name = name or f"callable:{getattr(fn, '__name__', 'policy')}"

    def batch(self, t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        S, A = self.team.n_states, self.team.n_actions
        out = np.empty((mu.shape[0], S, A))
        for b in range(mu.shape[0]):
            got = self.fn(t, mu[b].copy(), nu[b].copy())
            where = f"{self.where} (t={t}, mu={np.round(mu[b], 6).tolist()})"
            if isinstance(got, Mapping):
                out[b] = parse_policy(dict(got), self.team, 1, where, stationary=True)[0]
                continue
            try:
                a = np.asarray(got, dtype=np.float64)
            except (TypeError, ValueError):
                a = np.zeros(0)
            ok = (a.shape == (S, A) and bool(np.all(np.isfinite(a))) and bool(np.all(a >= 0))
                  and bool(np.all(a[~self.team.available] == 0))
                  and bool(np.allclose(a.sum(axis=1), 1.0, rtol=0, atol=ROW_TOL)))  # fmt: skip
            if not ok:
                text = repr(got)
                text = text if len(text) <= 40 else text[:37] + "..."
                raise UserError(f"{where}: the callable returned {type(got).__name__} {text}; "
                                f"expected {{state: {{action: p}}}} or an ({S}, {A}) array of "
                                "local policies on the available actions")  # fmt: skip
            out[b] = a
        return out


@dataclass
class StrategyContext:
    """What a strategy factory may use. ``n1, n2`` and ``opponent`` are set by callers that know
    them (the rollouts set ``n1, n2``: each team's agents, or its sizes per sub-population; a
    best response needs the opponent)."""

    game: CompiledGame
    solution: Solution | LearnedSolution | None
    side: str
    cache: StepCache | None = None
    n1: Agents | None = None
    n2: Agents | None = None
    opponent: Strategy | None = None
    extras: dict[str, object] = field(default_factory=dict)

    @property
    def team(self) -> Team:
        return self.game.blue if self.side == "blue" else self.game.red

    def step_cache(self, spec: str) -> StepCache:
        if self.solution is None:
            raise UserError(f"--{self.side} {spec}: needs a solved game (a results file)")
        if isinstance(self.solution, LearnedSolution):
            raise UserError(f"--{self.side} {spec}: {LEARNED_REFUSAL}")
        if self.cache is None:
            self.cache = StepCache(self.game, self.solution)
        return self.cache


#: ``factory(arg, ctx)``: ``arg`` is the text after ``name:`` in the spec, or None.
StrategyFactory = Callable[[str | None, StrategyContext], Strategy]


@dataclass(frozen=True)
class StrategyInfo:
    name: str
    factory: StrategyFactory
    sides: tuple[str, ...]
    takes_arg: bool
    help: str
    #: what the argument after ``name:`` is, in messages and listings
    arg: str = "FILE"


_REGISTRY: dict[str, StrategyInfo] = {}


def register_strategy(
    name: str,
    factory: StrategyFactory,
    sides: Iterable[str] = SIDES,
    takes_arg: bool = False,
    help: str = "",
    arg: str = "FILE",
) -> None:
    """Make ``name`` (or ``name:ARG`` when ``takes_arg``, ``arg`` naming ARG) a valid spec for
    the given sides."""
    _REGISTRY[name] = StrategyInfo(name, factory, tuple(sides), takes_arg, help, arg)


def strategy_names(side: str) -> list[str]:
    """The registered spec names usable by ``side`` (``policy`` shown as ``policy:FILE``)."""
    return [
        f"{i.name}:{i.arg}" if i.takes_arg else i.name
        for i in _REGISTRY.values() if side in i.sides
    ]  # fmt: skip


def _load_plugins() -> None:
    for mod in PLUGIN_MODULES:
        try:
            import_module(mod)
        except ModuleNotFoundError as e:
            if e.name != mod:
                raise


def make_strategy(
    spec: str,
    side: str,
    game: CompiledGame,
    solution: Solution | LearnedSolution | None,
    *,
    cache: StepCache | None = None,
    n1: Agents | None = None,
    n2: Agents | None = None,
    opponent: Strategy | None = None,
) -> Strategy:
    """Build the strategy named by ``spec`` (``maxmin``, ``policy:FILE``, ...) for ``side``.

    ``solution``: a grid :class:`~mftg_cli.coordinator.solution.Solution`, a
    :class:`~mftg_cli.learned.solution.LearnedSolution` (``maxmin``/``minmax``/``learned``: its
    networks; ``reply``/``response`` refused) or None (``uniform``, ``policy:FILE``, a best
    response to a given opponent).

    Raises :class:`UserError` (one line naming ``--blue``/``--red``) for an unknown name, a name
    meant for the other team, or a bad argument.
    """
    if side not in SIDES:
        raise ValueError(f"side must be blue or red, not {side!r}")
    name, sep, arg = spec.partition(":")
    if name not in _REGISTRY:
        _load_plugins()
    info = _REGISTRY.get(name)
    opt = f"--{side}"
    if info is None or side not in info.sides:
        raise UserError(
            f"{opt}: unknown strategy {spec!r} (choose from {', '.join(strategy_names(side))})"
        )
    if info.takes_arg and not (sep and arg):
        raise UserError(f"{opt}: {name} needs an argument: {name}:{info.arg}")
    if not info.takes_arg and sep:
        raise UserError(f"{opt}: {name} takes no argument (got {spec!r})")
    ctx = StrategyContext(game, solution, side, cache, n1, n2, opponent)
    return info.factory(arg if sep else None, ctx)


def _coordinator(kind: str) -> StrategyFactory:
    def factory(arg: str | None, ctx: StrategyContext) -> Strategy:
        names = {("blue", "lower"): "maxmin", ("blue", "upper"): "reply"}
        names |= {("red", "upper"): "minmax", ("red", "lower"): "response"}
        name = names[(ctx.side, kind)]
        if isinstance(ctx.solution, LearnedSolution) and name in ("maxmin", "minmax"):
            return learned_strategy(ctx.solution, ctx.side)  # the side's own, not a reply
        return CoordinatorStrategy(name, ctx.side, kind, ctx.step_cache(name))

    return factory


def _learned(arg: str | None, ctx: StrategyContext) -> Strategy:
    if not isinstance(ctx.solution, LearnedSolution):
        what = "no results file" if ctx.solution is None else "a grid solution (mftg solve)"
        raise UserError(f"--{ctx.side} learned: needs a learned results file (mftg learn), not "
                        f"{what}; a grid solution's strategies are maxmin and minmax")  # fmt: skip
    return learned_strategy(ctx.solution, ctx.side)


def _uniform(arg: str | None, ctx: StrategyContext) -> Strategy:
    steps = 1 if ctx.game.horizon is None else ctx.game.horizon
    pol = np.broadcast_to(ctx.team.uniform_local(), (steps, *ctx.team.available.shape))
    return FixedStrategy("uniform", ctx.side, np.array(pol), stationary=ctx.game.horizon is None)


def load_python_function(spec: str, option: str) -> tuple[Callable[..., Any], str]:
    """``FILE.py:NAME`` -> the function ``NAME`` defined by running ``FILE.py`` as a module
    (not put on ``sys.path``; registered in ``sys.modules`` as ``mftg_user_strategy_<stem>``,
    which dataclasses and pickling in it need), and its label ``python:FILE.py:NAME``.
    A missing file, a file that fails to run, or a missing or non-callable ``NAME`` is one
    UserError line naming ``option``."""
    import importlib.util
    import sys
    import traceback

    file, sep, name = spec.rpartition(":")
    label = f"python:{spec}"
    if not sep or not file or not name.isidentifier():
        raise UserError(f"{option} {label}: expected python:FILE.py:NAME, NAME the function's "
                        "name")  # fmt: skip
    path = Path(file)
    if not path.is_file():
        raise UserError(f"{option} {label}: no such file {file}")
    mod_spec = importlib.util.spec_from_file_location(f"mftg_user_strategy_{path.stem}", path)
    if mod_spec is None or mod_spec.loader is None:
        raise UserError(f"{option} {label}: {file} cannot be loaded as a Python module")
    module = importlib.util.module_from_spec(mod_spec)
    sys.modules[mod_spec.name] = module
    try:
        mod_spec.loader.exec_module(module)
    except Exception as e:  # the user's file: any failure is theirs, reported in one line
        sys.modules.pop(mod_spec.name, None)
        frames = [f for f in traceback.extract_tb(e.__traceback__) if f.filename == str(path)]
        line = getattr(e, "lineno", None) if isinstance(e, SyntaxError) else (
            frames[-1].lineno if frames else None)  # fmt: skip
        at = f"{file}:{line}" if line else file
        raise UserError(f"{option} {label}: running {at} raised {type(e).__name__}: "
                        f"{str(e).splitlines()[0] if str(e) else ''}".rstrip(": ")) from None
    fn = getattr(module, name, None)
    if not callable(fn):
        what = "is not defined" if fn is None else f"is a {type(fn).__name__}, not a function"
        raise UserError(f"{option} {label}: {name} {what} in {file}")
    return fn, label


def _python(arg: str | None, ctx: StrategyContext) -> Strategy:
    assert arg is not None
    option = f"--{ctx.side}"
    fn, label = load_python_function(arg, option)

    def called(t: int, mu: FloatArray, nu: FloatArray) -> Any:
        try:
            return fn(t, mu, nu)
        except Exception as e:  # the user's function: reported in one line, with the pair
            raise UserError(f"{option} {label}: raised {type(e).__name__} at t={t}, mu="
                            f"{np.round(mu, 6).tolist()}, nu={np.round(nu, 6).tolist()}: "
                            f"{str(e).splitlines()[0] if str(e) else ''}".rstrip(": "))  from None

    return CallableStrategy(called, ctx.side, ctx.team, where=f"{option} {label}", name=label)


def _policy(arg: str | None, ctx: StrategyContext) -> Strategy:
    assert arg is not None
    pol = load_policy_file(arg, ctx.team, ctx.game.horizon, option=f"--{ctx.side}")
    return FixedStrategy(f"policy:{arg}", ctx.side, pol, stationary=ctx.game.horizon is None)


register_strategy(
    "maxmin", _coordinator("lower"), ("blue",), help="Blue's max-min policy (one_step lower)"
)
register_strategy(
    "reply", _coordinator("upper"), ("blue",), help="Blue's reply in the min-max (one_step upper)"
)
register_strategy(
    "minmax", _coordinator("upper"), ("red",), help="Red's min-max policy (one_step upper)"
)
register_strategy(
    "response", _coordinator("lower"), ("red",), help="Red's reply in the max-min (one_step lower)"
)
register_strategy("uniform", _uniform, help="uniform over the available actions")
register_strategy("learned", _learned, help="the side's learned network (a learned results file)")
register_strategy("policy", _policy, takes_arg=True, help="fixed local policies from a YAML file")
register_strategy("python", _python, takes_arg=True,
                  arg="FILE.py:NAME", help="a Python function NAME(t, mu, nu) -> local policy "
                  "in FILE.py (runs FILE.py: name only files you trust)")  # fmt: skip


# --------------------------------------------------------------------------- policy files
def load_policy_file(
    path: str | Path, team: Team, horizon: int | None, option: str = "policy"
) -> FloatArray:
    """Read fixed local policies for ``team``: ``(T, S, A)`` (``(1, S, A)`` for an infinite
    horizon, ``horizon=None``, which takes only the stationary form: a file keyed by time steps
    is refused in one line naming ``option``).

    Format (YAML), either *stationary* (one local policy for every ``t``)::

        x1: {u1: 0.3, u2: 0.7}
        x2: u1                  # shorthand for {u1: 1}

    or *per time step*, keys ``0..T-1`` and optionally ``default`` for the steps not listed::

        0: {x1: u2, x2: u1}
        default: {x1: {u1: 0.5, u2: 0.5}, x2: u1}

    Every state of the team must be given; actions not listed get probability 0; listed
    actions must be the team's and available in that state; probabilities are numbers >= 0
    summing to 1 (tolerance 1e-9). Errors are :class:`UserError` lines ``FILE: key.path: msg``.
    """
    path = Path(path)
    where = str(path)
    head = f"{where}: "
    try:
        # The game files' reader and YAML grammar (1e-1 is a number, only true/false are
        # booleans), with their limits: file size, nesting, aliases.
        text = read_text(path, "policy file")
        data = load_yaml(text, where)
    except GameError as e:
        raise UserError(
            [f"{head}cannot read policy file: {p.removeprefix(head).removeprefix('cannot read: ')}"
             if p.startswith(head)
             else p for p in e.problems]
        ) from None  # fmt: skip
    return parse_policy(data, team, horizon, where, option=option)


def parse_policy(
    data: object, team: Team, horizon: int | None, where: str, *, stationary: bool = False,
    option: str = "",
) -> FloatArray:  # fmt: skip
    """Local policies ``(T, S, A)`` from a policy file's content (:func:`load_policy_file`'s
    format) already read: a mapping of states, or of time steps and ``default``; ``where``
    starts every problem's line (the file, or the API argument). ``stationary=True`` accepts
    states only, and so does an infinite horizon (``horizon=None``: ``(1, S, A)``, a mapping by
    time steps refused naming ``option``). Raises :class:`UserError`, one line per problem."""
    if not isinstance(data, dict) or not data:
        raise UserError(f"{where}: expected a map of states (or of time steps) to local policies")
    problems: list[str] = [
        f"{where}:{line}: {'.'.join(map(str, (*loc, key)))}: duplicate key (first given at "
        f"line {first})"
        for loc, key, line, first in duplicates(data)
    ]  # (a mapping built in Python has no duplicates)
    keys = list(data)
    per_t = all(_is_time_key(k) for k in keys)
    if horizon is None:
        if any(_is_time_key(k) for k in keys):
            lead = f"{option}: " if option else ""
            raise UserError(
                f"{lead}{where}: local policies by time step, but the game has horizon: "
                "infinite (stationary policies only: give one local policy per state)"
            )
        pol = _parse_local(data, team, where, "", problems)
        if problems:
            raise UserError(problems)
        return pol[None]
    if stationary and per_t:
        raise UserError(f"{where}: expected a map of states to local policies, not of time steps")
    out = np.zeros((horizon, team.n_states, team.n_actions))
    if not per_t:
        bad_t = [k for k in keys if _is_time_key(k)]
        if bad_t:
            problems.append(
                f"{where}: {bad_t[0]}: mixes time steps and states at the top level "
                "(use either states, or time steps 0..T-1 and 'default')"
            )
        else:
            pol = _parse_local(data, team, where, "", problems)
            out[:] = pol
    else:
        default = None
        if "default" in data:
            default = _parse_local(data["default"], team, where, "default.", problems)
        for k in keys:
            if k == "default":
                continue
            t = int(k)
            if not 0 <= t < horizon:
                problems.append(
                    f"{where}: {k}: time step out of range (decisions are at t = 0..{horizon - 1})"
                )
                continue
            out[t] = _parse_local(data[k], team, where, f"{k}.", problems)
        given = {int(k) for k in keys if k != "default"}  # once, not once per t
        missing = [t for t in range(horizon) if t not in given]
        if missing and default is None:
            problems.append(
                f"{where}: no local policy for t = {', '.join(map(str, missing[:10]))}"
                f"{', ...' if len(missing) > 10 else ''} "
                "(list them or add 'default')"
            )
        elif default is not None:
            for t in missing:
                out[t] = default
    if problems:
        raise UserError(problems)
    return out


def _is_time_key(k: object) -> bool:
    return k == "default" or (isinstance(k, int) and not isinstance(k, bool))


def _finite(p: float) -> bool:
    try:
        return bool(np.isfinite(float(p)))
    except OverflowError:  # an integer beyond float range
        return False


def _parse_local(
    data: object, team: Team, where: str, prefix: str, problems: list[str]
) -> FloatArray:
    """One local policy ``(S, A)`` from ``{state: {action: p} | action}``."""
    pol = np.zeros((team.n_states, team.n_actions))
    if not isinstance(data, dict):
        problems.append(f"{where}: {prefix.rstrip('.') or '(top)'}: expected a map of states")
        return pol
    for key in data:
        if str(key) not in team.states:
            problems.append(
                f"{where}: {prefix}{key}: not a {team.name} state "
                f"(states: {', '.join(team.states)})"
            )
    for s, state in enumerate(team.states):
        loc = f"{prefix}{state}"
        # A state's actions are its own sub-population's action slots: sub-populations may
        # repeat each other's action names (two_kinds.yaml), so a name resolves within them.
        slots = team.populations[team.population_of(s)].actions
        names = team.actions[slots]
        if state not in data:
            problems.append(f"{where}: {loc}: missing (every {team.name} state needs a policy)")
            continue
        row = data[state]
        if isinstance(row, str):
            row = {row: 1.0}
        if not isinstance(row, dict) or not row:
            problems.append(f"{where}: {loc}: expected an action name or a map action: probability")
            continue
        ok = True
        for act, p in row.items():
            if str(act) not in names:
                whose = (f"{team.name}.{team.populations[team.population_of(s)].name}"
                         if team.is_product else team.name)  # fmt: skip
                problems.append(
                    f"{where}: {loc}.{act}: not a {whose} action "
                    f"(actions: {', '.join(names)})"
                )
                ok = False
                continue
            a = slots.start + names.index(str(act))
            if isinstance(p, bool) or not isinstance(p, int | float) or not _finite(p) or p < 0:
                problems.append(
                    f"{where}: {loc}.{act}: probability must be a number >= 0, not {p!r}"
                )
                ok = False
                continue
            if not team.available[s, a] and p > 0:
                avail = [team.actions[i] for i in np.flatnonzero(team.available[s])]
                problems.append(
                    f"{where}: {loc}.{act}: action not available in {state} "
                    f"(available: {', '.join(avail)})"
                )
                ok = False
                continue
            pol[s, a] = float(p)
        total = float(pol[s].sum())
        if ok and abs(total - 1.0) > ROW_TOL:
            problems.append(f"{where}: {loc}: probabilities sum to {total:.12g}, not 1")
    return pol
