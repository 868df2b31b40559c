"""Tasks from code this project does not own: a Python entry (``kind = "python"``) or a task
object handed to the library API, and the Gymnasium environments (:mod:`evopolctl.tasks.gym`).

:class:`UserTask` is the adapter the loop sees: it checks the object's shape once (``dims``,
``cyclic``, ``initial``, ``evaluate``), names it (``name`` and ``executor_name`` default to
the entry), hands ``evaluate`` the rollout's seed when it takes one, and turns what bad code
does into a ``failed`` rollout with the exception as its reason (:data:`ERROR_KEY` in its
metrics), never into a crashed run. :class:`FailureBudget` stops the run at
``task.max_failures`` such rollouts. :class:`TaskSource` is what a run stores of the code
that built its task, so that ``resume`` rebuilds it and notices when it changed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import importlib
import importlib.metadata as metadata
import importlib.util
import inspect
import json
import math
import numbers
import os
import signal
import sys
import threading
import traceback
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from evopolctl.config import PythonTaskParams, UserTaskParams
from evopolctl.errors import BadInput, ResumeRefused, RolloutAborted
from evopolctl.kinds import kind_of
from evopolctl.execution import Outcome
from evopolctl.policy import SplinePolicy
from evopolctl.status import RolloutStatus

#: The entry-point group under which installed packages register their tasks.
ENTRY_POINT_GROUP = "evopolctl.tasks"
#: Metrics key of a rollout that failed in the task's code: {entry, type, message, traceback}.
ERROR_KEY = "task_error"
#: Characters of a traceback kept with a rollout (its last ones: where it was raised).
TRACEBACK_CHARS = 4000
#: Numeric dtype kinds a trace may have (the store's).
_TRACE_KINDS = "biufc"


class TaskEntryError(BadInput):
    """A task entry that cannot be imported or called, or that does not build a task."""


class TaskFailing(BadInput):
    """The task's code failed in ``task.max_failures`` rollouts: the run stops (``failed``)."""


class TaskTimedOut(BaseException):
    """The task's code ran past ``task.timeout``. A BaseException, so that the code's own
    ``except Exception`` cannot swallow it."""


class TaskExited(BaseException):
    """The task's code called ``os._exit``, which would end this process without a word."""


@contextlib.contextmanager
def user_code(what: str, timeout: float | None) -> Iterator[None]:
    """Run code this project does not own (import, factory, ``initial``, ``evaluate``).

    Its prints go to stderr (stdout carries ``--json``); ``os._exit`` from it raises
    :class:`TaskExited` in this thread (other threads and forked children exit as usual); past
    ``timeout`` seconds it is interrupted with :class:`TaskTimedOut` (SIGALRM: in the main
    thread only, where the command line and every worker run it).
    """
    real_exit, pid, thread = os._exit, os.getpid(), threading.get_ident()

    def exit_here(code: int) -> None:
        if os.getpid() != pid or threading.get_ident() != thread:
            real_exit(code)
        raise TaskExited(f"called os._exit({code})")

    timed = timeout is not None and threading.current_thread() is threading.main_thread()
    if timed:
        def ring(*_: object) -> None:
            raise TaskTimedOut(f"took more than {timeout:g} s (task.timeout)")

        previous = signal.signal(signal.SIGALRM, ring)
        signal.setitimer(signal.ITIMER_REAL, timeout)
    os._exit = exit_here
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        os._exit = real_exit
        if timed:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)


@dataclass(frozen=True)
class TaskSource:
    """Which code built a run's task, as its config stores it (``run.config["task"]``).

    Attributes
    ----------
    label : str
        What outcomes and messages name it by: the entry, ``gymnasium:ENV``, or
        ``module:Class`` of a task object.
    entry : str or None
        What rebuilds it (``module:callable`` or a registered name); None for a task object
        given from Python, which only Python can hand in again.
    distribution, version : str or None
        The installed package the code comes from, and its version (None for a module that
        no package installed).
    dims : int
        Splines in a policy.
    cyclic : bool
        Whether they are periodic.
    """

    label: str
    entry: str | None
    distribution: str | None
    version: str | None
    dims: int = 1
    cyclic: bool = False
    #: :func:`source_hash` of the entry's module when no package installed it (runs started
    #: before it was recorded have None, and are not compared by it).
    source_hash: str | None = None

    def doc(self) -> dict:
        return dataclasses.asdict(self)

    def identity(self) -> tuple:
        """What must not change between a run's start and its resume."""
        return self.label, self.entry, self.distribution, self.version

    def same_code(self, now: TaskSource) -> bool:
        """Whether ``now`` (the code found at resume) is the code this source describes."""
        return self.identity() == now.identity() and self.source_hash in (None, now.source_hash)

    def describe(self) -> str:
        if self.distribution:
            return f"{self.label} ({self.distribution} {self.version})"
        source = f", source sha256 {self.source_hash[:12]}" if self.source_hash else ""
        return f"{self.label} (no installed package{source})"


