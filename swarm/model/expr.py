"""Safe arithmetic expressions for leader velocity profiles.

An expression such as ``"sin(0.5*min(t, pi))"`` is parsed with :func:`ast.parse` and compiled
into a tree of Python closures over a small whitelist; nothing is ever handed to the Python
interpreter to run. Allowed:

- numeric literals (int or float; not bool, complex or strings);
- the caller's variable names, plus the constants ``pi`` and ``e``;
- unary ``+ -`` and binary ``+ - * / ** %``;
- calls, positional arguments only, to ``sin cos tan exp sqrt abs`` (one argument) and
  ``min max`` (two or more, elementwise).

Arithmetic follows IEEE/numpy semantics (``1/0`` is ``inf``, ``sqrt(-1)`` is ``nan``), so the
same expression works on floats and on numpy arrays; callers that need finite values check for
them (see :class:`swarm.model.profile.LeaderProfile`). Everything else raises :class:`ExprError`
with a one-line message naming the offending construct.
"""

from __future__ import annotations

import ast
import functools
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = [
    "ALLOWED_FUNCTIONS",
    "CONSTANTS",
    "MAX_DEPTH",
    "MAX_LENGTH",
    "Expr",
    "ExprError",
    "compile_expr",
]

MAX_LENGTH = 1000
"""Longest accepted expression text, characters."""
MAX_DEPTH = 40
"""Deepest accepted expression tree (nesting of operators and calls)."""

CONSTANTS: dict[str, float] = {"pi": float(np.pi), "e": float(np.e)}


def _min(*args: Any) -> Any:
    return functools.reduce(np.minimum, args)


def _max(*args: Any) -> Any:
    return functools.reduce(np.maximum, args)


# name -> (implementation, minimum arity, maximum arity or None for unbounded)
_FUNCTIONS: dict[str, tuple[Callable[..., Any], int, int | None]] = {
    "sin": (np.sin, 1, 1),
    "cos": (np.cos, 1, 1),
    "tan": (np.tan, 1, 1),
    "exp": (np.exp, 1, 1),
    "sqrt": (np.sqrt, 1, 1),
    "abs": (np.abs, 1, 1),
    "min": (_min, 2, None),
    "max": (_max, 2, None),
}
ALLOWED_FUNCTIONS: tuple[str, ...] = tuple(_FUNCTIONS)

_BINOPS: dict[type, tuple[str, Callable[[Any, Any], Any]]] = {
    ast.Add: ("+", np.add),
    ast.Sub: ("-", np.subtract),
    ast.Mult: ("*", np.multiply),
    ast.Div: ("/", np.true_divide),
    ast.Pow: ("**", np.power),
    ast.Mod: ("%", np.mod),
}
_OTHER_BINOPS = {
    ast.FloorDiv: "//",
    ast.MatMult: "@",
    ast.LShift: "<<",
    ast.RShift: ">>",
    ast.BitOr: "|",
    ast.BitXor: "^",
    ast.BitAnd: "&",
}
_UNARY_NAMES = {ast.Not: "not", ast.Invert: "~"}
_NODE_NAMES = {
    "Attribute": "attribute access",
    "Subscript": "subscript",
    "Lambda": "lambda",
    "Compare": "comparison",
    "BoolOp": "boolean operator",
    "IfExp": "conditional expression",
    "Tuple": "tuple",
    "List": "list",
    "Dict": "dict",
    "Set": "set",
    "Starred": "starred argument",
    "ListComp": "comprehension",
    "SetComp": "comprehension",
    "DictComp": "comprehension",
    "GeneratorExp": "generator expression",
    "NamedExpr": "assignment expression",
    "JoinedStr": "f-string",
    "FormattedValue": "f-string",
    "Await": "await",
    "Yield": "yield",
    "YieldFrom": "yield",
    "Slice": "slice",
}

Node = Callable[[dict[str, Any]], Any]


class ExprError(ValueError):
    """A rejected or failing expression; ``str()`` is one line.

    ``key`` optionally names which expression of a group failed (e.g. ``"v"`` or ``"omega"`` of
    a leader profile) so that callers can report it; ``None`` when not applicable.
    """

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(" ".join(str(message).split()))
        self.key = key


def _quote(text: str, limit: int = 60) -> str:
    return repr(text if len(text) <= limit else text[: limit - 3] + "...")


class Expr:
    """A compiled expression; call it with keyword values for its variables.

    Attributes
    ----------
    text : str
        The source text.
    names : frozenset[str]
        The variable names it was compiled against (it may use any subset).
    """

    __slots__ = ("_root", "names", "text")

    def __init__(self, text: str, names: frozenset[str], root: Node) -> None:
        self.text = text
        self.names = names
        self._root = root

    def __call__(self, **env: float | np.ndarray) -> float | np.ndarray:
        """Evaluate with numpy semantics; a Python float for scalar inputs, else an ndarray.

        Raises ``TypeError`` when a variable is missing and :class:`ExprError` on an
        arithmetic failure. Extra keyword values are ignored.
        """
        missing = self.names.difference(env)
        if missing:
            raise TypeError(
                f"expression {_quote(self.text)} needs values for {', '.join(sorted(missing))}"
            )
        values = {k: np.asarray(env[k], dtype=float) for k in self.names}
        values = {k: (v[()] if v.ndim == 0 else v) for k, v in values.items()}
        try:
            with np.errstate(all="ignore"):
                out = self._root(values)
        except (ArithmeticError, ValueError) as exc:
            raise ExprError(f"expression {_quote(self.text)} failed: {exc}") from None
        return float(out) if np.ndim(out) == 0 else np.asarray(out, dtype=float)

    def __repr__(self) -> str:
        return f"Expr({self.text!r})"


