"""Q-filter synthesis engines, and what every engine's result carries."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol, runtime_checkable

import control

from ..engines import ENGINES
from ..loop import QFilter

__all__ = ["SynthesisResult", "EngineResult", "ENGINES"]


@runtime_checkable
class SynthesisResult(Protocol):
    """The record every engine returns (``HinfResult``, ``ConvexResult``, ``FixedResult``,
    ``FspResult``) and :func:`dobsyn.load_design` reads back (``StoredSynthesis``): what
    design.json stores of a synthesis, whichever engine made it.

    Attributes
    ----------
    engine : str
        The engine's name, one of :data:`ENGINES`.
    rolloff : control.TransferFunction
        ``Gr = 1/(eps s + 1)^rho``, the exact factor of ``Q = A Gr R``.
    wb : float or None
        The W_S bandwidth the engine designed for (None where it has none).
    gamma : float or None
        The H-infinity level reached (None for engines without one).
    pade_order, pade_error : int or None, float or None
        The Padé order of the synthesis and its exact-delay check (docs/method.md Eq. 13);
        None for the engines that carry the delay exactly.
    full_order : int
        Order of R before reduction.
    """

    # read-only members: the records are frozen dataclasses
    @property
    def engine(self) -> str: ...
    @property
    def rolloff(self) -> control.TransferFunction: ...
    @property
    def wb(self) -> float | None: ...
    @property
    def gamma(self) -> float | None: ...
    @property
    def pade_order(self) -> int | None: ...
    @property
    def pade_error(self) -> float | None: ...
    @property
    def full_order(self) -> int: ...


@dataclass(frozen=True, kw_only=True)
class EngineResult:
    """The fields every engine's design declares once (:class:`SynthesisResult`'s), with
    the class attributes each engine sets; ``HinfResult``, ``ConvexResult``,
    ``FixedResult`` and ``FspResult`` add their own.

    Attributes
    ----------
    qfilter : QFilter
        ``Q = A Gr R`` and ``Q Pn^-1`` as exact factors.
    rolloff : control.TransferFunction
        ``Gr = 1/(eps s + 1)^rho``, the exact factor of ``Q = A Gr R``.
    wb : float or None
        The W_S bandwidth designed for, in rad per time unit (None where there is none).
    gamma : float or None
        The H-infinity level reached, or the convex objective's value in its place (None
        for the fixed forms and the FSP).
    pade_order : int or None
        The Padé order of the synthesis (None where the delay is exact).
    pade_error : float or None
        Its exact-delay check (docs/method.md Eq. 13).
    full_order : int
        Order of R before reduction.
    engine : str
        Class attribute: the engine's name, one of :data:`ENGINES`.
    stopped_by : str
        Class attribute: what stops a design of this engine when no user limit binds (the
        summary's words).
    """

    engine: ClassVar[str]
    stopped_by: ClassVar[str]
    qfilter: QFilter
    rolloff: control.TransferFunction
    wb: float | None = None
    gamma: float | None = None
    pade_order: int | None = None
    pade_error: float | None = None
    full_order: int = 0

    def describe(self, time_unit: str = "s") -> str:
        """The summary's words for this engine's Q (each engine says its own).

        Parameters
        ----------
        time_unit : str, optional
            The model's time unit.

        Returns
        -------
        str
            One phrase.
        """
        raise NotImplementedError(type(self).__name__)
