"""The compiled loops (``_closed_loop.c``, ``_feedforward.c``) and the MuJoCo functions they
call, reached through ctypes.

The loops take MuJoCo's functions as pointers into the library the bindings loaded (one set of
globals, callbacks included), so they build without MuJoCo's headers and run against the
installed version.
"""

from __future__ import annotations

import ctypes
import functools
import importlib
import os

import mujoco


@functools.cache
def _mujoco() -> ctypes.CDLL:
    folder = os.path.dirname(mujoco.__file__)
    names = [n for n in os.listdir(folder) if n.startswith(("libmujoco.so", "libmujoco.")) or n == "mujoco.dll"]
    if not names:
        raise OSError(f"no MuJoCo library in {folder}")
    return ctypes.CDLL(os.path.join(folder, sorted(names)[0]))


def mujoco_function(name: str) -> int:
    """The address of MuJoCo's C function ``name`` (``"mj_jac"``)."""
    return ctypes.cast(getattr(_mujoco(), name), ctypes.c_void_p).value


def extension(module: str, *functions: str) -> ctypes.CDLL | None:
    """The compiled extension ``module`` (``"evopolctl.sim._feedforward"``) as a library, or None
    where it was not built (a machine without a C compiler when evopolctl was installed), does
    not export ``functions`` (a stale build; a platform that exports only the module's init), or
    MuJoCo's library is not found: the Python twin of its loop runs then."""
    try:
        lib = ctypes.CDLL(importlib.import_module(module).__file__)
        for name in functions:
            getattr(lib, name)
        _mujoco()
        return lib
    except (ImportError, OSError, AttributeError):
        return None
