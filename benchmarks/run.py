"""Run every benchmark, one after another; each prints its figures and merges its section
into benchmarks/results.json. Then the speed table of issues 13 and 24 is printed from those figures,
every ratio against its baseline measured in the same run (bench_speed.py, bench_scaling.py).

    python benchmarks/run.py [--quick]

docs/benchmarks.md lists the figures last measured and what they are compared against.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCRIPTS = ["bench_speed.py", "bench_store.py", "bench_trace_codecs.py", "bench_groups.py", "bench_learning.py", "bench_scaling.py", "bench_robot.py",
           "schedules.py", "bench_startup.py", "bench_serve.py"]
QUICK = {"bench_speed.py", "bench_store.py", "bench_learning.py", "bench_robot.py"}  # those with a --quick option


def speed_table(results: dict) -> list[str]:
    """The rows of issue 13's table: what, ratio now, aim."""
    speed, scaling = results.get("speed", {}), results.get("scaling", {})
    rows = []
    if "plan" in speed:
        r = speed["plan"]
        rows.append(f"plan_gait of walking-sim: {1e3 * r['plan_gait']['median_s']:.1f} ms median, "
                    f"{r['ratio_median']:.3f}x a bare rollout (aim <= 20 ms)")
    if "rollout" in speed:
        r = speed["rollout"]
        rows.append(f"walking rollout / mujoco.rollout: {r['ratio_median']:.2f}x median, {r['ratio_mean']:.2f}x mean, "
                    f"CPU {r['cpu_ratio_median']:.2f}x (aim <= 1.3x)")
    if "learn" in speed:
        r = speed["learn"]
        rows.append(f"learn walking-sim ({r['rollouts']} rollouts) / as many bare rollouts: {r['ratio']:.2f}x, "
                    f"CPU {r['cpu_ratio']:.2f}x (aim <= 1.6x)")
        if "store" in r:
            rows.append(f"store of that run: {r['store']['mb_per_180_rollouts']:.1f} MB per 180 rollouts "
                        f"(traces {r['store']['compression']:.2f}x smaller than as arrays; aim <= 12 MB)")
    if "store" in speed:
        r = speed["store"]
        rows.append(f"Optuna trial / RolloutStore.record: {r['ratio_mean']:.1f}x mean, {r['ratio_median']:.1f}x median "
                    f"(aim >= 50x on the mean)")
    for key, what, aim in (("compare_function_20_seeds_sqlite", "experiment 1", 1.5),
                           ("compare_walking_2_seeds_sqlite", "walking (short)", 1.7)):
        if key in scaling:
            rows.append(f"compare {what}, 2 workers / 1 on SQLite: {scaling[key]['speedup']:.2f}x (aim >= {aim}x)")
    return rows


def main() -> int:
    quick = "--quick" in sys.argv[1:]
    failed = []
    for script in SCRIPTS:
        print(f"== {script}", flush=True)
        args = [sys.executable, str(HERE / script)] + (["--quick"] if quick and script in QUICK else [])
        if subprocess.run(args, cwd=HERE).returncode != 0:
            failed.append(script)
    print("== issues 13 and 24: the table")
    for row in speed_table(json.loads((HERE / "results.json").read_text())):
        print(row)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
