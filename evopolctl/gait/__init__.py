"""Variable-CoM-height ZMP walking pattern generator (the paper's Appendix); see docs/gait.md."""

from importlib import import_module

from evopolctl.gait.params import GaitParams, load_gait_params
from evopolctl.gait.phases import Phase

__all__ = ["GaitParams", "GaitPattern", "Phase", "load_gait_params", "plan_gait"]

#: Loaded on first use: experiment files need GaitParams, not the solvers behind plan_gait.
_LAZY = {"GaitPattern": "evopolctl.gait.pattern", "plan_gait": "evopolctl.gait.pattern"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'evopolctl.gait' has no attribute {name!r}")
