"""Variable-CoM-height ZMP walking pattern generator (the paper's Appendix); see docs/gait.md."""

from evopolctl.gait.params import GaitParams, load_gait_params
from evopolctl.gait.pattern import GaitPattern, plan_gait
from evopolctl.gait.phases import Phase

__all__ = ["GaitParams", "GaitPattern", "Phase", "load_gait_params", "plan_gait"]
