"""Run every benchmark, one after another; each prints its figures and merges its section
into benchmarks/results.json.

    python benchmarks/run.py [--quick]

docs/benchmarks.md lists the figures last measured and what they are compared against.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCRIPTS = ["bench_store.py", "bench_learning.py", "bench_scaling.py", "bench_robot.py", "schedules.py"]
QUICK = {"bench_store.py", "bench_learning.py", "bench_robot.py"}  # those with a --quick option


def main() -> int:
    quick = "--quick" in sys.argv[1:]
    failed = []
    for script in SCRIPTS:
        print(f"== {script}", flush=True)
        args = [sys.executable, str(HERE / script)] + (["--quick"] if quick and script in QUICK else [])
        if subprocess.run(args, cwd=HERE).returncode != 0:
            failed.append(script)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
