"""Pydantic v2 models of the game file (docs/game-format.md) and the checks across its fields.

:func:`parse` turns a loaded :class:`~mftg_cli.game.yamlload.Source` into a validated
:class:`GameSpec` or raises one :class:`~mftg_cli.errors.GameError` listing *every* problem, one
line each, ``FILE:LINE: key.path: message``. Two passes: pydantic checks types and shapes
(``extra="forbid"`` everywhere, strict types so ``"0.5"`` is not a number and ``true`` is not 1);
if that passes, :func:`cross_checks` checks what needs several fields at once (kernel entries name
known states and actions, ``initial`` sums to 1, reward time steps lie in ``0..T``).
Expressions are only type-checked here; :mod:`mftg_cli.game.compile` compiles them.
"""

from __future__ import annotations

import difflib
import keyword
import math
import re
from collections.abc import Mapping
from typing import Annotated, Any, LiteralString

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    PlainValidator,
    StrictInt,
    StrictStr,
    Tag,
    ValidationError,
)
from pydantic_core import PydanticCustomError

from ..errors import GameError
from .expressions import RESERVED
from .yamlload import KeyPath, Source
from .yamlload import show_value as _show

#: Tolerance for ``initial`` summing to 1 (the format page's 1e-9).
SUM_TOL = 1e-9
#: Longest horizon. Rewards bounded by 1e300 then sum to at most ~1e306 over the horizon, a
#: finite float; what a horizon costs is bounded separately, from estimates: the load-time
#: check (``compile.MAX_CHECK_EVALUATIONS``), the solver's tables and the rollouts' work.
MAX_HORIZON = 1_000_000
#: Largest grid resolution (``solver.resolution`` and the options): beyond it no grid fits.
MAX_RESOLUTION = 10**9
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_NAME = re.compile(r"[A-Za-z0-9_.-]+")


def _identifier(v: str) -> str:
    if not _IDENT.fullmatch(v):
        raise PydanticCustomError(
            "identifier",
            "{v} is not a name (letters, digits and _, not starting with a digit)",
            {"v": repr(v)},
        )
    if keyword.iskeyword(v):
        raise PydanticCustomError(
            "identifier", "'{v}' is a Python keyword, so mu[{v}] could not be written", {"v": v}
        )
    return v


def _game_name(v: str) -> str:
    if not _NAME.fullmatch(v):
        raise PydanticCustomError("name", "{v} is not a short name [A-Za-z0-9_.-]+", {"v": repr(v)})
    return v


def _expression(v: object) -> str | float:
    if isinstance(v, bool) or not isinstance(v, str | int | float):
        raise PydanticCustomError(
            "expression",
            "should be a number or an expression string (got {got})",
            {"got": _show(v)},
        )
    if isinstance(v, str):
        return v
    try:
        return float(v)
    except OverflowError:  # an integer beyond float range
        raise PydanticCustomError("expression", "the number is too large", {}) from None


def _reward(v: object) -> object:
    if isinstance(v, Mapping):
        return v
    if isinstance(v, bool) or not isinstance(v, str | int | float):
        raise PydanticCustomError(
            "reward",
            "should be an expression or a map from time step to expression (got {got})",
            {"got": _show(v)},
        )
    return {"default": v}


def _format(v: object) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v != 1:
        raise PydanticCustomError("format", "should be 1 (got {got})", {"got": _show(v)})
    return 1


def _horizon(v: object) -> int | str:
    """``T`` (an integer in ``1..MAX_HORIZON``) or ``"infinite"``; the messages for integers are
    pydantic's own, as before the infinite horizon existed."""
    if isinstance(v, str):
        if v == "infinite":
            return "infinite"
        raise PydanticCustomError(
            "horizon", "should be an integer T >= 1 or 'infinite' (got {got})", {"got": _show(v)}
        )
    if isinstance(v, bool) or not isinstance(v, int):
        raise PydanticCustomError(
            "horizon", "should be a valid integer or 'infinite' (got {got})", {"got": _show(v)}
        )
    if v < 1:
        raise PydanticCustomError(
            "horizon", "should be greater than or equal to 1 (got {got})", {"got": _show(v)}
        )
    if v > MAX_HORIZON:
        raise PydanticCustomError(
            "horizon",
            "should be less than or equal to {hi} (got {got})",
            {"hi": MAX_HORIZON, "got": _show(v)},
        )
    return v


