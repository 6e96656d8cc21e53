"""How well a fitted model explains a record: fit percentage and residual tests.

* fit % as MATLAB's ``compare`` defines it: ``100 (1 - ||y - yhat|| / ||y - mean(y)||)``;
* whiteness: the Ljung-Box statistic ``Q = N (N + 2) sum_k r_e(k)^2 / (N - k)`` of the
  residual autocorrelation over ``LAGS`` lags against chi-square (G. M. Ljung and
  G. E. P. Box, Biometrika 65(2), 1978);
* independence of the input: the residual-input cross-correlation ``r_eu(k)``, k = 0..LAGS,
  each against the band ``z / sqrt(N)`` it stays in when the residuals are white
  (L. Ljung, *System Identification*, 2nd ed., section 16.6).

Both at ``LEVEL`` (99 %, the band MATLAB's ``resid`` draws).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.stats

__all__ = ["ResidualTests", "fit_percent", "correlation", "residual_tests", "LAGS", "LEVEL"]

#: Lags of the residual tests.
LAGS = 25
#: Confidence level of the residual tests.
LEVEL = 0.99


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    """``100 (1 - ||y - yhat|| / ||y - mean(y)||)`` (MATLAB ``compare``).

    Parameters
    ----------
    y, yhat : numpy.ndarray
        Measured and model output.

    Returns
    -------
    float
        100 for a perfect fit, 0 for the mean, negative for worse.

    Examples
    --------
    >>> import numpy as np
    >>> fit_percent(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0, 2.0]))
    100.0
    """
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / np.linalg.norm(y - np.mean(y))))


def correlation(a: np.ndarray, b: np.ndarray, lags: int) -> np.ndarray:
    """Normalized correlation ``r_ab(k) = sum_t a_t b_{t-k} / sqrt(sum a^2 sum b^2)``,
    k = 0..lags, of the mean-removed signals.

    Parameters
    ----------
    a, b : numpy.ndarray
        Signals of one length.
    lags : int
        Largest lag.

    Returns
    -------
    numpy.ndarray
        ``lags + 1`` values.
    """
    a, b = a - a.mean(), b - b.mean()
    den = np.sqrt(np.sum(a * a) * np.sum(b * b))
    n = a.size
    return np.array([np.sum(a[k:] * b[:n - k]) for k in range(lags + 1)]) / (den or 1.0)


@dataclass(frozen=True)
class ResidualTests:
    """Residual tests of one record.

    Attributes
    ----------
    autocorrelation : numpy.ndarray
        ``r_e(k)``, k = 0..LAGS.
    cross_correlation : numpy.ndarray
        ``r_eu(k)``, k = 0..LAGS.
    band : float
        The ``LEVEL`` band of a single correlation for white residuals.
    ljung_box : float
        The whiteness statistic Q.
    ljung_box_limit : float
        Its chi-square ``LEVEL`` quantile.
    """

    autocorrelation: np.ndarray
    cross_correlation: np.ndarray
    band: float
    ljung_box: float
    ljung_box_limit: float

    @property
    def white(self) -> bool:
        """The residuals pass the whiteness test."""
        return self.ljung_box <= self.ljung_box_limit

    @property
    def independent(self) -> bool:
        """No residual-input correlation outside the band."""
        return bool(np.all(np.abs(self.cross_correlation) <= self.band))

    @property
    def passed(self) -> bool:
        """Both tests pass: the structure explains the data up to white noise."""
        return self.white and self.independent

    def to_dict(self) -> dict:
        """JSON-ready figures."""
        return {"white": self.white, "independent_of_input": self.independent,
                "ljung_box": self.ljung_box, "ljung_box_limit": self.ljung_box_limit,
                "max_cross_correlation": float(np.max(np.abs(self.cross_correlation))),
                "band": self.band, "lags": LAGS, "level": LEVEL}


def residual_tests(e: np.ndarray, u: np.ndarray, lags: int = LAGS) -> ResidualTests:
    """Whiteness and input-independence tests of residuals ``e`` of a record with input ``u``.

    Parameters
    ----------
    e : numpy.ndarray
        Residuals ``y - yhat``.
    u : numpy.ndarray
        The input of the record.
    lags : int
        Lags tested.

    Returns
    -------
    ResidualTests
        The correlations and the statistics.
    """
    n = e.size
    lags = min(lags, n // 4)
    r = correlation(e, e, lags)
    q = float(n * (n + 2) * np.sum(r[1:] ** 2 / (n - np.arange(1, lags + 1))))
    ru = correlation(e, u, lags)
    return ResidualTests(r, ru, float(scipy.stats.norm.ppf(0.5 + LEVEL / 2) / np.sqrt(n)), q,
                         float(scipy.stats.chi2.ppf(LEVEL, lags)))
