"""The sample time dobsyn proposes: the largest of the 1-2-5 series below the representable
limit at which the sampled loop keeps every certificate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import InfeasibleError, InputError
from ..plant import DelayPlant
from ..units import with_seconds

__all__ = ["largest_sample_time", "TS_SERIES", "TS_DECADES"]

TS_SERIES = (5.0, 2.0, 1.0)   #: the sample times proposed, x 10^k: what a controller offers
TS_DECADES = 5               #: decades below the representable limit searched


def largest_sample_time(make: Callable[[float], Any], plant: DelayPlant,
                        bandwidth: float | None, time_unit: str = "s") -> tuple[Any, str]:
    """The largest sample time of the 1-2-5 series (:data:`TS_SERIES` x 10^k) that keeps
    every sampled-loop certificate, tried downward from the representable limit (the
    Nyquist frequency above the RHP zeros and the DOB bandwidth, :func:`check_representable`)
    for :data:`TS_DECADES` decades.  The certificates need not fail monotonically with Ts, so
    the first that passes from above is taken, never one interpolated between tries.

    Parameters
    ----------
    make : callable
        ``ts -> DiscreteDOB``, certified (raises InfeasibleError when the sampled loop fails,
        InputError when ts cannot represent the design).
    plant : DelayPlant
        The nominal plant (its RHP zeros).
    bandwidth : float or None
        The continuous design's disturbance bandwidth, rad per time unit.
    time_unit : str
        The model's time unit, for the statement (Ts also in seconds when it is another).

    Returns
    -------
    dob : DiscreteDOB
        The filter at the proposed sample time.
    statement : str
        The proposal in words, with the next larger try and why it failed.

    Raises
    ------
    InfeasibleError
        When no sample time in the searched decades keeps the certificates.
    """
    rates = [float(np.max(np.abs(plant.rhp_zeros)))] if plant.rhp_zeros.size else []
    rates += [bandwidth] if bandwidth else []
    limit = math.pi / max(rates or [plant.fastest_scale])
    k = math.floor(math.log10(limit))
    tries = [m * 10.0 ** (k - j) for j in range(TS_DECADES + 1) for m in TS_SERIES]
    why = None
    for ts in (t for t in tries if t < limit):
        try:
            dob = make(ts)
        except (InfeasibleError, InputError) as e:
            why = (ts, str(e).split(": ", 1)[-1])
            continue
        u = time_unit
        above = (f"; {why[0]:g} {u} fails ({why[1]})" if why else "")
        return dob, (f"Ts = {with_seconds(ts, u, 'g')} proposed: the largest of the 1-2-5 "
                     f"series below the representable {limit:.3g} {u} that keeps every "
                     "sampled-loop certificate" + above)
    raise InfeasibleError(f"no sample time from {limit:.3g} {time_unit} down {TS_DECADES} "
                          "decades keeps the sampled-loop certificates"
                          + (f" ({why[1]})" if why else ""))

