"""The design report: figures with one-line captions, as Markdown and one self-contained HTML.

Times in the model's time unit and frequencies in rad per that unit (on log axes),
magnitudes absolute on log axes unless stated, phases in degrees.  Every figure is computed
with exact delays.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")  # files only, no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .units import rate  # noqa: E402

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from .compare import Comparison
    from .design_result import Design
    from .identification.data import Experiment
    from .identification.frd import FrdIdentification
    from .identification.identify import Identification
    from .identification.recording import Trace
    from .plant import DelayPlant
    from .simulation.runs import SimulationResult

__all__ = ["tradeoff_figure", "envelope_figure", "frequency_figure", "uncertainty_figure",
           "robustness_figure", "pole_zero_figure", "recovery_figure", "time_figure",
           "write_report", "verdict", "next_step", "CAPTIONS"]

_COLORS = {"dobsyn": "C4", "hinf_dob": "C0", "allpass_dob": "C1", "pid": "C2", "no_dob": "C7",
           "conventional_dob": "C3", "convex_dob": "C5", "fsp": "C6", "simc_pid": "C8"}


def tradeoff_figure(tradeoff: dict, rs_margin: float) -> Figure:
    """Each method's front: worst-case IAE against noise gain, every method tuned at the
    same RS target and ms for each noise-gain bound (:func:`dobsyn.compare.compare`).

    Parameters
    ----------
    tradeoff : dict
        ``Comparison.tradeoff``: method name -> points ``{knob, noise_gain, worst_iae}``.
    rs_margin : float
        The RS target the fronts were tuned at (in the title).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (close it after saving).
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for name, pts in tradeoff.items():
        pts = [p for p in pts if p["worst_iae"] is not None]
        if pts:
            ax.plot([p["noise_gain"] for p in pts], [p["worst_iae"] for p in pts], "o-",
                    color=_COLORS.get(name), label=name)
    ax.set_xscale("log")
    ax.set_xlabel("noise gain max |u/n| (absolute)")
    ax.set_ylabel("worst-case IAE over the family")
    ax.set_title(f"Trade-off at RS margin <= {rs_margin:.3f}")
    ax.grid(True, which="both", alpha=0.3)
    if ax.lines:   # no fronts when the comparison ran without them
        ax.legend()
    fig.tight_layout()
    return fig


def envelope_figure(comparison: Comparison, time_unit: str = "s", output: str = "y") -> Figure:
    """Output deviation from the nominal reference response: nominal bold, family band.

    Parameters
    ----------
    comparison : Comparison
        An in-process comparison (its simulations).
    time_unit : str
        The model's time unit, for the axis.
    output : str
        The output's name (``[plant] output``), for the axes.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (close it after saving).
    """
    names = [n for n in ("dobsyn", "hinf_dob", "convex_dob", "allpass_dob", "pid", "fsp", "no_dob")
             if n in comparison.results]
    fig, axes = plt.subplots(len(names), 1, figsize=(7.0, 2.0 * len(names) + 0.6), sharex=True,
                             squeeze=False)
    for ax, name in zip(axes[:, 0], names, strict=False):
        r = comparison.results[name]
        e = r.y - r.y_target[None, :]
        ok = r.metrics["stable"]
        col = _COLORS.get(name)
        if ok.any():
            ax.fill_between(r.t, e[ok].min(axis=0), e[ok].max(axis=0), color=col, alpha=0.3,
                            label="family envelope")
        ax.plot(r.t, e[0], color=col, lw=2, label="nominal")
        ax.set_ylabel(f"{output} - target")
        ax.set_title(name, fontsize=9, loc="left")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel(f"time ({time_unit})")
    fig.tight_layout()
    return fig