def _number(v: object, kind: LiteralString, message: LiteralString) -> float:
    """``v`` as a float; a bool or anything but a number is a ``kind`` error saying ``message``
    (``{got}``: what was written)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise PydanticCustomError(kind, message, {"got": _show(v)})
    return float(v)


def _discount(v: object) -> float:
    message = "should be a number gamma in (0, 1] (got {got})"
    g = _number(v, "discount", message)
    if not (0.0 < g <= 1.0):  # nan fails too
        raise PydanticCustomError("discount", message, {"got": _show(v)})
    return g


def _resolution(v: object) -> object:
    if isinstance(v, Mapping):
        return v
    if isinstance(v, int) and not isinstance(v, bool) and v >= 1:
        return {"blue": v, "red": v}
    raise PydanticCustomError(
        "resolution",
        "should be a positive integer or {blue: R1, red: R2} (got {got})",
        {"got": _show(v)},
    )


def _share(v: object) -> float:
    x = _number(v, "share", "should be a number in (0, 1] (got {got})")
    if not (0.0 < x <= 1.0):  # nan fails too
        why = " (a sub-population of no agents: leave it out)" if x == 0 else ""
        raise PydanticCustomError(
            "share", "should be a number in (0, 1] (got {got}){why}", {"got": _show(v), "why": why}
        )
    return x


Identifier = Annotated[StrictStr, AfterValidator(_identifier)]
#: A probability or reward: an expression string, or a YAML number (a constant).
Expr = Annotated[str | float, PlainValidator(_expression)]
PositiveInt = Annotated[StrictInt, Field(ge=1)]
Resolution = Annotated[StrictInt, Field(ge=1, le=MAX_RESOLUTION)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class TeamSpec(_Model):
    """``kernel[state][action][next_state]``; listed actions are the available ones."""

    states: list[Identifier] = Field(min_length=1)
    actions: list[Identifier] = Field(min_length=1)
    initial: dict[StrictStr, float] | None = None
    kernel: dict[StrictStr, dict[StrictStr, dict[StrictStr, Expr]]]


class PopulationSpec(TeamSpec):
    """One sub-population: a team's keys plus its ``share`` of the team's agents."""

    share: Annotated[float, PlainValidator(_share)]


class PopulationsTeamSpec(_Model):
    """A team of several kinds of agents: ``populations``, an ordered map of sub-populations."""

    populations: dict[Identifier, PopulationSpec]

    def items(self) -> list[tuple[str, PopulationSpec]]:
        return list(self.populations.items())


def _team_kind(v: object) -> str:
    """Which model a team is: written with ``populations:`` or with the plain keys."""
    return "team:populations" if isinstance(v, Mapping) and "populations" in v else "team:plain"


#: A team: the plain keys (one population), or ``populations:`` (docs/game-format.md)
AnyTeamSpec = Annotated[
    Annotated[TeamSpec, Tag("team:plain")]
    | Annotated[PopulationsTeamSpec, Tag("team:populations")],
    Discriminator(_team_kind),
]
#: The tags pydantic puts in error locations of the tagged unions (removed from messages)
_TAGS = ("team:plain", "team:populations", "tag:one", "tag:per-population")


def _resolution_kind(v: object) -> str:
    return "tag:per-population" if isinstance(v, Mapping) else "tag:one"


#: A team's resolution in ``solver.resolution``: one ``R``, or ``{sub-population: R}``
TeamResolutionSpec = Annotated[
    Annotated[Resolution, Tag("tag:one")]
    | Annotated[dict[Identifier, Resolution], Tag("tag:per-population")],
    Discriminator(_resolution_kind),
]


class ResolutionSpec(_Model):
    blue: TeamResolutionSpec
    red: TeamResolutionSpec


class SolverSpec(_Model):
    resolution: Annotated[ResolutionSpec, BeforeValidator(_resolution)] | None = None


class GameSpec(_Model):
    """The whole file. ``reward`` is normalized to a map (one expression -> ``{"default": e}``)."""

    format: Annotated[int, PlainValidator(_format)] = 1
    name: Annotated[StrictStr, AfterValidator(_game_name)]
    description: StrictStr | None = None
    #: ``T``, or ``"infinite"`` (a discounted stationary game, :mod:`mftg_cli.game.kind`)
    horizon: Annotated[int | str, PlainValidator(_horizon)]
    #: ``gamma`` in (0, 1]; required (below 1) with ``horizon: infinite``
    discount: Annotated[float, PlainValidator(_discount)] | None = None
    rho: Annotated[float, Field(gt=0.0, lt=1.0)]
    define: dict[Identifier, Expr] | None = None
    blue: AnyTeamSpec
    red: AnyTeamSpec
    reward: Annotated[dict[Any, Expr], BeforeValidator(_reward)]
    solver: SolverSpec | None = None

    @property
    def infinite(self) -> bool:
        return self.horizon == "infinite"

    @property
    def T(self) -> int | None:
        """The finite horizon, or None for ``horizon: infinite``."""
        return None if isinstance(self.horizon, str) else self.horizon

    def populations(self, team: str) -> list[tuple[str, PopulationSpec]] | None:
        """``[(name, spec)]`` of a team written with ``populations:``, else None."""
        ts = getattr(self, team)
        return ts.items() if isinstance(ts, PopulationsTeamSpec) else None

    def team_states(self, team: str) -> list[str]:
        """The team's states: its own, or its sub-populations' one after another."""
        pops = self.populations(team)
        if pops is None:
            states: list[str] = getattr(self, team).states
            return states
        return [s for _, ps in pops for s in ps.states]

    def share_constants(self) -> dict[str, tuple[str, str, float]]:
        """``{share_<team>_<sub-population>: (team, sub-population, share)}``: the names under
        which expressions read the shares of the teams written with ``populations:``."""
        out: dict[str, tuple[str, str, float]] = {}
        for team in ("blue", "red"):
            for name, ps in self.populations(team) or []:
                out[share_name(team, name)] = (team, name, ps.share)
        return out

    def reward_steps(self) -> dict[int | str, str | float]:
        """``{t: expr}`` for the named steps and ``"default"``; keys validated by cross_checks."""
        return {_time_key(k): v for k, v in self.reward.items()}


def share_name(team: str, population: str) -> str:
    """The name of a sub-population's share in expressions: ``share_blue_fast``. The team's
    name comes first, so the names of the two teams never meet, and a state name is never a
    bare name (only ``mu[...]``/``nu[...]``), so only a define can collide (refused)."""
    return f"share_{team}_{population}"


_MODELS: dict[tuple[str, ...], type[BaseModel]] = {
    (): GameSpec,
    ("blue",): TeamSpec,
    ("red",): TeamSpec,
    ("solver",): SolverSpec,
    ("solver", "resolution"): ResolutionSpec,
}


def _model_at(loc: tuple[str, ...], populations: bool) -> type[BaseModel] | None:
    """The model whose keys are allowed at ``loc`` (``populations``: the team at ``loc[0]`` is
    written with sub-populations)."""
    if len(loc) == 1 and loc[0] in ("blue", "red") and populations:
        return PopulationsTeamSpec
    if len(loc) == 3 and loc[0] in ("blue", "red") and loc[1] == "populations":
        return PopulationSpec
    return _MODELS.get(loc)


def parse(src: Source) -> GameSpec:
    """Validate the loaded file; raise GameError with every problem (duplicate keys included)."""
    problems = list(src.problems)
    try:
        spec = GameSpec.model_validate(src.data)
    except ValidationError as e:
        errors, hints = _fold_typos(e.errors(include_url=False))
        problems += [_translate(src, err, hints.get(i)) for i, err in errors]
        raise GameError(by_line(src, problems)) from None
    problems += [src.problem(loc, msg) for loc, msg in cross_checks(spec)]
    if problems:
        raise GameError(by_line(src, problems))
    return spec


def by_line(src: Source, problems: list[str]) -> list[str]:
    """Problems in file order (stable), so they read top to bottom like the file."""

    def line(p: str) -> int:
        head = p[len(src.path) + 1 :].split(":", 1)[0]
        return int(head) if p.startswith(src.path + ":") and head.isdigit() else 0

    return sorted(problems, key=line)


def cross_checks(spec: GameSpec) -> list[tuple[KeyPath, str]]:
    """Problems that involve several fields, as ``(key path, message)``."""
    out: list[tuple[KeyPath, str]] = []
    for team in ("blue", "red"):
        pops = spec.populations(team)
        if pops is None:
            out += _check_team(team, getattr(spec, team))
        else:
            out += _check_populations(team, pops)
    out += _check_resolution(spec)
    shares = spec.share_constants()
    for name in spec.define or {}:
        if name in RESERVED:
            out.append((("define", name), f"'{name}' is a built-in name of expressions"))
        elif name in shares:
            team, pop, _ = shares[name]
            out.append(
                (("define", name), f"'{name}' is already the name of the share of "
                 f"sub-population {team}.{pop} ({team}.populations.{pop}.share); give the "
                 "define another name")
            )  # fmt: skip
    out += _check_horizon(spec)
    out += _check_reward(spec)
    return out


def _check_horizon(spec: GameSpec) -> list[tuple[KeyPath, str]]:
    if not spec.infinite:
        return []
    if spec.discount is None:
        return [(("horizon",), "an infinite horizon needs 'discount: gamma' with 0 < gamma < 1")]
    if spec.discount >= 1.0:
        return [(("discount",), "an infinite horizon needs a discount 0 < gamma < 1 (got 1)")]
    return []


def _check_populations(
    team: str, pops: list[tuple[str, PopulationSpec]]
) -> list[tuple[KeyPath, str]]:
    """A team written with sub-populations: each checked as a team, state names unique across
    the team, kernels that stay within their sub-population, shares summing to 1."""
    out: list[tuple[KeyPath, str]] = []
    if not pops:
        return [((team, "populations"), "needs at least one sub-population")]
    owner: dict[str, str] = {}
    for name, ps in pops:
        for i, s in enumerate(ps.states):
            if s in owner and owner[s] != name:
                out.append(
                    ((team, "populations", name, "states", i), f"'{s}' is also a state of "
                     f"sub-population {owner[s]} (state names are unique within the team)")
                )  # fmt: skip
            owner.setdefault(s, name)
    for name, ps in pops:
        base: KeyPath = (team, "populations", name)
        out += _check_team(team, ps, base, f"{team}.{name}", owner)
    total = math.fsum(ps.share for _, ps in pops)
    if abs(total - 1.0) > SUM_TOL:
        shares = " + ".join(f"{ps.share:g}" for _, ps in pops)
        out.append(
            ((team, "populations"), f"the shares sum to {total:.12g} ({shares}), not 1 "
             "(tolerance 1e-9)")
        )  # fmt: skip
    return out


def _check_resolution(spec: GameSpec) -> list[tuple[KeyPath, str]]:
    """``solver.resolution: {blue: {A: R1, B: R2}}`` names every sub-population of that team."""
    res = spec.solver.resolution if spec.solver else None
    if res is None:
        return []
    out: list[tuple[KeyPath, str]] = []
    for team in ("blue", "red"):
        r = getattr(res, team)
        if not isinstance(r, dict):
            continue
        pops = spec.populations(team)
        loc: KeyPath = ("solver", "resolution", team)
        if pops is None:
            out.append((loc, f"{team} has no sub-populations: give one resolution R"))
            continue
        names = [n for n, _ in pops]
        missing = [n for n in names if n not in r]
        for k in r:
            if k not in names:
                guess = _did_you_mean(k, missing)
                mean = f"; did you mean {guess}?" if guess is not None else ""
                out.append(((*loc, k), f"'{k}' is not a sub-population of {team}{mean} "
                            f"({', '.join(names)})"))  # fmt: skip
                if guess is not None:  # a misspelt name is one problem, not two
                    missing.remove(guess)
        if missing:
            out.append((loc, f"no resolution for {', '.join(missing)} (give every "
                        "sub-population, or one R for the team)"))  # fmt: skip
    return out


def _check_team(
    team: str, spec: TeamSpec, base: KeyPath | None = None, label: str | None = None,
    owner: dict[str, str] | None = None,
) -> list[tuple[KeyPath, str]]:  # fmt: skip
    """One team's (or, with ``base``/``label``, one sub-population's) own checks; ``owner``:
    which sub-population each state of the team belongs to."""
    out: list[tuple[KeyPath, str]] = []
    at: KeyPath = (team,) if base is None else base
    label = team if label is None else label
    for field in ("states", "actions"):
        names: list[str] = getattr(spec, field)
        for i, n in enumerate(names):
            if n in names[:i]:
                out.append(((*at, field, i), f"'{n}' is listed twice"))
    states, actions = set(spec.states), set(spec.actions)
    known_s, known_a = ", ".join(spec.states), ", ".join(spec.actions)

    def not_ours(s: str, move: bool = False) -> str:
        other = (owner or {}).get(s)
        if other is None or other == label.split(".")[-1]:
            return f"'{s}' is not a {label} state ({known_s})"
        why = " (an agent cannot move to another sub-population)" if move else ""
        return f"'{s}' is a state of sub-population {other}, not of {label}{why}"

    for s in spec.states:
        if s not in spec.kernel:
            out.append(((*at, "kernel", s), f"state '{s}' has no entry (list its actions)"))
    for s, row in spec.kernel.items():
        if s not in states:
            out.append(((*at, "kernel", s), not_ours(s)))
            continue
        if not row:
            out.append(((*at, "kernel", s), f"state '{s}' needs at least one available action"))
        for a, dist in row.items():
            if a not in actions:
                out.append(((*at, "kernel", s, a), f"'{a}' is not a {label} action ({known_a})"))
            for nxt in dist:
                if nxt not in states:
                    out.append(((*at, "kernel", s, a, nxt), not_ours(nxt, move=True)))
    if spec.initial is not None:
        for s, p in spec.initial.items():
            if s not in states:
                out.append(((*at, "initial", s), not_ours(s)))
            elif not math.isfinite(p):
                out.append(((*at, "initial", s), f"is not a finite number ({p})"))
            elif p < 0:
                out.append(((*at, "initial", s), f"is negative ({p:.12g})"))
        total = sum(spec.initial.values())
        if math.isfinite(total) and abs(total - 1.0) > SUM_TOL:
            out.append(((*at, "initial"), f"sums to {total:.12g}, not 1 (tolerance 1e-9)"))
    return out


def _check_reward(spec: GameSpec) -> list[tuple[KeyPath, str]]:
    out: list[tuple[KeyPath, str]] = []
    seen: set[int] = set()
    T = spec.T
    for k in spec.reward:
        t = _time_key(k)
        if t == "default":
            continue
        if T is None:
            out.append(
                (("reward", k), "a reward by time step, but an infinite-horizon game is "
                 "stationary: give one expression (or only 'default')")
            )  # fmt: skip
            continue
        if not isinstance(t, int):
            mean = ""
            if isinstance(k, str) and _did_you_mean(k, ["default"]) is not None:
                mean = "; did you mean default?"
            out.append((("reward", k), f"not a time step{mean} (keys: 0..{T} or default)"))
        elif not 0 <= t <= T:
            out.append((("reward", k), f"time step {t} is outside 0..{T}"))
        elif t in seen:
            out.append((("reward", k), f"time step {t} is given twice"))
        else:
            seen.add(t)
    if T is None:
        if "default" not in spec.reward and not out:
            out.append((("reward",), "no reward expression: give one"))
        return out
    if len(seen) < T + 1 and "default" not in spec.reward and not out:
        missing = [t for t in range(T + 1) if t not in seen]
        steps = ", ".join(map(str, missing[:10])) + (", ..." if len(missing) > 10 else "")
        out.append((("reward",), f"no expression for t = {steps}: add 'default'"))
    return out


def _time_key(k: object) -> int | str:
    if isinstance(k, int) and not isinstance(k, bool):
        return k
    if isinstance(k, str) and (k == "default" or k.isdigit()):
        return k if k == "default" else int(k)
    return repr(k)


def _where(err: Any) -> tuple[tuple[Any, ...], bool, bool]:
    """An error's key path in the file (the unions' tags removed), whether its team is written
    with ``populations:``, and whether the error is about a mapping's key."""
    loc = tuple(err["loc"])
    populations = len(loc) > 1 and loc[1] == "team:populations"
    loc = tuple(k for k in loc if k not in _TAGS)  # the unions' tags are no keys of the file
    is_key = bool(loc) and loc[-1] == "[key]"
    return (loc[:-1] if is_key else loc), populations, is_key


