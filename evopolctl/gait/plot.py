"""Figures of a planned gait: the planned counterpart of the paper's Fig. 15, and the CoM in time."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from evopolctl.gait.pattern import GaitPattern


def _footholds(pattern: GaitPattern) -> list[tuple[str, np.ndarray]]:
    """Each distinct resting place of each foot, in time order: (side, ankle (x, y))."""
    out = []
    for side, foot, on in (("left", pattern.foot_left, pattern.contact[:, 0]),
                           ("right", pattern.foot_right, pattern.contact[:, 1])):
        starts = np.flatnonzero(on & ~np.r_[False, on[:-1]])  # touch-downs (and the first sample)
        out += [(side, foot[i, :2]) for i in starts]
    return out


def plot_pattern(pattern: GaitPattern, out_dir: str | Path) -> list[Path]:
    """Draw the footprints with the ZMP reference and the CoM seen from above, and the CoM in time.

    Returns
    -------
    paths : list of Path
        ``gait-plan.png`` (top view) and ``gait-com.png`` (x, y, z against time) in ``out_dir``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    length, width = pattern.foot_size

    fig = Figure(figsize=(10, 4.5), layout="constrained")
    ax = fig.add_subplot()
    # Steps are shorter than the sole, so footprints overlap: light fills, and each foothold's
    # ankle marked with its place in the sequence.
    for k, (side, (x, y)) in enumerate(sorted(_footholds(pattern), key=lambda f: f[1][0])):
        colour = "tab:blue" if side == "left" else "tab:red"
        ax.add_patch(Rectangle((x + pattern.foot_center_x - length / 2, y - width / 2), length, width,
                               facecolor=colour, alpha=0.08, edgecolor=colour, lw=0.8))
        ax.plot(x, y, marker="+", color=colour)
        ax.annotate(str(k), (x, y), textcoords="offset points", xytext=(3, 3), fontsize=7, color=colour)
    ax.plot(pattern.zmp_ref[:, 0], pattern.zmp_ref[:, 1], color="tab:green", lw=1.5, label="ZMP reference")
    ax.plot(pattern.com[:, 0], pattern.com[:, 1], color="black", lw=1.0, ls="--", label="CoM")
    ax.plot([], [], color="tab:blue", label="left foot")
    ax.plot([], [], color="tab:red", label="right foot")
    ax.set(xlabel="x [m]", ylabel="y [m]", title="Planned ZMP, CoM and footprints", aspect="equal")
    ax.legend(loc="upper left", fontsize="small")
    plan_path = out / "gait-plan.png"
    fig.savefig(plan_path, dpi=120)

    fig = Figure(figsize=(10, 7), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    t = pattern.t
    window = t[pattern.measured]
    for k, (ax, name) in enumerate(zip(axes, ("x", "y", "z"))):
        ax.plot(t, pattern.com[:, k], color="black", lw=1.0, label="CoM")
        if k < 2:
            ax.plot(t, pattern.zmp_ref[:, k], color="tab:green", lw=1.0, label="ZMP reference")
        if window.size:
            ax.axvspan(window[0], window[-1], color="0.9", zorder=0, label="measured cycles")
        ax.set_ylabel(f"{name} [m]")
    axes[0].legend(loc="upper left", fontsize="small")
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title("Planned CoM and ZMP reference")
    com_path = out / "gait-com.png"
    fig.savefig(com_path, dpi=120)
    return [plan_path, com_path]