CAPTIONS = {
    "frequency": "Q filter against its weights: |1 - Q'| should lie under gamma/|W_S| (small "
                 "at low frequency and at each disturbance frequency), |Q'| under "
                 "rs_target/|W_T| where "
                 "the uncertainty is large, |Q Pn^-1| under the noise-gain limit.",
    "frequency_members": "Q filter against the limits it is certified by: |1 - Q'| under the "
                         "sensitivity-peak limit ms, |Q'| under rs_target / max_p |Delta_p| (the "
                         "RS certificate on the members themselves), |Q Pn^-1| under the "
                         "noise-gain limit.",
    "uncertainty": "Multiplicative uncertainty of every checked member (gray) and their envelope: "
                   "the fitted |W_T| must lie on or above the envelope everywhere.",
    "robustness": "Small-gain robust-stability test on the exact-delay loop: every |Delta_p Q'| "
                  "must stay below 1; the dashed line is the design's RS target.",
    "polezero": "Poles (x) and zeros (o) of Pn and of Q: every RHP zero of Pn is also a zero of "
                "Q, so Q Pn^-1 stays stable; Q's poles are all in the left half plane.",
    "recovery": "Compensated plants Pc = P e^{-tau s}/M of the family (thin) and the nominal Pn "
                "e^{-taun s} (bold): they collapse onto the nominal below the DOB bandwidth "
                "(dotted), which is why the prefilter can be designed on the nominal model.",
    "time": "Closed-loop responses with exact delays: reference step, then the input "
            "disturbances; nominal plant bold, the family as a shaded envelope; bottom: control "
            "effort u.",
    "tradeoff": "Worst-case IAE against noise gain, every point at or under the same RS margin: "
                "lower and further left is better.",
    "envelope": "Output deviation from the nominal reference response per method, nominal bold "
                "and the family envelope shaded.",
}


def _w(design: Design, n: int = 1500) -> np.ndarray:
    from .lti import characteristic_band, frequency_grid
    return frequency_grid(characteristic_band(design.plant, design.qfilter), n)


def _members(design: Design) -> list[DelayPlant]:
    fam = design.spec.family()
    return fam.members()


def _perturbed(rows: np.ndarray) -> np.ndarray:
    """Drop members with Delta = 0 (the nominal itself): nothing to plot on a log axis."""
    return rows[rows.max(axis=1) > 1e-9]