def _allowed(parent: tuple[Any, ...], populations: bool) -> list[str]:
    """The keys allowed at ``parent``; a plain team's include ``populations`` (the other way to
    write a team)."""
    model = _model_at(tuple(str(k) for k in parent), populations)
    keys = list(model.model_fields) if model else []
    if len(parent) == 1 and parent[0] in ("blue", "red") and not populations:
        keys = ["populations", *keys]
    return keys


def _did_you_mean(key: str, allowed: list[str]) -> str | None:
    """The allowed key that ``key`` most likely misspells (case ignored), if any is close."""
    lower = {a.lower(): a for a in allowed}
    close = difflib.get_close_matches(key.lower(), list(lower), n=1, cutoff=0.75)
    return lower[close[0]] if close else None


def _fold_typos(errors: list[Any]) -> tuple[list[tuple[int, Any]], dict[int, str]]:
    """``[(index, error)]`` without the "missing key" errors that a misspelt key causes, and
    ``{index: suggested key}`` for the unknown keys that misspell an allowed one.

    ``horizn:`` is one problem, not two: the unknown key, with its did-you-mean, and no
    "horizon: required key is missing". ``population:`` in a team (for ``populations:``) makes
    pydantic read the team as one written with ``states``/``actions``/``kernel`` and miss all
    three; those lines are dropped too, since the team meant the other form."""
    hints: dict[int, str] = {}
    drop: set[int] = set()
    missing: dict[tuple[Any, ...], list[tuple[int, str]]] = {}
    for i, err in enumerate(errors):
        if err["type"] == "missing":
            loc, _, _ = _where(err)
            if loc:
                missing.setdefault(loc[:-1], []).append((i, str(loc[-1])))
    for i, err in enumerate(errors):
        if err["type"] != "extra_forbidden":
            continue
        loc, populations, _ = _where(err)
        if not loc:
            continue
        parent, key = loc[:-1], str(loc[-1])
        if populations and len(parent) == 1 and key in TeamSpec.model_fields:
            continue  # a plain key in a populations team: its own message
        guess = _did_you_mean(key, _allowed(parent, populations))
        if guess is None:
            continue
        hints[i] = guess
        team_form = guess == "populations" and len(parent) == 1 and not populations
        for j, name in missing.get(parent, []):
            if name == guess or team_form:
                drop.add(j)
    return [(i, err) for i, err in enumerate(errors) if i not in drop], hints


