"""Progress bars (issue 14): the design search and Monte Carlo show their steps on a terminal,
and write nothing when stderr is not one (logs, pipes, these tests)."""

import io
import sys

import dobsyn
from dobsyn.loop import LoopFilters
from dobsyn.simulation import monte_carlo


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def _stderr_of(monkeypatch, stream, job):
    monkeypatch.setattr(sys, "stderr", stream)
    monkeypatch.setenv("COLUMNS", "120")
    job()
    return stream.getvalue()


def test_bars_on_a_terminal_and_silence_elsewhere(process_spec, process_design, monkeypatch):
    shown = _stderr_of(monkeypatch, _Terminal(), lambda: dobsyn.design(process_spec, progress=True))
    assert "design:" in shown and "certificates" in shown and "2/2" in shown
    filters = LoopFilters.from_design(process_design)
    shown = _stderr_of(monkeypatch, _Terminal(),
                       lambda: monte_carlo(filters, process_spec, samples=30, chunk=10,
                                           progress=True))
    assert "Monte Carlo:" in shown and "/47 " in shown   # nominal, 16 corners, 30 draws
    assert _stderr_of(monkeypatch, io.StringIO(),
                      lambda: dobsyn.design(process_spec, progress=True)) == ""
