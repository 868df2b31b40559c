"""Export a run's rollouts as a table: CSV (always) or Parquet (the ``parquet`` extra)."""

from __future__ import annotations

import csv
import json
from enum import Enum
from pathlib import Path

from evopolctl.errors import BadInput
from evopolctl.store.domain import Rollout


class ExportFormat(str, Enum):
    CSV = "csv"
    PARQUET = "parquet"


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


def export(rollouts: list[Rollout], fmt: ExportFormat, path: Path) -> int:
    """Write ``rollouts`` to ``path``; returns the number of rows."""
    columns, table = rows(rollouts)
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt is ExportFormat.CSV:
        with path.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=columns)
            writer.writeheader()
            for row in table:
                writer.writerow({**row, "knots": json.dumps(row["knots"])})
        return len(table)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise BadInput("--format parquet needs pyarrow: pip install 'evopolctl[parquet]'") from None
    data = {c: [row[c] for row in table] for c in columns}
    data["knots"] = [json.dumps(k) for k in data["knots"]]
    pq.write_table(pa.table(data), path)
    return len(table)
