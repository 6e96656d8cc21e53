"""How far a design is from the best possible: two reference IAEs of the nominal loop.

* ``best_achievable_iae``: the least nominal IAE of the objective scenario that dobsyn can
  find under the design's limits (``|Delta_p Q'| <= rs_target`` on every verification
  member, ``|Q Pn^-1| <= noise_gain``, ``|1 - Q'| <= ms``, on the convex engine's frequency
  grid): the optimum of the convex engine's IAE linear program (docs/method.md section 11)
  on a full-order Laguerre basis, grown until it changes by less than :data:`BASIS_TOL`.
  Not a proof of optimality (a larger basis may do better, and the limits hold on the grid
  only), the figure a filter of that basis reaches.
* ``dead_time_floor_iae``: what no causal controller can avoid.  Until the first
  disturbance event ``t1`` has been seen through the dead time and a correction has come
  back through it, ``t < t1 + 2 tau``, the nominal output is the open-loop response
  ``y = Pn e^{-tau s} d`` whatever the controller does (a loop at rest before ``t1``):
  ``floor = int_0^{t1 + 2 tau} |Pn e^{-tau s} d| dt`` (0 without a delay).

The design's own nominal IAE is computed on the program's time grid, by the same linear
simulation, so the ratio compares like with like.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.signal

from .design_result import Design
from .errors import InfeasibleError
from .objective import objective_scenario
from .simulation import worst_iae
from .spec import verification_members
from .synthesis.convex import iae_optimum
from .threads import one_blas_thread

__all__ = ["Optimality", "assess", "with_optimality", "dead_time_floor", "BASIS_SIZES",
           "BASIS_TOL"]

BASIS_SIZES = (24, 48, 96)   #: Laguerre functions tried in turn for the best achievable IAE
BASIS_TOL = 0.01             #: relative change of the optimum at which the basis stops growing
FLOOR_POINTS = 20_001        #: samples of the open-loop response the floor integrates


@dataclass(frozen=True)
class Optimality:
    """The design's nominal IAE against the best achievable and the dead-time floor.

    Attributes
    ----------
    design_nominal_iae : float
        The design's nominal IAE in the objective scenario.
    best_achievable_iae : float or None
        The least of the convex IAE program's optima under the same limits and the design's
        own (None when the program found none).
    basis_sizes : tuple of int
        The basis sizes solved, in order.
    basis_iae : tuple of float
        The optimum's nominal IAE at each.
    converged : bool
        Whether the last two sizes agree within :data:`BASIS_TOL`.
    dead_time_floor_iae : float
        The IAE no causal controller avoids (module docstring).
    note : str
        Why the best achievable IAE is missing, when it is.
    """

    design_nominal_iae: float
    best_achievable_iae: float | None
    basis_sizes: tuple
    basis_iae: tuple
    converged: bool
    dead_time_floor_iae: float
    note: str = ""

    @property
    def ratio(self) -> float | None:
        """Design / best achievable (1 or a little above when the design is near the best)."""
        b = self.best_achievable_iae
        return None if not b else self.design_nominal_iae / b

    def statement(self) -> str:
        """One line for the verdict."""
        out = f"Nominal IAE {self.design_nominal_iae:.4g}"
        if self.best_achievable_iae is not None:
            at = (f"the convex IAE program on {', '.join(map(str, self.basis_sizes))} "
                  "Laguerre functions" + ("" if self.converged else ", not converged"))
            out += (f": {self.ratio:.3g}x the best achievable {self.best_achievable_iae:.4g} "
                    f"({at})")
        else:
            out += f" (best achievable not found: {self.note})"
        if self.dead_time_floor_iae > 0:
            out += (f"; {self.design_nominal_iae / self.dead_time_floor_iae:.3g}x the dead-time "
                    f"floor {self.dead_time_floor_iae:.4g} no causal controller avoids")
        return out

    def to_dict(self) -> dict:
        """design.json ``performance.optimality``."""
        return {**dataclasses.asdict(self), "ratio": self.ratio,
                "basis_sizes": list(self.basis_sizes), "basis_iae": list(self.basis_iae),
                "statement": self.statement()}


def with_optimality(design: Design) -> Design:
    """``design`` with its :func:`assess` figures (written to design.json, said in the
    verdict)."""
    return dataclasses.replace(design, optimality=assess(design).to_dict())


def dead_time_floor(design: Design) -> float:
    """``int_0^{t1 + 2 tau} |Pn e^{-tau s} d| dt`` of the objective scenario (module
    docstring), by exact linear simulation on :data:`FLOOR_POINTS` samples.

    Parameters
    ----------
    design : Design
        The design (its nominal plant and objective scenario).

    Returns
    -------
    float
        The floor; 0 for a delay-free plant or a scenario without disturbance.
    """
    plant, sc = design.plant, objective_scenario(design.spec)
    tau = plant.delay
    if tau <= 0 or not sc.disturbance:
        return 0.0
    t1 = min(s.time for s in sc.disturbance)
    span = min(tau, sc.t_final - t1 - tau)
    if span <= 0:
        return 0.0
    # y(t) = (Pn d)(t - tau) on [t1 + tau, t1 + 2 tau]: Pn d on [t1, t1 + tau], from rest at t1
    # (the input held between samples: exact for the steps, which start on the grid)
    s = t1 + np.linspace(0.0, span, FLOOR_POINTS)
    d = sum(sig(s) for sig in sc.disturbance)
    _, y, _ = scipy.signal.lsim((plant.num, plant.den), d, s - t1, interp=False)
    return float(np.trapezoid(np.abs(y), s))


@one_blas_thread
def assess(design: Design, sizes: tuple = BASIS_SIZES, tol: float = BASIS_TOL) -> Optimality:
    """The design's :class:`Optimality` (module docstring).

    Parameters
    ----------
    design : Design
        A certified design.
    sizes : tuple of int, optional
        Basis sizes tried in turn.
    tol : float, optional
        Relative change of the optimum at which the growth stops.

    Returns
    -------
    Optimality
        The three IAEs and how the best achievable one was found.
    """
    spec, plant = design.spec, design.plant
    sc = objective_scenario(spec)
    members = verification_members(spec)
    own, done, values, note = None, [], [], ""
    for n in sizes:
        try:
            value, mine = iae_optimum(plant, members, dataclasses.replace(
                spec.design, basis_size=n), sc, design.qfilter)
        except (InfeasibleError, ValueError, ArithmeticError) as e:   # solver failures too
            note = " ".join(str(e).split())[:200]
            break
        own = mine if own is None else own   # the grid is the same for every basis size
        done.append(n)
        values.append(value)
        if len(values) >= 2 and abs(values[-1] - values[-2]) <= tol * values[-2]:
            break
    converged = len(values) >= 2 and abs(values[-1] - values[-2]) <= tol * values[-2]
    if own is None:   # no program solved: the design's IAE by the simulator
        own = worst_iae(design.qfilter, plant, [plant], sc)
    # the least dobsyn finds: the design itself may beat the optimum of a basis
    best = min(values + [own]) if values else None
    return Optimality(own, best, tuple(done), tuple(values), converged, dead_time_floor(design),
                      note)
