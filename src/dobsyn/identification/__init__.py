"""Identification from step tests or measured frequency responses: the plant family a design
can trust, from data.

``identify`` (:mod:`.identify`) takes records (files and tables read by :mod:`.tables`
and :mod:`.recording`, checked by :mod:`.data`), fits process models with an
exact fractional dead time by output error (:mod:`.structures`, :mod:`.response`,
:mod:`.fit`), tests the residuals (:mod:`.diagnostics`) and builds the family the data
supports (:mod:`.uncertainty`); ``Identification.to_toml`` is a configuration ``dobsyn
design`` reads.  docs/identify.md walks through it.  Frequency responses
(:mod:`.frequency`: reading, vector fitting with a delay) become one measured member each and
a nominal model (:mod:`.frd`, ``identify_frd``); docs/frequency.md walks through that.
"""

from .data import Experiment, experiment
from .frd import FrdIdentification, identify_frd
from .frequency import Measurement, is_frequency_file, measurement, read_frd
from .identify import Identification, identify
from .recording import read_csv, read_record

__all__ = ["Experiment", "FrdIdentification", "Identification", "Measurement", "experiment",
           "identify", "identify_frd", "is_frequency_file", "measurement", "read_csv", "read_frd",
           "read_record"]
