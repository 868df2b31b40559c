"""The walking report (the paper's Fig. 10, 12, 13, 15, 16, 17, and the CoM spectrum), from the store.

:func:`walking_report` reads a walking run's rollouts and the traces of its baseline (rollout
0, the constant nominal height) and of its best rollout, and draws every figure into a folder.
The drawing functions take plain arrays; none reads the store. Baselines (the constant-height
sweep, CMA-ES, fixed resolution) are drawn when the store holds them: the runs of the same
comparison group, or else sweep runs of the same experiment.
"""

from __future__ import annotations

import html
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon, Rectangle  # noqa: E402
from scipy.spatial import ConvexHull  # noqa: E402

from evopolctl.coman import GEOMETRY, JOINT_NAMES, SAGITTAL_JOINTS, SEA_JOINTS  # noqa: E402
from evopolctl.groups import energy_summary, group_runs  # noqa: E402
from evopolctl.config import WalkingTaskParams  # noqa: E402
from evopolctl.policy import SplinePolicy  # noqa: E402
from evopolctl.jsondoc import dumps  # noqa: E402
from evopolctl.report.figures import COLOURS, rewards_png, save_figure, written  # noqa: E402
from evopolctl.report.summary import html_table, pct, seeds_text  # noqa: E402
from evopolctl.runs import on_this_model  # noqa: E402
from evopolctl.spectrum import spectrum  # noqa: E402
from evopolctl.store.domain import Rollout, RolloutStatus, RunInfo, RunStatus  # noqa: E402
from evopolctl.store.store import RolloutStore  # noqa: E402
from evopolctl.tasks.walking import heel_strikes  # noqa: E402



def _ok(rollouts: list[Rollout]) -> list[Rollout]:
    return [r for r in rollouts if r.status is RolloutStatus.OK and r.energy is not None]


def cycle_phase_of(times: np.ndarray, walk_start: float, cycle: float) -> np.ndarray:
    """Times, s, as the policy's phase in [0, 1): 0 at the start of the first measured cycle."""
    return np.mod((np.asarray(times) - walk_start) / cycle, 1.0)


# -- figures ---------------------------------------------------------------------------------

def energy_figure(path: Path, index: np.ndarray, energy: np.ndarray, failed: np.ndarray, best: int,
                  baseline: float, constant: float | None) -> Path:
    """Fig. 12: energy per cycle of every rollout, normalised by the run's largest, the best marked.

    Parameters
    ----------
    index, energy : (n,) rollout indices and energies, J per cycle (NaN where none was measured).
    failed : (n,) bool, rollouts that did not walk (drawn at the bottom as crosses).
    best : index of the best rollout.  baseline : rollout 0's energy, J.
    constant : the best constant height's energy from a sweep, J, if there is one.
    """
    top = np.nanmax(energy)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(index, energy / top, ".-", color="tab:blue", lw=0.8, ms=4, label="rollout")
    ax.axhline(baseline / top, color="black", ls="--", lw=1, label=f"initial (constant nominal height) {baseline:.2f} J")
    if constant is not None:
        ax.axhline(constant / top, color="tab:gray", ls=":", lw=1.5, label=f"best constant height {constant:.2f} J")
    e_best = energy[index == best][0]
    ax.plot([best], [e_best / top], "r*", ms=16,
            label=f"best: rollout {best}, {e_best:.2f} J ({100 * (1 - e_best / baseline):.1f} % less)")
    if failed.any():
        ax.plot(index[failed], np.full(failed.sum(), np.nanmin(energy) / top * 0.98), "kx", label="failed / aborted")
    ax.set(xlabel="rollout", ylabel=f"energy per cycle / {top:.2f} J (largest)",
           title="Fig. 12: electric energy per walk cycle (6 sagittal drives)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def com_policies_figure(path: Path, policies: list[np.ndarray], best: np.ndarray, strikes: np.ndarray,
                        cycle: float, t: np.ndarray, z_baseline: np.ndarray, z_best: np.ndarray,
                        strike_times: np.ndarray) -> Path:
    """Fig. 13: every rollout's CoM-height policy over one cycle, the best in red, heel strikes dotted.

    Parameters
    ----------
    policies : knot values (K_i,) of every rollout, in [0, 1]; best : the best's knots.
    strikes : heel-strike instants as policy phases in [0, 1).  cycle : walk cycle, s.
    t, z_baseline, z_best : (n,) times, s, and the measured CoM heights, m, of the baseline and
        the best over their measured window.  strike_times : heel-strike times in that window, s.
    """
    s = np.linspace(0.0, 1.0, 261)
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 8))
    n = len(policies)
    for i, knots in enumerate(policies):
        a.plot(s * cycle, SplinePolicy(knots, True)(s), color=(0.0, 0.3 + 0.7 * i / max(n - 1, 1), 0.0, 0.35), lw=0.7)
    a.plot(s * cycle, SplinePolicy(best, True)(s), color="red", lw=2.5, label="best")
    for x in strikes:
        a.axvline(x * cycle, color="black", ls=":", lw=1.2)
    a.set(xlim=(0, cycle), ylim=(0, 1), xlabel="time in the walk cycle, s (0: left single support starts)",
          ylabel="CoM height, normalised to the kinematic range",
          title=f"Fig. 13: all {n} CoM-height policies (green, dark = early)\nand the best (red); heel strikes dotted")
    a.legend(loc="lower right", fontsize=8)
    b.plot(t, z_baseline * 100, color="tab:green", label="initial: constant nominal height")
    b.plot(t, z_best * 100, color="purple", label="best")
    for x in strike_times:
        b.axvline(x, color="black", ls=":", lw=0.8)
    b.set(xlabel="time, s", ylabel="measured CoM height, cm", title="Measured CoM height over the measured cycles")
    b.legend(fontsize=8)
    b.grid(alpha=0.3)
    return save_figure(fig, path)


