"""Output-error fit of a process model to step tests, with the dead time exact.

For a structure (:mod:`.structures`) with shape ``theta`` and delay ``tau`` the model output
on experiment e is ``y0_e + b_e (t - t_0) + K s_e(t; theta, tau)``, ``s_e`` the exact
unit-gain response to the experiment's input (:func:`.response.response`).  ``K``, the
offsets ``y0_e`` and the drifts ``b_e`` (on request) enter linearly and are eliminated by
least squares for every ``(theta, tau)`` (variable projection: G. H. Golub and V. Pereyra,
SIAM J. Numer. Anal. 10(2), 1973), leaving a search over ``theta`` and ``tau`` only.  The
cost is not convex in the delay, so the search starts from a grid over ``(T, tau)`` and from
the simpler structure's optimum, and keeps the best of several local solutions (scipy's
trust-region ``least_squares``).

The covariance of all parameters is the Gauss-Newton one, ``s^2 (J^T J)^{-1}`` with ``J``
the Jacobian of the residuals at the optimum (central differences) and
``s^2 = RSS / (N - p)`` (L. Ljung, *System Identification*, 2nd ed., 1999, section 9.3);
intervals are Student-t at 95 %.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize
import scipy.stats

from .data import Experiment, noise_level
from .response import response
from .structures import Structure

__all__ = ["ModelFit", "fit_structure", "delay_grid", "bootstrapped", "CONFIDENCE"]

#: Confidence level of the parameter intervals.
CONFIDENCE = 0.95
#: Grid of the global search over (T, tau): points in T (log) and in tau (linear).
GRID_T, GRID_TAU = 12, 16
#: Local solutions refined from the grid.
GRID_STARTS = 3
#: A search variable this close to a bound (share of its range) ended on it.
BOUND_TOL = 1e-3


@dataclass(frozen=True)
class ModelFit:
    """A structure fitted to one or more experiments (shared dynamics, own offsets).

    Attributes
    ----------
    structure : Structure
        The model structure.
    params : dict of str to float
        ``K``, the shape parameters and ``tau``, in the data's time unit.
    std : dict of str to float
        Their Gauss-Newton standard errors.
    half_width : dict of str to float
        Half-widths of their ``CONFIDENCE`` intervals.
    covariance : numpy.ndarray
        Covariance of ``(K, shape..., tau)`` in that order.
    offsets : tuple of float
        ``y0`` per experiment.
    drifts : tuple of float
        Drift ``b`` per experiment (zeros unless fitted).
    yhat : tuple of numpy.ndarray
        The model output on each experiment.
    rss : float
        Weighted residual sum of squares.
    samples : int
        Samples fitted.
    n_params : int
        Parameters estimated (dynamics, offsets and drifts).
    at_bound : tuple of str
        Shape parameters the search ended on a bound of (not resolved by the data).
    span : float
        The longest record's duration.
    """

    structure: Structure
    params: dict[str, float]
    std: dict[str, float]
    half_width: dict[str, float]
    covariance: np.ndarray = field(repr=False)
    offsets: tuple[float, ...]
    drifts: tuple[float, ...]
    yhat: tuple[np.ndarray, ...] = field(repr=False)
    rss: float
    samples: int
    n_params: int
    at_bound: tuple[str, ...] = ()
    span: float = np.inf

    @property
    def slowest(self) -> float:
        """The slowest time constant ``1 / min |Re p|`` of the model's poles (an integrator's
        pole at the origin is not one: 0 for ``K/s``)."""
        rates = np.abs(np.roots(self.polynomials()[1]).real)
        rates = rates[rates > 0]
        return float(1.0 / np.min(rates)) if rates.size else 0.0

    @property
    def bic(self) -> float:
        """Bayesian information criterion ``N ln(RSS / N) + p ln N`` (Schwarz 1978)."""
        n = self.samples
        return float(n * np.log(self.rss / n) + self.n_params * np.log(n))

    def interval(self, name: str, scale: float = 1.0) -> tuple[float, float]:
        """The confidence interval of a parameter, its half-width times ``scale``."""
        p, h = self.params[name], scale * self.half_width[name]
        return p - h, p + h

    def resolved(self, name: str) -> bool:
        """The interval of ``name`` excludes zero (for ``Tz``: the data shows the zero)."""
        lo, hi = self.interval(name)
        return lo > 0 or hi < 0

    def polynomials(self) -> tuple[np.ndarray, np.ndarray]:
        """``(num, den)`` of ``K N(s) / D(s)`` (without the delay)."""
        num, den = self.structure.polynomials(self._shape())
        return self.params["K"] * num, den

    def _shape(self) -> np.ndarray:
        return np.array([self.params[p] for p in self.structure.shape])


class _SeparableLeastSquares:
    """The separable least-squares problem on a set of experiments."""

    def __init__(self, structure: Structure, exps: Sequence[Experiment], drift: bool):
        self.structure, self.exps, self.drift = structure, list(exps), drift
        self.weights = [1.0 / max(noise_level(e.y), 1e-12 * (1 + np.ptp(e.y))) for e in exps]
        self.span = max(float(e.t[-1] - e.t[0]) for e in exps)
        self.dt = min(float(np.median(np.diff(e.t))) for e in exps)
        moves = [e.t[np.flatnonzero(e.v != 0)[0]] - e.t[0] for e in exps]
        self.tau_max = 0.8 * min(float(e.t[-1] - e.t[0]) - m for e, m in zip(exps, moves,
                                                                              strict=True))
        self.y = np.concatenate([w * e.y for w, e in zip(self.weights, exps, strict=True)])

    def units(self, shape: np.ndarray, tau: float) -> list[np.ndarray]:
        num, den = self.structure.polynomials(shape)
        return [response(num, den, tau, e.t, e.v, e.hold) for e in self.exps]

    def basis(self, units: Sequence[np.ndarray]) -> np.ndarray:
        """Columns: K (shared), then y0 and (with drift) b per experiment, weighted."""
        n_e = len(self.exps)
        cols = 1 + n_e * (2 if self.drift else 1)
        rows = []
        for i, (e, s, w) in enumerate(zip(self.exps, units, self.weights, strict=True)):
            block = np.zeros((e.t.size, cols))
            block[:, 0] = s
            block[:, 1 + i] = 1.0
            if self.drift:
                block[:, 1 + n_e + i] = e.t - e.t[0]
            rows.append(w * block)
        return np.vstack(rows)

    def solve(self, shape: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """Linear coefficients and weighted residuals at ``(shape, tau)``."""
        a = self.basis(self.units(shape, tau))
        coef, *_ = np.linalg.lstsq(a, self.y, rcond=None)
        return coef, self.y - a @ coef

    # search variables: the structure's, then tau / span
    def decode(self, z: np.ndarray) -> tuple[np.ndarray, float]:
        return self.structure.from_search(z[:-1]), z[-1] * self.span

    def residual(self, z: np.ndarray) -> np.ndarray:
        return self.solve(*self.decode(z))[1]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo_t, hi_t = np.log(self.dt / 100), np.log(100 * self.span)
        limits = {"T": (lo_t, hi_t), "zeta": (np.log(0.05), np.log(20.0)), "Tz": (-20.0, 20.0),
                  "T3": (lo_t, hi_t)}
        lo = [limits[p][0] for p in self.structure.shape]
        hi = [limits[p][1] for p in self.structure.shape]
        return np.array(lo + [0.0]), np.array(hi + [self.tau_max / self.span])


def delay_grid(exps: Sequence[Experiment], drift: bool = False) -> list[np.ndarray]:
    """The best ``(T, tau)`` points of a first-order fit on a ``GRID_T x GRID_TAU`` grid (T
    logarithmic from the sample interval to the record's length, tau linear up to 80 % of
    what follows the first input move), distinct minima in the delay: the starts of the
    search (computed once per set of records, shared by every structure).

    Parameters
    ----------
    exps : sequence of Experiment
        The records.
    drift : bool
        Whether a drift is fitted.

    Returns
    -------
    list of numpy.ndarray
        Up to ``GRID_STARTS`` points ``(T, tau)``, best first.
    """
    first = _SeparableLeastSquares(_first_order(), exps, drift)
    ts = np.geomspace(first.dt, first.span, GRID_T)
    taus = np.linspace(0.0, first.tau_max, GRID_TAU)
    costs = np.array([[np.sum(first.residual(np.array([np.log(t), tau / first.span])) ** 2)
                       for tau in taus] for t in ts])
    best: list[tuple[int, int]] = []   # grid indices (T, tau) of the starts
    for flat in np.argsort(costs, axis=None):
        i, j = np.unravel_index(flat, costs.shape)
        if all(abs(j - bj) > 1 for _, bj in best):   # distinct delays: distinct minima
            best.append((i, j))
        if len(best) == GRID_STARTS:
            break
    return [np.array([ts[i], taus[j]]) for i, j in best]


def _first_order() -> Structure:
    from .structures import STRUCTURES
    return STRUCTURES["p1d"]


def _seeds(structure: Structure, t1: float, tau1: float) -> list[np.ndarray]:
    """Shape values and delays for a structure from a first-order fit ``(T1, tau1)``.

    A first-order fit puts into its delay what the richer model explains otherwise: half the
    smaller lag of a second order (the half rule; S. Skogestad, J. Process Control 13(4),
    2003) and the time constant of a right-half-plane zero, so the seeds split ``tau1``."""
    if structure.integrating:   # a first order fitted to a ramp: its delay holds the lag's
        if not structure.shape:
            return [np.array([tau1])]
        return [np.array([max(lag, 1e-6 * t1), tau1 - 0.5 * lag])
                for lag in (0.5 * tau1, 0.1 * tau1)]
    out = []
    zetas = (0.5, 1.0, 2.0) if "zeta" in structure.shape else (1.0,)
    for zeta in zetas:
        t = t1 / (2 * zeta) if "zeta" in structure.shape else t1
        lag = 0.5 * t if "zeta" in structure.shape else 0.0
        zeros = (0.0,) if "Tz" not in structure.shape else (0.5 * t, -0.4 * (tau1 + lag),
                                                            -0.8 * (tau1 + lag))
        for tz in zeros:
            tau = max(0.0, tau1 - lag - max(-tz, 0.0))
            v = {"T": t, "zeta": zeta, "Tz": tz, "T3": 0.2 * t}
            out.append(np.array([v[p] for p in structure.shape] + [tau]))
    return out


def fit_structure(structure: Structure, exps: Sequence[Experiment], *, drift: bool = False,
                  starts: Sequence[np.ndarray] = (), search: bool = True,
                  grid: Sequence[np.ndarray] | None = None) -> ModelFit:
    """Fit one structure to experiments that share their dynamics.

    Parameters
    ----------
    structure : Structure
        What to fit.
    exps : sequence of Experiment
        The data (each with its own offset and drift).
    drift : bool
        Also fit a linear drift per experiment.
    starts : sequence of numpy.ndarray
        Extra starting points ``(shape..., tau)`` (a simpler structure's optimum).
    search : bool
        Also start from the grid (False: from ``starts`` only, a refit near a known optimum).
    grid : sequence of numpy.ndarray, optional
        :func:`delay_grid` of these records, when already computed.

    Returns
    -------
    ModelFit
        The best local optimum found, with its covariance.
    """
    problem = _SeparableLeastSquares(structure, exps, drift)
    lo, hi = problem.bounds()
    candidates = list(starts)
    if search:
        grid = delay_grid(exps, drift) if grid is None else grid
        candidates += [s for g in grid[:1] for s in _seeds(structure, *g)]
        candidates += [s for g in grid[1:] for s in _seeds(structure, *g)[:1]]
    z0s = [np.clip(np.append(structure.to_search(c[:-1]), c[-1] / problem.span),
                   lo + 1e-9, hi - 1e-9) for c in candidates]
    # every start to a loose tolerance, then the best two polished
    rough = sorted((scipy.optimize.least_squares(problem.residual, z, bounds=(lo, hi),
                                                 xtol=1e-5, ftol=1e-5, max_nfev=30 * z.size)
                    for z in z0s), key=lambda sol: sol.cost)
    best = min((scipy.optimize.least_squares(problem.residual, sol.x, bounds=(lo, hi),
                                             xtol=1e-10, ftol=1e-12) for sol in rough[:2]),
               key=lambda sol: sol.cost)
    shape, tau = problem.decode(best.x)
    near = np.minimum(best.x - lo, hi - best.x)[:-1] < BOUND_TOL * (hi - lo)[:-1]
    bound = tuple(n for n, a in zip(structure.shape, near, strict=True) if a)
    return _result(problem, shape, tau, bound)


def _result(problem: _SeparableLeastSquares, shape: np.ndarray, tau: float,
            at_bound: tuple[str, ...] = ()) -> ModelFit:
    """The fit at an optimum: parameters, covariance, model outputs."""
    st = problem.structure
    coef, res = problem.solve(shape, tau)
    n_e = len(problem.exps)
    theta = np.concatenate([[coef[0]], shape, [tau], coef[1:]])
    jac = _jacobian(problem, theta)
    n, p = res.size, theta.size
    s2 = float(res @ res) / max(n - p, 1)
    cov = s2 * np.linalg.pinv(jac.T @ jac)
    k = len(st.parameters)
    names = st.parameters
    std = np.sqrt(np.maximum(np.diag(cov)[:k], 0.0))
    tq = float(scipy.stats.t.ppf(0.5 + CONFIDENCE / 2, max(n - p, 1)))
    params = dict(zip(names, theta[:k].tolist(), strict=True))
    units = problem.units(shape, tau)
    drifts = tuple(coef[1 + n_e:].tolist()) if problem.drift else (0.0,) * n_e
    yhat = tuple(coef[0] * s + y0 + b * (e.t - e.t[0]) for s, y0, b, e in
                 zip(units, coef[1:1 + n_e], drifts, problem.exps, strict=True))
    return ModelFit(st, params, dict(zip(names, std.tolist(), strict=True)),
                    dict(zip(names, (tq * std).tolist(), strict=True)), cov[:k, :k],
                    tuple(coef[1:1 + n_e].tolist()), drifts, yhat, float(res @ res), n, p,
                    at_bound, problem.span)


def _model(problem: _SeparableLeastSquares, theta: np.ndarray) -> np.ndarray:
    """Weighted model output at all parameters ``(K, shape..., tau, linear...)``."""
    k = len(problem.structure.shape)
    units = problem.units(theta[1:1 + k], max(theta[1 + k], 0.0))
    lin = np.concatenate([[theta[0]], theta[2 + k:]])
    return problem.basis(units) @ lin


def _jacobian(problem: _SeparableLeastSquares, theta: np.ndarray) -> np.ndarray:
    """Central differences of the model output in every parameter (a step of 1e-5 of its
    size or of the record's time scale, so that a delay near zero stays a delay)."""
    k = len(problem.structure.shape)
    cols = []
    for i in range(theta.size):
        scale = problem.span if i == 1 + k else 1.0
        h = 1e-5 * max(abs(theta[i]), 1e-3 * scale, 1e-8)
        up, dn = theta.copy(), theta.copy()
        up[i] += h
        dn[i] -= h
        if i == 1 + k and dn[i] < 0:   # one-sided at tau = 0
            dn[i] = theta[i]
            cols.append((_model(problem, up) - _model(problem, dn)) / h)
            continue
        cols.append((_model(problem, up) - _model(problem, dn)) / (2 * h))
    return np.column_stack(cols)


def bootstrapped(fit: ModelFit, exps: Sequence[Experiment], drift: bool, resamples: int,
                 seed: int) -> ModelFit:
    """The fit with bootstrap intervals: the residuals resampled with replacement onto the
    model output, refitted from the optimum ``resamples`` times; each half-width the larger
    distance from the estimate to the 2.5 and 97.5 % percentiles (B. Efron and
    R. Tibshirani, *An Introduction to the Bootstrap*, 1993, sections 9.5 and 13.3).

    Parameters
    ----------
    fit : ModelFit
        The fit to the records.
    exps : sequence of Experiment
        The records.
    drift : bool
        Whether the fit has a drift.
    resamples : int
        Bootstrap replications.
    seed : int
        Seed of the resampling.

    Returns
    -------
    ModelFit
        ``fit`` with ``half_width`` (and ``std``, the bootstrap standard deviation) replaced.
    """
    import dataclasses

    rng = np.random.default_rng(seed)
    st = fit.structure
    start = np.array([fit.params[p] for p in (*st.shape, "tau")])
    names = st.parameters
    draws = []
    for _ in range(resamples):
        fake = [dataclasses.replace(e, y=yh + (e.y - yh)[rng.integers(0, e.y.size, e.y.size)])
                for e, yh in zip(exps, fit.yhat, strict=True)]
        f = fit_structure(st, fake, drift=drift, starts=[start], search=False)
        draws.append([f.params[n] for n in names])
    d = np.array(draws)
    lo, hi = np.percentile(d, [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)], axis=0)
    est = np.array([fit.params[n] for n in names])
    half = np.maximum(hi - est, est - lo)
    return dataclasses.replace(fit, half_width=dict(zip(names, half.tolist(), strict=True)),
                               std=dict(zip(names, d.std(axis=0).tolist(), strict=True)))
