"""A rollout aborted by a fault: stored with its reason, never told, the run resumable."""

import numpy as np
import pytest

from evopolctl.config import Experiment, LearnerParams
from evopolctl.errors import RolloutAborted
from evopolctl.loop import RunAborted, learn, start_run
from evopolctl.store import RolloutStore
from evopolctl.tasks.function import FunctionTask


class FaultyOnce(FunctionTask):
    """Experiment 1, with a fault on the n-th evaluation (as a dropped robot link would)."""

    def __init__(self, params, fail_at: int):
        super().__init__(params)
        self.calls, self.fail_at = 0, fail_at

    def evaluate(self, policies):
        self.calls += 1
        if self.calls == self.fail_at:
            raise RolloutAborted("connection: dropped 5.0 s into the rollout")
        return super().evaluate(policies)


EXP = Experiment(learner=LearnerParams(n_iter=25))


def rollouts(store, run_id):
    return [(r.index, r.status.value, r.reward, r.knots.tolist()) for r in store.rollouts(run_id)]


def test_an_aborted_rollout_is_stored_not_told_and_the_resumed_run_asks_for_it_again(tmp_path):
    with RolloutStore(str(tmp_path / "ref.db")) as store:
        run = start_run(store, EXP, seed=3)
        learn(store, run, experiment=EXP, task=FunctionTask(EXP.task))
        reference = rollouts(store, run.run_id)

    with RolloutStore(str(tmp_path / "abort.db")) as store:
        run = start_run(store, EXP, seed=3)
        with pytest.raises(RunAborted, match="rollout 10 of run 1 was aborted: connection: dropped"):
            learn(store, run, experiment=EXP, task=FaultyOnce(EXP.task, fail_at=11))
        info = store.get_run(run.run_id)
        assert info.status.value == "interrupted" and info.n_rollouts == 11
        aborted = store.rollout(run.run_id, 10)
        assert aborted.status.value == "aborted" and aborted.reason.startswith("connection")
        assert np.isnan(aborted.reward)
        # the state stored with the aborted rollout is the state before it: nothing was told
        assert store.latest_state(run.run_id)["n_told"] == 10

        learn(store, store.get_run(run.run_id), experiment=EXP, task=FunctionTask(EXP.task))
        got = rollouts(store, run.run_id)
    # the aborted attempt stays in the store; every told rollout is the uninterrupted run's
    told = [g for g in got if g[1] != "aborted"]
    assert [g[1:] for g in told] == [r[1:] for r in reference]
    assert got[10][3] == got[11][3]  # the same candidate was executed again
    metrics = store_metrics(tmp_path / "abort.db")
    assert metrics[11]["learner_index"] == 10


def store_metrics(path):
    with RolloutStore(str(path), create=False) as store:
        return {r.index: r.metrics for r in store.rollouts(1)}
