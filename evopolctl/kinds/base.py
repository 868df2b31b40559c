"""What a task kind says of itself: one :class:`TaskKind` per ``task.kind``, in one registry.

Everything that differs between tasks outside the task's own code reads its kind here: the
``[task]`` table's model (the experiment's union of tasks is built from the registry), how the
task is built, how many knots its policy needs, the figure its results lead with, its report
section, the version of the model its runs learn on, what a failed rollout means, and what
a study's point computes. A new task kind is one module that defines its table and calls
:func:`register`; nothing else is edited.

Code is named by ``"module:attribute"`` and imported when it is used, so that reading an
experiment file never imports MuJoCo, SciPy or matplotlib.
"""

from __future__ import annotations

import functools
import importlib
import math
from dataclasses import dataclass
from typing import Any, Callable

from evopolctl.limits import MIN_KNOTS

#: Called with each newly registered kind (the experiment model rebuilds its union of tasks).
_LISTENERS: list[Callable[["TaskKind"], None]] = []
_KINDS: dict[str, "TaskKind"] = {}
#: The built-in kinds, in their order, and the module that registers each: imported on the
#: registry's first use, so naming the kinds (a command's help, completion) imports none of
#: them (the walking kind's table imports numpy).
BUILT_IN: dict[str, str] = {
    "function": "evopolctl.kinds.function",
    "obstacles": "evopolctl.kinds.obstacles",
    "walking": "evopolctl.kinds.walking",
    "python": "evopolctl.kinds.user",
    "gymnasium": "evopolctl.kinds.user",
}


@dataclass(frozen=True)
class Figure:
    """What a task's results lead with.

    Attributes
    ----------
    key : str or None
        ``"energy"`` (the rollout's energy column), a metric's name, or None: the reward.
    quantity, unit : str
        What the figure is and its unit ("" when it has none).
    lower_is_better : bool
    """

    key: str | None
    quantity: str
    unit: str = ""
    lower_is_better: bool = True

    def value(self, rollout: Any) -> float | None:
        """The figure of ``rollout`` (a stored :class:`~evopolctl.store.domain.Rollout`), or
        None where it has none (or it is not finite)."""
        raw = (rollout.reward if self.key is None else rollout.energy if self.key == "energy"
               else rollout.metrics.get(self.key))
        if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
            return None
        return float(raw)

    def label(self) -> str:
        """``energy (J per cycle)``: an axis label."""
        return f"{self.quantity} ({self.unit})" if self.unit else self.quantity


#: The figure of a task that names none: the reward.
REWARD = Figure(None, "reward", "", lower_is_better=False)


