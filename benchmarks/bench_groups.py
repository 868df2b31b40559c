"""The cost of finding a comparison group's runs (and a study's) in a store of 10 000 runs.

    python benchmarks/bench_groups.py [--runs 10000] [--repeat 5]

A SQLite store gets ``--runs`` runs of runs/function.toml (the config document
evopolctl.loop.start_run stores), in comparison groups of 20 runs each (fixed and evolving
over 10 seeds), and one 4-point study. Timed, median of ``--repeat`` calls each:

- ``group_runs``: :func:`evopolctl.groups.group_runs` (what ``compare``, ``report`` and
  ``study`` call per group) through the store's indexed ``group_name`` column, against
  ``before``: the code of main before, which read and JSON-decoded every run of the store
  and kept those whose ``config["group"]`` matched;
- ``study_groups``: :func:`evopolctl.study.study_groups` (the points of a study) through
  ``group_prefix``, against reading every run and matching ``config["study"]``.

Figures are printed and merged into benchmarks/results.json under "groups".
"""

from __future__ import annotations

import argparse
import sqlite3
import statistics
import tempfile
import time
from pathlib import Path

from bench_store import merge_results

from evopolctl.groups import group_runs
from evopolctl.config import load_experiment
from evopolctl.loop import start_run
from evopolctl.store import RolloutStore
from evopolctl.study import study_groups

RUNS = Path(__file__).resolve().parents[1] / "runs"
GROUP_SIZE = 20


def make_store(db: str, n_runs: int) -> tuple[str, str]:
    """A store of ``n_runs`` runs; returns (a group in the middle, the study's name)."""
    experiment = load_experiment(RUNS / "function.toml")
    with RolloutStore(db) as store:
        start_run(store, experiment, source=str(RUNS / "function.toml"), group="seed-group", variant="evolving")
    connection = sqlite3.connect(db)
    columns = [c[1] for c in connection.execute("PRAGMA table_info(runs)") if c[1] != "id"]
    row = dict(zip(columns, connection.execute(f"SELECT {', '.join(columns)} FROM runs").fetchone()))
    template = row["config"]
    rows = []
    for i in range(n_runs - 1):
        group = f"function-compare-{i // GROUP_SIZE}"
        variant = ("fixed", "evolving")[i % 2]
        config = template.replace('"seed-group"', f'"{group}"').replace('"variant": "evolving"', f'"variant": "{variant}"')
        rows.append({**row, "name": f"{group}-{variant}-{i % GROUP_SIZE // 2}", "group_name": group, "config": config,
                     "seed": i % GROUP_SIZE // 2})
    study = "stiffness"
    for i in range(8):  # a study: 4 points, fixed and evolving
        group = f"{study}:variance={i // 2}"
        config = template.replace('"seed-group"', f'"{group}"')[:-1] + \
            f', "overrides": {{"learner.variance": {i // 2}}}, "study": "{study}"}}'
        rows.append({**row, "name": f"{group}-{i}", "group_name": group, "config": config})
    connection.executemany(f"INSERT INTO runs ({', '.join(columns)}) VALUES ({', '.join('?' * len(columns))})",
                           [[r[c] for c in columns] for r in rows])
    connection.commit()
    connection.close()
    return f"function-compare-{n_runs // GROUP_SIZE // 2}", study


def before_group_runs(store: RolloutStore, group: str) -> list:
    """main before this benchmark: every run read and decoded, filtered on config["group"]."""
    return [run for run in store.list_runs() if run.config.get("group") == group]


def before_study_groups(store: RolloutStore, study: str) -> list:
    seen: dict = {}
    for run in store.list_runs():
        if run.config.get("study") == study and run.config["group"] not in seen:
            seen[run.config["group"]] = run.config["overrides"]
    return list(seen)


def median_ms(call, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10_000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        db = str(Path(tmp) / "groups.db")
        t0 = time.perf_counter()
        group, study = make_store(db, args.runs)
        made = time.perf_counter() - t0
        with RolloutStore(db, create=False) as store:
            n = len(store.list_runs())
            found = {v: len(lst) for v, lst in group_runs(store, group).items()}
            assert sum(found.values()) == len(before_group_runs(store, group)) == GROUP_SIZE, found
            assert [g for _, g in study_groups(store, study)] == before_study_groups(store, study)
            doc = {"runs": n, "group_size": GROUP_SIZE, "store_made_s": round(made, 2), "repeat": args.repeat}
            for name, after, before in (
                    ("group_runs", lambda: group_runs(store, group), lambda: before_group_runs(store, group)),
                    ("study_groups", lambda: study_groups(store, study), lambda: before_study_groups(store, study))):
                a, b = median_ms(after, args.repeat), median_ms(before, args.repeat)
                doc[name] = {"after_ms": round(a, 3), "before_ms": round(b, 3), "speedup": round(b / a, 1)}
                print(f"{name:13s} {n} runs: {a:8.2f} ms through the group_name column, {b:8.2f} ms reading every "
                      f"run (before): {b / a:.0f}x")
    merge_results("groups", doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
