"""The bounds of what an experiment may ask for (docs/cli.md lists them): beyond these a run
would take days or exhaust memory, so they are refused before a run is created."""

from __future__ import annotations

MAX_ITERATIONS = 100_000
MAX_BATCH_SIZE = 1_000
MAX_ROLLOUTS = 1_000_000
MAX_KNOTS = 1_000
MAX_SAMPLES = 100_000
MAX_ITEMS = 1_000
#: Steps of a gymnasium episode (its open-loop actions are planned for every step at once).
MAX_EPISODE_STEPS = 100_000
#: Seconds the code of a python or gymnasium task may take for one rollout (task.timeout).
MAX_TASK_TIMEOUT_S = 86_400.0
#: The largest seed the store keeps (a signed 64-bit integer).
MAX_SEED = 2**63 - 1
#: Most seeds per variant, and constant values of the constant-policy baseline, that one `compare` runs.
MAX_SEEDS = 1_000
MAX_SWEEP_POINTS = 1_000
#: The fewest knots of a policy, open (False) and cyclic (True): a cyclic spline's first knot
#: is its last, so two would leave one free value (evopolctl.policy.SplinePolicy refuses fewer).
MIN_KNOTS = {False: 2, True: 3}
