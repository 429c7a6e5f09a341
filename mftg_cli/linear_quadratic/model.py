"""A linear-quadratic mean-field team game: its matrices, read from a game file and validated.

Symbols (one place for every shape in this subpackage). Blue agents have states ``x_i`` in
``R^n1`` and controls ``u_i`` in ``R^p1``; Red agents ``y_j`` in ``R^n2``, ``v_j`` in ``R^p2``.
The mean state is ``m = (xbar, ybar)`` in ``R^d``, ``d = n1 + n2``. Per team (Blue shown; Red is
the same with its own matrices, its ``coupling`` acting on ``xbar``)::

    A: (n1, n1)   A_mean: (n1, n1)   B: (n1, p1)   coupling C: (n1, n2)
    noise W: (n1, n1)  initial mean: (n1,)  initial covariance Sigma: (n1, n1)
    state_cost Q: (n1, n1)  control_cost R: (p1, p1)  terminal_cost Q_T: (n1, n1)

    x_i' = A x_i + A_mean xbar + B u_i + C ybar + w_i,     w_i ~ N(0, W) i.i.d.

and the game's ``mean_reward`` ``M`` and ``terminal_mean_reward`` ``M_T``, both ``(d, d)``. Blue's
reward at ``t < T`` is ``-avg_i (x_i'Q1x_i + u_i'R1u_i) + avg_j (y_j'Q2y_j + v_j'R2v_j) + m'Mm``
and at ``T`` ``-avg_i x_i'Q1T x_i + avg_j y_j'Q2T y_j + m'M_T m``; the objective is
``sum_t gamma^t r_t``; Blue maximizes, Red minimizes (docs/game-format.md, "Extension:
linear-quadratic teams").
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import GameError
from ..game.yamlload import KeyPath, load_source, load_yaml, show_value

Array = NDArray[np.float64]

#: Longest finite horizon (the format's bound).
MAX_HORIZON = 1_000_000
#: Largest state or control dimension: the solver's matrices are ``(d, d)`` per step.
MAX_DIM = 200
#: Largest magnitude of a matrix entry: quadratic forms of such entries stay finite floats.
MAX_ENTRY = 1e100
#: Relative tolerance of the symmetry and semidefiniteness checks (the format's 1e-9):
#: ``|X - X'| <= TOL * (1 + max|X|)`` and ``lambda_min >= -TOL * (1 + max|X|)``.
TOL = 1e-9
_NAME = re.compile(r"[A-Za-z0-9_.-]+")

TOP_KEYS = ("format", "name", "description", "horizon", "discount", "rho", "linear_quadratic")
LQ_KEYS = ("blue", "red", "mean_reward", "terminal_mean_reward")
TEAM_KEYS = ("A", "A_mean", "B", "coupling", "noise", "initial", "state_cost", "control_cost",
             "terminal_cost")  # fmt: skip
INITIAL_KEYS = ("mean", "covariance")


@dataclass(frozen=True)
class LQTeam:
    """One team's matrices (shapes in the module docstring, for Blue; Red's with n2, p2, n1)."""

    A: Array
    A_mean: Array
    B: Array
    coupling: Array
    noise: Array
    mean0: Array
    cov0: Array
    Q: Array
    R: Array
    QT: Array

    @property
    def n(self) -> int:
        return int(self.A.shape[0])

    @property
    def p(self) -> int:
        return int(self.B.shape[1])


@dataclass(frozen=True)
class LQGame:
    """A validated linear-quadratic game: ``name``, ``description``, ``horizon`` (``T``, or None
    for ``horizon: infinite``, then ``discount < 1``), ``discount`` (``gamma``), ``rho`` (Blue's
    share of a total population ``N``), the teams ``blue`` and ``red`` (:class:`LQTeam`), the
    mean rewards ``M``, ``MT``: ``(d, d)``; ``path``/``text``: where it was read."""

    name: str
    horizon: int | None
    discount: float
    rho: float
    blue: LQTeam
    red: LQTeam
    M: Array
    MT: Array
    description: str = ""
    path: str = "<game>"
    text: str = ""

    @property
    def d(self) -> int:
        return self.blue.n + self.red.n

    @property
    def infinite(self) -> bool:
        return self.horizon is None

    def mean_dynamics(self) -> tuple[Array, Array, Array]:
        """``(F, G1, G2)``: the mean state's law ``m' = F m + G1 ubar + G2 vbar`` (+ the averaged
        noise), ``F: (d, d)``, ``G1: (d, p1)``, ``G2: (d, p2)``. Averaging Blue's law over i
        gives ``xbar' = (A + A_mean) xbar + B ubar + C ybar + wbar``."""
        b, r = self.blue, self.red
        F = np.block([[b.A + b.A_mean, b.coupling], [r.coupling, r.A + r.A_mean]])
        G1 = np.vstack([b.B, np.zeros((r.n, b.p))])
        G2 = np.vstack([np.zeros((b.n, r.p)), r.B])
        return F, G1, G2

    def mean_costs(self) -> tuple[Array, Array]:
        """``(S, S_T)``, ``(d, d)``: the mean part of Blue's reward. With ``dx_i = x_i - xbar``,
        ``avg_i x_i'Qx_i = xbar'Q xbar + avg_i dx_i'Q dx_i`` (the cross term averages to 0), so
        ``r_t = m'S m - ubar'R1 ubar + vbar'R2 vbar + (deviation terms)`` with
        ``S = M + diag(-Q1, Q2)``, and ``S_T = M_T + diag(-Q1T, Q2T)``."""
        b, r = self.blue, self.red
        z = np.zeros((b.n, r.n))
        S = self.M + np.block([[-b.Q, z], [z.T, r.Q]])
        ST = self.MT + np.block([[-b.QT, z], [z.T, r.QT]])
        return S, ST


