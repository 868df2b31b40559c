"""The library API: import evopolctl, then learn, resume and compare with a task object."""

import subprocess
import sys

import numpy as np
import pytest

import evopolctl
from evopolctl import Outcome
from evopolctl.config import Experiment, LearnerParams, ScheduleParams
from evopolctl.errors import BadInput, ResumeRefused

from tests.cli.conftest import cli


class Bump:
    """A one-spline task written in a notebook: reward the closeness to a bump."""

    dims = 1
    cyclic = False

    def __init__(self, centre=0.4):
        self.t = np.linspace(0.0, 1.0, 60)
        self.goal = 0.3 + 0.4 * np.exp(-((self.t - centre) / 0.15) ** 2)

    def initial(self, n_knots):
        return np.full(n_knots, 0.5)  # (n_knots,) is taken for one spline

    def evaluate(self, policies):
        error = float(np.mean((policies[0](self.t) - self.goal) ** 2))
        return Outcome(reward=float(np.exp(-20 * error)), metrics={"mse": error})


EXPERIMENT = Experiment(learner=LearnerParams(n_iter=12), schedule=ScheduleParams(knots_from=3, knots_to=7))


def rows(store, run_id):
    return [(r.index, r.reward, r.knots.tolist()) for r in store.rollouts(run_id)]


@pytest.mark.slow
def test_import_evopolctl_is_light_and_gives_the_api_on_first_use():
    code = ("import sys, evopolctl; heavy = [m for m in ('numpy', 'sqlalchemy', 'pydantic', 'evopolctl.api') "
            "if m in sys.modules]; print(heavy); from evopolctl import learn, resume, compare, open_store, Outcome, "
            "Task; print(learn.__module__, Task.__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[:2] == ["[]", "evopolctl.api Task"]


def test_a_task_object_learns_and_resumes_from_python_to_the_uninterrupted_run(tmp_path):
    with evopolctl.open_store(str(tmp_path / "s.db")) as store:
        whole = evopolctl.learn(EXPERIMENT, Bump(), db=store, seed=3)
        cut = evopolctl.learn(EXPERIMENT, Bump(), db=store, seed=3, rollouts=5)
        assert cut.status.value == "interrupted" and cut.n_rollouts == 5
        done = evopolctl.resume(cut.run_id, Bump(), db=store)
        assert done.status.value == "finished" and rows(store, done.run_id) == rows(store, whole.run_id)
        assert whole.best_reward > store.rollouts(whole.run_id)[0].reward  # it learned
        source = whole.config["task"]
        assert source["label"].endswith("test_api:Bump") and source["entry"] is None
        assert store.rollout(whole.run_id, 0).executor == source["label"]  # the default executor name


@pytest.mark.slow
def test_a_run_of_a_task_object_is_resumed_from_python_only(tmp_path):
    db = str(tmp_path / "s.db")
    run = evopolctl.learn(EXPERIMENT, Bump(), db=db, rollouts=3)
    proc = cli("resume", str(run.run_id), "--db", db, check=2)
    assert "learned a task object handed in from Python" in proc.stderr and "test_api:Bump" in proc.stderr
    with pytest.raises(ResumeRefused, match="handed in from Python"):
        evopolctl.resume(run.run_id, db=db)


def test_a_task_object_is_not_sent_to_workers_and_does_not_replace_a_named_task(tmp_path):
    with pytest.raises(BadInput, match="a task object cannot be sent to them"):
        evopolctl.learn(EXPERIMENT, Bump(), db=str(tmp_path / "s.db"), workers=2)
    named = EXPERIMENT.model_copy(update={"task": EXPERIMENT.task}).model_validate(
        {"task": {"kind": "obstacles"}, "learner": {"n_iter": 5}})
    with pytest.raises(BadInput, match="the experiment's task is 'obstacles' and a task object was given"):
        evopolctl.learn(named, Bump(), db=str(tmp_path / "s.db"))
    with pytest.raises(BadInput, match="Bump, which is not a task: it has no evaluate"):
        evopolctl.learn(EXPERIMENT, type("Bump", (), {"dims": 1, "cyclic": False, "initial": 0})(),
                        db=str(tmp_path / "s.db"))


def test_compare_takes_a_task_object_and_summarises_from_the_store(tmp_path):
    doc = evopolctl.compare(EXPERIMENT, Bump(), db=str(tmp_path / "s.db"), seeds=2, group="bump")
    assert set(doc["variants"]) == {"fixed", "evolving"} and doc["variants"]["evolving"]["seeds"] == [0, 1]
    assert doc["variants"]["evolving"]["final_resolution"] == [7]
