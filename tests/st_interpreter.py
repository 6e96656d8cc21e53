"""An interpreter of the IEC 61131-3 Structured Text subset dobsyn emits, written for the tests
(it shares no code with dobsyn's generator): one FUNCTION_BLOCK with VAR_INPUT, VAR_OUTPUT,
VAR and VAR CONSTANT sections; REAL, LREAL, BOOL, INT, DINT and one-dimensional ARRAYs;
assignments, IF/ELSIF/ELSE and FOR; + - * /, comparisons, AND, OR, NOT, parentheses.

REAL values are numpy float32 (every operation rounded to binary32, as a PLC without a double
FPU computes), LREAL values Python floats; a value assigned to a variable takes its type.
Anything outside the subset raises SyntaxError, so a generator that drifts fails loudly.
"""

from __future__ import annotations

import re

import numpy as np

TOKEN = re.compile(r"""
    (?P<comment>\(\*.*?\*\))
  | (?P<real>\d+\.\d+(?:[eE][+-]?\d+)?)
  | (?P<int>\d+)
  | (?P<op>:=|\.\.|<=|>=|<>|[-+*/()\[\];:,<>=])
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<space>\s+)
""", re.S | re.X)
KEYWORDS = {"FUNCTION_BLOCK", "END_FUNCTION_BLOCK", "VAR_INPUT", "VAR_OUTPUT", "VAR", "CONSTANT",
            "END_VAR", "ARRAY", "OF", "IF", "THEN", "ELSIF", "ELSE", "END_IF", "FOR", "TO", "DO",
            "END_FOR", "AND", "OR", "NOT", "TRUE", "FALSE", "REAL", "LREAL", "BOOL", "INT",
            "DINT"}
CAST = {"REAL": np.float32, "LREAL": float, "BOOL": bool, "INT": int, "DINT": int}


def tokenize(text: str) -> list[tuple[str, str]]:
    out, pos = [], 0
    while pos < len(text):
        m = TOKEN.match(text, pos)
        if m is None:
            raise SyntaxError(f"unexpected {text[pos:pos + 20]!r}")
        pos = m.end()
        kind = m.lastgroup
        if kind in ("comment", "space"):
            continue
        value = m.group()
        if kind == "name" and value.upper() in KEYWORDS:
            kind, value = "kw", value.upper()
        out.append((kind, value))
    return out


class Parser:
    def __init__(self, tokens):
        self.t, self.i = tokens, 0

    def peek(self, k=0):
        return self.t[self.i + k] if self.i + k < len(self.t) else ("eof", "")

    def take(self, value=None, kind=None):
        tok = self.peek()
        if (value is not None and tok[1] != value) or (kind is not None and tok[0] != kind):
            raise SyntaxError(f"expected {value or kind}, got {tok[1]!r}")
        self.i += 1
        return tok[1]

    def at(self, *values):
        return self.peek()[1] in values

    # ------------------------------------------------------------ declarations
    def block(self):
        self.take("FUNCTION_BLOCK")
        name = self.take(kind="name")
        decls = []
        while self.at("VAR_INPUT", "VAR_OUTPUT", "VAR"):
            section = self.take()
            if self.at("CONSTANT"):
                section += " " + self.take()
            while not self.at("END_VAR"):
                var = self.take(kind="name")
                self.take(":")
                typ = self.type_()
                init = None
                if self.at(":="):
                    self.take(":=")
                    init = self.init()
                self.take(";")
                decls.append((section, var, typ, init))
            self.take("END_VAR")
        body = self.statements("END_FUNCTION_BLOCK")
        self.take("END_FUNCTION_BLOCK")
        if self.peek()[0] != "eof":
            raise SyntaxError("text after END_FUNCTION_BLOCK")
        return name, decls, body

    def type_(self):
        if self.at("ARRAY"):
            self.take("ARRAY")
            self.take("[")
            lo = self.signed_int()
            self.take("..")
            hi = self.signed_int()
            self.take("]")
            self.take("OF")
            return ("ARRAY", lo, hi, self.type_())
        name = self.take(kind="kw")
        if name not in CAST:
            raise SyntaxError(f"type {name} is outside the subset")
        return name

    def signed_int(self):
        sign = -1 if self.at("-") and self.take("-") else 1
        return sign * int(self.take(kind="int"))

    def init(self):
        if self.at("["):
            self.take("[")
            values = [self.init()]
            while self.at(","):
                self.take(",")
                values.append(self.init())
            self.take("]")
            return values
        sign = -1.0 if self.at("-") and self.take("-") else 1.0
        kind, value = self.peek()
        if value in ("TRUE", "FALSE"):
            self.take()
            return value == "TRUE"
        self.take()
        if kind == "real":
            return sign * float(value)
        if kind == "int":
            return int(sign) * int(value)
        raise SyntaxError(f"bad initial value {value!r}")

    # ------------------------------------------------------------ statements
    def statements(self, *ends):
        out = []
        while not self.at(*ends):
            out.append(self.statement())
        return out

    def statement(self):
        if self.at("IF"):
            self.take("IF")
            arms = [(self.expr(), self.then())]
            while self.at("ELSIF"):
                self.take("ELSIF")
                arms.append((self.expr(), self.then()))
            other = []
            if self.at("ELSE"):
                self.take("ELSE")
                other = self.statements("END_IF")
            self.take("END_IF")
            self.take(";")
            return ("if", arms, other)
        if self.at("FOR"):
            self.take("FOR")
            var = self.take(kind="name")
            self.take(":=")
            lo = self.expr()
            self.take("TO")
            hi = self.expr()
            self.take("DO")
            body = self.statements("END_FOR")
            self.take("END_FOR")
            self.take(";")
            return ("for", var, lo, hi, body)
        target = self.lvalue()
        self.take(":=")
        value = self.expr()
        self.take(";")
        return ("set", target, value)

    def then(self):
        self.take("THEN")
        return self.statements("ELSIF", "ELSE", "END_IF")

    def lvalue(self):
        name = self.take(kind="name")
        if self.at("["):
            self.take("[")
            index = self.expr()
            self.take("]")
            return ("item", name, index)
        return ("var", name)

    # ------------------------------------------------------------ expressions
    def expr(self):
        left = self.conj()
        while self.at("OR"):
            self.take()
            left = ("or", left, self.conj())
        return left

    def conj(self):
        left = self.comparison()
        while self.at("AND"):
            self.take()
            left = ("and", left, self.comparison())
        return left

    def comparison(self):
        left = self.sum_()
        if self.at("<", ">", "<=", ">=", "=", "<>"):
            op = self.take()
            return (op, left, self.sum_())
        return left

    def sum_(self):
        left = self.product()
        while self.at("+", "-"):
            op = self.take()
            left = (op, left, self.product())
        return left

    def product(self):
        left = self.unary()
        while self.at("*", "/"):
            op = self.take()
            left = (op, left, self.unary())
        return left

    def unary(self):
        if self.at("NOT"):
            self.take()
            return ("not", self.unary())
        if self.at("-"):
            self.take()
            return ("neg", self.unary())
        return self.primary()

    def primary(self):
        kind, value = self.peek()
        if value == "(":
            self.take("(")
            e = self.expr()
            self.take(")")
            return e
        if kind == "real":
            self.take()
            return ("lit", float(value))
        if kind == "int":
            self.take()
            return ("lit", int(value))
        if value in ("TRUE", "FALSE"):
            self.take()
            return ("lit", value == "TRUE")
        if kind == "name":
            return self.lvalue()
        raise SyntaxError(f"unexpected {value!r} in an expression")


