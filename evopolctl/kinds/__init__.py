"""Task kinds: what each ``task.kind`` says of itself (:class:`~evopolctl.kinds.base.TaskKind`).

Importing this package registers the built-in kinds (function, obstacles, walking, python,
gymnasium); a task kind of its own is one more module that calls
:func:`~evopolctl.kinds.base.register` (docs/architecture.md).
"""

from __future__ import annotations

from evopolctl.kinds import function, obstacles, walking, user  # noqa: F401  (registered in this order)
from evopolctl.kinds.base import REWARD, Figure, TaskKind, kind_names, kind_of, kinds, on_register, register, resolve

__all__ = ["function", "obstacles", "walking", "user", "REWARD", "Figure", "TaskKind", "kind_names", "kind_of", "kinds", "on_register", "register", "resolve"]