def frequency_figure(design: Design) -> Figure:
    """|1 - Q'|, |Q'| and |Q Pn^-1| against the bounds the design was held to
    (:meth:`dobsyn.design_result.Design.bounds`): docs/method.md sections 2-3.

    An H-infinity design shows the bound its synthesis met, ``gamma/|W_S|``, and
    ``rs_target/|W_T|``; a design certified on the members (engines "best", "convex",
    "fixed", and the FSP) shows the sensitivity-peak limit ``ms`` where it holds one and
    ``rs_target / max_p |Delta_p|``, the bound on ``|Q'|`` that its RS certificate is.

    Parameters
    ----------
    design : Design
        Its Q, its bounds, W_S and gamma (H-infinity), or its members.

    Returns
    -------
    matplotlib.figure.Figure
        Three panels, sensitivity, complementary sensitivity, noise to u.
    """
    from .lti import tf_freqresp
    w = _w(design)
    qf, d = design.qfilter, design.spec.design
    qd = qf.q_prime(w)
    held = {b.name: b for b in design.bounds()}
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.5), sharex=True)
    axes[0].loglog(w, np.abs(1 - qd), "C0", label="|1 - Q'|")
    if design.synthesis.gamma is not None:
        axes[0].loglog(w, design.synthesis.gamma / np.abs(tf_freqresp(design.performance_weight,
                                                                      w)),
                       "k--", label="gamma/|W_S| (the bound the synthesis met)")
    if "ms" in held:
        axes[0].axhline(d.ms, color="k", ls=":", label="ms (sensitivity-peak limit)")
    axes[1].loglog(w, np.abs(qd), "C1", label="|Q'|")
    if design.on_members:
        env = np.abs(design.spec.family().deltas(w, _members(design))).max(axis=0)
        with np.errstate(divide="ignore"):
            axes[1].loglog(w, held["rs_target"].limit / env, "k--",
                           label="rs_target / max_p |Delta_p| (the members' RS bound)")
    else:
        axes[1].loglog(w, held["rs_target"].limit
                       / np.abs(tf_freqresp(design.uncertainty_weight, w)),
                       "k--", label="rs_target/|W_T|")
    axes[1].set_ylim(bottom=max(np.abs(qd).min(), 1e-6), top=10.0)
    axes[2].loglog(w, np.abs(qf.q_over_pn_resp(w)), "C2", label="|Q Pn^-1|")
    axes[2].axhline(d.noise_gain, color="k", ls="--", label="noise-gain limit")
    for ax, lab in zip(axes, ["sensitivity", "complementary", "noise to u"], strict=False):
        ax.set_ylabel(f"{lab} (abs)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1].set_xlabel(f"frequency ({rate(design.time_unit)})")
    fig.tight_layout()
    return fig


def uncertainty_figure(design: Design) -> Figure:
    """The members' |Delta_p(jw)| and the uncertainty weight |W_T| over them (docs/method.md
    section 8).

    Parameters
    ----------
    design : Design
        Its family members and fitted W_T.

    Returns
    -------
    matplotlib.figure.Figure
        The members' |Delta_p|, their envelope and |W_T|.
    """
    from .lti import tf_freqresp
    w = _w(design)
    fam = design.spec.family()
    deltas = _perturbed(np.abs(fam.deltas(w, _members(design))))
    env = deltas.max(axis=0)
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    ax.loglog(w, deltas.T, color="0.7", lw=0.6)
    ax.loglog(w, env, "k", lw=1.5, label="envelope max_p |Delta_p|")
    ax.loglog(w, np.abs(tf_freqresp(design.uncertainty_weight, w)), "C3", lw=2, label="|W_T|")
    ax.set_ylim(bottom=max(env.min() / 10, 1e-4 * env.max()))
    ax.set_xlabel(f"frequency ({rate(design.time_unit)})")
    ax.set_ylabel("|Delta_p(jw)| (abs)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return fig


def robustness_figure(design: Design) -> Figure:
    """|Delta_p Q'| of every member against 1 and the RS target (docs/method.md Eq. 8 on the
    members).

    Parameters
    ----------
    design : Design
        Its members and Q (and the RS target).

    Returns
    -------
    matplotlib.figure.Figure
        One curve per perturbed member, with 1 and rs_target.
    """
    w = _w(design)
    fam = design.spec.family()
    lq = _perturbed(np.abs(fam.deltas(w, _members(design)) * design.qfilter.q_prime(w)[None, :]))
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    ax.loglog(w, lq.T, color="C0", lw=0.6, alpha=0.6)
    ax.set_ylim(1e-4, 2.0)
    ax.axhline(1.0, color="k", label="1 (stability limit)")
    ax.axhline(design.spec.design.rs_target, color="k", ls="--", label="rs_target")
    ax.set_xlabel(f"frequency ({rate(design.time_unit)})")
    ax.set_ylabel("|Delta_p Q'| (abs)")
    ax.set_title(f"worst member {design.certificates.family_worst_rs:.3f}", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def pole_zero_figure(design: Design) -> Figure:
    """Poles and zeros of Pn and of Q (A's zeros mirror Pn's RHP zeros).

    Parameters
    ----------
    design : Design
        Its nominal plant and Q.

    Returns
    -------
    matplotlib.figure.Figure
        The s-plane, Pn and Q roots.
    """
    p = design.plant
    q = design.q
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    ax.plot(p.poles.real, p.poles.imag, "kx", ms=9, label="Pn poles")
    ax.plot(p.zeros.real, p.zeros.imag, "ko", mfc="none", ms=9, label="Pn zeros")
    qp, qz = np.roots(q.den[0][0]), np.roots(q.num[0][0])
    ax.plot(qp.real, qp.imag, "C0x", label="Q poles")
    ax.plot(qz.real, qz.imag, "C0o", mfc="none", ms=5, label="Q zeros")
    ax.axvline(0, color="0.5", lw=0.8)
    ax.set_xscale("symlog", linthresh=1.0)
    ax.set_xlabel(f"real part ({rate(design.time_unit)}, symlog)")
    ax.set_ylabel(f"imaginary part ({rate(design.time_unit)})")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def recovery_figure(design: Design) -> Figure:
    """Bode plot of every member's closed inner loop Pc against the nominal Pn e^{-taun s}: the
    DOB makes each member look nominal below its bandwidth (docs/method.md section 5).

    Parameters
    ----------
    design : Design
        Its members, Q and disturbance bandwidth.

    Returns
    -------
    matplotlib.figure.Figure
        Magnitude and phase of every member's Pc and of Pn e^{-taun s}.
    """
    from .loop import return_difference
    w = _w(design)
    plant = design.plant
    fam = design.spec.family()
    members = _members(design)
    deltas = fam.deltas(w, members)
    pc = np.array([m.freqresp(w) for m in members]) \
        / return_difference(design.qfilter, deltas, w)
    pn = plant.freqresp(w)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.0, 6.0), sharex=True)
    a1.loglog(w, np.abs(pc).T, color="C0", lw=0.6, alpha=0.6)
    a1.loglog(w, np.abs(pn), "k", lw=2, label="nominal Pn e^{-taun s}")
    a2.semilogx(w, np.degrees(np.unwrap(np.angle(pc), axis=1)).T, color="C0", lw=0.6, alpha=0.6)
    a2.semilogx(w, np.degrees(np.unwrap(np.angle(pn))), "k", lw=2)
    bw = design.certificates.disturbance_bandwidth
    for ax in (a1, a2):
        if bw:
            ax.axvline(bw, color="k", ls=":", label="disturbance bandwidth")
        ax.grid(True, which="both", alpha=0.3)
    a1.set_ylabel("|Pc| (abs)")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel(f"frequency ({rate(design.time_unit)})")
    a2.set_ylim(-1080, 180)
    a1.legend(fontsize=8)
    fig.tight_layout()
    return fig


def time_figure(sim: SimulationResult, time_unit: str = "s",
                signals: tuple[str, str] = ("u", "y")) -> Figure:
    """Output and command of every simulated member (family envelope) and the nominal.

    Parameters
    ----------
    sim : SimulationResult
        The family simulation (y, u, stability).
    time_unit : str
        The model's time unit, for the axis.
    signals : tuple of str
        The plant's input and output names, for the axes.

    Returns
    -------
    matplotlib.figure.Figure
        Two panels, y and u: the family's envelope and the nominal run.
    """
    ok = sim.metrics["stable"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.0, 5.6), sharex=True)
    for ax, x in ((a1, sim.y), (a2, sim.u)):
        if ok.any():
            ax.fill_between(sim.t, x[ok].min(axis=0), x[ok].max(axis=0), color="C0", alpha=0.3,
                            label="family envelope")
        ax.plot(sim.t, x[0], "C0", lw=2, label="nominal")
        ax.grid(True, alpha=0.3)
    a1.plot(sim.t, sim.y_target, "k--", lw=1, label="nominal reference response")
    a1.set_ylabel(f"plant output {signals[1]}")
    a2.set_ylabel(f"applied command {signals[0]}")
    a2.set_xlabel(f"time ({time_unit})")
    a1.legend(fontsize=8)
    fig.tight_layout()
    return fig


