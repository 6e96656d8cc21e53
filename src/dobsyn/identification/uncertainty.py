"""The family the data supports, and the configuration that carries it.

One record: the nominal is the fit and the family the box of the parameters' confidence
intervals (``[plant.uncertain]``; dobsyn's family takes its corners and random points).
Several records of one process: one member per record (its own fit), each with the corners
of its gain and delay intervals and the ends of its shape intervals (``[[plant.members]]``),
the nominal fitted to all records at once; the family is what was measured.

A family is never narrower than the data: every record (and every validation record) must
lie inside the envelope of the family's responses widened by ``CONTAIN_SIGMAS`` noise
standard deviations at ``CONTAIN_FRACTION`` of its samples.  When a structure does not
explain the data (correlated residuals, a validation misfit) that fails, and the intervals
are widened by the factors ``WIDENING`` until it holds.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .data import Experiment, noise_level
from .fit import ModelFit
from .response import response

__all__ = ["Member", "bounded", "box_corners", "family_members", "containment", "widened",
           "WIDENING", "CONTAIN_SIGMAS", "CONTAIN_FRACTION"]

#: Envelope margin in noise standard deviations, and the share of samples inside it.
CONTAIN_SIGMAS, CONTAIN_FRACTION = 3.0, 0.99
#: Factors tried on the interval half-widths, in order.
WIDENING = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0, 32.0, 48.0, 64.0, 96.0,
            128.0, 192.0, 256.0)


@dataclass(frozen=True)
class Member:
    """A family member: ``num / den e^{-delay s}`` and where it came from.

    Attributes
    ----------
    num, den : tuple of float
        Coefficients, descending powers of s.
    delay : float
        Dead time.
    origin : str
        What it is (``fit of step1.csv``, ``step1.csv: K high, tau low``).
    """

    num: tuple[float, ...]
    den: tuple[float, ...]
    delay: float
    origin: str


def bounded(fit: ModelFit, name: str, scale: float) -> tuple[float, float]:
    """A parameter's interval, ``scale`` times wider, kept where the model exists: time
    constants and damping above a tenth of their estimate, the delay at or above zero, the
    gain on the side of its sign.

    Parameters
    ----------
    fit : ModelFit
        The fit.
    name : str
        The parameter.
    scale : float
        Widening factor of the confidence half-width.

    Returns
    -------
    tuple of float
        ``(low, high)``.
    """
    lo, hi = fit.interval(name, scale)
    p = fit.params[name]
    if name in ("T", "zeta", "T3"):
        lo = max(lo, 0.1 * p)
    elif name == "tau":
        lo = max(lo, 0.0)
    elif name == "K":
        lo, hi = (max(lo, 0.1 * p), hi) if p > 0 else (lo, min(hi, 0.1 * p))
    return lo, hi


def _member(fit: ModelFit, values: dict, origin: str) -> Member:
    st = fit.structure
    num, den = st.polynomials(np.array([values[p] for p in st.shape]))
    return Member(tuple((values["K"] * num).tolist()), tuple(den.tolist()),
                  float(values["tau"]), origin)


def family_members(fit: ModelFit, scale: float, origin: str) -> list[Member]:
    """The fit, the four corners of its (K, tau) intervals, and each shape parameter at the
    ends of its interval (``scale`` times the confidence half-width).

    Parameters
    ----------
    fit : ModelFit
        A record's fit.
    scale : float
        Widening factor of the intervals.
    origin : str
        The record's name.

    Returns
    -------
    list of Member
        ``1 + 4 + 2 len(shape)`` members.
    """
    p = dict(fit.params)
    out = [_member(fit, p, f"fit of {origin}")]
    k_lo, k_hi = bounded(fit, "K", scale)
    t_lo, t_hi = bounded(fit, "tau", scale)
    for (k, kn), (tau, tn) in itertools.product(((k_lo, "low"), (k_hi, "high")),
                                               ((t_lo, "low"), (t_hi, "high"))):
        out.append(_member(fit, {**p, "K": k, "tau": tau}, f"{origin}: K {kn}, tau {tn}"))
    for name in fit.structure.shape:
        for v, end in zip(bounded(fit, name, scale), ("low", "high"), strict=True):
            out.append(_member(fit, {**p, name: v}, f"{origin}: {name} {end}"))
    return out


def box_corners(fit: ModelFit, scale: float) -> list[Member]:
    """Every corner of the box of ``fit``'s intervals (what dobsyn's family checks first).

    Parameters
    ----------
    fit : ModelFit
        The fit.
    scale : float
        Widening factor of the confidence half-widths.

    Returns
    -------
    list of Member
        ``2 ** len(parameters)`` members.
    """
    names = fit.structure.parameters
    ranges = [bounded(fit, n, scale) for n in names]
    ends = itertools.product(*[((lo, "low"), (hi, "high")) for lo, hi in ranges])
    return [_member(fit, {n: v for n, (v, _) in zip(names, c, strict=True)},
                    "corner: " + ", ".join(f"{n} {e}" for n, (_, e) in zip(names, c,
                                                                            strict=True)))
            for c in ends]


def containment(members: Sequence[Member], exp: Experiment, y0: float, drift: float) -> float:
    """Share of a record's samples inside the family's response envelope widened by
    ``CONTAIN_SIGMAS`` noise standard deviations (:func:`.data.noise_level`).

    Parameters
    ----------
    members : sequence of Member
        The family.
    exp : Experiment
        The record.
    y0, drift : float
        The record's operating point and drift (from its fit).

    Returns
    -------
    float
        In [0, 1].
    """
    ys = np.array([response(np.array(m.num), np.array(m.den), m.delay, exp.t, exp.v,
                            exp.hold) for m in members])
    base = y0 + drift * (exp.t - exp.t[0])
    margin = CONTAIN_SIGMAS * noise_level(exp.y)
    inside = (exp.y >= base + ys.min(axis=0) - margin) & (exp.y <= base + ys.max(axis=0) + margin)
    return float(np.mean(inside))


def widened(build: Callable[[float], Any], checks: Sequence[tuple[Any, float, float]]
            ) -> tuple[float, float]:
    """The first factor of ``WIDENING`` whose family contains every record.

    Parameters
    ----------
    build : callable
        ``scale -> members``.
    checks : sequence of (Experiment, y0, drift)
        The records to contain.

    Returns
    -------
    tuple of float
        ``(factor, least containment)``; the last factor if none suffices.
    """
    for scale in WIDENING:
        members = build(scale)
        worst = min(containment(members, e, y0, b) for e, y0, b in checks)
        if worst >= CONTAIN_FRACTION:
            break
    return scale, worst
