"""How robust are a study's learned gaits? Each seed's best rollout run again with a setting nudged.

    python benchmarks/robustness.py STUDY --db URL --perturb sim.controller_model_error=0.045,0.049,0.051,0.055

The simulation is deterministic, so a learner keeps whatever passed once: a gait on the edge of
a fall or of the ZMP rule counts as well as a robust one. Here each point's learned gaits (the
best rollout of each seed) and the constant nominal height (rollout 0) are run again on the
point's own robot with each value of the perturbed setting (``PATH=V1,V2,...`` as
``compare --sweep-param`` takes it); a real robot's gait has to survive such changes. Printed
as a table (walks / tries, and the energy's mean +- std over those that walk) and merged into
benchmarks/results.json under "robustness" with every rollout's outcome.
"""

from __future__ import annotations

import numpy as np

from bench_learning import merge_results
from study_points import label, learned_points, study_parser

from evopolctl.comparison import parse_swept_setting
from evopolctl.runs import experiment_of, with_overrides
from evopolctl.policy import SplinePolicy
from evopolctl.store import RolloutStore
from evopolctl.tasks import make_task


def main() -> None:
    ap = study_parser(__doc__)
    ap.add_argument("--perturb", required=True, help="PATH=V1,V2,...: the nudged setting and its values")
    args = ap.parse_args()
    rows = []
    with RolloutStore(args.db, create=False) as store:
        for point, seeds in learned_points(store, args.study, args.variant):
            experiment = experiment_of(store.get_run(seeds[0]["run"]))
            path, values = parse_swept_setting(args.perturb, experiment)
            gaits = [("initial", seeds[0]["run"], 0)] + [(f"seed {s['seed']}", s["run"], s["best_rollout"]) for s in seeds]
            gaits = [(name, np.asarray(store.rollout(run, index).knots)) for name, run, index in gaits]
            for value in values:
                task = make_task(with_overrides(experiment, {path: value}))
                for name, knots in gaits:
                    out = task.evaluate((SplinePolicy(knots, cyclic=True),))
                    rows.append({"point": point["overrides"], "setting": path, "value": value, "gait": name,
                                 "status": out.status.value, "reason": out.reason,
                                 "energy": out.metrics.get("energy_per_cycle") if out.status.value == "ok" else None})
    print(f"| point | {args.perturb.partition('=')[0]} | initial gait | learned gaits: walk / tried | their J per cycle |")
    print("| --- | --- | --- | --- | --- |")
    for key in dict.fromkeys((repr(r["point"]), r["value"]) for r in rows):
        group = [r for r in rows if (repr(r["point"]), r["value"]) == key]
        initial = next(r for r in group if r["gait"] == "initial")
        learned = [r for r in group if r["gait"] != "initial"]
        energies = [r["energy"] for r in learned if r["energy"] is not None]
        spread = f"{np.mean(energies):.2f} +- {np.std(energies):.2f}" if energies else "-"
        name = label(group[0]["point"])
        print(f"| {name} | {key[1]} | {initial['status']} | {len(energies)} / {len(learned)} | {spread} |")
    merge_results("robustness", {"study": args.study, "perturb": args.perturb, "rollouts": rows})


if __name__ == "__main__":
    main()