def identification_figure(ident: Identification, k: int) -> Figure:
    """Record ``k`` of an identification: data against the model (top), the residuals
    (middle), their autocorrelation with its 99 % band (bottom).

    Parameters
    ----------
    ident : Identification
        What :func:`dobsyn.identification.identify` returned.
    k : int
        The record.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    e, f, tests = ident.experiments[k], ident.fits[k], ident.tests[k]
    fig, ax = plt.subplots(3, 1, figsize=(7, 7), constrained_layout=True)
    ax[0].plot(e.t, e.y, ".", ms=2, color="0.5", label="measured")
    ax[0].plot(e.t, f.yhat[0], color="C0", label=f"{f.structure.name} model")
    ax[0].set_title(f"{e.name}: fit {ident.fit_percents()[k]:.1f} %")
    ax[0].set_ylabel(_label(e.signals[2], e.units[2]))
    ax[0].legend(loc="best")
    ax[1].plot(e.t, e.y - f.yhat[0], color="C1", lw=0.8)
    ax[1].set_ylabel("residual")
    ax[1].set_xlabel(_label(e.signals[0], e.time_unit or e.units[0]))
    lags = np.arange(tests.autocorrelation.size)
    ax[2].stem(lags[1:], tests.autocorrelation[1:], basefmt=" ")
    ax[2].axhspan(-tests.band, tests.band, color="C2", alpha=0.2, label="99 % band (white)")
    ax[2].set_xlabel("lag (samples)")
    ax[2].set_ylabel("autocorrelation")
    ax[2].legend(loc="best")
    return fig


def _label(name: str, unit: str | None) -> str:
    return f"{name} [{unit}]" if unit else name


def steps_figure(trace: Trace, experiments: Sequence[Experiment]) -> Figure:
    """A long record with the windows of its bump tests (``dobsyn identify --steps``): the
    input (top) and the output (bottom), each window shaded and numbered.

    Parameters
    ----------
    trace : dobsyn.identification.recording.Trace
        The whole record.
    experiments : sequence of Experiment
        The experiments taken from it.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    fig, ax = plt.subplots(2, 1, figsize=(9, 5), sharex=True, constrained_layout=True)
    for a, x, k in ((ax[0], trace.u, 1), (ax[1], trace.y, 2)):
        a.plot(trace.t, x, lw=0.7, color="0.3")
        a.set_ylabel(_label(trace.signals[k], trace.units[k]))
        for i, e in enumerate(experiments):
            a.axvspan(e.t[0], e.t[-1], color=f"C{i % 10}", alpha=0.2)
            if k == 1:
                a.text(e.t[0], float(np.nanmax(x)), f" {i + 1}", va="top")
    ax[1].set_xlabel(_label(trace.signals[0], trace.time_unit))
    ax[0].set_title(f"{trace.source}: {len(experiments)} experiment(s)")
    return fig


