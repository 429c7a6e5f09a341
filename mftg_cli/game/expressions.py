"""The safe expression compiler: a string of the game file -> a vectorized numpy function.

The string is parsed with :mod:`ast` and walked node by node; each allowed node becomes a small
closure over numpy operations. Nothing is ever handed to ``eval``/``exec``/``compile``, so a game
file cannot run code: anything outside the whitelist is an :class:`ExpressionError` that quotes
the expression and says what is not allowed.

The language (see docs/game-format.md, "Expressions"):

- numbers (``0.5``, ``1e-3``; a bare YAML number is a constant), constants ``pi``, ``e``;
- names ``rho``, ``t``, the game's named constants (each sub-population's share,
  ``share_<team>_<sub-population>``: :class:`Scope`'s ``constants``) and the defines made before;
  ``mu[x1]`` / ``nu[y1]`` take a *bare* state
  name (``mu[x2]`` as on the format page; ``mu["x2"]`` or ``mu[0]`` are refused);
- ``+ - * / **``, unary ``-`` (and ``+``), parentheses;
- comparisons ``< <= > >= == !=`` give 1.0 where true and 0.0 where false, so they can be
  multiplied or passed to ``where``. A chained comparison ``0 < mu[x1] <= 0.5`` means, as in
  Python, the conjunction of its pairs. ``and``/``or``/``not`` are refused (multiply comparisons);
- ``min(a, b, ...)``, ``max(a, b, ...)`` (two or more arguments, elementwise), ``abs``, ``sqrt``,
  ``exp``, ``log``, ``clip(a, lo, hi) = min(max(a, lo), hi)``, ``where(c, a, b)`` (``a`` where
  ``c != 0``, else ``b``; both branches are evaluated).

Evaluation: ``mu: (B, X)``, ``nu: (B, Y)``, integer ``t``, float ``rho`` -> ``(B,)``. All
arithmetic is float64 with numpy's IEEE semantics (``1/0 = inf``, ``log(-1) = nan``) and its
warnings silenced; callers decide whether a non-finite value is an error (loading checks a sample
of mean fields). :attr:`Expression.uses` says which of ``mu``, ``nu``, ``t`` the expression may
depend on, transitively through defines, so the compiled game can flag constant kernels;
:attr:`Expression.constants` which named constants it reads (transitively) and
:attr:`Expression.written` the bare names written in its own text (so a check can name the
place where ``t`` is written, not only the places that inherit it from a define).

Backends: the closures call their arithmetic through an :class:`Ops` table, :data:`NUMPY_OPS`
by default (the numbers above). An :class:`Expression` keeps its parsed tree, so
:meth:`Scope.with_ops` rebuilds any compiled expression over another table (an :class:`OpsScope`:
the same walk, the same whitelist, no second parser); the JAX table lives above this layer, in
:mod:`mftg_cli.learned.jaxgame`, so that importing the game never imports JAX.
"""

from __future__ import annotations

import ast
import functools
import operator
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..arrays import FloatArray

#: A value during evaluation: a float64 scalar or a ``(B,)`` array.
Value = Any
#: ``(mu: (B, X), nu: (B, Y), t, rho, defines) -> Value``.
Node = Callable[[FloatArray, FloatArray, int, float, dict[str, Value]], Value]

FUNCTIONS = ("min", "max", "abs", "sqrt", "exp", "log", "clip", "where")
CONSTANTS = {"pi": np.float64(np.pi), "e": np.float64(np.e)}
#: Names a define may not take (they already mean something in an expression).
RESERVED = frozenset({"rho", "t", "mu", "nu", *CONSTANTS, *FUNCTIONS})


