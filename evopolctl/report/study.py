"""A study's figures (docs/study.md), drawn into the report of any of its runs.

:func:`study_report` summarises the study (:func:`evopolctl.study.summarize_study`), reads the
traces of each learned run's best rollout for the spectra, and draws: the savings against
the swept value, the peak spring deflection and the spring energy against it, and the learned
CoM's spectra per point against that robot's lightly damped modes. The drawing functions take
plain numbers; none reads the store.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import NullLocator  # noqa: E402

from evopolctl.report.figures import COLOURS, save_figure  # noqa: E402
from evopolctl.spectrum import spectrum  # noqa: E402
from evopolctl.store.store import RolloutStore  # noqa: E402
from evopolctl.study import summarize_study  # noqa: E402
from evopolctl.walking_study import LEARNED, LIGHT_DAMPING, com_signals  # noqa: E402

#: The panels of the savings figure: (key in a variant's summary, metric or None, title).
SAVINGS = (("saving_vs_initial", None, "vs the initial gait (reward's metric)"),
           ("saving_vs_best_constant", "reward", "vs the best constant height: reward's metric"),
           ("saving_vs_best_constant", "ideal", "vs the best constant height: the paper's signed metric"),
           ("saving_vs_best_constant", "all_drives", "vs the best constant height: all 12 drives"))
#: The units of the settings a study sweeps most (the axis label names the unit); any other
#: setting is labelled by its name alone.
UNITS = {"spring_stiffness": "Nm/rad", "spring_damping": "Nm s/rad", "joint_damping": "Nm s/rad",
         "payload_mass": "kg", "payload_height": "m", "timestep": "s", "step_length": "m", "step_width": "m",
         "single_support": "s", "double_support": "s", "nominal_height": "m"}
#: A mode's line colour by its label.
MODE_COLOURS = {"fore-aft": "tab:red", "vertical": "tab:orange", "lateral": "tab:cyan", "internal": "tab:gray"}


class Axis:
    """The x axis of the study's figures: the first swept setting's values; each combination
    of the other settings' values is a line."""

    def __init__(self, points: list[dict]):
        paths = list(points[0]["overrides"])
        self.path, self.others = paths[0], paths[1:]
        values = list(dict.fromkeys(p["overrides"][self.path] for p in points))
        self.numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        # stiffness spans decades: a log axis when every value is positive and they span 10x
        self.log = self.numeric and min(values) > 0 and max(values) >= 10 * min(values)
        self.ticks = values

    @property
    def label(self) -> str:
        """The axis label: the setting's name and its unit (``spring_stiffness, Nm/rad``)."""
        name = self.path.rsplit(".", 1)[-1]
        return f"{name}, {UNITS[name]}" if name in UNITS else name

    def x(self, value) -> float:
        return float(value) if self.numeric else float(self.ticks.index(value))

    def line(self, point: dict) -> str:
        return ", ".join(f"{p.rsplit('.', 1)[-1]}={point['overrides'][p]}" for p in self.others)

    def style(self, ax) -> None:
        if self.log:
            ax.set_xscale("log")
            ax.xaxis.set_minor_locator(NullLocator())  # the swept values label the axis, nothing else
        ax.set_xticks([self.x(v) for v in self.ticks], [str(v) for v in self.ticks])
        ax.set_xlabel(self.label)
        ax.grid(alpha=0.3, which="both")


def _lines(points: list[dict], axis: Axis, value) -> dict[tuple[str, str], list[tuple[float, float, float]]]:
    """(variant, other settings) -> [(x, mean, std)] of ``value(variant summary)`` (a spread or None)."""
    lines: dict[tuple[str, str], list] = {}
    for point in points:
        for variant, v in point.get("variants", {}).items():
            spread = value(v)
            if spread is not None:
                lines.setdefault((variant, axis.line(point)), []).append(
                    (axis.x(point["overrides"][axis.path]), spread["mean"], spread["std"]))
    return lines


def _draw_lines(ax, lines: dict, scale: float = 1.0) -> None:
    styles = ["-", "--", ":", "-."]
    others = list(dict.fromkeys(other for _, other in lines))
    for (variant, other), pts in lines.items():
        x, m, s = (np.array(c) for c in zip(*sorted(pts)))
        label = variant + (f" ({other})" if other else "")
        ax.errorbar(x, scale * m, yerr=scale * s, marker="o", capsize=3, color=COLOURS.get(variant),
                    ls=styles[others.index(other) % len(styles)], label=label)


