"""The DOB as a discrete filter at a sample time Ts, and the certificates of the sampled loop.

The rooms: :mod:`~dobsyn.digital.discretization` (the two filters at Ts),
:mod:`~dobsyn.digital.realization` (second-order sections in a form and precision, their
roundoff), :mod:`~dobsyn.digital.sampled` (the sampled-loop certificates),
:mod:`~dobsyn.digital.runtime` (the deployable :class:`DiscreteDOB`) and
:mod:`~dobsyn.digital.sample_time` (the proposed Ts).

::

    u_r[k] ------------------>(+)-- u[k] --[sat]--+---> ua[k], held on [k Ts, (k+1) Ts)
                               ^ -                 |
                               |                   |
                   dhat[k] = qp[k] - q[k]          |
                               |                   |
      q[k]  = (z^{-L} Hq~(z) ua)[k]      <---------+   Q e^{-taun s}: step invariant (ZOH)
      qp[k] = (Hqp(z) y_meas)[k]         <-- y_meas[k] Q Pn^{-1}: Tustin, prewarped

Why these two discretizations:

* The Q path is driven by the held command ``ua``, which *is* piecewise constant, so the
  step-invariant (zero-order-hold) equivalent is exact: ``q[k]`` equals the continuous
  ``(Q e^{-taun s} ua)(k Ts)``.  The delay ``taun = (m + f) Ts`` (whole samples m, fraction
  f in [0, 1)) is kept exactly by the modified z-transform: the held input switches at
  ``f Ts`` inside the step (Franklin, Powell & Workman, *Digital Control of Dynamic
  Systems*, 3rd ed. 1998, section 6.3; Astrom & Wittenmark, *Computer-Controlled
  Systems*, 3rd ed. 1997, section 2.3).  No Thiran or Lagrange approximation is needed.
* The y path is driven by a sampled continuous signal, for which no discretization is
  exact.  Tustin maps the open left half plane onto the open unit disk and the whole
  jw axis onto the unit circle, so it keeps Q Pn^{-1} stable, its DC gain (hence
  ``Q(0) = 1`` offset-free recovery) and its peak gain (the noise bound R4).  It is
  prewarped at the DOB bandwidth w_b, where the loop's cancellation matters most:
  ``s = (w_b / tan(w_b Ts / 2)) (z - 1)/(z + 1)`` (Astrom & Wittenmark section 8.2).

Before discretizing, the poles and zeros of R faster than the Nyquist frequency pi/Ts
are residualized (DC gain kept), as docs/method.md section 6 pitfall 3 demands; A and Gr are
untouched, so Q still vanishes at every RHP zero.  Both filters are realized as
second-order sections: poles mapped exactly (``e^{p Ts}``, bilinear image), zeros of the
ZOH equivalent as invariant zeros (SLICOT AB08ND through python-control), the relative
degree of the Q path carried as a whole-sample delay line of length L.

The sampled loop is certified against the ZOH-sampled family (modified z-transform of
every member, exact delays): ``M_d = 1 - Hq + Hqp Pd`` is the discrete counterpart of
docs/method.md Eq. (5) (nominally ``M = 1 + Q' Delta``), and every certificate of
:mod:`dobsyn.certificates` that depends on the loop is recomputed on the unit circle.
"""

from .discretization import (
    DiscreteFilters,
    discretize,
    dob_bandwidth,
    residualize_fast_modes,
    zoh_freqresp,
    zoh_sampler,
)
from .runtime import STATUS_AUTOMATIC, STATUS_LIMITED, STATUS_MANUAL, DiscreteDOB
from .sample_time import TS_DECADES, TS_SERIES, largest_sample_time
from .sampled import SampledCertificates, certify_sampled

__all__ = ["DiscreteFilters", "DiscreteDOB", "SampledCertificates", "discretize",
           "residualize_fast_modes", "zoh_freqresp", "zoh_sampler", "certify_sampled",
           "dob_bandwidth", "largest_sample_time", "TS_SERIES", "TS_DECADES",
           "STATUS_AUTOMATIC", "STATUS_MANUAL", "STATUS_LIMITED"]
