"""Parametric plant models and the uncertain plant family.

method.md section 1: every member is ``P e^{-tau s} = Pn e^{-taun s} (1 + Delta_p)``, so

    Delta_p(jw) = P(jw) e^{-jw tau} / (Pn(jw) e^{-jw taun}) - 1        (delays exact)
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

from .errors import InputError
from .expr import cancel_common, names_in, parse_rational, parse_scalar
from .plant import DelayPlant

__all__ = ["PlantModel", "PlantFamily", "MAX_CORNERS"]

#: Above this many uncertain parameters corners are subsampled (2**10 members).
MAX_CORNERS = 1024


@dataclass(frozen=True)
class PlantModel:
    """A plant written as an expression (or coefficient lists) of named parameters.

    Exactly one of ``model`` and (``num``, ``den``) is given; coefficients may be
    numbers or parameter expressions.  ``delay`` is a number or an expression.
    A user-supplied ``builder(params) -> DelayPlant`` replaces both (Python API).
    """

    model: str | None = None
    num: tuple = ()
    den: tuple = ()
    delay: str | float = 0.0
    builder: Callable[[Mapping[str, float]], DelayPlant] | None = field(default=None, compare=False)

    def parameter_names(self) -> set[str]:
        if self.builder is not None:
            return set()
        names: set[str] = set()
        if self.model is not None:
            names |= names_in(self.model, "plant.model")
        for key, coeffs in (("num", self.num), ("den", self.den)):
            for i, c in enumerate(coeffs):
                if isinstance(c, str):
                    names |= names_in(c, f"plant.{key}[{i}]")
        if isinstance(self.delay, str):
            names |= names_in(self.delay, "plant.delay")
        return names

    def build(self, params: Mapping[str, float], field: str = "plant") -> DelayPlant:
        return self.build_many([params], field)[0]

    def build_many(self, params: Sequence[Mapping[str, float]], field: str = "plant"
                   ) -> list[DelayPlant]:
        """Every member in one walk of the expression (parameters as arrays), then each
        member's common factors cancelled and its plant validated."""
        if self.builder is not None:
            return [self.builder(p) for p in params]
        if not params:
            return []
        S = len(params)
        cols = {k: np.array([p[k] for p in params], dtype=float) for k in params[0]}
        delay = np.broadcast_to(parse_scalar(self.delay, cols, "plant.delay"), (S,))
        if self.model is not None:
            r = parse_rational(self.model, cols, "plant.model")
            rows, pre = [r.row(i) for i in range(S)], r.cancelled
        else:
            coef = lambda cs, key: np.column_stack([np.broadcast_to(
                parse_scalar(c, cols, f"plant.{key}[{i}]"), (S,)) for i, c in enumerate(cs)])
            num, den = coef(self.num, "num"), coef(self.den, "den")
            rows, pre = [(num[i], den[i]) for i in range(S)], 0
        out = []
        for (n, d), tau in zip(rows, delay):
            n, d, removed = cancel_common(n, d)
            out.append(DelayPlant.from_coefficients(n, d, float(tau), cancelled=pre + removed,
                                                    field=field))
        return out


@dataclass(frozen=True)
class PlantFamily:
    """Nominal parameters plus closed intervals for the uncertain ones.

    Members are the nominal plant, the interval corners and ``n_samples``
    uniform draws from a generator seeded with ``seed``, in that order.
    """

    model: PlantModel
    nominal_params: Mapping[str, float]
    intervals: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    n_samples: int = 32
    seed: int = 0

    @property
    def names(self) -> list[str]:
        return list(self.intervals)

    @property
    def nominal(self) -> DelayPlant:
        return self._nominal

    def __post_init__(self):
        object.__setattr__(self, "_nominal", self.model.build(self.nominal_params))

    def corner_params(self) -> list[dict[str, float]]:
        names = self.names
        if not names:
            return []
        combos = list(itertools.product(*[self.intervals[n] for n in names])) \
            if 2 ** len(names) <= MAX_CORNERS else \
            [tuple(self.intervals[n][b] for n, b in zip(names, bits))
             for bits in np.random.default_rng(self.seed).integers(0, 2, (MAX_CORNERS, len(names)))]
        return [{**self.nominal_params, **dict(zip(names, c))} for c in combos]

    def sample_params(self, n: int | None = None, seed: int | None = None) -> list[dict[str, float]]:
        n = self.n_samples if n is None else n
        names = self.names
        if not names or n <= 0:
            return []
        rng = np.random.default_rng(self.seed if seed is None else seed)
        lo = np.array([self.intervals[k][0] for k in names])
        hi = np.array([self.intervals[k][1] for k in names])
        draws = lo + (hi - lo) * rng.random((n, len(names)))
        return [{**self.nominal_params, **dict(zip(names, row))} for row in draws]

    def member_params(self) -> list[dict[str, float]]:
        """Nominal, corners, then seeded samples."""
        return [dict(self.nominal_params)] + self.corner_params() + self.sample_params()

    def members(self, params: Sequence[Mapping[str, float]] | None = None) -> list[DelayPlant]:
        params = self.member_params() if params is None else list(params)
        try:
            return self.model.build_many(params, field="plant")
        except InputError:
            pass
        for p in params:  # name the first invalid member
            try:
                self.model.build(p, field="plant")
            except InputError as e:
                raise InputError("plant.uncertain", f"family member {dict(p)} is invalid: "
                                 f"{e.problem}") from None
        raise AssertionError("unreachable: the batch failed but every member builds")

    def deltas(self, w: np.ndarray, members: Sequence[DelayPlant] | None = None) -> np.ndarray:
        """``Delta_p(jw)`` for every member, shape (members, len(w)), exact delays."""
        members = self.members() if members is None else members
        pn = self.nominal.freqresp(w)
        return np.array([m.freqresp(w) / pn - 1.0 for m in members])
