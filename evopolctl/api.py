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
import os
import warnings
from contextlib import nullcontext
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterator

from evopolctl import loop, runs
from evopolctl.comparison import SweptSetting, run_comparison
from evopolctl.groups import DEFAULT_VARIANTS
from evopolctl.config import Experiment, PythonTaskParams, load_experiment, validate_experiment
from evopolctl.errors import BadInput, ResumeRefused
from evopolctl.extras import check_before_runs
from evopolctl.kinds import kind_of
from evopolctl.learners.factory import SWEEP_POINTS
from evopolctl.store.database import check_folder
from evopolctl.store.domain import RunInfo
from evopolctl.store.store import RolloutStore
from evopolctl.tasks import Task, make_task
from evopolctl.tasks.user import TaskEntryError, check_source, object_task
from evopolctl.workers import Backend, PoolEvaluator, check_pool_args

ExperimentLike = str | Path | Experiment | dict
StoreLike = str | RolloutStore | None
#: Called with the store, the run once it exists (learn) or is checked (resume), the number
#: of workers that learn it (:func:`fit_workers`) and the task it learns, before its first rollout.
RunStart = Callable[[RolloutStore, RunInfo, int, Task], None]
#: Called with the store and the run as it ends (not after an exception).
RunEnd = Callable[[RolloutStore, RunInfo], None]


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
    return load_experiment(experiment), source_path(experiment)


def source_path(path: str | Path) -> str:
    """The experiment file a run records as its source (and ``resume`` checks): absolute, as
    given (a link stays a link)."""
    return os.path.abspath(path)


@contextlib.contextmanager
def _opened(db: StoreLike, create: bool = True) -> Iterator[RolloutStore]:
    if isinstance(db, RolloutStore):
        yield db  # the caller's: left open
        return
    if create:
        check_folder(db)
    with RolloutStore(db, create=create) as store:
        yield store


def fit_workers(workers: int, jobs: int, unit: str, why: str, warn: Callable[[str], None] | None = None) -> int:
    """``workers``, or ``jobs`` (how many ``unit``s can run at once, because of ``why``) with a
    warning (``warn``, default :func:`warnings.warn`) where fewer are useful: each extra worker
    starts, waits idle and costs memory."""
    if workers <= jobs:
        return workers
    used = "1 worker (this process)" if jobs == 1 else f"{jobs} workers"
    (warn or warnings.warn)(f"--workers {workers}: at most {jobs} {unit}{'s' * (jobs > 1)} run at a time ({why}); "
                            f"using {used}: more would only start, wait and slow the run")
    return jobs


def robot_task(experiment: Experiment, robot: str | None, operator: Any, workers: int, what: str) -> Task | None:
    """The experiment's walking task on the robot behind ``robot`` (``tcp://HOST:PORT``), each
    rollout confirmed by ``operator`` (:mod:`evopolctl.robot.client.operator`); None without a
    robot (the file's own executor). ``what`` (the file, or the run being resumed) names the
    experiment in a refusal."""
    if robot is None:
        if getattr(experiment.task, "executor", None) == "robot":
            raise BadInput(f"{what}: task.executor = \"robot\": name the robot's bridge with --robot tcp://HOST:PORT")
        return None
    if workers != 1:
        raise BadInput("--robot drives one robot: it takes no --workers")
    if not kind_of(experiment.task.kind).takes_executor:
        raise BadInput(f"--robot runs the walking task only; this experiment's task is {experiment.task.kind!r}")
    from evopolctl.robot.client.adapter import RobotExecutor

    return make_task(experiment, RobotExecutor(robot, sim_params=experiment.task.sim, operator=operator))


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


