"""The speed table of issues 13 and 24, each row against its baseline measured in the same process.

    python benchmarks/bench_speed.py [--quick] [--rollouts N] [--repeat R]

0. ``plan``: ``plan_gait`` of runs/walking-sim.toml (the constant nominal height), median of
   20, against one bare ``mujoco.rollout`` of the same walk (below), interleaved; and the same
   plan with numpy computing the legs' IK and CoM instead of the compiled ``gait/_leg_com.c``.
1. ``rollout``: one walking rollout of runs/walking-sim.toml (``MujocoExecutor.run`` of the
   constant nominal height: feed-forward, physics, measurement) against one
   ``mujoco.rollout.rollout`` call of the same model, initial state and controls; interleaved,
   ``R`` times each; ``rollout_coman``, the same under ``controller = "coman"`` (the closed
   loop in MuJoCo's control callback, compiled; its stabilizer at 200 Hz) against the same bare rollout.
2. ``learn``: ``evopolctl.loop.learn`` of runs/walking-sim.toml, its first ``N`` rollouts
   (all 180 with ``--rollouts 180``) into a fresh SQLite store, against ``N`` bare rollouts
   (``mujoco.rollout`` of the nominal controls); the loop's time is split into planning,
   execution, judging (traces kept), ``store.record`` and the rest (learner, progress); and
   the store's size: the SQLite file (and its WAL) per rollout, times 180 for a whole run,
   against the traces' own bytes.
3. ``store``: ``RolloutStore.record`` of 26 knots + 6 x 16 000 random float64 traces + a
   PoWER-sized learner state, against one Optuna trial (RDBStorage on a SQLite file, 26
   ``suggest_float``, ``tell``; RandomSampler, so the trial is storage-bound). Optuna comes
   from the ``bench`` extra: ``pip install -e '.[bench]'``. Blocks of each alternate, ``R``
   rounds; on disk, then again with both databases in RAM (/dev/shm), where neither pays for
   fsync (Optuna's storage commits once per parameter).

The machine is shared and noisy: every figure is a median and a mean over repeats, and each
ratio divides by a baseline timed in the same process, interleaved with it. Figures are printed
and merged into benchmarks/results.json under "speed" (with the aims of the issue).
"""

from __future__ import annotations

import argparse
import os
import sqlite3
import tempfile
import time
from pathlib import Path
from unittest import mock

import mujoco
import numpy as np
from mujoco import rollout

from bench_learning import merge_results
from bench_store import Filler, make_traces

from evopolctl.config import load_experiment
from evopolctl.gait import body
from evopolctl.loop import learn, start_run
from evopolctl.policy import SplinePolicy
from evopolctl.sim.executor import _on_sim_grid, drive_controls, initial_state
from evopolctl.sim.feedforward import inverse_dynamics
from evopolctl.sim.params import Controller
from evopolctl.store import RolloutStore
from evopolctl.tasks.walking import WalkingTask

RUNS = Path(__file__).resolve().parents[1] / "runs"
WALKING = RUNS / "walking-sim.toml"
#: A RAM-backed folder for the store row without the disk (skipped where there is none).
RAM_DISK = "/dev/shm"
#: The issues' aims: at most these ratios (store_mean: at least); planning in ms, the store's
#: size in MB per 180-rollout walking run.
AIMS = {"plan_ms": 20.0, "rollout": 1.3, "rollout_coman": 1.5, "learn": 1.6, "store_mean": 50.0, "store_mb_per_180": 12.0}
#: Plans timed for the ``plan`` row, and bare rollouts interleaved with them.
PLANS, PLAN_BASELINES = 20, 5


def stats(seconds) -> dict:
    s = np.asarray(seconds, dtype=float)
    return {"median_s": float(np.median(s)), "mean_s": float(s.mean()), "min_s": float(s.min()), "count": int(s.size)}


