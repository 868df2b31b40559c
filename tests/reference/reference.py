"""Snapshots of stored runs and of the walking feed-forward, to prove that a change to the
execution path or the store changes no result.

    python -m tests.reference.reference      # rewrites reference.json and feedforward.npz

The reference files were made from the branch head before any speed work (f76a3ad), and made
again, on purpose, when the model changed (issue 11: URDF inertials, the planner placing the
model's whole-body CoM, friction compensation, the new height range). Run it again only for a
change that is meant to change results, and say so in the commit.

The files hold numbers to the last bit of the mujoco, numpy and scipy they were made with
(``versions`` in reference.json); CI installs those from .ci/constraints.txt.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from evopolctl.config import load_experiment
from evopolctl.loop import learn, start_run
from evopolctl.policy import SplinePolicy
from evopolctl.store import RolloutStore

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
REFERENCE = HERE / "reference.json"
FEEDFORWARD = HERE / "feedforward.npz"
#: The runs of the reference: experiment 1 in full and the short walking experiment.
EXPERIMENTS = ("function.toml", "walking-short.toml")
#: Metrics that are wall-clock times, so differ between any two runs.
WALL_CLOCK = frozenset({"wall_time_s", "realtime_factor"})
#: Every this many rows of the feed-forward arrays are kept (the whole arrays are hashed).
FF_STRIDE = 97
#: The libraries whose last digits the reference holds.
PINNED = ("mujoco", "numpy", "scipy")
CONSTRAINTS = REPO / ".ci" / "constraints.txt"


def installed_versions() -> dict[str, str]:
    """The installed version of each library in :data:`PINNED`."""
    from importlib.metadata import version

    return {name: version(name) for name in PINNED}


def constraint_pins() -> dict[str, str]:
    """``name==version`` lines of .ci/constraints.txt, by lower-case name."""
    pins = {}
    for line in CONSTRAINTS.read_text().splitlines():
        if "==" in line and not line.lstrip().startswith("#"):
            name, _, ver = line.partition("==")
            pins[name.strip().lower()] = ver.strip()
    return pins


def version_note(made_with: dict[str, str]) -> str:
    """Why a reference may differ: the versions it was made with against those installed."""
    now = installed_versions()
    if now == made_with:
        return "the installed mujoco, numpy and scipy are those the reference was made with"
    return (f"the reference was made with {made_with}, installed are {now}: install with "
            f"pip install -e '.[test]' -c .ci/constraints.txt")


def trace_hash(array: np.ndarray) -> str:
    """SHA-256 of a trace's dtype, shape and bytes."""
    a = np.ascontiguousarray(array)
    return hashlib.sha256(f"{a.dtype.str}{a.shape}".encode() + a.tobytes()).hexdigest()


def _without_wall_clock(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_wall_clock(v) for k, v in value.items() if k not in WALL_CLOCK}
    return value


def run_snapshot(toml: str) -> dict:
    """Everything stored of a fresh run of ``runs/<toml>`` but times: per rollout its knots,
    reward, energy, status, reason, metrics and the hash of every trace; the last learner state
    and the re-parametrizations."""
    experiment = load_experiment(REPO / "runs" / toml)
    with tempfile.TemporaryDirectory() as tmp, RolloutStore(str(Path(tmp) / "ref.db")) as store:
        run = start_run(store, experiment)
        learn(store, run, experiment=experiment)
        rollouts = []
        for r in store.rollouts(run.run_id):
            traces = store.traces(run.run_id, r.index)
            rollouts.append({
                "index": r.index, "iteration": r.iteration, "resolution": r.resolution,
                "knots": r.knots.tolist(), "reward": r.reward, "energy": r.energy,
                "status": r.status.value, "reason": r.reason, "executor": r.executor,
                "noiseless": r.noiseless, "metrics": _without_wall_clock(r.metrics),
                "traces": {name: trace_hash(v) for name, v in traces.items()},
            })
        refits = [{"rollout_index": p.rollout_index, "resolution": p.resolution, "knots": p.knots.tolist(),
                   "error": p.error, "iteration": p.iteration} for p in store.reparametrizations(run.run_id)]
        return {"rollouts": rollouts, "state": store.latest_state(run.run_id), "reparametrizations": refits}


def feedforward_arrays() -> dict[str, np.ndarray]:
    """The drive references of the short walking experiment's nominal gait (the sim grid)."""
    from evopolctl.sim.executor import MujocoExecutor, _on_sim_grid
    from evopolctl.sim.feedforward import inverse_dynamics
    from evopolctl.tasks.walking import WalkingTask

    task = WalkingTask(load_experiment(REPO / "runs" / "walking-short.toml").task)
    pattern = task.plan(SplinePolicy(task.initial(4)[0], cyclic=True))
    ex = task.executor
    assert isinstance(ex, MujocoExecutor)
    cm = ex.model
    plan = _on_sim_grid(pattern, cm.timestep)
    ref = inverse_dynamics(cm, plan.waist, plan.joints, plan.contact, plan.zmp, cm.timestep)
    return {name: getattr(ref, name) for name in ref.__dataclass_fields__}


def main() -> None:
    doc = {toml: run_snapshot(toml) for toml in EXPERIMENTS}
    ff = feedforward_arrays()
    doc["feedforward_hashes"] = {name: trace_hash(v) for name, v in ff.items()}
    doc["versions"] = installed_versions()
    REFERENCE.write_text(json.dumps(doc, sort_keys=True, separators=(",", ":")) + "\n")
    np.savez_compressed(FEEDFORWARD, **{name: v[::FF_STRIDE] for name, v in ff.items()},
                        **{f"{name}_shape": np.array(v.shape) for name, v in ff.items()})


if __name__ == "__main__":
    main()
