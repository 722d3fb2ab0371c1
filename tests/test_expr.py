"""Safe expression compiler (swarm.model.expr) and leader profiles (swarm.model.profile)."""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from swarm.model.expr import MAX_DEPTH, MAX_LENGTH, Expr, ExprError, compile_expr
from swarm.model.profile import LeaderProfile

T = frozenset({"t"})
TV = frozenset({"t", "v"})


@pytest.mark.parametrize(
    ("text", "t", "expected"),
    [
        ("1", 0.0, 1.0),
        ("t", 2.5, 2.5),
        ("-t", 2.5, -2.5),
        ("+t", 2.5, 2.5),
        ("2*t + 1", 3.0, 7.0),
        ("t / 4", 1.0, 0.25),
        ("2**3", 0.0, 8.0),
        ("-2**2", 0.0, -4.0),  # ** binds tighter than unary minus, as in Python
        ("2**-1", 0.0, 0.5),
        ("2**3**2", 0.0, 512.0),  # right-associative
        ("7 % 3", 0.0, 1.0),
        ("-7 % 3", 0.0, 2.0),  # sign of the divisor, as in Python
        ("pi", 0.0, math.pi),
        ("e", 0.0, math.e),
        ("sin(pi/2)", 0.0, 1.0),
        ("cos(0)", 0.0, 1.0),
        ("tan(pi/4)", 0.0, 1.0),
        ("exp(1)", 0.0, math.e),
        ("sqrt(16)", 0.0, 4.0),
        ("abs(-3)", 0.0, 3.0),
        ("min(t, 2)", 5.0, 2.0),
        ("max(t, 2)", 5.0, 5.0),
        ("min(3, 1, 2)", 0.0, 1.0),
        ("max(3, 1, 2, 7)", 0.0, 7.0),
        ("sin(0.5*min(t, pi))", 1.0, math.sin(0.5)),
        ("1 + 0.5*cos(0.5*t)", 2.0, 1 + 0.5 * math.cos(1.0)),
        ("1e-3 * t", 2.0, 2e-3),
    ],
)
def test_values(text: str, t: float, expected: float) -> None:
    got = compile_expr(text, T)(t=t)
    assert type(got) is float
    assert got == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_expr_attributes_and_extra_values() -> None:
    e = compile_expr("v/3", TV)
    assert isinstance(e, Expr) and e.text == "v/3"
    assert e(t=0.0, v=3.0, unused=1.0) == 1.0  # extra keywords are ignored
    with pytest.raises(TypeError, match="v"):
        e(t=0.0)


def test_arrays_elementwise() -> None:
    t = np.linspace(0.0, 10.0, 101)
    e = compile_expr("sin(0.5*min(t, pi)) + max(t, 3, 2*t - 10)", T)
    out = e(t=t)
    assert isinstance(out, np.ndarray) and out.shape == t.shape
    want = np.sin(0.5 * np.minimum(t, np.pi)) + np.maximum(np.maximum(t, 3), 2 * t - 10)
    np.testing.assert_allclose(out, want, rtol=1e-14)
    assert compile_expr("2", T)(t=t) == 2.0  # a constant stays scalar; profiles broadcast it


