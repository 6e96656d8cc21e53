"""Fleet design on a real Dask cluster (issue 14): six configurations, one invalid and one
infeasible, on a LocalCluster of two worker processes; the table is checked against single
designs made here, and the CLI's exit status and files against the documented ones."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import dobsyn
from dobsyn.batch import FleetRow, run_batch
from dobsyn.cli import main
from dobsyn.objective import objective_scenario
from dobsyn.simulation import worst_iae

PLANTS = {
    "fopdt": ("[1.0]", "[1.0, 1.0]", 0.5),
    "slow": ("[2.0]", "[3.0, 1.0]", 1.0),
    "lag": ("[1.0]", "[10.0, 1.0]", 0.5),
    "nmp": ("[-0.5, 1.0]", "[2.0, 3.0, 1.0]", 0.3),
}


def _configs(folder: Path) -> list[Path]:
    out = []
    for name, (num, den, delay) in PLANTS.items():
        p = folder / f"{name}.toml"
        p.write_text(f"[plant]\nnum = {num}\nden = {den}\ndelay = {delay}\n"
                     "[design]\nengine = \"fixed\"\n", encoding="utf-8")
        out.append(p)
    bad = folder / "bad.toml"
    bad.write_text("[plant]\nnum = [1.0]\nden = [1.0, 1.0]\ndelay = -0.5\n", encoding="utf-8")
    infeasible = folder / "infeasible.toml"
    infeasible.write_text("[plant]\nnum = [1.0]\nden = [1.0, 1.0]\ndelay = 0.5\n"
                          "[design]\nengine = \"fixed\"\nnoise_gain = 0.5\n", encoding="utf-8")
    return out + [bad, infeasible]


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    distributed = pytest.importorskip("dask.distributed")
    folder = tmp_path_factory.mktemp("configs")
    configs = _configs(folder)
    out = tmp_path_factory.mktemp("fleet")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as client:
        rows = run_batch([str(c) for c in configs], out, client=client)
    return configs, out, rows


@pytest.mark.slow
def test_every_config_has_a_row_in_order_with_its_status(fleet):
    configs, out, rows = fleet
    assert [Path(r.config).name for r in rows] == [c.name for c in configs]
    status = {Path(r.config).stem: r.status for r in rows}
    assert status == {"fopdt": "ok", "slow": "ok", "lag": "ok", "nmp": "ok",
                      "bad": "bad_input", "infeasible": "infeasible"}
    bad = next(r for r in rows if r.status == "bad_input")
    assert "delay" in bad.message and bad.folder is None
    assert "noise" in next(r for r in rows if r.status == "infeasible").message


@pytest.mark.slow
def test_the_table_equals_single_designs(fleet):
    configs, out, rows = fleet
    for c, r in zip(configs, rows, strict=False):
        if r.status != "ok":
            continue
        d = dobsyn.design(dobsyn.load_config(c))     # in this process, not on the cluster
        cert = d.certificates
        assert r.bandwidth == pytest.approx(cert.disturbance_bandwidth, rel=1e-9)
        assert r.rs_margin == pytest.approx(cert.family_worst_rs, rel=1e-9)
        assert r.noise_gain == pytest.approx(cert.noise_gain, rel=1e-9)
        spec = dobsyn.load_config(c)
        own = worst_iae(d.qfilter, d.plant, spec.family().members(), objective_scenario(spec))
        assert r.worst_iae == pytest.approx(own, rel=1e-9)
        assert r.delay == d.plant.delay and r.engine == "fixed"
        assert r.limits == d.limit_statement()
        # the design written by the worker is that design
        doc = json.loads((Path(r.folder) / "design.json").read_text(encoding="utf-8"))
        assert np.allclose(doc["q"]["den"], d.to_dict()["q"]["den"], rtol=1e-12)


@pytest.mark.slow
def test_fleet_json_and_csv_hold_the_same_rows(fleet):
    _, out, rows = fleet
    doc = json.loads((out / "fleet.json").read_text(encoding="utf-8"))
    assert doc == [r.to_dict() for r in rows]
    with open(out / "fleet.csv", newline="", encoding="utf-8") as f:
        table = list(csv.DictReader(f))
    assert [t["status"] for t in table] == [r.status for r in rows]
    for t, r in zip(table, rows, strict=False):
        if r.status == "ok":
            assert float(t["worst_iae"]) == pytest.approx(r.worst_iae, rel=1e-12)
    assert set(table[0]) == set(FleetRow.__dataclass_fields__)
    assert (out / "fleet.png").stat().st_size > 1000
    assert not list(out.rglob(".*.json"))     # no temporary file left behind


def test_cli_batch_exit_status_and_bad_arguments(tmp_path):
    configs = _configs(tmp_path)
    ok = [str(configs[0])]
    assert main(["batch", *ok, "--out", str(tmp_path / "a"), "--workers", "1"]) == 0
    assert json.loads((tmp_path / "a" / "fleet.json").read_text())[0]["status"] == "ok"
    # one infeasible config: the batch completes, the status is that of the worst row
    assert main(["batch", ok[0], str(configs[-1]), "--out", str(tmp_path / "b"),
                 "--workers", "1"]) == 3
    assert main(["batch", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "c")]) == 2
    assert not (tmp_path / "c").exists()
    assert main(["batch", *ok, "--workers", "0", "--out", str(tmp_path / "d")]) == 2
