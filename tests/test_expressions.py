"""The safe expression compiler: semantics, refusals, dependencies, and a property test against a
direct numpy evaluation of random expression trees."""

from __future__ import annotations

import ast
import inspect
import warnings
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mftg_cli.game import expressions
from mftg_cli.game.expressions import ExpressionError, Scope

BLUE, RED = ("x1", "x2"), ("y1", "y2")
MU = np.array([[1.0, 0.0], [0.3, 0.7], [0.5, 0.5]])
NU = np.array([[0.2, 0.8], [1.0, 0.0], [0.5, 0.5]])


def ev(text: str | float, t: int = 0, rho: float = 0.4, scope: Scope | None = None) -> np.ndarray:
    scope = scope or Scope(BLUE, RED)
    return scope.evaluate(scope.compile(text), MU, NU, t, rho)


def test_basic_values_and_shape() -> None:
    np.testing.assert_allclose(ev("rho*mu[x1] - (1-rho)*nu[y1]"), 0.4 * MU[:, 0] - 0.6 * NU[:, 0])
    np.testing.assert_allclose(ev(2.5), [2.5] * 3)  # a bare YAML number is a constant
    np.testing.assert_allclose(ev("t + 1", t=3), [4.0] * 3)
    np.testing.assert_allclose(ev("pi + e"), [np.pi + np.e] * 3)
    np.testing.assert_allclose(ev("2**-1 + -mu[x2]"), 0.5 - MU[:, 1])
    assert ev("1e-3").shape == (3,)


def test_functions() -> None:
    np.testing.assert_allclose(
        ev("min(mu[x1], nu[y1], 0.4)"), np.minimum(np.minimum(MU[:, 0], NU[:, 0]), 0.4)
    )
    np.testing.assert_allclose(ev("max(mu[x1], nu[y1])"), np.maximum(MU[:, 0], NU[:, 0]))
    np.testing.assert_allclose(ev("clip(2*mu[x1] - 0.5, 0, 1)"), np.clip(2 * MU[:, 0] - 0.5, 0, 1))
    np.testing.assert_allclose(ev("where(mu[x1] > 0.4, 1, 2)"), [1, 2, 1])
    np.testing.assert_allclose(ev("abs(-2) + sqrt(4) + exp(0) + log(e)"), [6.0] * 3)


def test_comparisons_are_zero_one_and_chains_are_conjunctions() -> None:
    np.testing.assert_array_equal(ev("mu[x1] >= 0.5"), [1.0, 0.0, 1.0])
    np.testing.assert_array_equal(ev("0 < mu[x1] < 0.6"), [0.0, 1.0, 1.0])
    np.testing.assert_array_equal(ev("0.4 < mu[x1] < 2"), [1.0, 0.0, 1.0])
    np.testing.assert_array_equal(ev("(mu[x1] == 0.5) + (mu[x1] != 0.5)"), [1.0] * 3)
    np.testing.assert_array_equal(ev("-(mu[x1] <= 0.3)"), [-0.0, -1.0, -0.0])


def test_defines_in_order_and_dependencies_are_transitive() -> None:
    s = Scope(BLUE, RED)
    s.declare(["a", "b", "c"])
    s.define("a", "2*mu[x1]")
    s.define("b", "a + t")
    s.define("c", "rho")
    e = s.compile("b + c")
    assert e.uses == {"mu", "t"} and e.defines == {"a", "b", "c"}
    np.testing.assert_allclose(s.evaluate(e, MU, NU, 2, 0.4), 2 * MU[:, 0] + 2 + 0.4)
    assert s.compile("c + 1").is_constant
    assert s.compile("nu[y2]").uses == {"nu"}


