"""The command line's start-up: ``evopolctl --version``, ``--help``, a Tab completing a
command's name and one completing a run id from a store, each against ``python -c pass``
measured in the same run (issue 22, item 14: the aim is under 0.3 s on the idle machine).

    python benchmarks/bench_startup.py [--repeat N]

Each command runs N times (default 5) as a fresh process; the median wall time is printed and
merged into benchmarks/results.json under "startup", with the ratio to the bare interpreter.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_learning import merge_results

SCRIPT = str(Path(sys.executable).with_name("evopolctl"))
AIM_S = 0.3
RUNS = Path(__file__).resolve().parents[1] / "runs"


def small_store(folder: Path) -> str:
    """A store with one short run of runs/function.toml (3 rollouts): what a run id completes from."""
    experiment = folder / "short.toml"
    experiment.write_text((RUNS / "function.toml").read_text().replace("n_iter = 100", "n_iter = 2"))
    db = str(folder / "store.db")
    subprocess.run([SCRIPT, "learn", str(experiment), "--db", db], capture_output=True, check=True)
    return db


def wall(argv: list[str], env: dict | None = None, repeat: int = 5) -> list[float]:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False,
                       env={**os.environ, **(env or {})})
        times.append(time.perf_counter() - start)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    repeat = parser.parse_args().repeat
    db = small_store(Path(tempfile.mkdtemp(prefix="bench-startup-")))
    cases = {
        "python -c pass": ([sys.executable, "-c", "pass"], None),
        "evopolctl --version": ([SCRIPT, "--version"], None),
        "evopolctl --help": ([SCRIPT, "--help"], None),
        "evopolctl runs sh<Tab>": ([SCRIPT], {"_EVOPOLCTL_COMPLETE": "complete_bash", "COMP_WORDS": "evopolctl runs sh",
                                               "COMP_CWORD": "2"}),
        "evopolctl runs show <Tab>": ([SCRIPT], {"_EVOPOLCTL_COMPLETE": "complete_bash", "COMP_WORDS": "evopolctl runs show ",
                                                  "COMP_CWORD": "3", "EVOPOL_DB": db}),
    }
    doc = {}
    for what, (argv, env) in cases.items():
        times = wall(argv, env, repeat)
        doc[what] = {"median_s": statistics.median(times), "min_s": min(times), "runs": repeat}
    base = doc["python -c pass"]["median_s"]
    for what, r in doc.items():
        r["ratio_to_python"] = r["median_s"] / base
        r["within_aim"] = r["median_s"] < AIM_S
        print(f"{what:28s} {r['median_s']:.3f} s median ({r['ratio_to_python']:.0f}x python -c pass); "
              f"aim < {AIM_S} s: {'met' if r['within_aim'] else 'missed'}")
    merge_results("startup", doc)


if __name__ == "__main__":
    main()