@dataclass(frozen=True)
class TaskKind:
    """One kind of task (``task.kind``) as the rest of evopolctl sees it.

    Attributes
    ----------
    name : str
        The ``kind`` of its ``[task]`` table.
    params : type
        The pydantic model of that table; its ``kind`` field is ``Literal[name]``.
    build : str
        ``"module:callable"``: ``callable(params, executor)`` returns the task
        (:class:`~evopolctl.tasks.base.Task`); ``executor`` is None unless the kind
        takes one (:attr:`takes_executor`).
    cyclic : bool or None
        Whether its policy is periodic; None: only its built task says (a python task).
    figure : Figure or None
        What its results lead with; None: a python task's ``[task.headline]``, else the reward.
    report : str
        ``"module:callable"``: ``callable(store, run, experiment, out, summary)`` draws the
        run's figures into ``out`` and returns ``(entries, summary, sections)``: the (file,
        caption) list, ``summary`` (what every report says of a run) with its own numbers
        added, and HTML placed after the headline ("" for none).
    headline_rows : str or None
        ``"module:callable"``: ``callable(summary)`` gives its (what, value) rows of a report's
        headline table after the run's own; None: the figure, the reward and the comparison.
    study : str or None
        ``"module:callable"``: ``callable(store, finished, first)`` returns a study point's
        numbers (docs/study.md) from its finished runs by variant and one of its runs; None:
        the point's comparison summary.
    model_version : int or None
        The version of the robot model its runs learn on (stored with each run); None: no model.
    energy_metric : str or None
        The outcome metric kept in the store's ``energy`` column; None: the column stays empty.
    takes_executor : bool
        Whether ``learn --robot`` may execute its rollouts elsewhere.
    counts_failures : bool
        Whether a rollout whose code raised counts toward ``task.max_failures`` (code this
        project does not own); a built-in task's failed rollout is the policy's doing.
    paper_figures : tuple of str
        The paper's figures its report draws (rollouts, convergence), or ().
    """

    name: str
    params: type
    build: str
    cyclic: bool | None
    figure: Figure | None = None
    report: str = "evopolctl.report.generic:generic_section"
    headline_rows: str | None = None
    study: str | None = None
    model_version: int | None = None
    energy_metric: str | None = None
    takes_executor: bool = False
    counts_failures: bool = False
    paper_figures: tuple[str, ...] = ()

    @property
    def min_knots(self) -> int | None:
        """The fewest knots its policy takes; None while it is not known (:attr:`cyclic`)."""
        return None if self.cyclic is None else MIN_KNOTS[self.cyclic]

    def energy_of(self, metrics: Any) -> float | None:
        """The value of its rollout's ``energy`` column, from the outcome's metrics."""
        return None if self.energy_metric is None else metrics.get(self.energy_metric)


def resolve(reference: str) -> Any:
    """The attribute a ``"module:attribute"`` reference names, importing its module."""
    module, _, attribute = reference.partition(":")
    return getattr(importlib.import_module(module), attribute)


def register(kind: TaskKind) -> TaskKind:
    """Add ``kind`` (a name registered already is replaced only by the same kind); returns it.

    Raises
    ------
    ValueError
        Another kind is registered under the same name.
    """
    if kind.name in BUILT_IN and kind.params.__module__ != BUILT_IN[kind.name]:
        _load_built_in()  # so that the built-in kind is there to refuse another of its name
    known = _KINDS.get(kind.name)
    if known is not None:
        if known != kind:
            raise ValueError(f"task kind {kind.name!r} is registered already (by {known.build})")
        return known
    _KINDS[kind.name] = kind
    for listener in _LISTENERS:
        listener(kind)
    return kind


def on_register(listener: Callable[[TaskKind], None]) -> None:
    """Call ``listener`` with each kind registered from now on."""
    _LISTENERS.append(listener)


@functools.cache
def _load_built_in() -> None:
    for module in dict.fromkeys(BUILT_IN.values()):
        importlib.import_module(module)


def kinds() -> tuple[TaskKind, ...]:
    """Every registered kind: the built-in ones first, in :data:`BUILT_IN`'s order (whichever
    module was imported first), then the others in the order registered."""
    _load_built_in()
    return tuple({**{name: _KINDS[name] for name in BUILT_IN}, **_KINDS}.values())


def added_kind_modules() -> tuple[str, ...]:
    """The modules of the kinds registered beyond the built-in ones (the module that defines
    each one's ``[task]`` table, which is to register it, as a kind's one module does): a
    worker process imports them to know those kinds. A kind of the main script is left out:
    multiprocessing imports that script in its workers."""
    return tuple(dict.fromkeys(k.params.__module__ for k in _KINDS.values()
                               if k.name not in BUILT_IN and k.params.__module__ not in ("__main__", "__mp_main__")))


def kind_names() -> tuple[str, ...]:
    """The names of :func:`kinds`, without importing a built-in kind's module."""
    return tuple(dict.fromkeys([*BUILT_IN, *_KINDS]))


def kind_of(name: str) -> TaskKind | None:
    """The kind registered as ``name`` (a run's ``task``), or None for a kind this evopolctl
    does not have (a stored run of a kind registered elsewhere)."""
    _load_built_in()
    return _KINDS.get(name)