@dataclass(frozen=True)
class Ops:
    """The array operations an expression's closures call: one backend (numpy, JAX, ...).

    Elementwise on float64 scalars and ``(B,)`` arrays with broadcasting, IEEE semantics.
    ``where(cond, a, b)`` takes a boolean ``cond``; ``asfloat(x)``: a boolean (or number)
    array as float64 (1.0 / 0.0); ``batch(v, B)``: a value as a ``(B,)`` float64 array."""

    add: Callable[[Value, Value], Value]
    subtract: Callable[[Value, Value], Value]
    multiply: Callable[[Value, Value], Value]
    true_divide: Callable[[Value, Value], Value]
    power: Callable[[Value, Value], Value]
    negative: Callable[[Value], Value]
    minimum: Callable[[Value, Value], Value]
    maximum: Callable[[Value, Value], Value]
    abs: Callable[[Value], Value]
    sqrt: Callable[[Value], Value]
    exp: Callable[[Value], Value]
    log: Callable[[Value], Value]
    where: Callable[[Value, Value, Value], Value]
    asfloat: Callable[[Value], Value]
    batch: Callable[[Value, int], Value]


def _np_asfloat(x: Value) -> Value:
    return np.asarray(x, dtype=np.float64)


def _np_batch(v: Value, b: int) -> Value:
    return np.broadcast_to(np.asarray(v, dtype=np.float64), (b,))


#: Today's numbers: numpy's functions (the default of every compiled expression).
NUMPY_OPS = Ops(
    add=np.add, subtract=np.subtract, multiply=np.multiply, true_divide=np.true_divide,
    power=np.power, negative=np.negative, minimum=np.minimum, maximum=np.maximum, abs=np.abs,
    sqrt=np.sqrt, exp=np.exp, log=np.log, where=np.where, asfloat=_np_asfloat, batch=_np_batch,
)  # fmt: skip

_BINARY: dict[type[ast.operator], str] = {
    ast.Add: "add",
    ast.Sub: "subtract",
    ast.Mult: "multiply",
    ast.Div: "true_divide",
    ast.Pow: "power",
}
_COMPARE: dict[type[ast.cmpop], Callable[[Value, Value], Value]] = {
    ast.Lt: operator.lt,
    ast.LtE: operator.le,
    ast.Gt: operator.gt,
    ast.GtE: operator.ge,
    ast.Eq: operator.eq,
    ast.NotEq: operator.ne,
}
_UNARY_FN = ("abs", "sqrt", "exp", "log")
_REFUSED = {
    ast.Attribute: "attribute access (.name) is not allowed",
    ast.Lambda: "lambda is not allowed",
    ast.BoolOp: "'and'/'or' are not allowed (multiply comparisons, or use where)",
    ast.IfExp: "'x if c else y' is not allowed (use where(c, x, y))",
    ast.ListComp: "comprehensions are not allowed",
    ast.SetComp: "comprehensions are not allowed",
    ast.DictComp: "comprehensions are not allowed",
    ast.GeneratorExp: "comprehensions are not allowed",
    ast.List: "lists are not allowed",
    ast.Tuple: "tuples are not allowed",
    ast.Dict: "dicts are not allowed",
    ast.Set: "sets are not allowed",
    ast.JoinedStr: "strings are not allowed",
    ast.Starred: "'*' unpacking is not allowed",
    ast.NamedExpr: "':=' assignment is not allowed",
    ast.Await: "await is not allowed",
    ast.Yield: "yield is not allowed",
    ast.YieldFrom: "yield is not allowed",
    ast.Slice: "slices are not allowed",
}


class ExpressionError(ValueError):
    """An expression that does not parse or uses something outside the whitelist."""


