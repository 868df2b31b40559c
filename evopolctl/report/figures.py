"""The paper's figures for experiments 1 and 2, drawn from the store (matplotlib, Agg).

Each function takes plain data (domain objects, arrays) and an output path; none reads the
store itself.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from evopolctl.config import ScheduleKind  # noqa: E402
from evopolctl.headline import REWARD, Figure, figure_of  # noqa: E402
from evopolctl.policy import SplinePolicy  # noqa: E402
from evopolctl.runs import experiment_of  # noqa: E402
from evopolctl.store.domain import Rollout, RunInfo  # noqa: E402
from evopolctl.tasks.function import target  # noqa: E402
from evopolctl.tasks.obstacles import ObstacleTask  # noqa: E402

#: One colour per comparison variant, in every figure that draws several.
COLOURS = {"evolving": "tab:blue", "fixed": "tab:red", "cma": "tab:orange", "sweep": "tab:gray"}

#: Told the path of each file a report writes (progress per figure); a context variable so
#: that the figure functions keep their plain signatures.
_ON_FILE: ContextVar[Callable[[Path], None] | None] = ContextVar("on_file", default=None)


@contextmanager
def watching(on_file: Callable[[Path], None]) -> Iterator[None]:
    """Call ``on_file(path)`` after each figure (or video) written inside the ``with`` block."""
    token = _ON_FILE.set(on_file)
    try:
        yield
    finally:
        _ON_FILE.reset(token)


def written(path: Path) -> Path:
    """Tell the watcher, if any, that ``path`` was written; returns it."""
    on_file = _ON_FILE.get()
    if on_file is not None:
        on_file(path)
    return path


def save_figure(fig, path: Path) -> Path:
    """Lay out, write (110 dpi) and close a figure; its path."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return written(path)


def _policies(r: Rollout, cyclic: bool = False) -> tuple[SplinePolicy, ...]:
    knots = np.atleast_2d(r.knots)
    return tuple(SplinePolicy(row, cyclic) for row in knots)


def _greens(n: int) -> list:
    # Dark green for the first rollouts to bright green for the last (the paper's Fig. 2, 3).
    return [(0.0, 0.3 + 0.7 * i / max(n - 1, 1), 0.0, 0.5) for i in range(n)]


def _best(rollouts: list[Rollout]) -> Rollout:
    return max(rollouts, key=lambda r: (r.reward, -r.index))


def function_rollouts(ax, rollouts: list[Rollout], title: str) -> None:
    """Fig. 3: every rollout's curve, the best in red, the unknown target in black."""
    t = np.linspace(0.0, 1.0, 201)
    for r, colour in zip(rollouts, _greens(len(rollouts))):
        ax.plot(t, _policies(r)[0](t), color=colour, lw=0.8)
    best = _best(rollouts)
    ax.plot(t, target(t), color="black", lw=2.5, label="target (eq. 1)")
    ax.plot(t, _policies(best)[0](t), color="red", lw=2, label=f"best: rollout {best.index}, R = {best.reward:.3f}")
    ax.set(xlim=(0, 1), ylim=(0, 1), xlabel="t", ylabel="policy output", title=title)
    ax.legend(loc="lower left", fontsize=8)


def obstacle_rollouts(ax, rollouts: list[Rollout], task: ObstacleTask, title: str) -> None:
    """Fig. 5: every rollout's travelled path, the best in red, the obstacles in blue."""
    for x0, y0, x1, y1 in task.rects:
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="tab:blue"))
    for r, colour in zip(rollouts, _greens(len(rollouts))):
        p = task.trajectory(_policies(r))
        ax.plot(p[:, 0], p[:, 1], color=colour, lw=0.8)
    best = _best(rollouts)
    p = task.trajectory(_policies(best))
    ax.plot(p[:, 0], p[:, 1], color="red", lw=2, label=f"best: rollout {best.index}, R = {best.reward:.3f}")
    ax.plot(*task.start, "ko")
    ax.plot(*task.goal, "k*", ms=12)
    ax.set(xlim=(0, 1), ylim=(0, 1), aspect="equal", xlabel="x", ylabel="y", title=title)
    ax.legend(loc="lower right", fontsize=8)


