"""How small a walking rollout's traces can be stored, and at what precision (issue 24, aim 5).

    python benchmarks/bench_trace_codecs.py [--rollouts N]

The first ``N`` rollouts (default 8) of runs/walking-sim.toml's learning loop go into a fresh
SQLite store; their traces are read back (the walking task keeps them as float32, ``t``
float64: ``kept_traces``) and encoded again three ways, each per rollout in kB and in encoding
CPU ms (the best of 3):

1. ``today``: ``codec.encode_trace``, as ``record()`` stores them, trace by trace.
2. ``lossless``: the same values (their bit patterns as integers, channel by channel) under
   other transforms and compressors: Blosc zstd levels 1 to 5 of the values themselves or of
   their first, second or third differences, and xz (``lzma``, preset 6) of the byte-shuffled second and third differences,
   slow, as a bound on what a general-purpose compressor finds in these values.
3. ``precision``: the float values rounded to a step, as integers, their second differences
   under Blosc zstd 1: each channel to float32's relative step of its largest value (2**-24
   times it), and to absolute steps of 1e-8 to 1e-5 of the traces' units (m, rad, J),
   all coarser than float32 somewhere.

Integer and bool traces are encoded as today in every variant. Each is also given as MB per
180-rollout run: 180 times the traces plus the store's other bytes per rollout (the file's
growth per rollout less the trace blobs, measured on this store; where they go, table by
table, from SQLite's ``dbstat``, is printed first, then per float trace the median bits of
its second differences, ``log2(1 + |d|)`` of the bit patterns', and its bytes stored today). Figures are printed and merged into
benchmarks/results.json under "trace_codecs".
"""

from __future__ import annotations

import argparse
import lzma
import os
import sqlite3
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np
from numcodecs import Blosc

from bench_learning import merge_results

from evopolctl.config import load_experiment
from evopolctl.loop import learn, start_run
from evopolctl.store import RolloutStore
from evopolctl.store.codec import encode_trace
from evopolctl.tasks.walking import WalkingTask

WALKING = Path(__file__).resolve().parents[1] / "runs" / "walking-sim.toml"
#: Float traces of fewer bytes are encoded as the store's codec does (raw: its threshold).
SMALL = 256
STEPS = (1e-8, 1e-7, 1e-6, 1e-5)

Traces = list[dict[str, np.ndarray]]


def pages(db: Path) -> dict[str, dict[str, int]]:
    """Bytes of each table's and index's pages, and of the space unused in them (SQLite's
    ``dbstat``; empty where the library was built without it)."""
    with sqlite3.connect(db) as c:
        try:
            rows = c.execute("SELECT name, sum(pgsize), sum(unused) FROM dbstat GROUP BY name").fetchall()
        except sqlite3.OperationalError:
            return {}
    return {name: {"bytes": size, "unused": unused} for name, size, unused in rows}


def walking_traces(n_rollouts: int, folder: Path) -> tuple[Traces, dict]:
    """The traces of the first ``n_rollouts`` rollouts of walking-sim, and what the store grows
    by per rollout, from the run alone to its last rollout: the file, the trace blobs, and each
    table's pages."""
    experiment = load_experiment(WALKING)
    db = folder / "traces.db"
    with RolloutStore(str(db)) as store:
        run = start_run(store, experiment)
    empty, empty_pages = db.stat().st_size, pages(db)  # closed: the WAL is in the file and removed
    with RolloutStore(str(db)) as store:
        learn(store, store.get_run(run.run_id), experiment=experiment, task=WalkingTask(experiment.task),
              max_rollouts=n_rollouts)
        traces = [store.traces(run.run_id, i) for i in range(n_rollouts)]
    with sqlite3.connect(db) as c:
        blobs = c.execute("SELECT sum(length(data)) FROM traces").fetchone()[0]
    grown = {name: {k: (v - empty_pages.get(name, {}).get(k, 0)) / n_rollouts for k, v in p.items()}
             for name, p in pages(db).items()}
    return traces, {"file": (db.stat().st_size - empty) / n_rollouts, "trace_blobs": blobs / n_rollouts,
                    "pages": {name: g for name, g in grown.items() if g["bytes"]}}


def channels(array: np.ndarray) -> np.ndarray:
    """An array of shape (n, ...) as its ``m`` channels, shape (m, n)."""
    return np.ascontiguousarray(array.reshape(array.shape[0], -1).T)


def differences(ints: np.ndarray, order: int) -> np.ndarray:
    """Each channel's differences along its samples, ``order`` times, the first value kept."""
    out = ints.copy()
    for _ in range(order):
        out[:, 1:] = np.diff(out, axis=1)
    return out


def bit_patterns(array: np.ndarray) -> np.ndarray:
    return channels(array).view(f"<i{array.dtype.itemsize}")


def shuffled(ints: np.ndarray) -> bytes:
    return np.ascontiguousarray(ints.view(np.uint8).reshape(-1, ints.itemsize).T).tobytes()


def encoded_size(array: np.ndarray, ints: Callable[[np.ndarray], np.ndarray], compress: Callable[[np.ndarray], bytes]) -> int:
    """Bytes of one trace: a float trace the smaller of raw and ``compress(ints(array))``; every
    other (integers, bools, 0-d or small) as the store's codec encodes it today."""
    if array.dtype.kind != "f" or array.ndim == 0 or array.nbytes < SMALL:
        return len(encode_trace("trace", array).data)
    return min(array.nbytes, len(compress(ints(array))))


