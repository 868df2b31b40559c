"""A run's result in its task's own units: what listings, progress lines, summaries and reports lead with.

The reward is what PoWER maximises, but a user asks "how many joules?" or "how close to the
goal?". Each task kind names the rollout figure that answers it (:func:`figure_of`); for walking,
lower is better and the saving is against rollout 0, the initial (nominal) gait executed
without noise. A python task declares its own in ``[task.headline]``; a task that names none
leads with the reward.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from evopolctl.kinds import REWARD, Figure, kind_of
from evopolctl.store.domain import ListedRun, Rollout, RolloutScore, RolloutStatus, RunInfo, RunScores

if TYPE_CHECKING:  # SQLAlchemy: not for Tab completion, which builds the commands that import this
    from evopolctl.store.store import RolloutStore

__all__ = ["REWARD", "Figure", "Headline", "figure_of", "headline", "headline_of", "headlines", "headlines_of",
           "task_figure"]


def figure_of(run: RunInfo) -> Figure:
    """The figure ``run``'s task leads with: its kind's (:attr:`~evopolctl.kinds.base.TaskKind.figure`),
    a python task's declared one, else the reward."""
    return task_figure(run.task, lambda: run.config)


def task_figure(task: str, config: Callable[[], dict]) -> Figure:
    """:func:`figure_of` a run of ``task`` whose config document ``config()`` gives: called
    only for a task whose kind names no figure (a sort of 10 000 runs by headline decodes
    the configs of python tasks alone)."""
    kind = kind_of(task)
    if kind is not None and kind.figure is not None:
        return kind.figure
    declared = config().get("experiment", {}).get("task", {}).get("headline")
    if declared:
        return Figure(declared["metric"], declared["metric"], declared.get("unit", ""),
                      declared.get("lower_is_better", True))
    return REWARD


@dataclass(frozen=True)
class Headline:
    """The best rollout of a run and the initial one, in the task's figure.

    Attributes
    ----------
    best_rollout : int or None
        Index of the best ok rollout (highest reward); None before the first.
    best_reward : float or None
    best, initial : float or None
        The task's figure of the best rollout and of the first told rollout (the initial
        policy); for walking, electric energy per walk cycle, J.
    quantity, unit : str
        What the figure is and its unit ("" when it has none).
    """

    best_rollout: int | None
    best_reward: float | None
    best: float | None
    initial: float | None
    quantity: str
    unit: str
    lower_is_better: bool = True

    @property
    def saving(self) -> float | None:
        """1 - best / initial (a fraction), for a figure where lower is better, when both are
        known and the initial is positive."""
        if not self.lower_is_better or self.best is None or not self.initial or self.initial <= 0:
            return None
        return 1.0 - self.best / self.initial

    def value_text(self) -> str:
        """``18.37 J per cycle``: the best in the task's units, or "" before the first ok rollout."""
        if self.best is None:
            return ""
        return f"{self.best:.4g} {self.unit}".rstrip()

    def doc(self) -> dict:
        """Numbers as numbers, the unit in its own field (listings' JSON, overview.json)."""
        return {"headline": self.quantity, "headline_value": self.best, "headline_unit": self.unit,
                "headline_initial": self.initial, "saving": self.saving}

    def text(self) -> str:
        """``best energy 14.2 J per cycle at rollout 87 (13.4 % below the initial gait's 16.4)``, or the reward."""
        if self.best_rollout is None:
            return "no ok rollout yet"
        if self.best is None or self.quantity == "reward":
            return f"best reward {self.best_reward:.6g} at rollout {self.best_rollout}"
        told = f"best {self.quantity} {self.value_text()} at rollout {self.best_rollout}"
        if self.saving is not None and self.quantity == "energy":
            return f"{told} ({100 * self.saving:.1f} % below the initial gait's {self.initial:.4g})"
        return f"{told} (reward {self.best_reward:.4g}; the initial policy's {self.initial:.4g})" if self.initial is not None else told


def headline_of(run: RunInfo, best: Rollout | RolloutScore | None, first: Rollout | RolloutScore | None) -> Headline:
    """The :class:`Headline` of ``run`` from its best rollout and its first told one."""
    figure = figure_of(run)
    if best is None or run.best_rollout is None:
        return Headline(None, None, None, None, figure.quantity, figure.unit, figure.lower_is_better)
    return Headline(run.best_rollout, run.best_reward, figure.value(best),
                    None if first is None else figure.value(first), figure.quantity, figure.unit,
                    figure.lower_is_better)


def headline(store: RolloutStore, run: RunInfo) -> Headline:
    """The :class:`Headline` of ``run`` as the store has it now."""
    run = store.get_run(run.run_id)  # the counters move while a run learns
    return headlines(store, [run])[run.run_id]


def headlines(store: RolloutStore, runs: list[RunInfo]) -> dict[int, Headline]:
    """The :class:`Headline` of each of ``runs`` (by run id), read with one query for all."""
    wanted = [(r.run_id, i) for r in runs if r.best_rollout is not None for i in (0, r.best_rollout)]
    found = store.scores_at(wanted)
    return headlines_of(store, [RunScores(run, found.get((run.run_id, run.best_rollout)), found.get((run.run_id, 0)))
                                for run in runs])


def headlines_of(store: RolloutStore, scores: Sequence[RunScores | ListedRun]) -> dict[int, Headline]:
    """The :class:`Headline` of each run of ``scores`` (by run id), from the best and first
    rollouts read with it (:meth:`~evopolctl.store.store.RolloutStore.runs_with_scores`)."""
    result = {}
    for o in scores:
        first = o.first
        # Rollout 0 is the initial policy unless a fault aborted it; then the next told one is.
        if first is not None and first.status is RolloutStatus.ABORTED:
            first = next((r for r in store.rollouts(o.run.run_id) if r.status is not RolloutStatus.ABORTED), None)
        result[o.run.run_id] = headline_of(o.run, o.best, first)
    return result
