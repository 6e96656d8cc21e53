"""Per-run figures of simulated trajectories: IAE, ISE, peak, settling time, the command's
RMS and peak, boundedness (one compiled pass per run), and their summaries."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numba
import numpy as np

from .kernel import on_threads

__all__ = ["METRIC_KEYS", "METRICS_BLOCK", "run_metrics", "metrics_summary", "metric_records"]

#: the per-run metrics, in the order of the compiled metrics kernel's columns
METRIC_KEYS = ("iae", "ise", "peak", "settling_time", "u_rms", "u_peak", "late_peak", "stable",
               "diverged_at")
DIVERGED = 10.0   #: a run has left its bound where |e| passes this times its early peak
METRICS_BLOCK = 256   #: runs per metrics task


@numba.njit(cache=True, nogil=True)
def _metrics_kernel(t: np.ndarray, y: np.ndarray, target: np.ndarray, u: np.ndarray,
                    t_dist: float, band: float, N1: int, out: np.ndarray, lo: int,
                    hi: int) -> None:
    """One pass per run lo..hi-1 over the first ``N1`` samples of e = y - target and u into
    ``out`` (columns iae, ise, peak, settle, u_rms, u_peak, late_peak, stable, finite; as in
    :func:`run_metrics`)."""
    n5 = max(N1 // 5, 1)
    t_late = 0.5 * (max(t_dist, t[0]) + t[N1 - 1])
    for i in range(lo, hi):
        iae = ise = peak = usq = upk = emax = last = before = late = 0.0
        finite = True
        prev = 0.0
        for k in range(N1):
            e = abs(y[i, k] - target[k])
            uk = abs(u[i, k])
            if not (np.isfinite(e) and np.isfinite(uk)):
                finite = False
                break
            if k > 0:
                h = t[k] - t[k - 1]
                iae += 0.5 * h * (e + prev)
                ise += 0.5 * h * (e * e + prev * prev)
            prev = e
            usq += uk * uk
            upk = max(upk, uk)
            emax = max(emax, e)
            if t[k] >= t_dist:
                peak = max(peak, e)
            if t[k] >= t_late:
                late = max(late, e)
            if k >= N1 - n5:
                last = max(last, e)
            elif k >= N1 - 2 * n5:
                before = max(before, e)
        settle = -1.0    # -1: did not settle by the end
        if finite:
            settle = 0.0
            for k in range(N1 - 1, -1, -1):
                if t[k] < t_dist:
                    break
                if abs(y[i, k] - target[k]) > band * peak:
                    settle = t[k + 1] - t_dist if k < N1 - 1 else -1.0
                    break
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = iae, ise, peak, settle
        out[i, 4], out[i, 5], out[i, 6] = np.sqrt(usq / N1), upk, late
        # relative to the run's own size: a plant's gain unit does not make a loop unstable
        out[i, 7] = 1.0 if (finite and last <= 2 * before + 1e-9 * emax) else 0.0
        out[i, 8] = 1.0 if finite else 0.0


def run_metrics(t: np.ndarray, y: np.ndarray, target: np.ndarray, u: np.ndarray,
                t_dist: float, settle_band: float = 0.05,
                upto: int | None = None) -> dict[str, np.ndarray]:
    """Metrics per run from ``e = y - target`` and the applied command ``u`` (rows = runs),
    one array per key of :data:`METRIC_KEYS`, over the run's first ``upto`` samples (a run
    on a shorter horizon is the start of a longer one):

    * ``iae = int |e| dt``, ``ise = int e^2 dt`` (trapezoid) over the whole run;
    * ``peak = max |e|`` for t >= t_dist (first disturbance onset);
    * ``settling_time``: from t_dist until |e| last leaves ``settle_band * peak``
      (NaN if it is still outside at the end);
    * ``u_rms``, ``u_peak`` of the applied command;
    * ``late_peak = max |e|`` over the second half of the run after t_dist (the settling
      certificate's figure: a settled run has it below ``SETTLED * peak``,
      :func:`dobsyn.simulation.runs.settled_worst_iae`);
    * ``stable``: finite, and the last fifth of the run no larger than twice the fifth
      before it (not growing, in any unit of e; an absolute bound of 1e6 on ``|e|`` called
      a loop of gain 1e7 unstable);
    * ``diverged_at``: on a run that is not stable, the time it left its bound: the first
      ``t >= t_dist`` where ``|e|`` passes :data:`DIVERGED` times its peak over the first
      fifth of the run after ``t_dist`` (or stops being finite); inf on a stable run and on
      one still within that bound at its end.

    Every figure but ``stable`` and ``diverged_at`` is inf on a run that left the finite
    numbers.

    Parameters
    ----------
    t : numpy.ndarray
        Times, shape (N,).
    y : numpy.ndarray
        Outputs, one row per run.
    target : numpy.ndarray
        The reference response, shape (N,).
    u : numpy.ndarray
        Applied commands, one row per run.
    t_dist : float
        First disturbance onset.
    settle_band : float, optional
        Settling band as a fraction of the peak.
    upto : int, optional
        Samples judged, from the first; default all.

    Returns
    -------
    dict of str to numpy.ndarray
        One array over the runs per key of :data:`METRIC_KEYS`.
    """
    y, u = np.atleast_2d(y), np.atleast_2d(u)
    t, target = np.asarray(t, float), np.asarray(target, float)
    n = y.shape[1] if upto is None else int(upto)
    if not 1 <= n <= min(y.shape[1], t.size):
        raise ValueError(f"upto={upto} outside the {y.shape[1]} samples of the runs")
    m = np.zeros((y.shape[0], 9))
    on_threads(lambda lo, hi: _metrics_kernel(t, y, target, u, float(t_dist), float(settle_band),
                                               n, m, lo, hi), y.shape[0], METRICS_BLOCK)
    finite = m[:, 8] > 0
    out = {k: np.where(finite, m[:, j], np.inf) for j, k in enumerate(METRIC_KEYS[:7])}
    out["settling_time"] = np.where(m[:, 3] < 0, np.nan, m[:, 3])
    out["stable"] = m[:, 7] > 0
    out["diverged_at"] = _diverged_at(t, y, target, out["stable"], float(t_dist), n)
    return out


def _diverged_at(t: np.ndarray, y: np.ndarray, target: np.ndarray, stable: np.ndarray,
                 t_dist: float, n: int) -> np.ndarray:
    """``diverged_at`` of :func:`run_metrics` for each run (inf where stable)."""
    out = np.full(y.shape[0], np.inf)
    k0 = int(np.searchsorted(t[:n], t_dist))
    if k0 >= n:
        return out
    fifth = max((n - k0) // 5, 1)
    for i in np.flatnonzero(~stable):
        e = np.abs(y[i, k0:n] - target[k0:n])
        ok = np.isfinite(e)
        early = float(np.max(np.where(ok[:fifth], e[:fifth], 0.0)))
        over = np.flatnonzero(~ok | (e > DIVERGED * early))
        out[i] = t[k0 + over[0]] if over.size else np.inf
    return out


def metrics_summary(metrics: Mapping[str, np.ndarray]) -> dict:
    """Samples, fraction stable, worst / mean IAE and worst peak over the stable runs, and
    the nominal (first) run's IAE.

    Parameters
    ----------
    metrics : mapping of str to numpy.ndarray
        :func:`run_metrics` arrays, the nominal run first.

    Returns
    -------
    dict
        ``samples``, ``fraction_stable``, ``worst_iae``, ``mean_iae``, ``nominal_iae``,
        ``worst_peak`` (None where no run is stable), ``unstable`` (runs that are not),
        ``still_bounded`` (unstable runs still within their bound at the end: a growth too
        slow for the horizon, found by the loop's Nyquist count) and ``first_diverged_at``
        (the earliest ``diverged_at``, None when no run left its bound).
    """
    iae, stable = metrics["iae"], metrics["stable"]
    ok = iae[stable]
    at = metrics["diverged_at"][~stable]
    gone = at[np.isfinite(at)]
    return {"samples": int(iae.size), "fraction_stable": float(np.mean(stable)),
            "unstable": int(np.sum(~stable)), "still_bounded": int(at.size - gone.size),
            "first_diverged_at": float(gone.min()) if gone.size else None,
            "worst_iae": float(ok.max()) if ok.size else None,
            "mean_iae": float(ok.mean()) if ok.size else None,
            "nominal_iae": float(iae[0]),
            "worst_peak": float(metrics["peak"][stable].max()) if ok.size else None}


def metric_records(metrics: Mapping[str, np.ndarray], params: Sequence[Mapping]) -> list[dict]:
    """One ``{"params": ..., "metrics": ...}`` per run (simulation.json's ``samples``);
    a settling time that never came, and the ``diverged_at`` of a run that never left its
    bound, are None.

    Parameters
    ----------
    metrics : mapping of str to numpy.ndarray
        :func:`run_metrics` arrays.
    params : sequence of mapping
        Each run's parameters.

    Returns
    -------
    list of dict
        Plain Python numbers, JSON-ready.
    """
    out = []
    for i, p in enumerate(params):
        m = {k: metrics[k][i].item() for k in METRIC_KEYS}
        m["settling_time"] = None if math.isnan(m["settling_time"]) else m["settling_time"]
        m["diverged_at"] = None if math.isinf(m["diverged_at"]) else m["diverged_at"]
        out.append({"params": dict(p), "metrics": m})
    return out
