"""Task kinds: what each ``task.kind`` says of itself (:class:`~evopolctl.kinds.base.TaskKind`).

The built-in kinds (function, obstacles, walking, python, gymnasium) are registered on the
registry's first use (:data:`~evopolctl.kinds.base.BUILT_IN`); a task kind of its own is one
more module that calls :func:`~evopolctl.kinds.base.register` (docs/architecture.md).
"""

from __future__ import annotations

from evopolctl.kinds.base import (BUILT_IN, REWARD, Figure, TaskKind, kind_names, kind_of, kinds, on_register,
                                  register, resolve)

__all__ = ["BUILT_IN", "REWARD", "Figure", "TaskKind", "kind_names", "kind_of", "kinds", "on_register", "register",
           "resolve"]