def compile_expr(text: str, names: frozenset[str]) -> Expr:
    """Compile ``text`` into an :class:`Expr` over the variables ``names``.

    Parameters
    ----------
    text : str
        The expression, at most :data:`MAX_LENGTH` characters.
    names : frozenset[str]
        Variable names it may use, e.g. ``frozenset({"t"})``; they must not shadow ``pi``,
        ``e`` or a function name.

    Raises
    ------
    ExprError
        When the text is not an expression of the allowed language.
    """
    if not isinstance(text, str):
        raise ExprError(f"expression must be a string, got {type(text).__name__}")
    names = frozenset(names)
    clash = names & (set(CONSTANTS) | set(_FUNCTIONS))
    if clash:
        raise ValueError(f"variable names shadow built-ins: {', '.join(sorted(clash))}")
    if len(text) > MAX_LENGTH:
        raise ExprError(f"expression is too long ({len(text)} > {MAX_LENGTH} characters)")
    if not text.strip():
        raise ExprError("expression is empty")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExprError(f"invalid expression {_quote(text)}: {exc.msg}") from None
    except (ValueError, RecursionError, MemoryError) as exc:
        raise ExprError(f"invalid expression {_quote(text)}: {type(exc).__name__}") from None
    return Expr(text, names, _Builder(names).build(tree.body, 1))


class _Builder:
    """Walks an AST over the whitelist and returns a closure tree."""

    def __init__(self, names: frozenset[str]) -> None:
        self.names = names
        allowed = sorted(names) + list(CONSTANTS) + list(_FUNCTIONS)
        self.allowed = ", ".join(allowed)

    def build(self, node: ast.AST, depth: int) -> Node:
        if depth > MAX_DEPTH:
            raise ExprError(f"expression is nested too deeply (max depth {MAX_DEPTH})")
        if isinstance(node, ast.Constant):
            return self._constant(node.value)
        if isinstance(node, ast.Name):
            return self._name(node.id)
        if isinstance(node, ast.UnaryOp):
            return self._unary(node, depth)
        if isinstance(node, ast.BinOp):
            return self._binop(node, depth)
        if isinstance(node, ast.Call):
            return self._call(node, depth)
        kind = type(node).__name__
        if isinstance(node, ast.BoolOp):
            kind = f"boolean operator {'and' if isinstance(node.op, ast.And) else 'or'!r}"
        else:
            kind = _NODE_NAMES.get(kind, kind)
        raise ExprError(f"{kind} is not allowed")

    def _constant(self, value: object) -> Node:
        if isinstance(value, (str, bytes)):
            raise ExprError("string constant is not allowed")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ExprError(f"constant {value!r} is not allowed (numbers only)")
        try:
            number = float(value)
        except OverflowError:
            raise ExprError("numeric constant is too large") from None
        if not np.isfinite(number):
            raise ExprError(f"numeric constant {value!r} is not finite")
        return lambda env: number

    def _name(self, name: str) -> Node:
        if name in self.names:
            return lambda env: env[name]
        if name in CONSTANTS:
            number = CONSTANTS[name]
            return lambda env: number
        if name in _FUNCTIONS:
            raise ExprError(f"{name!r} is a function; call it as {name}(...)")
        raise ExprError(f"name {name!r} is not allowed (allowed: {self.allowed})")

    def _unary(self, node: ast.UnaryOp, depth: int) -> Node:
        operand = self.build(node.operand, depth + 1)
        if isinstance(node.op, ast.USub):
            return lambda env: np.negative(operand(env))
        if isinstance(node.op, ast.UAdd):
            return operand
        raise ExprError(f"unary operator {_UNARY_NAMES.get(type(node.op), '?')!r} is not allowed")

    def _binop(self, node: ast.BinOp, depth: int) -> Node:
        entry = _BINOPS.get(type(node.op))
        if entry is None:
            symbol = _OTHER_BINOPS.get(type(node.op), type(node.op).__name__)
            raise ExprError(f"operator {symbol!r} is not allowed (allowed: + - * / ** %)")
        func = entry[1]
        left = self.build(node.left, depth + 1)
        right = self.build(node.right, depth + 1)
        return lambda env: func(left(env), right(env))

    def _call(self, node: ast.Call, depth: int) -> Node:
        if not isinstance(node.func, ast.Name):
            if isinstance(node.func, ast.Attribute):
                raise ExprError(f"attribute access is not allowed ('.{node.func.attr}')")
            raise ExprError(f"only calls of named functions are allowed ({', '.join(_FUNCTIONS)})")
        name = node.func.id
        if name not in _FUNCTIONS:
            if name in self.names or name in CONSTANTS:
                raise ExprError(f"{name!r} is not a function (functions: {', '.join(_FUNCTIONS)})")
            raise ExprError(f"name {name!r} is not allowed (allowed: {self.allowed})")
        if node.keywords:
            raise ExprError(f"keyword arguments are not allowed in {name}(...)")
        if any(isinstance(a, ast.Starred) for a in node.args):
            raise ExprError(f"starred arguments are not allowed in {name}(...)")
        func, lo, hi = _FUNCTIONS[name]
        count = len(node.args)
        if count < lo or (hi is not None and count > hi):
            want = f"exactly {lo}" if hi == lo else f"at least {lo}"
            raise ExprError(f"{name}() takes {want} argument{'s' if lo > 1 else ''}, got {count}")
        args = [self.build(a, depth + 1) for a in node.args]
        if count == 1:
            arg = args[0]
            return lambda env: func(arg(env))
        return lambda env: func(*[a(env) for a in args])
