"""Restricted expression language for plant models.

User text is *parsed* (Python's ``ast`` in ``eval`` mode, used only as a parser)
and the syntax tree is walked by a whitelist: numbers, parameter names, ``s``,
``pi``, ``+ - * / **`` and parentheses.  Nothing is ever passed to ``eval``.
An expression evaluates to a :class:`Rational`, a ratio of polynomials in ``s``.

Removable common factors (a plant written as an inner loop closed around
integrators, say) are cancelled by :func:`cancel_common`, which reports how many
pole/zero pairs it removed.
"""

from __future__ import annotations

import ast
import functools
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .errors import InputError

__all__ = ["Rational", "parse_rational", "parse_scalar", "cancel_common", "names_in"]

#: Relative tolerance for treating two polynomials, or a pole and a zero, as equal.
CANCEL_TOL = 1e-7


def _trim(p: np.ndarray) -> np.ndarray:
    p = np.atleast_1d(np.asarray(p, dtype=float))
    nz = np.flatnonzero(p)
    return p[nz[0]:] if nz.size else np.zeros(1)


def _polyadd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.polyadd builds poly1d objects: this is the hot path of family sampling
    if a.size < b.size:
        a, b = b, a
    out = a.copy()
    out[a.size - b.size:] += b
    return out


def _same_up_to_scale(a: np.ndarray, b: np.ndarray) -> float | None:
    """Return c with a == c*b (relative tolerance), or None."""
    if a.size != b.size:
        return None
    k = int(np.argmax(np.abs(b)))
    if b[k] == 0:
        return None
    c = a[k] / b[k]
    if np.max(np.abs(a - c * b)) <= CANCEL_TOL * np.max(np.abs(a)):
        return float(c)
    return None


@dataclass(frozen=True)
class Rational:
    """num(s)/den(s), coefficients in descending powers of s."""

    num: np.ndarray
    den: np.ndarray
    cancelled: int = 0  #: pole/zero pairs cancelled while building it

    @staticmethod
    def const(c: float) -> "Rational":
        return Rational(np.array([float(c)]), np.array([1.0]))

    @property
    def is_constant(self) -> bool:
        return self.num.size == 1 and self.den.size == 1

    def value(self) -> float:
        return float(self.num[0] / self.den[0])

    def __add__(self, o: "Rational") -> "Rational":
        k = self.cancelled + o.cancelled
        c = _same_up_to_scale(self.den, o.den)
        if c is not None:  # common denominator: keep it, do not square it
            return _norm(_polyadd(self.num, o.num * c), self.den, k)
        return _norm(_polyadd(np.convolve(self.num, o.den), np.convolve(o.num, self.den)),
                     np.convolve(self.den, o.den), k)

    def __neg__(self) -> "Rational":
        return Rational(-self.num, self.den, self.cancelled)

    def __sub__(self, o: "Rational") -> "Rational":
        return self + (-o)

    def __mul__(self, o: "Rational") -> "Rational":
        # Cancel identical factors before multiplying so that closed-loop
        # expressions such as G/(1 + K G) do not carry the open-loop poles twice.
        a, d, k1 = _cancel_pair(self.num, o.den)
        c, b, k2 = _cancel_pair(o.num, self.den)
        return _norm(np.convolve(a, c), np.convolve(b, d), self.cancelled + o.cancelled + k1 + k2)

    def inv(self) -> "Rational":
        if not np.any(self.num):
            raise ZeroDivisionError("division by zero")
        return Rational(self.den, self.num, self.cancelled)

    def __truediv__(self, o: "Rational") -> "Rational":
        return self * o.inv()

    def __pow__(self, k: int) -> "Rational":
        if k < 0:
            return self.inv() ** (-k)
        out = Rational.const(1.0)
        for _ in range(k):
            out = out * self
        return out