def measurement_figure(ident: FrdIdentification, k: int) -> Figure:
    """Measurement ``k`` of a frequency-response identification: magnitude and phase of the
    data, the member's own model and the nominal.

    Parameters
    ----------
    ident : FrdIdentification
        What :func:`dobsyn.identification.identify_frd` returned.
    k : int
        The measurement.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    m, f, n = ident.measurements[k], ident.fits[k], ident.nominal
    w = np.geomspace(m.w[0], m.w[-1], 2000)
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True, constrained_layout=True)
    for h, style, label in ((m.h, dict(ls="", marker=".", ms=4, color="0.4"), "measured"),
                            (f.freqresp(w), dict(color="C0"), f"own model, order {f.order}"),
                            (n.freqresp(w), dict(color="C1", ls="--"), "nominal")):
        x = m.w if h is m.h else w
        ax[0].loglog(x, np.abs(h), label=label, **style)
        ax[1].semilogx(x, np.degrees(np.unwrap(np.angle(h))), **style)
    ax[0].set_title(f"{m.name}: own model fit {f.fit_percent[0]:.1f} %, nominal "
                    f"{n.fit_percent[k]:.1f} %")
    ax[0].set_ylabel("|P(jw)|")
    ax[0].legend(loc="best")
    ax[1].set_ylabel("phase (deg)")
    ax[1].set_xlabel(f"frequency ({rate(ident.time_unit)})")
    return fig


def identification_figures(out: str | Path, ident: Identification | FrdIdentification
                           ) -> list[Path]:
    """Write ``out/figures/identification_<k>.png``, one per record or measurement.

    Parameters
    ----------
    out : str or pathlib.Path
        Output folder.
    ident : Identification or FrdIdentification
        The identification (step tests or frequency responses).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    from .files import write_figure_atomic
    from .identification import FrdIdentification
    paths = []
    for k in range(len(ident.measurements if isinstance(ident, FrdIdentification)
                       else ident.experiments)):
        fig = (measurement_figure(ident, k) if isinstance(ident, FrdIdentification)
               else identification_figure(ident, k))
        paths.append(write_figure_atomic(fig, Path(out) / "figures" / f"identification_{k}.png"))
        plt.close(fig)
    return paths


