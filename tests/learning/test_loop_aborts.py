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

    def __init__(self, params, fail_at: int, reason: str = "connection: dropped 5.0 s into the rollout"):
        super().__init__(params)
        self.calls, self.fail_at, self.reason = 0, fail_at, reason

    def evaluate(self, policies):
        self.calls += 1
        if self.calls == self.fail_at:
            raise RolloutAborted(self.reason)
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


def test_no_rollout_of_a_batch_runs_after_a_fault_and_each_is_stored_before_the_next(tmp_path):
    exp = Experiment(learner=LearnerParams(n_iter=6, batch_size=4))
    task = FaultyOnce(exp.task, fail_at=4, reason="bridge_fault: e-stop")  # the third rollout of the first batch of 4
    with RolloutStore(str(tmp_path / "b.db")) as store:
        run = start_run(store, exp, seed=1)
        with pytest.raises(RunAborted):
            learn(store, run, experiment=exp, task=task)
        assert task.calls == 4  # nothing ran after the fault
        assert store.get_run(run.run_id).n_rollouts == 4  # rollouts 0-2 told and stored, 3 aborted


def test_rewards_that_would_underflow_stay_positive(tmp_path):
    exp = Experiment(learner=LearnerParams(n_iter=3), task={"kind": "function", "k": 1e6})
    with RolloutStore(str(tmp_path / "u.db")) as store:
        run = learn(store, start_run(store, exp, seed=0), experiment=exp)
        assert run.status.value == "finished"
        assert all(0.0 < r.reward for r in store.rollouts(run.run_id))


def test_a_comparison_summary_counts_told_rollouts_only_and_skips_runs_not_started(tmp_path):
    from evopolctl.groups import summarize
    from evopolctl.config import ScheduleKind

    exp = Experiment(learner=LearnerParams(n_iter=8))
    fixed = exp.model_copy(update={"schedule": exp.schedule.model_copy(update={"kind": ScheduleKind.FIXED})})
    with RolloutStore(str(tmp_path / "s.db")) as store:
        clean = start_run(store, exp, seed=0, group="g", variant="evolving")
        learn(store, clean, experiment=exp)
        faulty = start_run(store, exp, seed=1, group="g", variant="evolving")
        with pytest.raises(RunAborted):
            learn(store, faulty, experiment=exp, task=FaultyOnce(exp.task, fail_at=3))
        learn(store, store.get_run(faulty.run_id), experiment=exp)
        start_run(store, fixed, seed=0, group="g", variant="fixed")  # planned, never started
        doc = summarize(store, "g")
        finals = [store.rollouts(r)[-1].reward for r in (clean.run_id, faulty.run_id)]
    evolving = doc["variants"]["evolving"]
    assert len(evolving["mean"]) == 9  # the aborted attempt is not a rollout of the curve
    assert evolving["final_mean"] == pytest.approx(np.mean(finals))
    assert "fixed" not in doc["variants"]


@pytest.mark.parametrize("variant", ["cma", "sweep"])
def test_an_interrupted_baseline_run_resumes_by_replay_to_the_uninterrupted_run(variant, tmp_path):
    exp = Experiment(learner=LearnerParams(n_iter=20))
    with RolloutStore(str(tmp_path / "r.db")) as store:
        whole = start_run(store, exp, seed=4, group="g", variant=variant, sweep_points=12)
        learn(store, whole, experiment=exp)
        cut = start_run(store, exp, seed=4, group="h", variant=variant, sweep_points=12)
        learn(store, cut, experiment=exp, max_rollouts=5)
        assert store.get_run(cut.run_id).status.value == "interrupted"
        with pytest.raises(RunAborted):  # an abort in between is not told, and replay skips it
            learn(store, store.get_run(cut.run_id), experiment=exp, task=FaultyOnce(exp.task, fail_at=3))
        learn(store, store.get_run(cut.run_id), experiment=exp)
        got = [r[1:] for r in rollouts(store, cut.run_id) if r[1] != "aborted"]
        assert got == [r[1:] for r in rollouts(store, whole.run_id)]
        assert store.get_run(cut.run_id).status.value == "finished"