BINARY = {"+": lambda a, b: a + b, "-": lambda a, b: a - b, "*": lambda a, b: a * b,
          "/": lambda a, b: a / b, "<": lambda a, b: a < b, ">": lambda a, b: a > b,
          "<=": lambda a, b: a <= b, ">=": lambda a, b: a >= b, "=": lambda a, b: a == b,
          "<>": lambda a, b: a != b}


class FunctionBlock:
    """An instance of the parsed block: set inputs by keyword in :meth:`__call__`, read outputs
    as attributes of :attr:`vars`."""

    def __init__(self, text: str):
        self.name, decls, self.body = Parser(tokenize(text)).block()
        self.types, self.vars, self.sections = {}, {}, {}
        for section, var, typ, init in decls:
            self.types[var], self.sections[var] = typ, section
            self.vars[var] = self._initial(typ, init)

    @staticmethod
    def _initial(typ, init):
        if isinstance(typ, tuple):
            _, lo, hi, base = typ
            if lo != 0:
                raise SyntaxError("arrays start at 0 in the subset")
            values = init if init is not None else [0] * (hi - lo + 1)
            if len(values) != hi - lo + 1:
                raise SyntaxError("array initializer of the wrong length")
            return [CAST[base](v) for v in values]
        return CAST[typ](init if init is not None else 0)

    def __call__(self, **inputs):
        for k, v in inputs.items():
            if self.sections.get(k) != "VAR_INPUT":
                raise KeyError(f"{k} is not an input")
            self.vars[k] = CAST[self.types[k]](v)
        self._run(self.body)
        return self

    def _run(self, statements):
        for s in statements:
            if s[0] == "set":
                self._assign(s[1], self._eval(s[2]))
            elif s[0] == "if":
                for cond, body in s[1]:
                    if self._eval(cond):
                        self._run(body)
                        break
                else:
                    self._run(s[2])
            else:
                _, var, lo, hi, body = s
                i, end = int(self._eval(lo)), int(self._eval(hi))
                while i <= end:
                    self.vars[var] = i
                    self._run(body)
                    i += 1

    def _assign(self, target, value):
        name = target[1]
        if self.sections[name] == "VAR CONSTANT":
            raise SyntaxError(f"assignment to the constant {name}")
        typ = self.types[name]
        if target[0] == "item":
            self.vars[name][int(self._eval(target[2]))] = CAST[typ[3]](value)
        else:
            self.vars[name] = CAST[typ](value)

    def _eval(self, e):
        op = e[0]
        if op == "lit":
            return e[1]
        if op == "var":
            return self.vars[e[1]]
        if op == "item":
            index = int(self._eval(e[2]))
            if index < 0:
                raise IndexError(f"{e[1]}[{index}]")
            return self.vars[e[1]][index]
        if op == "not":
            return not self._eval(e[1])
        if op == "neg":
            return -self._eval(e[1])
        if op == "and":
            return bool(self._eval(e[1])) and bool(self._eval(e[2]))
        if op == "or":
            return bool(self._eval(e[1])) or bool(self._eval(e[2]))
        return BINARY[op](self._eval(e[1]), self._eval(e[2]))