def identification_rows(doc: dict) -> list[list[str]]:
    """The identification section's table from identification.json: one row per parameter
    (estimate, 95 % interval, family interval) and one per record (fit %, residual tests).

    Parameters
    ----------
    doc : dict
        An identification.json document.

    Returns
    -------
    list of list of str
        Header row first.
    """
    if doc.get("kind") == "frequency_response":
        unit = doc.get("time_unit", "s")
        rows = [["measurement", f"points ({rate(unit)})", "own model", "fit %", "nominal fit %"]]
        for m, fit in zip(doc["measurements"], doc["nominal"]["fit_percent"], strict=True):
            o = m["model"]
            rows.append([m["name"], f"{m['points']} ({m['w_range'][0]:.4g}-"
                         f"{m['w_range'][1]:.4g})", f"order {o['order']}, delay {o['delay']:.4g}",
                         f"{o['fit_percent'][0]:.1f}", f"{fit:.1f}"])
        return rows
    rows = [["", "value", "95 % interval", "in the family"]]
    fam = doc["family"].get("intervals", {})
    for k, v in doc["nominal"]["params"].items():
        lo, hi = doc["nominal"]["interval"][k]
        f = fam.get(k)
        rows.append([k, f"{v:.5g}", f"[{lo:.4g}, {hi:.4g}]",
                     f"[{f[0]:.4g}, {f[1]:.4g}]" if f else "per record"])
    for r in doc["records"]:
        t = r["residual_tests"]
        tests = "white" if t["white"] else "correlated"
        tests += ", independent of u" if t["independent_of_input"] else ", correlated with u"
        rows.append([r["name"], f"fit {r['fit_percent']:.1f} %", tests, ""])
    return rows


def _headline(design: Design) -> list[tuple[str, str]]:
    d = design.to_dict()
    c, p = d["certificates"], d["plant"]
    z = ", ".join(f"{re:.4g}" + (f"{im:+.4g}j" if im else "") for re, im in p["rhp_zeros"])
    rs_held = "family worst |Delta Q'|" if design.on_members else "RS margin ||W_T Q||"
    rs_info = "RS margin ||W_T Q||" if design.on_members else "family worst |Delta Q'|"
    rs_fig = {"family worst |Delta Q'|": c["family_worst_rs"],
              "RS margin ||W_T Q||": c["robust_stability_margin"]}
    r = rate(design.time_unit)
    return [("engine", design.engine), (f"RHP zeros ({r})", z or "none"),
            (f"delay ({design.time_unit})", f"{p['delay']:.4g}"),
            (f"disturbance bandwidth ({r})", _num(d["performance"]["disturbance_bandwidth"])),
            (f"{rs_held} (target {design.spec.design.rs_target:g})", _num(rs_fig[rs_held])),
            (rs_info + (" (fitted W_T, information)" if design.on_members else ""),
             _num(rs_fig[rs_info])),
            ("family members checked", str(c["family_members_checked"])),
            ("exact-delay Nyquist", "all stable" if c["family_all_stable"] else "FAILS"),
            (f"noise gain ||Q Pn^-1|| (bound {design.spec.design.noise_statement})",
             _num(c["noise_gain"])),
            (f"sensitivity peak (ms {design.spec.design.ms:g})", _num(c["sensitivity_peak"])),
            (f"nominal recovered up to ({r})", _num(d["performance"]["recovery_bandwidth"])),
            ("Q order", str(d["synthesis"]["q_order"]))]


def _num(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.4g}"


def summary_card(head: list[tuple[str, str]]) -> str:
    """The report's figures at a glance: one tile per (quantity, value) of the headline."""
    import html
    tiles = "".join(f'<div class="tile"><span>{html.escape(k)}</span><b>{html.escape(v)}</b>'
                    "</div>" for k, v in head)
    return f'<div class="card">{tiles}</div>'


def iae_bars(methods: Sequence[Mapping]) -> str:
    """Worst-case IAE of every simulated method as an inline SVG bar chart (no external
    asset), shortest first, the default design's bar highlighted."""
    import html
    rows = sorted((m for m in methods if m["worst_iae"] is not None),
                  key=lambda m: m["worst_iae"])
    if not rows:
        return ""
    top, h, label, width = max(m["worst_iae"] for m in rows), 18, 120, 360
    bars = []
    for i, m in enumerate(rows):
        y, length = 4 + i * h, (width - label - 60) * m["worst_iae"] / top
        fill = "#d4a72c" if m.get("default") else "#8c959f"
        bars.append(f'<text x="{label - 4}" y="{y + 12}" text-anchor="end">'
                    f'{html.escape(m["name"])}</text><rect x="{label}" y="{y}" '
                    f'width="{length:.1f}" height="{h - 5}" fill="{fill}"/><text '
                    f'x="{label + length + 4:.1f}" y="{y + 12}">{m["worst_iae"]:.4g}</text>')
    height = 8 + len(rows) * h
    return (f'<svg class="bars" viewBox="0 0 {width} {height}" role="img" '
            f'aria-label="worst-case IAE by method" font-size="11">{"".join(bars)}</svg>')


