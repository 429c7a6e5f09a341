"""Team strategies of an LQ game by name (``mftg evaluate --blue/--red``) and the gains file.

Names: ``mean-field`` (the coordinator's saddle point, ``u_i = K_t (x_i - xbar) + L_t m``; the
finite-state names ``maxmin``/``minmax`` mean it too, the coordinator game having one value),
``best-response`` (the exact best response, :func:`.finite.best_response`, to the other team's
strategy with the N1, N2 agents evaluated), ``zero`` (``u = 0``) and ``gains:FILE``.

A gains file (YAML or ``.npz``) holds one team's linear strategy ``u_i = K_t (x_i - xbar) +
L_t m``: ``K`` of shape ``p x n`` (the team's control and state dimensions) and ``L`` of shape
``p x d`` (``d = n1 + n2``, on the mean state ``m = (xbar, ybar)``), either one matrix (the same
gains at every ``t``; the only form an infinite horizon takes) or a list of ``T`` of them, one per
decision time ``t = 0..T-1``. In YAML, each matrix is a list of rows; in ``.npz``, the arrays
``K`` and ``L`` of shape ``(p, n)`` / ``(p, d)`` or ``(T, p, n)`` / ``(T, p, d)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import GameError, UserError
from ..game.yamlload import KeyPath, load_source, read_text, show_value
from .model import Array, LQGame, LQTeam, _keys, _matrix
from .riccati import LinearStrategy, LQSolution

#: the strategy names (``gains:FILE`` besides)
NAMES = ("mean-field", "best-response", "zero")
#: the finite-state defaults of ``mftg evaluate``, read as ``mean-field`` for an LQ game
ALIASES = {"blue": "maxmin", "red": "minmax"}
GAINS_KEYS = ("K", "L")


def team_of(game: LQGame, side: str) -> LQTeam:
    return game.blue if side == "blue" else game.red


def canonical(spec: str, side: str) -> str:
    """``spec`` with the finite-state default (``maxmin``/``minmax``) read as ``mean-field``;
    anything else that is not a name or ``gains:FILE`` is a UserError naming the option."""
    if spec == ALIASES[side]:
        return "mean-field"
    if spec in NAMES or spec.startswith("gains:"):
        return spec
    raise UserError(
        f"--{side}: {spec!r} is not a strategy of a linear-quadratic game; choose mean-field "
        f"(or {ALIASES[side]}, the same), best-response, zero or gains:FILE"
    )


def name_of(spec: str | LinearStrategy, side: str) -> str:
    """The strategy's name (:func:`canonical`; ``gains`` for a :class:`LinearStrategy`)."""
    return "gains" if isinstance(spec, LinearStrategy) else canonical(spec, side)


def resolve(
    game: LQGame, sol: LQSolution, blue: str | LinearStrategy, red: str | LinearStrategy,
    n1: int, n2: int,
) -> tuple[LinearStrategy, LinearStrategy]:
    """Both teams' strategies from their specs (:func:`canonical`) or as given; at most one
    best response (it answers the other team's strategy)."""
    from .finite import best_response

    given = {"blue": blue, "red": red}
    specs = {side: name_of(s, side) for side, s in given.items()}
    if specs["blue"] == specs["red"] == "best-response":
        raise UserError("--red: best-response answers the other team's strategy; both teams "
                        "cannot be best responses")  # fmt: skip
    fixed = {side: strategy_of(game, sol, s, side) for side, s in given.items()
             if specs[side] != "best-response"}  # fmt: skip
    for side, spec in specs.items():
        if spec == "best-response":
            other = "red" if side == "blue" else "blue"
            fixed[side] = best_response(game, side, fixed[other], n1, n2).strategy
    return fixed["blue"], fixed["red"]


def strategy_of(game: LQGame, sol: LQSolution, spec: str | LinearStrategy, side: str
                ) -> LinearStrategy:  # fmt: skip
    """Team ``side``'s strategy from its spec (:func:`canonical`) or as given; not
    ``best-response`` (it answers the other team's strategy: :func:`resolve`)."""
    if isinstance(spec, LinearStrategy):
        return spec
    name = canonical(spec, side)
    if name == "mean-field":
        return sol.blue if side == "blue" else sol.red
    if name == "zero":
        return LinearStrategy.zero(team_of(game, side), game.d, game.horizon)
    if name.startswith("gains:"):
        return read_gains(Path(name[len("gains:"):]), game, side, f"--{side}")
    raise UserError(f"--{side}: {name} answers the other team's strategy; give mean-field, "
                    "zero or gains:FILE")  # fmt: skip