def test_ieee_semantics_instead_of_exceptions() -> None:
    assert compile_expr("1/t", T)(t=0.0) == math.inf
    assert math.isnan(compile_expr("sqrt(t)", T)(t=-1.0))
    assert math.isnan(compile_expr("t % 0", T)(t=1.0))


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("__import__('os')", "name '__import__' is not allowed"),
        ("os", "name 'os' is not allowed (allowed: t, pi, e, sin"),
        ("os.system('ls')", "attribute access is not allowed"),
        ("().__class__", "attribute access is not allowed"),
        ("t.real", "attribute access is not allowed"),
        ("(1).__class__.__bases__[0].__subclasses__()", "not allowed"),
        ("t[0]", "subscript is not allowed"),
        ("lambda: 1", "lambda is not allowed"),
        ("t < 1", "comparison is not allowed"),
        ("t and 1", "boolean operator 'and' is not allowed"),
        ("1 if t else 2", "conditional expression is not allowed"),
        ("not t", "unary operator 'not' is not allowed"),
        ("~1", "unary operator '~' is not allowed"),
        ("t // 2", "operator '//' is not allowed"),
        ("t @ t", "operator '@' is not allowed"),
        ("1 << 2", "operator '<<' is not allowed"),
        ("'abc'", "string constant is not allowed"),
        ("b'abc'", "string constant is not allowed"),
        ("f'{t}'", "f-string is not allowed"),
        ("True", "constant True is not allowed"),
        ("None", "constant None is not allowed"),
        ("1j", "constant 1j is not allowed"),
        ("1e999", "not finite"),
        ("9" * 400, "too large"),
        ("(1, 2)", "tuple is not allowed"),
        ("[t]", "list is not allowed"),
        ("{1: 2}", "dict is not allowed"),
        ("[x for x in t]", "comprehension is not allowed"),
        ("(x := 1)", "assignment expression is not allowed"),
        ("sin(x=1)", "keyword arguments are not allowed in sin"),
        ("max(*t)", "starred arguments are not allowed"),
        ("sin(1, 2)", "sin() takes exactly 1 argument, got 2"),
        ("sin()", "sin() takes exactly 1 argument, got 0"),
        ("min(1)", "min() takes at least 2 arguments, got 1"),
        ("max()", "max() takes at least 2 arguments, got 0"),
        ("t(1)", "'t' is not a function"),
        ("pi(1)", "'pi' is not a function"),
        ("sin", "'sin' is a function"),
        ("eval('1')", "name 'eval' is not allowed"),
        ("log(t)", "name 'log' is not allowed"),
        ("v", "name 'v' is not allowed"),  # v is not in the names here
        ("sin(", "invalid expression"),
        ("1 +", "invalid expression"),
        ("t = 1", "invalid expression"),
        ("import os", "invalid expression"),
        ("", "expression is empty"),
        ("   ", "expression is empty"),
        ("1\x00", "invalid expression"),
    ],
)
def test_rejected(text: str, fragment: str) -> None:
    with pytest.raises(ExprError) as info:
        compile_expr(text, T)
    message = str(info.value)
    assert fragment in message
    assert "\n" not in message
    assert isinstance(info.value, ValueError)


def test_rejects_long_and_deep_input() -> None:
    with pytest.raises(ExprError, match="too long"):
        compile_expr("1+" * MAX_LENGTH + "1", T)
    with pytest.raises(ExprError, match="nested too deeply"):
        compile_expr("-" * (MAX_DEPTH + 1) + "t", T)
    with pytest.raises(ExprError):
        compile_expr("(" * 300 + "t" + ")" * 300, T)
    with pytest.raises(ExprError, match="nested too deeply"):
        compile_expr("sin(" * 60 + "t" + ")" * 60, T)
    compile_expr("-" * (MAX_DEPTH - 1) + "t", T)  # just inside the limit


def test_hostile_power_is_fast_and_clean() -> None:
    start = time.monotonic()
    e = compile_expr("2**2**2**99", T)
    assert e(t=0.0) == math.inf  # float arithmetic: overflows to inf instead of hanging
    with pytest.raises(ExprError, match="not finite"):
        LeaderProfile("2**2**2**99")(0.0)
    with pytest.raises(ExprError, match="not finite"):
        LeaderProfile("1", "9**9**9**9")(0.0)
    assert time.monotonic() - start < 1.0


def test_names_must_not_shadow_builtins() -> None:
    with pytest.raises(ValueError):
        compile_expr("1", frozenset({"pi"}))
    with pytest.raises(ValueError):
        compile_expr("1", frozenset({"sin"}))


def test_source_never_uses_eval_or_exec() -> None:
    root = Path(__file__).resolve().parents[1] / "swarm"
    for path in root.rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        assert not re.search(r"\b(eval|exec)\(", text), f"{path} calls eval/exec"


# ---- property: random arithmetic against an independent reference ----------------------

_BIN = ["+", "-", "*", "/", "**", "%"]
_F1 = {"sin": math.sin, "cos": math.cos, "tan": math.tan, "exp": math.exp, "sqrt": math.sqrt,
       "abs": abs}


class _Skip(Exception):
    pass


def _leaf() -> st.SearchStrategy:
    return st.one_of(
        st.integers(0, 9).map(lambda n: ("num", str(n), float(n))),
        st.floats(-10, 10, allow_nan=False).map(lambda x: ("num", repr(abs(x)), abs(x))),
        st.sampled_from([("var", "t", None), ("const", "pi", math.pi), ("const", "e", math.e)]),
    )


def _extend(children: st.SearchStrategy) -> st.SearchStrategy:
    return st.one_of(
        st.tuples(st.just("neg"), children),
        st.tuples(st.just("bin"), st.sampled_from(_BIN), children, children),
        st.tuples(st.just("f1"), st.sampled_from(sorted(_F1)), children),
        st.tuples(st.just("mm"), st.sampled_from(["min", "max"]),
                  st.lists(children, min_size=2, max_size=3)),
    )


