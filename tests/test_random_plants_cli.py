"""Seeded stable plants drawn widely, each designed at defaults through the CLI (only
``[plant]`` given): the answer is exit 0, or exit 3 naming the limit that stops it, never 1
(an internal error).  Orders 1-8, real poles and complex pairs, RHP zeros, delays from 0 to
10 time constants, gains from 1e-6 to 1e6, time constants from milliseconds to days.

Twenty draws run in CI; ``DOBSYN_PLANT_DRAWS=200 python -m pytest
tests/test_random_plants_cli.py`` runs more (docs/development.md has the count and the
outcome of the last such run)."""

import contextlib
import io
import math
import os

import numpy as np
import pytest

from dobsyn.cli import main

DRAWS = int(os.environ.get("DOBSYN_PLANT_DRAWS", "20"))
SEED = 20261221
#: the words an infeasible design names its limit with (exit 3)
LIMIT_WORDS = ("rs_target", "noise", "ms", "max_order", "sensitivity", "RS target",
               "robust", "limit")


def draw_plant(rng: np.random.Generator) -> tuple[list[float], list[float], float, str]:
    """``(num, den, delay, what)`` of one stable plant: its time scale ``T`` log-uniform over
    1 ms .. 1 day, ``n`` poles within a decade of ``1/T`` (real, or complex pairs of damping
    0.1-1), up to two RHP zeros and some LHP zeros within a decade, a gain log-uniform over
    1e-6 .. 1e6 of either sign, a delay of 0 (one draw in five) or up to 10 T."""
    T = 10.0 ** rng.uniform(-3.0, math.log10(86400.0))
    n = int(rng.integers(1, 9))
    poles: list[complex] = []
    while len(poles) < n:
        w = 10.0 ** rng.uniform(-1.0, 1.0) / T
        if n - len(poles) >= 2 and rng.random() < 0.4:
            zeta = rng.uniform(0.1, 1.0)
            poles += [w * (-zeta + 1j * math.sqrt(1 - zeta ** 2)),
                      w * (-zeta - 1j * math.sqrt(1 - zeta ** 2))]
        else:
            poles.append(-w)
    n_rhp = int(rng.integers(0, min(2, n - 1) + 1)) if n > 1 else 0
    n_lhp = int(rng.integers(0, n - n_rhp)) if n - n_rhp > 1 else 0
    zeros = [10.0 ** rng.uniform(-1.0, 1.0) / T for _ in range(n_rhp)]
    zeros += [-10.0 ** rng.uniform(-1.0, 1.0) / T for _ in range(n_lhp)]
    k = (10.0 ** rng.uniform(-6.0, 6.0)) * (1 if rng.random() < 0.8 else -1)
    den = np.real(np.poly(poles))
    num = np.real(np.poly(zeros)) if zeros else np.array([1.0])
    num = num * k * den[-1] / num[-1]       # DC gain k
    delay = 0.0 if rng.random() < 0.2 else float(rng.uniform(0.0, 10.0) * T)
    what = (f"order {n}, T {T:.3g}, {n_rhp} RHP zero(s), gain {k:.3g}, delay {delay:.3g}, "
            f"poles {np.round(poles, 6).tolist()}")
    return num.tolist(), den.tolist(), delay, what


def _toml(num, den, delay) -> str:
    return (f"[plant]\nnum = {[float(x) for x in num]!r}\nden = {[float(x) for x in den]!r}\n"
            f"delay = {delay!r}\n")


def check_draw(i: int, tmp_path) -> int:
    """Draw ``i`` designed at defaults through the CLI: exit 0 with its design.json, or exit 3
    naming a limit; returns the exit status."""
    num, den, delay, what = draw_plant(np.random.default_rng([SEED, i]))
    cfg = tmp_path / "p.toml"
    cfg.write_text(_toml(num, den, delay))
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["design", str(cfg), "--out", str(tmp_path / "o")])
    assert rc in (0, 3), f"draw {i} ({what}): exit {rc}: {err.getvalue()}"
    if rc == 0:
        assert (tmp_path / "o" / "design.json").is_file()
    else:
        assert any(w in err.getvalue() for w in LIMIT_WORDS), (what, err.getvalue())
    return rc


# the even draws here, the odd ones in test_random_plants_cli_odd.py: the test runner keeps
# a file on one worker, and a draw takes 8 to 110 s
@pytest.mark.slow
@pytest.mark.parametrize("i", range(0, DRAWS, 2))
def test_a_random_stable_plant_designs_or_names_its_limit(i, tmp_path):
    check_draw(i, tmp_path)
