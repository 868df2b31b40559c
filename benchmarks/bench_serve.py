"""The dashboard (`evopolctl serve`) against its targets: pages served in under 1 s, and a writer
that does not slow down by more than 5 % while a page polls.

    python benchmarks/bench_serve.py [--runs 10000] [--repeat 5] [--walking-db PATH] [--rounds 3]
                                     [--before TREE [--page-rounds 2]]

Served by uvicorn on a loopback socket in this process, fetched with urllib (the whole HTTP
round trip), median of ``--repeat``:

1. The runs page (``/``, 50 runs, newest first) and ``/api/runs`` of a store of ``--runs`` runs
   of runs/function.toml (bench_groups.py's store, each run given 2 rollouts so that every
   headline is read), against ``evopolctl runs list``'s work (:func:`evopolctl.api.search_runs`,
   every run) in the same run; also the page sorted by headline and filtered by
   ``learner.n_iter > 50``, which read every run. With ``--before TREE`` (a checkout of the
   code to compare with: ``git worktree add TREE main``), these and ``runs list``'s work sorted
   by headline and filtered are measured ``--page-rounds`` times with TREE's code and with this
   tree's, each round a process of each on the same store, alternating; the ratios of the
   medians (after / before) are printed.
2. The run page of a 180-rollout walking run (runs/walking-sim.toml; learned here unless
   ``--walking-db`` names a store whose run 1 is one) and what it loads: the rollouts' JSON,
   the best rollout's policy and traces.
3. The writer: ``learn`` of runs/function.toml at 1500 iterations (about 200 rollouts/s, the
   store's busiest writer) alone and while a poller fetches what an open runs page and run page
   fetch every second, ``--rounds`` times each, interleaved (the order swapped every round);
   rollouts/s from the stored rollouts' times (start-up excluded), the median per case.

The load average is printed with the figures (the machine is shared). Figures are printed and
merged into benchmarks/results.json under "serve".
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

from bench_groups import make_store, median_ms
from bench_store import merge_results

from evopolctl.api import search_runs
from evopolctl.serve.app import create_app
from evopolctl.store import RolloutStore

RUNS = Path(__file__).resolve().parents[1] / "runs"


def with_rollouts(db: str) -> None:
    """Give every run of ``db`` 2 ok rollouts (the initial policy and a better one) and its counters."""
    connection = sqlite3.connect(db)
    runs = connection.execute("SELECT id, created_at FROM runs").fetchall()
    rows = [(run_id, idx, idx, 4, "[0.5, 0.5, 0.5, 0.5]", 0.1 + 0.01 * idx + 1e-6 * run_id, "ok", "none", 0.01,
             f'{{"sse": {2.3 - idx - 1e-6 * run_id}}}', idx == 1, created) for run_id, created in runs for idx in (0, 1)]
    connection.executemany("INSERT INTO rollouts (run_id, idx, iteration, resolution, knots, reward, status, executor, "
                           "duration_s, metrics, noiseless, created_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", rows)
    connection.execute("UPDATE runs SET n_rollouts = 2, best_rollout = 1, best_reward = 0.11 + 1e-6 * id, "
                       "resolution = 4, status = 'finished'")
    connection.commit()
    connection.close()


@contextlib.contextmanager
def served(db: str):
    """The dashboard of ``db`` on a loopback port: yields its URL."""
    import socket

    import uvicorn

    with RolloutStore(db, create=False) as store:
        sock = socket.socket()
        sock.bind(("127.0.0.1", 0))
        sock.listen(128)
        server = uvicorn.Server(uvicorn.Config(create_app(store), log_level="warning", access_log=False))
        thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
        thread.start()
        while not server.started:
            time.sleep(0.02)
        try:
            yield f"http://127.0.0.1:{sock.getsockname()[1]}/"
        finally:
            server.should_exit = True
            thread.join()


def fetch(url: str) -> bytes:
    with urllib.request.urlopen(url, timeout=120) as response:
        assert response.status == 200, url
        return response.read()


PAGES = (("runs_page", ""), ("api_runs", "api/runs"), ("runs_page_by_headline", "?sort=headline"),
         ("runs_page_where", "?where=learner.n_iter+%3E+50"))
WHERE = "learner.n_iter > 50"


def page_times(db: str, repeat: int) -> dict[str, float]:
    """Medians, ms: ``runs list``'s work (:func:`search_runs`: every run; sorted by headline;
    filtered by :data:`WHERE`) and each of :data:`PAGES` served from ``db``."""
    times = {"runs_list": median_ms(lambda: search_runs(db=db), repeat),
             "runs_list_by_headline": median_ms(lambda: search_runs(db=db, sort="headline"), repeat),
             "runs_list_where": median_ms(lambda: search_runs(WHERE, db=db), repeat)}
    with served(db) as url:
        assert b'data-run="' in fetch(url)
        times.update((name, median_ms(lambda: fetch(url + path), repeat)) for name, path in PAGES)
    return times


def runs_pages(tmp: str, n_runs: int, repeat: int, before: str | None, page_rounds: int) -> dict:
    db = str(Path(tmp) / "runs.db")
    t0 = time.perf_counter()
    make_store(db, n_runs)
    with_rollouts(db)
    doc: dict = {"runs": n_runs, "store_made_s": round(time.perf_counter() - t0, 2)}
    print(f"store of {n_runs} runs made in {doc['store_made_s']} s", flush=True)
    times = page_times(db, repeat)
    baseline = times["runs_list"]
    doc["runs_list_ms"] = round(baseline, 1)
    for name in ("runs_list_by_headline", "runs_list_where"):
        doc[f"{name}_ms"] = round(times[name], 1)
    print(f"`runs list` (search_runs, every run): {baseline:.0f} ms; sorted by headline "
          f"{times['runs_list_by_headline']:.0f} ms; --where '{WHERE}' {times['runs_list_where']:.0f} ms")
    for name, path in PAGES:
        ms = times[name]
        doc[name] = {"ms": round(ms, 1), "vs_runs_list": round(ms / baseline, 3), "under_1_s": ms < 1000}
        print(f"{name:22s} /{path:30s} {ms:7.1f} ms ({ms / baseline:.2f}x runs list)  "
              f"{'under' if ms < 1000 else 'OVER'} 1 s")
    if before is not None:
        doc["before"] = before_and_after(db, before, repeat, page_rounds)
    return doc


def before_and_after(db: str, before: str, repeat: int, rounds: int) -> dict:
    """:func:`page_times` with the code of the checkout ``before`` and with this tree's, a
    process each, alternating ``rounds`` times; the medians over the rounds and their ratios."""
    trees = {"before": str(Path(before).resolve()), "after": str(Path(__file__).resolve().parents[1])}
    found: dict[str, list[dict]] = {"before": [], "after": []}
    for i in range(rounds):
        for case in ("before", "after")[::1 if i % 2 == 0 else -1]:
            proc = subprocess.run([sys.executable, __file__, "--page-times", db, "--repeat", str(repeat)], check=True,
                                  capture_output=True, text=True, env={**os.environ, "PYTHONPATH": trees[case]})
            found[case].append(json.loads(proc.stdout.splitlines()[-1]))
            print(f"round {i + 1}, {case}: " + ", ".join(f"{k} {v:.0f} ms" for k, v in found[case][-1].items()),
                  flush=True)
    medians = {case: {k: statistics.median(r[k] for r in runs) for k in runs[0]} for case, runs in found.items()}
    doc = {"tree": trees["before"], "rounds": rounds, "repeat": repeat,
           **{case: {k: [round(r[k], 1) for r in runs] for k in runs[0]} for case, runs in found.items()},
           "ratio_after_before": {k: round(medians["after"][k] / medians["before"][k], 3) for k in medians["after"]}}
    for k, ratio in doc["ratio_after_before"].items():
        print(f"{k:22s} before {medians['before'][k]:7.0f} ms  after {medians['after'][k]:7.0f} ms  "
              f"after/before {ratio:.3f}  ({1 / ratio:.1f}x faster)")
    return doc


def walking_page(tmp: str, walking_db: str | None, repeat: int) -> dict:
    db = walking_db or str(Path(tmp) / "walking.db")
    if walking_db is None:
        print("learning runs/walking-sim.toml (180 rollouts, a few minutes) ...", flush=True)
        subprocess.run([sys.executable, "-m", "evopolctl.cli", "learn", str(RUNS / "walking-sim.toml"), "--db", db],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    with RolloutStore(db, create=False) as store:
        run = store.get_run(1)
    assert run.task == "walking" and run.n_rollouts == 180, (run.task, run.n_rollouts)
    best = run.best_rollout
    doc: dict = {"rollouts": run.n_rollouts}
    with served(db) as url:
        parts = (("run_page", "runs/1"), ("rollouts_json", "api/runs/1/rollouts"),
                 ("policy_json", f"api/runs/1/rollouts/{best}/policy"), ("traces_json", f"api/runs/1/rollouts/{best}/traces"))
        fetch(url + parts[-1][1])  # the first traces import the walking report's module: once per server
        for name, path in parts:
            doc[name] = {"ms": round(median_ms(lambda: fetch(url + path), repeat), 1), "bytes": len(fetch(url + path))}
        total = sum(doc[name]["ms"] for name, _ in parts)
        doc["everything_the_page_loads_ms"] = round(total, 1)
        doc["under_1_s"] = total < 1000
    for name, _ in parts:
        print(f"walking run, 180 rollouts: {name:14s} {doc[name]['ms']:7.1f} ms  {doc[name]['bytes'] / 1e3:8.1f} kB")
    print(f"walking run page and all it loads: {total:.0f} ms  {'under' if total < 1000 else 'OVER'} 1 s")
    return doc


def learn_rate(db: str, experiment: Path, poll_url: str | None) -> float:
    """Rollouts/s of a new learn of ``experiment`` into ``db``, polled as two open pages poll when
    ``poll_url`` is given."""
    with RolloutStore(db) as store:
        before = len(store.list_runs())
    stop = threading.Event()

    def poll() -> None:  # what an open runs page and the run's page fetch every second
        after = -1
        while not stop.wait(1.0):
            fetch(poll_url + "?fragment=rows")
            try:
                index = json.loads(fetch(f"{poll_url}api/runs/{before + 1}/rollouts?after={after}"))["index"]
            except urllib.error.HTTPError:  # 404: the learn has not created its run yet
                continue
            after = index[-1] if index else after

    poller = threading.Thread(target=poll, daemon=True) if poll_url else None
    if poller:
        poller.start()
    subprocess.run([sys.executable, "-m", "evopolctl.cli", "learn", str(experiment), "--db", db], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    stop.set()
    if poller:
        poller.join()
    with RolloutStore(db, create=False) as store:
        rollouts = store.rollouts(before + 1)
    span = (rollouts[-1].created_at - rollouts[0].created_at).total_seconds()
    return (len(rollouts) - 1) / span


def writer(tmp: str, rounds: int) -> dict:
    experiment = Path(tmp) / "function-1500.toml"
    experiment.write_text((RUNS / "function.toml").read_text().replace("n_iter = 100", "n_iter = 1500"))
    db = str(Path(tmp) / "writer.db")
    RolloutStore(db).close()
    alone, polled = [], []
    with served(db) as url:
        for i in range(rounds):  # the order swapped every round: neither case always runs on the larger store
            for case in ((alone, None), (polled, url))[::1 if i % 2 == 0 else -1]:
                case[0].append(learn_rate(db, experiment, case[1]))
            print(f"learn: {alone[-1]:6.1f} rollouts/s alone, {polled[-1]:6.1f} while polled", flush=True)
    a, p = statistics.median(alone), statistics.median(polled)
    print(f"writer while a page polls: {p:.1f} against {a:.1f} rollouts/s alone (medians of {rounds}): "
          f"slowdown {100 * (1 - p / a):+.1f} % (negative: faster)  {'within' if p >= 0.95 * a else 'OVER'} 5 %")
    return {"alone_rollouts_per_s": [round(x, 1) for x in alone], "polled_rollouts_per_s": [round(x, 1) for x in polled],
            "slowdown": round(1 - p / a, 4), "within_5_percent": p >= 0.95 * a}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10_000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--walking-db", help="a store whose run 1 is a 180-rollout walking run (else one is learned)")
    parser.add_argument("--before", metavar="TREE", help="a checkout to compare the runs pages with (after / before)")
    parser.add_argument("--page-rounds", type=int, default=2, help="rounds of each with --before")
    parser.add_argument("--page-times", metavar="DB", help=argparse.SUPPRESS)  # before_and_after's processes
    args = parser.parse_args()
    if args.page_times:
        print(json.dumps(page_times(args.page_times, args.repeat)))
        return 0
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        doc = {"repeat": args.repeat, "runs": runs_pages(tmp, args.runs, args.repeat, args.before, args.page_rounds),
               "walking": walking_page(tmp, args.walking_db, args.repeat), "writer": writer(tmp, args.rounds)}
    doc["load_average"] = [round(x, 2) for x in (*load, *os.getloadavg())]
    print(f"load average before: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, after: "
          + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    merge_results("serve", doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