def is_lq(text: str) -> bool:
    """Whether ``text`` is a game of the linear-quadratic kind (a top-level
    ``linear_quadratic:`` key). Never raises: text that is not YAML is not of this kind (the
    ordinary loader then reports its problems)."""
    if "linear_quadratic" not in text:
        return False
    try:
        data = load_yaml(text, "<text>")
    except GameError:
        return False
    return isinstance(data, dict) and "linear_quadratic" in data


def load_lq(text: str, path: str) -> LQGame:
    """Parse and validate a linear-quadratic game file. Every problem is one line
    ``FILE:LINE: key.path: message``; all of them are raised together as one GameError."""
    src = load_source(text, path)
    problems: list[tuple[KeyPath, str]] = []
    game = _parse(src.data, problems)
    lines = list(src.problems)
    lines += [src.problem(loc, msg) for loc, msg in sorted(problems, key=lambda p: src.line(p[0]))]
    if lines or game is None:
        raise GameError(lines or [f"{path}:1: not a linear-quadratic game"])
    return LQGame(**{**game.__dict__, "path": path, "text": text})


def make_game(
    blue: dict[str, Any],
    red: dict[str, Any],
    horizon: int | None,
    discount: float = 1.0,
    rho: float = 0.5,
    mean_reward: Any = None,
    terminal_mean_reward: Any = None,
    name: str = "lq",
) -> LQGame:
    """An LQGame from arrays (keys of ``blue``/``red`` as in the file; ``initial`` as
    ``{"mean": ..., "covariance": ...}``), validated as a file is; problems name key paths."""
    data: dict[str, Any] = {
        "name": name,
        "horizon": "infinite" if horizon is None else horizon,
        "rho": rho,
        "linear_quadratic": {"blue": blue, "red": red},
    }
    if discount != 1.0 or horizon is None:
        data["discount"] = discount
    lq = data["linear_quadratic"]
    if mean_reward is not None:
        lq["mean_reward"] = mean_reward
    if terminal_mean_reward is not None:
        lq["terminal_mean_reward"] = terminal_mean_reward
    problems: list[tuple[KeyPath, str]] = []
    game = _parse(_tolist(data), problems)
    if problems or game is None:
        raise GameError([f"{_dotted(loc)}: {msg}" if loc else msg for loc, msg in problems])
    return game


