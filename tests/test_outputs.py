"""One owner of the output folder (issue 38 item 4): comparison.json, simulation.json,
identification.json and dob.json each carry their format and layout version, are read back
through one reader that refuses another document or a newer layout, and are written the same
way by the CLI and by the fleet runner, whose best baseline is the comparison's own."""

import json
import shutil

import pytest

from dobsyn import __version__
from dobsyn.cli import main
from dobsyn.errors import InputError
from dobsyn.outputs import DOCUMENTS, FORMAT_VERSION, read_document, write_document


@pytest.mark.parametrize("name", sorted(DOCUMENTS))
def test_each_document_is_written_with_its_format_and_read_back(name, tmp_path):
    written = write_document(tmp_path, name, {"x": 1.5, "bad": float("inf"),
                                              "format": "overridden"})
    on_disk = json.loads((tmp_path / name).read_text())   # strict JSON: inf became null
    assert on_disk == written == {"format": DOCUMENTS[name], "format_version": FORMAT_VERSION,
                                  "dobsyn_version": __version__, "x": 1.5, "bad": None}
    assert read_document(tmp_path / name) == written == read_document(tmp_path, name)
    assert [p.name for p in tmp_path.iterdir()] == [name]   # no temporary file left


def test_the_reader_refuses_what_is_not_its_document(tmp_path):
    write_document(tmp_path, "comparison.json", {"methods": []})
    shutil.copy(tmp_path / "comparison.json", tmp_path / "simulation.json")
    with pytest.raises(InputError, match="simulation.json.*'dobsyn-comparison' document"):
        read_document(tmp_path / "simulation.json")
    newer = {**read_document(tmp_path / "comparison.json"), "format_version": FORMAT_VERSION + 1}
    (tmp_path / "comparison.json").write_text(json.dumps(newer))
    with pytest.raises(InputError, match="format_version 2"):
        read_document(tmp_path / "comparison.json")
    (tmp_path / "dob.json").write_text("{not json")
    with pytest.raises(InputError, match="dob.json.*not JSON"):
        read_document(tmp_path / "dob.json")
    (tmp_path / "dob.json").write_text("[1, 2]")
    with pytest.raises(InputError, match="JSON object"):
        read_document(tmp_path / "dob.json")
    with pytest.raises(InputError, match="cannot read"):
        read_document(tmp_path / "identification.json")


def test_a_document_from_before_the_format_keys_reads_as_layout_0(tmp_path):
    (tmp_path / "comparison.json").write_text(json.dumps({"methods": [], "dobsyn_version": "0"}))
    assert read_document(tmp_path / "comparison.json")["methods"] == []


def test_every_document_the_commands_write_is_stamped(tmp_path, process_design_dir):
    out = tmp_path / "o"
    shutil.copytree(process_design_dir, out)
    assert main(["simulate", "--example", "process", "--out", str(out), "--samples", "2"]) == 0
    assert main(["export", str(out / "design.json"), "--ts", "0.05", "--out",
                 str(out / "fw")]) == 0
    assert main(["identify", "--example", "servo", "--out", str(out / "frd")]) == 0
    assert main(["identify", "--example", "wood_berry_step", "--out", str(out / "step")]) == 0
    for path in (out / "simulation.json", out / "fw" / "dob.json",
                 out / "frd" / "identification.json", out / "step" / "identification.json"):
        doc = json.loads(path.read_text())
        assert (doc["format"], doc["format_version"], doc["dobsyn_version"]) == \
            (DOCUMENTS[path.name], FORMAT_VERSION, __version__), path
        assert read_document(path) == doc


@pytest.mark.slow
def test_the_fleet_writes_the_comparison_as_the_cli_and_picks_its_best_baseline(tmp_path):
    """A fleet row's best baseline is :func:`dobsyn.compare.best_baseline` of the
    comparison.json beside it (one rule: the baselines, never the no-DOB row)."""
    from dobsyn.batch import run_batch
    from dobsyn.compare import BASELINES, best_baseline
    from dobsyn.examples import example_path

    rows = run_batch([str(example_path("process"))], tmp_path, workers=1, compare=True)
    doc = read_document(tmp_path / "process" / "comparison.json")
    best, _ = best_baseline(doc["methods"])
    assert rows[0].best_baseline == best["name"] and best["name"] in BASELINES
    assert rows[0].best_baseline_iae == best["worst_iae"]
