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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .errors import InputError

#: parameter values by name: one number, or an array of them (every member in one walk)
Values = Mapping[str, "float | np.ndarray"]

__all__ = ["Rational", "parse_rational", "parse_scalar", "cancel_common", "polynomial_roots",
           "names_in"]

#: Relative tolerance for treating two polynomials, or a pole and a zero, as equal.
CANCEL_TOL = 1e-7


def _trim(p: np.ndarray) -> np.ndarray:
    """Drop leading zero coefficients of a 1-D polynomial."""
    p = np.atleast_1d(np.asarray(p, dtype=float))
    nz = np.flatnonzero(p)
    return p[nz[0]:] if nz.size else np.zeros(1)


# Polynomials here are 2-D: one row per family member, descending powers of s along the
# columns, so that a whole family is evaluated in one walk of the expression.

def _conv(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros((max(a.shape[0], b.shape[0]), a.shape[1] + b.shape[1] - 1))
    for i in range(a.shape[1]):
        out[:, i:i + b.shape[1]] += a[:, i:i + 1] * b
    return out


def _polyadd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    n = max(a.shape[1], b.shape[1])
    out = np.zeros((max(a.shape[0], b.shape[0]), n))
    out[:, n - a.shape[1]:] += a
    out[:, n - b.shape[1]:] += b
    return out


def _same_up_to_scale(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """Per-row c with a == c*b (relative tolerance) when every row qualifies, else None."""
    if a.shape[1] != b.shape[1]:
        return None
    rows = np.arange(max(a.shape[0], b.shape[0]))
    a, b = np.broadcast_to(a, (rows.size, a.shape[1])), np.broadcast_to(b, (rows.size, b.shape[1]))
    k = np.argmax(np.abs(b), axis=1)
    bk = b[rows, k]
    if np.any(bk == 0):
        return None
    c = (a[rows, k] / bk)[:, None]
    if np.all(np.max(np.abs(a - c * b), axis=1) <= CANCEL_TOL * np.max(np.abs(a), axis=1)):
        return c
    return None


@dataclass(frozen=True)
class Rational:
    """num(s)/den(s); arrays of shape (members, coefficients), descending powers of s.

    Attributes
    ----------
    num : numpy.ndarray
        Numerators, shape (members, coefficients), descending powers of s.
    den : numpy.ndarray
        Denominators, the same shape convention.
    cancelled : int
        Pole/zero pairs cancelled while building it.
    """

    num: np.ndarray
    den: np.ndarray
    cancelled: int = 0

    @staticmethod
    def const(c: ArrayLike) -> Rational:
        """A constant ``c`` (one per row) as a rational of degree 0."""
        c = np.asarray(c, dtype=float).reshape(-1, 1)
        return Rational(c, np.ones_like(c))

    @property
    def is_constant(self) -> bool:
        """True when numerator and denominator have degree 0."""
        return self.num.shape[1] == 1 and self.den.shape[1] == 1

    def value(self) -> np.ndarray:
        """The constant's value per row (for a rational that :attr:`is_constant`)."""
        return self.num[:, 0] / self.den[:, 0]

    def row(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Member i as 1-D (num, den), leading zeros trimmed."""
        return (_trim(self.num[min(i, self.num.shape[0] - 1)]),
                _trim(self.den[min(i, self.den.shape[0] - 1)]))

    def __add__(self, o: Rational) -> Rational:
        k = self.cancelled + o.cancelled
        c = _same_up_to_scale(self.den, o.den)
        if c is not None:  # common denominator: keep it, do not square it
            return _norm(_polyadd(self.num, o.num * c), self.den, k)
        return _norm(_polyadd(_conv(self.num, o.den), _conv(o.num, self.den)),
                     _conv(self.den, o.den), k)

    def __neg__(self) -> Rational:
        return Rational(-self.num, self.den, self.cancelled)

    def __sub__(self, o: Rational) -> Rational:
        return self + (-o)

    def __mul__(self, o: Rational) -> Rational:
        # Cancel identical factors before multiplying so that closed-loop
        # expressions such as G/(1 + K G) do not carry the open-loop poles twice.
        a, d, k1 = _cancel_pair(self.num, o.den)
        c, b, k2 = _cancel_pair(o.num, self.den)
        return _norm(_conv(a, c), _conv(b, d), self.cancelled + o.cancelled + k1 + k2)

    def inv(self) -> Rational:
        """``1/self``; raises ZeroDivisionError when a numerator is zero."""
        if np.any(np.all(self.num == 0, axis=1)):
            raise ZeroDivisionError("division by zero")
        return Rational(self.den, self.num, self.cancelled)

    def __truediv__(self, o: Rational) -> Rational:
        return self * o.inv()

    def __pow__(self, k: int) -> Rational:
        if k < 0:
            return self.inv() ** (-k)
        out = Rational.const(1.0)
        for _ in range(k):
            out = out * self
        return out


def _cancel_pair(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Cancel a numerator equal (up to scale) to a denominator; returns the degree removed."""
    c = _same_up_to_scale(num, den)
    if c is not None and num.shape[1] > 1:
        return c, np.ones_like(c), num.shape[1] - 1
    return num, den, 0


def _norm(num: np.ndarray, den: np.ndarray, cancelled: int = 0) -> Rational:
    """Drop columns that lead with zeros in every row; scale each row to a unit denominator."""
    if np.any(np.all(den == 0, axis=1)):
        raise ZeroDivisionError("division by zero")
    for p in ("num", "den"):
        arr = num if p == "num" else den
        lead = np.flatnonzero(np.any(arr != 0, axis=0))
        arr = arr[:, lead[0]:] if lead.size else arr[:, -1:]
        num, den = (arr, den) if p == "num" else (num, arr)
    rows = np.arange(den.shape[0])
    first = den[rows, np.argmax(den != 0, axis=1)][:, None]
    return Rational(num / first, den / first, cancelled)


_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}


def _walk(node: ast.AST, params: Values, field: str) -> Rational:
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
            and not isinstance(node.value, bool):
        return Rational.const(float(node.value))
    if isinstance(node, ast.Name):
        if node.id == "s":
            return Rational(np.array([[1.0, 0.0]]), np.array([[1.0]]))
        if node.id == "pi":
            return Rational.const(math.pi)
        if node.id in params:
            return Rational.const(params[node.id])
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
        k = b.value() if b.is_constant else np.array([np.nan])
        if not (np.all(k == k[0]) and k[0] == round(k[0]) and abs(k[0]) <= 64):
            raise InputError(field, "exponent must be an integer constant with |k| <= 64")
        try:
            return a ** int(round(k[0]))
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
    """Parameter names an expression uses (excluding ``s`` and ``pi``).

    Parameters
    ----------
    text : str
        The expression.
    field : str
        The configuration field it came from (named in errors).

    Returns
    -------
    set of str
        The parameter names.

    Raises
    ------
    InputError
        When the text is not in the grammar.
    """
    tree = _parse(text, field)
    return {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)} - {"s", "pi"}


def parse_rational(text: str, params: Values, field: str = "plant.model") -> Rational:
    """Evaluate a model expression to num(s)/den(s) with ``params`` substituted.

    Parameter values may be arrays (one entry per family member): the result then has
    one row per member.

    Parameters
    ----------
    text : str
        The expression (numbers, parameters, ``s``, ``pi``, ``+ - * / **``, parentheses).
    params : mapping of str to float or numpy.ndarray
        Parameter values.
    field : str, optional
        The configuration field (named in errors).

    Returns
    -------
    Rational
        Numerator and denominator rows, descending powers of s.

    Raises
    ------
    InputError
        Outside the grammar, an unknown parameter, non-finite coefficients or identically
        zero.
    """
    try:
        r = _walk(_parse(text, field), params, field)
    except RecursionError:
        raise InputError(field, "expression nested too deeply") from None
    if not (np.all(np.isfinite(r.num)) and np.all(np.isfinite(r.den))):
        raise InputError(field, "expression evaluates to non-finite coefficients")
    if np.any(np.all(r.num == 0, axis=1)):
        raise InputError(field, "expression is identically zero")
    return r


def parse_scalar(text: str | float, params: Values, field: str) -> np.ndarray | float:
    """Evaluate a number or an s-free expression of parameters (e.g. a delay).

    Parameters
    ----------
    text : str or float
        A number or an expression without ``s``.
    params : mapping of str to float or numpy.ndarray
        Parameter values.
    field : str
        The configuration field (named in errors).

    Returns
    -------
    float or numpy.ndarray
        A float for scalar parameters; an array when parameter values are arrays.

    Raises
    ------
    InputError
        A boolean, a dependence on s, or a non-finite value.
    """
    if isinstance(text, bool):
        raise InputError(field, "must be a number or an expression")
    if isinstance(text, (int, float)):
        v = np.array([float(text)])
    else:
        r = _walk(_parse(text, field), params, field)
        if not r.is_constant:
            raise InputError(field, "must not depend on s")
        v = r.value()
    if not np.all(np.isfinite(v)):
        raise InputError(field, "is not finite")
    return float(v[0]) if v.size == 1 else v


def polynomial_roots(polys: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Roots of many polynomials, as ``np.roots`` gives them, in one batched call.

    ``np.roots`` takes the eigenvalues of the companion matrix (first row ``-p[1:]/p[0]``,
    ones below the diagonal); here the companions of every polynomial of one length go to
    one stacked LAPACK ``geev`` call (``np.linalg.eigvals``), the same routine on the same
    matrices.  A polynomial with a zero leading or trailing coefficient goes to ``np.roots``.

    Parameters
    ----------
    polys : sequence of numpy.ndarray
        1-D coefficient arrays, descending powers of s.

    Returns
    -------
    list of numpy.ndarray
        The roots of each, real when all are real (as ``np.roots``).
    """
    polys = [np.asarray(p, dtype=float) for p in polys]
    out: list = [None] * len(polys)
    by_length: dict = {}
    for i, p in enumerate(polys):
        if p.size > 2 and p[0] != 0 and p[-1] != 0:
            by_length.setdefault(p.size, []).append(i)
        else:
            out[i] = np.roots(p)
    for size, idx in by_length.items():
        q = np.array([polys[i] for i in idx])
        comp = np.zeros((len(idx), size - 1, size - 1))
        comp[:, 0, :] = -q[:, 1:] / q[:, :1]
        comp[:, np.arange(1, size - 1), np.arange(size - 2)] = 1.0
        for i, r in zip(idx, np.linalg.eigvals(comp), strict=False):
            out[i] = r.real.copy() if np.all(r.imag == 0) else r
    return out


def cancel_common(num: np.ndarray, den: np.ndarray, tol: float = 1e-6,
                  roots: tuple[np.ndarray, np.ndarray] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, int]:
    """Cancel numerator/denominator roots that coincide to relative ``tol``.

    ``tol`` is looser than :data:`CANCEL_TOL` because computed roots of repeated factors are
    only accurate to about sqrt(machine epsilon).  Roots are matched one to one, nearest
    first; the gain is preserved by re-expanding the survivors and matching the leading
    coefficients.

    Parameters
    ----------
    num, den : numpy.ndarray
        Polynomial coefficients, descending powers of s.
    tol : float, optional
        Relative root distance ``|z - p| <= tol (1 + |z|)`` taken as a common factor.
    roots : tuple of numpy.ndarray, optional
        ``(zeros, poles)`` already computed (:func:`polynomial_roots` of a whole family).

    Returns
    -------
    num, den : numpy.ndarray
        The reduced polynomials.
    removed : int
        How many root pairs were cancelled.
    """
    num, den = _trim(num), _trim(den)
    zn, pn = (list(r) for r in (roots or (np.roots(num), np.roots(den))))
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
