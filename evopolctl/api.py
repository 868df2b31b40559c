"""The library API: learn, resume and compare from Python, on the CLI's loop and store.

``import evopolctl`` gives these functions (lazily: the CLI's start-up does not pay for them).
Each takes an experiment (a TOML path, an :class:`~evopolctl.config.Experiment` or its dict)
and, optionally, a task object; docs/api.md has a complete example.

A task object is a run's task as ``kind = "python"`` without an entry: only Python can hand
it in again, so such a run resumes with ``resume(run, task=...)`` (the CLI refuses it, naming
the object's class) and learns in this process only (``workers`` needs a task that each
worker can import: name it by ``entry`` in the experiment).
"""

from __future__ import annotations

import contextlib
from contextlib import nullcontext
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterator

from evopolctl import loop, runs
from evopolctl.compare import DEFAULT_VARIANTS, run_comparison
from evopolctl.config import Experiment, PythonTaskParams, load_experiment, validate_experiment
from evopolctl.errors import BadInput, ResumeRefused
from evopolctl.store.domain import RunInfo
from evopolctl.store.store import RolloutStore
from evopolctl.tasks import Task, make_task
from evopolctl.tasks.user import TaskEntryError, check_source, object_task
from evopolctl.workers import Backend, PoolEvaluator, check_pool_args

ExperimentLike = str | Path | Experiment | dict
StoreLike = str | RolloutStore | None


def open_store(db: str | None = None, *, create: bool = True) -> RolloutStore:
    """The rollout store at ``db`` (a SQLite path or SQLAlchemy URL; None: ``EVOPOL_DB`` or
    ``runs/evopol.db``), as the CLI's ``--db`` opens it. Close it (or use ``with``)."""
    return RolloutStore(db, create=create)


def as_experiment(experiment: ExperimentLike) -> tuple[Experiment, str | None]:
    """(the validated experiment, the file it came from or None)."""
    if isinstance(experiment, Experiment):
        return experiment, None
    if isinstance(experiment, dict):
        return validate_experiment(experiment), None
    path = Path(experiment)
    return load_experiment(path), str(path.resolve())


@contextlib.contextmanager
def _opened(db: StoreLike, create: bool = True) -> Iterator[RolloutStore]:
    if isinstance(db, RolloutStore):
        yield db  # the caller's: left open
        return
    with RolloutStore(db, create=create) as store:
        yield store


def with_task(experiment: Experiment, task: Any | None) -> tuple[Experiment, Task]:
    """The experiment a run of ``task`` stores, and the task it learns.

    Without a task object, the experiment's own task. With one, the experiment's task table
    becomes ``kind = "python"`` without an entry (its max_failures and failure_reward kept
    when it is a python table); an experiment that names another task is bad input.
    """
    if task is None:
        return experiment, make_task(experiment)
    params = experiment.task
    if isinstance(params, PythonTaskParams):
        if params.entry is not None:
            raise BadInput(f"the experiment's task.entry is {params.entry!r} and a task object was given: "
                           "give one of them")
    elif "task" in experiment.model_fields_set:
        raise BadInput(f"the experiment's task is {params.kind!r} and a task object was given: leave out the "
                       'experiment\'s [task] table or make it kind = "python"')
    else:
        params = PythonTaskParams()
    return experiment.model_copy(update={"task": params}), object_task(task, params)


def _is_object(experiment: Experiment) -> bool:
    return isinstance(experiment.task, PythonTaskParams) and experiment.task.entry is None


def _check_workers(experiment: Experiment, workers: int, backend: Backend, address: str | None) -> None:
    check_pool_args(workers, backend, address)
    if _is_object(experiment) and (workers > 1 or backend is not Backend.LOCAL):
        raise BadInput("workers import the task themselves: a task object cannot be sent to them; name it by "
                       'task.entry (kind = "python") to learn with workers')


def evaluator(run: RunInfo, workers: int, backend: Backend = Backend.LOCAL,
              address: str | None = None) -> PoolEvaluator | nullcontext:
    """What executes ``run``'s batches: this process (a null context) or a pool of workers,
    each building the run's task from its stored experiment."""
    if workers == 1 and backend is Backend.LOCAL:
        return nullcontext()
    return PoolEvaluator(runs.experiment_of(run), workers, backend, address, run_seed=run.seed)


def resumable_task(store: RolloutStore, run: RunInfo, task: Any | None = None, *,
                   allow_changed_task: bool = False) -> Task:
    """Rebuild the task ``run`` learns, as its stored experiment says, and check its code.

    A run of a task object needs the object again (``task``); any other run rebuilds its task
    (a ``python`` task imports its entry). When the code changed since the run started (another
    entry, package or version), the resume is refused unless ``allow_changed_task``, which
    records the change in the run's config (``task_changes``: from, to, at_rollout, at).

    Raises
    ------
    ResumeRefused
        The entry cannot be imported or built (the message has the exception's), the code
        changed, or the run needs its task object.
    """
    experiment = runs.experiment_of(run)
    stored = run.config.get("task")
    if task is not None:
        if not _is_object(experiment):
            raise BadInput(f"run {run.run_id} ({run.name}) learns the {experiment.task.kind} task its experiment "
                           "builds; resume it without a task object")
        task = object_task(task, experiment.task)
    elif _is_object(experiment):
        raise ResumeRefused(f"run {run.run_id} ({run.name}) learned a task object handed in from Python "
                            f"({(stored or {}).get('label')}); resume it from Python: "
                            f"evopolctl.resume({run.run_id}, task=...)")
    else:
        try:
            task = make_task(experiment)
        except TaskEntryError as exc:
            raise ResumeRefused(f"run {run.run_id} ({run.name}) cannot be resumed: {exc}") from None
    change = check_source(f"{run.run_id} ({run.name})", stored, task, allow_changed=allow_changed_task)
    if change is not None:
        at = {"at_rollout": run.n_rollouts, "at": datetime.now(timezone.utc).isoformat()}
        store.update_config(run.run_id, {**run.config, "task": change["to"],
                                         "task_changes": [*run.config.get("task_changes", []), {**change, **at}]})
    return task


