"""Process-model structures with a dead time (the names of MATLAB's ``procest``).

Every structure is ``K N(s) / D(s) e^{-tau s}`` with unit DC gain ``N(0) / D(0) = 1``:

* ``p1d``:  ``K / (T s + 1)``                                   (FOPDT)
* ``p2d``:  ``K / (T^2 s^2 + 2 zeta T s + 1)``                   (SOPDT; real poles for
  zeta >= 1, a complex pair below)
* ``p2dz``: ``K (Tz s + 1) / (T^2 s^2 + 2 zeta T s + 1)``       (one zero: Tz < 0 is the
  right-half-plane zero of an inverse response, Tz > 0 an overshoot)
* ``p3dz``: ``K (Tz s + 1) / ((T3 s + 1)(T^2 s^2 + 2 zeta T s + 1))``  (a chosen higher order)

and, for a process that integrates (a level, a position, a pressure in a closed volume:
the record ramps and never settles), ``K e^{-tau s} / (s D(s))`` with ``D(0) = 1``, ``K``
the output's rate per unit input (MATLAB ``procest``'s ``I`` suffix):

* ``p0di``: ``K / s``                                          (integrator with dead time)
* ``p1di``: ``K / (s (T s + 1))``                              (and one lag)

They are fitted only when named (``--structure p1di``): a record too short to show a slow
lag settle is not taken for an integrator.

The gain ``K`` enters the response linearly and is solved for with the operating point
(variable projection, :mod:`dobsyn.identification.fit`); the *shape* parameters and ``tau``
are searched.  Shape parameters are searched as ``log T``, ``log zeta``, ``Tz / T`` and
``log T3`` so that the search is the same at every time scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Structure", "STRUCTURES", "AUTO_CANDIDATES"]


@dataclass(frozen=True)
class Structure:
    """One model structure.

    Attributes
    ----------
    name : str
        Short name (``p1d``, ``p2d``, ``p2dz``, ``p3dz``, ``p0di``, ``p1di``).
    title : str
        What it is, in words.
    model : str
        The transfer function without delay in dobsyn's expression language (the
        ``[plant] model`` of a configuration), in the parameters ``K`` and ``shape``.
    shape : tuple of str
        Names of the shape parameters, in search order.
    simpler : str or None
        The structure this one reduces to when its extra parameter is not resolved.
    integrating : bool
        ``K / (s D(s))``: a pole at the origin, ``K`` a rate.
    """

    name: str
    title: str
    model: str
    shape: tuple[str, ...]
    simpler: str | None
    integrating: bool = False

    @property
    def parameters(self) -> tuple[str, ...]:
        """All parameter names: ``K``, the shape, ``tau``."""
        return ("K", *self.shape, "tau")

    def polynomials(self, shape: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit-gain numerator and denominator (descending powers of s) at shape values.

        Parameters
        ----------
        shape : numpy.ndarray
            Values of :attr:`shape`, in order.

        Returns
        -------
        tuple of numpy.ndarray
            ``(num, den)``.
        """
        v = dict(zip(self.shape, np.asarray(shape, float), strict=True))
        if "zeta" in v:
            den = np.array([v["T"] ** 2, 2 * v["zeta"] * v["T"], 1.0])
        elif "T" in v:
            den = np.array([v["T"], 1.0])
        else:
            den = np.array([1.0])
        if "T3" in v:
            den = np.polymul([v["T3"], 1.0], den)
        if self.integrating:
            den = np.append(den, 0.0)   # times s
        num = np.array([v["Tz"], 1.0]) if "Tz" in v else np.array([1.0])
        return num, den

    def to_search(self, shape: np.ndarray) -> np.ndarray:
        """Shape values -> search variables (``log T``, ``log zeta``, ``Tz / T``, ``log T3``)."""
        v = dict(zip(self.shape, np.asarray(shape, float), strict=True))
        return np.array([v[p] / v["T"] if p == "Tz" else np.log(v[p]) for p in self.shape])

    def from_search(self, z: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`to_search`."""
        t = np.exp(z[0]) if self.shape else 1.0   # T leads every shape that has one
        return np.array([z[i] * t if p == "Tz" else np.exp(z[i])
                         for i, p in enumerate(self.shape)])

    def positive(self) -> tuple[bool, ...]:
        """Which shape parameters must stay positive (all but ``Tz``)."""
        return tuple(p != "Tz" for p in self.shape)


STRUCTURES: dict[str, Structure] = {s.name: s for s in (
    Structure("p1d", "first order with dead time (FOPDT)", "K/(T*s + 1)", ("T",), None),
    Structure("p2d", "second order with dead time (SOPDT)",
              "K/(T**2*s**2 + 2*zeta*T*s + 1)", ("T", "zeta"), "p1d"),
    Structure("p2dz", "second order with a zero and dead time",
              "K*(Tz*s + 1)/(T**2*s**2 + 2*zeta*T*s + 1)", ("T", "zeta", "Tz"), "p2d"),
    Structure("p3dz", "third order with a zero and dead time",
              "K*(Tz*s + 1)/((T3*s + 1)*(T**2*s**2 + 2*zeta*T*s + 1))",
              ("T", "zeta", "Tz", "T3"), "p2dz"),
    Structure("p0di", "integrator with dead time", "K/s", (), None, integrating=True),
    Structure("p1di", "integrator and one lag with dead time", "K/(s*(T*s + 1))", ("T",),
              "p0di", integrating=True),
)}

#: What ``--structure auto`` chooses among (a higher order only when asked for).
AUTO_CANDIDATES = ("p1d", "p2d", "p2dz")
