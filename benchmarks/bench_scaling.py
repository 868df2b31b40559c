"""Scaling: comparisons on 1 and 2 workers; rollouts/s into each store.

    python benchmarks/bench_scaling.py [--seeds 20] [--postgres URL] [--ray]

Timed with one worker and with two, in the same run, each on a fresh store, and checked to
give the same results:

- the 20-seed experiment-1 comparison (fixed 30 vs linear 4 -> 30, 101 rollouts per run,
  every rollout stored) on SQLite and, with ``--postgres`` (or EVOPOL_TEST_POSTGRES), on
  PostgreSQL. A rollout of experiment 1 costs ~50 us, so this comparison is bound by the
  learner and the store's commits; with workers, the parent only commits;
- the walking comparison of runs/walking-short.toml (2 seeds x fixed/evolving, 8 rollouts
  per run) on SQLite, where the rollouts (MuJoCo) dominate but the workers' start-up weighs;
- the walking comparison of runs/walking-sim.toml cut to 30 rollouts per run (2 seeds x
  fixed/evolving, 120 full walks), where the start-up is paid once for a minute of rollouts;
  with ``--ray`` also on 2 Ray actors (a local Ray instance started by the comparison, its
  start-up included), against the local pool of 2 workers.

Each comparison runs in a fresh process, timed with its CPU seconds (its own, and with all its
workers'): with workers the parent is the store's only writer, so on two idle cores 2 workers
take at least max(the parent's CPU, the total CPU / 2), which bounds the speed-up where the
machine is shared. Then rollouts per second of
the plain learning loop into SQLite (and PostgreSQL). Figures are printed and merged into
benchmarks/results.json under "scaling".
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import sqlalchemy as sa

from evopolctl.comparison import run_comparison
from evopolctl.config import load_experiment
from evopolctl.loop import learn, start_run
from evopolctl.store.store import RolloutStore
from evopolctl.workers import Backend

from bench_learning import merge_results

RUNS = Path(__file__).resolve().parents[1] / "runs"


def timed_comparison(db: str, seeds: int, workers: int, file: Path = RUNS / "function.toml",
                     backend: Backend = Backend.LOCAL) -> dict:
    """One comparison in a fresh process (its start-up, and its workers', included): wall
    seconds, the process's own CPU seconds, the CPU seconds of it and all its workers, and
    the final mean reward per variant."""
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, __file__, "--one", db, str(seeds), str(workers), str(file), backend.value],
                         capture_output=True, text=True, check=True).stdout
    return {**json.loads(out.splitlines()[-1]), "wall_s": time.perf_counter() - t0}


def descendants_cpu(root: int) -> dict[int, float]:
    """CPU seconds (user + system) of every live descendant of process ``root`` (from /proc:
    forkserver workers are not this process's children, so rusage does not see them)."""
    tick, parent, cpu = os.sysconf("SC_CLK_TCK"), {}, {}
    for entry in filter(str.isdigit, os.listdir("/proc")):
        try:
            fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parent[int(entry)], cpu[int(entry)] = int(fields[1]), (int(fields[11]) + int(fields[12])) / tick
    found, todo = {}, [root]
    while todo:
        pid = todo.pop()
        for child in (p for p, pp in parent.items() if pp == pid):
            found[child] = cpu[child]
            todo.append(child)
    return found


def one_comparison(db: str, seeds: int, workers: int, file: Path, backend: Backend) -> None:
    """The body of :func:`timed_comparison`'s process: prints its figures as JSON. Its
    workers' CPU is sampled every 50 ms while they live (the last sample counts)."""
    seen: dict[int, float] = {}
    done = threading.Event()

    def sample() -> None:
        while not done.wait(0.05):
            seen.update(descendants_cpu(os.getpid()))

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    with RolloutStore(db) as store:
        doc = run_comparison(store, load_experiment(file), seeds=seeds, workers=workers, backend=backend, group="bench")
    done.set()
    sampler.join()
    own = time.process_time()
    print(json.dumps({"parent_cpu_s": own, "total_cpu_s": own + sum(seen.values()),
                      "final_mean": {v: e["final_mean"] for v, e in doc["variants"].items()}}))


def rollouts_per_second(db: str, n_iter: int = 500) -> float:
    experiment = load_experiment(RUNS / "function.toml").model_copy(update={"learner": load_experiment(
        RUNS / "function.toml").learner.model_copy(update={"n_iter": n_iter})})
    with RolloutStore(db) as store:
        run = start_run(store, experiment, seed=0)
        t0 = time.perf_counter()
        done = learn(store, run, experiment=experiment)
        return done.n_rollouts / (time.perf_counter() - t0)


def fresh_postgres(admin_url: str, name: str) -> tuple[str, callable]:
    """A new empty database on the server, and the function that drops it."""
    admin = sa.create_engine(admin_url, isolation_level="AUTOCOMMIT")
    with admin.connect() as c:
        c.execute(sa.text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        c.execute(sa.text(f'CREATE DATABASE "{name}"'))

    def drop() -> None:
        with admin.connect() as c:
            c.execute(sa.text(f'DROP DATABASE "{name}" WITH (FORCE)'))
        admin.dispose()

    return sa.make_url(admin_url).set(database=name).render_as_string(hide_password=False), drop


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--one", nargs=5, metavar=("DB", "SEEDS", "WORKERS", "FILE", "BACKEND"), help=argparse.SUPPRESS)
    ap.add_argument("--postgres", default=os.environ.get("EVOPOL_TEST_POSTGRES"),
                    help="admin URL of a PostgreSQL server (a database is created and dropped)")
    ap.add_argument("--ray", action="store_true", help="also the longer walking comparison on 2 Ray actors (the ray extra)")
    args = ap.parse_args()
    if args.one:
        db, seeds, workers, file, backend = args.one
        return one_comparison(db, int(seeds), int(workers), Path(file), Backend(backend))
    out: dict = {"seeds": args.seeds, "cpus": os.cpu_count()}
    def both(name: str, dbs: tuple[str, str], seeds: int, file: Path = RUNS / "function.toml") -> None:
        one, two = timed_comparison(dbs[0], seeds, 1, file), timed_comparison(dbs[1], seeds, 2, file)
        assert one["final_mean"] == two["final_mean"], (one, two)
        # On two idle cores the parent (the one writer) and the workers' share of the CPU
        # bound the wall time of 2 workers from below.
        idle = one["total_cpu_s"] / max(two["parent_cpu_s"], two["total_cpu_s"] / 2)
        out[name] = {"workers_1": one, "workers_2": two, "speedup": one["wall_s"] / two["wall_s"],
                     "idle_2_cores_bound": idle}
        print(f"{name}: 1 worker {one['wall_s']:.1f} s, 2 workers {two['wall_s']:.1f} s, speed-up "
              f"{one['wall_s'] / two['wall_s']:.2f}x (load average {os.getloadavg()[0]:.1f}); CPU: 1 worker "
              f"{one['total_cpu_s']:.1f} s, 2 workers {two['total_cpu_s']:.1f} s of which the parent "
              f"{two['parent_cpu_s']:.1f} s: at best {idle:.2f}x on two idle cores (same results: {one['final_mean']})")

    out["load_average"] = os.getloadavg()[0]  # the machine is shared: read the wall times with it
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        both(f"compare_function_{args.seeds}_seeds_sqlite", (str(folder / "w1.db"), str(folder / "w2.db")), args.seeds)
        both("compare_walking_2_seeds_sqlite", (str(folder / "k1.db"), str(folder / "k2.db")), 2,
             RUNS / "walking-short.toml")
        longer = folder / "walking-sim-30.toml"
        longer.write_text((RUNS / "walking-sim.toml").read_text().replace("n_iter = 179", "n_iter = 29", 1))
        both("compare_walking_sim_30_rollouts_2_seeds_sqlite", (str(folder / "s1.db"), str(folder / "s2.db")), 2,
             longer)
        if args.ray:
            local = out["compare_walking_sim_30_rollouts_2_seeds_sqlite"]["workers_2"]
            ray = timed_comparison(str(folder / "r2.db"), 2, 2, longer, Backend.RAY)
            assert ray["final_mean"] == local["final_mean"], (ray, local)
            out["compare_walking_sim_30_rollouts_2_seeds_ray"] = {"ray_2": ray, "over_local_2": ray["wall_s"] / local["wall_s"]}
            print(f"the same on 2 Ray actors: {ray['wall_s']:.1f} s, {ray['wall_s'] / local['wall_s']:.2f}x the local "
                  f"pool's {local['wall_s']:.1f} s (load average {os.getloadavg()[0]:.1f}; same results)")
        out["rollouts_per_s"] = {"sqlite": rollouts_per_second(str(folder / "rate.db"))}
    if args.postgres:
        dbs = [fresh_postgres(args.postgres, f"evopol_bench_{i}") for i in range(3)]
        try:
            both(f"compare_function_{args.seeds}_seeds_postgresql", (dbs[0][0], dbs[1][0]), args.seeds)
            out["rollouts_per_s"]["postgresql"] = rollouts_per_second(dbs[2][0])
        finally:
            for _, drop in dbs:
                drop()
    for backend, rate in out["rollouts_per_s"].items():
        print(f"learning loop into {backend}: {rate:.0f} rollouts/s (experiment 1, no traces)")
    merge_results("scaling", out)


if __name__ == "__main__":
    main()
