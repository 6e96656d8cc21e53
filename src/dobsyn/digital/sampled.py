"""The certificates of the sampled loop: every certificate of :mod:`dobsyn.certificates`
that depends on the loop, recomputed on the unit circle against the ZOH-sampled family
(``M_d = 1 - Hq + Hqp Pd``, the discrete counterpart of docs/method.md Eq. 5), plus the
stored sections' realization error and roundoff bound.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..certificates import DC_TOL
from ..lti import (
    CRITICAL_DISTANCE,
    characteristic_band,
    first_crossing,
    frequency_grid,
    refined_max,
    removable_at_zero,
    winding_number,
)
from ..options import BANDWIDTH_LEVEL, LIMIT_TOL
from ..plant import DelayPlant
from ..units import rate, with_seconds
from .discretization import (
    DiscreteFilters,
    origin_zeros,
    w_series,
    zoh_sampler,
)
from .realization import Roundoff, describe, roundoff, section_pole_radius

__all__ = ["SampledCertificates", "certify_sampled", "roots_json", "SECTIONS_TOL",
           "ROUNDOFF_LIMIT"]

#: largest relative deviation of the second-order sections from the exact discretization
#: that a deployed filter may have (checked on the frequency grid)
SECTIONS_TOL = 1e-6
#: largest roundoff bound at u, per unit peak of y, u and u_r, a deployed filter may have
#: (0.1 % of the signal range: the resolution of a 10-bit actuator)
ROUNDOFF_LIMIT = 1e-3


def roots_json(roots: Iterable[complex]) -> list:
    """Complex roots as ``[[re, im], ...]`` (JSON has no complex numbers).

    Parameters
    ----------
    roots : array_like
        The roots.

    Returns
    -------
    list
        One ``[re, im]`` pair per root.
    """
    return [[float(np.real(r)), float(np.imag(r))] for r in roots]


@dataclass(frozen=True)
class SampledCertificates:
    """Certificates of the sampled loop (module docstring), beside the continuous ones.

    ``family_worst_rs = max_p max_w |M_d - 1| = max |Hqp Pd - Hq|`` is the sampled
    counterpart of ``max |Delta_p Q'|``; ``nominal_mismatch = max |M_d - 1|`` of the nominal
    model (exactly 0 in continuous time).  Stability: winding of ``M_d(e^{jw Ts})`` around
    0 over the unit circle for every member (all blocks are stable and ``M_d(inf) = 1``, so
    zero winding means no closed-loop pole outside the unit circle).

    Attributes
    ----------
    ts : float
        Sample time.
    nyquist_frequency : float
        ``pi/ts``.
    prewarp_frequency : float or None
        Tustin's prewarping frequency (None: none).
    removed_modes : tuple
        Modes of R too fast for ts, residualized.
    q_dc : float
        ``Hq(1)``.
    loop_dc : float
        ``Hqp(1) Pd(1)``.
    noise_gain : float
        ``max |Hqp|`` on the unit circle (for a stable realisation ``max |Hqp Du/E|``, the
        sampled ``Du/E`` of the winding's normaliser: the gain from the measurement to the
        command in the closed loop, ``Q Pn^-1`` as for Fig. 1).
    continuous_noise_gain : float
        The continuous design's.
    family_worst_rs : float
        ``max_p max_w |M_d - 1|``.
    continuous_family_worst_rs : float
        The continuous design's ``max |Delta_p Q'|``.
    nominal_mismatch : float
        ``max |M_d - 1|`` of the nominal model.
    family_members_checked : int
        Members sampled and checked.
    family_all_stable : bool
        Every ``M_d`` winds 0 times around 0.
    family_unstable_members : tuple
        Indices of those that do not.
    family_min_abs_m : float
        ``min_p min_w |M_d|``.
    disturbance_bandwidth : float or None
        First w where ``|1 - Hq| = 1/sqrt 2``.
    continuous_disturbance_bandwidth : float or None
        The continuous design's.
    realization_error : float
        The sections against the exact discretization, relative.
    precision : str
        ``"double"`` or ``"single"``.
    realization : str
        The sections' form (``"df2t"`` or ``"delta"``).
    section_pole_radius : float
        The largest pole radius of the sections.
    roundoff : Roundoff or None
        The roundoff bound at u (None: not computed).
    origin_interpolation : float
        Where ``Hqp`` keeps an integrating plant's ``m`` zeros at the origin (Fig. 1),
        ``max_j |h_j| / (1 + C(q_delay, j))`` over ``j = 1 .. m``, ``h_j`` the coefficients of
        the deployed ``Hq`` in ``w = 1 - z^{-1}`` (:func:`~dobsyn.digital.discretization.w_series`):
        ``1 - Hq = O((z - 1)^{m+1})``, the sampled loop offset-free after a step load, when it
        is 0 (docs/method.md Eq. 35); there ``loop_dc`` is the limit ``M_d(1)``, not required
        to be 1. 0 otherwise: the stable realisation (Eq. 30) feeds ``y`` back at DC through
        ``R_E``, and ``Hq(1) = 1`` is then all a step load needs.
    integrating : bool
        Whether ``Hqp`` keeps the plant's zeros at the origin (Fig. 1 on an integrating plant).

    Examples
    --------
    The certificates of the design sampled at 10 ms (:meth:`dobsyn.DiscreteDOB.from_design`):

    >>> import dobsyn
    >>> spec = dobsyn.loads_config('[plant]\\nnum = [1.0]\\nden = [1.0, 1.0]\\ndelay = 0.5\\n'
    ...                            '[design]\\nengine = "hinf"')
    >>> d = dobsyn.design(spec)
    >>> c = dobsyn.DiscreteDOB.from_design(d, 0.01).certificates
    >>> c.failures(), c.ts, c.family_all_stable
    ([], 0.01, True)
    """

    ts: float
    nyquist_frequency: float
    prewarp_frequency: float | None
    removed_modes: tuple
    q_dc: float
    loop_dc: float
    noise_gain: float
    continuous_noise_gain: float
    family_worst_rs: float
    continuous_family_worst_rs: float
    nominal_mismatch: float
    family_members_checked: int
    family_all_stable: bool
    family_unstable_members: tuple
    family_min_abs_m: float
    disturbance_bandwidth: float | None
    continuous_disturbance_bandwidth: float | None
    realization_error: float
    precision: str = "double"
    realization: str = "df2t"
    section_pole_radius: float = 0.0
    roundoff: Roundoff | None = None
    origin_interpolation: float = 0.0
    integrating: bool = False

    @property
    def margin_loss(self) -> float:
        """How much of the RS margin sampling costs (positive: lost)."""
        return self.family_worst_rs - self.continuous_family_worst_rs

    def failures(self, rs_target: float = 1.0, noise_gain: float = np.inf) -> list[str]:
        """One line per sampled-loop certificate that fails (the stored sections, the sampled
        family's Nyquist, the RS figure against ``rs_target``, the noise gain against
        ``noise_gain``, the roundoff); empty when every one holds."""
        out = []
        if not self.realization_error <= SECTIONS_TOL:
            out.append(f"the second-order sections deviate {self.realization_error:.2g} from the "
                       "exact discretization")
        if not self.section_pole_radius < 1:
            out.append(f"a section's pole as stored in {self.precision} precision lies at radius "
                       f"{self.section_pole_radius:.9g} >= 1")
        r = self.roundoff
        if r is not None and self.roundoff_per_unit > ROUNDOFF_LIMIT:
            out.append(f"{self.precision}-precision roundoff may reach {self.roundoff_per_unit:.3g}"
                       f" of the signal peak at u (limit {ROUNDOFF_LIMIT:g})")
        if r is not None and not r.settled and self.precision == "single":
            out.append(f"the roundoff bound did not settle within {r.samples} samples (the loop "
                       "is too slow for this Ts in single precision)")
        if abs(self.q_dc - 1) > DC_TOL or (abs(self.loop_dc - 1) > DC_TOL
                                           and not self.integrating):
            out.append(f"DC gains Hq(1) = {self.q_dc:.6g}, Hqp(1) Pd(1) = {self.loop_dc:.6g} != 1")
        if self.origin_interpolation > DC_TOL:
            out.append("DC gains: the sampled Q misses the interpolation at the integrators by "
                       f"{self.origin_interpolation:.3g} (docs/method.md Eq. 35): a step load "
                       "leaves an offset")
        if not self.family_all_stable:
            out.append("the sampled loop is unstable for members "
                       f"{list(self.family_unstable_members)}")
        if self.family_worst_rs > rs_target:
            out.append(f"sampled family worst |M_d - 1| = {self.family_worst_rs:.4g} > RS target "
                       f"{rs_target:.4g} (continuous {self.continuous_family_worst_rs:.4g})")
        if self.noise_gain > noise_gain * (1 + LIMIT_TOL):
            out.append(f"sampled noise gain max |Hqp| = {self.noise_gain:.4g} > {noise_gain:.4g}")
        return out

    @property
    def roundoff_per_unit(self) -> float:
        """The roundoff bound at ``u`` when ``y``, ``u`` and ``u_r`` peak at 1."""
        r = self.roundoff
        return 0.0 if r is None else r.bound(1.0, 1.0, 1.0)

    def arithmetic_failures(self) -> list[str]:
        """The failures another form or precision may cure: sections as stored, roundoff,
        DC gains (the others are the sampled loop's, whatever the arithmetic)."""
        return [f for f in self.failures() if f.startswith(("a section", "single-", "double-",
                                                           "the roundoff", "DC gains"))]

    def to_dict(self) -> dict:
        """dob.json's ``sampled_certificates`` object."""
        d = asdict(self)
        d["removed_modes"] = roots_json(self.removed_modes)
        d["roundoff"] = None if self.roundoff is None else self.roundoff.to_dict()
        d["family_unstable_members"] = list(self.family_unstable_members)
        d["margin_loss"] = self.margin_loss
        return d

    def summary(self, time_unit: str = "s") -> str:
        """The sampled loop in a few lines: Ts, margins, noise gain, bandwidth, arithmetic.

        Parameters
        ----------
        time_unit : str
            The model's time unit (Ts is also given in seconds when it is another).

        Returns
        -------
        str
            One line per topic.
        """
        def f(x: float | None) -> str:
            return "n/a" if x is None else f"{x:.4g}"
        r = rate(time_unit)
        return "\n".join([
            f"sampled    Ts = {with_seconds(self.ts, time_unit, 'g')} (Nyquist "
            f"{self.nyquist_frequency:.4g} {r}), Tustin prewarped at "
            f"{f(self.prewarp_frequency)} {r}, {len(self.removed_modes)} fast "
            "modes of R residualized",
            f"margin     sampled family worst |M_d - 1| = {self.family_worst_rs:.4g} (continuous "
            f"{self.continuous_family_worst_rs:.4g}, loss {self.margin_loss:+.3g}) over "
            f"{self.family_members_checked} members, "
            + ("all stable" if self.family_all_stable else
               f"UNSTABLE for {list(self.family_unstable_members)}"),
            f"noise      max |Hqp| = {self.noise_gain:.4g} "
            f"(continuous {self.continuous_noise_gain:.4g}); "
            f"nominal mismatch max |M_d - 1| = {self.nominal_mismatch:.3g}; bandwidth "
            f"{f(self.disturbance_bandwidth)} {r} (continuous "
            f"{f(self.continuous_disturbance_bandwidth)})",
            f"arithmetic {self.precision} precision, {describe(self.realization)} sections: pole "
            f"radius <= {self.section_pole_radius:.7g}, DC gains {self.q_dc:.7g} / "
            f"{self.loop_dc:.7g}, roundoff at u <= {self.roundoff_per_unit:.2g} per unit peak of "
            "y, u and u_r",
        ])


def _on_grids(f: Callable[[np.ndarray], np.ndarray]) -> Callable[[ArrayLike], np.ndarray]:
    """``f`` remembering its values on the grids it is called on (a grid is its bytes)."""
    seen: dict[bytes, np.ndarray] = {}

    def g(x: ArrayLike) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        key = x.tobytes()
        if key not in seen:
            seen[key] = f(x)
        return seen[key]
    return g


def _loop_dc(hqp: Callable[[np.ndarray], np.ndarray], loop_nom: Callable[[np.ndarray], np.ndarray],
             norm: Callable[[np.ndarray], np.ndarray], nominal: DelayPlant, origin: int) -> float:
    """``loop_dc`` of :class:`SampledCertificates`: ``Hqp(1) Pd(1)`` times the sampled
    ``Du/E`` at DC. With ``origin`` poles at the origin moved by the stable realisation it is
    taken in closed form, ``Hqp(1) K Ts^m / (a Ts)^m`` (the ZOH-sampled ``K/s^m`` has
    ``lim (1 - z^-1)^m Pd = K Ts^m`` whatever the rest of the plant), not extrapolated."""
    zero = np.array([0.0])
    if origin:
        dc = hqp(zero) * nominal.static_gain / nominal.origin_rate ** origin
    else:
        dc = loop_nom(zero)
    return float(np.real(dc * norm(zero))[0])


def _origin_miss(df: DiscreteFilters, m: int) -> float:
    """``origin_interpolation`` of :class:`SampledCertificates`, from the stored sections."""
    if not m:
        return 0.0
    h = w_series(df.q_sections.z_sos(), df.q_delay, m)
    scale = np.array([1.0 + math.comb(df.q_delay, j) for j in range(m + 1)])
    return float(np.max(np.abs(h[1:]) / scale[1:]))


def _unstable_normaliser(nominal: DelayPlant, ts: float) -> Callable[[np.ndarray], np.ndarray]:
    """``w -> N(e^{jw Ts})``, the sampled ``Du/E`` of the poles in the open right half-plane
    that brings the stable realisation's characteristic function ``1 - Hq + Hqp Pd`` (about
    ``E/Du`` nominally) to about 1 (with :func:`_origin_normaliser`): for a real pole ``p``
    the allpass ``(1 - a z^-1)/(a - z^-1)``, ``a = e^{p Ts}`` (modulus 1 on the unit circle, -1
    at ``z = 1``, as ``(s - p)/(s + p)`` is on the axis), for a pair the matched
    ``(1 - a z^-1)(1 - conj(a) z^-1)/(1 - e^{-|p| Ts} z^-1)^2`` with its DC gain made the
    continuous one. Its zeros outside the unit circle take the place of the plant's unstable
    poles in the winding count, so that ``M_d`` winds 0 times exactly when the member's sampled
    loop is stable (docs/method.md 15.5); 1 for a plant without unstable poles."""
    poles = [p for p in nominal.unstable_poles if p.imag >= 0]

    def norm(w: np.ndarray) -> np.ndarray:
        zi = np.exp(-1j * np.asarray(w, float) * ts)
        out = np.ones(zi.shape, complex)
        for p in poles:
            a = np.exp(p * ts)
            if p.imag == 0:
                out *= (1 - a * zi) / (a - zi)
                continue
            b = np.exp(-abs(p) * ts)
            dc = (1 - b) ** 2 / abs(1 - a) ** 2   # the continuous pair is 1 at s = 0
            out *= dc * (1 - a * zi) * (1 - np.conj(a) * zi) / (1 - b * zi) ** 2
        return out
    return norm


def _origin_normaliser(nominal: DelayPlant, ts: float, m: int
                       ) -> Callable[[np.ndarray], np.ndarray]:
    """``w -> O(e^{jw Ts})``, the sampled ``s^m/(s + a)^m`` of the ``m`` poles at the origin
    that the stable realisation moved to ``-a`` (:attr:`~dobsyn.plant.DelayPlant.origin_rate`):
    ``((1 - z^-1)/(1 - (1 - a Ts) z^-1))^m``, the inverse of ``E/Du = 1 + a/s`` as the held
    FIR samples it (``a/s``'s impulse response summed over each sample,
    ``a Ts z^-1/(1 - z^-1)``; exact for ``m = 1``), so that the nominal ``M_d`` keeps no
    ``a Ts`` of gain error up to the Nyquist frequency. Its zero at ``z = 1`` meets the pole of
    every member's ``Pd`` there, so that ``M_d(1)`` is finite and, nominally, 1 (near
    ``z = 1``, ``O = ((1 - z^-1)/(a Ts))^m`` and ``Hqp(1) lim (1 - z^-1)^m Pd = R_E(0) K
    Ts^m``). 1 for ``m = 0`` (a stable plant, or Fig. 1's ``Hqp``, which keeps the plant's
    zeros)."""
    step = nominal.origin_rate * ts

    def norm(w: np.ndarray) -> np.ndarray:
        zi = np.exp(-1j * np.asarray(w, float) * ts)
        return ((1 - zi) / (1 - (1 - step) * zi)) ** m
    return norm


@np.errstate(over="ignore", invalid="ignore", divide="ignore")   # non-finite M_d: not certified
def certify_sampled(df: DiscreteFilters, nominal: DelayPlant, members: Sequence[DelayPlant],
                    continuous: Mapping[str, Any], points: int = 3000,
                    with_roundoff: bool = True, stop_above: float | None = None
                    ) -> SampledCertificates:
    """The sampled-loop certificates of ``df`` against the ZOH-sampled ``members``.

    ``continuous`` holds the continuous design's ``noise_gain``, ``family_worst_rs`` and
    ``disturbance_bandwidth`` (as in design.json) for the comparison.  Frequencies run from
    the plant's characteristic band up to the Nyquist frequency, where ``M_d`` is real.

    Parameters
    ----------
    df : DiscreteFilters
        The discrete Q e^{-taun s}, Q Pn^{-1} and prefilter.
    nominal : DelayPlant
        The nominal plant.
    members : sequence of DelayPlant
        The members sampled and checked (Nyquist of each ``M_d``).
    continuous : mapping of str to float or None
        The continuous design's figures.
    points : int, optional
        Frequency grid size.
    with_roundoff : bool, optional
        Also bound the roundoff of the target's arithmetic (:func:`~dobsyn.realization.roundoff`).
    stop_above : float, optional
        Stop at the first member that is unstable or whose ``max |M_d - 1|`` exceeds this (the
        certificate then covers the members checked so far, and fails).

    Returns
    -------
    SampledCertificates
        Stability of every member, RS margin, noise gain and bandwidth of the sampled loop,
        and their loss against the continuous design.
    """
    ts, wn = df.ts, df.nyquist
    lo = min(characteristic_band(nominal)[0], wn / 1e4)
    w = frequency_grid((lo, wn), points)
    # every member's M_d is evaluated on the same grids: the filters' responses once per grid
    hq, hqp = _on_grids(df.q_freqresp), _on_grids(df.qp_freqresp)
    # the poles at the origin the stable realisation moved (Fig. 1's Hqp keeps its zeros)
    fig1 = origin_zeros(df.continuous.q_over_pn_factors)
    at_origin = _origin_normaliser(nominal, ts, nominal.integrators - fig1)
    # on an integrating plant Hqp Pd is 0 or 1/(z - 1)^m times infinity at z = 1: its limit
    def loop_of(pd: Callable[[np.ndarray], np.ndarray]
                ) -> Callable[[np.ndarray], np.ndarray]:   # Hqp Pd of one member, its sampler
        return removable_at_zero(lambda x: hqp(x) * pd(x) * at_origin(x), 1e-5 / ts)
    loops = [loop_of(zoh_sampler(p, ts)) for p in members]
    norm = _unstable_normaliser(nominal, ts)
    m_of = [lambda x, g=g: ((1 - hq(x)) * at_origin(x) + g(x)) * norm(x) for g in loops]
    pd_nom = zoh_sampler(nominal, ts)
    loop_nom = loop_of(pd_nom)
    def m_nom(x: np.ndarray) -> np.ndarray:
        return ((1 - hq(x)) * at_origin(x) + loop_nom(x)) * norm(x)

    worst, unstable, min_m, checked = 0.0, [], np.inf, 0
    for i, m in enumerate(m_of):
        worst = max(worst, refined_max(lambda x, m=m: np.abs(m(x) - 1), w)[0])
        n_wind, mm = winding_number(m, (lo, wn), points)
        min_m = min(min_m, mm)
        checked += 1
        if n_wind != 0 or mm <= CRITICAL_DISTANCE:
            unstable.append(i)
        if stop_above is not None and (unstable or worst > stop_above):
            break   # failed already: a sample-time search needs no more members
    zero = np.array([0.0])
    def sens(x: np.ndarray) -> np.ndarray:   # |1 - Q'| (a stable realisation's times Du/E)
        return np.abs((1 - hq(x)) * at_origin(x) * norm(x) / m_nom(x))
    return SampledCertificates(
        ts=ts, nyquist_frequency=wn, prewarp_frequency=df.prewarp,
        removed_modes=df.removed_modes,
        q_dc=float(np.real(hq(zero)[0])),
        loop_dc=_loop_dc(hqp, loop_nom, norm, nominal, nominal.integrators - fig1),
        noise_gain=refined_max(lambda x: np.abs(hqp(x) * at_origin(x) * norm(x)), w)[0],
        continuous_noise_gain=float(continuous["noise_gain"]),
        family_worst_rs=float(worst),
        continuous_family_worst_rs=float(continuous["family_worst_rs"]),
        nominal_mismatch=refined_max(lambda x: np.abs(m_nom(x) - 1), w)[0],
        family_members_checked=checked, family_all_stable=not unstable,
        family_unstable_members=tuple(unstable), family_min_abs_m=float(min_m),
        disturbance_bandwidth=first_crossing(sens, BANDWIDTH_LEVEL, w),
        continuous_disturbance_bandwidth=continuous.get("disturbance_bandwidth"),
        realization_error=df.realization_error, precision=df.precision,
        realization=df.form,
        section_pole_radius=section_pole_radius(df.q_sections, df.qp_sections),
        origin_interpolation=_origin_miss(df, fig1),
        integrating=bool(fig1),
        roundoff=(roundoff(df.q_sections, df.q_delay, df.qp_sections, pd_nom, ts,
                           df.fir_stored) if with_roundoff else None))
