"""Scaling: the 20-seed experiment-1 comparison on 1 and 2 workers; rollouts/s into each store.

    python benchmarks/bench_scaling.py [--seeds 20] [--postgres URL]

The comparison (fixed 30 vs linear 4 -> 30, 101 rollouts per run, every rollout stored) is
timed with one worker and with two, in the same run, on a fresh SQLite store each; both must
give the same results. Then rollouts per second of the plain learning loop into SQLite and,
with ``--postgres`` (or EVOPOL_TEST_POSTGRES), into PostgreSQL. Figures are printed and merged
into benchmarks/results.json under "scaling".
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import sqlalchemy as sa

from evopolctl.compare import run_comparison
from evopolctl.config import load_experiment
from evopolctl.loop import learn, start_run
from evopolctl.store.store import RolloutStore

from bench_learning import merge_results

RUNS = Path(__file__).resolve().parents[1] / "runs"


def timed_comparison(db: str, seeds: int, workers: int) -> tuple[float, dict]:
    experiment = load_experiment(RUNS / "function.toml")
    with RolloutStore(db) as store:
        t0 = time.perf_counter()
        doc = run_comparison(store, experiment, seeds=seeds, workers=workers, group="bench")
        return time.perf_counter() - t0, {v: e["final_mean"] for v, e in doc["variants"].items()}


def rollouts_per_second(db: str, n_iter: int = 500) -> float:
    experiment = load_experiment(RUNS / "function.toml").model_copy(update={"learner": load_experiment(
        RUNS / "function.toml").learner.model_copy(update={"n_iter": n_iter})})
    with RolloutStore(db) as store:
        run = start_run(store, experiment, seed=0)
        t0 = time.perf_counter()
        done = learn(store, run, experiment=experiment)
        return done.n_rollouts / (time.perf_counter() - t0)


def fresh_postgres(admin_url: str) -> tuple[str, callable]:
    name = f"evopol_bench_{os.getpid()}"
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
    ap.add_argument("--postgres", default=os.environ.get("EVOPOL_TEST_POSTGRES"),
                    help="admin URL of a PostgreSQL server (a database is created and dropped)")
    args = ap.parse_args()
    out: dict = {"seeds": args.seeds, "cpus": os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmp:
        t1, r1 = timed_comparison(str(Path(tmp) / "w1.db"), args.seeds, 1)
        t2, r2 = timed_comparison(str(Path(tmp) / "w2.db"), args.seeds, 2)
        assert r1 == r2, (r1, r2)
        out["compare"] = {"workers_1_s": t1, "workers_2_s": t2, "speedup": t1 / t2, "final_mean": r1}
        print(f"compare runs/function.toml --seeds {args.seeds}: 1 worker {t1:.1f} s, 2 workers {t2:.1f} s, "
              f"speed-up {t1 / t2:.2f}x (same results: {r1})")
        out["rollouts_per_s"] = {"sqlite": rollouts_per_second(str(Path(tmp) / "rate.db"))}
    if args.postgres:
        url, drop = fresh_postgres(args.postgres)
        try:
            out["rollouts_per_s"]["postgresql"] = rollouts_per_second(url)
        finally:
            drop()
    for backend, rate in out["rollouts_per_s"].items():
        print(f"learning loop into {backend}: {rate:.0f} rollouts/s (experiment 1, no traces)")
    merge_results("scaling", out)


if __name__ == "__main__":
    main()
