"""TOML tables into pydantic models, with errors that name the file and the field.

One place for what every parameter file does: experiment files (`config.py`), and the
``[gait]`` / ``[sim]`` tables that `gait plan`, `sim run` and `robot emulate` read, either at
the top of a file or inside an experiment's ``[task]`` table.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

from evopolctl.errors import ConfigError

M = TypeVar("M", bound=BaseModel)

#: The settings of every parameter model: unknown keys are errors, values are frozen, types are
#: strict (``"100"`` is no count and ``true`` no number; an int is a float) and floats finite
#: (``inf`` and ``nan`` would hang a loop or poison a reward). Enum and tuple fields relax
#: strictness for themselves: TOML gives their values as strings and lists.
PARAMS_CONFIG = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class StrictParams(BaseModel):
    """A parameter table with :data:`PARAMS_CONFIG`."""

    model_config = PARAMS_CONFIG


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; an unreadable file or bad syntax is a :class:`ConfigError`."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{p}: cannot read: no such file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text (byte {exc.start}: {exc.reason}); TOML files are UTF-8") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    except RecursionError:  # tomllib parses nested arrays and tables recursively
        raise ConfigError(f"{p}: nested too deeply to read (arrays or inline tables within each other)") from None


def describe_errors(exc: ValidationError, where: str, prefix: str = "", drop: tuple[str, ...] = ()) -> str:
    """One line per problem: ``WHERE: PREFIX.FIELD.PATH: message``.

    ``drop`` names path elements to leave out (the tags pydantic puts in for a
    discriminated union).
    """
    lines = []
    for e in exc.errors():
        loc = ".".join(str(p) for p in e["loc"] if not (isinstance(p, str) and p in drop))
        msg = "unknown field" if e["type"] == "extra_forbidden" else e["msg"]
        lines.append(f"{where}: {prefix}{loc or '(table)'}: {msg}")
    return "\n".join(lines)


def validate(model: type[M], doc: Any, where: str, prefix: str = "", drop: tuple[str, ...] = ()) -> M:
    """``model.model_validate(doc)``, a failure becoming a :class:`ConfigError` naming each field."""
    try:
        return model.model_validate(doc)
    except ValidationError as exc:
        raise ConfigError(describe_errors(exc, where, prefix, drop)) from None


def find_table(doc: dict[str, Any], name: str, where: str) -> tuple[Any, str] | None:
    """The table ``name`` at the top of ``doc`` or in its ``[task]`` table, with its dotted prefix."""
    for prefix, parent in (("", doc), ("task.", doc.get("task"))):
        if isinstance(parent, dict) and name in parent:
            if not isinstance(parent[name], dict):
                raise ConfigError(f"{where}: {prefix}{name}: must be a table")
            return parent[name], f"{prefix}{name}."
    return None
