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
        if self.builder is not None:
            return self.builder(params)
        delay = parse_scalar(self.delay, params, "plant.delay")
        if self.model is not None:
            r = parse_rational(self.model, params, "plant.model")
            num, den, pre = r.num, r.den, r.cancelled
        else:
            pre = 0
            num = np.array([parse_scalar(c, params, f"plant.num[{i}]")
                            for i, c in enumerate(self.num)])
            den = np.array([parse_scalar(c, params, f"plant.den[{i}]")
                            for i, c in enumerate(self.den)])
        num, den, removed = cancel_common(num, den)
        return DelayPlant.from_coefficients(num, den, delay, cancelled=pre + removed, field=field)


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
        out = []
        for i, p in enumerate(self.member_params() if params is None else params):
            try:
                out.append(self.model.build(p, field="plant"))
            except InputError as e:
                raise InputError("plant.uncertain", f"family member {dict(p)} is invalid: "
                                 f"{e.problem}") from None
        return out

    def deltas(self, w: np.ndarray, members: Sequence[DelayPlant] | None = None) -> np.ndarray:
        """``Delta_p(jw)`` for every member, shape (members, len(w)), exact delays."""
        members = self.members() if members is None else members
        pn = self.nominal.freqresp(w)
        return np.array([m.freqresp(w) / pn - 1.0 for m in members])
