"""A reader that leaves early (``| head``, a pager quit) neither fails a command nor
half-writes its folder: each command that writes files is run with a standard output that
breaks after its first line, and must exit 0 with every file of its folder in place."""

import contextlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from dobsyn.cli import main


class _LeavesAfterOneLine:
    """A pipe whose reader takes one line and goes: every later write raises, as on a
    closed pipe."""

    def __init__(self) -> None:
        self.text = ""

    def write(self, text: str) -> int:
        if "\n" in self.text:
            raise BrokenPipeError(32, "Broken pipe")
        self.text += text
        return len(text)

    def flush(self) -> None:
        if "\n" in self.text:
            raise BrokenPipeError(32, "Broken pipe")


def _run_leaving(argv) -> int:
    with contextlib.redirect_stdout(_LeavesAfterOneLine()):
        return main(argv)


def _files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()}


def test_identify_piped_to_head_writes_its_whole_folder(tmp_path):
    """The case reported: ``dobsyn identify ... | head -1`` ended in "internal error:
    BrokenPipeError" with exit 1 and left ``figures/`` without identified.toml.  Run as the
    shell runs it: a real pipe whose reader closes it after one line."""
    out = tmp_path / "id"
    proc = subprocess.Popen([sys.executable, "-m", "dobsyn.cli", "identify", "--example",
                             "wood_berry_step", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = proc.stdout.readline()
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=300) == 0, err
    assert first.startswith(b"structure") and "Error" not in err
    assert {"identified.toml", "identification.json"} <= _files(out)
    assert any(f.startswith("figures") for f in _files(out))


def test_a_pipe_reader_that_leaves_is_what_the_fake_stream_does(tmp_path):
    """The in-process stand-in breaks as a pipe does: a bare print after its first line
    raises BrokenPipeError (so the tests below would see a command that did not catch it)."""
    fake = _LeavesAfterOneLine()
    print("one", file=fake)
    with pytest.raises(BrokenPipeError):
        print("two", file=fake)


@pytest.mark.parametrize("argv, expected", [
    (["export", "{out}/design.json", "--out", "{out}/fw"], {"fw/dob.json", "fw/dob.h",
                                                             "fw/dob.c"}),
    (["export", "{out}/design.json", "--out", "{out}/fw", "--format", "st"],
     {"fw/dob.json", "fw/dob.st"}),
    (["simulate", "--example", "process", "--out", "{out}", "--samples", "2"],
     {"simulation.json"}),
])
def test_commands_finish_their_files_when_the_reader_leaves(tmp_path, process_design_dir,
                                                            argv, expected):
    out = tmp_path / "o"
    shutil.copytree(process_design_dir, out)
    assert _run_leaving([a.format(out=out) for a in argv]) == 0
    assert expected <= _files(out)
    assert not [f for f in _files(out) if os.path.basename(f).startswith(".") and f != ".done"]


@pytest.mark.slow
def test_design_report_compare_and_batch_finish_their_files_when_the_reader_leaves(tmp_path):
    cfg = tmp_path / "p.toml"
    cfg.write_text("[plant]\nnum = [1.0]\nden = [1.0, 1.0]\ndelay = 1.0\n")
    out = tmp_path / "o"
    assert _run_leaving(["design", str(cfg), "--out", str(out)]) == 0
    assert "design.json" in _files(out)
    shutil.copy(cfg, out / "p.toml")
    assert _run_leaving(["report", str(out), "--samples", "2"]) == 0
    assert {"report.html", "report.md"} <= _files(out)
    assert _run_leaving(["compare", str(cfg), "--out", str(out), "--no-tradeoff"]) == 0
    assert {"comparison.json", "comparison.md"} <= _files(out)
    fleet = tmp_path / "fleet"
    assert _run_leaving(["batch", str(cfg), "--out", str(fleet)]) == 0
    assert {"fleet.json", "fleet.csv", "fleet.png"} <= _files(fleet)
