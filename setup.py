"""The one compiled part: the coman controller's per-step loop (evopolctl/sim/_closed_loop.c).

Everything else is in pyproject.toml. The extension is optional: where it does not build (no C
compiler), evopolctl installs without it and runs the same loop in Python, slower
(evopolctl/sim/controller.py, ClosedLoop).
"""

from setuptools import Extension, setup

setup(ext_modules=[Extension("evopolctl.sim._closed_loop", ["evopolctl/sim/_closed_loop.c"], optional=True)])
