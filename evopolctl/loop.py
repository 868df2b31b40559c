"""The learning loop: joins a learner, a task and the store, one transaction per rollout.

This is the only module that knows all three, and the only loop: ``learn``, ``resume`` and
every run of a comparison (PoWER, fixed or evolving, and the CMA-ES and sweep baselines) go
through :func:`learn`. Each rollout is executed, told to the learner, the schedule may grow
the policy, and then the rollout, the learner state it produced and any re-parametrizations
are written in ONE transaction. A process killed at any instant therefore resumes from the
last committed rollout to exactly the run an uninterrupted process makes.

While it learns a run, the process holds the run's lease in the store and renews it from a
heartbeat thread, so a second process is refused up front and a killed one never blocks a
later resume (:meth:`~evopolctl.store.store.RolloutStore.acquire_lease`).

The jobs around the loop are elsewhere: the learner of each variant in
:mod:`evopolctl.learners.factory`, a stored run's document, versions and overrides in
:mod:`evopolctl.runs`, the stop signals held during a commit in :mod:`evopolctl.signals`.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator, Mapping

import numpy as np

from evopolctl.config import Experiment
from evopolctl.errors import ConfigError, EvopolError, ResumeRefused, RolloutAborted, RunNotFound, StoreError
from evopolctl.kinds import kind_of
from evopolctl.learners.base import Candidate, Capability, Learner
from evopolctl.learners.factory import SWEEP_POINTS, learner_class, make_learner
from evopolctl.learners.schedules import next_resolution
from evopolctl.policy import SplinePolicy
from evopolctl.runs import experiment_of, run_config
from evopolctl.signals import signals_deferred
from evopolctl.store.domain import Lease, Reparametrization, Rollout, RolloutRecord, RunInfo, RunStatus
from evopolctl.store.errors import LeaseLost, RunDeleted
from evopolctl.store.store import EncodedRollout, RolloutStore, encode_rollout, lease_ttl
from evopolctl.tasks import Outcome, RolloutStatus, SeededTask, Task, make_task, rollout_seed
from evopolctl.tasks.user import failure_budget


class RunStopped(EvopolError):
    """The run stopped before its end for a reason that is not its own: it is left
    ``interrupted``, every finished rollout stored, for ``evopolctl resume``."""


class RunAborted(RunStopped):
    """A rollout was cut short by a fault: it is stored as aborted, the learner was not told,
    and the run stops, resumable (``evopolctl resume`` asks for the same rollout again)."""

    def __init__(self, run_id: int, index: int, reason: str):
        super().__init__(f"rollout {index} of run {run_id} was aborted: {reason}")
        self.run_id, self.index, self.reason = run_id, index, reason


@dataclass(frozen=True)
class RolloutEvent:
    """Passed to the progress callback after each stored rollout."""

    index: int
    n_iter: int
    reward: float
    best_reward: float
    resolution: int


@dataclass(frozen=True)
class StoredProgress:
    """Where a run stands in the store: all a learner is rebuilt from (:func:`learner_at`),
    read by the process that holds the run and shipped to whichever worker learns it, so
    workers never open the store."""

    run: RunInfo
    next_index: int                  # the store's next rollout index (ahead of the learner's after aborts)
    state: dict | None               # the latest stored learner state (None: a fresh run)
    told: tuple[Rollout, ...] = ()   # a learner that replays: the stored told rollouts


def stored_progress(store: RolloutStore, run: RunInfo) -> StoredProgress:
    """What :func:`learner_at` needs of ``run``, read from the store."""
    n_rollouts = store.get_run(run.run_id).n_rollouts
    state = store.latest_state(run.run_id)
    if learner_class(run.config.get("variant")).capabilities & Capability.RESTORES:
        return StoredProgress(run, n_rollouts, state)
    return StoredProgress(run, n_rollouts, state, tuple(store.rollouts(run.run_id, told=True)))


def learner_at(where: StoredProgress, experiment: Experiment, task: Task) -> Learner:
    """The learner of a run where its last stored rollout left it.

    A learner that restores (:attr:`~evopolctl.learners.base.Capability.RESTORES`: PoWER) is
    rebuilt from its stored state. Any other resumes by replay: a new learner with the run's
    seed is asked again and told each stored reward, which must ask for the stored policies,
    bit for bit, under the same third-party optimizer as the stored state names (else
    :class:`ResumeRefused`).
    """
    run = where.run
    variant = run.config.get("variant")
    learner = make_learner(variant, experiment, task, run.seed, run.config.get("sweep_points") or SWEEP_POINTS)
    if learner.capabilities & Capability.RESTORES:
        return type(learner).from_state(where.state) if where.state else learner
    stored_with = (where.state or {}).get("replays")
    if where.told and stored_with is not None and stored_with != learner.replays:
        raise ResumeRefused(f"run {run.run_id} ({run.name}): its {variant} rollouts were made by {stored_with}; this "
                            f"environment has {learner.replays}, whose replay may ask for other policies; install "
                            f"{stored_with.replace(' ', '==')} to resume it")
    for stored in where.told:
        (candidate,) = learner.ask_batch()
        if not np.array_equal(_stored_knots(candidate.params), stored.knots):
            raise ResumeRefused(f"run {run.run_id} ({run.name}): replaying its {variant} learner asked for other "
                                f"policies than the stored rollout {stored.index}; it cannot be resumed exactly")
        learner.tell(candidate, stored.reward, stored.index)
    return learner


def check_knots(experiment: Experiment, task: Task) -> None:
    """Refuse a schedule that starts with fewer knots than ``task``'s policy takes (a cyclic
    policy of a python task needs 3: only its built task says it is cyclic).

    Raises
    ------
    ConfigError
        Naming the schedule's field, before any run exists.
    """
    message = experiment.knots_problem(bool(task.cyclic))
    if message is not None:
        raise ConfigError(message)


def planned_rollouts(run: RunInfo, task: Task) -> int:
    """The told rollouts ``run`` has once finished: its learner's budget; a sweep's constants
    (its points, and the initial policy's constant first when it is not one of them)."""
    experiment = experiment_of(run)
    if run.config.get("variant") == "sweep":
        sweep = make_learner("sweep", experiment, task, run.seed, run.config.get("sweep_points") or SWEEP_POINTS)
        return sweep.n_rollouts
    return experiment.learner.n_rollouts


def start_run(store: RolloutStore, experiment: Experiment, *, seed: int | None = None, name: str | None = None,
              source: str | None = None, group: str | None = None, variant: str | None = None,
              sweep_points: int | None = None, task: Task | None = None,
              overrides: Mapping[str, Any] | None = None, study: str | None = None) -> RunInfo:
    """Create a run in the store, ``pending`` (nothing is executed yet); ``task``, when built
    already, is the one the run learns (the source of a task of other code is stored).
    ``experiment`` has its ``overrides`` applied already (:func:`with_overrides`). Without
    ``name`` the run is named after the experiment (its ``name``, else its task) and its id."""
    seed = experiment.seed if seed is None else seed
    if task is not None:
        check_knots(experiment, task)
    config = run_config(experiment, source=source, group=group, variant=variant, sweep_points=sweep_points, task=task,
                        overrides=overrides, study=study)
    return store.create_run(name=name, task=experiment.task.kind, config=config,
                            config_hash=experiment.config_hash(), seed=seed, name_prefix=experiment.name)


def _stored_knots(params: np.ndarray) -> np.ndarray:
    """Policy values (D, K) as the store keeps them: (K,) for one spline, else (D, K)."""
    return params[0] if params.shape[0] == 1 else params


def _record(experiment: Experiment, candidate: Candidate, outcome: Outcome, duration: float,
            stored_as: int | None = None) -> RolloutRecord:
    metrics = dict(outcome.metrics)
    # an aborted rollout was not measured to its end: its energy column stays empty
    energy = None if outcome.status is RolloutStatus.ABORTED else kind_of(experiment.task.kind).energy_of(metrics)
    metrics["n_clipped"] = candidate.n_clipped
    index = candidate.index if stored_as is None else stored_as
    if index != candidate.index:
        metrics["learner_index"] = candidate.index
    return RolloutRecord(
        index=index, iteration=candidate.iteration, resolution=candidate.resolution,
        knots=_stored_knots(candidate.params),
        reward=math.nan if outcome.reward is None else outcome.reward, status=outcome.status, reason=outcome.reason,
        energy=energy, executor=outcome.executor, duration_s=duration, metrics=metrics,
        traces=outcome.traces, noiseless=candidate.noiseless)


def tell_and_grow(learner: Learner, experiment: Experiment, candidate: Candidate, outcome: Outcome,
                  duration: float, stored_as: int | None = None) -> tuple[RolloutRecord, list[Reparametrization]]:
    """Tell one executed rollout and, when that completed an iteration of a learner that grows
    (:attr:`~evopolctl.learners.base.Capability.GROWS`), apply the schedule (the baselines
    learn at one resolution).

    ``stored_as`` is the rollout's index in the store (default: the candidate's). Returns
    what the store records with the learner's new state.
    """
    regrown = []
    if learner.tell(candidate, outcome.reward, stored_as) and learner.capabilities & Capability.GROWS:
        target = next_resolution(experiment.schedule, learner.progress())
        regrown = [
            Reparametrization(rollout_index=g.rollout_index, resolution=g.resolution,
                              knots=_stored_knots(g.params),
                              error=g.error, iteration=learner.iterations_done)
            for g in learner.grow(target)
        ]
    return _record(experiment, candidate, outcome, duration, stored_as), regrown


def evaluate(task: Task, policies: tuple[SplinePolicy, ...], seed: int | None = None) -> tuple[Outcome, float]:
    """Execute one rollout; (outcome, seconds). A rollout cut short by a fault
    (:class:`RolloutAborted`) comes back as an outcome with status ``aborted``, no reward.
    Every outcome names the executor that ran it. A :class:`SeededTask` gets ``seed``, the
    rollout's :func:`~evopolctl.tasks.rollout_seed`."""
    t0 = time.perf_counter()
    try:
        outcome = task.evaluate_seeded(policies, seed) if isinstance(task, SeededTask) else task.evaluate(policies)
    except RolloutAborted as exc:
        outcome = Outcome(status=RolloutStatus.ABORTED, reason=exc.reason, metrics=exc.metrics, traces=exc.traces)
    if not outcome.executor:
        outcome = dataclasses.replace(outcome, executor=task.executor_name)
    return outcome, time.perf_counter() - t0


def evaluate_serially(task: Task, candidates: list[Candidate], run_seed: int) -> Iterator[tuple[Outcome, float]]:
    """Execute candidates one after another in this process, each only when its result is
    asked for; (outcome, seconds) each. Lazy, so that the loop stores every rollout before the
    next one runs, and runs none after a fault."""
    return (evaluate(task, c.policies, rollout_seed(run_seed, c.index)) for c in candidates)


#: Runs a batch of candidates (in any order, on any workers) and returns their results in order.
Evaluator = Callable[[list[Candidate]], Iterable[tuple[Outcome, float]]]


class _Heartbeat:
    """Renews a lease from a daemon thread every quarter of the TTL, until :meth:`stop`."""

    def __init__(self, store: RolloutStore, lease: Lease):
        self.lost: LeaseLost | None = None
        self._store, self._lease, self._stop = store, lease, threading.Event()
        self._thread = threading.Thread(target=self._beat, args=(lease_ttl() / 4,), daemon=True,
                                        name=f"lease-run-{lease.run_id}")
        self._thread.start()

    def _beat(self, interval: float) -> None:
        while not self._stop.wait(interval):
            try:
                self._store.renew_lease(self._lease)
            except LeaseLost as exc:
                self.lost = exc
                return
            except StoreError:  # a busy or unreachable store: the next beat tries again
                continue

    def check(self) -> None:
        """Raise :class:`LeaseLost` if another process has taken the run over."""
        if self.lost is not None:
            raise self.lost

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


@dataclass(frozen=True)
class Step:
    """One learned rollout, ready for the store: the rollout, the learner state it produced and
    any re-parametrizations (ONE transaction), and the progress event (None: an aborted
    rollout, stored but not told)."""

    record: RolloutRecord
    state: dict
    reparams: list[Reparametrization]
    event: RolloutEvent | None
    encoded: EncodedRollout | None = None  # what the store writes, if encoded already

    def encode(self) -> Step:
        """This step with what the store writes encoded here (in a worker: the one writer then
        only writes), its traces kept in encoded form only."""
        return dataclasses.replace(self, encoded=encode_rollout(self.record, self.state, self.reparams),
                                   record=dataclasses.replace(self.record, traces={}))


def learning_steps(learner: Learner, experiment: Experiment, evaluate_batch: Evaluator, next_index: int,
                   max_rollouts: int | None = None) -> Iterator[Step]:
    """Ask, execute, tell and grow until the learner is done (or ``max_rollouts`` are made):
    one :class:`Step` per rollout, in index order, each yielded before the next result is
    asked of ``evaluate_batch``. Stops after an aborted rollout (its step has no event).

    ``next_index`` is the store index of the first rollout to make. Touches no store: the
    steps may be made in a worker and committed by the process that holds the run.
    """
    done_now = 0
    while not learner.done and (max_rollouts is None or done_now < max_rollouts):
        batch = learner.ask_batch()
        if max_rollouts is not None:
            batch = batch[: max_rollouts - done_now]
        for candidate, (outcome, duration) in zip(batch, evaluate_batch(batch)):
            if outcome.status is RolloutStatus.ABORTED:
                yield Step(_record(experiment, candidate, outcome, duration, next_index), learner.state(), [], None)
                return
            record, reparams = tell_and_grow(learner, experiment, candidate, outcome, duration, next_index)
            yield Step(record, learner.state(), reparams, RolloutEvent(
                record.index, learner.n_rollouts, record.reward, learner.best.reward, learner.resolution))
            next_index += 1
            done_now += 1


class HeldRun:
    """A run this process learns: its lease, renewed by a heartbeat thread while held, the
    commit of each :class:`Step`, and the status the run is left in when released.

    As a context manager: on a clean exit the run is ``finished`` if :attr:`done` was set,
    else ``interrupted``; after Ctrl-C or a :class:`RunStopped` (an aborted rollout, a lost
    worker) ``interrupted``, with every committed rollout kept; after any other error
    ``failed``.

    Raises
    ------
    RunLeased
        Another live process is learning the run (nothing was changed).
    """

    def __init__(self, store: RolloutStore, run: RunInfo):
        self.run, self.done = run, False
        # a python task's run stops at task.max_failures rollouts that failed in its code; read
        # before the lease is taken, so that a run this fails on is not left held
        self._failures = failure_budget(experiment_of(run).task, lambda: store.rollouts(run.run_id, told=True))
        self._store, self._lease = store, store.acquire_lease(run.run_id)
        self._heartbeat = _Heartbeat(store, self._lease)

    def commit(self, step: Step, on_rollout: Callable[[RolloutEvent], None] | None = None) -> None:
        """Store one step in one transaction (Ctrl-C held until it is committed).

        Raises
        ------
        LeaseLost
            Another process has taken the run over (nothing stored).
        RunAborted
            The step is an aborted rollout (stored, not told): the run stops, resumable.
        TaskFailing
            The step was the ``task.max_failures``-th rollout that failed in a python task's
            code (stored): the run stops.
        """
        self._heartbeat.check()
        try:
            with signals_deferred():
                self._store.write(self.run.run_id, step.encoded or encode_rollout(step.record, step.state, step.reparams))
        except RunNotFound:  # it existed when this process took it: another command deleted it
            raise RunDeleted(self.run.run_id) from None
        if step.event is None:
            raise RunAborted(self.run.run_id, step.record.index, step.record.reason or "aborted")
        self._failures.add(self.run.run_id, step.record)
        if on_rollout is not None:
            on_rollout(step.event)

    def release(self, error: BaseException | None = None) -> None:
        """Give the lease back, leaving the run as ``error`` (None: none) says (see the class)."""
        if error is None:
            status = RunStatus.FINISHED if self.done else RunStatus.INTERRUPTED
        elif isinstance(error, (KeyboardInterrupt, RunStopped)):
            status = RunStatus.INTERRUPTED
        else:
            status = RunStatus.FAILED
        self._heartbeat.stop()
        self._store.release_lease(self._lease, status)

    def __enter__(self) -> "HeldRun":
        return self

    def __exit__(self, kind: type | None, error: BaseException | None, tb: object) -> None:
        self.release(error)


def learn(store: RolloutStore, run: RunInfo, *, experiment: Experiment | None = None, task: Task | None = None,
          max_rollouts: int | None = None, on_rollout: Callable[[RolloutEvent], None] | None = None,
          evaluator: Evaluator | None = None) -> RunInfo:
    """Run (or continue) ``run`` until it is complete or ``max_rollouts`` more are stored.

    Each iteration's rollouts are executed by ``evaluator`` (default: one after another in this
    process), then told and stored one by one in index order, so what is learned does not
    depend on how many workers ran them. The run is held (its lease) for the whole call. A run
    interrupted by Ctrl-C, or stopped by an aborted rollout or a lost worker, is left
    ``interrupted`` with every finished rollout stored, and the exception propagates; any
    other failure leaves it ``failed``.

    Raises
    ------
    RunLeased
        Another live process is learning the run (nothing was changed).
    RunAborted
        A rollout was aborted by a fault (stored, not told).
    TaskFailing
        The task's code failed in ``task.max_failures`` rollouts (all stored; the run is ``failed``).
    """
    experiment = experiment or experiment_of(run)
    task = task or make_task(experiment)
    evaluate_batch = evaluator or (lambda batch: evaluate_serially(task, batch, run.seed))
    with HeldRun(store, run) as held:
        where = stored_progress(store, run)
        learner = learner_at(where, experiment, task)
        for step in learning_steps(learner, experiment, evaluate_batch, where.next_index, max_rollouts):
            held.commit(step, on_rollout)
        held.done = learner.done
    return store.get_run(run.run_id)