def test_define_using_a_later_define_or_itself_is_refused() -> None:
    s = Scope(BLUE, RED)
    s.declare(["a", "b"])
    with pytest.raises(ExpressionError, match="'b' is defined later"):
        s.define("a", "b + 1")
    with pytest.raises(ExpressionError, match="uses itself"):
        s.define("b", "b + 1")
    with pytest.raises(ExpressionError, match="reserved"):
        s.define("rho", "1")


UNSAFE = [
    ("__import__('os')", "calling '__import__' is not allowed"),
    ("__import__('os').system('true')", "attribute access"),
    ("(1)(2)", "only the listed functions"),
    ("open('/etc/passwd')", "calling 'open' is not allowed"),
    ("mu.__class__", "attribute access"),
    ("(1).real", "attribute access"),
    ("(lambda: 1)()", "lambda is not allowed"),
    ("lambda: 1", "lambda is not allowed"),
    ("[z for z in (1, 2)]", "comprehensions are not allowed"),
    ("'x1'", "strings are not allowed"),
    ("mu[x1] > 0 and nu[y1] > 0", "'and'/'or' are not allowed"),
    ("not mu[x1]", "the operator Not is not allowed"),
    ("1 if mu[x1] else 0", "use where"),
    ("mu[0]", "takes a Blue state name"),
    ("mu['x1']", "without quotes"),
    ("nu[x1]", "not a Red state"),
    ("mu[x3]", "not a Blue state"),
    ("mu", "must be indexed"),
    ("mu[x1:x2]", "state name"),
    ("foo + 1", "unknown name 'foo'"),
    ("x1", "unknown name 'x1'"),
    ("sqrt", "is a function"),
    ("clip(1, 2)", "clip() takes 3 arguments"),
    ("min(1)", "two or more"),
    ("max(a=1, b=2)", "keyword arguments"),
    ("1 +", "syntax error"),
    ("x := 1", "syntax error"),
    ("(x := 1)", "assignment is not allowed"),
    ("1 // 2", "FloorDiv is not allowed"),
    ("1j", "only real numbers"),
    ("True", "only real numbers"),
]


@pytest.mark.parametrize(("text", "why"), UNSAFE)
def test_refused_expressions_quote_the_expression_and_say_why(text: str, why: str) -> None:
    with pytest.raises(ExpressionError) as info:
        Scope(BLUE, RED).compile(text)
    msg = str(info.value)
    assert text in msg, msg
    assert why in msg, msg


def test_compiler_never_calls_eval_exec_or_compile() -> None:
    tree = ast.parse(inspect.getsource(expressions))
    called = {
        n.func.id
        for n in ast.walk(tree)
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
    }
    assert not called & {"eval", "exec", "compile", "__import__"}


def test_non_finite_values_are_ieee_and_silent() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v = ev("1/(mu[x1] - 1) + log(mu[x2] - 1) + sqrt(-mu[x1])")
    assert np.all(~np.isfinite(v))
    assert np.isinf(ev("1/0")).all()


# --------------------------------------------------------------------------- property test
# Random expression trees are rendered to text, compiled, and compared with the same tree
# evaluated directly with numpy. Both run the same float64 operations in the same order, so they
# should agree bit for bit; the test allows rtol 1e-12 (and equal nan/inf positions) so that it
# states the contract (numerically the same function) rather than an implementation detail.

VARS = {"mu[x1]": (0, 0), "mu[x2]": (0, 1), "nu[y1]": (1, 0), "nu[y2]": (1, 1)}
Tree = tuple[Any, ...]

leaves = st.one_of(
    st.floats(-5, 5, allow_nan=False, allow_subnormal=False).map(lambda v: ("num", v)),
    st.sampled_from([*VARS, "t", "rho", "pi", "e"]).map(lambda n: ("var", n)),
)


