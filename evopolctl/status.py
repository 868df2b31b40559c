"""How a rollout ended: :class:`RolloutStatus`, in a module of its own because the store's
domain, the command line's options and completion read it without numpy."""

from __future__ import annotations

from enum import Enum


class RolloutStatus(str, Enum):
    """How a rollout ended; each word has one meaning, everywhere (store, tasks, docs).

    - ``ok``: executed to its end, judged, told to the learner with its reward.
    - ``failed``: the policy's doing (a fall, an unplannable or unsafe gait, a limit reached,
      a pattern the operator skipped): told to the learner with the task's low failure reward.
    - ``aborted``: not the policy's doing (the robot's link dropped, telemetry lost, an e-stop,
      the operator stopped the run): stored with its reason, never told; the run stops and
      ``resume`` asks for the same rollout again.
    """

    OK = "ok"
    ABORTED = "aborted"
    FAILED = "failed"