def _check_workers(experiment: Experiment, workers: int, backend: Backend) -> None:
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
          address: str | None = None, robot: str | None = None, operator: Any = None,
          on_rollout: Callable[[loop.RolloutEvent], None] | None = None, on_start: RunStart | None = None,
          on_end: RunEnd | None = None, warn: Callable[[str], None] | None = None) -> RunInfo:
    """Start a run of ``experiment`` and learn it, as ``evopolctl learn`` does (which calls it).

    Parameters
    ----------
    experiment : path, Experiment or dict
    task : object with the Task protocol, optional
        Learned instead of the experiment's task (see the module's notes on task objects).
    db : path, URL or RolloutStore, optional
        The store (an open one is left open). A SQLite path in a missing folder is refused.
    seed, name : optional
        The run's seed (default: the experiment's) and unique name.
    rollouts : int, optional
        Stop after this many rollouts; the run stays resumable.
    workers, backend, address
        As ``--workers``, ``--backend``, ``--address``; the rollouts do not depend on them.
        More workers than a batch has rollouts are cut to that, with a warning (``warn``).
    robot, operator : optional
        As ``--robot``: the walking task's rollouts run on the robot behind this bridge
        address, each confirmed by ``operator`` (:mod:`evopolctl.robot.client.operator`).
    on_rollout : callable, optional
        Called with a :class:`~evopolctl.loop.RolloutEvent` after each stored rollout.
    on_start, on_end : callable, optional
        Called with the store and the run once it exists, and as it ends (:data:`RunStart`,
        :data:`RunEnd`).

    Returns
    -------
    RunInfo
        The run as stored at the end (``finished``, or ``interrupted`` after ``rollouts``).

    Raises
    ------
    BadInput
        A bad experiment, entry, task object, option or missing extra (nothing is stored), or
        the task's code failed in ``task.max_failures`` rollouts
        (:class:`~evopolctl.tasks.user.TaskFailing`: the run is stored, ``failed``).
    RunAborted
        A rollout was aborted (``RolloutAborted``): the run is resumable.
    """
    exp, source = as_experiment(experiment)
    check_pool_args(workers, backend, address)
    # Built before the run is created: a bad entry or robot address leaves no run behind.
    what = str(experiment) if isinstance(experiment, (str, Path)) else "the experiment"
    built = robot_task(exp, robot, operator, workers, what)
    if built is None:
        exp, built = with_task(exp, task)
    _check_workers(exp, workers, backend)
    batch = exp.learner.batch_size
    workers = fit_workers(workers, batch, "rollout", f"learner.batch_size = {batch}", warn)
    check_before_runs(backend=backend, robot=robot)
    with _opened(db) as store:
        run = loop.start_run(store, exp, seed=seed, name=name, source=source, task=built)
        return _learn(store, run, exp, built, rollouts, workers, backend, address, on_rollout, on_start, on_end)


def _learn(store: RolloutStore, run: RunInfo, experiment: Experiment | None, task: Task, rollouts: int | None,
           workers: int, backend: Backend, address: str | None, on_rollout, on_start: RunStart | None,
           on_end: RunEnd | None) -> RunInfo:
    if on_start is not None:
        on_start(store, run, workers, task)
    with evaluator(run, workers, backend, address) as pool:
        finished = loop.learn(store, run, experiment=experiment, task=task, max_rollouts=rollouts,
                              on_rollout=on_rollout, evaluator=pool)
    if on_end is not None:
        on_end(store, finished)
    return finished