class Bare:
    """``mujoco.rollout`` of the nominal gait's controls from its initial state: the physics alone."""

    def __init__(self, task: WalkingTask):
        ex = task.executor
        self.cm, p = ex.model, ex.params
        self.pattern = task.plan(SplinePolicy(task.initial(4)[0], cyclic=True))
        plan = _on_sim_grid(self.pattern, self.cm.timestep)
        ref = inverse_dynamics(self.cm, plan.waist, plan.joints, plan.contact, plan.zmp, self.cm.timestep)
        self.ctrl = drive_controls(self.cm, ref, p)[None]
        self.state0 = initial_state(self.cm, ref.qpos[0])[None]
        self.data = mujoco.MjData(self.cm.model)

    def run(self) -> tuple[float, float]:
        """Wall and CPU seconds of one bare rollout."""
        return timed(rollout.rollout, self.cm.model, self.data, self.state0, self.ctrl)


def timed(f, *args) -> tuple[float, float]:
    """Wall and process CPU seconds (all threads) of ``f(*args)``."""
    wall, cpu = time.perf_counter(), time.process_time()
    f(*args)
    return time.perf_counter() - wall, time.process_time() - cpu


def bench_plan(task: WalkingTask, bare: Bare) -> dict:
    policy = SplinePolicy(task.initial(4)[0], cyclic=True)
    task.plan(policy)  # warm-up: imports, and the plan's policy-independent part (cached)
    plans, numpy_plans, base = [], [], []
    for i in range(PLANS):
        plans.append(timed(task.plan, policy))
        with mock.patch.object(body, "_native", lambda: None):  # the same plan with numpy's IK and CoM
            numpy_plans.append(timed(task.plan, policy))
        if i % (PLANS // PLAN_BASELINES) == 0:
            base.append(bare.run())
    (wall, cpu), (numpy_wall, numpy_cpu), (bare_wall, _) = zip(*plans), zip(*numpy_plans), zip(*base)
    doc = {"plan_gait": stats(wall), "plan_gait_cpu": stats(cpu), "plan_gait_numpy": stats(numpy_wall),
           "plan_gait_numpy_cpu": stats(numpy_cpu), "mujoco_rollout": stats(bare_wall), "compiled": body._native() is not None}
    doc["ratio_median"] = doc["plan_gait"]["median_s"] / doc["mujoco_rollout"]["median_s"]
    doc["numpy_over_compiled"] = doc["plan_gait_numpy"]["median_s"] / doc["plan_gait"]["median_s"]
    return doc


def bench_rollout(task: WalkingTask, bare: Bare, repeat: int) -> dict:
    ours, base = [], []
    task.executor.run(bare.pattern)  # warm-up
    for _ in range(repeat):
        ours.append(timed(task.executor.run, bare.pattern))
        base.append(bare.run())
    (wall, cpu), (bare_wall, bare_cpu) = zip(*ours), zip(*base)
    doc = {"steps": int(bare.ctrl.shape[1]), "executor_run": stats(wall), "mujoco_rollout": stats(bare_wall),
           "executor_run_cpu": stats(cpu), "mujoco_rollout_cpu": stats(bare_cpu)}
    for key, a, b in (("", "executor_run", "mujoco_rollout"), ("cpu_", "executor_run_cpu", "mujoco_rollout_cpu")):
        doc[f"{key}ratio_median"] = doc[a]["median_s"] / doc[b]["median_s"]
        doc[f"{key}ratio_mean"] = doc[a]["mean_s"] / doc[b]["mean_s"]
    return doc


class _Timed:
    """Sums the wall time of the calls of one method of one object (replaced on the instance)."""

    def __init__(self, obj, name: str):
        self.total, self.calls = 0.0, 0
        inner = getattr(obj, name)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.total += time.perf_counter() - t0
                self.calls += 1

        setattr(obj, name, timed)


def bench_learn(n_rollouts: int, folder: Path) -> dict:
    experiment = load_experiment(WALKING)
    task = WalkingTask(experiment.task)
    parts = {name: _Timed(task, name) for name in ("plan", "judge")}
    parts["execute"] = _Timed(task.executor, "run")
    db = folder / "learn.db"
    with RolloutStore(str(db)) as store:
        parts["record"] = _Timed(store, "write")  # the loop commits each rollout with store.write
        run = start_run(store, experiment)
        loop_s, loop_cpu = timed(learn_with_progress, store, run, experiment, task, n_rollouts)
        assert store.get_run(run.run_id).n_rollouts == n_rollouts
        trace_bytes = sum(a.nbytes for a in store.traces(run.run_id, 0).values())
    size = store_size(db, n_rollouts, trace_bytes)
    bare = Bare(task)
    bare_wall, bare_cpu = zip(*(bare.run() for _ in range(n_rollouts)))
    split = {name: p.total for name, p in parts.items()}
    split["rest"] = loop_s - sum(split.values())
    doc = {"rollouts": n_rollouts, "loop_s": loop_s, "loop_cpu_s": loop_cpu, "bare_rollouts_s": float(sum(bare_wall)),
           "bare_rollouts_cpu_s": float(sum(bare_cpu)), "bare_rollout": stats(bare_wall), "split_s": split,
           "per_rollout_ms": {name: 1e3 * v / n_rollouts for name, v in split.items()}, "store": size}
    doc["ratio"] = loop_s / doc["bare_rollouts_s"]
    doc["cpu_ratio"] = loop_cpu / doc["bare_rollouts_cpu_s"]
    return doc


def store_size(db: Path, n_rollouts: int, trace_bytes: int) -> dict:
    """The store's bytes per rollout: the database file and its WAL, and the traces' blobs
    (``trace_bytes``: one rollout's traces as arrays, for the ratio)."""
    with sqlite3.connect(db) as c:
        blobs = c.execute("SELECT sum(length(data)) FROM traces").fetchone()[0]
    files = sum(p.stat().st_size for p in db.parent.glob(db.name + "*"))
    return {"file_bytes_per_rollout": files / n_rollouts, "trace_blob_bytes_per_rollout": blobs / n_rollouts,
            "trace_array_bytes_per_rollout": trace_bytes, "mb_per_180_rollouts": 180 * files / n_rollouts / 1e6,
            "compression": trace_bytes * n_rollouts / blobs}


def learn_with_progress(store, run, experiment, task, n_rollouts):
    """The loop as `evopolctl learn` runs it: a progress callback after each stored rollout."""
    return learn(store, run, experiment=experiment, task=task, max_rollouts=n_rollouts, on_rollout=lambda event: None)


def optuna_trials(folder: Path, count: int, study=None) -> tuple[list[float], object]:
    """Wall times of ``count`` trials (26 floats each) of one study on a SQLite file."""
    import optuna

    if study is None:
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        storage = optuna.storages.RDBStorage(f"sqlite:///{folder / 'optuna.db'}")
        study = optuna.create_study(storage=storage, sampler=optuna.samplers.RandomSampler(seed=0))
    walls = []
    for _ in range(count):
        t0 = time.perf_counter()
        trial = study.ask()
        x = [trial.suggest_float(f"x{j}", 0.0, 1.0) for j in range(26)]
        study.tell(trial, float(np.sum(np.square(x))))
        walls.append(time.perf_counter() - t0)
    return walls, study


def bench_store(folder: Path, rounds: int, records: int, trials: int) -> dict:
    import optuna

    rng = np.random.default_rng(1)
    traces = make_traces("random", rng)
    ours, theirs = [], []
    with RolloutStore(str(folder / "store.db")) as store:
        filler = Filler(store, rng)
        for _ in range(20):
            filler.record(traces)  # warm-up
        _, study = optuna_trials(folder, 5)
        for _ in range(rounds):
            ours += [filler.record(traces)[0] for _ in range(records)]
            theirs += optuna_trials(folder, trials, study)[0]
    doc = {"optuna_version": optuna.__version__, "record": stats(ours), "optuna_trial": stats(theirs),
           "rounds": rounds}
    doc["ratio_mean"] = doc["optuna_trial"]["mean_s"] / doc["record"]["mean_s"]
    doc["ratio_median"] = doc["optuna_trial"]["median_s"] / doc["record"]["median_s"]
    return doc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats and rollouts")
    ap.add_argument("--rollouts", type=int, default=None, help="rollouts of the learning run (default 60; 12 quick)")
    ap.add_argument("--repeat", type=int, default=None, help="repeats of the rollout and store rows (default 9; 3 quick)")
    args = ap.parse_args()
    repeat = args.repeat or (3 if args.quick else 9)
    n_rollouts = args.rollouts or (12 if args.quick else 60)
    out: dict = {"cpus": os.cpu_count(), "load_average_1min_start": os.getloadavg()[0], "aims": AIMS}
    experiment = load_experiment(WALKING)
    task = WalkingTask(experiment.task)
    bare = Bare(task)
    out["plan"] = r = bench_plan(task, bare)
    print(f"plan: plan_gait {1e3 * r['plan_gait']['median_s']:.1f} ms median of {PLANS} (CPU "
          f"{1e3 * r['plan_gait_cpu']['median_s']:.1f} ms; aim <= {AIMS['plan_ms']:g} ms), "
          f"{r['ratio_median']:.3f}x a bare rollout ({1e3 * r['mujoco_rollout']['median_s']:.0f} ms); with numpy's IK and "
          f"CoM instead of gait/_leg_com.c {1e3 * r['plan_gait_numpy']['median_s']:.1f} ms ({r['numpy_over_compiled']:.2f}x)")
    coman = WalkingTask(experiment.task.model_copy(update={
        "sim": experiment.task.sim.model_copy(update={"controller": Controller.COMAN})}))
    for key, t in (("rollout", task), ("rollout_coman", coman)):
        out[key] = r = bench_rollout(t, bare, repeat)
        print(f"{key} (controller = {t.executor.params.controller.value}): executor "
              f"{1e3 * r['executor_run']['median_s']:.0f} ms (mean {1e3 * r['executor_run']['mean_s']:.0f}), "
              f"mujoco.rollout {1e3 * r['mujoco_rollout']['median_s']:.0f} ms (mean {1e3 * r['mujoco_rollout']['mean_s']:.0f}): "
              f"{r['ratio_median']:.2f}x on medians, {r['ratio_mean']:.2f}x on means (aim <= {AIMS[key]}x); "
              f"CPU {r['cpu_ratio_median']:.2f}x")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        out["learn"] = r = bench_learn(n_rollouts, folder)
        per = ", ".join(f"{k} {v:.1f}" for k, v in r["per_rollout_ms"].items())
        print(f"learn walking-sim, {n_rollouts} rollouts: {r['loop_s']:.1f} s, {n_rollouts} bare rollouts "
              f"{r['bare_rollouts_s']:.1f} s: {r['ratio']:.2f}x (aim <= {AIMS['learn']}x), CPU {r['cpu_ratio']:.2f}x; "
              f"per rollout, ms: {per}")
        size = r["store"]
        print(f"store of the learning run: {size['file_bytes_per_rollout'] / 1e3:.1f} kB a rollout, "
              f"{size['mb_per_180_rollouts']:.1f} MB per 180 rollouts (aim <= {AIMS['store_mb_per_180']:g} MB); "
              f"traces {size['trace_array_bytes_per_rollout'] / 1e3:.1f} kB as arrays, "
              f"{size['trace_blob_bytes_per_rollout'] / 1e3:.1f} kB stored ({size['compression']:.2f}x)")
        out["store"] = bench_store(folder, repeat, records=50, trials=10)
    # Optuna's SQLite storage commits (and fsyncs) once per parameter: on a disk its trial is
    # mostly fsync latency. In RAM both pay their CPU only.
    out["store_in_ram"] = None
    if Path(RAM_DISK).is_dir():
        with tempfile.TemporaryDirectory(dir=RAM_DISK) as tmp:
            out["store_in_ram"] = bench_store(Path(tmp), repeat, records=50, trials=10)
    for key, where in (("store", "on disk"), ("store_in_ram", f"in RAM ({RAM_DISK})")):
        if (r := out[key]) is not None:
            print(f"store {where}: record {1e3 * r['record']['mean_s']:.2f} ms mean (median "
                  f"{1e3 * r['record']['median_s']:.2f}), Optuna {r['optuna_version']} trial "
                  f"{1e3 * r['optuna_trial']['mean_s']:.1f} ms mean (median {1e3 * r['optuna_trial']['median_s']:.1f}): "
                  f"{r['ratio_mean']:.1f}x on means, {r['ratio_median']:.1f}x on medians "
                  f"(aim >= {AIMS['store_mean']}x on the mean)")
    out["load_average_1min_end"] = os.getloadavg()[0]
    merge_results("speed", out)


if __name__ == "__main__":
    main()