def distribution_of(module: str) -> tuple[str | None, str | None]:
    """The installed distribution that provides top-level package of ``module``, and its version."""
    names = metadata.packages_distributions().get(module.partition(".")[0])
    if not names:
        return None, None
    name = sorted(names)[0]
    try:
        return name, metadata.version(name)
    except metadata.PackageNotFoundError:  # metadata that names itself otherwise than its folder
        return name, None


def _failure(what: str, exc: BaseException) -> str:
    return f"{what}: {type(exc).__name__}: {exc}"


def resolve_entry(entry: str, timeout: float | None = None) -> tuple[Callable, str | None, str | None, str]:
    """The callable an entry names, with the distribution and version it comes from and its
    module's name.

    ``entry`` is ``module:attribute`` (the attribute may be dotted) or the name of an entry
    point in :data:`ENTRY_POINT_GROUP`. The import runs as :func:`user_code`.

    Raises
    ------
    TaskEntryError
        Unknown name, a module that does not import (with the exception's message: anything it
        raises, ``SystemExit`` too, or a ``timeout``), a missing attribute, or something that
        is not callable.
    """
    if ":" in entry:
        module_name, _, attr = entry.partition(":")
        if not module_name or not attr:
            raise TaskEntryError(f"task.entry {entry!r}: write module:callable, e.g. mypkg.tasks:make_task")
        try:
            with user_code("import", timeout):
                obj: Any = importlib.import_module(module_name)
        except KeyboardInterrupt:
            raise
        except BaseException as exc:  # anything the user's module raises while importing, sys.exit too
            raise TaskEntryError(_failure(f"task.entry {entry!r}: cannot import {module_name!r}", exc)) from None
        for part in attr.split("."):
            if not hasattr(obj, part):
                raise TaskEntryError(f"task.entry {entry!r}: {module_name!r} has no attribute {attr!r}")
            obj = getattr(obj, part)
        distribution, version = distribution_of(module_name)
    else:
        found = list(metadata.entry_points(group=ENTRY_POINT_GROUP, name=entry))
        if len(found) != 1:
            known = sorted(ep.name for ep in metadata.entry_points(group=ENTRY_POINT_GROUP))
            why = "several installed packages register it" if found else "no installed package registers it"
            raise TaskEntryError(f"task.entry {entry!r}: not module:callable, and {why} in the entry-point group "
                                 f"{ENTRY_POINT_GROUP!r} (registered: {', '.join(known) or 'none'})")
        (point,) = found
        module_name = point.module
        try:
            with user_code("import", timeout):
                obj = point.load()
        except KeyboardInterrupt:
            raise
        except BaseException as exc:
            raise TaskEntryError(_failure(f"task.entry {entry!r} ({point.value}): cannot load it", exc)) from None
        distribution, version = (point.dist.name, point.dist.version) if point.dist else distribution_of(point.module)
    if not callable(obj):
        raise TaskEntryError(f"task.entry {entry!r} is a {type(obj).__name__}, not a callable that builds a task")
    return obj, distribution, version, module_name


def build_python_task(params: PythonTaskParams) -> UserTask:
    """The task ``params.entry`` builds from ``params.params`` (its keyword arguments)."""
    if params.entry is None:
        raise TaskEntryError("task.entry: name the callable that builds the task (module:callable) or a registered "
                             "task name; a python task without an entry is a task object handed to evopolctl.learn")
    factory, distribution, version, module = resolve_entry(params.entry, params.timeout)
    try:
        with user_code("the entry", params.timeout):
            obj = factory(**params.params)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:
        raise TaskEntryError(_failure(f"task.entry {params.entry!r}: calling it with [task.params] "
                                      f"{sorted(params.params)} raised", exc)) from None
    return UserTask(obj, TaskSource(params.entry, params.entry, distribution, version,
                                    source_hash=source_hash(module, distribution)), params)


