"""Benchmark: cost of one sample of the discrete DOB, in Python and in the exported C.

Rotary flexible arm (docs/method.md section 7) at Ts = 2 ms.  Prints, in one process:

* building the DiscreteDOB (discretization + sampled-loop certificates over the family);
* ``DiscreteDOB.step`` per sample (pure Python over the sections);
* the per-sample loop a scipy user would otherwise write: ``scipy.signal.sosfilt`` on one
  sample with carried ``zi``, for both filters, plus the delay line;
* ``dob_step`` of the exported dob.c in double and in float (single precision, re-realized
  as the certificates demand), compiled with ``cc -O2``, timed over 10^7 samples by the C
  program itself (clock_gettime), and its largest deviation from Python;
* the certificates lost to single precision on both shipped examples (written into
  docs/export.md);
* the single-precision Structured Text block run by the tests' ST interpreter (a check that
  it runs and agrees, within the stated roundoff bound; its speed means nothing).

    python benchmarks/bench_digital.py [--ts 0.002] [--samples 20000]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.signal as sig
from doc_markers import write_between

import dobsyn
from dobsyn.digital import DiscreteDOB
from dobsyn.examples import example_path
from dobsyn.export import c_header, c_source, st_source

DOCS = Path(__file__).resolve().parents[1] / "docs" / "export.md"

C_MAIN = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "dob.h"
static dob_state_t s;
int main(int argc, char **argv) {
    long n = 10000000, k;
    double acc = 0.0, y, ur;
    struct timespec t0, t1;
    (void)argv;
    dob_init(&s);
    if (argc > 1) {   /* check mode: echo dob_step for the inputs on stdin */
        while (scanf("%lf %lf", &y, &ur) == 2)
            printf("%.17g\n", (double)dob_step(&s, (dob_real_t)y, (dob_real_t)ur));
        return 0;
    }
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < n; ++k)
        acc += dob_step(&s, (dob_real_t)(1e-3 * (double)(k % 1000)), (dob_real_t)0.1);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%.6g %g\n", ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / n, acc);
    return 0;
}
"""


def scipy_loop(dob: DiscreteDOB, y: np.ndarray, ur: np.ndarray) -> np.ndarray:
    """The same DOB written with scipy.signal.sosfilt one sample at a time."""
    df = dob.filters
    zq, zp = np.zeros((len(df.q_sos), 2)), np.zeros((len(df.qp_sos), 2))
    line = np.zeros(df.q_delay)
    out = np.empty(y.size)
    for k in range(y.size):
        q, zq = sig.sosfilt(df.q_sos, line[k % df.q_delay:k % df.q_delay + 1], zi=zq)
        qp, zp = sig.sosfilt(df.qp_sos, y[k:k + 1], zi=zp)
        u = min(max(ur[k] - (qp[0] - q[0]), dob.u_min), dob.u_max)
        line[k % df.q_delay] = u
        out[k] = u
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ts", type=float, default=0.002)
    ap.add_argument("--samples", type=int, default=20000)
    args = ap.parse_args()

    d = dobsyn.design(dobsyn.load_config(example_path("rotary")))
    t0 = time.perf_counter()
    dob = DiscreteDOB.from_design(d, args.ts)
    t_build = time.perf_counter() - t0
    df = dob.filters
    print(f"rotary arm, Ts = {args.ts:g} s: {len(df.q_sos)} + {len(df.qp_sos)} sections, delay "
          f"line {df.q_delay}; built and certified over "
          f"{dob.certificates.family_members_checked} members in {t_build:.2f} s")

    rng = np.random.default_rng(0)
    y = 0.01 * rng.standard_normal(args.samples)
    ur = np.full(args.samples, 0.1)
    t0 = time.perf_counter()
    u_py = np.array([dob.step(a, b) for a, b in zip(y.tolist(), ur.tolist(), strict=False)])
    t_py = (time.perf_counter() - t0) / args.samples
    dob.reset()
    t0 = time.perf_counter()
    u_sp = scipy_loop(dob, y, ur)
    t_sp = (time.perf_counter() - t0) / args.samples
    print(f"DiscreteDOB.step      {t_py * 1e6:8.2f} us/sample")
    print(f"scipy sosfilt loop    {t_sp * 1e6:8.2f} us/sample  (step is {t_sp / t_py:.1f}x faster; "
          f"max |difference| {np.max(np.abs(u_sp - u_py)):.1e})")

    single = DiscreteDOB.from_design(d, args.ts, precision="single")
    print(f"single precision: {single.filters.form} sections "
          f"({single.realization_note or 'direct form kept'})")
    u_single = np.array([single.step(a, b) for a, b in zip(y.tolist(), ur.tolist(),
                                                           strict=False)])
    if shutil.which("cc") is None:
        print("no C compiler (cc): C timing skipped")
    else:
        for name, filt, ref in (("double", dob, u_py), ("float", single, u_single)):
            ns, u_c = c_timing(filt, y, ur)
            print(f"dob_step (C {name:6s} -O2) {ns / 1e3:8.4f} us/sample  (Python step / C = "
                  f"{t_py * 1e9 / ns:.0f}x; max |C - Python| over {args.samples} samples "
                  f"{np.max(np.abs(u_c - ref)):.1e})")
    float32_margins({"process": 0.01, "rotary": args.ts})
    # the Structured Text block in the tests' interpreter: a check that it runs, not a speed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from st_interpreter import FunctionBlock
    fb = FunctionBlock(st_source(single))
    n_st = min(args.samples, 2000)
    t0 = time.perf_counter()
    u_st = np.array([float(fb(y=a, u_r=b, manual=False, u_manual=0.0, reset=False).vars["u"])
                     for a, b in zip(y[:n_st].tolist(), ur[:n_st].tolist(), strict=False)])
    t_st = (time.perf_counter() - t0) / n_st
    print(f"ST (REAL) interpreted {t_st * 1e6:8.1f} us/sample  (the tests' interpreter; max "
          f"|ST - Python| over {n_st} samples {np.max(np.abs(u_st - u_single[:n_st])):.1e}, "
          f"stated roundoff bound {single.certificates.roundoff_per_unit:.1e} per unit peak)")