def _cancel_pair(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Cancel a numerator equal (up to scale) to a denominator; returns the degree removed."""
    c = _same_up_to_scale(num, den)
    if c is not None and num.size > 1:
        return np.array([c]), np.array([1.0]), num.size - 1
    return num, den, 0


def _norm(num: np.ndarray, den: np.ndarray, cancelled: int = 0) -> Rational:
    num, den = _trim(num), _trim(den)
    if not np.any(den):
        raise ZeroDivisionError("division by zero")
    lead = den[0]
    return Rational(num / lead, den / lead, cancelled)


_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}


def _walk(node: ast.AST, params: Mapping[str, float], field: str) -> Rational:
    if isinstance(node, ast.Constant) and type(node.value) in (int, float):
        return Rational.const(float(node.value))
    if isinstance(node, ast.Name):
        if node.id == "s":
            return Rational(np.array([1.0, 0.0]), np.array([1.0]))
        if node.id == "pi":
            return Rational.const(math.pi)
        if node.id in params:
            return Rational.const(float(params[node.id]))
        raise InputError(field, f"unknown parameter '{node.id}'")
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
        v = _walk(node.operand, params, field)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        a = _walk(node.left, params, field)
        b = _walk(node.right, params, field)
        op = _BINOPS[type(node.op)]
        if op == "+":
            return a + b
        if op == "-":
            return a - b
        if op == "*":
            return a * b
        if op == "/":
            try:
                return a / b
            except ZeroDivisionError:
                raise InputError(field, "division by zero") from None
        if not b.is_constant or b.value() != round(b.value()) or abs(b.value()) > 64:
            raise InputError(field, "exponent must be an integer constant with |k| <= 64")
        try:
            return a ** int(round(b.value()))
        except ZeroDivisionError:
            raise InputError(field, "division by zero") from None
    raise _outside(node, field)


def _outside(node: ast.AST, field: str) -> InputError:
    text = ast.unparse(node)
    text = text if len(text) <= 40 else text[:37] + "..."
    return InputError(field, f"'{text}' is outside the grammar (numbers, parameters, s, pi, "
                      "+ - * / **, parentheses)")


_ALLOWED = (ast.BinOp, ast.UnaryOp, ast.Name, ast.Load, ast.UAdd, ast.USub) + tuple(_BINOPS)


def _check_grammar(tree: ast.AST, field: str) -> None:
    """Reject any node outside the grammar before anything is evaluated."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant):
            if type(node.value) not in (int, float):
                raise _outside(node, field)
        elif isinstance(node, ast.BinOp) and type(node.op) not in _BINOPS:
            raise _outside(node, field)
        elif not isinstance(node, _ALLOWED):
            raise _outside(node, field)


@functools.lru_cache(maxsize=256)
def _parse_cached(text: str, field: str) -> ast.AST:
    return _parse_uncached(text, field)


def _parse(text: str, field: str) -> ast.AST:
    if not isinstance(text, str):
        raise InputError(field, "must be a string expression")
    return _parse_cached(text, field)  # families rebuild the same model many times


def _parse_uncached(text: str, field: str) -> ast.AST:
    if len(text) > 10_000:
        raise InputError(field, "expression longer than 10000 characters")
    flat = " ".join(text.split())  # TOML multi-line strings are one expression
    try:
        tree = ast.parse(flat.replace("^", "**"), mode="eval").body
        _check_grammar(tree, field)
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        shown = flat if len(flat) <= 80 else flat[:77] + "..."
        raise InputError(field, f"cannot parse expression '{shown}'") from None
    return tree


def names_in(text: str, field: str) -> set[str]:
    """Parameter names an expression uses (excluding ``s`` and ``pi``)."""
    tree = _parse(text, field)
    return {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)} - {"s", "pi"}


def parse_rational(text: str, params: Mapping[str, float], field: str = "plant.model") -> Rational:
    """Evaluate a model expression to num(s)/den(s) with ``params`` substituted."""
    try:
        r = _walk(_parse(text, field), params, field)
    except RecursionError:
        raise InputError(field, "expression nested too deeply") from None
    if not (np.all(np.isfinite(r.num)) and np.all(np.isfinite(r.den))):
        raise InputError(field, "expression evaluates to non-finite coefficients")
    if not np.any(r.num):
        raise InputError(field, "expression is identically zero")
    return r


def parse_scalar(text: str | float, params: Mapping[str, float], field: str) -> float:
    """Evaluate a number or an s-free expression of parameters (e.g. a delay)."""
    if isinstance(text, bool):
        raise InputError(field, "must be a number or an expression")
    if isinstance(text, (int, float)):
        v = float(text)
    else:
        r = _walk(_parse(text, field), params, field)
        if not r.is_constant:
            raise InputError(field, "must not depend on s")
        v = r.value()
    if not math.isfinite(v):
        raise InputError(field, "is not finite")
    return v


def cancel_common(num: np.ndarray, den: np.ndarray, tol: float = 1e-6
                  ) -> tuple[np.ndarray, np.ndarray, int]:
    """Cancel numerator/denominator roots that coincide to relative ``tol``.

    ``tol`` is looser than :data:`CANCEL_TOL` because computed roots of
    repeated factors are only accurate to about sqrt(machine epsilon).

    Returns ``(num, den, removed)``.  Roots are matched one to one, nearest
    first; the gain is preserved by re-expanding the survivors and matching the
    leading coefficients.
    """
    num, den = _trim(num), _trim(den)
    zn, pn = list(np.roots(num)), list(np.roots(den))
    removed = 0
    keep_z = []
    for z in zn:
        if pn:
            d = np.abs(np.asarray(pn) - z)
            k = int(np.argmin(d))
            if d[k] <= tol * (1.0 + abs(z)):
                pn.pop(k)
                removed += 1
                continue
        keep_z.append(z)
    if removed == 0:
        return num, den, 0
    new_num = num[0] * np.real_if_close(np.poly(keep_z)) if keep_z else num[:1]
    new_den = den[0] * np.real_if_close(np.poly(pn)) if pn else den[:1]
    return (_trim(np.real(new_num)) / den[0], _trim(np.real(new_den)) / den[0], removed)
