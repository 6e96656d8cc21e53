"""Identification from step tests: the plant family a design can trust, from data.

``identify`` (:mod:`.identify`) reads records (:mod:`.data`), fits process models with an
exact fractional dead time by output error (:mod:`.structures`, :mod:`.response`,
:mod:`.fit`), tests the residuals (:mod:`.diagnostics`) and builds the family the data
supports (:mod:`.uncertainty`); ``Identification.to_toml`` is a configuration ``dobsyn
design`` reads.  docs/identify.md walks through it.
"""

from .data import Experiment, experiment, read_csv
from .identify import Identification, identify

__all__ = ["Experiment", "Identification", "experiment", "identify", "read_csv"]