def joint_energy_figure(path: Path, t: np.ndarray, curves: dict[str, tuple[np.ndarray, dict[str, float]]],
                        n_cycles: int) -> Path:
    """Fig. 10: cumulative electric energy of each joint over the measured cycles, per rollout.

    Parameters
    ----------
    t : (n,) times, s, of the measured window and the sample that closes it.
    curves : title -> ((n, 12) cumulative energy, J, in JOINT_NAMES order; the rollout's
        ``energy_by_joint``, J per cycle). The legend gives the latter: the numbers of summary.json.
    n_cycles : measured cycles.
    """
    # one panel above the other, the legend beside: as wide as the report's page, never shrunk
    fig, axes = plt.subplots(len(curves), 1, figsize=(9.5, 4.6 * len(curves)), sharey=True, squeeze=False)
    cmap = plt.get_cmap("tab20")
    for ax, (title, (e, by_joint)) in zip(axes[:, 0], curves.items()):
        for k, name in enumerate(JOINT_NAMES):
            metric = name in SAGITTAL_JOINTS
            ax.plot(t, e[:, k], color=cmap(k), lw=2 if metric else 1, ls="-" if metric else "--",
                    label=f"{name} {by_joint[name]:.2f} J/cycle")
        ax.set(xlabel="time, s", ylabel="cumulative energy, J", title=title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    cycles = f"{n_cycles} measured cycle" + ("" if n_cycles == 1 else "s")
    fig.suptitle(f"Fig. 10: electric energy of each joint during the {cycles} (solid: the 6 sagittal drives of the metric)")
    return save_figure(fig, path)


def closed_window(measured: np.ndarray) -> np.ndarray:
    """The indices of the measured window and of the sample after it: a cumulative trace reaches
    the window's total there (its samples start at the window's start)."""
    idx = np.flatnonzero(np.asarray(measured, dtype=bool))
    return idx if idx[-1] + 1 >= len(measured) else np.append(idx, idx[-1] + 1)


def footholds(foot: np.ndarray, contact: np.ndarray) -> list[tuple[int, float, float]]:
    """A foot's distinct footholds: (first sample, ankle x, ankle y), m, from its (n, 3) trace and (n,) contact."""
    on = np.asarray(contact, dtype=bool)
    starts = np.flatnonzero(on & ~np.concatenate([[False], on[:-1]]))
    return [(int(i), float(foot[i, 0]), float(foot[i, 1])) for i in starts]


def zmp_figure(path: Path, zmp: np.ndarray, zmp_ref: np.ndarray, feet: dict[str, list[tuple[int, float, float]]],
               foot_size: np.ndarray, foot_center_x: float, inside: float, title: str) -> Path:
    """Fig. 15: measured ZMP against the soles of every foothold (the single-support polygons).

    Parameters
    ----------
    zmp, zmp_ref : (n, 2) measured and reference ZMP, m.
    feet : "left" / "right" -> footholds (first sample, ankle x, ankle y), as :func:`footholds`.
    foot_size : (2,) sole length and width, m.  foot_center_x : sole centre ahead of the ankle, m.
    inside : share of supported samples with the measured ZMP in the support polygon.
    """
    length, width = foot_size
    soles = sorted((i, side, x + foot_center_x, y) for side in ("left", "right") for i, x, y in feet[side])
    # what is drawn: every sole (centre +- half its size) and the ZMP
    sx = np.array([x for _, _, x, _ in soles] or [0.0])
    sy = np.array([y for _, _, _, y in soles] or [0.0])
    x_lo, x_hi = min(sx.min() - length / 2, zmp[:, 0].min()), max(sx.max() + length / 2, zmp[:, 0].max())
    y_lo, y_hi = min(sy.min() - width / 2, zmp[:, 1].min()), max(sy.max() + width / 2, zmp[:, 1].max())
    x_span, y_span = x_hi - x_lo, y_hi - y_lo
    # as wide as the walk is long (equal aspect): no empty margins beside a short walk
    fig, ax = plt.subplots(figsize=(float(np.clip(1.2 + 3.4 * x_span / y_span, 5.0, 16.0)), 5.6))
    for side, colour in (("left", "tab:blue"), ("right", "tab:green")):
        for i, (_, x, y) in enumerate(feet[side]):
            ax.add_patch(Rectangle((x + foot_center_x - length / 2, y - width / 2), length, width, fill=False,
                                   ec=colour, lw=1, label=f"{side} sole (single support)" if i == 0 else None))
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * np.array([length, width]) / 2
    shown = False
    for (_, side0, x0, y0), (_, side1, x1, y1) in zip(soles, soles[1:]):
        if side0 == side1:  # the same foot again: no double support between the two
            continue
        # double support: both soles on the ground, the convex hull of the two (the paper's dashed cyan)
        pts = np.vstack([corners + (x0, y0), corners + (x1, y1)])
        ax.add_patch(Polygon(pts[ConvexHull(pts).vertices], closed=True, fill=True, fc=(0.0, 1.0, 1.0, 0.08),
                             ec="darkcyan", ls="--", lw=0.8, label=None if shown else "double-support polygons"))
        shown = True
    ax.plot(zmp_ref[:, 0], zmp_ref[:, 1], color="gray", lw=1, ls="--", label="ZMP reference")
    ax.plot(zmp[:, 0], zmp[:, 1], color="red", lw=0.8, label=f"measured ZMP ({100 * inside:.2f} % inside)")
    ax.set(aspect="equal", xlabel="x, m (forward)", ylabel="y, m (left)", title=title)
    margin = 0.01  # m
    ax.set_xlim(x_lo - margin, x_hi + margin)
    ax.set_ylim(y_lo - margin, y_hi + margin)
    # Below the axes: inside, it hid the ZMP traces; beside, it left a tall empty margin.
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    return save_figure(fig, path)


def deflection_figure(path: Path, t: np.ndarray, fixed: np.ndarray, learned: np.ndarray, joint: str,
                      limit_deg: float, title: str) -> Path:
    """Fig. 16 / 17: a spring's deflection, deg, at fixed height (green) and learned (purple)."""
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(t, fixed, color="tab:green", lw=1, label="fixed CoM height (initial)")
    ax.plot(t, learned, color="purple", lw=1, label="learned CoM height (best)")
    for sign in (-1, 1):
        ax.axhline(sign * limit_deg, color="black", ls="--", lw=0.8,
                   label=f"limit +-{limit_deg:g} deg (deflection_limit_deg)" if sign > 0 else None)
    ax.set(xlabel="time, s", ylabel=f"{joint} spring deflection, deg", title=title,
           ylim=(-1.1 * limit_deg, 1.1 * limit_deg))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def spectrum_figure(path: Path, freq: np.ndarray, amp: np.ndarray, freq_base: np.ndarray, amp_base: np.ndarray,
                    dominant: float, band: tuple[float, float] | None) -> Path:
    """The learned CoM height's spectrum against the model's vertical resonance band (None: a
    run of another model, whose band is not today's model's)."""
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.semilogy(freq_base, amp_base * 1000, color="tab:green", lw=1, label="initial (constant height)")
    ax.semilogy(freq, amp * 1000, color="purple", lw=1.2, label=f"learned; dominant {dominant:.2f} Hz")
    if band is not None:
        ax.axvspan(*band, color="orange", alpha=0.3, label=f"model's vertical resonance {band[0]:.1f}-{band[1]:.1f} Hz")
    top = max(15.0, band[1] * 1.2) if band else 15.0
    # the y axis spans the data drawn (the spectrum runs on, far lower, beyond the x range)
    drawn = np.concatenate([a[(f > 0) & (f <= top)] for f, a in ((freq, amp), (freq_base, amp_base))]) * 1000
    drawn = drawn[drawn > 0]
    ax.set(xlim=(0, top), xlabel="frequency, Hz", ylabel="amplitude, mm",
           title="Spectrum of the measured CoM height (measured cycles)")
    if drawn.size:
        ax.set_ylim(drawn.min() / 2, drawn.max() * 2)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def sweep_figure(path: Path, heights: np.ndarray, energies: np.ndarray, baseline: float,
                 learned: float | None) -> Path:
    """Energy of the constant-height gaits against the height, with the learned gait's energy."""
    fig, ax = plt.subplots(figsize=(7, 4))
    order = np.argsort(heights)
    ax.plot(heights[order] * 100, energies[order], "o-", color="tab:gray", label="constant height")
    i = int(np.nanargmin(energies))
    ax.plot(heights[i] * 100, energies[i], "k*", ms=14, label=f"best constant: {heights[i] * 100:.2f} cm, {energies[i]:.2f} J")
    ax.axhline(baseline, color="black", ls="--", lw=1, label=f"nominal height {baseline:.2f} J")
    if learned is not None:
        ax.axhline(learned, color="purple", lw=1.5, label=f"learned (varying) {learned:.2f} J")
    ax.set(xlabel="CoM height, cm", ylabel="energy per cycle, J", title="Baseline: constant CoM height sweep")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def comparison_figure(path: Path, curves: dict[str, tuple[np.ndarray, np.ndarray]], constant: float | None,
                      title: str) -> Path:
    """Best-so-far energy ratio E / E_initial per rollout, mean +- std over seeds, per variant."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, (mean, std) in curves.items():
        x = np.arange(mean.shape[0])
        ax.plot(x, mean, color=COLOURS.get(name), lw=2, label=name)
        ax.fill_between(x, mean - std, mean + std, color=COLOURS.get(name), alpha=0.2)
    if constant is not None:
        ax.axhline(constant, color="tab:gray", ls=":", lw=1.5, label="best constant height")
    ax.axhline(0.82, color="black", ls="--", lw=0.8, label="18 % saving (the paper)")
    ax.set(xlabel="rollout", ylabel="best energy so far / initial energy", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


# -- numbers ---------------------------------------------------------------------------------

def best_so_far_ratio(rollouts: list[Rollout]) -> np.ndarray:
    """Least energy among the ok rollouts so far over rollout 0's, per rollout, shape (n,)."""
    e = np.array([r.energy if r.status is RolloutStatus.OK and r.energy is not None else np.inf for r in rollouts])
    return np.minimum.accumulate(e) / e[0]


def resonance_band(params: WalkingTaskParams, heights: tuple[float, float]) -> tuple[float, float]:
    """The model's vertical resonance, Hz, standing at the lowest and highest CoM heights given, m."""
    from evopolctl.gait import plan_gait
    from evopolctl.sim.resonance import resonance

    freqs = []
    for h in heights:
        h = float(np.clip(h, params.gait.height_min, params.gait.height_max))
        gait = params.gait.model_copy(update={"nominal_height": h})
        freqs.append(resonance(plan_gait(gait, body=params.sim.body()), params.sim).frequency_hz)
    return min(freqs), max(freqs)


def baseline_runs(store: RolloutStore, run: RunInfo) -> dict[str, list[RunInfo]]:
    """The runs to compare ``run`` with: its comparison group, or else sweeps of the same experiment."""
    if run.group:
        return {v: lst for v, lst in group_runs(store, run.group).items() if lst}
    sweeps = [r for r in store.list_runs(config_hash=run.config_hash) if r.config.get("variant") == "sweep"]
    return {"sweep": sweeps[-1:]} if sweeps else {}


def walking_report(store: RolloutStore, run: RunInfo, params: WalkingTaskParams, out: Path) -> tuple[list[tuple[str, str]], dict]:
    """Draw a walking run's figures (and the best rollout's video, unless the report is drawn
    without, :func:`evopolctl.report.render.videos`) into ``out``; returns (index entries,
    summary additions)."""
    from evopolctl.report import render as video

    rollouts = store.rollouts(run.run_id, told=True)
    ok = _ok(rollouts)
    entries: list[tuple[str, str]] = []
    summary: dict = {}
    if not ok:
        return entries, {"walking": "no rollout walked: nothing to draw"}
    stats = energy_summary(rollouts)
    best = min(ok, key=lambda r: (r.energy, r.index))
    found = stats["best_found_at"]
    base_tr = store.traces(run.run_id, rollouts[0].index)  # the baseline: the first told rollout
    best_tr = store.traces(run.run_id, best.index)
    gait = params.gait
    t = base_tr["t"]
    win = base_tr["measured"].astype(bool)
    dt = float(t[1] - t[0])
    n_cycles = gait.n_cycles
    baseline = rollouts[0].energy

    baselines = baseline_runs(store, run)
    sweep = baselines.get("sweep", [])
    constant = None
    if sweep:
        srs = _ok(store.rollouts(sweep[0].run_id, told=True))
        heights = np.array([gait.height_from_value(float(np.mean(r.knots))) for r in srs])
        energies = np.array([r.energy for r in srs])
        i = int(np.argmin(energies))
        constant = float(energies[i])
        summary["best_constant"] = {"run": sweep[0].run_id, "height_m": float(heights[i]), "energy": constant,
                                    "saving_vs_initial": 1 - constant / baseline,
                                    "learned_saving_vs_best_constant": 1 - best.energy / constant}
        sweep_figure(out / "sweep.png", heights, energies, baseline, best.energy)
        entries.append(("sweep.png", "Baseline: energy of constant CoM heights (1-D sweep) and the learned gait"))

    index = np.array([r.index for r in rollouts])
    energy = np.array([r.energy if r.status is RolloutStatus.OK and r.energy is not None else np.nan for r in rollouts])
    failed = np.array([r.status is not RolloutStatus.OK for r in rollouts])
    energy_figure(out / "energy.png", index, energy, failed, found, baseline, constant)
    entries.append(("energy.png", "Fig. 12: energy per rollout (normalised by the largest), the best marked"))

    walk_start = float(t[win][0])
    strikes_t = heel_strikes(t, best_tr["contact"])
    strikes_t = strikes_t[(strikes_t >= walk_start) & (strikes_t <= t[win][-1])]
    strikes = np.unique(np.round(cycle_phase_of(strikes_t, walk_start, gait.cycle_duration), 4))
    com_policies_figure(out / "com.png", [np.asarray(r.knots) for r in rollouts], np.asarray(best.knots), strikes,
                        gait.cycle_duration, t[win], base_tr["com"][win, 2], best_tr["com"][win, 2], strikes_t)
    entries.append(("com.png", "Fig. 13: all CoM-height policies and the best, heel strikes dotted; measured CoM height"))

    closed = closed_window(win)
    joint_energy_figure(out / "joint_energy.png", t[closed], {
        f"initial, rollout 0: {baseline:.2f} J per cycle (sagittal)":
            (base_tr["energy_cumulative"][closed], rollouts[0].metrics["energy_by_joint"]),
        f"best, rollout {found}: {best.energy:.2f} J per cycle (sagittal)":
            (best_tr["energy_cumulative"][closed], best.metrics["energy_by_joint"])}, n_cycles)
    entries.append(("joint_energy.png", "Fig. 10: cumulative energy per joint, initial vs best"))

    supported = best_tr["contact"].any(axis=1)
    # Not the first sample: the contact solver's first solve from rest, the feet carrying a tenth
    # of the weight (17 of 180 N in runs/sim.toml), puts that ZMP anywhere on the soles (or NaN),
    # and its line to the next sample was a straight stroke across the figure.
    supported[0] = False
    zmp_figure(out / "zmp.png", best_tr["zmp_measured"][supported], best_tr["zmp_ref"][supported],
               {"left": footholds(best_tr["foot_left"], best_tr["contact"][:, 0]),
                "right": footholds(best_tr["foot_right"], best_tr["contact"][:, 1])},
               best_tr["foot_size"], GEOMETRY.foot_x_offset, best.metrics["zmp_inside_fraction"],
               f"Fig. 15: measured ZMP of the best rollout ({found})\nand the soles of its footholds")
    entries.append(("zmp.png", "Fig. 15: measured ZMP of the best rollout against the support polygons"))

    limit = params.deflection_limit_deg
    for fig_no, joint in (("16", "r_knee"), ("17", "r_ankle_pitch")):
        k = SEA_JOINTS.index(joint)
        name = f"deflection_{joint}.png"
        deflection_figure(out / name, t, np.rad2deg(base_tr["deflection"][:, k]), np.rad2deg(best_tr["deflection"][:, k]),
                          joint, limit, f"Fig. {fig_no}: {joint} spring deflection, fixed vs learned CoM height")
        entries.append((name, f"Fig. {fig_no}: {joint} spring deflection, fixed height vs learned"))

    z_best = best_tr["com"][win, 2].astype(float)
    freq, amp = spectrum(z_best, dt)
    freq_b, amp_b = spectrum(base_tr["com"][win, 2].astype(float), dt)
    dominant = float(freq[1:][np.argmax(amp[1:])])
    # the band is computed on today's model: a run learned on another one keeps no band of its own
    band = resonance_band(params, (float(z_best.min()), float(z_best.max()))) if on_this_model(run) else None
    spectrum_figure(out / "spectrum.png", freq, amp, freq_b, amp_b, dominant, band)
    entries.append(("spectrum.png", "Spectrum of the learned CoM height against the model's resonance band"))

    summary.update({
        "initial_energy": baseline, "best_energy": best.energy, "best_rollout": found,
        "saving_vs_initial": stats["saving"], "n_failed": stats["n_failed"],
        "best_knots": np.asarray(best.knots).tolist(),
        "best_energy_by_joint": best.metrics.get("energy_by_joint"),
        "initial_energy_by_joint": rollouts[0].metrics.get("energy_by_joint"),
        "best_zmp_inside_fraction": best.metrics["zmp_inside_fraction"],
        "best_max_deflection_deg": best.metrics["max_deflection_deg"],
        "initial_max_deflection_deg": rollouts[0].metrics["max_deflection_deg"],
        "deflection_limit_deg": limit,
        "best_fell": bool(best.metrics.get("fell")),
        "dominant_frequency_hz": dominant, "resonance_band_hz": list(band) if band else None,
        "dominant_in_resonance_band": bool(band[0] <= dominant <= band[1]) if band else None,
        "best_com_height_m": [float(z_best.min()), float(z_best.max())],
        "heel_strike_phases": strikes.tolist(),
    })
    if "best_constant" not in summary:
        summary["best_constant"] = ("no constant-height sweep of this experiment in the store: "
                                    "`evopolctl compare FILE --variants sweep --seeds 1` adds one")

    # Only finished runs: a comparison still being learned has runs with few or no rollouts.
    seeded = {v: [r for r in lst if r.status is RunStatus.FINISHED] for v, lst in baselines.items() if v != "sweep"}
    seeded = {v: lst for v, lst in seeded.items() if lst}
    if seeded:
        curves, table = {}, {}
        for v, lst in seeded.items():
            ratios = [best_so_far_ratio(store.rollouts(r.run_id, told=True)) for r in lst]
            width = min(len(x) for x in ratios)
            m = np.stack([x[:width] for x in ratios])
            curves[v] = (m.mean(axis=0), m.std(axis=0))
            savings = 1 - m[:, -1]
            table[v] = {"seeds": [r.seed for r in lst], "saving_mean": float(savings.mean()),
                        "saving_std": float(savings.std()), "savings": savings.tolist()}
        comparison_figure(out / "comparison.png", curves, None if constant is None else constant / baseline,
                          f"Energy learned at the same budget, mean +- std over {max(len(x) for x in seeded.values())} seeds")
        entries.append(("comparison.png", "Evolving vs fixed resolution vs CMA-ES: best energy so far, mean +- std"))
        summary["comparison_savings"] = table

    gif = out / "best.gif"
    message = video.render_rollout(best_tr, gif)
    if message is None:
        written(gif)
        entries.append(("best.gif", f"The best rollout ({found}), rendered offscreen"))
    summary["video"] = message or str(gif.name)
    return entries, summary


def walking_section(store: RolloutStore, run: RunInfo, experiment, out: Path, summary: dict) -> tuple[list, dict, str]:
    """The walking report (the walking kind's :attr:`~evopolctl.kinds.base.TaskKind.report`):
    energy, CoM, ZMP, springs, spectrum, video; with the study's table and figures when the run
    is a study's point."""
    from evopolctl.report.study import study_report
    from evopolctl.study_table import study_rows

    rollouts = store.rollouts(run.run_id, told=True)
    drawn = rewards_png(out, run, rollouts, f"run {run.run_id}")
    entries, walking = walking_report(store, run, experiment.task, out)
    entries.append(drawn)
    summary.update(walking)
    summary["n_falls"] = sum(bool(r.metrics.get("fell")) for r in rollouts)
    study = run.config.get("study")
    if not study:
        return entries, summary, ""
    drawn, doc = study_report(store, study, out, experiment.task.deflection_limit_deg)
    (out / "study.json").write_text(dumps(doc, indent=2) + "\n")
    entries += [*drawn, ("study.json", f"Study {study}: the summary of every point (evopolctl study --json)")]
    summary["study"] = study
    rows = study_rows(doc)
    columns = list(dict.fromkeys(k for row in rows for k in row))
    section = (f"<h2>Study {html.escape(study)}: this run is one of its points</h2>"
               + html_table(columns, [[row.get(c, "") for c in columns] for row in rows]))
    return entries, summary, section


def walking_rows(s: dict) -> list[tuple[str, str]]:
    """The walking kind's answer in a report's headline table (after the run's own rows), from
    its summary document: the energies and savings, falls, ZMP and springs."""
    if "walking" in s:  # nothing walked
        return [("result", s["walking"])]
    rows = [("best energy", f"{s['best_energy']:.3f} J per cycle, rollout {s['best_rollout']}"),
            ("saving vs initial", f"{pct(s['saving_vs_initial'])} (initial gait {s['initial_energy']:.3f} J per cycle)")]
    constant = s.get("best_constant")
    rows.append(("saving vs the best constant height",
                 f"{pct(constant['learned_saving_vs_best_constant'])} (best constant "
                 f"{constant['height_m'] * 100:.2f} cm, {constant['energy']:.3f} J per cycle)"
                 if isinstance(constant, dict) else str(constant)))
    rows += [("falls", f"{s['n_falls']} falls; {s['n_failed']} of {s['n_rollouts']} rollouts failed or aborted"),
             ("ZMP of the best", f"{pct(s['best_zmp_inside_fraction'])} of supported samples inside the support polygon"),
             ("spring deflection of the best", f"{s['best_max_deflection_deg']:.2f} deg at most (initial "
              f"{s['initial_max_deflection_deg']:.2f} deg, limit {s['deflection_limit_deg']:g} deg)")]
    for v, e in s.get("comparison_savings", {}).items():
        rows.append((f"saving, {v}", f"{pct(e['saving_mean'])} +- {pct(e['saving_std'])} over {seeds_text(e['seeds'])}"))
    return rows