trees = st.recursive(_leaf(), _extend, max_leaves=12)


def _render(node: tuple) -> str:
    kind = node[0]
    if kind in ("num", "var", "const"):
        return node[1]
    if kind == "neg":
        return f"(-{_render(node[1])})"
    if kind == "bin":
        return f"({_render(node[2])} {node[1]} {_render(node[3])})"
    if kind == "f1":
        return f"{node[1]}({_render(node[2])})"
    return f"{node[1]}({', '.join(_render(c) for c in node[2])})"


def _reference(node: tuple, t: float) -> float:
    """Plain Python float arithmetic; skip anything Python would raise on or that grows huge."""
    kind = node[0]
    try:
        if kind == "num" or kind == "const":
            out = node[2]
        elif kind == "var":
            out = t
        elif kind == "neg":
            out = -_reference(node[1], t)
        elif kind == "bin":
            a, b = _reference(node[2], t), _reference(node[3], t)
            ops = {"+": lambda: a + b, "-": lambda: a - b, "*": lambda: a * b,
                   "/": lambda: a / b, "**": lambda: a**b, "%": lambda: a % b}
            out = ops[node[1]]()
        elif kind == "f1":
            out = _F1[node[1]](_reference(node[2], t))
        else:
            args = [_reference(c, t) for c in node[2]]
            out = min(args) if node[1] == "min" else max(args)
    except (ArithmeticError, ValueError):
        raise _Skip from None
    if not isinstance(out, float) and not isinstance(out, int) or abs(out) > 1e6:
        raise _Skip  # complex results, or magnitudes where rounding differences dominate
    return float(out)


@settings(max_examples=300, deadline=None)
@given(tree=trees, t=st.floats(-5, 5, allow_nan=False))
def test_random_expressions_match_python(tree: tuple, t: float) -> None:
    try:
        want = _reference(tree, t)
    except _Skip:
        assume(False)
    got = compile_expr(_render(tree), T)(t=t)
    assert got == pytest.approx(want, rel=1e-7, abs=1e-7)


@settings(max_examples=150, deadline=None)
@given(tree=trees, ts=st.lists(st.floats(-5, 5, allow_nan=False), min_size=1, max_size=8))
def test_arrays_match_scalars(tree: tuple, ts: list[float]) -> None:
    e = compile_expr(_render(tree), T)
    arr = np.broadcast_to(e(t=np.array(ts)), (len(ts),))
    scalars = np.array([e(t=x) for x in ts])
    np.testing.assert_allclose(arr, scalars, rtol=1e-12, atol=1e-300, equal_nan=True)


# ---- LeaderProfile ------------------------------------------------------------------------

def test_profile_scalar_and_arrays() -> None:
    p = LeaderProfile("sin(0.5*min(t, pi))", "v/3")
    v, w = p(1.0)
    assert type(v) is float and type(w) is float
    assert v == pytest.approx(math.sin(0.5)) and w == pytest.approx(math.sin(0.5) / 3)
    t = np.linspace(0, 10, 11)
    va, wa = p.arrays(t)
    assert va.shape == wa.shape == t.shape
    np.testing.assert_allclose(va, np.sin(0.5 * np.minimum(t, np.pi)))
    np.testing.assert_allclose(wa, va / 3)
    for k, tk in enumerate(t):
        assert p(tk) == pytest.approx((va[k], wa[k]), rel=1e-14)
    assert p.v_text == "sin(0.5*min(t, pi))" and p.omega_text == "v/3"


def test_profile_constants_broadcast_and_default_omega() -> None:
    p = LeaderProfile("1")
    v, w = p.arrays(np.zeros(4))
    np.testing.assert_array_equal(v, np.ones(4))
    np.testing.assert_array_equal(w, np.zeros(4))
    assert p(3.0) == (1.0, 0.0)


def test_profile_errors_name_the_expression() -> None:
    with pytest.raises(ExprError) as info:
        LeaderProfile("t", "os")
    assert info.value.key == "omega" and "name 'os'" in str(info.value)
    with pytest.raises(ExprError) as info:
        LeaderProfile("v", "0")  # v may not use itself
    assert info.value.key == "v"
    with pytest.raises(ExprError, match=r"v = '1/t' is not finite at t = 0") as info:
        LeaderProfile("1/t")(0.0)
    assert info.value.key == "v"
    with pytest.raises(ExprError, match=r"omega = 'sqrt\(t - 2\)' is not finite at t = 1"):
        LeaderProfile("1", "sqrt(t - 2)").arrays(np.array([3.0, 1.0]))