def next_step(design: Design, design_file: str = "DIR/design.json") -> str:
    """The command that deploys a certified design: ``dobsyn export`` at the largest sample
    time of the 1-2-5 series that keeps every sampled-loop certificate
    (:func:`~dobsyn.digital.largest_sample_time`), or why there is none.

    Parameters
    ----------
    design : Design
        The design.
    design_file : str, optional
        Its design.json, as the command should name it.

    Returns
    -------
    str
        One line.
    """
    from .digital import DiscreteDOB, largest_sample_time
    from .errors import DobsynError
    if not design.passed:
        return "Next: revise the limits or the family; an uncertified design is not exported"
    try:
        dob, _ = largest_sample_time(lambda ts: DiscreteDOB.from_design(design, ts),
                                     design.plant, design.certificates.disturbance_bandwidth)
    except DobsynError as e:
        return f"Next: no digital implementation found ({e})"
    return (f"Next: dobsyn export {design_file} --ts {dob.ts:g} --out firmware (the largest "
            "1-2-5 sample time that keeps every sampled-loop certificate)")


def verdict(design: Design, comparison: dict | None = None, next_line: str | None = None
            ) -> list[str]:
    """The verdict at the top of the report: :meth:`dobsyn.design_result.Design.verdict`, then, with
    a comparison, the default design's worst-case IAE against the best baseline's, then the
    next command (:func:`next_step`).

    Parameters
    ----------
    design : Design
        The design.
    comparison : dict, optional
        A comparison.json document.
    next_line : str, optional
        The :func:`next_step` line, if computed.

    Returns
    -------
    list of str
        The certification line first, then one line per finding.
    """
    from .compare import best_baseline
    out = design.verdict()
    if comparison is not None:
        best, ratio = best_baseline(comparison["methods"])
        if ratio is not None and best is not None:
            word = "below" if ratio < 1 else ("above" if ratio > 1 else "equal to")
            out.append(f"Worst-case IAE {100 * abs(1 - ratio):.1f} % {word} the best baseline "
                       f"({best['name']}, {best['worst_iae']:.4g}), every method tuned to the "
                       "same limits on the same members and scenario")
    return out + ([next_line] if next_line else [])


_CSS = ("body{font-family:system-ui,sans-serif;max-width:62em;margin:auto;padding:0 1em;"
        "color:#1f2328;line-height:1.45}"
        "#verdict{background:#f6f8fa;padding:.6em 1em;"
        "margin:1em 0}#verdict h2{margin:.2em 0;font-size:1.15em}"
        ".scroll{overflow-x:auto}table{border-collapse:collapse;margin:.5em 0}"
        "td,th{border:1px solid #d0d7de;padding:3px 7px;text-align:left}"
        "tr.default{font-weight:bold;background:#fff8c5}"
        "img{max-width:100%;height:auto}figure{margin:1.5em 0}"
        "figcaption{font-style:italic;font-size:.92em}"
        ".card{display:grid;grid-template-columns:repeat(auto-fill,minmax(9em,1fr));"
        "gap:.5em;margin:1em 0}.tile{border:1px solid #d0d7de;border-radius:6px;"
        "padding:.4em .6em}.tile span{display:block;font-size:.8em;color:#59636e}"
        ".bars{display:block;width:100%;max-width:440px;height:auto;margin:.5em 0}"
        "@media print{#verdict{background:none}figure{break-inside:avoid}}")


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|")