@dataclass(frozen=True)
class Expression:
    """A compiled expression; ``uses`` is a subset of ``{"mu", "nu", "t"}``; ``reads``: the
    mean-field coordinates it reads, ``("mu", i)`` / ``("nu", j)``, through its defines too."""

    source: str
    node: Node
    uses: frozenset[str]
    defines: frozenset[str]  # the defines it needs, transitively
    reads: frozenset[tuple[str, int]] = frozenset()
    #: the named constants (``share_blue_fast``, ...) it reads, through its defines too
    constants: frozenset[str] = frozenset()
    #: the bare names written in its own text (``t``, ``rho``, defines, constants), not its
    #: defines' names
    written: frozenset[str] = frozenset()
    #: the parsed tree (an ``ast.Constant`` for a bare number), kept so that
    #: :meth:`Scope.with_ops` can rebuild the closure over another backend; None: not rebuildable
    tree: ast.expr | None = field(default=None, compare=False, hash=False, repr=False)

    @property
    def is_constant(self) -> bool:
        """True when it depends on neither mean field nor ``t`` (``rho`` is fixed per game)."""
        return not self.uses

    def __call__(
        self,
        mu: FloatArray,
        nu: FloatArray,
        t: int,
        rho: float,
        values: dict[str, Value] | None = None,
    ) -> FloatArray:
        """``(B,)`` at ``mu: (B, X)``, ``nu: (B, Y)``; ``values``: the defines, evaluated."""
        with np.errstate(all="ignore"):
            v = self.node(mu, nu, t, rho, values or {})
        return np.broadcast_to(np.asarray(v, dtype=np.float64), mu.shape[:1])


class Scope:
    """The names an expression may use: both teams' states, the named ``constants`` (each a
    number, e.g. a sub-population's share ``share_blue_fast``; the caller keeps them apart from
    the defines and the reserved names) and the ordered defines."""

    def __init__(
        self, blue_states: Sequence[str], red_states: Sequence[str],
        constants: Mapping[str, float] | None = None,
    ) -> None:  # fmt: skip
        self.blue_states = tuple(blue_states)
        self.red_states = tuple(red_states)
        self.constants: dict[str, np.float64] = {
            k: np.float64(v) for k, v in (constants or {}).items()
        }
        self.defines: dict[str, Expression] = {}
        self._later: set[str] = set()

    def declare(self, names: Iterable[str]) -> None:
        """Announce all define names first, so using a later one gets a precise message."""
        self._later = set(names)

    def define(self, name: str, source: str | float) -> Expression:
        """Compile ``name: source``; it may use the defines made before it."""
        if name in RESERVED:
            raise ExpressionError(f"'{name}' is a reserved name and cannot be defined")
        if name in self.constants:
            raise ExpressionError(f"'{name}' is a named constant and cannot be defined")
        expr = self.compile(source, _defining=name)
        self.defines[name] = expr
        self._later.discard(name)
        return expr

    def compile(self, source: str | float, _defining: str | None = None) -> Expression:
        """Compile an expression string, or a bare number (a constant)."""
        if isinstance(source, bool) or not isinstance(source, int | float | str):
            raise ExpressionError(f"expected a number or an expression string, got {source!r}")
        if not isinstance(source, str):
            c = np.float64(source)
            return Expression(
                repr(source), lambda mu, nu, t, rho, d: c, frozenset(), frozenset(),
                tree=ast.Constant(value=float(c)),
            )  # fmt: skip
        text = source.strip()
        try:
            tree = ast.parse(text, mode="eval")
        except SyntaxError as e:
            raise ExpressionError(f"expression {quote(source)}: syntax error: {e.msg}") from None
        except (ValueError, RecursionError, MemoryError):
            raise ExpressionError(f"expression {quote(source)}: cannot be parsed") from None
        builder = _Builder(self, source, _defining)
        try:
            node, uses, needs = builder.build(tree.body)
        except RecursionError:
            raise ExpressionError(f"expression {quote(source)}: nested too deeply") from None
        return Expression(
            source, node, uses, needs, frozenset(builder.reads), frozenset(builder.constants),
            frozenset(builder.written), tree.body,
        )  # fmt: skip

    def evaluate(
        self, expr: Expression, mu: FloatArray, nu: FloatArray, t: int, rho: float
    ) -> FloatArray:
        """``expr`` at ``mu: (B, X)``, ``nu: (B, Y)`` -> ``(B,)``, evaluating its defines first."""
        return expr(mu, nu, t, rho, self.evaluate_defines(expr.defines, mu, nu, t, rho))

    def evaluate_defines(
        self, needs: Iterable[str], mu: FloatArray, nu: FloatArray, t: int, rho: float
    ) -> dict[str, Value]:
        """The defines in ``needs``, each evaluated once, in file order (``(B,)`` or scalar)."""
        wanted = set(needs)
        values: dict[str, Value] = {}
        with np.errstate(all="ignore"):
            for name, expr in self.defines.items():
                if name in wanted:
                    values[name] = expr.node(mu, nu, t, rho, values)
        return values

    def with_ops(self, ops: Ops) -> OpsScope:
        """This scope's expressions rebuilt over ``ops`` (its defines once, now): see
        :class:`OpsScope`. The scope's defines must be complete (as after compiling a game)."""
        return OpsScope(self, ops)


