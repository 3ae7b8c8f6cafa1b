"""The reference expression parser: values, exact derivatives, and refusal of anything else."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nsf_gcs.formation.expressions import (
    FUNCTIONS,
    ExpressionError,
    parse_expression,
)

# Expressions whose value is compared with the same formula written in Python/numpy.
VALUE_CASES = [
    ("4*t/15", lambda t: 4 * t / 15),
    ("sin(t/15)", lambda t: np.sin(t / 15)),
    ("4*sin(0.5*t)", lambda t: 4 * np.sin(0.5 * t)),
    ("-t^2", lambda t: -(t**2)),
    ("2^-t", lambda t: 2.0**-t),
    ("2^3^2", lambda t: np.full_like(t, 512.0)),  # right-associative
    ("t**3 - 2*t + 1", lambda t: t**3 - 2 * t + 1),
    ("10 - 4 - 3", lambda t: np.full_like(t, 3.0)),  # left-associative
    ("12 / 3 / 2", lambda t: np.full_like(t, 2.0)),
    ("pi/3 + e", lambda t: np.full_like(t, math.pi / 3 + math.e)),
    ("atan2(sin(t), cos(t) + 2)", lambda t: np.arctan2(np.sin(t), np.cos(t) + 2)),
    ("min(t, 2) + max(t, 3)", lambda t: np.minimum(t, 2) + np.maximum(t, 3)),
    ("abs(t - 1) * exp(-t)", lambda t: np.abs(t - 1) * np.exp(-t)),
    ("sqrt(1 + t^2) * log(2 + t)", lambda t: np.sqrt(1 + t**2) * np.log(2 + t)),
    ("tanh(t - 3) / cosh(t/5)", lambda t: np.tanh(t - 3) / np.cosh(t / 5)),
    ("tan(t/10) + atan(t) + sinh(t/4)", lambda t: np.tan(t / 10) + np.arctan(t) + np.sinh(t / 4)),
    ("asin(t/20) + acos(t/30)", lambda t: np.arcsin(t / 20) + np.arccos(t / 30)),
    ("t^t", lambda t: t**t),
    ("(1 + t)^(t/4)", lambda t: (1 + t) ** (t / 4)),
    ("3 / (1 + t^2)", lambda t: 3 / (1 + t**2)),
    ("-(2 - t) * +t", lambda t: -(2 - t) * t),
    (".5e1 * t", lambda t: 5.0 * t),
]

# t in (0.1, 10): inside every domain above (t^t, log, asin(t/20) ...).
RNG_T = np.random.default_rng(1234).uniform(0.1, 10.0, size=200)


@pytest.mark.parametrize(("text", "reference"), VALUE_CASES)
def test_value_matches_numpy(text: str, reference: object) -> None:
    expr = parse_expression(text)
    assert callable(reference)
    np.testing.assert_allclose(expr(RNG_T), reference(RNG_T), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(("text", "reference"), VALUE_CASES)
def test_derivative_matches_central_differences(text: str, reference: object) -> None:
    expr = parse_expression(text)
    derivative = expr.derivative()
    h = 1e-5
    numeric = (expr(RNG_T + h) - expr(RNG_T - h)) / (2 * h)
    # min/max/abs have kinks; keep the samples away from them.
    away = (np.abs(RNG_T - 1) > 1e-3) & (np.abs(RNG_T - 2) > 1e-3) & (np.abs(RNG_T - 3) > 1e-3)
    np.testing.assert_allclose(derivative(RNG_T)[away], numeric[away], rtol=1e-6, atol=1e-6)


def test_second_derivative_is_exact() -> None:
    expr = parse_expression("4*sin(0.5*t)")
    second = expr.derivative().derivative()
    np.testing.assert_allclose(second(RNG_T), -np.sin(0.5 * RNG_T), rtol=1e-12)


def test_every_function_has_a_derivative_rule() -> None:
    for name, (arity, _) in FUNCTIONS.items():
        args = ", ".join(["(t/7 + 0.3)"] + ["(0.5 + t/11)"] * (arity - 1))
        expr = parse_expression(f"{name}({args})")
        t = np.array([0.9, 1.7, 2.9])
        h = 1e-6
        numeric = (expr(t + h) - expr(t - h)) / (2 * h)
        analytic = expr.derivative()(t)
        np.testing.assert_allclose(analytic, numeric, rtol=1e-5, atol=1e-7, err_msg=name)


def test_constants_and_simplification() -> None:
    assert parse_expression("pi/3").is_constant
    assert float(parse_expression("pi/3")(0.0)) == pytest.approx(math.pi / 3)
    assert str(parse_expression("3.5").derivative()) == "0"
    assert str(parse_expression("4*t/15").derivative()) == repr(4 / 15)
    assert str(parse_expression("2*t + 0*sin(t)")) == "2 * t"
    assert str(parse_expression("--t")) == "t"
    assert not parse_expression("t - t*1").is_constant  # no algebra beyond trivial rules


def test_printed_form_parses_back_to_the_same_function() -> None:
    for text, _ in VALUE_CASES:
        expr = parse_expression(text)
        for candidate in (expr, expr.derivative()):
            again = parse_expression(str(candidate))
            np.testing.assert_allclose(again(RNG_T), candidate(RNG_T), rtol=1e-12, err_msg=text)


def test_vectorised_shapes_and_scalars() -> None:
    expr = parse_expression("t^2")
    assert expr(3.0).shape == ()
    assert float(expr(3.0)) == 9.0
    assert expr(np.zeros((4, 2))).shape == (4, 2)
    assert parse_expression(2.5)(np.arange(3)).tolist() == [2.5, 2.5, 2.5]
    assert parse_expression("1")(np.arange(3)).shape == (3,)


def test_out_of_domain_gives_nan_not_an_exception() -> None:
    values = parse_expression("log(t)")(np.array([-1.0, 1.0]))
    assert math.isnan(values[0])
    assert values[1] == 0.0


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ('__import__("os").system("true")', "unknown name '__import__'"),
        ("t.__class__", "unexpected character '.'"),
        ("os.system", "unknown name 'os'"),
        ("lambda: 1", "unknown name 'lambda'"),
        ("eval(t)", "unknown name 'eval'"),
        ("foo(t)", "unknown name 'foo'"),
        ("x + 1", "unknown name 'x'"),
        ("2t", "write multiplication explicitly"),
        ("sin t", "needs '('"),
        ("sin(t, 2)", "takes 1 argument(s), got 2"),
        ("atan2(t)", "takes 2 argument(s), got 1"),
        ("(t + 1", "expected ')'"),
        ("t +", "found end of expression"),
        ("t @ 2", "unexpected character '@' at position 3"),
        ("1e999", "too large"),
        ("", "empty"),
        ("   ", "empty"),
        ("(" * 200 + "t" + ")" * 200, "nesting deeper"),
        ("-" * 500 + "t", "nesting deeper"),
        ("t" + " + t" * 1000, "longer than"),
    ],
)
def test_bad_expressions_are_refused_with_a_clear_message(text: str, fragment: str) -> None:
    with pytest.raises(ExpressionError) as info:
        parse_expression(text)
    assert fragment in str(info.value)
    if text.strip() and len(text) < 100:
        assert repr(text) in str(info.value)  # the message names the expression


def test_position_is_one_based_and_points_at_the_culprit() -> None:
    with pytest.raises(ExpressionError, match=r"unknown name 'cosx'.* at position 5$"):
        parse_expression("1 + cosx(t)")


@pytest.mark.parametrize("value", [True, None, [1, 2], float("nan"), float("inf")])
def test_non_numbers_are_refused(value: object) -> None:
    with pytest.raises(ExpressionError):
        parse_expression(value)  # type: ignore[arg-type]