def write_report(out: str | Path, design: Design, sim: SimulationResult | None = None,
                 comparison: dict | None = None, envelope_results: Comparison | None = None,
                 identification: dict | None = None) -> Path:
    """Write ``out/report.md``, ``out/report.html`` (figures embedded) and ``out/figures``.

    ``comparison`` is a comparison.json document; ``envelope_results`` the in-process
    comparison (for the per-method envelope figure).  Both pages open with the
    :func:`verdict`.

    Parameters
    ----------
    out : str or pathlib.Path
        Output folder.
    design : Design
        The design.
    sim : SimulationResult, optional
        A family simulation (time figure and table).
    comparison : dict, optional
        A comparison.json document.
    envelope_results : Comparison, optional
        The in-process comparison.
    identification : dict, optional
        The identification.json document the plant came from; its section embeds the
        record figures already in ``out/figures`` (:func:`identification_figures`).

    Returns
    -------
    pathlib.Path
        ``out/report.html``.
    """
    import base64
    import html

    from .compare import html_table, markdown_rows, table_cells
    from .design_result import verdict_html
    from .files import write_figure_atomic, write_text_atomic

    out = Path(out)
    figs = {"frequency": frequency_figure(design), "uncertainty": uncertainty_figure(design),
            "robustness": robustness_figure(design), "polezero": pole_zero_figure(design),
            "recovery": recovery_figure(design)}
    if sim is not None:
        figs["time"] = time_figure(sim, design.time_unit, design.spec.signals)
    if comparison is not None:
        figs["tradeoff"] = tradeoff_figure(comparison["tradeoff"], comparison["rs_margin"])
    if envelope_results is not None:
        figs["envelope"] = envelope_figure(envelope_results, design.time_unit,
                                           design.spec.signals[1])
    paths = {}
    for name, fig in figs.items():
        paths[name] = write_figure_atomic(fig, out / "figures" / f"{name}.png")
        plt.close(fig)
    head = _headline(design)
    v = verdict(design, comparison, next_step(design, str(out / "design.json")))
    md = ["# dobsyn design report", "", f"**{v[0]}**", ""] + [f"- {x}" for x in v[1:]] + [
        "", f"Plant: {design.plant.summary(design.time_unit)}", "",
        "| quantity | value |", "|---|---|"] + [f"| {_md_cell(k)} | {_md_cell(x)} |"
                                              for k, x in head] + [""]
    if comparison is not None:
        md += ["## Comparison", ""] + markdown_rows(comparison["methods"]) + [""]
        if comparison.get("optimality_gap"):
            md += [f"Optimality gap: {comparison['optimality_gap']['statement']}.", ""]
    caption = {n: CAPTIONS["frequency_members" if n == "frequency" and design.on_members else n]
               for n in figs}
    id_figs = sorted((out / "figures").glob("identification_*.png")) if identification else []
    if identification is not None:
        rows = identification_rows(identification)
        md += ["## Identification", "", f"Structure {identification['structure']} "
               f"({identification['title']}): {identification['reason']}.", "",
               "| " + " | ".join(rows[0]) + " |", "|---" * len(rows[0]) + "|"]
        md += ["| " + " | ".join(_md_cell(c) for c in r) + " |" for r in rows[1:]] + [""]
        md += [f"![{p.stem}](figures/{p.name})" for p in id_figs] + [""]
    for name in figs:
        md += [f"![{name}](figures/{name}.png)", "", f"*{caption[name]}*", ""]
    write_text_atomic(out / "report.md", "\n".join(md))
    body = ["<h1>dobsyn design report</h1>", verdict_html(v, design.passed),
            f"<p>Plant: {html.escape(design.plant.summary(design.time_unit))}</p>",
            summary_card(head)]
    if comparison is not None:
        body.append("<h2>Comparison</h2><p>Sorted by worst-case IAE; the default design's row "
                    "and bar are highlighted.</p><div>"
                    + iae_bars(comparison["methods"])
                    + html_table(table_cells(comparison["methods"])) + "</div>")
    if identification is not None:
        body.append("<h2>Identification</h2><p>" + html.escape(
            f"Structure {identification['structure']} ({identification['title']}): "
            f"{identification['reason']}.") + "</p>" + html_table(identification_rows(
                identification)))
        paths.update({p.stem: p for p in id_figs})
        caption.update({p.stem: ("Measured frequency response, the member's own model and the "
                                 "nominal" if identification.get("kind") == "frequency_response"
                                 else "Record, model, residuals and their autocorrelation")
                        for p in id_figs})
    for name, path in paths.items():
        b64 = base64.b64encode(path.read_bytes()).decode()
        body.append(f'<figure><img alt="{name}" src="data:image/png;base64,{b64}">'
                    f"<figcaption>{html.escape(caption[name])}</figcaption></figure>")
    page = ("<!DOCTYPE html><html><head><meta charset='utf-8'>"
            "<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>dobsyn report</title><style>{_CSS}</style></head>"
            "<body>" + "".join(body) + "</body></html>")
    return write_text_atomic(out / "report.html", page)
