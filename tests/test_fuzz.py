"""Fuzzing the game-file layer (issue 6): whatever the text, loading gives a valid game or the
documented GameError (one line per problem, naming the file), never another exception; the
expression compiler gives a compiled expression or an ExpressionError, and a compiled expression
evaluates without raising. Example counts are moderate: the whole suite runs on 2 cores."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mftg_cli.errors import GameError, UserError
from mftg_cli.finite.strategies import load_policy_file
from mftg_cli.game.compile import compile_game
from mftg_cli.game.compiled import CompiledGame
from mftg_cli.game.expressions import ExpressionError, Scope
from mftg_cli.runtime.summary import game_summary
from tests.conftest import BASE_GAME, FINITE_GAMES

ROOT = Path(__file__).resolve().parent.parent
SOURCES = [BASE_GAME] + [
    p.read_text()
    for p in sorted([*FINITE_GAMES, *(ROOT / "bench" / "games").glob("*.yaml")])
]
PATH = "fuzz.yaml"
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


_HORIZON = re.compile(r"^horizon:\s*(\d{4,})", re.M)


def fuzz_load(text: str) -> CompiledGame | None:
    """:func:`load` inside a property test."""
    # Loading checks every t = 0..T-1, so a huge horizon is slow, not wrong: keep the fuzz fast.
    assume(not _HORIZON.search(text))
    return load(text)


def load(text: str) -> CompiledGame | None:
    """compile_game + the validate summary; None on the documented GameError."""
    try:
        game = compile_game(text, PATH)
    except GameError as e:
        assert e.problems, "a GameError names at least one problem"
        for p in e.problems:
            assert p.startswith(PATH + ":") and "\n" not in p, p
        return None
    game_summary(game)
    return game


# --------------------------------------------------------------------------- game files
@FUZZ
@given(text=st.text(max_size=300))
def test_random_text(text: str) -> None:
    fuzz_load(text)


@FUZZ
@given(text=st.text(alphabet=st.sampled_from(list(":-[]{},#&*!|>'\"\n ?%@`\t0123abxyuv.e")),
                    max_size=200))  # fmt: skip
def test_random_yaml_punctuation(text: str) -> None:
    fuzz_load(text)


NUMBERS = ["0", "-1", "1", "2", "0.5", "1e400", "-1e400", ".nan", ".inf", "1e-12", "-0.0",
           "9" * 30, "9" * 5000, "true", "null", "~", "'1'", "0x10", "1_000"]  # fmt: skip
KEYS = ["name", "horizon", "rho", "define", "blue", "red", "reward", "solver", "states",
        "actions", "initial", "kernel", "resolution", "default", "format", "description",
        "x1", "x2", "u1", "y1", "v1", "t", "mu", "2", "if", "a b", "__class__", ""]  # fmt: skip
EXPRS = ["mu[x1]", "nu[y9]", "1/0", "log(0)", "__import__('os')", "mu.x", "lambda x: x",
         "where(t == 0, 1, 0)", "min(1)", "-", "rho*", "sqrt(-1)", "x1", "2**1e10"]  # fmt: skip
_NUMBER = re.compile(r"(?<![\w.])-?\d+(?:\.\d*)?(?:e-?\d+)?(?![\w.])")
_KEY = re.compile(r"^(\s*)([^\s:#][^:#]*?):", re.M)
_QUOTED = re.compile(r'"[^"\n]*"')


@st.composite
def mutated(draw: st.DrawFn) -> str:
    lines = draw(st.sampled_from(SOURCES)).split("\n")
    for _ in range(draw(st.integers(1, 3))):
        text = "\n".join(lines)
        op = draw(st.sampled_from(["delete", "duplicate", "swap", "number", "key", "expr",
                                   "indent", "insert"]))  # fmt: skip
        i = draw(st.integers(0, len(lines) - 1))
        if op == "delete" and len(lines) > 1:
            del lines[i]
        elif op == "duplicate":
            lines.insert(i, lines[i])
        elif op == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "indent":
            lines[i] = draw(st.sampled_from(["", "  ", "    ", "\t"])) + lines[i].lstrip()
        elif op == "insert":
            lines.insert(i, draw(st.text(max_size=20)))
        else:
            pattern = {"number": _NUMBER, "key": _KEY, "expr": _QUOTED}[op]
            spots = list(pattern.finditer(text))
            if not spots:
                continue
            m = spots[draw(st.integers(0, len(spots) - 1))]
            if op == "number":
                new = draw(st.one_of(st.sampled_from(NUMBERS), st.floats().map(repr)))
                a, b = m.span()
            elif op == "key":
                new = draw(
                    st.one_of(st.sampled_from(KEYS), st.from_regex(r"[a-z_]{1,6}", fullmatch=True))
                )
                a, b = m.span(2)
            else:
                new = '"' + draw(st.sampled_from(EXPRS)) + '"'
                a, b = m.span()
            lines = (text[:a] + new + text[b:]).split("\n")
    return "\n".join(lines)


@FUZZ
@given(text=mutated())
def test_mutated_game_files(text: str) -> None:
    fuzz_load(text)


def test_the_sources_are_valid() -> None:
    assert all(load(text) is not None for text in SOURCES)


# --------------------------------------------------------------------------- expressions
BLUE, RED = ("x1", "x2"), ("y1", "y2")
MU = np.array([[1.0, 0.0], [0.25, 0.75], [0.5, 0.5]])
NU = np.array([[0.0, 1.0], [0.6, 0.4], [0.5, 0.5]])

ATTACKS = [
    "__import__('os').system('x')",
    "().__class__",
    "().__class__.__bases__[0].__subclasses__()",
    "lambda x: x",
    "[x for x in y]",
    "{x: 1 for x in y}",
    "(x for x in y)",
    "'str'",
    "b'bytes'",
    "f'{mu}'",
    "mu.x",
    "mu[0]",
    "mu[-1]",
    "mu['x1']",
    "mu[x1][0]",
    "mu[x1:x2]",
    "f(x)",
    "open('/etc/passwd')",
    "eval('1')",
    "exec('1')",
    "getattr(mu, 'x')",
    "globals()",
    "min.__self__",
    "abs(mu[x1], key=1)",
    "max(*mu)",
    "[1, 2]",
    "{1}",
    "(1, 2)",
    "...",
    "None",
    "x := 1",
    "yield 1",
    "await x",
    "1 if 1 else 0",
    "not 1",
    "1 and 0",
    "1 in mu",
    "1 is 1",
    "~1",
    "1 << 2",
    "1 % 2",
    "1 @ 2",
    "1j",
    "mu[x1]; import os",
    "1\nimport os",
    "#",
    "",
    "   ",
    "\x00",
]


@pytest.mark.parametrize("text", ATTACKS)
def test_attack_strings_are_refused(text: str) -> None:
    with pytest.raises(ExpressionError) as info:
        Scope(BLUE, RED).compile(text)
    assert str(info.value).startswith("expression ")
    assert load(BASE_GAME.replace('"mu[x2]"', repr(text).replace("\\x00", "\\0"))) is None


ALLOWED_LEAVES = ["mu[x1]", "mu[x2]", "nu[y1]", "nu[y2]", "rho", "t", "pi", "e", "d", "0.5",
                  "2", "1e-3", "1e308", "0"]  # fmt: skip
OTHER_LEAVES = ["mu", "nu[x1]", "mu[0]", "'s'", "x", "d2", "None", "True", "mu.x", "f", "1j",
                "mu[y1]", "()"]  # fmt: skip
FUNCS = ["min", "max", "abs", "sqrt", "exp", "log", "clip", "where", "f", "eval", "lambda"]
BINOPS = ["+", "-", "*", "/", "**", "<", "<=", ">", ">=", "==", "!=", "%", "//", "and", "or",
          "@", "|", "<<", "in", "is"]  # fmt: skip


def _expr_trees() -> st.SearchStrategy[str]:
    leaves = st.one_of(st.sampled_from(ALLOWED_LEAVES), st.sampled_from(OTHER_LEAVES),
                       st.floats().map(lambda v: f"({v!r})"))  # fmt: skip

    def extend(kids: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
        return st.one_of(
            st.tuples(kids, st.sampled_from(BINOPS), kids).map(lambda x: f"({x[0]} {x[1]} {x[2]})"),
            st.tuples(st.sampled_from(["-", "+", "not ", "~"]), kids).map(
                lambda x: f"({x[0]}{x[1]})"
            ),
            st.tuples(st.sampled_from(FUNCS), st.lists(kids, max_size=4)).map(
                lambda x: f"{x[0]}({', '.join(x[1])})"
            ),
            st.tuples(kids, st.sampled_from([".real", "[0]", "[x1]", "()"])).map("".join),
            st.tuples(kids, kids, kids).map(lambda x: f"({x[0]} if {x[1]} else {x[2]})"),
            st.tuples(kids, kids).map(lambda x: f"[{x[0]} for q in {x[1]}]"),
        )

    return st.recursive(leaves, extend, max_leaves=12)


def _check_expression(text: str) -> None:
    scope = Scope(BLUE, RED)
    scope.declare(["d"])
    scope.define("d", "rho*mu[x1]")
    try:
        expr = scope.compile(text)
    except ExpressionError as e:
        assert str(e).startswith("expression ") and "\n" not in str(e)
        return
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy warnings are silenced by the compiler itself
        for t in (0, 3):
            v = scope.evaluate(expr, MU, NU, t, 0.4)
            assert v.shape == (3,) and v.dtype == np.float64, text


@settings(max_examples=400, deadline=None)
@given(text=_expr_trees())
def test_random_expression_trees(text: str) -> None:
    _check_expression(text)


@settings(max_examples=300, deadline=None)
@given(text=st.one_of(
    st.text(max_size=40),
    st.text(alphabet=st.sampled_from(list("mu[x1]nu[y2]()+-*/<=>!,.:'\"_ 0123456789e")),
            max_size=40),
))  # fmt: skip
def test_random_expression_strings(text: str) -> None:
    _check_expression(text)


@FUZZ
@given(text=_expr_trees())
def test_random_expressions_in_a_game_file(text: str) -> None:
    fuzz_load(
        BASE_GAME.replace('"mu[x2]"', '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"')
    )


# --------------------------------------------------------------------------- policy files
@settings(max_examples=100, deadline=None)
@given(text=st.one_of(
    st.text(max_size=80),
    st.sampled_from(["x1: u1\nx2: u1", "x1: {u1: 0.5, u2: 0.5}\nx2: u1",
                     "0: {x1: u2, x2: u1}\ndefault: {x1: u1, x2: u1}"]).flatmap(
        lambda base: st.tuples(st.integers(0, len(base)), st.text(max_size=6)).map(
            lambda cut: base[: cut[0]] + cut[1] + base[cut[0]:])),
))  # fmt: skip
def test_policy_files(text: str, tmp_path_factory: pytest.TempPathFactory) -> None:
    game = compile_game(BASE_GAME, PATH)
    path = tmp_path_factory.getbasetemp() / "policy.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        pol = load_policy_file(path, game.blue, game.horizon)
    except UserError as e:
        assert all(p.startswith(str(path)) and "\n" not in p for p in e.problems), e.problems
        return
    assert pol.shape == (game.horizon, 2, 2)
    np.testing.assert_allclose(pol.sum(axis=-1), 1.0, atol=1e-9)
