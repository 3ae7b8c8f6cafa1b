"""Safe expressions of time ``t`` for formation references, with exact derivatives.

Mission files give reference variables as text such as ``"4*sin(0.5*t)"``. This module parses
that text into a small AST of its own (never ``eval``: only the grammar below is accepted, so a
name like ``__import__`` is just an unknown name), evaluates it vectorised over numpy arrays of
``t`` (seconds) and differentiates it symbolically with trivial simplification.

Grammar (usual precedence; ``^`` and ``**`` are the same right-associative power and bind
tighter than unary minus, so ``-t^2 == -(t^2)``)::

    expr   := term (('+' | '-') term)*
    term   := unary (('*' | '/') unary)*
    unary  := ('-' | '+') unary | power
    power  := atom (('^' | '**') unary)?
    atom   := NUMBER | 't' | 'pi' | 'e' | NAME '(' expr (',' expr)* ')' | '(' expr ')'

Functions: see ``FUNCTIONS`` (sin cos tan asin acos atan sinh cosh tanh exp log sqrt abs sign,
atan2(y, x), min(a, b), max(a, b)). Pure computation: no I/O, no global mutable state.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nsf_gcs.formation.errors import FormationError

__all__ = [
    "FUNCTIONS",
    "MAX_EXPRESSION_LENGTH",
    "Expression",
    "ExpressionError",
    "parse_expression",
]

MAX_EXPRESSION_LENGTH: Final = 2000
# Why a depth limit: the parser is recursive; a hostile "((((...))))" must give a clear error,
# not a RecursionError.
_MAX_DEPTH: Final = 60

FloatArray = NDArray[np.float64]


class ExpressionError(FormationError):
    """A reference expression is malformed or uses something outside the grammar."""


# --------------------------------------------------------------------------- AST


@dataclass(frozen=True)
class _Node:
    pass


@dataclass(frozen=True)
class _Const(_Node):
    value: float


@dataclass(frozen=True)
class _Time(_Node):
    pass


@dataclass(frozen=True)
class _Neg(_Node):
    arg: _Node


@dataclass(frozen=True)
class _Bin(_Node):
    op: str  # one of + - * / ^
    left: _Node
    right: _Node


@dataclass(frozen=True)
class _Call(_Node):
    name: str
    args: tuple[_Node, ...]


_NumFn = Callable[..., FloatArray]

# name -> (arity, vectorised implementation)
FUNCTIONS: Final[dict[str, tuple[int, _NumFn]]] = {
    "sin": (1, np.sin),
    "cos": (1, np.cos),
    "tan": (1, np.tan),
    "asin": (1, np.arcsin),
    "acos": (1, np.arccos),
    "atan": (1, np.arctan),
    "sinh": (1, np.sinh),
    "cosh": (1, np.cosh),
    "tanh": (1, np.tanh),
    "exp": (1, np.exp),
    "log": (1, np.log),
    "sqrt": (1, np.sqrt),
    "abs": (1, np.abs),
    "sign": (1, np.sign),
    "atan2": (2, np.arctan2),
    "min": (2, np.minimum),
    "max": (2, np.maximum),
}
_CONSTANTS: Final = {"pi": math.pi, "e": math.e}

# ------------------------------------------------------------------ simplifying builders

_ZERO: Final = _Const(0.0)
_ONE: Final = _Const(1.0)
_TWO: Final = _Const(2.0)


def _is(node: _Node, value: float) -> bool:
    return isinstance(node, _Const) and node.value == value


def _neg(a: _Node) -> _Node:
    if isinstance(a, _Const):
        return _Const(-a.value)
    if isinstance(a, _Neg):
        return a.arg
    return _Neg(a)


def _add(a: _Node, b: _Node) -> _Node:
    if _is(a, 0.0):
        return b
    if _is(b, 0.0):
        return a
    if isinstance(a, _Const) and isinstance(b, _Const):
        return _Const(a.value + b.value)
    if isinstance(b, _Neg):
        return _sub(a, b.arg)
    return _Bin("+", a, b)


def _sub(a: _Node, b: _Node) -> _Node:
    if _is(b, 0.0):
        return a
    if _is(a, 0.0):
        return _neg(b)
    if isinstance(a, _Const) and isinstance(b, _Const):
        return _Const(a.value - b.value)
    if isinstance(b, _Neg):
        return _add(a, b.arg)
    return _Bin("-", a, b)


def _mul(a: _Node, b: _Node) -> _Node:
    if _is(a, 0.0) or _is(b, 0.0):
        return _ZERO
    if _is(a, 1.0):
        return b
    if _is(b, 1.0):
        return a
    if _is(a, -1.0):
        return _neg(b)
    if _is(b, -1.0):
        return _neg(a)
    if isinstance(a, _Const) and isinstance(b, _Const):
        return _Const(a.value * b.value)
    if isinstance(a, _Neg):
        return _neg(_mul(a.arg, b))
    if isinstance(b, _Neg):
        return _neg(_mul(a, b.arg))
    if isinstance(b, _Const):  # constants first reads better: 2*t, not t*2
        return _mul(b, a)
    if isinstance(a, _Const) and isinstance(b, _Bin) and b.op == "*" and isinstance(b.left, _Const):
        return _mul(_Const(a.value * b.left.value), b.right)
    return _Bin("*", a, b)


def _div(a: _Node, b: _Node) -> _Node:
    if _is(a, 0.0) and not _is(b, 0.0):
        return _ZERO
    if _is(b, 1.0):
        return a
    if isinstance(a, _Const) and isinstance(b, _Const) and b.value != 0.0:
        return _Const(a.value / b.value)
    if isinstance(a, _Neg):
        return _neg(_div(a.arg, b))
    if isinstance(b, _Neg):
        return _neg(_div(a, b.arg))
    return _Bin("/", a, b)


def _pow(a: _Node, b: _Node) -> _Node:
    if _is(b, 0.0):
        return _ONE
    if _is(b, 1.0):
        return a
    if isinstance(a, _Const) and isinstance(b, _Const):
        with np.errstate(all="ignore"):
            value = float(np.power(a.value, b.value))
        if math.isfinite(value):
            return _Const(value)
    return _Bin("^", a, b)


def _call(name: str, *args: _Node) -> _Node:
    if all(isinstance(a, _Const) for a in args):
        with np.errstate(all="ignore"):
            value = float(FUNCTIONS[name][1](*(a.value for a in args if isinstance(a, _Const))))
        if math.isfinite(value):
            return _Const(value)
    return _Call(name, args)


# ------------------------------------------------------------------ evaluation


def _eval(node: _Node, t: FloatArray) -> FloatArray:
    if isinstance(node, _Const):
        return np.full_like(t, node.value)
    if isinstance(node, _Time):
        return t
    if isinstance(node, _Neg):
        return -_eval(node.arg, t)
    if isinstance(node, _Bin):
        left, right = _eval(node.left, t), _eval(node.right, t)
        if node.op == "+":
            return left + right
        if node.op == "-":
            return left - right
        if node.op == "*":
            return left * right
        if node.op == "/":
            return left / right
        return np.power(left, right)
    if isinstance(node, _Call):
        return FUNCTIONS[node.name][1](*(_eval(a, t) for a in node.args))
    raise TypeError(f"unknown node {node!r}")  # pragma: no cover - internal invariant


# ------------------------------------------------------------------ differentiation


def _depends_on_t(node: _Node) -> bool:
    if isinstance(node, _Time):
        return True
    if isinstance(node, _Neg):
        return _depends_on_t(node.arg)
    if isinstance(node, _Bin):
        return _depends_on_t(node.left) or _depends_on_t(node.right)
    if isinstance(node, _Call):
        return any(_depends_on_t(a) for a in node.args)
    return False


def _diff(node: _Node) -> _Node:
    """d(node)/dt, exact, with trivial simplification."""
    if not _depends_on_t(node):
        return _ZERO
    if isinstance(node, _Time):
        return _ONE
    if isinstance(node, _Neg):
        return _neg(_diff(node.arg))
    if isinstance(node, _Bin):
        u, v = node.left, node.right
        du, dv = _diff(u), _diff(v)
        if node.op == "+":
            return _add(du, dv)
        if node.op == "-":
            return _sub(du, dv)
        if node.op == "*":
            return _add(_mul(du, v), _mul(u, dv))
        if node.op == "/":
            if not _depends_on_t(v):
                return _div(du, v)
            return _div(_sub(_mul(du, v), _mul(u, dv)), _pow(v, _TWO))
        # power
        if not _depends_on_t(v):
            return _mul(_mul(v, _pow(u, _sub(v, _ONE))), du)
        if not _depends_on_t(u):
            return _mul(_mul(node, _call("log", u)), dv)
        return _mul(node, _add(_mul(dv, _call("log", u)), _div(_mul(v, du), u)))
    if isinstance(node, _Call):
        return _diff_call(node)
    raise TypeError(f"unknown node {node!r}")  # pragma: no cover - internal invariant


def _diff_call(node: _Call) -> _Node:
    name = node.name
    if name in ("atan2", "min", "max"):
        a, b = node.args
        da, db = _diff(a), _diff(b)
        if name == "atan2":  # d atan2(y, x) = (x dy - y dx) / (x^2 + y^2)
            return _div(_sub(_mul(b, da), _mul(a, db)), _add(_pow(a, _TWO), _pow(b, _TWO)))
        # min(a,b) = (a+b)/2 - |a-b|/2, max(a,b) = (a+b)/2 + |a-b|/2: exact except at ties,
        # where the one-sided derivatives disagree and the mean is returned.
        mean = _div(_add(da, db), _TWO)
        half_jump = _div(_mul(_call("sign", _sub(a, b)), _sub(da, db)), _TWO)
        return _sub(mean, half_jump) if name == "min" else _add(mean, half_jump)
    (u,) = node.args
    du = _diff(u)
    outer: _Node
    if name == "sin":
        outer = _call("cos", u)
    elif name == "cos":
        outer = _neg(_call("sin", u))
    elif name == "tan":
        outer = _div(_ONE, _pow(_call("cos", u), _TWO))
    elif name == "asin":
        outer = _div(_ONE, _call("sqrt", _sub(_ONE, _pow(u, _TWO))))
    elif name == "acos":
        outer = _neg(_div(_ONE, _call("sqrt", _sub(_ONE, _pow(u, _TWO)))))
    elif name == "atan":
        outer = _div(_ONE, _add(_ONE, _pow(u, _TWO)))
    elif name == "sinh":
        outer = _call("cosh", u)
    elif name == "cosh":
        outer = _call("sinh", u)
    elif name == "tanh":
        outer = _sub(_ONE, _pow(node, _TWO))
    elif name == "exp":
        outer = node
    elif name == "log":
        return _div(du, u)
    elif name == "sqrt":
        return _div(du, _mul(_TWO, node))
    elif name == "abs":
        outer = _call("sign", u)
    elif name == "sign":
        return _ZERO  # almost everywhere
    else:  # pragma: no cover - FUNCTIONS and this table are kept in step by a test
        raise ExpressionError(f"no derivative rule for function {name!r}")
    return _mul(outer, du)


# ------------------------------------------------------------------ printing

_PRECEDENCE: Final = {"+": 1, "-": 1, "*": 2, "/": 2, "^": 4}
_NEG_PRECEDENCE: Final = 3


def _format_number(value: float) -> str:
    if value == math.pi:
        return "pi"
    if value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


def _to_text(node: _Node) -> tuple[str, int]:
    """Text of ``node`` and the precedence of its outermost operator (5 = atomic)."""
    if isinstance(node, _Const):
        text = _format_number(abs(node.value))
        return (f"-{text}", _NEG_PRECEDENCE) if node.value < 0 else (text, 5)
    if isinstance(node, _Time):
        return "t", 5
    if isinstance(node, _Neg):
        inner, prec = _to_text(node.arg)
        return f"-{_wrap(inner, prec, _NEG_PRECEDENCE + 1)}", _NEG_PRECEDENCE
    if isinstance(node, _Bin):
        prec = _PRECEDENCE[node.op]
        left, lprec = _to_text(node.left)
        right, rprec = _to_text(node.right)
        if node.op == "^":  # right-associative: the left operand needs strictly higher
            left = _wrap(left, lprec, prec + 1)
            right = _wrap(right, rprec, _NEG_PRECEDENCE)
        else:  # left-associative: the right operand needs strictly higher
            left = _wrap(left, lprec, prec)
            right = _wrap(right, rprec, prec + 1)
        sep = "^" if node.op == "^" else f" {node.op} "
        return f"{left}{sep}{right}", prec
    if isinstance(node, _Call):
        return f"{node.name}({', '.join(_to_text(a)[0] for a in node.args)})", 5
    raise TypeError(f"unknown node {node!r}")  # pragma: no cover - internal invariant


def _wrap(text: str, prec: int, needed: int) -> str:
    return text if prec >= needed else f"({text})"


# ------------------------------------------------------------------ tokenizer and parser

_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>\*\*|[-+*/^(),]))"
)


@dataclass(frozen=True)
class _Token:
    kind: str  # "num", "name", "op", "end"
    text: str
    pos: int  # 0-based character offset in the expression


_KNOWN_NAMES: Final = frozenset({"t", *_CONSTANTS, *FUNCTIONS})
_ALLOWED: Final = ", ".join(["t", *_CONSTANTS, *FUNCTIONS])


def _tokenize(text: str) -> list[_Token]:
    tokens: list[_Token] = []
    pos = 0
    while True:
        while pos < len(text) and text[pos].isspace():
            pos += 1
        if pos >= len(text):
            tokens.append(_Token("end", "", pos))
            return tokens
        match = _TOKEN.match(text, pos)
        if match is None or match.lastgroup is None:
            raise _error(text, pos, f"unexpected character {text[pos]!r}")
        kind = match.lastgroup
        name = match.group(kind)
        if kind == "name" and name not in _KNOWN_NAMES:
            # Checked here, before any later syntax error, so "__import__(...)" is reported
            # for what it is: a name outside the grammar.
            raise _error(text, match.start(kind), f"unknown name {name!r} (allowed: {_ALLOWED})")
        tokens.append(_Token(kind, match.group(kind), match.start(kind)))
        pos = match.end()


def _error(text: str, pos: int, what: str) -> ExpressionError:
    return ExpressionError(f"expression {text!r}: {what} at position {pos + 1}")


class _Parser:
    def __init__(self, text: str) -> None:
        self.text = text
        self.tokens = _tokenize(text)
        self.index = 0
        self.depth = 0

    @property
    def current(self) -> _Token:
        return self.tokens[self.index]

    def _advance(self) -> _Token:
        token = self.tokens[self.index]
        self.index += 1
        return token

    def _accept(self, *ops: str) -> str | None:
        if self.current.kind == "op" and self.current.text in ops:
            return self._advance().text
        return None

    def _expect(self, op: str) -> None:
        if self._accept(op) is None:
            raise _error(self.text, self.current.pos, f"expected {op!r}, found {self._found()}")

    def _found(self) -> str:
        return "end of expression" if self.current.kind == "end" else repr(self.current.text)

    def parse(self) -> _Node:
        node = self._expr()
        if self.current.kind != "end":
            hint = ""
            if self.current.kind in ("name", "num") or self.current.text == "(":
                hint = " (write multiplication explicitly, e.g. 2*t)"
            raise _error(self.text, self.current.pos, f"unexpected {self._found()}{hint}")
        return node

    def _expr(self) -> _Node:
        self.depth += 1
        if self.depth > _MAX_DEPTH:
            raise _error(self.text, self.current.pos, f"nesting deeper than {_MAX_DEPTH} levels")
        node = self._term()
        while (op := self._accept("+", "-")) is not None:
            rhs = self._term()
            node = _add(node, rhs) if op == "+" else _sub(node, rhs)
        self.depth -= 1
        return node

    def _term(self) -> _Node:
        node = self._unary()
        while (op := self._accept("*", "/")) is not None:
            rhs = self._unary()
            node = _mul(node, rhs) if op == "*" else _div(node, rhs)
        return node

    def _unary(self) -> _Node:
        self.depth += 1
        if self.depth > _MAX_DEPTH:
            raise _error(self.text, self.current.pos, f"nesting deeper than {_MAX_DEPTH} levels")
        op = self._accept("-", "+")
        node = self._unary() if op is not None else self._power()
        self.depth -= 1
        return _neg(node) if op == "-" else node

    def _power(self) -> _Node:
        base = self._atom()
        if self._accept("^", "**") is not None:
            return _pow(base, self._unary())
        return base

    def _atom(self) -> _Node:
        token = self.current
        if token.kind == "num":
            self._advance()
            value = float(token.text)
            if not math.isfinite(value):
                raise _error(self.text, token.pos, f"number {token.text!r} is too large")
            return _Const(value)
        if token.kind == "name":
            self._advance()
            return self._named(token)
        if self._accept("(") is not None:
            node = self._expr()
            self._expect(")")
            return node
        raise _error(self.text, token.pos, f"expected a number, name or '(', found {self._found()}")

    def _named(self, token: _Token) -> _Node:
        name = token.text
        if name in FUNCTIONS:
            arity = FUNCTIONS[name][0]
            if self._accept("(") is None:
                raise _error(self.text, token.pos, f"function {name!r} needs '(' after its name")
            args = [self._expr()]
            while self._accept(",") is not None:
                args.append(self._expr())
            self._expect(")")
            if len(args) != arity:
                raise _error(
                    self.text,
                    token.pos,
                    f"function {name!r} takes {arity} argument(s), got {len(args)}",
                )
            return _call(name, *args)
        if name == "t":
            return _Time()
        if name in _CONSTANTS:
            return _Const(_CONSTANTS[name])
        raise _error(self.text, token.pos, f"unknown name {name!r} (allowed: {_ALLOWED})")


# ------------------------------------------------------------------ public API


class Expression:
    """A parsed expression of time ``t`` [s]. Immutable; build with :func:`parse_expression`."""

    __slots__ = ("_node", "source")

    def __init__(self, node: _Node, source: str) -> None:
        self._node = node
        self.source = source

    def __call__(self, t: ArrayLike) -> FloatArray:
        """Evaluate at ``t`` (scalar or array, seconds); returns a float array of t's shape.

        Values outside a function's domain (log of a negative, 1/0) give nan/inf, never an
        exception: callers validate finiteness where they know the time and the variable.
        """
        t_arr = np.asarray(t, dtype=np.float64)
        with np.errstate(all="ignore"):
            return np.asarray(_eval(self._node, t_arr), dtype=np.float64)

    def derivative(self) -> Expression:
        """The exact symbolic d/dt of this expression."""
        node = _diff(self._node)
        return Expression(node, _to_text(node)[0])

    @property
    def is_constant(self) -> bool:
        """True when the expression does not depend on ``t``."""
        return not _depends_on_t(self._node)

    def __str__(self) -> str:
        return _to_text(self._node)[0]

    def __repr__(self) -> str:
        return f"Expression({self.source!r})"


def parse_expression(text: str | float | int) -> Expression:
    """Parse ``text`` (or wrap a number) into an :class:`Expression` of ``t``.

    Raises :class:`ExpressionError` naming the expression and the position or name at fault.
    """
    if isinstance(text, bool):
        raise ExpressionError(f"expression {text!r}: expected a number or a string, not a bool")
    if isinstance(text, int | float):
        if not math.isfinite(text):
            raise ExpressionError(f"expression {text!r}: the number must be finite")
        return Expression(_Const(float(text)), repr(text))
    if not isinstance(text, str):
        raise ExpressionError(
            f"expression {text!r}: expected a number or a string, not {type(text).__name__}"
        )
    if len(text) > MAX_EXPRESSION_LENGTH:
        raise ExpressionError(
            f"expression {text[:40]!r}...: longer than {MAX_EXPRESSION_LENGTH} characters"
        )
    if not text.strip():
        raise ExpressionError("expression '': empty (give a number or an expression of t)")
    node = _Parser(text).parse()
    if isinstance(node, _Const) and not math.isfinite(node.value):
        raise ExpressionError(f"expression {text!r}: the value is not finite")
    return Expression(node, text)
