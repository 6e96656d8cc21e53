"""Figures of a comparison (the design report of issue 5 builds on these).

Every figure states its axes and units; frequencies are not plotted here, times in s.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # files only, no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["tradeoff_figure", "envelope_figure"]

_COLORS = {"hinf_dob": "C0", "allpass_dob": "C1", "pid": "C2", "no_dob": "C7",
           "conventional_dob": "C3"}


def tradeoff_figure(comparison):
    """Worst-case IAE against noise gain for the methods with a tuning knob."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for name, pts in comparison.tradeoff.items():
        pts = [p for p in pts if p["worst_iae"] is not None]
        if pts:
            ax.plot([p["noise_gain"] for p in pts], [p["worst_iae"] for p in pts], "o-",
                    color=_COLORS.get(name), label=name)
    ax.set_xscale("log")
    ax.set_xlabel("noise gain max |u/n| (absolute)")
    ax.set_ylabel("worst-case IAE over the family")
    ax.set_title(f"Trade-off at RS margin <= {comparison.rs_margin:.3f}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return fig


def envelope_figure(comparison):
    """Output deviation from the nominal reference response: nominal bold, family band."""
    names = [n for n in ("hinf_dob", "allpass_dob", "pid", "no_dob") if n in comparison.results]
    fig, axes = plt.subplots(len(names), 1, figsize=(7.0, 2.0 * len(names) + 0.6), sharex=True,
                             squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        r = comparison.results[name]
        e = r.y - r.y_target[None, :]
        ok = np.array([m["stable"] for m in r.metrics])
        col = _COLORS.get(name)
        if ok.any():
            ax.fill_between(r.t, e[ok].min(axis=0), e[ok].max(axis=0), color=col, alpha=0.3,
                            label="family envelope")
        ax.plot(r.t, e[0], color=col, lw=2, label="nominal")
        ax.set_ylabel("y - y_target")
        ax.set_title(name, fontsize=9, loc="left")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    return fig
