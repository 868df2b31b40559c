"""The compiled parts: the coman controller's per-step loop (evopolctl/sim/_closed_loop.c), the ideal
controller's feed-forward loops (evopolctl/sim/_feedforward.c) and the walking planner's leg IK and
whole-body CoM (evopolctl/gait/_leg_com.c).

Everything else is in pyproject.toml. The extensions are optional: where they do not build (no C
compiler), evopolctl installs without them and runs the same arithmetic in Python, slower
(evopolctl/sim/controller.py, ClosedLoop; evopolctl/sim/feedforward.py, InverseDynamics;
evopolctl/gait/body.py, _com_and_trig).
"""

import sys

from setuptools import Extension, setup

# No fused multiply-adds: the C must round as numpy does, to the bit (tests/gait/test_body.py).
FLAGS = [] if sys.platform == "win32" else ["-ffp-contract=off"]

setup(ext_modules=[Extension(f"evopolctl.{name}", [f"evopolctl/{name.replace('.', '/')}.c"], optional=True,
                             extra_compile_args=FLAGS)
                   for name in ("sim._closed_loop", "sim._feedforward", "gait._leg_com")])
