"""Export a run's rollouts as a table, CSV (always) or Parquet (the ``parquet`` extra), and a
rollout's traces as .npz, CSV or Parquet."""

from __future__ import annotations

import csv
import json
import math
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Any

from evopolctl.errors import BadInput
from evopolctl.extras import import_extra
from evopolctl.jsondoc import dumps

if TYPE_CHECKING:  # numpy: not for Tab completion, which builds the commands that import this
    import numpy as np

    from evopolctl.store.domain import Rollout


class ExportFormat(str, Enum):
    CSV = "csv"
    PARQUET = "parquet"

    @classmethod
    def of(cls, given: "ExportFormat | None", path: Path) -> "ExportFormat":
        """The format of ``export --format FMT --out PATH``: ``given``, else PATH's suffix
        (``.csv``, ``.parquet``), else CSV. A suffix of the other format than ``given`` is
        BadInput naming both: the file would not be what its name says."""
        suffix = path.suffix.lower().lstrip(".")
        named = next((f for f in cls if f.value == suffix), None)
        if given is not None and named is not None and named is not given:
            raise BadInput(f"--out {path} names a .{named.value} file but --format is {given.value}: "
                           "give one of them, or make them agree")
        return given or named or cls.CSV


BASE_COLUMNS = ("run_id", "index", "iteration", "resolution", "reward", "status", "reason", "energy",
                "executor", "duration_s", "noiseless")


def rows(rollouts: list[Rollout]) -> tuple[list[str], list[dict]]:
    """Column names and one dict per rollout; metrics become ``metric_<name>`` columns."""
    metric_names = sorted({k for r in rollouts for k in r.metrics})
    columns = [*BASE_COLUMNS, "knots", *(f"metric_{m}" for m in metric_names)]
    out = []
    for r in rollouts:
        row = {c: getattr(r, c) for c in BASE_COLUMNS}
        row["status"] = r.status.value
        row["knots"] = r.knots.tolist()
        row.update({f"metric_{m}": r.metrics.get(m) for m in metric_names})
        out.append(row)
    return columns, out


def csv_cell(value: Any) -> str:
    """A value as CSV text: None and NaN empty, booleans ``true``/``false``, lists and dicts
    as JSON (nested metrics stay one parseable cell), numbers as Python writes them."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (dict, list, tuple)):
        return dumps(value)
    if hasattr(value, "isoformat"):
        return value.isoformat()
    return str(value)


def export(rollouts: list[Rollout], fmt: ExportFormat, path: Path) -> int:
    """Write ``rollouts`` to ``path``; returns the number of rows."""
    columns, table = rows(rollouts)
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt is ExportFormat.CSV:
        with path.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(columns)
            writer.writerows([csv_cell(row[c]) for c in columns] for row in table)
        return len(table)
    pa, pq = _pyarrow()
    data = {c: [row[c] for row in table] for c in columns}
    data["knots"] = [json.dumps(k) for k in data["knots"]]
    pq.write_table(pa.table(data), path)
    return len(table)


def _pyarrow():
    return import_extra("parquet", "Parquet"), import_extra("parquet", "Parquet", "pyarrow.parquet")


class TraceFormat(str, Enum):
    NPZ = "npz"
    CSV = "csv"
    PARQUET = "parquet"

    @classmethod
    def of(cls, path: Path) -> "TraceFormat":
        """The format a file name asks for, by its suffix; another suffix is BadInput."""
        try:
            return cls(path.suffix.lower().lstrip("."))
        except ValueError:
            raise BadInput(f"--out {path}: name a .npz, .csv or .parquet file") from None


def sample_columns(traces: dict[str, np.ndarray], chosen: bool) -> tuple[dict[str, np.ndarray], list[str]]:
    """Traces as columns of one value per sample, and the names left out.

    A trace of shape (n,) is column ``NAME``; one of shape (n, a, ...) the columns
    ``NAME_0``, ``NAME_1``, ... of its flattened trailing axes. The sample count n is the most
    common first axis (``t``'s when there is one). Traces of another length are left out
    (``foot_size``, say) unless ``chosen`` says the user named them: then it is BadInput.
    """
    lengths = {name: (a.shape[0] if a.ndim else 1) for name, a in traces.items()}
    counts = list(lengths.values())
    n = lengths.get("t", max(set(counts), key=counts.count, default=0))
    other = [name for name, k in lengths.items() if k != n]
    if other and chosen:
        raise BadInput("--names: traces of different lengths ("
                       + ", ".join(f"{k}: {lengths[k]}" for k in lengths)
                       + ") cannot share a table's rows; name traces of one length or write .npz")
    columns: dict[str, np.ndarray] = {}
    for name, a in traces.items():
        if name in other:
            continue
        flat = a.reshape(n, -1)
        if a.ndim == 1:
            columns[name] = flat[:, 0]
        else:
            columns.update({f"{name}_{j}": flat[:, j] for j in range(flat.shape[1])})
    return columns, other


def export_traces(traces: dict[str, np.ndarray], fmt: TraceFormat, path: Path, chosen: bool = False) -> str:
    """Write a rollout's traces to ``path``; returns what was written, in words.

    ``.npz`` keeps every trace as stored (``np.load(path)[name]``); ``.csv`` and ``.parquet``
    hold the traces of one length (:func:`sample_columns`), booleans as ``true``/``false``
    in CSV.
    """
    if fmt is TraceFormat.NPZ:
        import numpy as np

        np.savez(path, **traces)
        return f"{len(traces)} arrays"
    columns, other = sample_columns(traces, chosen)
    if fmt is TraceFormat.CSV:
        with path.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(columns)
            values = [c.tolist() for c in columns.values()]
            writer.writerows([csv_cell(v) for v in row] for row in zip(*values))
    else:
        pa, pq = _pyarrow()
        pq.write_table(pa.table(columns), path)
    n = len(next(iter(columns.values()), ()))
    left = f"; left out, not one value per sample: {', '.join(other)} (.npz keeps them)" if other else ""
    return f"{len(columns)} columns x {n} samples{left}"
