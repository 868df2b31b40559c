"""The policy swap of a stiffness study: each robot's learned gaits run on every other robot.

    python benchmarks/policy_swap.py STUDY --db URL

For each point of the study (one robot: its spring stiffness and the rest of its settings) and
each finished learned run of it (``evopolctl study STUDY --json`` lists them), the best
rollout's knots are run again on every point's robot (the task rebuilt from that point's
stored experiment). If the learner found something about a robot's springs, its gait should
cost less on its own robot than on the others, relative to each robot's own best constant
height. Printed as a table of mean +- std over the seeds (J per cycle, the reward's metric,
and the saving against the robot's best constant) and merged into benchmarks/results.json
under "policy_swap" with every rollout's figure.
"""

from __future__ import annotations

import numpy as np

from bench_learning import merge_results
from study_points import label, learned_points, study_parser

from evopolctl.runs import experiment_of
from evopolctl.policy import SplinePolicy
from evopolctl.store import RolloutStore
from evopolctl.tasks import make_task


def main() -> None:
    args = study_parser(__doc__).parse_args()
    with RolloutStore(args.db, create=False) as store:
        robots, gaits = [], []
        for point, seeds in learned_points(store, args.study, args.variant):
            run = store.get_run(seeds[0]["run"])
            robots.append((label(point["overrides"]), make_task(experiment_of(run)),
                           point["best_constant"]["reward"]["energy"] if point["best_constant"] else None))
            gaits.append([(s["seed"], next(r for r in store.rollouts(s["run"]) if r.index == s["best_rollout"]).knots)
                          for s in seeds])
    rows = []
    print("| learned on | run on | J per cycle | saving vs that robot's best constant |\n| --- | --- | --- | --- |")
    for (learned_on, _, _), learned in zip(robots, gaits):
        for run_on, task, constant in robots:
            energies = []
            for seed, knots in learned:
                out = task.evaluate((SplinePolicy(np.asarray(knots), cyclic=True),))
                energies.append(out.metrics.get("energy_per_cycle") if out.status.value == "ok" else None)
                rows.append({"learned_on": learned_on, "run_on": run_on, "seed": seed, "status": out.status.value,
                             "reason": out.reason, "energy_per_cycle": out.metrics.get("energy_per_cycle"), "best_constant": constant})
            ok = np.array([e for e in energies if e is not None])
            saving = 1.0 - ok / constant if constant and ok.size else np.array([])
            failed = len(energies) - ok.size
            print(f"| {learned_on} | {run_on} | {ok.mean():.2f} +- {ok.std():.2f}" if ok.size else f"| {learned_on} | {run_on} | -",
                  f"| {100 * saving.mean():.1f} +- {100 * saving.std():.1f} %" if saving.size else "| -",
                  f"({failed} of {len(energies)} failed) |" if failed else "|", flush=True)
    merge_results("policy_swap", {"study": args.study, "variant": args.variant, "rows": rows})


if __name__ == "__main__":
    main()
