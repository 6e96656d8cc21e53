"""Parametric plant models and the uncertain plant family.

docs/method.md section 1: every member is ``P e^{-tau s} = Pn e^{-taun s} (1 + Delta_p)``, so

    Delta_p(jw) = P(jw) e^{-jw tau} / (Pn(jw) e^{-jw taun}) - 1        (delays exact)
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .expr import cancel_common, names_in, parse_rational, parse_scalar, polynomial_roots
from .measured import MeasuredPlant
from .plant import DelayPlant

__all__ = ["PlantModel", "PlantFamily", "deltas", "MAX_CORNERS", "GAIN", "DELAY", "MEMBER",
           "RELATIVE_NOMINAL", "relative_intervals", "envelope", "radii",
           "with_measured_points"]

#: Above this many uncertain parameters corners are subsampled (2**10 members).
MAX_CORNERS = 1024

#: Reserved parameter names of relative uncertainty: a factor on the rational part (its gain)
#: and an offset, in the model's time unit, added to the delay; both 1 and 0 for the nominal plant.
GAIN, DELAY = "gain_factor", "delay_offset"
#: Reserved parameter naming an explicit family member (1, 2, ...; 0 is the nominal plant).
MEMBER = "member"
RESERVED = (GAIN, DELAY, MEMBER)
#: Values of the relative-uncertainty parameters for the nominal plant.
RELATIVE_NOMINAL = {GAIN: 1.0, DELAY: 0.0}


def relative_intervals(relative: Mapping[str, float], plant: DelayPlant
                       ) -> dict[str, tuple[float, float]]:
    """Intervals of :data:`GAIN` and :data:`DELAY` for relative half-widths ``gain`` and ``delay``.

    ``k P(s) e^{-(taun + dtau) s}`` with ``k in [1 - gain, 1 + gain]`` and
    ``dtau in [-delay taun, +delay taun]``.  A delay-free plant
    (:attr:`~dobsyn.plant.DelayPlant.delay_free`) gets an unmodelled delay
    ``dtau in [0, delay / max|p|]`` instead, a fraction of the fastest modelled time
    constant: a relative range of a zero delay would be empty, and a model without any
    high-frequency uncertainty would let the DOB bandwidth grow without bound.

    Parameters
    ----------
    relative : mapping of str to float
        ``{"gain": g, "delay": d}``, either may be missing.
    plant : DelayPlant
        The nominal plant.

    Returns
    -------
    dict of str to tuple of float
        The reserved parameter names and their intervals.

    References
    ----------
    S. Skogestad and I. Postlethwaite, *Multivariable Feedback Control*, 2nd ed., Wiley, 2005,
    section 7.4 (Eq. 7.26), where the delay range also stands for neglected fast dynamics.
    """
    out: dict[str, tuple[float, float]] = {}
    g = float(relative.get("gain", 0.0))
    if g > 0:
        out[GAIN] = (1.0 - g, 1.0 + g)
    d = float(relative.get("delay", 0.0))
    if d > 0:
        out[DELAY] = ((0.0, d / plant.fastest_rate) if plant.delay_free
                      else (-d * plant.delay, d * plant.delay))
    return out


@dataclass(frozen=True)
class PlantModel:
    """A plant written as an expression (or coefficient lists) of named parameters.

    Exactly one of ``model`` and (``num``, ``den``) is given; coefficients may be
    numbers or parameter expressions.  ``delay`` is a number or an expression.
    A user-supplied ``builder(params) -> DelayPlant`` replaces both (Python API).

    Attributes
    ----------
    model : str or None
        The expression of ``P(s)`` in s and the parameters (or None).
    num : tuple
        Numerator coefficients, numbers or parameter expressions (descending powers).
    den : tuple
        Denominator coefficients, the same.
    delay : str | float
        The delay, a number or an expression.
    builder : Callable[[Mapping[str, float]], DelayPlant] or None
        ``builder(params) -> DelayPlant``, replacing both (Python API).

    Examples
    --------
    A first-order lag with dead time by its parameters' names:

    >>> import dobsyn
    >>> m = dobsyn.PlantModel(model="K/(T*s + 1)", delay="tau")
    >>> p = m.build({"K": 2.0, "T": 3.0, "tau": 0.5})
    >>> p.dc_gain, p.delay
    (2.0, 0.5)
    """

    model: str | None = None
    num: tuple = ()
    den: tuple = ()
    delay: str | float = 0.0
    builder: Callable[[Mapping[str, float]], DelayPlant] | None = field(default=None, compare=False)

    def parameter_names(self) -> set[str]:
        """The names the expression or coefficients use (none for a builder)."""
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
        """The plant at the parameter values ``params`` (``field`` names it in errors)."""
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
        gain = cols.pop(GAIN, np.ones(S))
        delay = np.broadcast_to(parse_scalar(self.delay, cols, "plant.delay"), (S,)) \
            + cols.pop(DELAY, np.zeros(S))
        if self.model is not None:
            r = parse_rational(self.model, cols, "plant.model")
            rows, pre = [r.row(i) for i in range(S)], r.cancelled
        else:
            def coef(cs: Sequence[str | float], key: str) -> np.ndarray:
                return np.column_stack([
                    np.broadcast_to(parse_scalar(c, cols, f"plant.{key}[{i}]"), (S,))
                    for i, c in enumerate(cs)])
            num, den = coef(self.num, "num"), coef(self.den, "den")
            rows, pre = [(num[i], den[i]) for i in range(S)], 0
        nums = [k * n for (n, _), k in zip(rows, gain, strict=False)]
        dens = [d for _, d in rows]
        zeros, poles = polynomial_roots(nums), polynomial_roots(dens)
        out = []
        for n, d, tau, z, p in zip(nums, dens, delay, zeros, poles, strict=False):
            n, d, removed = cancel_common(n, d, roots=(z, p))
            out.append(DelayPlant.from_coefficients(n, d, float(tau), cancelled=pre + removed,
                                                    field=field,
                                                    roots=None if removed else (z, p)))
        return out


@dataclass(frozen=True)
class PlantFamily:
    """Nominal parameters plus closed intervals for the uncertain ones, or an explicit list.

    Members are the nominal plant, the interval corners and ``n_samples`` uniform draws
    from a generator seeded with ``seed``, in that order.  With ``explicit`` members (the
    engineer's identified models, say from several step tests) the family is the nominal
    plant and exactly those, each named by the parameter :data:`MEMBER` = 1, 2, ...;
    intervals and draws are then not used.

    Attributes
    ----------
    model : PlantModel
        The plant as an expression or coefficients of named parameters.
    nominal_params : Mapping[str, float]
        The parameters' nominal values.
    intervals : Mapping[str, tuple[float, float]]
        Closed intervals of the uncertain ones.
    n_samples : int
        Uniform draws besides the nominal and the corners.
    seed : int
        Their seed.
    explicit : tuple[DelayPlant, ...]
        Explicit members (then intervals and draws are not used).

    Examples
    --------
    The gain between 0.8 and 1.2: the nominal, its two corners and 32 seeded draws:

    >>> import dobsyn
    >>> fam = dobsyn.PlantFamily(dobsyn.PlantModel(model="K/(T*s + 1)", delay="tau"),
    ...                          {"K": 1.0, "T": 2.0, "tau": 0.5}, {"K": (0.8, 1.2)})
    >>> len(fam.members()), [round(p.dc_gain, 3) for p in fam.members(fam.corner_params())]
    (35, [0.8, 1.2])
    """

    model: PlantModel
    nominal_params: Mapping[str, float]
    intervals: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    n_samples: int = 32
    seed: int = 0
    explicit: tuple[DelayPlant, ...] = ()
    _nominal: DelayPlant = field(init=False, repr=False, compare=False)

    @property
    def names(self) -> list[str]:
        """The uncertain parameters' names (``member`` for explicit members)."""
        return [MEMBER] if self.explicit else list(self.intervals)

    @property
    def nominal(self) -> DelayPlant:
        """The nominal plant."""
        return self._nominal

    def __post_init__(self) -> None:
        object.__setattr__(self, "_nominal", self.model.build(self.nominal_params))

    def corner_params(self) -> list[dict[str, float]]:
        """The interval corners (subsampled above :data:`MAX_CORNERS`), or the explicit members."""
        if self.explicit:
            return [{**self.nominal_params, MEMBER: float(i)}
                    for i in range(1, len(self.explicit) + 1)]
        names = self.names
        if not names:
            return []
        combos = list(itertools.product(*[self.intervals[n] for n in names])) \
            if 2 ** len(names) <= MAX_CORNERS else \
            [tuple(self.intervals[n][b] for n, b in zip(names, bits, strict=False))
             for bits in np.random.default_rng(self.seed).integers(0, 2, (MAX_CORNERS, len(names)))]
        return [{**self.nominal_params, **dict(zip(names, c, strict=False))} for c in combos]

    def sample_params(self, n: int | None = None,
                      seed: int | None = None) -> list[dict[str, float]]:
        """``n`` seeded uniform draws from the intervals (none for an explicit family)."""
        return self.sample_rows(0, self.n_samples if n is None else n, seed)

    def sample_rows(self, first: int, count: int, seed: int | None = None
                    ) -> list[dict[str, float]]:
        """Draws ``first .. first + count - 1`` of :meth:`sample_params`, the same numbers for
        any ``n`` above them, without drawing the ones before: the generator (PCG64) is
        advanced past them, one 64-bit output per uniform double.  A worker builds its chunk
        of a million-member Monte Carlo this way.

        Parameters
        ----------
        first : int
            Index of the first draw.
        count : int
            Number of draws.
        seed : int, optional
            Seed of the draws (default the family's).

        Returns
        -------
        list of dict
            The draws' parameters (none for an explicit family).
        """
        names = self.names
        if not names or count <= 0 or self.explicit:
            return []
        bits = np.random.PCG64(self.seed if seed is None else seed)   # default_rng's stream
        bits.advance(first * len(names))
        rng = np.random.Generator(bits)
        lo = np.array([self.intervals[k][0] for k in names])
        hi = np.array([self.intervals[k][1] for k in names])
        draws = lo + (hi - lo) * rng.random((count, len(names)))
        return [{**self.nominal_params, **dict(zip(names, row, strict=False))} for row in draws]

    def member_params(self) -> list[dict[str, float]]:
        """Nominal, corners, then seeded samples."""
        return [dict(self.nominal_params)] + self.corner_params() + self.sample_params()

    def members(self, params: Sequence[Mapping[str, float]] | None = None) -> list[DelayPlant]:
        """The plants of ``params`` (default :meth:`member_params`), validated."""
        params = self.member_params() if params is None else list(params)
        index = [int(p.get(MEMBER, 0)) for p in params]
        built = iter(self._build([p for p, i in zip(params, index, strict=False) if i == 0]))
        out = [self.explicit[i - 1] if i else next(built) for i in index]
        for p, m in zip(params, out, strict=True):
            # Delta, the Nyquist count and the small-gain bound hold for members with the
            # nominal's integrators and number of unstable poles (docs/method.md 15.5)
            where = (f"plant.members[{int(p[MEMBER]) - 1}]" if p.get(MEMBER)
                     else "plant.uncertain")
            if m.integrators != self.nominal.integrators:
                raise InputError(where, f"a member with {m.integrators} pole(s) at the origin, "
                                 f"the nominal has {self.nominal.integrators}: the family must "
                                 "keep the integrators (docs/method.md section 15)")
            if m.unstable_poles.size != self.nominal.unstable_poles.size:
                raise InputError(where, f"a member with {m.unstable_poles.size} unstable "
                                 f"pole(s), the nominal has {self.nominal.unstable_poles.size}: "
                                 "the family must keep the number of unstable poles "
                                 "(docs/method.md section 15.5)")
        return out

    def _build(self, params: list[Mapping[str, float]]) -> list[DelayPlant]:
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
        return deltas(self.nominal, self.members() if members is None else members, w)


def deltas(plant: DelayPlant, members: Sequence[DelayPlant], w: np.ndarray) -> np.ndarray:
    """``Delta_p(jw) = P_p e^{-jw tau_p} / (Pn e^{-jw taun}) - 1`` of every member, shape
    (members, len(w)), exact delays (docs/method.md Eq. 4).

    Parameters
    ----------
    plant : DelayPlant
        The nominal.
    members : sequence of DelayPlant
        The members.
    w : numpy.ndarray
        Frequencies, rad per time unit.

    Returns
    -------
    numpy.ndarray
        One row per member.
    """
    pn = _comparable_response(plant, plant, w)   # once, not once a member
    return np.array([_comparable_response(plant, m, w) / pn - 1.0 for m in members])


def _comparable_response(plant: DelayPlant, member: DelayPlant, w: np.ndarray) -> np.ndarray:
    """The member's response as :func:`relative_deviation` compares it with the nominal's:
    without the integrators the family keeps (finite at ``w = 0``), else whole."""
    return member.rest_freqresp(w) if plant.integrators else member.freqresp(w)


def relative_deviation(plant: DelayPlant, member: DelayPlant, w: np.ndarray) -> np.ndarray:
    """``Delta_p(jw) = P_p e^{-jw tau_p} / (Pn e^{-jw taun}) - 1`` of one member (docs/method.md
    Eq. 2); for plants with the same poles at the origin the ratio of their responses without
    them, finite at ``w = 0`` (the family keeps the integrators, docs/method.md section 15).

    Parameters
    ----------
    plant : DelayPlant
        The nominal.
    member : DelayPlant
        The member.
    w : numpy.ndarray
        Frequencies, rad per time unit.

    Returns
    -------
    numpy.ndarray
        Complex, on ``w``.
    """
    return _comparable_response(plant, member, w) / _comparable_response(plant, plant, w) - 1.0


def radii(plant: DelayPlant, members: Sequence[DelayPlant], w: np.ndarray) -> np.ndarray:
    """``r_p(w) / |Pn(jw)|``: how far each ``Delta_p`` may be from :func:`deltas` (0 for a
    model, the between-point bound of a measured member, :mod:`dobsyn.measured`), shape
    (members, len(w)).

    Parameters
    ----------
    plant : DelayPlant
        The nominal.
    members : sequence of DelayPlant
        The members.
    w : numpy.ndarray
        Frequencies, rad per time unit.

    Returns
    -------
    numpy.ndarray
        One row per member.
    """
    pn = np.abs(plant.freqresp(w))
    return np.array([m.response_radius(w) / pn for m in members])


def envelope(plant: DelayPlant, members: Sequence[DelayPlant], w: np.ndarray) -> np.ndarray:
    """``max_p |Delta_p(jw)| + r_p(w)`` with ``Delta_p = P_p e^{-jw tau_p} / (Pn e^{-jw taun})
    - 1``, exact delays, and ``r_p`` a measured member's between-point bound (:func:`radii`)
    (docs/method.md section 8): the one envelope the W_T fit, the convex and fixed-form limits
    and the baselines' RS margin are all measured with.

    Parameters
    ----------
    plant : DelayPlant
        The nominal.
    members : sequence of DelayPlant
        The members.
    w : numpy.ndarray
        Frequencies, rad per time unit.

    Returns
    -------
    numpy.ndarray
        The envelope at ``w``.
    """
    return np.max(np.abs(deltas(plant, members, w)) + radii(plant, members, w), axis=0)


def with_measured_points(w: np.ndarray, members: Sequence[DelayPlant]) -> np.ndarray:
    """``w`` and every measured frequency of the members (:mod:`dobsyn.measured`) inside its
    range, sorted: a grid on which a limit is held at each measured point exactly.

    Parameters
    ----------
    w : numpy.ndarray
        An increasing grid.
    members : sequence of DelayPlant
        The members; those without data add nothing.

    Returns
    -------
    numpy.ndarray
        ``w`` itself when no member is measured.
    """
    points = [m.w_data for m in members if isinstance(m, MeasuredPlant)]
    if not points:
        return w
    p = np.concatenate(points)
    return np.unique(np.concatenate([w, p[(p >= w[0]) & (p <= w[-1])]]))
