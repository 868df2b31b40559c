"""One learner contract (evopolctl.learners.base), held by every learner, driven through
ask_batch as the loop drives it."""

from __future__ import annotations

import json

import numpy as np
import pytest
import sqlalchemy as sa

from evopolctl.config import validate_experiment
from evopolctl.errors import EvopolError, ResumeRefused
from evopolctl.learners.base import Capability
from evopolctl.learners.factory import learner_class, make_learner
from evopolctl.loop import learn, start_run
from evopolctl.runs import variant_experiment
from evopolctl.store import RolloutStore
from evopolctl.tasks.function import FunctionTask

pytest.importorskip("cma")

EXPERIMENT = validate_experiment({"learner": {"n_iter": 12, "batch_size": 1, "variance": 0.02},
                                  "schedule": {"kind": "linear", "knots_from": 4, "knots_to": 8}})
BATCHED = validate_experiment({"learner": {"n_iter": 6, "batch_size": 3, "variance": 0.02},
                               "schedule": {"kind": "linear", "knots_from": 4, "knots_to": 8}})
LEARNERS = [("evolving", EXPERIMENT), ("evolving", BATCHED), ("cma", EXPERIMENT), ("sweep", EXPERIMENT)]
IDS = ["power", "power-batch-3", "cma", "sweep"]


def _learner(variant, experiment, seed=3):
    return make_learner(variant, experiment, FunctionTask(experiment.task), seed, sweep_points=7)


def _reward(candidate) -> float:
    return float(np.exp(-np.sum((candidate.params - 0.3) ** 2)))


def _drive(learner, experiment):
    """The loop's way: ask a batch, tell it in index order (growing where the learner grows)."""
    from evopolctl.learners.schedules import next_resolution

    asked = []
    while not learner.done:
        batch = learner.ask_batch()
        assert batch and [c.index for c in batch] == list(range(learner.n_told, learner.n_told + len(batch)))
        for candidate in batch:
            asked.append(candidate)
            if learner.tell(candidate, _reward(candidate), candidate.index) and \
                    learner.capabilities & Capability.GROWS:
                learner.grow(next_resolution(experiment.schedule, learner.progress()))
    return asked


@pytest.mark.parametrize(("variant", "experiment"), LEARNERS, ids=IDS)
def test_every_learner_asks_each_rollout_once_in_order_within_bounds(variant, experiment):
    learner = _learner(variant, experiment)
    asked = _drive(learner, experiment)
    assert [c.index for c in asked] == list(range(learner.n_rollouts))
    for c in asked:
        assert c.params.ndim == 2 and c.params.min() >= 0.0 and c.params.max() <= 1.0
        assert len(c.policies) == c.params.shape[0] and c.resolution == c.params.shape[1]
    assert learner.best.reward == max(_reward(c) for c in asked)
    assert json.loads(json.dumps(learner.state()))["algorithm"] in ("power", "cma", "sweep")
    with pytest.raises(EvopolError, match="no rollout left"):
        learner.ask_batch()


@pytest.mark.parametrize(("variant", "experiment"), LEARNERS, ids=IDS)
def test_every_learner_refuses_a_tell_out_of_order_twice_or_not_asked(variant, experiment):
    learner = _learner(variant, experiment)
    first = learner.ask_batch()[0]
    other = _learner(variant, experiment).ask_batch()[0]  # equal, but not what this learner asked
    with pytest.raises(EvopolError, match="tell\\(\\) expects rollout 0 as asked"):
        learner.tell(other, 0.5)
    learner.tell(first, 0.5)
    with pytest.raises(EvopolError, match="tell\\(\\) expects rollout 1 as asked"):
        learner.tell(first, 0.5)


@pytest.mark.parametrize(("variant", "experiment"), LEARNERS, ids=IDS)
@pytest.mark.parametrize("reward", [float("nan"), float("inf"), 0.0, -1.0])
def test_every_learner_refuses_a_reward_that_is_not_finite_and_positive(variant, experiment, reward):
    learner = _learner(variant, experiment)
    candidate = learner.ask_batch()[0]
    with pytest.raises(EvopolError, match="needs positive rewards; rollout 0 returned"):
        learner.tell(candidate, reward)
    learner.tell(candidate, 0.5)  # the refused tell changed nothing
    assert learner.n_told == 1


def _learned(db: str, variant, experiment, *, stop_after: int | None = None) -> list[np.ndarray]:
    """The knots of a run of ``variant`` in a real store, learned through loop.learn in one go,
    or stopped after ``stop_after`` rollouts and resumed (a new learner: restored or replayed)."""
    with RolloutStore(db) as store:
        run = start_run(store, variant_experiment(experiment, variant), seed=3, source=None, variant=variant,
                        sweep_points=7)
        if stop_after is not None:
            learn(store, run, max_rollouts=stop_after)
        learn(store, store.get_run(run.run_id))
        return [np.asarray(r.knots) for r in store.rollouts(run.run_id)]


@pytest.mark.parametrize(("variant", "experiment"), LEARNERS, ids=IDS)
def test_every_learner_resumes_as_it_declares_and_continues_the_same_run(variant, experiment, tmp_path):
    """From its stored state (RESTORES: PoWER) or by replay (the baselines): the rollouts after
    the resume are the uninterrupted run's, bit for bit."""
    assert bool(learner_class(variant).capabilities & Capability.RESTORES) == (variant == "evolving")
    whole = _learned(str(tmp_path / "whole.db"), variant, experiment)
    resumed = _learned(str(tmp_path / "resumed.db"), variant, experiment, stop_after=4)
    assert len(whole) == len(resumed) == _learner(variant, experiment).n_rollouts
    assert all(np.array_equal(a, b) for a, b in zip(whole, resumed))


def test_a_cma_run_replayed_under_another_cma_version_is_refused(tmp_path):
    db = str(tmp_path / "s.db")
    with RolloutStore(db) as store:
        run = start_run(store, EXPERIMENT, seed=3, source=None, variant="cma")
        learn(store, run, max_rollouts=2)
        assert store.latest_state(run.run_id)["replays"] == _learner("cma", EXPERIMENT).replays
    engine = sa.create_engine(f"sqlite:///{db}")
    with engine.begin() as c:  # as if the rollouts were made under another cma
        for rid, state in c.execute(sa.text("SELECT id, state FROM learner_states")).all():
            c.execute(sa.text("UPDATE learner_states SET state = :s WHERE id = :i"),
                      {"s": json.dumps({**json.loads(state), "replays": "cma 0.0.1"}), "i": rid})
    engine.dispose()
    with RolloutStore(db, create=False) as store:
        with pytest.raises(ResumeRefused, match="made by cma 0.0.1; this environment has cma .*install cma==0.0.1"):
            learn(store, store.get_run(run.run_id))
        assert len(store.rollouts(run.run_id)) == 2
