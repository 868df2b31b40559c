"""COMAN hardware adapter: the bridge protocol, the robot executor, the emulator (docs/hardware.md).

- :mod:`~evopolctl.robot.protocol`: length-prefixed msgpack messages, capabilities, channels.
- :mod:`~evopolctl.robot.auth`: the shared secret and its challenge-response.
- :mod:`~evopolctl.robot.safety`: checks a pattern must pass before it is sent.
- :mod:`~evopolctl.robot.client`: one session with a bridge, the checked telemetry stream.
- :mod:`~evopolctl.robot.adapter`: :class:`RobotExecutor`, the hardware Executor.
- :mod:`~evopolctl.robot.operator`: run / skip / abort before each rollout.
- :mod:`~evopolctl.robot.bridge`, :mod:`~evopolctl.robot.emulator`, :mod:`~evopolctl.robot.faults`:
  the robot side, backed here by the MuJoCo model, with faults to inject.
"""

from evopolctl.robot.adapter import RobotExecutor
from evopolctl.robot.errors import AbortCode, RobotAborted
from evopolctl.robot.operator import AutoConfirm, ConsolePrompt, Decision, operator_for

__all__ = ["AbortCode", "AutoConfirm", "ConsolePrompt", "Decision", "RobotAborted", "RobotExecutor", "operator_for"]
