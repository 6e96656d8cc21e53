"""What a design is judged on: the objective scenario every candidate is ranked by, and
the coarser-step cost that every method's knobs (the FSP and fixed-form candidates, each
baseline of :func:`dobsyn.compare.compare`) are tuned on.

Both follow from the configuration alone, so the engine chooser, the comparison, the
optimality check and the fleet runner all judge a Q the same way.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from .loop import QFilter
from .scenario import Scenario, settled_horizon
from .simulation import searching_worst_iae
from .spec import Spec

__all__ = ["objective_scenario", "tuning_step", "tuning_cost", "TUNING_STEPS"]


def objective_scenario(spec: Spec) -> Scenario:
    """What the default design is judged on: the configured disturbances (default a unit
    step at the plant input), continuous DOB, no reference, no noise, no saturation, over
    the horizon or at least :data:`~dobsyn.scenario.SETTLE` response times (docs/method.md
    Eq. 23) past the last disturbance event (a horizon that ends right after a step would
    reward a slow Q).

    Parameters
    ----------
    spec : Spec
        The configuration (its ``[simulation]`` and nominal plant).

    Returns
    -------
    Scenario
        The objective scenario.
    """
    sc = spec.simulation
    plant = spec.model.build(spec.nominal)
    return dataclasses.replace(sc, reference=(), noise_std=0.0, sample_time=None,
                               u_min=-np.inf, u_max=np.inf,
                               t_final=settled_horizon(plant, sc.disturbance, sc.t_final))


TUNING_STEPS = 3000   #: time steps of the scenario knobs are tuned on (a coarser dt)


def tuning_step(spec: Spec) -> float:
    """The step of the scenario knobs are tuned on: ``max(dt, horizon/TUNING_STEPS)``.

    Parameters
    ----------
    spec : Spec
        The configuration.

    Returns
    -------
    float
        In the model's time unit.
    """
    sc = objective_scenario(spec)
    return max(sc.dt, sc.t_final / TUNING_STEPS)


def tuning_cost(spec: Spec) -> Callable[..., float]:
    """The cost a method's knobs are tuned on (the FSP candidate here, every baseline of
    :func:`dobsyn.compare.compare`): the worst IAE of :func:`objective_scenario` over the
    family's nominal and corners (the worst member of a gain-and-delay family is a corner), at
    ``dt >= horizon/TUNING_STEPS``.  A function of a :class:`~dobsyn.loop.LoopFilters` holder
    (``.filters``) or a :class:`QFilter`, and of ``above``, a bound it may stop at once the
    cost passes it (:func:`~dobsyn.simulation.searching_worst_iae`); candidates are then
    ranked on the full objective.

    Parameters
    ----------
    spec : Spec
        The configuration.

    Returns
    -------
    callable
        ``cost(x, above=inf) -> float``.
    """
    sc = dataclasses.replace(objective_scenario(spec), dt=tuning_step(spec))
    fam = spec.family()
    on = [fam.nominal] + fam.members(fam.corner_params())
    search = searching_worst_iae(fam.nominal, on, sc)

    def cost(x: Any, above: float = np.inf) -> float:
        return search(x if isinstance(x, QFilter) else x.filters, above)
    return cost
