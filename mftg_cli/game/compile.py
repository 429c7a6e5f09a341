"""Game file -> :class:`~mftg_cli.game.compiled.CompiledGame`: load, validate, compile, check.

Stages, each reporting *all* its problems (``FILE:LINE: key.path: message``) before stopping:
YAML (:mod:`~mftg_cli.game.yamlload`), schema and cross-field checks (:mod:`~mftg_cli.game.schema`),
expressions (:mod:`~mftg_cli.game.expressions`), then a numerical check on a deterministic sample of
mean-field pairs (:func:`sample_mean_fields`): every kernel and reward expression is finite at
every ``t``, every reward within ``+-REWARD_BOUND`` (1e300, :mod:`~mftg_cli.game.compiled`), and
every available row is a probability vector for ``t = 0..T-1``. The file is read through
:func:`~mftg_cli.game.yamlload.read_text` (at most ``MAX_FILE_BYTES``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import GameError, KernelError
from .compiled import (
    BlockKernel,
    CompiledGame,
    KernelFn,
    Population,
    RewardFn,
    Team,
    TeamResolution,
)
from .expressions import Expression, ExpressionError, FloatArray, Scope, quote
from .schema import GameSpec, PopulationSpec, TeamSpec, by_line, parse
from .yamlload import KeyPath, Source, load_source, read_text

#: Seed and count of the random mean-field pairs of the load-time check (fixed: loading is
#: deterministic, so a file that loads once always loads).
SAMPLE_SEED = 20240611
SAMPLE_RANDOM = 64
#: Most (step, expression) evaluations of the load-time check, each over the whole sample
#: (a few seconds at the limit): a t-dependent game is checked at every step, so its horizon
#: times its expressions is estimated first and a larger check refused, not started.
MAX_CHECK_EVALUATIONS = 100_000


@dataclass(frozen=True)
class Entry:
    """One compiled expression and where it was written."""

    loc: KeyPath
    expr: Expression


@dataclass(frozen=True)
class CompiledExpressions:
    """A game file's compiled expressions: what a backend needs to rebuild the kernels and the
    reward (:meth:`~mftg_cli.game.expressions.Scope.with_ops`). ``scope``: the states, named
    constants and defines; ``kernels[team]``: ``(x, u, x', entry)`` in the team's own indices
    (over all its sub-populations' states and action slots, as :func:`_team` lays them out);
    ``reward``: by time step, and ``"default"``. A compiled game keeps it in
    ``game.extras["expressions"]`` (a game built in Python has none)."""

    scope: Scope
    kernels: dict[str, list[tuple[int, int, int, Entry]]]  # team -> (x, u, x', entry)
    reward: dict[int | str, Entry]  # time step or "default"


_Compiled = CompiledExpressions


def load_game(path: str | Path) -> CompiledGame:
    """Read and compile a game file; any problem with it is a :class:`GameError` (exit 2)."""
    p = Path(path)
    return compile_game(read_text(p, "game file"), str(p))


def compile_game(text: str, path: str = "<string>") -> CompiledGame:
    """Compile the text of a game file; ``path`` names it in messages and ``source_path``. A
    game of linear-quadratic teams is not compiled (it has no kernels over finite states): a
    GameError says which commands take it."""
    if "linear_quadratic" in text:
        from ..linear_quadratic.model import is_lq

        if is_lq(text):
            raise GameError(f"{path}:1: a game of linear-quadratic teams (linear_quadratic:) "
                            "has no finite states: validate, solve, inspect, evaluate, gap, "
                            "finite, certify and plot take it (docs/manual.md, "
                            "'Linear-quadratic games')")  # fmt: skip
    src = load_source(text, path)
    spec = parse(src)
    compiled = _compile_expressions(src, spec)
    game = _build(src, spec, compiled)
    _check(src, game, compiled)
    return game


def constants_read(text: str, path: str = "<string>") -> frozenset[str]:
    """The named constants (``share_<team>_<sub-population>``) that some kernel entry or reward
    expression reads, directly or through its defines (a define no kernel or reward uses does
    not count: it changes no number). Only the expressions are compiled, not checked; a file
    that does not compile raises :class:`GameError` as :func:`compile_game` would."""
    src = load_source(text, path)
    c = _compile_expressions(src, parse(src))
    entries = [e for team in c.kernels.values() for *_, e in team] + list(c.reward.values())
    return frozenset().union(*(e.expr.constants for e in entries))


def _stationary_problems(src: Source, spec: GameSpec, c: _Compiled) -> list[str]:
    """An infinite-horizon game is stationary: every expression that writes ``t`` in its own
    text is refused at its place, one line each (defines included). An expression that reads
    ``t`` only through a define is not reported again: the define's line is the one to fix. An
    expression that writes ``t`` *and* uses a define that does is still reported: its own
    ``t`` would remain after the define is fixed."""
    if not spec.infinite:
        return []
    entries: list[Entry] = [
        Entry(("define", n), e) for n, e in c.scope.defines.items()
    ]  # fmt: skip
    entries += [e for team in c.kernels.values() for *_, e in team]
    entries += list(c.reward.values())
    out = []
    for e in entries:
        if "t" in e.expr.written:
            out.append(
                src.problem(
                    e.loc,
                    f"expression {quote(e.expr.source)} mentions t, but a game with horizon: "
                    "infinite is stationary (kernels and reward may not depend on t)",
                )
            )
    return out


def _compile_expressions(src: Source, spec: GameSpec) -> _Compiled:
    # each sub-population's share, under its name ``share_<team>_<sub-population>``
    shares = {k: share for k, (_, _, share) in spec.share_constants().items()}
    scope = Scope(spec.team_states("blue"), spec.team_states("red"), shares)
    defines = spec.define or {}
    scope.declare(defines)
    problems: list[str] = []
    for name, text in defines.items():
        try:
            scope.define(name, text)
        except ExpressionError as e:
            problems.append(src.problem(("define", name), str(e)))
            # A stand-in keeps the expressions using it from reporting a second, wrong problem.
            scope.defines[name] = scope.compile("0")

    def compile_at(loc: KeyPath, text: str | float) -> Entry | None:
        try:
            return Entry(loc, scope.compile(text))
        except ExpressionError as e:
            problems.append(src.problem(loc, str(e)))
            return None

    kernels: dict[str, list[tuple[int, int, int, Entry]]] = {}
    for team in ("blue", "red"):
        kernels[team] = []
        # a sub-population's states and action slots follow those of the ones written before
        s0 = a0 = 0
        for base, ts in _parts(spec, team):
            for s, row in ts.kernel.items():
                for a, dist in row.items():
                    for nxt, text in dist.items():
                        entry = compile_at((*base, "kernel", s, a, nxt), text)
                        if entry is not None:
                            i, k = s0 + ts.states.index(s), s0 + ts.states.index(nxt)
                            kernels[team].append((i, a0 + ts.actions.index(a), k, entry))
            s0, a0 = s0 + len(ts.states), a0 + len(ts.actions)
    reward: dict[int | str, Entry] = {}
    as_map = src.is_map(("reward",))
    for key, text in spec.reward_steps().items():
        loc: KeyPath = ("reward", _raw_key(spec, key)) if as_map else ("reward",)
        entry = compile_at(loc, text)
        if entry is not None:
            reward[key] = entry
    if problems:
        raise GameError(by_line(src, problems))
    compiled = _Compiled(scope, kernels, reward)
    stationary = _stationary_problems(src, spec, compiled)
    if stationary:
        raise GameError(by_line(src, stationary))
    return compiled


def _parts(spec: GameSpec, team: str) -> list[tuple[KeyPath, TeamSpec]]:
    """``[(key path, spec)]``: the team itself, or each of its sub-populations in order."""
    pops = spec.populations(team)
    if pops is None:
        return [((team,), getattr(spec, team))]
    return [((team, "populations", name), ps) for name, ps in pops]


def _raw_key(spec: GameSpec, key: int | str) -> object:
    return next(k for k in spec.reward if str(k) == str(key))


def _build(src: Source, spec: GameSpec, c: _Compiled) -> CompiledGame:
    rho = spec.rho
    res = spec.solver.resolution if spec.solver and spec.solver.resolution else None

    def team_res(team: str) -> TeamResolution:
        r = getattr(res, team)
        if isinstance(r, dict):  # in the order the sub-populations are written
            return tuple(r[name] for name, _ in spec.populations(team) or [])
        return int(r)

    return CompiledGame(
        name=spec.name,
        horizon=spec.T,
        discount=1.0 if spec.discount is None else spec.discount,
        rho=rho,
        blue=_team("blue", spec, c.kernels["blue"], c.scope, rho),
        red=_team("red", spec, c.kernels["red"], c.scope, rho),
        reward_fn=_reward_fn(c, spec.T, rho),
        description=(spec.description or "").strip(),
        source_text=src.text,
        source_path=src.path,
        default_resolution=(team_res("blue"), team_res("red")) if res else None,
        extras={"spec": spec, "expressions": c},
        line_of=lambda key_path: src.line(_int_keys(tuple(key_path.split(".")))),
    )


def _team(
    name: str, spec: GameSpec, entries: list[tuple[int, int, int, Entry]], scope: Scope,
    rho: float,
) -> Team:  # fmt: skip
    """The compiled team: over the union of its sub-populations' states and action slots (one
    population when written without ``populations:``), with a block-diagonal kernel."""
    parts = _parts(spec, name)
    states = [s for _, ts in parts for s in ts.states]
    actions = [a for _, ts in parts for a in ts.actions]
    S, A = len(states), len(actions)
    available = np.zeros((S, A), dtype=bool)
    pops: list[Population] = []
    s0 = a0 = 0
    for base, ts in parts:
        for s, row in ts.kernel.items():
            for a in row:
                available[s0 + ts.states.index(s), a0 + ts.actions.index(a)] = True
        init = None
        if ts.initial is not None:
            init = np.array([ts.initial.get(s, 0.0) for s in ts.states], dtype=np.float64)
        share = ts.share if isinstance(ts, PopulationSpec) else 1.0
        sl, al = slice(s0, s0 + len(ts.states)), slice(a0, a0 + len(ts.actions))
        pops.append(Population(str(base[-1]), share, sl, al, init))
        s0, a0 = sl.stop, al.stop
    # the team's mu_0: every block's initial distribution (None unless every block has one)
    initial = None
    if all(p.initial is not None for p in pops):
        initial = np.concatenate([p.initial for p in pops if p.initial is not None])
    uses = frozenset().union(*(e.expr.uses for *_, e in entries))
    written = spec.populations(name) is not None
    blocks: list[BlockKernel] = []
    for p in pops if written else []:
        own = [(s - p.states.start, a - p.actions.start, n - p.states.start, e)
               for s, a, n, e in entries if p.states.start <= s < p.states.stop]  # fmt: skip
        reads = frozenset().union(*(e.expr.reads for *_, e in own))
        blocks.append(BlockKernel(
            _kernel_fn(p.n_states, p.n_actions, own, scope, rho),
            tuple(sorted(i for team, i in reads if team == "mu")),
            tuple(sorted(j for team, j in reads if team == "nu")),
        ))  # fmt: skip
    return Team(
        name=name,
        states=tuple(states),
        actions=tuple(actions),
        available=available,
        kernel=_kernel_fn(S, A, entries, scope, rho),
        initial=initial,
        uses_mu="mu" in uses,
        uses_nu="nu" in uses,
        uses_t="t" in uses,
        populations=tuple(pops) if written else (),
        written_populations=written,
        block_kernels=tuple(blocks),
    )


def _kernel_fn(
    S: int, A: int, entries: list[tuple[int, int, int, Entry]], scope: Scope, rho: float
) -> KernelFn:
    """``(t, mu: (B, X), nu: (B, Y)) -> (B, S, A, S')``; constant entries are evaluated once."""
    base = np.zeros((S, A, S))
    dynamic = [(s, a, n, e.expr) for s, a, n, e in entries if not e.expr.is_constant]
    one_mu, one_nu = np.ones((1, len(scope.blue_states))), np.ones((1, len(scope.red_states)))
    for s, a, n, e in entries:
        if e.expr.is_constant:
            base[s, a, n] = scope.evaluate(e.expr, one_mu, one_nu, 0, rho)[0]
    needs = frozenset().union(*(expr.defines for *_, expr in dynamic))

    def kernel(t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        P = np.empty((mu.shape[0], S, A, S))  # Shape: (B, S, A, S')
        P[:] = base
        if dynamic:
            values = scope.evaluate_defines(needs, mu, nu, t, rho)
            for s, a, n, expr in dynamic:
                P[:, s, a, n] = expr(mu, nu, t, rho, values)
        return P

    return kernel


def _reward_fn(c: _Compiled, horizon: int | None, rho: float) -> RewardFn:
    """``(t, mu: (B, X), nu: (B, Y)) -> (B,)``: the step's expression, else ``default`` (an
    infinite horizon has only ``default``, at every ``t >= 0``)."""
    by_step = {t: e.expr for t, e in c.reward.items()}

    def reward(t: int, mu: FloatArray, nu: FloatArray) -> FloatArray:
        expr = by_step.get(t, by_step.get("default"))
        if expr is None or t < 0 or (horizon is not None and t > horizon):
            raise ValueError(f"reward: t={t} is outside 0..{horizon}")
        return c.scope.evaluate(expr, mu, nu, t, rho)

    return reward


#: Most corner points (every sub-population at a vertex or its centre) of a team's product of
#: simplices in the load-time sample; beyond it every sub-population takes its k-th corner
#: together (each corner of each sub-population still appears)
MAX_CORNERS = 64


def _corners(blocks: tuple[int, ...]) -> FloatArray:
    """``(C, X)``: block vectors whose every block is a vertex or the centre of its simplex."""
    each = [np.vstack([np.eye(n), np.full((1, n), 1.0 / n)]) for n in blocks]
    if len(each) == 1:
        return each[0]
    if math.prod(len(e) for e in each) <= MAX_CORNERS:
        rows = [list(r) for r in itertools.product(*each)]
    else:
        rows = [[e[min(k, len(e) - 1)] for e in each] for k in range(max(map(len, each)))]
    return np.array([np.concatenate(r) for r in rows])


def _dirichlet(rng: np.random.Generator, blocks: tuple[int, ...], n: int) -> FloatArray:
    """``(n, X)``: every block uniform (Dirichlet(1)) on its simplex."""
    if len(blocks) == 1:
        return rng.dirichlet(np.ones(blocks[0]), n)
    return np.concatenate([rng.dirichlet(np.ones(b), n) for b in blocks], axis=1)


def sample_mean_fields(
    n_blue: int | tuple[int, ...], n_red: int | tuple[int, ...],
    extra: tuple[tuple[FloatArray, FloatArray], ...] = (),
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """The load-time check's pairs: ``mu: (B, X)``, ``nu: (B, Y)``.

    ``n_blue``/``n_red``: a team's number of states, or its sub-populations' (block vectors).
    Every pair of (vertex or centre) of one simplex with (vertex or centre) of the other (of a
    product of simplices: see :data:`MAX_CORNERS`), then ``SAMPLE_RANDOM`` uniform
    (Dirichlet(1)) pairs from a fixed seed, then ``extra``.
    """
    bb = (n_blue,) if isinstance(n_blue, int) else tuple(n_blue)
    br = (n_red,) if isinstance(n_red, int) else tuple(n_red)
    px, py = _corners(bb), _corners(br)
    rng = np.random.default_rng(SAMPLE_SEED)
    mus = [np.repeat(px, len(py), axis=0), _dirichlet(rng, bb, SAMPLE_RANDOM)]
    nus = [np.tile(py, (len(px), 1)), _dirichlet(rng, br, SAMPLE_RANDOM)]
    for m, n in extra:
        mus.append(np.asarray(m, dtype=np.float64)[None, :])
        nus.append(np.asarray(n, dtype=np.float64)[None, :])
    return np.vstack(mus), np.vstack(nus)


def _check(src: Source, game: CompiledGame, c: _Compiled) -> None:
    extra: tuple[tuple[FloatArray, FloatArray], ...] = ()
    if game.blue.initial is not None and game.red.initial is not None:
        extra = ((game.blue.initial, game.red.initial),)
    _check_cost(src, game, c)
    mu, nu = sample_mean_fields(_blocks(game.blue), _blocks(game.red), extra)
    kernel_ts, reward_ts = _check_steps(game, c)
    kernel_entries = [e for team in c.kernels.values() for *_, e in team]
    steps: dict[int, list[Entry]] = {t: list(kernel_entries) for t in kernel_ts}
    for t in reward_ts:
        steps.setdefault(t, []).append(c.reward.get(t) or c.reward["default"])
    bad = _not_finite(c, steps, mu, nu, game.rho)
    if bad:
        raise GameError(by_line(src, [src.problem(loc, msg) for loc, msg in bad]))
    problems: list[str] = []
    for t in kernel_ts:
        for team in (game.blue, game.red):
            try:
                game.kernel(team, t, mu, nu, check=True)
            except KernelError as e:
                for p in with_lines(src, e.problems):
                    # One line per (team, state, action), at the first t where it fails.
                    if not any(q.split(": row", 1)[0] == p.split(": row", 1)[0] for q in problems):
                        problems.append(p)
    for t in reward_ts:
        try:
            game.reward(t, mu, nu)
        except KernelError as e:
            # Name the expression used at t (reward.2 or reward.default), not just "reward".
            loc = (c.reward.get(t) or c.reward["default"]).loc
            head = game.where("reward") + ": "
            problems += [src.problem(loc, p.removeprefix(head)) for p in e.problems]
    if problems:
        raise GameError(by_line(src, problems))


def _blocks(team: Team) -> tuple[int, ...]:
    return tuple(p.n_states for p in team.populations)


def _check_cost(src: Source, game: CompiledGame, c: _Compiled) -> None:
    """Refuse a load-time check estimated above :data:`MAX_CHECK_EVALUATIONS` (from the counts
    :func:`_check_steps` would give, without listing the steps)."""
    T = 1 if game.horizon is None else game.horizon
    entries = sum(len(team) for team in c.kernels.values()) + len(c.scope.defines)
    kernel_steps = T if (game.blue.uses_t or game.red.uses_t) else 1
    default = c.reward.get("default")
    reward_steps = len(c.reward) + (
        T + 1 if default is not None and "t" in default.expr.uses else 0
    )
    cost = kernel_steps * entries + reward_steps
    if cost > MAX_CHECK_EVALUATIONS:
        raise GameError(
            src.problem(
                ("horizon",),
                f"{T:,} steps of t-dependent expressions need {cost:,} evaluations to check, "
                f"above the limit of {MAX_CHECK_EVALUATIONS:,} (shorten the horizon, or make "
                "the kernels and the default reward independent of t)",
            )
        )


def _check_steps(game: CompiledGame, c: _Compiled) -> tuple[list[int], list[int]]:
    """The steps at which loading checks kernels and rewards. A kernel that does not depend on
    ``t`` is the same at every step, so one step suffices (a long horizon then loads at once);
    likewise the reward's ``default`` is checked at its first step when it ignores ``t``. An
    infinite horizon is stationary: ``t = 0`` stands for every step."""
    if game.horizon is None:
        return [0], [0]
    T = game.horizon
    kernel_ts = list(range(T)) if (game.blue.uses_t or game.red.uses_t) else [0]
    named = sorted(k for k in c.reward if isinstance(k, int) and 0 <= k <= T)
    default = c.reward.get("default")
    reward_ts = set(named)
    if default is not None:
        if "t" in default.expr.uses:
            reward_ts.update(t for t in range(T + 1) if t not in c.reward)
        else:
            first = next((t for t in range(T + 1) if t not in c.reward), None)
            if first is not None:
                reward_ts.add(first)
    return kernel_ts, sorted(reward_ts)


def _not_finite(
    c: _Compiled, steps: dict[int, list[Entry]], mu: FloatArray, nu: FloatArray, rho: float
) -> list[tuple[KeyPath, str]]:
    """``(key path, message)`` for each expression nan/inf on the sample at a step that uses it."""
    out: list[tuple[KeyPath, str]] = []
    done: set[KeyPath] = set()
    for t, entries in steps.items():
        values = c.scope.evaluate_defines(c.scope.defines, mu, nu, t, rho)
        for entry in entries:
            if entry.loc in done:
                continue
            v = entry.expr(mu, nu, t, rho, values)
            bad = np.flatnonzero(~np.isfinite(v))
            if bad.size == 0:
                continue
            b = int(bad[0])
            done.add(entry.loc)
            # Name the culprit define too: the message must lead to the line to fix.
            via = sorted(
                n
                for n in entry.expr.defines
                if not np.isfinite(np.broadcast_to(np.asarray(values[n], dtype=float), v.shape)[b])
            )
            note = f" (define {', '.join(via)} is not finite there)" if via else ""
            out.append(
                (
                    entry.loc,
                    f"expression {quote(entry.expr.source)} is {v[b]} at t={t}, "
                    f"mu={_fmt(mu[b])}, nu={_fmt(nu[b])}{note}",
                )
            )
    return out


def with_lines(src: Source, problems: list[str]) -> list[str]:
    """Insert the line into ``"FILE: key.path: message"`` problems (as game.py writes them)."""
    out = []
    for p in problems:
        head = src.path + ": "
        if not p.startswith(head):
            out.append(p)
            continue
        keypath, _, msg = p[len(head) :].partition(": ")
        loc = _int_keys(tuple(keypath.split(".")))
        out.append(f"{src.path}:{src.line(loc)}: {keypath}: {msg}")
    return out


def _int_keys(loc: tuple[str, ...]) -> KeyPath:
    return tuple(int(k) if k.isdigit() else k for k in loc)


def _fmt(v: FloatArray) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"
