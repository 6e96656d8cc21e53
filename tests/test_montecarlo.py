"""Monte Carlo streamed from workers (issue 14): only metrics come back, and they do not
depend on the number of workers or the chunk size; they equal the in-process simulation."""

import numpy as np
import pytest

from dobsyn.loop import LoopFilters
from dobsyn.simulation import monte_carlo, run_simulation


@pytest.fixture(scope="module")
def setup(process_design):
    return LoopFilters.from_design(process_design), process_design.spec


def _same_summary(got: dict, want: dict) -> None:
    """Two summaries equal to 1e-12, key by key (None where no run diverged)."""
    assert got.keys() == want.keys()
    for k, v in want.items():
        assert got[k] == (pytest.approx(v, rel=1e-12) if v is not None else None), k


def _same(a, b, exact=True):
    assert a.param_names == b.param_names
    assert np.array_equal(a.params, b.params)
    for k in a.metrics:
        x, y = a.metrics[k], b.metrics[k]
        if exact:
            assert np.array_equal(x, y, equal_nan=True), k
        else:
            assert np.allclose(x, y, rtol=1e-12, atol=0, equal_nan=True), k


def test_streamed_metrics_equal_the_full_simulation(setup):
    filters, spec = setup
    full = run_simulation(filters, spec, samples=12)
    mc = monte_carlo(filters, spec, samples=12, chunk=5)
    _same_summary(mc.summary(), full.summary())
    recs = mc.to_records()
    assert [r["params"] for r in recs] == full.params
    for r, m in zip(recs, full.to_records(), strict=False):
        for k, v in m["metrics"].items():
            assert r["metrics"][k] == pytest.approx(v, rel=1e-12) if v is not None \
                else r["metrics"][k] is None


@pytest.fixture(scope="module")
def two_workers():
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as client:
        yield cluster, client


@pytest.mark.slow
def test_identical_on_one_and_two_workers_and_any_chunking(setup, two_workers):
    distributed = pytest.importorskip("dask.distributed")
    filters, spec = setup
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as client:
        runs = [monte_carlo(filters, spec, samples=20, executor=client.get_executor(), chunk=6)]
    client = two_workers[1]
    runs += [monte_carlo(filters, spec, samples=20, executor=client.get_executor(), chunk=c)
             for c in (6, 17)]
    _same(runs[0], runs[1])
    _same(runs[0], runs[2])
    _same(runs[0], monte_carlo(filters, spec, samples=20, chunk=40), exact=False)
    corners = len(spec.family().corner_params())
    assert runs[0].metrics["iae"].size == 1 + corners + 20   # nominal, corners, draws


@pytest.mark.slow
def test_cli_simulate_on_a_scheduler_writes_the_same_samples(process_design, tmp_path,
                                                              two_workers):
    import json

    from dobsyn.cli import main
    for d in ("local", "cluster"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "design.json").write_text(json.dumps(process_design.to_dict()))
    assert main(["simulate", "--example", "process", "--out", str(tmp_path / "local"),
                 "--samples", "6"]) == 0
    args = ["simulate", "--example", "process", "--out", str(tmp_path / "cluster"),
            "--samples", "6", "--scheduler", two_workers[0].scheduler_address, "--chunk", "4"]
    assert main(args) == 0
    assert main(args + ["--save-trajectories"]) == 2      # metrics only on a cluster
    a, b = (json.loads((tmp_path / d / "simulation.json").read_text())
            for d in ("local", "cluster"))
    _same_summary(a["summary"], b["summary"])
    assert [s["params"] for s in a["samples"]] == [s["params"] for s in b["samples"]]
    for x, y in zip(a["samples"], b["samples"], strict=False):
        assert x["metrics"]["iae"] == pytest.approx(y["metrics"]["iae"], rel=1e-12)


@pytest.mark.parametrize("first, count", [(0, 7), (5, 1), (123, 40), (999, 3)])
def test_draws_from_their_indices_equal_the_whole_sequence(setup, first, count):
    """A worker makes draws first..first+count-1 without the ones before (the generator
    advanced past them): the same numbers as slicing the whole seeded sequence."""
    _, spec = setup
    fam = spec.family()
    whole = fam.sample_params(first + count + 10, seed=7)
    assert fam.sample_rows(first, count, seed=7) == whole[first:first + count]
    assert fam.sample_rows(first, count, seed=8) != whole[first:first + count]
