"""Experiment 1 under every knot schedule, over seeds (a results study, not a speed test).

    python benchmarks/schedules.py [--seeds 20] [--seed-base 0]

Runs the learner directly (no store) with the reference PoWER settings of runs/function.toml
and prints the mean and std of the final reward per schedule; merges them into
benchmarks/results.json under "schedules".
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from evopolctl.config import ScheduleParams, load_experiment
from evopolctl.learners.power import PoWER
from evopolctl.learners.schedules import Progress, initial_resolution, next_resolution
from evopolctl.tasks import make_task

from bench_learning import merge_results

RUNS = Path(__file__).resolve().parents[1] / "runs"


def final_reward(experiment, schedule: ScheduleParams, seed: int) -> tuple[float, int]:
    task, lp = make_task(experiment), experiment.learner
    k = initial_resolution(schedule)
    learner = PoWER(seed=seed, n_iter=lp.n_iter, sigma=lp.sigma, variance=lp.variance, decay=lp.decay,
                    initial=task.initial(k), n_knots=k)
    while not learner.done:
        candidate = learner.ask()
        reward = task.evaluate(candidate.policies).reward
        if learner.tell(candidate, reward):
            learner.grow(next_resolution(schedule, Progress(learner.iterations_done + 1, learner.n_iter,
                                                            learner.resolution, learner.last_grown,
                                                            tuple(learner.best_history))))
    return reward, candidate.resolution


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--seed-base", type=int, default=0)
    args = ap.parse_args()
    experiment = load_experiment(RUNS / "function.toml")
    ladder = load_experiment(RUNS / "function-ladder.toml").schedule
    schedules = {
        "fixed 30": ScheduleParams(kind="fixed", knots_to=30),
        "fixed 20": ScheduleParams(kind="fixed", knots_to=20),
        "linear 4 -> 30 (reference)": experiment.schedule,
        "linear 4 -> 26": ScheduleParams(kind="linear", knots_from=4, knots_to=26),
        "doubling 4 -> 7 -> 13 -> 25": ScheduleParams(kind="doubling", knots_from=4, knots_to=30),
        "plateau 4 -> 30 (patience 3, 1 %)": ScheduleParams(kind="plateau", knots_from=4, knots_to=30),
        "ladder 6 -> 10 -> 20 (ours)": ladder,
    }
    seeds = range(args.seed_base, args.seed_base + args.seeds)
    doc = {"seeds": [seeds.start, seeds.stop - 1], "by_schedule": {}}
    for name, schedule in schedules.items():
        results = [final_reward(experiment, schedule, s) for s in seeds]
        rewards = np.array([r for r, _ in results])
        doc["by_schedule"][name] = {"final_mean": float(rewards.mean()), "final_std": float(rewards.std()),
                                    "final_knots": sorted({k for _, k in results})}
        print(f"{name:36s} {rewards.mean():.3f} +- {rewards.std():.3f}  (ends at {sorted({k for _, k in results})} knots)")
    merge_results(f"schedules_seeds_{seeds.start}_{seeds.stop - 1}", doc)


if __name__ == "__main__":
    main()
