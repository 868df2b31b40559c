"""Workers: run a batch's rollouts, or a comparison's runs, side by side; ONE process writes.

What is learned is set by the experiment file alone (its ``batch_size``); workers only change
where and when rollouts are computed. The process that holds a run (its lease) is the only one
that opens the store: workers get what they need shipped to them and send back results, which
the parent commits, one transaction per rollout with the learner state it produced. So SQLite
sees one writer however many workers there are, no connection ever crosses a process boundary,
and a worker that dies can have written nothing half.

- ``learn --workers N`` (:class:`PoolEvaluator`): the learner stays in the parent; workers
  execute a batch's rollouts, in any order; results are told and stored in index order.
- ``compare --workers N`` (:func:`learn_runs`): each worker learns one run at a time
  (:func:`evopolctl.loop.learning_steps`) and streams its steps to the parent, which commits
  them as they come.

Local workers are started by ``forkserver`` (``spawn`` where there is none): nothing of the
parent is inherited, no SQLite connection in particular. Each watches a pipe whose other end only the parent holds: when
the parent dies, however it dies, the pipe closes and the worker exits (within STOP_GRACE_S). Workers ignore
Ctrl-C; the parent stops them (:meth:`LocalPool.stop`). Backends: ``local`` and ``ray``
(:mod:`evopolctl.ray_backend`, the optional extra ``ray``), behind one small :class:`Pool`
interface.
"""

from __future__ import annotations

import importlib
import multiprocessing
import multiprocessing.connection
import os
import pickle
import signal
import threading
import time
from collections import deque
from dataclasses import dataclass
from enum import Enum
from itertools import count
from typing import Any, Callable, Hashable, Iterator

import numpy as np

from evopolctl.config import Experiment
from evopolctl.errors import BadInput, EvopolError
from evopolctl.kinds import added_kind_modules
from evopolctl.learners.base import Candidate
from evopolctl.loop import (HeldRun, RolloutEvent, RunStopped, StoredProgress, Step, evaluate, evaluate_serially,
                            learner_at, learning_steps, stored_progress)
from evopolctl.policy import SplinePolicy
from evopolctl.pool import Event, Pool
from evopolctl.runs import experiment_of
from evopolctl.store.domain import RunInfo
from evopolctl.store.errors import RolloutIndexConflict
from evopolctl.store.store import RolloutStore
from evopolctl.tasks import Outcome, Task, make_task, rollout_seed

#: Workers are forked from a fresh server process (no SQLite connection, nothing of the
#: parent but what is sent), which has imported evopolctl once; spawned where there is none.
_START_METHOD = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
#: Seconds the workers get, once told to stop, to send the step they are computing.
STOP_GRACE_S = 0.5


class Backend(str, Enum):
    LOCAL = "local"
    RAY = "ray"


class WorkerLost(RunStopped):
    """A worker died (killed, out of memory): every finished rollout is stored, the run is
    left ``interrupted``, and the command stops for ``resume``."""


# ----------------------------------------------------------------------------------------
# What a worker process runs


_TASKS: dict[str, Task] = {}   # per worker process: one task (one compiled model) per task table
_TASK: Task | None = None      # the task a PoolEvaluator's jobs execute


def _task(experiment: Experiment) -> Task:
    key = experiment.task.model_dump_json()
    if key not in _TASKS:
        _TASKS[key] = make_task(experiment)
    return _TASKS[key]


def warm(experiment_doc: dict) -> None:
    """Worker initializer: build the experiment's task before any job needs it."""
    global _TASK
    _TASK = _task(Experiment.model_validate(experiment_doc))


def _evaluate_job(params: np.ndarray, cyclic: bool, seed: int) -> Iterator[tuple[Outcome, float]]:
    yield evaluate(_TASK, tuple(SplinePolicy(row, cyclic) for row in params), seed)


def _learn_job(where: StoredProgress) -> Iterator[Step]:
    """Learn a run from where it stands to its end, one step per rollout; returns whether the
    learner is done."""
    experiment = experiment_of(where.run)
    task = _task(experiment)
    learner = learner_at(where, experiment, task)
    for step in learning_steps(learner, experiment, lambda batch: evaluate_serially(task, batch, where.run.seed), where.next_index):
        yield step.encode()
    return learner.done