def float32_margins(ts_of: dict[str, float]) -> None:
    """What single precision costs on each shipped example: the certificates of the stored
    float32 sections against the double ones (a re-realization said where it was needed),
    printed and written into docs/export.md."""
    rows = ["| example, Ts | single precision: the form taken | sampled max \\|M_d - 1\\|, "
            "double -> single | roundoff bound per unit peak, single (double) |",
            "|---|---|---|---|"]
    for name, ts in ts_of.items():
        d = dobsyn.design(dobsyn.load_config(example_path(name)))
        cd, cs = (DiscreteDOB.from_design(d, ts, precision=p) for p in ("double", "single"))
        a, b = cd.certificates, cs.certificates
        print(f"{name:8s} Ts = {ts:g} s: single precision in {b.realization} form; sampled "
              f"max |M_d - 1| {a.family_worst_rs:.8f} -> {b.family_worst_rs:.8f} (lost "
              f"{b.family_worst_rs - a.family_worst_rs:+.1e}); noise gain {a.noise_gain:.6g} -> "
              f"{b.noise_gain:.6g}; DC {b.q_dc:.8f} / {b.loop_dc:.8f}; roundoff bound "
              f"{a.roundoff_per_unit:.1e} -> {b.roundoff_per_unit:.1e} per unit peak")
        why = (cs.realization_note or "direct form kept").replace("|", "\\|")
        rows.append(f"| {name}, {ts:g} s | {why} | {a.family_worst_rs:.8f} -> "
                    f"{b.family_worst_rs:.8f} ({b.family_worst_rs - a.family_worst_rs:+.1e}) | "
                    f"{b.roundoff_per_unit:.1e} ({a.roundoff_per_unit:.1e}) |")
    write_between(DOCS, "bench_digital", "\n".join(rows))


def c_timing(dob: DiscreteDOB, y: np.ndarray, ur: np.ndarray) -> tuple[float, np.ndarray]:
    """ns per dob_step of the exported C (10^7 samples, timed by the program) and its output
    for the inputs (y, ur)."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "dob.h").write_text(c_header(dob))
        (tmp / "dob.c").write_text(c_source(dob))
        (tmp / "main.c").write_text(C_MAIN)
        exe = tmp / "bench"
        subprocess.run(["cc", "-std=c99", "-O2", "-o", str(exe), str(tmp / "main.c"),
                        str(tmp / "dob.c")], check=True)
        ns = float(subprocess.run([str(exe)], capture_output=True, text=True,
                                  check=True).stdout.split()[0])
        lines = "".join(f"{a!r} {b!r}\n" for a, b in zip(y.tolist(), ur.tolist(), strict=False))
        u_c = np.array(subprocess.run([str(exe), "check"], input=lines, capture_output=True,
                                      text=True, check=True).stdout.split(), float)
    return ns, u_c


if __name__ == "__main__":
    main()
