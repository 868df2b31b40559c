"""Issue 19's fidelity check: a study's gaits against the paper's Fig. 15, 16 and 17, from the store.

    python benchmarks/fidelity.py STUDY --db URL [--variant evolving]

For each point of the study and each seed's run: the right knee's and right ankle's spring
deflection (Fig. 16 / 17) over the measured cycles of the initial gait (rollout 0, the fixed
CoM height, the figures' green line) and of the best rollout (the learned height, purple): the
least and the largest deflection, deg, and the share of the 11.25 deg stop the largest reaches;
and the measured ZMP's share of supported samples inside the support polygon (Fig. 15), on the
planned footholds and on the feet where they are. The paper gives, in its text: a learned
deflection of "about -11 degrees, 97 % of the maximum allowable", and a ZMP "always within the
support polygon boundaries" over 7 steps. Printed as a table (mean +- std over the seeds) and
merged into benchmarks/results.json under "fidelity" with every run's figures.
"""

from __future__ import annotations

import numpy as np

from bench_learning import merge_results
from study_points import label, learned_points, study_parser

from evopolctl.store import RolloutStore

#: The springs of Fig. 16 and 17, as named in the rollouts' ``max_deflection_by_joint_deg``.
FIGURES = {"r_knee": "Fig. 16", "r_ankle_pitch": "Fig. 17"}
#: The deflection stop, deg (coman-facts.md).
STOP_DEG = 11.25


def rollout_figures(store: RolloutStore, run: int, index: int) -> dict:
    """Fig. 15-17 figures of one stored rollout."""
    rollout = store.rollout(run, index)
    traces = store.traces(run, index, ["deflection", "measured"])
    names = list(rollout.metrics["max_deflection_by_joint_deg"])
    measured = traces["measured"].astype(bool)
    doc = {}
    for joint in FIGURES:
        d = np.rad2deg(traces["deflection"][measured, names.index(joint)])
        doc[joint] = {"min_deg": float(d.min()), "max_deg": float(d.max()),
                      "stop_share": float(np.abs(d).max() / STOP_DEG)}
    doc["zmp_inside_planned"] = rollout.metrics["zmp_inside_fraction"]
    doc["zmp_inside_measured_feet"] = rollout.metrics["zmp_inside_fraction_measured_feet"]
    return doc


def spread(values: list[float], scale: float = 1.0, digits: int = 2) -> str:
    v = np.asarray(values) * scale
    return f"{v.mean():.{digits}f} +- {v.std():.{digits}f}"


def main() -> None:
    args = study_parser(__doc__).parse_args()
    points = []
    with RolloutStore(args.db, create=False) as store:
        for point, seeds in learned_points(store, args.study, args.variant):
            runs = [{"run": s["run"], "seed": s["seed"], "initial": rollout_figures(store, s["run"], 0),
                     "learned": rollout_figures(store, s["run"], s["best_rollout"])} for s in seeds]
            points.append({"overrides": point["overrides"], "runs": runs})
    print("| point | gait | right knee min / max, deg (Fig. 16) | right ankle min / max, deg (Fig. 17) "
          "| largest share of the stop | ZMP inside, planned footholds / measured feet (Fig. 15) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for point in points:
        name = label(point["overrides"])
        for gait in ("initial", "learned"):
            rows = [r[gait] for r in point["runs"]]
            cells = [" / ".join(spread([r[j][k] for r in rows]) for k in ("min_deg", "max_deg")) for j in FIGURES]
            share = spread([max(r[j]["stop_share"] for j in FIGURES) for r in rows], 100, 0) + " %"
            zmp = " / ".join(spread([r[k] for r in rows], 100, 1) + " %"
                             for k in ("zmp_inside_planned", "zmp_inside_measured_feet"))
            print(f"| {name} | {gait} | {cells[0]} | {cells[1]} | {share} | {zmp} |")
    merge_results("fidelity", {"study": args.study, "variant": args.variant, "stop_deg": STOP_DEG, "points": points})


if __name__ == "__main__":
    main()