def _sendable(exc: BaseException) -> BaseException:
    """``exc`` if it survives pickling (its type then decides the exit code), else its text."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return EvopolError(f"{type(exc).__name__}: {exc}")


def _worker_main(conn, lifeline, initializer: Callable | None, initargs: tuple) -> None:
    """A local worker: run the jobs the parent sends, sending every value back as it comes.

    An idle or stopping worker returns, so multiprocessing's exit runs its finalizers (a
    semaphore that numcodecs' Blosc made is released, not left to the resource tracker's
    "leaked semaphore" warning). Once the parent has closed the lifeline or died, a worker
    busy then ends at once, and any other within :data:`STOP_GRACE_S` (a thread of a task's
    own code cannot hold it)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it stops us
    busy, stopping = threading.Event(), threading.Event()

    def watch() -> None:
        # A message asks us to stop after the step in hand; EOF: the parent closed us (our
        # conn too, so an idle worker's recv ends and it returns) or died.
        try:
            lifeline.recv()
            stopping.set()
            lifeline.recv()
        except (EOFError, OSError):
            pass
        stopping.set()
        if not busy.is_set():
            time.sleep(STOP_GRACE_S)  # the main thread returns meanwhile
        os._exit(0)

    threading.Thread(target=watch, daemon=True, name="lifeline").start()
    failure = None
    if initializer is not None:
        try:
            initializer(*initargs)
        except Exception as exc:
            failure = _sendable(exc)
    def send(kind: str, value: Any) -> bool:
        try:
            conn.send((kind, value))
            return True
        except OSError:  # the parent closed us while we computed
            return False

    while not stopping.is_set():
        try:
            job, args = conn.recv()
        except (EOFError, OSError):
            return
        busy.set()
        try:
            if failure is not None:
                raise failure
            values = job(*args)
            while True:
                try:
                    value = next(values)
                except StopIteration as end:
                    sent = send("done", end.value)
                    break
                if not send("item", value) or stopping.is_set():
                    return
        except Exception as exc:
            sent = send("error", _sendable(exc))
        if not sent:
            return
        busy.clear()


# ----------------------------------------------------------------------------------------
# The local pool (parent side)


@dataclass
class _Worker:
    process: multiprocessing.process.BaseProcess
    conn: multiprocessing.connection.Connection
    lifeline: multiprocessing.connection.Connection
    key: Hashable | None = None


def _how_it_ended(process: multiprocessing.process.BaseProcess) -> str:
    process.join(1.0)
    code = process.exitcode
    if code is None:
        return "stopped answering"
    if code < 0:
        return f"was killed by {signal.Signals(-code).name}"
    return f"exited with code {code}"