def savings_figure(path: Path, points: list[dict], axis: Axis) -> Path:
    """Saving (%) against the swept value: vs the initial gait and vs the best constant height
    under each metric; error bars: population std over seeds."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    for ax, (key, metric, title) in zip(axes.flat, SAVINGS):
        _draw_lines(ax, _lines(points, axis, lambda v: v[key] if metric is None else (v[key] or {}).get(metric)), 100)
        ax.axhline(0, color="black", lw=0.8)
        ax.set(ylabel="saving, %", title=title)
        axis.style(ax)
        ax.legend(fontsize=8)
    fig.suptitle("Energy saved by the learned gait (best rollout per seed), mean +- std over seeds")
    return save_figure(fig, path)


def spring_figure(path: Path, points: list[dict], axis: Axis, key: str, ylabel: str, title: str,
                  limit: float | None = None) -> Path:
    """A spring number of the learned best (mean +- std over seeds) and of the best constant
    height (grey squares) against the swept value; ``limit`` (the task's deflection limit, deg) a
    dashed line."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    _draw_lines(ax, _lines(points, axis, lambda v: v[key]))
    const = [(axis.x(p["overrides"][axis.path]), p["best_constant"][key]) for p in points if p.get("best_constant")]
    if const:
        x, y = zip(*const)
        ax.plot(x, y, "s", color=COLOURS["sweep"], ms=8, mfc="none", label="best constant height")
    if limit is not None:
        ax.axhline(limit, color="black", ls="--", lw=0.8, label=f"limit {limit:g} deg (deflection_limit_deg)")
    ax.set(ylabel=ylabel, title=title)
    axis.style(ax)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def spectra_figure(path: Path, panels: list[tuple[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]], list[dict]]]) -> Path:
    """One panel per point: the amplitude spectra, mm, of the learned best's CoM (vertical solid,
    fore-aft dashed, one pair per seed) and the robot's lightly damped modes (vertical lines).

    Parameters
    ----------
    panels : (title, [(freq (m,) Hz, vertical amp (m,) m, fore-aft amp (m,) m) per seed],
        modes as :meth:`evopolctl.sim.modes.Mode.as_dict`) per point.
    """
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.8 * len(panels)), squeeze=False, sharex=True)
    for ax, (title, seeds, modes) in zip(axes[:, 0], panels):
        for i, (freq, vert, fore) in enumerate(seeds):
            keep = freq > 0
            ax.loglog(freq[keep], vert[keep] * 1000, color="purple", lw=1, label="CoM vertical" if i == 0 else None)
            ax.loglog(freq[keep], fore[keep] * 1000, color="tab:green", lw=1, ls="--",
                      label="CoM fore-aft (detrended)" if i == 0 else None)
        for m in modes:
            ax.axvline(m["frequency_hz"], color=MODE_COLOURS.get(m["label"], "black"), lw=1.5, alpha=0.8,
                       label=f"mode {m['frequency_hz']:.2f} Hz {m['label']} (damping {m['damping_ratio']:.2f})")
        ax.set(xlim=(0.3, 60), ylabel="amplitude, mm", title=title)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1, 0].set_xlabel("frequency, Hz")
    fig.suptitle(f"Learned CoM spectra (measured cycles) and the robot's modes with damping < {LIGHT_DAMPING}")
    return save_figure(fig, path)


def study_report(store: RolloutStore, study: str, out: Path, deflection_limit: float | None = None
                 ) -> tuple[list[tuple[str, str]], dict]:
    """Draw ``study``'s figures into ``out``; returns (index entries, the study's summary)."""
    doc = summarize_study(store, study)
    points = [p for p in doc["points"] if p.get("variants")]
    entries: list[tuple[str, str]] = []
    if not points:
        return entries, doc
    axis = Axis(points)
    savings_figure(out / "study_savings.png", points, axis)
    entries.append(("study_savings.png", f"Study {study}: saving vs the initial gait and vs the same robot's best "
                                         "constant height (three metrics) against the swept setting"))
    spring_figure(out / "study_deflection.png", points, axis, "max_deflection_deg", "peak spring deflection, deg",
                  "Peak spring deflection of the learned best", deflection_limit)
    entries.append(("study_deflection.png", f"Study {study}: peak spring deflection against the swept setting"))
    spring_figure(out / "study_spring_energy.png", points, axis, "spring_energy_per_cycle",
                  "energy into the springs, J per cycle", "Elastic energy through the 4 SEA springs per cycle")
    entries.append(("study_spring_energy.png", f"Study {study}: spring energy per cycle against the swept setting"))
    panels = []
    for point in points:
        variant = next(v for v in LEARNED if v in point["variants"])  # evolving when there is one
        seeds = []
        for s in point["variants"][variant]["per_seed"]:
            dt, signals = com_signals(store.traces(s["run"], s["best_rollout"], names=("t", "com", "measured")))
            freq, vert = spectrum(signals["vertical"], dt)
            seeds.append((freq, vert, spectrum(signals["fore_aft"], dt)[1]))
        settings = ", ".join(f"{p.rsplit('.', 1)[-1]}={v}" for p, v in point["overrides"].items())
        panels.append((f"{settings}: {variant}, {len(seeds)} seeds", seeds, point["modes"]))
    spectra_figure(out / "study_spectra.png", panels)
    entries.append(("study_spectra.png", f"Study {study}: the learned CoM's spectra per point against the robot's modes"))
    return entries, doc