def resume(run: int | str | RunInfo, task: Any | None = None, *, db: StoreLike = None, rollouts: int | None = None,
           workers: int = 1, backend: Backend = Backend.LOCAL, address: str | None = None,
           allow_changed_task: bool = False, robot: str | None = None, operator: Any = None,
           on_rollout: Callable[[loop.RolloutEvent], None] | None = None, on_start: RunStart | None = None,
           on_end: RunEnd | None = None, warn: Callable[[str], None] | None = None) -> RunInfo:
    """Continue ``run`` (id, name or RunInfo) where its last stored rollout left it, as
    ``evopolctl resume`` does (which calls it); ``task`` is the task object of a run started
    with one; the other arguments are :func:`learn`'s. Raises
    :class:`~evopolctl.errors.ResumeRefused` as :func:`resumable_task` says, and for a
    finished run, one of another model, or a changed experiment file."""
    with _opened(db, create=False) as store:
        info = store.get_run(run.run_id if isinstance(run, RunInfo) else run)
        runs.check_resumable(info)
        experiment = runs.experiment_of(info)
        check_pool_args(workers, backend, address)
        built = robot_task(experiment, robot, operator, workers, f"run {info.run_id} ({info.name})") \
            or resumable_task(store, info, task, allow_changed_task=allow_changed_task)
        _check_workers(experiment, workers, backend)
        batch = experiment.learner.batch_size
        workers = fit_workers(workers, batch, "rollout", f"learner.batch_size = {batch}", warn)
        check_before_runs(backend=backend, robot=robot)
        info = store.get_run(info.run_id)  # its config records an allowed change
        return _learn(store, info, None, built, rollouts, workers, backend, address, on_rollout, on_start, on_end)


def compare(experiment: ExperimentLike, task: Any | None = None, *, db: StoreLike = None, seeds: int = 20,
            seed_base: int = 0, variants: tuple[str, ...] = DEFAULT_VARIANTS, sweep_points: int = SWEEP_POINTS,
            group: str | None = None, sweep_params: list[SweptSetting] | None = None, workers: int = 1,
            backend: Backend = Backend.LOCAL, address: str | None = None,
            on_rollout: Callable[[str, int, loop.RolloutEvent | None], None] | None = None,
            on_plan: Callable[[int], None] | None = None) -> dict:
    """Fixed vs evolving (and ``cma``, ``sweep``) over seeds, as ``evopolctl compare`` does
    (which calls it); returns the comparison's summary (:func:`evopolctl.groups.summarize`),
    or with ``sweep_params`` (:func:`evopolctl.comparison.parse_swept_setting`) the study's
    (:func:`evopolctl.study.summarize_study`). With ``workers`` each run is learned by a worker
    process that imports the task itself; ``on_plan(n)`` is told how many rollouts it will run."""
    exp, source = as_experiment(experiment)
    exp, built = with_task(exp, task)
    check_pool_args(workers, backend, address)
    _check_workers(exp, workers, backend)
    check_before_runs(variants=variants, backend=backend)
    with _opened(db) as store:
        return run_comparison(store, exp, seeds=seeds, seed_base=seed_base, source=source, group=group,
                              on_rollout=on_rollout, workers=workers, backend=backend, address=address,
                              variants=tuple(variants), sweep_points=sweep_points, task=built,
                              swept=sweep_params, on_plan=on_plan)


def search_runs(where: str | None = None, *, db: StoreLike = None, sort: str | None = None,
                status: tuple[str, ...] = (), task: str | None = None, group: str | None = None,
                tags: dict[str, str] | None = None, name: str | None = None, since: datetime | None = None,
                as_frame: bool = False) -> list[dict] | Any:
    """The runs ``evopolctl runs list --where WHERE --sort SORT`` lists, as MLflow's
    ``search_runs(filter_string=...)``: a list of dicts (each what ``runs show --json`` gives,
    times as datetimes), or with ``as_frame`` a pandas DataFrame of them (pandas must be installed).

    ``where`` and ``sort`` are the filter language of :mod:`evopolctl.search`
    (``"energy_per_cycle < 19 and sim.spring_stiffness >= 1000"``, ``"headline"``); the other
    filters are ``runs list``'s. A bad filter or an unknown key is BadInput naming it.
    """
    from evopolctl.search import search

    if as_frame:
        try:
            import pandas
        except ImportError:
            raise BadInput("search_runs(as_frame=True) needs pandas: pip install pandas") from None
    with _opened(db, create=False) as store:
        runs = store.runs_with_scores(status=status, task=task, group=group, tags=tags, name=name, since=since)
        docs = search(store, runs, where=where, sort=sort)
    return pandas.DataFrame(docs) if as_frame else docs