def per_rollout(traces: Traces, size: Callable[[np.ndarray], int]) -> dict:
    """Mean bytes per rollout of ``size`` over every trace, and its best-of-3 CPU ms per rollout."""
    best, total = np.inf, 0
    for _ in range(3):
        t0 = time.process_time()
        total = sum(size(np.ascontiguousarray(a)) for tr in traces for a in tr.values())
        best = min(best, time.process_time() - t0)
    return {"kB": total / len(traces) / 1e3, "encode_ms": 1e3 * best / len(traces)}


def rounded(step_of: Callable[[np.ndarray], np.ndarray | float]) -> Callable[[np.ndarray], np.ndarray]:
    """Second differences of a float trace's channels rounded to ``step_of(channels)``, as
    integers (non-finite samples, which a codec would keep apart, count as 0 here)."""
    def ints(array: np.ndarray) -> np.ndarray:
        x = np.nan_to_num(channels(array).astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        return differences(np.round(x / step_of(x)).astype(np.int64), 2)
    return ints


def full_scale(x: np.ndarray) -> np.ndarray:
    """float32's relative step of each channel's largest magnitude."""
    return np.maximum(np.abs(x).max(axis=1, keepdims=True), np.finfo(np.float64).tiny) * 2.0**-24


def lossless_size(array: np.ndarray, order: int, compress: Callable[[np.ndarray], bytes]) -> int:
    return encoded_size(array, lambda v: differences(bit_patterns(v), order), compress)


def rounded_size(array: np.ndarray, step_of: Callable[[np.ndarray], np.ndarray | float],
                 compress: Callable[[np.ndarray], bytes]) -> int:
    return encoded_size(array, rounded(step_of), compress)


def xz(ints: np.ndarray) -> bytes:
    return lzma.compress(shuffled(ints), preset=6)


def absolute(step: float) -> Callable[[np.ndarray], float]:
    return lambda x: step


def variants() -> dict[str, dict[str, Callable[[np.ndarray], int]]]:
    zstd = {level: Blosc(cname="zstd", clevel=level, shuffle=Blosc.SHUFFLE).encode for level in range(1, 6)}
    lossless = {f"zstd {level}, differences x{order}": partial(lossless_size, order=order, compress=codec)
                for level, codec in zstd.items() for order in (0, 1, 2, 3)}
    lossless |= {f"xz 6, differences x{order}": partial(lossless_size, order=order, compress=xz) for order in (2, 3)}
    precision = {"float32 of each value (today)": partial(lossless_size, order=2, compress=zstd[1]),
                 "float32 step of each channel's largest value": partial(rounded_size, step_of=full_scale, compress=zstd[1])}
    precision |= {f"absolute step {step:g}": partial(rounded_size, step_of=absolute(step), compress=zstd[1]) for step in STEPS}
    return {"today": {"codec.encode_trace": lambda a: len(encode_trace("trace", a).data)},
            "lossless": lossless, "precision": precision}


def second_difference_bits(traces: Traces) -> dict[str, dict[str, float]]:
    """Per float trace: the median of ``log2(1 + |d|)`` over the second differences ``d`` of its
    channels' bit patterns (what a lossless codec has to keep per sample), and its mean bytes
    stored today."""
    out = {}
    for name in traces[0]:
        arrays = [np.ascontiguousarray(tr[name]) for tr in traces]
        if arrays[0].dtype.kind != "f" or arrays[0].ndim == 0 or arrays[0].nbytes < SMALL:
            continue
        d = np.concatenate([np.diff(bit_patterns(a).astype(np.int64), 2, axis=1).ravel() for a in arrays])
        out[name] = {"median_bits": float(np.median(np.log2(1.0 + np.abs(d)))),
                     "stored_kB": np.mean([len(encode_trace(name, a).data) for a in arrays]) / 1e3}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rollouts", type=int, default=8, help="walking rollouts whose traces are encoded (default 8)")
    args = ap.parse_args()
    out: dict = {"cpus": os.cpu_count(), "load_average_1min_start": os.getloadavg()[0], "rollouts": args.rollouts}
    with tempfile.TemporaryDirectory() as tmp:
        traces, growth = walking_traces(args.rollouts, Path(tmp))
    other = growth["file"] - growth["trace_blobs"]
    out["array_kB"] = sum(a.nbytes for a in traces[0].values()) / 1e3
    out["growth_per_rollout"] = growth
    print(f"{args.rollouts} walking rollouts: traces {out['array_kB']:.1f} kB a rollout as arrays; the file grows "
          f"{growth['file'] / 1e3:.1f} kB a rollout, {growth['trace_blobs'] / 1e3:.1f} kB of it trace blobs")
    for name, g in sorted(growth["pages"].items(), key=lambda item: -item[1]["bytes"]):
        print(f"  {name:40s} {g['bytes'] / 1e3:6.1f} kB of pages a rollout, {g['unused'] / 1e3:5.1f} kB of them unused")
    out["second_difference_bits"] = bits = second_difference_bits(traces)
    print("  " + ", ".join(f"{name} {b['median_bits']:.1f} bits ({b['stored_kB']:.1f} kB)" for name, b in bits.items()))
    for group, table in variants().items():
        out[group] = {}
        for name, size in table.items():
            r = out[group][name] = per_rollout(traces, size)
            r["mb_per_180"] = 180 * (1e3 * r["kB"] + other) / 1e6
            print(f"{group:9s} {name:46s} {r['kB']:6.1f} kB  {r['encode_ms']:7.2f} ms  {r['mb_per_180']:5.1f} MB per 180")
    out["load_average_1min_end"] = os.getloadavg()[0]
    merge_results("trace_codecs", out)


if __name__ == "__main__":
    main()
