"""JSON documents for people and other programs (stdout, summary.json): strict JSON only.

JSON has no NaN or infinity; Python's ``json`` would write ``NaN``, which most parsers refuse.
Here they become ``null``, numpy arrays lists, numpy scalars numbers and datetimes ISO 8601.
(The store's own JSON keeps NaN exactly: :func:`evopolctl.store.codec.to_json`.)
"""

from __future__ import annotations

import json
import math
import sys
from typing import Any


def _numpy():
    # numpy values exist only once numpy is imported: a command that never did (Tab
    # completion, --help) need not wait for it
    return sys.modules.get("numpy")


def dumps(doc: Any, **kwargs: Any) -> str:
    """``json.dumps`` of ``doc`` with non-finite floats as null (``kwargs`` go to ``json.dumps``)."""
    return json.dumps(finite(doc), default=_default, allow_nan=False, **kwargs)


def finite(o: Any) -> Any:
    """``o`` with every NaN or infinite float (in dicts, lists, tuples, arrays) replaced by None."""
    np = _numpy()
    if np is not None and isinstance(o, np.ndarray):
        return finite(o.tolist())
    if isinstance(o, float) or np is not None and isinstance(o, np.floating):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [finite(v) for v in o]
    return o


def _default(o: Any) -> Any:
    np = _numpy()
    if np is not None and isinstance(o, np.generic):
        return o.item()
    if hasattr(o, "isoformat"):
        return o.isoformat()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
