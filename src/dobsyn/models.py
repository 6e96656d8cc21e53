"""Physical plant models of the shipped examples (docs/method.md section 7)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .expr import cancel_common
from .plant import DelayPlant

__all__ = ["process_plant", "rotary_arm_plant"]


def process_plant(K: float = 1.0, Tz: float = 0.5, T1: float = 1.0, T2: float = 2.0,
                  tau: float = 0.3) -> DelayPlant:
    """``K (-Tz s + 1)/((T1 s + 1)(T2 s + 1)) e^{-tau s}``: inverse response (RHP zero 1/Tz),
    the process example of docs/method.md section 7.

    Parameters
    ----------
    K, Tz, T1, T2, tau : float, optional
        Gain, zero and lag time constants (s), delay (s).

    Returns
    -------
    DelayPlant
        The plant.
    """
    return DelayPlant.from_coefficients([-K * Tz, K], np.polymul([T1, 1.0], [T2, 1.0]), tau)


def rotary_arm_plant(r: Sequence[float] = (100.0, -150.0, 60.0),
                     h: Sequence[float] = (100.0, 80.0, 40.0), w1: float = 2 * np.pi * 3,
                     w2: float = 2 * np.pi * 12, z: float = 0.02, Kp: float = 1.0,
                     Kd: float = 0.1, tau: float = 0.04) -> DelayPlant:
    """Servo-driven flexible arm, tip angle seen by a camera (source Section 5 style).

    Modal model from hub torque to the tip angle and to the hub angle::

        G_tip = r0/s^2 + r1/(s^2 + 2 z w1 s + w1^2) + r2/(s^2 + 2 z w2 s + w2^2)
        G_hub = h0/s^2 + h1/(s^2 + 2 z w1 s + w1^2) + h2/(s^2 + 2 z w2 s + w2^2)

    The hub is held by a PD loop ``torque = Kp (theta_ref - theta_hub) - Kd dtheta_hub``, so
    the plant from theta_ref to the tip is ``P = Kp G_tip / (1 + (Kp + Kd s) G_hub)`` (the
    open-loop modal poles cancel), times the camera delay ``e^{-tau s}``.

    Where the RHP zeros come from: the hub sensor and actuator are collocated, so G_hub's
    residues are all positive and its zeros interlace its poles on the imaginary axis. The
    tip is non-collocated: the first mode's residue r1 has the opposite sign of the rigid
    body's r0 (the tip first moves backwards), and the numerator of G_tip then has real zeros
    in mirror pairs; with light damping the pair splits into a left- and a right-half-plane
    zero. With the nominal values P has DC gain 1 and RHP zeros at about 31.7 and 147.9 rad/s.

    Parameters
    ----------
    r, h : tuple of float, optional
        Modal residues ``(r0, r1, r2)`` of the tip and ``(h0, h1, h2)`` of the hub.
    w1, w2 : float, optional
        Modal frequencies in rad/s.
    z : float, optional
        Modal damping ratio.
    Kp, Kd : float, optional
        Hub PD gains.
    tau : float, optional
        Camera delay in seconds.

    Returns
    -------
    DelayPlant
        The closed hub loop from theta_ref to the measured tip angle.
    """
    modes = [np.array([1.0, 0.0, 0.0]), np.array([1.0, 2 * z * w1, w1 ** 2]),
             np.array([1.0, 2 * z * w2, w2 ** 2])]
    den = np.polymul(np.polymul(modes[0], modes[1]), modes[2])

    def modal_num(res: Sequence[float]) -> np.ndarray:
        out: np.ndarray = np.zeros(1)
        for k in range(3):
            others = [modes[j] for j in range(3) if j != k]
            out = np.polyadd(out, res[k] * np.polymul(*others))
        return out

    n_tip, n_hub = modal_num(r), modal_num(h)
    # P = Kp n_tip/den / (1 + (Kp + Kd s) n_hub/den) = Kp n_tip / (den + (Kp + Kd s) n_hub)
    num = Kp * n_tip
    cl = np.polyadd(den, np.polymul([Kd, Kp], n_hub))
    num, cl, _ = cancel_common(num, cl)
    return DelayPlant.from_coefficients(num, cl, tau)