def _translate(src: Source, err: Any, guess: str | None = None) -> str:
    typ, msg = err["type"], err["msg"]
    loc, populations, is_key = _where(err)
    if typ == "missing":
        return src.problem(loc, "required key is missing")
    if typ == "extra_forbidden":
        if populations and len(loc) == 2 and loc[1] in TeamSpec.model_fields:
            return src.problem(
                loc, f"a team written with populations: has no {loc[1]} of its own (give it "
                "under each sub-population)",
            )  # fmt: skip
        keys = _allowed(loc[:-1], populations)
        allowed = f" (allowed here: {', '.join(keys)})" if keys else ""
        mean = f"; did you mean {guess}?" if guess is not None else ""
        return src.problem(loc, f"unknown key{mean}{allowed}")
    if typ in ("dict_type", "model_type"):
        msg = "should be a mapping"
    elif typ == "list_type":
        msg = "should be a list"
    elif typ == "too_short":
        msg = "should list at least one name"
    else:
        msg = msg.replace("Input should", "should").replace("Value error, ", "")
    if typ not in ("identifier", "name", "expression", "reward", "resolution", "too_short",
                   "format", "horizon", "discount", "share"):  # fmt: skip
        msg += f" (got {_show(err.get('input'))})"
    return src.problem(loc, ("key " if is_key else "") + msg)