def learn(experiment: ExperimentLike, task: Any | None = None, *, db: StoreLike = None, seed: int | None = None,
          name: str | None = None, rollouts: int | None = None, workers: int = 1, backend: Backend = Backend.LOCAL,
          address: str | None = None, on_rollout: Callable[[loop.RolloutEvent], None] | None = None) -> RunInfo:
    """Start a run of ``experiment`` and learn it, as ``evopolctl learn`` does.

    Parameters
    ----------
    experiment : path, Experiment or dict
    task : object with the Task protocol, optional
        Learned instead of the experiment's task (see the module's notes on task objects).
    db : path, URL or RolloutStore, optional
        The store (an open one is left open).
    seed, name : optional
        The run's seed (default: the experiment's) and unique name.
    rollouts : int, optional
        Stop after this many rollouts; the run stays resumable.
    workers, backend, address
        As ``--workers``, ``--backend``, ``--address``; the rollouts do not depend on them.
    on_rollout : callable, optional
        Called with a :class:`~evopolctl.loop.RolloutEvent` after each stored rollout.

    Returns
    -------
    RunInfo
        The run as stored at the end (``finished``, or ``interrupted`` after ``rollouts``).

    Raises
    ------
    BadInput
        A bad experiment, entry or task object (nothing is stored), or the task's code failed
        in ``task.max_failures`` rollouts (:class:`~evopolctl.tasks.user.TaskFailing`: the run
        is stored, ``failed``).
    RunAborted
        A rollout was aborted (``RolloutAborted``): the run is resumable.
    """
    exp, source = as_experiment(experiment)
    exp, built = with_task(exp, task)
    _check_workers(exp, workers, backend, address)
    with _opened(db) as store:
        run = loop.start_run(store, exp, seed=seed, name=name, source=source, task=built)
        with evaluator(run, workers, backend, address) as pool:
            return loop.learn(store, run, experiment=exp, task=built, max_rollouts=rollouts, on_rollout=on_rollout,
                              evaluator=pool)


def resume(run: int | str | RunInfo, task: Any | None = None, *, db: StoreLike = None, rollouts: int | None = None,
           workers: int = 1, backend: Backend = Backend.LOCAL, address: str | None = None,
           allow_changed_task: bool = False,
           on_rollout: Callable[[loop.RolloutEvent], None] | None = None) -> RunInfo:
    """Continue ``run`` (id, name or RunInfo) where its last stored rollout left it, as
    ``evopolctl resume`` does; ``task`` is the task object of a run started with one.
    Raises :class:`~evopolctl.errors.ResumeRefused` as :func:`resumable_task` says, and for a
    finished run or a changed experiment file."""
    with _opened(db, create=False) as store:
        info = store.get_run(run.run_id if isinstance(run, RunInfo) else run)
        runs.check_resumable(info)
        _check_workers(runs.experiment_of(info), workers, backend, address)
        built = resumable_task(store, info, task, allow_changed_task=allow_changed_task)
        info = store.get_run(info.run_id)
        with evaluator(info, workers, backend, address) as pool:
            return loop.learn(store, info, task=built, max_rollouts=rollouts, on_rollout=on_rollout, evaluator=pool)


def compare(experiment: ExperimentLike, task: Any | None = None, *, db: StoreLike = None, seeds: int = 20,
            seed_base: int = 0, variants: tuple[str, ...] = DEFAULT_VARIANTS, sweep_points: int = loop.SWEEP_POINTS,
            group: str | None = None, workers: int = 1, backend: Backend = Backend.LOCAL, address: str | None = None,
            on_rollout: Callable[[str, int, loop.RolloutEvent | None], None] | None = None) -> dict:
    """Fixed vs evolving (and ``cma``, ``sweep``) over seeds, as ``evopolctl compare`` does;
    returns the comparison's summary (:func:`evopolctl.compare.summarize`). With ``workers``
    each run is learned by a worker process that imports the task itself."""
    exp, source = as_experiment(experiment)
    exp, built = with_task(exp, task)
    _check_workers(exp, workers, backend, address)
    with _opened(db) as store:
        return run_comparison(store, exp, seeds=seeds, seed_base=seed_base, source=source, group=group,
                              on_rollout=on_rollout, workers=workers, backend=backend, address=address,
                              variants=tuple(variants), sweep_points=sweep_points, task=built)