def rollouts_figure(path: Path, panels: list[tuple[str, list[Rollout]]], task=None) -> Path:
    """One panel per (title, rollouts): Fig. 3 (function) or Fig. 5 (obstacles)."""
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 5), squeeze=False)
    for ax, (title, rollouts) in zip(axes[0], panels):
        if isinstance(task, ObstacleTask):
            obstacle_rollouts(ax, rollouts, task, title)
        else:
            function_rollouts(ax, rollouts, title)
    return save_figure(fig, path)


def convergence_figure(path: Path, curves: dict[str, tuple[np.ndarray, np.ndarray]], title: str,
                       knots: dict[str, str] | None = None) -> Path:
    """Fig. 4 / 6: mean +- std of the reward per rollout over seeds, per variant; ``knots``
    (variant -> its knots in words, ``2 -> 10 knots (doubling)``) completes the legend."""
    fig, ax = plt.subplots(figsize=(7, 5))
    knots = knots or {}
    for name, (mean, std) in curves.items():
        x = np.arange(mean.shape[0])
        ax.plot(x, mean, color=COLOURS.get(name), lw=2, label=f"{name}: {knots[name]}" if name in knots else name)
        ax.errorbar(x[::3], mean[::3], yerr=std[::3], color=COLOURS.get(name), fmt="none", lw=0.8)
    low = min(float(np.min(m - s)) for m, s in curves.values())
    high = max(float(np.max(m + s)) for m, s in curves.values())
    # experiments 1 and 2 reward in [0, 1]: the paper's axis; another task's rewards set their own
    ax.set(xlabel="number of rollouts", ylabel="reward", xlim=(0, None), title=title,
           **({"ylim": (0, 1)} if 0 <= low and high <= 1 else {}))
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    return save_figure(fig, path)


def reward_figure(path: Path, rollouts: list[Rollout], title: str, figure: Figure = REWARD) -> Path:
    """The run's reward per rollout, with the policy's number of knots; below a task's own
    figure (:func:`evopolctl.headline.figure_of`: energy in J per cycle, a return, ...) per
    rollout, the panel on top, in its units."""
    own = figure.key is not None
    fig, axes = plt.subplots(2 if own else 1, 1, figsize=(7, 6.5 if own else 4), sharex=True, squeeze=False)
    idx = np.array([r.index for r in rollouts])
    if own:
        top = axes[0, 0]
        values = [figure.value(r) for r in rollouts]
        top.plot(idx, [np.nan if v is None else v for v in values], ".-", color="tab:green", label=figure.quantity)
        top.set_ylabel(figure.label())
        top.set_title(title, pad=8)
        top.grid(alpha=0.3)
    ax = axes[-1, 0]
    reward, = ax.plot(idx, [r.reward for r in rollouts], ".-", color="tab:blue", label="reward")
    ax.set(xlabel="rollout", ylabel="reward")
    if not own:
        ax.set_title(title, pad=24)
    ax2 = ax.twinx()
    knots, = ax2.step(idx, [r.resolution for r in rollouts], where="post", color="tab:gray", label="knots")
    ax2.set_ylabel("knots")
    # Between the title (or the panel above) and the axes: a legend inside sat on the curves.
    ax.legend(handles=[reward, knots], loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2, frameon=False, fontsize=8)
    return save_figure(fig, path)


def rewards_png(out: Path, run: RunInfo, rollouts: list, label: str) -> tuple[str, str]:
    """Draw ``rewards.png``: the task's own figure per rollout over the reward and the knots;
    returns its entry (file, caption)."""
    figure = figure_of(run)
    shown = "reward" if figure.key is None else f"{figure.quantity} and reward"
    reward_figure(out / "rewards.png", rollouts, f"{label}: {shown} per rollout", figure)
    return "rewards.png", f"{shown.capitalize()} per rollout, and the number of knots"


def knot_texts(runs: dict[str, list[RunInfo]]) -> dict[str, str]:
    """The knots of the fixed and evolving variants of a comparison (``group_runs``), in
    words, each from its own runs' schedule (a fixed run stores ``kind = "fixed"``)."""
    texts = {}
    for variant in ("fixed", "evolving"):
        if runs.get(variant):
            sp = experiment_of(runs[variant][0]).schedule
            texts[variant] = (f"{sp.knots_to} knots" if sp.kind is ScheduleKind.FIXED
                              else f"{sp.knots_from} -> {sp.knots_to} knots ({sp.kind.value})")
    return texts
