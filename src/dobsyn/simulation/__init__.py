"""Exact-delay time simulation of the DOB loop over a plant family (docs/method.md Fig. 1).

::

    r -> [F] -u_r->(+)- u -[sat]- ua ->(+ d)-> [e^{-tau s}] -> [P] --y-->(+ n)-- y_m
                    ^ -                                                      |
                    |            +--[Q e^{-taun s}]<-- ua                    |
                    +-- dhat <--(-)                                          |
                                 +--[Q Pn^{-1}] <----------------------------+

Delays are buffers of the sampled history, read at ``t - tau`` with the fractional part
handled exactly for the hold in use; no Padé anywhere.  Rational blocks are advanced by
their exact discretizations:

* continuous DOB (default): every block's input is taken piecewise linear between the
  samples (first-order hold, exact for piecewise-linear inputs, error O(dt^2) otherwise);
* digital DOB (``sample_time`` Ts, a multiple of dt): the filters of
  :class:`dobsyn.digital.DiscreteDOB` (Q e^{-taun s} step-invariant with the fractional
  delay exact, Q Pn^{-1} by Tustin prewarped at the DOB bandwidth, fast modes of R
  residualized); the plant sees the held command (zero-order hold split exactly at the
  fractional delay) plus the disturbance (first-order hold).

A delay below dt (zero included) makes a step implicit in the new command; it is solved
exactly, the loop being linear in it.  All members advance together in arrays of shape
(members, states).

The modules, in the order of the data path:

* :mod:`.assemble`: every block discretized, the kernel's records built;
* :mod:`.kernel`: the compiled time loop, one function per stage;
* :mod:`.metrics`: the per-run figures;
* :mod:`.accuracy`: the step's error estimate (step doubling);
* :mod:`.runs`: batches over members and executors, the family of a design, the worst IAE;
* :mod:`.montecarlo`: streaming Monte Carlo (metrics only).
"""

from __future__ import annotations

from .accuracy import MAX_HALVINGS, Accuracy, accurate_scenario, estimate_error
from .assemble import member_noise, simulate_members
from .metrics import METRIC_KEYS, metric_records, metrics_summary, run_metrics
from .montecarlo import MonteCarloResult, monte_carlo
from .runs import (
    FIGURE_POINTS,
    GROWTH,
    MEMORY_SHARE,
    Settling,
    SimulationResult,
    decimated,
    family_run_params,
    horizons,
    late_fraction,
    members_per_run,
    memory_budget,
    run_simulation,
    searching_settled,
    searching_worst_iae,
    settled_worst_iae,
    simulate,
    simulate_batch,
    simulate_thinned,
    target_response,
    trajectory_bytes,
    worst_iae,
)

__all__ = ["SimulationResult", "MonteCarloResult", "monte_carlo", "simulate_batch",
           "simulate", "worst_iae", "settled_worst_iae", "Settling", "late_fraction",
           "horizons", "searching_worst_iae", "searching_settled", "GROWTH", "run_simulation",
           "family_run_params", "run_metrics",
           "metrics_summary", "metric_records", "member_noise", "METRIC_KEYS", "Accuracy",
           "estimate_error", "accurate_scenario", "MAX_HALVINGS", "MEMORY_SHARE",
           "memory_budget", "trajectory_bytes", "members_per_run", "decimated",
           "simulate_thinned", "simulate_members", "FIGURE_POINTS", "target_response"]