def _extend(kids: st.SearchStrategy[Tree]) -> st.SearchStrategy[Tree]:
    return st.one_of(
        st.tuples(st.just("bin"), st.sampled_from("+-*/"), kids, kids),
        st.tuples(st.just("neg"), kids),
        st.tuples(st.just("pow"), kids, st.integers(0, 3)),
        st.tuples(st.just("fn"), st.sampled_from(["abs", "sqrt", "exp", "log"]), kids),
        st.tuples(
            st.just("nary"), st.sampled_from(["min", "max"]), st.lists(kids, min_size=2, max_size=3)
        ),
        st.tuples(st.just("clip"), kids, kids, kids),
        st.tuples(st.just("cmp"), st.sampled_from(["<", "<=", ">", ">=", "==", "!="]), kids, kids),
        st.tuples(st.just("where"), kids, kids, kids),
    )


trees = st.recursive(leaves, _extend, max_leaves=10)


def render(n: Tree) -> str:
    kind = n[0]
    if kind == "num":
        return f"({n[1]!r})"
    if kind == "var":
        return str(n[1])
    if kind == "bin":
        return f"({render(n[2])} {n[1]} {render(n[3])})"
    if kind == "neg":
        return f"(-{render(n[1])})"
    if kind == "pow":
        return f"({render(n[1])} ** {n[2]})"
    if kind == "fn":
        return f"{n[1]}({render(n[2])})"
    if kind == "nary":
        return f"{n[1]}({', '.join(render(k) for k in n[2])})"
    if kind == "cmp":
        return f"({render(n[2])} {n[1]} {render(n[3])})"
    return f"{kind}({', '.join(render(k) for k in n[1:])})"  # clip, where


def direct(n: Tree, mu: np.ndarray, nu: np.ndarray, t: int, rho: float) -> Any:
    kind = n[0]

    def rec(k: Tree) -> Any:
        return direct(k, mu, nu, t, rho)

    if kind == "num":
        return np.float64(n[1])
    if kind == "var":
        name = n[1]
        if name in VARS:
            team, i = VARS[name]
            return (mu, nu)[team][:, i]
        return np.float64({"t": t, "rho": rho, "pi": np.pi, "e": np.e}[name])
    if kind == "bin":
        a, b = rec(n[2]), rec(n[3])
        return {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.true_divide}[n[1]](a, b)
    if kind == "neg":
        return -rec(n[1])
    if kind == "pow":
        return np.power(rec(n[1]), np.float64(n[2]))
    if kind == "fn":
        return getattr(np, n[1])(rec(n[2]))
    if kind == "nary":
        vals = [rec(k) for k in n[2]]
        out = vals[0]
        for v in vals[1:]:
            out = (np.minimum if n[1] == "min" else np.maximum)(out, v)
        return out
    if kind == "clip":
        return np.minimum(np.maximum(rec(n[1]), rec(n[2])), rec(n[3]))
    if kind == "cmp":
        a, b = rec(n[2]), rec(n[3])
        ops = {
            "<": np.less,
            "<=": np.less_equal,
            ">": np.greater,
            ">=": np.greater_equal,
            "==": np.equal,
            "!=": np.not_equal,
        }
        return ops[n[1]](a, b).astype(np.float64)
    return np.where(rec(n[1]) != 0, rec(n[2]), rec(n[3]))


@settings(max_examples=300, deadline=None)
@given(tree=trees, seed=st.integers(0, 2**31 - 1), t=st.integers(0, 5))
def test_compiled_expression_matches_direct_numpy(tree: Tree, seed: int, t: int) -> None:
    rng = np.random.default_rng(seed)
    mu, nu = rng.dirichlet([1, 1], 16), rng.dirichlet([1, 1], 16)
    rho = float(rng.uniform(0.05, 0.95))
    text = render(tree)
    scope = Scope(BLUE, RED)
    got = scope.evaluate(scope.compile(text), mu, nu, t, rho)
    with np.errstate(all="ignore"):
        want = np.broadcast_to(np.asarray(direct(tree, mu, nu, t, rho), dtype=np.float64), (16,))
    assert got.shape == (16,)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0, equal_nan=True, err_msg=text)
