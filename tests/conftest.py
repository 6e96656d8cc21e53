import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    # one pytest worker per core: a worker's BLAS and numba threads would only contend with
    # the other workers (set before numpy and numba are imported)
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS",
                 "DOBSYN_THREADS"):   # DOBSYN_THREADS: a design's candidates one after another
        os.environ.setdefault(_var, "1")

import collections
import contextlib
import dataclasses
import fcntl
import io
import itertools
import shutil

import numpy as np
import pytest

import dobsyn
from dobsyn.examples import example_path
from reference import process_plant

PROCESS_NOMINAL = dict(K=1.0, Tz=0.5, T1=1.0, T2=2.0, tau=0.3)
PROCESS_BOX = dict(K=(0.8, 1.2), Tz=(0.4, 0.6), T1=(0.8, 1.2), tau=(0.2, 0.4))


def process_members(n_random=40, seed=123):
    """Corners and random draws of the process family, built by the test's own formula."""
    names = list(PROCESS_BOX)
    pts = [dict(zip(names, c, strict=False)) for c in itertools.product(*PROCESS_BOX.values())]
    rng = np.random.default_rng(seed)
    for _ in range(n_random):
        pts.append({k: rng.uniform(*PROCESS_BOX[k]) for k in names})
    return [process_plant(**{**PROCESS_NOMINAL, **p}) for p in pts]


@pytest.fixture(scope="session")
def process_spec():
    """The shipped process example with the source's H-infinity engine: the tests of the
    seed method, certificates, simulation and export run on it (fast and fixed)."""
    spec = dobsyn.load_config(example_path("process"))
    return dataclasses.replace(spec, design=dataclasses.replace(spec.design, engine="hinf"))


@pytest.fixture(scope="session")
def process_design(process_spec):
    return dobsyn.design(process_spec)


@contextlib.contextmanager
def shared_folder(tmp_path_factory, name: str):
    """``(folder, first)``: a folder every xdist worker of this session sees, locked while the
    first worker to ask fills it (``first`` True for that one), so that a fixture made of
    files is built once per session rather than once per worker."""
    base = tmp_path_factory.getbasetemp()
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        out = root / name
        first = not (out / ".done").exists()
        if first:
            shutil.rmtree(out, ignore_errors=True)
            out.mkdir()
        yield out, first
        (out / ".done").touch()


@pytest.fixture(scope="session")
def process_design_dir(tmp_path_factory):
    """``dobsyn design --example process`` once per session: the folder with its design.json
    and what the command printed, ``summary.txt`` (tests that add files to it copy it first)."""
    from dobsyn.cli import main
    with shared_folder(tmp_path_factory, "process_cli") as (out, first):
        if first:
            text = io.StringIO()
            with contextlib.redirect_stdout(text):
                assert main(["design", "--example", "process", "--out", str(out)]) == 0
            (out / "summary.txt").write_text(text.getvalue())
    return out


@pytest.fixture(scope="session")
def process_best(process_design_dir):
    """The shipped process example as a user gets it: engine "best", the design
    :func:`process_design_dir` wrote, read back by ``dobsyn.load_design`` (its Q from the
    stored factors, its certificates recomputed; the design is not run a second time)."""
    return dobsyn.load_design(process_design_dir / "design.json")


def pytest_collection_modifyitems(config, items):
    """Files with slow tests run first, the most slow tests first: with one worker per file
    (--dist loadfile) and files taken in collection order, the long files otherwise came last
    (alphabetically) and left one worker alone with the last of them for minutes."""
    slow = collections.Counter(str(i.fspath) for i in items if i.get_closest_marker("slow"))
    items.sort(key=lambda i: -slow[str(i.fspath)])   # stable: a file's own order is kept
