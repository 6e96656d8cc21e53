"""Q-filter synthesis engines, and what every engine's result carries."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    import control

from ..engines import ENGINES

__all__ = ["SynthesisResult", "ENGINES"]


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