class OpsScope:
    """A :class:`Scope`'s compiled expressions over another backend's :class:`Ops`: the same
    parsed trees walked again by the same builder (so the same whitelist and the same
    semantics), each closure calling ``ops``. Built from :meth:`Scope.with_ops`; the defines are
    rebuilt once, other expressions on first use (:meth:`node`, cached).

    With :data:`NUMPY_OPS` it gives the same bits as the :class:`Scope`. Over a tracing backend
    (JAX) the nodes are pure functions of ``mu``, ``nu`` (traced), ``t`` and ``rho`` (Python
    numbers, static)."""

    def __init__(self, scope: Scope, ops: Ops) -> None:
        self.scope, self.ops = scope, ops
        self._nodes: dict[int, tuple[Expression, Node]] = {}
        self.defines: dict[str, Node] = {n: self.node(e) for n, e in scope.defines.items()}

    def node(self, expr: Expression) -> Node:
        """``expr``'s closure over this backend (``(mu, nu, t, rho, defines) -> value``)."""
        hit = self._nodes.get(id(expr))
        if hit is not None and hit[0] is expr:
            return hit[1]
        if expr.tree is None:
            raise ValueError(f"expression {quote(expr.source)} keeps no parsed tree to rebuild")
        node, _, _ = _Builder(self.scope, expr.source, None, self.ops).build(expr.tree)
        self._nodes[id(expr)] = (expr, node)
        return node

    def evaluate_defines(
        self, needs: Iterable[str], mu: Value, nu: Value, t: int, rho: float
    ) -> dict[str, Value]:
        """The defines in ``needs``, each evaluated once, in file order (``(B,)`` or scalar)."""
        wanted = set(needs)
        values: dict[str, Value] = {}
        with np.errstate(all="ignore"):
            for name, node in self.defines.items():
                if name in wanted:
                    values[name] = node(mu, nu, t, rho, values)
        return values

    def evaluate(
        self, expr: Expression, mu: Value, nu: Value, t: int, rho: float,
        values: dict[str, Value] | None = None,
    ) -> Value:  # fmt: skip
        """``expr`` at ``mu: (B, X)``, ``nu: (B, Y)`` -> ``(B,)`` float64 of the backend;
        ``values``: its defines already evaluated (else they are, first)."""
        if values is None:
            values = self.evaluate_defines(expr.defines, mu, nu, t, rho)
        with np.errstate(all="ignore"):
            v = self.node(expr)(mu, nu, t, rho, values)
        return self.ops.batch(v, mu.shape[0])