def _tolist(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, dict):
        return {k: _tolist(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_tolist(x) for x in v]
    return v


def _dotted(loc: Sequence[Any]) -> str:
    out = ""
    for k in loc:
        out += f"[{k}]" if isinstance(k, int) else ("." if out else "") + str(k)
    return out


# ---------------------------------------------------------------------------------------------
# Parsing: structure first (keys, numbers, matrices), then shapes, then symmetry / definiteness.


def _keys(
    node: Any, loc: KeyPath, allowed: Sequence[str], required: Sequence[str],
    problems: list[tuple[KeyPath, str]],
) -> bool:
    """Unknown keys (with a did-you-mean) and missing required ones; False if not a mapping."""
    if not isinstance(node, dict):
        problems.append((loc, f"should be a mapping (got {show_value(node)})"))
        return False
    guessed: set[str] = set()
    for k in node:
        if k in allowed:
            continue
        lower = {a.lower(): a for a in allowed}
        close = difflib.get_close_matches(str(k).lower(), list(lower), n=1, cutoff=0.75)
        guess = lower[close[0]] if close else None
        mean = f"; did you mean {guess}?" if guess and guess not in node else ""
        if mean and guess:
            guessed.add(guess)
        problems.append(((*loc, k), f"unknown key{mean} (allowed here: {', '.join(allowed)})"))
    for k in required:
        if k not in node and k not in guessed:
            problems.append(((*loc, k), "required key is missing"))
    return True


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    try:
        x = float(v)
    except OverflowError:
        return None
    return x if math.isfinite(x) and abs(x) <= MAX_ENTRY else None


def _matrix(v: Any, loc: KeyPath, problems: list[tuple[KeyPath, str]]) -> Array | None:
    """A list of rows of numbers, all rows of one length; None (with problems) otherwise."""
    if not isinstance(v, list) or not v or not all(isinstance(r, list) for r in v):
        problems.append((loc, "should be a matrix: a list of rows of numbers "
                              f"(got {show_value(v)})"))  # fmt: skip
        return None
    ok = True
    for i, row in enumerate(v):
        if len(row) != len(v[0]) or not row:
            problems.append(((*loc, i), f"should have {len(v[0])} entries like row 0 "
                             f"(got {len(row)})"))  # fmt: skip
            ok = False
            continue
        for j, x in enumerate(row):
            if _number(x) is None:
                problems.append(((*loc, i, j), f"should be a finite number of magnitude at "
                                 f"most {MAX_ENTRY:g} (got {show_value(x)})"))  # fmt: skip
                ok = False
    if not ok:
        return None
    a = np.array(v, dtype=np.float64)
    if max(a.shape) > MAX_DIM:
        problems.append((loc, f"dimensions {a.shape[0]} x {a.shape[1]} exceed {MAX_DIM}"))
        return None
    return a


def _vector(v: Any, loc: KeyPath, problems: list[tuple[KeyPath, str]]) -> Array | None:
    if not isinstance(v, list) or not v:
        problems.append((loc, f"should be a list of numbers (got {show_value(v)})"))
        return None
    bad = [i for i, x in enumerate(v) if _number(x) is None]
    for i in bad:
        problems.append(((*loc, i), f"should be a finite number (got {show_value(v[i])})"))
    return None if bad else np.array(v, dtype=np.float64)


def _shape(
    a: Array | None, rows: int, cols: int, loc: KeyPath, what: str,
    problems: list[tuple[KeyPath, str]],
) -> Array | None:
    if a is None:
        return None
    if a.shape != (rows, cols):
        problems.append((loc, f"should be {rows} x {cols} ({what}; got {a.shape[0]} x "
                         f"{a.shape[1]})"))  # fmt: skip
        return None
    return a


def _symmetric(
    a: Array | None, loc: KeyPath, kind: str, problems: list[tuple[KeyPath, str]]
) -> Array | None:
    """``kind``: "symmetric", "psd" (positive semidefinite) or "pd" (positive definite)."""
    if a is None:
        return None
    if a.shape[0] != a.shape[1]:  # only when the expected size is unknown (A itself is broken)
        problems.append((loc, f"should be square (got {a.shape[0]} x {a.shape[1]})"))
        return None
    scale = 1.0 + float(np.max(np.abs(a)))
    asym = float(np.max(np.abs(a - a.T)))
    if asym > TOL * scale:
        i, j = np.unravel_index(int(np.argmax(np.abs(a - a.T))), a.shape)
        problems.append((loc, f"should be symmetric (entry [{i}][{j}] = {a[i, j]:g} but "
                         f"[{j}][{i}] = {a[j, i]:g})"))  # fmt: skip
        return None
    a = 0.5 * (a + a.T)
    if kind == "symmetric":
        return a
    low = float(np.linalg.eigvalsh(a)[0])
    if kind == "psd" and low < -TOL * scale:
        problems.append((loc, f"should be positive semidefinite (smallest eigenvalue {low:.6g})"))
        return None
    if kind == "pd" and low <= TOL * scale:
        problems.append((loc, f"should be positive definite (smallest eigenvalue {low:.6g}, "
                         f"needs > {TOL:g} * (1 + max|entry|))"))  # fmt: skip
        return None
    return a


def _team(
    node: Any, loc: KeyPath, problems: list[tuple[KeyPath, str]]
) -> dict[str, Any] | None:
    """Structure of one team: arrays of the right kind (shapes checked by :func:`_shapes`)."""
    if not _keys(node, loc, TEAM_KEYS, ("A", "B", "initial", "state_cost", "control_cost"),
                 problems):  # fmt: skip
        return None
    out: dict[str, Any] = {}
    for k in TEAM_KEYS:
        if k in node and k != "initial":
            out[k] = _matrix(node[k], (*loc, k), problems)
    init = node.get("initial")
    if init is not None and _keys(init, (*loc, "initial"), INITIAL_KEYS, ("mean",), problems):
        out["mean0"] = _vector(init["mean"], (*loc, "initial", "mean"), problems) \
            if "mean" in init else None
        if "covariance" in init:
            out["cov0"] = _matrix(init["covariance"], (*loc, "initial", "covariance"), problems)
    return out


def _build_team(
    raw: dict[str, Any], other_n: int | None, loc: KeyPath, problems: list[tuple[KeyPath, str]]
) -> LQTeam | None:
    """Shapes against ``A`` (square, ``n x n``) and ``B`` (``n x p``); symmetric and
    (semi)definite costs and covariances; defaults for the optional matrices."""
    A = raw.get("A")
    if A is not None and A.shape[0] != A.shape[1]:
        problems.append(((*loc, "A"), f"should be square (got {A.shape[0]} x {A.shape[1]})"))
        A = None
    n = None if A is None else A.shape[0]
    B = raw.get("B")
    if B is not None and n is not None:
        B = _shape(B, n, B.shape[1], (*loc, "B"), "n x p, n the rows of A", problems)
    p = None if B is None else B.shape[1]

    def square(key: str, kind: str, default: Array | None) -> Array | None:
        if key not in raw:
            return default
        a = raw[key]
        if n is not None:
            a = _shape(a, n, n, (*loc, key), "n x n, n the rows of A", problems)
        return _symmetric(a, (*loc, key), kind, problems) if kind else a

    zero = None if n is None else np.zeros((n, n))
    A_mean = square("A_mean", "", zero)
    noise = square("noise", "psd", zero)
    Q = square("state_cost", "psd", None)
    QT = square("terminal_cost", "psd", Q) if "terminal_cost" in raw else Q
    R = raw.get("control_cost")
    if R is not None and p is not None:
        R = _shape(R, p, p, (*loc, "control_cost"), "p x p, p the columns of B", problems)
    R = _symmetric(R, (*loc, "control_cost"), "pd", problems)
    C = raw.get("coupling")
    if C is None and "coupling" not in raw and n is not None and other_n is not None:
        C = np.zeros((n, other_n))
    elif C is not None and n is not None and other_n is not None:
        C = _shape(C, n, other_n, (*loc, "coupling"),
                   "n x (the other team's state dimension)", problems)  # fmt: skip
    mean0 = raw.get("mean0")
    if mean0 is not None and n is not None and mean0.shape != (n,):
        problems.append(((*loc, "initial", "mean"), f"should have {n} entries (the rows of A; "
                         f"got {mean0.shape[0]})"))  # fmt: skip
        mean0 = None
    cov0 = raw.get("cov0") if "cov0" in raw else zero
    if "cov0" in raw:  # given: n x n, symmetric, positive semidefinite
        if cov0 is not None and n is not None:
            cov0 = _shape(cov0, n, n, (*loc, "initial", "covariance"), "n x n", problems)
        cov0 = _symmetric(cov0, (*loc, "initial", "covariance"), "psd", problems)
    parts = (A, A_mean, B, C, noise, mean0, cov0, Q, R, QT)
    if any(x is None for x in parts):
        return None
    return LQTeam(*parts)  # type: ignore[arg-type]


def _parse(data: Any, problems: list[tuple[KeyPath, str]]) -> LQGame | None:
    if not _keys(data, (), TOP_KEYS, ("name", "horizon", "rho", "linear_quadratic"), problems):
        return None
    fmt = data.get("format", 1)
    if isinstance(fmt, bool) or fmt != 1:
        problems.append((("format",), f"should be 1 (got {show_value(fmt)})"))
    name = data.get("name", "")
    if "name" in data and not (isinstance(name, str) and _NAME.fullmatch(name)):
        problems.append((("name",), f"{show_value(name)} is not a short name [A-Za-z0-9_.-]+"))
    desc = data.get("description", "")
    if not isinstance(desc, str):
        problems.append((("description",), f"should be text (got {show_value(desc)})"))
    horizon: int | None = None
    h = data.get("horizon")
    if h == "infinite":
        horizon = None
    elif "horizon" in data:
        if isinstance(h, bool) or not isinstance(h, int) or not 1 <= h <= MAX_HORIZON:
            problems.append((("horizon",), f"should be an integer T in 1..{MAX_HORIZON} or "
                             f"'infinite' (got {show_value(h)})"))  # fmt: skip
        else:
            horizon = h
    g = data.get("discount", 1.0)
    gamma = _number(g)
    if gamma is None or not 0.0 < gamma <= 1.0:
        problems.append((("discount",), "should be a number gamma in (0, 1] "
                         f"(got {show_value(g)})"))  # fmt: skip
        gamma = 0.5
    if h == "infinite" and "discount" not in data:
        problems.append((("horizon",), "an infinite horizon needs 'discount: gamma' with "
                         "0 < gamma < 1"))  # fmt: skip
    elif h == "infinite" and gamma >= 1.0:
        problems.append((("discount",), "an infinite horizon needs a discount 0 < gamma < 1 "
                         "(got 1)"))  # fmt: skip
    rho = _number(data.get("rho"))
    if "rho" in data and (rho is None or not 0.0 < rho < 1.0):
        problems.append((("rho",), f"should be a number in (0, 1) (got {show_value(data['rho'])})"))
    lq = data.get("linear_quadratic")
    if lq is None or not _keys(lq, ("linear_quadratic",), LQ_KEYS, ("blue", "red"), problems):
        return None
    if h == "infinite":  # no deadline, so no terminal term: a given one would be ignored
        terminal: list[KeyPath] = (
            [("linear_quadratic", "terminal_mean_reward")] if "terminal_mean_reward" in lq else []
        )
        terminal += [("linear_quadratic", t, "terminal_cost") for t in ("blue", "red")
                     if isinstance(lq.get(t), dict) and "terminal_cost" in lq[t]]  # fmt: skip
        problems += [(loc, "a terminal term, but horizon: infinite has no terminal time")
                     for loc in terminal]  # fmt: skip
    raw = {
        team: _team(lq[team], ("linear_quadratic", team), problems) if team in lq else None
        for team in ("blue", "red")
    }
    dims = {
        team: (r["A"].shape[0] if r and r.get("A") is not None
               and r["A"].shape[0] == r["A"].shape[1] else None)
        for team, r in raw.items()
    }
    teams = {
        team: None if r is None else _build_team(
            r, dims["red" if team == "blue" else "blue"], ("linear_quadratic", team), problems
        )
        for team, r in raw.items()
    }
    d = None if None in dims.values() else int(sum(v for v in dims.values() if v is not None))
    mats: dict[str, Array | None] = {}
    for key in ("mean_reward", "terminal_mean_reward"):
        loc = ("linear_quadratic", key)
        if key not in lq:
            mats[key] = None if d is None else np.zeros((d, d))
            continue
        a = _matrix(lq[key], loc, problems)
        if d is not None:
            a = _shape(a, d, d, loc, "d x d on m = (xbar, ybar), d = n1 + n2", problems)
        mats[key] = _symmetric(a, loc, "symmetric", problems)
    blue, red = teams["blue"], teams["red"]
    M, MT = mats["mean_reward"], mats["terminal_mean_reward"]
    if problems or blue is None or red is None or M is None or MT is None or rho is None:
        return None
    return LQGame(name=str(name), horizon=horizon, discount=float(gamma), rho=float(rho),
                  blue=blue, red=red, M=M, MT=MT, description=str(desc))  # fmt: skip


__all__ = ["LQGame", "LQTeam", "is_lq", "load_lq", "make_game"]
