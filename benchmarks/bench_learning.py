"""Learner plus store overhead per iteration against the number of stored rollouts N.

    python benchmarks/bench_learning.py [--quick]

A run of experiment 1 at 26 knots is filled to N = 100, 1 000 and 10 000 stored rollouts; at
each N the next iterations are timed, split into the learner (ask, tell, schedule, grow) and
the store (record with the learner state, and latest_state as resume reads it). For contrast,
the cost of one growth step done the reference code's way (re-parametrizing all N past
rollouts) is timed against ours (only the sigma importance-sampled ones). Figures are printed
and merged into benchmarks/results.json under "learning".
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from evopolctl.config import Experiment, LearnerParams, ScheduleParams
from evopolctl.loop import evaluate_serially, start_run, tell_and_grow
from evopolctl.learners.power import PoWER
from evopolctl.policy import SplinePolicy, evolve
from evopolctl.store.store import RolloutStore
from evopolctl.tasks.function import FunctionTask

RESULTS = Path(__file__).with_name("results.json")


def merge_results(section: str, doc: dict) -> None:
    data = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    data[section] = doc
    RESULTS.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")


def iteration(learner: PoWER, experiment: Experiment, task: FunctionTask):
    candidate = learner.ask()
    (outcome, duration), = evaluate_serially(task, [candidate])
    return tell_and_grow(learner, experiment, candidate, outcome, duration)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N up to 1 000 only")
    args = ap.parse_args()
    sizes = [100, 1000] if args.quick else [100, 1000, 10000]
    timed = 200
    experiment = Experiment(learner=LearnerParams(n_iter=max(sizes) + timed + 10),
                            schedule=ScheduleParams(kind="fixed", knots_to=26))
    task = FunctionTask(experiment.task)
    out: dict = {"knots": 26, "sigma": experiment.learner.sigma, "timed_iterations": timed, "by_n": {}}
    with tempfile.TemporaryDirectory() as tmp, RolloutStore(str(Path(tmp) / "bench.db")) as store:
        run = start_run(store, experiment, seed=1)
        learner = PoWER(seed=1, n_iter=experiment.learner.n_iter, sigma=3, variance=0.01, decay=1.0,
                        initial=0.5, n_knots=26)
        n = 0
        for target in sizes:
            while n < target:
                record, regrown = iteration(learner, experiment, task)
                store.record(run.run_id, record, learner.state(), regrown)
                n += 1
            learn_ms, record_ms, state_ms = [], [], []
            for _ in range(timed):
                t0 = time.perf_counter()
                record, regrown = iteration(learner, experiment, task)
                t1 = time.perf_counter()
                store.record(run.run_id, record, learner.state(), regrown)
                t2 = time.perf_counter()
                store.latest_state(run.run_id)
                t3 = time.perf_counter()
                learn_ms.append((t1 - t0) * 1e3)
                record_ms.append((t2 - t1) * 1e3)
                state_ms.append((t3 - t2) * 1e3)
                n += 1
            out["by_n"][str(target)] = {
                "learner_ms": statistics.median(learn_ms),
                "record_ms": statistics.median(record_ms),
                "latest_state_ms": statistics.median(state_ms),
                "total_ms": statistics.median(np.add(np.add(learn_ms, record_ms), state_ms).tolist()),
            }
            row = out["by_n"][str(target)]
            print(f"N = {target:>6}: learner {row['learner_ms']:.3f} ms, record {row['record_ms']:.3f} ms, "
                  f"latest_state {row['latest_state_ms']:.3f} ms per iteration (median of {timed})")
    small, large = out["by_n"][str(sizes[0])]["total_ms"], out["by_n"][str(sizes[-1])]["total_ms"]
    out["flatness_ratio"] = large / small
    print(f"per-iteration cost at N = {sizes[-1]} / at N = {sizes[0]}: {out['flatness_ratio']:.2f}")

    # One growth step 26 -> 27 knots: every stored rollout (reference code) vs the sigma elite (ours).
    rng = np.random.default_rng(0)
    policies = [SplinePolicy(rng.random(26)) for _ in range(1000)]
    t0 = time.perf_counter()
    for p in policies:
        SplinePolicy(p(np.linspace(0, 1, 27)))
    per_rollout_ms = (time.perf_counter() - t0) * 1e3 / len(policies)
    t0 = time.perf_counter()
    for p in policies[:3]:
        evolve(p, 27)
    ours_ms = (time.perf_counter() - t0) * 1e3
    out["growth_step"] = {"ours_sigma_ms": ours_ms,
                          **{f"reference_all_N{k}_ms": per_rollout_ms * k for k in sizes}}
    print(f"one growth step: ours {ours_ms:.2f} ms (sigma = 3, with exact refit errors); reference way "
          + ", ".join(f"N = {k}: {per_rollout_ms * k:.0f} ms" for k in sizes))
    merge_results("learning", out)
    print(f"wrote {RESULTS}", file=sys.stderr)


if __name__ == "__main__":
    main()