class _Builder:
    """Turns one parsed expression into a closure, collecting what it depends on."""

    def __init__(
        self, scope: Scope, source: str, defining: str | None, ops: Ops = NUMPY_OPS
    ) -> None:
        self.scope, self.source, self.defining, self.ops = scope, source, defining, ops
        self.uses: set[str] = set()
        self.needs: set[str] = set()
        self.reads: set[tuple[str, int]] = set()
        self.constants: set[str] = set()
        self.written: set[str] = set()

    def build(self, tree: ast.expr) -> tuple[Node, frozenset[str], frozenset[str]]:
        node = self.visit(tree)
        return node, frozenset(self.uses), frozenset(self.needs)

    def fail(self, what: str) -> ExpressionError:
        return ExpressionError(f"expression {quote(self.source)}: {what}")

    def visit(self, n: ast.expr) -> Node:
        if isinstance(n, ast.Constant):
            return self._constant(n)
        if isinstance(n, ast.Name):
            return self._name(n.id)
        if isinstance(n, ast.Subscript):
            return self._subscript(n)
        if isinstance(n, ast.BinOp) and type(n.op) in _BINARY:
            fn: Callable[[Value, Value], Value] = getattr(self.ops, _BINARY[type(n.op)])
            left, right = self.visit(n.left), self.visit(n.right)
            return lambda mu, nu, t, rho, d: fn(left(mu, nu, t, rho, d), right(mu, nu, t, rho, d))
        if isinstance(n, ast.UnaryOp) and isinstance(n.op, ast.USub | ast.UAdd):
            inner = self.visit(n.operand)
            if isinstance(n.op, ast.UAdd):
                return inner
            negative = self.ops.negative
            return lambda mu, nu, t, rho, d: negative(inner(mu, nu, t, rho, d))
        if isinstance(n, ast.Compare):
            return self._compare(n)
        if isinstance(n, ast.Call):
            return self._call(n)
        if isinstance(n, ast.BinOp | ast.UnaryOp):
            op = type(n.op).__name__
            raise self.fail(f"the operator {op} is not allowed (use + - * / ** and comparisons)")
        raise self.fail(_REFUSED.get(type(n), f"{type(n).__name__} is not allowed"))

    def _constant(self, n: ast.Constant) -> Node:
        v = n.value
        if isinstance(v, str):
            raise self.fail(f"strings are not allowed ({v!r})")
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.fail(f"{v!r} is not allowed (only real numbers)")
        try:
            c = np.float64(float(v))
        except OverflowError:
            raise self.fail("a number is too large") from None
        return lambda mu, nu, t, rho, d: c

    def _name(self, name: str) -> Node:
        if name in CONSTANTS:
            c = CONSTANTS[name]
            return lambda mu, nu, t, rho, d: c
        if name == "rho":
            self.written.add(name)
            return lambda mu, nu, t, rho, d: np.float64(rho)
        if name == "t":
            self.uses.add("t")
            self.written.add(name)
            return lambda mu, nu, t, rho, d: np.float64(t)
        if name in self.scope.constants:
            k = self.scope.constants[name]
            self.constants.add(name)
            self.written.add(name)
            return lambda mu, nu, t, rho, d: k
        if name in self.scope.defines:
            dep = self.scope.defines[name]
            self.uses |= dep.uses
            self.needs |= {name, *dep.defines}
            self.reads |= dep.reads
            self.constants |= dep.constants
            self.written.add(name)
            return lambda mu, nu, t, rho, d: d[name]
        if name in ("mu", "nu"):
            eg = f"{name}[{self._eg(name)}]"
            raise self.fail(f"{name} must be indexed by a state name, e.g. {eg}")
        if name == self.defining:
            raise self.fail(f"define '{name}' uses itself")
        if name in self.scope._later:
            raise self.fail(f"'{name}' is defined later; a define may only use earlier ones")
        if name in FUNCTIONS:
            raise self.fail(f"'{name}' is a function; call it: {name}(...)")
        known = ", ".join(["rho", "t", "pi", "e", *self.scope.constants, *self.scope.defines])
        raise self.fail(f"unknown name '{name}' (names: {known}; mean fields: mu[...], nu[...])")

    def _eg(self, team: str) -> str:
        states = self.scope.blue_states if team == "mu" else self.scope.red_states
        return states[0] if states else "state"

    def _subscript(self, n: ast.Subscript) -> Node:
        if not (isinstance(n.value, ast.Name) and n.value.id in ("mu", "nu")):
            raise self.fail("indexing is only allowed as mu[<Blue state>] or nu[<Red state>]")
        team, key = n.value.id, n.slice
        states = self.scope.blue_states if team == "mu" else self.scope.red_states
        label = "Blue" if team == "mu" else "Red"
        if isinstance(key, ast.Constant) and isinstance(key.value, str):
            raise self.fail(f"write the state name without quotes: {team}[{key.value}]")
        if not isinstance(key, ast.Name):
            eg = f"{team}[{self._eg(team)}]"
            raise self.fail(f"{team}[...] takes a {label} state name, e.g. {eg}")
        if key.id not in states:
            raise self.fail(
                f"'{key.id}' in {team}[{key.id}] is not a {label} state ({', '.join(states)})"
            )
        i = states.index(key.id)
        self.uses.add(team)
        self.reads.add((team, i))
        if team == "mu":
            return lambda mu, nu, t, rho, d: mu[:, i]
        return lambda mu, nu, t, rho, d: nu[:, i]

    def _compare(self, n: ast.Compare) -> Node:
        bad = [op for op in n.ops if type(op) not in _COMPARE]
        if bad:
            raise self.fail(f"the comparison {type(bad[0]).__name__} is not allowed")
        parts = [self.visit(x) for x in (n.left, *n.comparators)]
        cmps = [_COMPARE[type(op)] for op in n.ops]
        multiply, asfloat = self.ops.multiply, self.ops.asfloat

        def compare(
            mu: FloatArray, nu: FloatArray, t: int, rho: float, d: dict[str, Value]
        ) -> Value:
            vals = [p(mu, nu, t, rho, d) for p in parts]
            out: Value = np.float64(1.0)
            for op, a, b in zip(cmps, vals[:-1], vals[1:], strict=True):
                out = multiply(out, asfloat(op(a, b)))
            return out

        return compare

    def _call(self, n: ast.Call) -> Node:
        if not isinstance(n.func, ast.Name):
            self.visit(n.func)  # refuses what is being called (attribute, lambda, ...)
            raise self.fail("only the listed functions may be called")
        if n.func.id not in FUNCTIONS:
            raise self.fail(
                f"calling '{n.func.id}' is not allowed (functions: {', '.join(FUNCTIONS)})"
            )
        name = n.func.id
        if n.keywords:
            raise self.fail(f"keyword arguments are not allowed in {name}(...)")
        args = [self.visit(a) for a in n.args]
        want = {"clip": 3, "where": 3, **dict.fromkeys(_UNARY_FN, 1)}.get(name)
        if want is not None and len(args) != want:
            raise self.fail(f"{name}() takes {want} argument{'s' * (want > 1)}, not {len(args)}")
        if name in ("min", "max"):
            if len(args) < 2:
                raise self.fail(f"{name}() takes two or more arguments")
            return _reduce(self.ops.minimum if name == "min" else self.ops.maximum, args)
        if name in _UNARY_FN:
            fn: Callable[[Value], Value] = getattr(self.ops, name)
            (a,) = args
            return lambda mu, nu, t, rho, d: fn(a(mu, nu, t, rho, d))
        a, b, c = args
        ops = self.ops
        if name == "clip":
            return lambda mu, nu, t, rho, d: ops.minimum(
                ops.maximum(a(mu, nu, t, rho, d), b(mu, nu, t, rho, d)), c(mu, nu, t, rho, d)
            )
        return lambda mu, nu, t, rho, d: ops.where(
            ops.asfloat(a(mu, nu, t, rho, d)) != 0, b(mu, nu, t, rho, d), c(mu, nu, t, rho, d)
        )


def quote(source: str, limit: int = 120) -> str:
    """The expression in double quotes (single if it holds double quotes), cut after ``limit``;
    control characters are escaped (``\\n``) so that a problem stays one line."""
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in source)
    text = text if len(text) <= limit else text[:limit] + "..."
    return f"'{text}'" if '"' in text and "'" not in text else f'"{text}"'


def _reduce(fn: Callable[[Value, Value], Value], args: list[Node]) -> Node:
    def node(mu: FloatArray, nu: FloatArray, t: int, rho: float, d: dict[str, Value]) -> Value:
        return functools.reduce(fn, (a(mu, nu, t, rho, d) for a in args))

    return node