def read_gains(path: Path, game: LQGame, side: str, option: str) -> LinearStrategy:
    """A gains file (module docstring) for team ``side``; every problem one line, ``option:
    FILE[:LINE]: key: what is wrong``, raised together (exit 2)."""
    if path.suffix.lower() == ".npz":
        raw, where = _read_npz(path, option)
        problems: list[str] = []
    else:
        try:
            src = load_source(read_text(path, "gains file"), str(path))
        except GameError as e:
            raise UserError([f"{option}: {p}" for p in e.problems]) from None
        found: list[tuple[KeyPath, str]] = []
        raw = {}
        if _keys(src.data, (), GAINS_KEYS, GAINS_KEYS, found):
            for key in GAINS_KEYS:
                a = _stack(src.data[key], (key,), found) if key in src.data else None
                if a is not None:
                    raw[key] = a
        problems = [*src.problems, *(src.problem(loc, msg) for loc, msg in found)]
        where = str(path)
    team = team_of(game, side)
    want = {"K": (team.p, team.n, "p x n: the team's control and state dimensions"),
            "L": (team.p, game.d, "p x d: on the mean state m = (xbar, ybar)")}  # fmt: skip
    steps = game.horizon
    out: dict[str, Array] = {}
    for key, (rows, cols, what) in want.items():
        a = raw.get(key)
        if a is None:
            continue
        if a.shape[1:] != (rows, cols):
            problems.append(f"{where}: {key}: should be {rows} x {cols} ({what}; got "
                            f"{a.shape[1]} x {a.shape[2]})")  # fmt: skip
        elif a.shape[0] != 1 and (steps is None or a.shape[0] != steps):
            need = "one matrix (an infinite horizon's gains are stationary)" if steps is None \
                else f"one matrix or {steps} (one per t = 0..{steps - 1})"
            problems.append(f"{where}: {key}: {a.shape[0]} matrices given; the game needs {need}")
        else:
            out[key] = a
    if problems or len(out) != 2:
        raise UserError([f"{option}: {p}" for p in problems] or
                        [f"{option}: {where}: no gains read"])  # fmt: skip
    K, L = out["K"], out["L"]
    if steps is None or (K.shape[0] == 1 and L.shape[0] == 1):
        return LinearStrategy(K[:1], L[:1], stationary=True)
    T = steps
    return LinearStrategy(np.broadcast_to(K, (T, *K.shape[1:])).copy(),
                          np.broadcast_to(L, (T, *L.shape[1:])).copy())  # fmt: skip


def _stack(v: Any, loc: KeyPath, problems: list[tuple[KeyPath, str]]) -> Array | None:
    """A matrix (list of rows of numbers) as ``(1, rows, cols)``, or a list of matrices of one
    shape as ``(k, rows, cols)``."""
    if isinstance(v, list) and v and all(isinstance(r, list) for r in v) and all(
        r and all(isinstance(x, list) for x in r) for r in v
    ):
        mats = [_matrix(m, (*loc, i), problems) for i, m in enumerate(v)]
        if any(m is None for m in mats):
            return None
        shapes = {m.shape for m in mats if m is not None}
        if len(shapes) != 1:
            problems.append((loc, f"the matrices have different shapes {sorted(shapes)}"))
            return None
        return np.stack([m for m in mats if m is not None])
    m = _matrix(v, loc, problems)
    return None if m is None else m[None]


def _read_npz(path: Path, option: str) -> tuple[dict[str, Array], str]:
    try:
        with np.load(path, allow_pickle=False) as z:
            names = list(z.files)
            raw = {k: np.asarray(z[k]) for k in names if k in GAINS_KEYS}
    except (OSError, ValueError, EOFError) as e:
        raise UserError(f"{option}: {path}: cannot be read as .npz: "
                        f"{' '.join(str(e).split())}") from None  # fmt: skip
    problems = [f"{option}: {path}: array {k!r} is missing" for k in GAINS_KEYS if k not in raw]
    problems += [f"{option}: {path}: unknown array {k!r} (allowed: K, L)"
                 for k in names if k not in GAINS_KEYS]  # fmt: skip
    out: dict[str, Array] = {}
    for k, a in raw.items():
        if a.ndim not in (2, 3) or not np.issubdtype(a.dtype, np.number) or \
                np.issubdtype(a.dtype, np.complexfloating):
            problems.append(f"{option}: {path}: {k}: should be a real array of 2 or 3 axes "
                            f"(got {a.dtype} of shape {a.shape})")  # fmt: skip
            continue
        a = np.asarray(a, dtype=np.float64)
        if not np.all(np.isfinite(a)):
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
            problems.append(f"{option}: {path}: {k}{list(bad)}: should be finite "
                            f"(got {show_value(float(a[bad]))})")  # fmt: skip
            continue
        out[k] = a[None] if a.ndim == 2 else a
    if problems:
        raise UserError(problems)
    return out, str(path)


__all__ = ["NAMES", "canonical", "read_gains", "resolve", "strategy_of"]