class LocalPool:
    """``workers`` processes on this machine (a :class:`Pool`), forked from a fresh server.

    Parameters
    ----------
    workers : int
        Number of processes, started at once (their imports overlap the caller's work).
    initializer, initargs
        Called once in each worker before its first job.
    """

    def __init__(self, workers: int, initializer: Callable | None = None, initargs: tuple = ()):
        ctx = multiprocessing.get_context(_START_METHOD)
        if _START_METHOD == "forkserver":
            ctx.set_forkserver_preload(["evopolctl.workers"])  # imported once, by the server
        self._workers: list[_Worker] = []
        for _ in range(workers):
            here, there = ctx.Pipe()
            watched, lifeline = ctx.Pipe(duplex=False)
            process = ctx.Process(target=_worker_main, args=(there, watched, initializer, initargs), daemon=True,
                                  name="evopolctl-worker")
            process.start()
            there.close()
            watched.close()
            self._workers.append(_Worker(process, here, lifeline))

    def idle(self) -> int:
        return sum(w.key is None for w in self._workers)

    def size(self) -> int:
        return len(self._workers)

    def submit(self, key: Hashable, job: Callable[..., Iterator], *args: Any) -> None:
        worker = next(w for w in self._workers if w.key is None)
        worker.key = key
        worker.conn.send((job, args))

    def next(self) -> Event:
        busy = [w for w in self._workers if w.key is not None]
        if not busy:
            raise RuntimeError("no job is running")
        ready = multiprocessing.connection.wait([w.conn for w in busy] + [w.process.sentinel for w in busy])
        worker = next(w for w in busy if w.conn in ready or w.process.sentinel in ready)
        return self._receive(worker)

    def _receive(self, worker: _Worker) -> Event:
        key = worker.key
        try:
            if not worker.conn.poll():  # its process ended with nothing left to read
                raise EOFError
            kind, value = worker.conn.recv()
        except (EOFError, OSError):  # a half-sent message is lost with its worker
            self._workers.remove(worker)
            worker.conn.close()
            worker.lifeline.close()
            return Event(key, "lost", f"worker {worker.process.pid} {_how_it_ended(worker.process)}")
        if kind != "item":
            worker.key = None
        return Event(key, kind, value)

    def stop(self, grace: float = STOP_GRACE_S) -> Iterator[Event]:
        for w in self._workers:
            try:
                w.lifeline.send("stop")
            except OSError:
                pass
        deadline = time.monotonic() + grace
        while any(w.key is not None for w in self._workers):
            left = deadline - time.monotonic()
            busy = [w for w in self._workers if w.key is not None]
            ready = multiprocessing.connection.wait([w.conn for w in busy] + [w.process.sentinel for w in busy],
                                                    max(left, 0.0))
            if not ready:
                break
            for w in busy:
                if w.conn in ready or w.process.sentinel in ready:
                    event = self._receive(w)
                    if event.kind == "item":
                        yield event
        self.close()

    def close(self) -> None:
        """End every worker now (what they compute is lost)."""
        for w in self._workers:
            w.lifeline.close()  # a busy worker's watcher ends it now
            w.conn.close()  # an idle one's recv ends: it returns
        deadline = time.monotonic() + STOP_GRACE_S
        for w in self._workers:
            w.process.join(max(deadline - time.monotonic(), 0.0))
            if w.process.is_alive():
                w.process.kill()
                w.process.join()
        self._workers = []

    def __enter__(self) -> "LocalPool":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _start_worker(kind_modules: tuple[str, ...], initializer: Callable | None, initargs: tuple) -> None:
    """A pool's initializer in each worker: first the task kinds the parent registered beyond
    the built-in ones (their modules imported), then the pool's own initializer."""
    for module in kind_modules:
        importlib.import_module(module)
    if initializer is not None:
        initializer(*initargs)


def make_pool(workers: int, backend: Backend, address: str | None,
              initializer: Callable | None = None, initargs: tuple = ()) -> Pool:
    """A :class:`Pool` of ``workers`` workers on the chosen backend, which know every task kind
    this process has registered."""
    check_pool_args(workers, backend, address)
    started = (added_kind_modules(), initializer, initargs)
    if backend is Backend.LOCAL:
        return LocalPool(workers, _start_worker, started)
    from evopolctl.ray_backend import RayPool

    return RayPool(workers, address, _start_worker, started)


#: Most workers (local processes or Ray actors) one command starts.
MAX_WORKERS = 256


def check_pool_args(workers: int, backend: Backend, address: str | None) -> None:
    """Refuse worker options that do not go together (BadInput, naming the option)."""
    if not 1 <= workers <= MAX_WORKERS:
        raise BadInput(f"--workers must be from 1 to {MAX_WORKERS}, got {workers}")
    if backend is Backend.LOCAL and address is not None:
        raise BadInput("--address is only for --backend ray")


# ----------------------------------------------------------------------------------------
# The two uses


