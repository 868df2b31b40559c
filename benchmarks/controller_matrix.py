"""Both controllers on the default gait over servo gains and spring stiffnesses: does it walk,
how well, and do the springs act? (docs/coman-model.md, "The controllers").

    python benchmarks/controller_matrix.py [--kp 50,100,300] [--stiffness 156,1000,2000]

One rollout of ``GaitParams()`` (Table 1's phases, 4 measured cycles, the constant nominal
height) per controller, kp and stiffness, kd scaled to keep the servo's damping ratio
(``kd = 10 sqrt(kp / 300)``). Per rollout: status and reason, energy per cycle (the reward's,
no regeneration), the share of supported samples whose measured ZMP is in the planned support
polygon, the largest spring deflection, the distance walked against the planned one, and the
RMS difference of the knees' link angles in the measured cycles from the same controller and
kp on the stiffest robot (how much the springs change the motion). Printed as a table and
merged into benchmarks/results.json under "controller_matrix".
"""

from __future__ import annotations

import argparse

import numpy as np

from bench_learning import merge_results

from evopolctl.execution import RolloutStatus
from evopolctl.gait.params import GaitParams
from evopolctl.gait.pattern import plan_gait
from evopolctl.sim.executor import MujocoExecutor
from evopolctl.sim.params import Controller, SimParams


def floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kp", type=floats, default=[50.0, 100.0, 300.0], help="servo gains, Nm/rad")
    ap.add_argument("--stiffness", type=floats, default=[156.0, 1000.0, 2000.0], help="spring stiffnesses, Nm/rad")
    args = ap.parse_args()
    pattern = plan_gait(GaitParams())
    knees = [i for i, name in enumerate(pattern.joint_names) if name.endswith("knee")]
    stiffest = max(args.stiffness)
    rows = []
    print("| controller | kp | kd | k | status | J per cycle | ZMP inside | max deflection, deg | walked / planned, m | knee RMS vs k = "
          f"{stiffest:g}, deg |\n" + "| --- " * 10 + "|")
    for controller in Controller:
        for kp in args.kp:
            kd = 10.0 * np.sqrt(kp / 300.0)
            outs = {k: MujocoExecutor(SimParams(controller=controller, kp=kp, kd=kd, spring_stiffness=k)).run(pattern)
                    for k in args.stiffness}
            for k, out in outs.items():
                m = out.metrics
                walked = out.status is RolloutStatus.OK and outs[stiffest].status is RolloutStatus.OK
                knee = (float(np.rad2deg(np.sqrt(np.mean((out.traces["link_angle"][pattern.measured][:, knees]
                                                          - outs[stiffest].traces["link_angle"][pattern.measured][:, knees]) ** 2))))
                        if walked else None)
                row = {"controller": controller.value, "kp": kp, "kd": kd, "stiffness": k, "status": out.status.value,
                       "reason": out.reason, "energy_per_cycle": m.get("energy_per_cycle"),
                       "zmp_inside_fraction": m.get("zmp_inside_fraction"), "max_deflection_deg": m.get("max_deflection_deg"),
                       "distance_walked": m.get("distance_walked"), "distance_planned": m.get("distance_planned"),
                       "knee_rms_vs_stiffest_deg": knee}
                rows.append(row)

                def f(x, spec):
                    return "-" if x is None else format(x, spec)

                print(f"| {controller.value} | {kp:g} | {kd:.2f} | {k:g} | {out.reason or out.status.value} | {f(row['energy_per_cycle'], '.2f')} | "
                      f"{f(row['zmp_inside_fraction'], '.3f')} | {f(row['max_deflection_deg'], '.2f')} | "
                      f"{f(row['distance_walked'], '.3f')} / {f(row['distance_planned'], '.3f')} | {f(knee, '.2f')} |", flush=True)
    merge_results("controller_matrix", {"gait": "GaitParams()", "rows": rows})


if __name__ == "__main__":
    main()