def source_hash(module: str, distribution: str | None) -> str | None:
    """SHA-256 of the source file of ``module`` when no installed package provides it (so no
    version can tell a change); None for a packaged module or one without a source file."""
    if distribution is not None:
        return None
    spec = importlib.util.find_spec(module)
    origin = spec.origin if spec is not None else None
    if not origin or not os.path.isfile(origin):
        return None
    with open(origin, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def object_task(obj: Any, params: UserTaskParams) -> UserTask:
    """A task object handed in from Python, adapted (an adapted one is returned as it is)."""
    if isinstance(obj, UserTask):
        return obj
    cls = type(obj)
    label = f"{cls.__module__}:{cls.__qualname__}"
    return UserTask(obj, TaskSource(label, None, *distribution_of(cls.__module__)), params)


def _takes_seed(evaluate: Callable) -> bool:
    try:
        parameters = inspect.signature(evaluate).parameters.values()
    except (TypeError, ValueError):  # no signature to read (a builtin): called without a seed
        return False
    return any(p.name == "seed" or p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters)


class UserTask:
    """The loop's view of a task from code this project does not own.

    Parameters
    ----------
    task : object
        Has ``dims`` (int >= 1), ``cyclic`` (bool), ``initial(n_knots)`` returning values in
        [0, 1] of shape (dims, n_knots) (or (n_knots,) for one spline) and
        ``evaluate(policies)`` or ``evaluate(policies, seed)`` returning an
        :class:`~evopolctl.execution.Outcome` or a positive reward; optionally ``name`` and
        ``executor_name`` (default: the source's label).
    source : TaskSource
        Where it comes from (its dims and cyclic are filled in from ``task``).
    params : PythonTaskParams or GymnasiumTaskParams
        ``max_failures`` and ``failure_reward``.

    Raises
    ------
    TaskEntryError
        The object lacks a part of the protocol or has one of the wrong type; the message
        names the source.
    """

    def __init__(self, task: Any, source: TaskSource, params: UserTaskParams):
        label = source.label
        missing = [a for a in ("dims", "cyclic", "initial", "evaluate") if not hasattr(task, a)]
        if missing:
            raise TaskEntryError(f"{label} built a {type(task).__name__}, which is not a task: it has no "
                                 f"{', '.join(missing)} (docs/tasks.md)")
        dims, cyclic = task.dims, task.cyclic
        if isinstance(dims, bool) or not isinstance(dims, numbers.Integral) or dims < 1:
            raise TaskEntryError(f"{label}: dims must be a whole number >= 1, got {dims!r}")
        if not isinstance(cyclic, (bool, np.bool_)):
            raise TaskEntryError(f"{label}: cyclic must be True or False, got {cyclic!r}")
        if not (callable(task.initial) and callable(task.evaluate)):
            raise TaskEntryError(f"{label}: initial and evaluate must be methods")
        self.task, self.params = task, params
        self.dims, self.cyclic = int(dims), bool(cyclic)
        self.source = dataclasses.replace(source, dims=self.dims, cyclic=self.cyclic)
        self.name = str(getattr(task, "name", None) or label)
        self.executor_name = str(getattr(task, "executor_name", None) or label)
        self._seeded = _takes_seed(task.evaluate)

    def initial(self, n_knots: int) -> np.ndarray:
        """The task's starting policy, shape (dims, n_knots), checked."""
        label = self.source.label
        try:
            with user_code("initial", self.params.timeout):
                values = np.asarray(self.task.initial(n_knots), dtype=float)
        except KeyboardInterrupt:
            raise
        except BaseException as exc:
            raise TaskEntryError(_failure(f"{label}: initial({n_knots}) raised", exc)) from None
        if values.shape == (n_knots,) and self.dims == 1:
            values = values[None, :]
        if values.shape != (self.dims, n_knots):
            raise TaskEntryError(f"{label}: initial({n_knots}) returned shape {values.shape}, "
                                 f"not ({self.dims}, {n_knots})")
        if not np.isfinite(values).all():
            raise TaskEntryError(f"{label}: initial({n_knots}) returned values that are not finite")
        return values

    def evaluate(self, policies: tuple[SplinePolicy, ...]) -> Outcome:
        """One rollout without a seed (a task that takes one gets None)."""
        return self.evaluate_seeded(policies, None)

    def evaluate_seeded(self, policies: tuple[SplinePolicy, ...], seed: int | None) -> Outcome:
        """One rollout: the task's outcome, checked; ``failed`` with the exception when its code
        raises anything (``SystemExit`` and ``os._exit`` too), runs past ``task.timeout`` or
        returns something else than an outcome. :class:`RolloutAborted` and Ctrl-C pass."""
        try:
            with user_code("evaluate", self.params.timeout):
                result = self.task.evaluate(policies, seed=seed) if self._seeded else self.task.evaluate(policies)
        except (RolloutAborted, KeyboardInterrupt):
            raise
        except BaseException as exc:
            return self._error(exc)
        return self._checked(result)

    def _checked(self, result: Any) -> Outcome:
        if isinstance(result, numbers.Real) and not isinstance(result, bool):
            result = Outcome(reward=float(result))
        if not isinstance(result, Outcome):
            return self._error(TypeError(f"evaluate returned a {type(result).__name__}, not an Outcome or a reward"))
        reward = result.reward
        if result.status is RolloutStatus.OK and not (reward is not None and math.isfinite(reward) and reward > 0):
            return self._error(ValueError(f"evaluate returned reward {reward!r} for an ok rollout; PoWER needs a "
                                          "finite reward > 0 (docs/tasks.md: mapping a return to a reward)"))
        if result.status is RolloutStatus.FAILED and not (reward is not None and math.isfinite(reward) and reward > 0):
            result = dataclasses.replace(result, reward=self.params.failure_reward)
        try:
            traces = {str(k): np.asarray(v) for k, v in result.traces.items()}
            bad = [k for k, v in traces.items() if v.dtype.kind not in _TRACE_KINDS]
            if bad:
                raise TypeError(f"trace {bad[0]!r} is not numeric")
            json.dumps(dict(result.metrics), default=_number)
        except (TypeError, ValueError) as exc:
            return self._error(TypeError(f"evaluate returned an outcome the store cannot keep: {exc}"))
        return dataclasses.replace(result, traces=traces)

    def _error(self, exc: BaseException) -> Outcome:
        label = self.source.label
        tb = "".join(traceback.format_exception(exc))[-TRACEBACK_CHARS:]
        error = {"entry": label, "type": type(exc).__name__, "message": str(exc), "traceback": tb}
        return Outcome(status=RolloutStatus.FAILED, reward=self.params.failure_reward,
                       reason=f"{label}: evaluate raised {type(exc).__name__}: {exc}", metrics={ERROR_KEY: error})


def _number(value: Any) -> Any:
    """numpy scalars and arrays in metrics, as the store writes them."""
    if isinstance(value, (np.generic, np.ndarray)):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON")


class FailureBudget:
    """Counts a run's rollouts that failed in the task's code; at ``limit`` the run stops.

    Parameters
    ----------
    limit : int or None
        ``task.max_failures``; None for the built-in tasks (no limit).
    stored : iterable of stored rollouts
        The run's told rollouts so far (a resumed run keeps its count).
    """

    def __init__(self, limit: int | None, stored: Iterable = ()):
        self.limit = limit
        self.count = sum(ERROR_KEY in r.metrics for r in stored) if limit is not None else 0

    def add(self, run_id: int, outcome: Outcome) -> None:
        """Count ``outcome`` (after it is stored).

        Raises
        ------
        TaskFailing
            This was the ``limit``-th rollout that failed in the task's code.
        """
        if self.limit is None or ERROR_KEY not in outcome.metrics:
            return
        self.count += 1
        if self.count >= self.limit:
            raise TaskFailing(f"run {run_id}: {self.count} rollouts failed in the task's code (task.max_failures = "
                              f"{self.limit}), the last one: {outcome.reason}; every rollout is stored, the run is "
                              "failed: fix the task and resume it")


def failure_budget(params: Any, stored: Callable[[], Iterable]) -> FailureBudget:
    """The budget of a run of ``params`` (the experiment's task table); ``stored`` lists the
    run's told rollouts, read only for a task that has a budget: a kind whose failed rollouts
    are its code's (:attr:`~evopolctl.kinds.base.TaskKind.counts_failures`)."""
    if kind_of(params.kind).counts_failures:
        return FailureBudget(params.max_failures, stored())
    return FailureBudget(None)


#: What a refused resume of a changed task can do.
RESUME_REMEDY = "resume with --allow-changed-task to go on with it (recorded in the run)"


def check_source(run_name: str, stored: Mapping | None, task: Any, *, allow_changed: bool,
                 remedy: str = RESUME_REMEDY) -> dict | None:
    """Compare the code that builds ``task`` now with what the run stored; the change, if any.

    Returns None when nothing changed (or for a built-in task), else ``{"from", "to"}``, the
    two sources, which the caller records in the run.

    Raises
    ------
    ResumeRefused
        The code changed (another entry, package or version) and ``allow_changed`` is False;
        the message ends with ``remedy`` or the installed version.
    """
    if stored is None or not isinstance(task, UserTask):
        return None
    before = TaskSource(**stored)
    now = task.source
    if before.same_code(now):
        return None
    if not allow_changed:
        raise ResumeRefused(f"run {run_name} was learned with {before.describe()}, the task is now "
                            f"{now.describe()}; {remedy}, or install the version it was learned with")
    return {"from": before.doc(), "to": now.doc()}


def source_of(task: Any) -> dict | None:
    """What a run stores of the code that built ``task``; None for a built-in task."""
    return task.source.doc() if isinstance(task, UserTask) else None