class PoolEvaluator:
    """Executes batches of candidates on a pool of workers (an ``Evaluator``).

    Results come back in batch order, each as soon as it and those before it are in, so the
    loop stores every finished rollout before it waits for the next. If a worker dies, its
    rollout is executed again by another (its noise depends on its index alone: the same
    rollout), the batch is completed and stored, and the next batch raises
    :class:`WorkerLost`; with no worker left, it is raised at once.
    """

    def __init__(self, experiment: Experiment, workers: int, backend: Backend = Backend.LOCAL,
                 address: str | None = None, *, run_seed: int):
        self.run_seed = run_seed  # seeds each rollout as the serial loop does (rollout_seed)
        self.pool = make_pool(workers, backend, address, warm, (experiment.model_dump(mode="json"),))
        self.lost: WorkerLost | None = None
        self._keys = count()

    def __call__(self, batch: list[Candidate]) -> Iterator[tuple[Outcome, float]]:
        if self.lost is not None:
            raise self.lost
        return self._results(batch)

    def _results(self, batch: list[Candidate]) -> Iterator[tuple[Outcome, float]]:
        todo, position, done = deque(range(len(batch))), {}, {}

        def fill() -> None:
            while todo and self.pool.idle():
                i, key = todo.popleft(), next(self._keys)
                position[key] = i
                self.pool.submit(key, _evaluate_job, batch[i].params, batch[i].policies[0].cyclic,
                                 rollout_seed(self.run_seed, batch[i].index))

        fill()
        for i in range(len(batch)):
            while i not in done:
                event = self.pool.next()
                if event.key not in position:  # the end of an earlier batch's job
                    pass
                elif event.kind == "item":
                    done[position[event.key]] = event.value
                elif event.kind == "error":
                    raise event.value
                elif event.kind == "lost":
                    self.lost = WorkerLost(f"{event.value} during rollout {batch[position[event.key]].index}")
                    if not self.pool.size():
                        raise self.lost
                    todo.appendleft(position[event.key])
                fill()
            yield done.pop(i)

    def close(self) -> None:
        self.pool.close()

    def __enter__(self) -> "PoolEvaluator":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def learn_runs(store: RolloutStore, runs: list[RunInfo], pool: Pool,
               on_rollout: Callable[[RunInfo, RolloutEvent], None] | None = None) -> None:
    """Learn every run on the pool's workers, committing every step here: the only writer.

    A run's lease is taken when it is handed to a worker, and given back when its worker is
    done with it. When anything stops one run (Ctrl-C, a lost worker, an aborted rollout, an
    error), every worker is stopped; the steps they finish within :data:`STOP_GRACE_S` are
    stored, every run still held is left ``interrupted``, and the exception propagates.
    """
    queue, held = deque(runs), {}

    def hand_out() -> None:
        while queue and pool.idle():
            run = queue.popleft()
            held[run.run_id] = HeldRun(store, run)
            pool.submit(run.run_id, _learn_job, stored_progress(store, run))

    def take(event: Event) -> None:
        run = held[event.key]
        try:
            if event.kind == "item":
                run.commit(event.value, None if on_rollout is None else (lambda ev: on_rollout(run.run, ev)))
                return
            if event.kind == "error":
                raise event.value
            if event.kind == "lost":
                raise WorkerLost(f"{event.value} while learning run {event.key} ({run.run.name})")
            run.done = event.value
        except BaseException as exc:
            del held[event.key]
            run.release(exc)
            raise
        del held[event.key]
        run.release()

    try:
        hand_out()
        while held:
            take(pool.next())
            hand_out()
    except BaseException:
        # Store what the others finish while they stop; leave every run still held resumable.
        others = RunStopped("stopped with the other runs of its pool")
        gapped: set[Hashable] = set()
        try:
            for event in pool.stop(STOP_GRACE_S):
                if event.key not in held or event.key in gapped:
                    continue
                try:
                    held[event.key].commit(event.value)
                except RolloutIndexConflict:
                    # Ctrl-C fell between receiving a step of this run and storing it: its later
                    # steps cannot follow the lost one; the run resumes after its last stored rollout
                    gapped.add(event.key)
        except (RunStopped, KeyboardInterrupt):
            pass  # a second fault or Ctrl-C: keep what is stored, stop at once
        finally:
            for run in held.values():
                run.release(others)
        raise
