"""Baselines: the CMA-ES learner (ask/tell over the `cma` package) and the constant sweep."""

import math

import numpy as np
import pytest

from evopolctl.comparison import run_comparison
from evopolctl.groups import summarize
from evopolctl.learners.sweep import ConstantSweep
from evopolctl.config import validate_experiment
from evopolctl.learners.cmaes import CMAES
from evopolctl.store.store import RolloutStore

pytest.importorskip("cma")


def reward(params: np.ndarray) -> float:
    return math.exp(-10 * float(np.sum((params - 0.7) ** 2)))


def test_cmaes_has_powers_run_structure_and_improves(tmp_path):
    learner = CMAES(seed=3, n_rollouts=60, initial=0.5, n_knots=5, cyclic=True, sigma0=0.1)
    seen = []
    while not learner.done:
        c = learner.ask()
        assert learner.ask() is c  # asking again before the tell gives the same rollout
        assert c.params.shape == (1, 5) and c.params[0, -1] == c.params[0, 0]
        assert ((c.params >= 0) & (c.params <= 1)).all()
        r = reward(c.params)
        learner.tell(c, r)
        seen.append((c, r))
    assert np.allclose(seen[0][0].params, 0.5) and seen[0][0].noiseless
    best = max(seen[:-1], key=lambda x: x[1])
    assert seen[-1][0].noiseless and np.array_equal(seen[-1][0].params, best[0].params)
    assert best[1] > 2 * seen[0][1]
    assert learner.state()["algorithm"] == "cma"


def test_cmaes_is_deterministic_per_seed():
    def run(seed):
        learner, out = CMAES(seed=seed, n_rollouts=20, initial=0.5, n_knots=4, sigma0=0.1), []
        while not learner.done:
            c = learner.ask()
            learner.tell(c, reward(c.params))
            out.append(c.params)
        return np.stack(out)

    assert np.array_equal(run(1), run(1)) and not np.array_equal(run(1), run(2))


def test_the_sweep_starts_at_the_initial_value_and_covers_the_range():
    sweep = ConstantSweep(5, 0.5, 3, cyclic=True)
    assert sweep.values.tolist() == [0.5, 0.0, 0.25, 0.75, 1.0]
    assert ConstantSweep(4, 0.5, 3).values.tolist() == pytest.approx([0.5, 0.0, 1 / 3, 2 / 3, 1.0])


def test_a_comparison_with_every_variant_keeps_the_paper_keys(tmp_path):
    exp = validate_experiment({"learner": {"n_iter": 10}, "schedule": {"knots_to": 8}, "task": {"kind": "function"}})
    with RolloutStore(str(tmp_path / "s.db")) as store:
        doc = run_comparison(store, exp, seeds=2, variants=("fixed", "evolving", "cma", "sweep"), sweep_points=5,
                             group="g")
        assert set(doc["variants"]) == {"fixed", "evolving", "cma", "sweep"}
        for v in ("fixed", "evolving"):
            assert {"final_mean", "final_std", "mean", "std"} <= set(doc["variants"][v])
        assert len(doc["variants"]["cma"]["runs"]) == 2 and len(doc["variants"]["sweep"]["runs"]) == 1
        cma_run = store.get_run(doc["variants"]["cma"]["runs"][0])
        assert cma_run.n_rollouts == 11 and cma_run.resolution == 8
        assert summarize(store, "g")["variants"].keys() == doc["variants"].keys()


def test_the_cma_baseline_steps_with_cma_sigma0_or_powers_exploration():
    from evopolctl.learners.factory import make_learner
    from evopolctl.tasks.function import FunctionTask

    doc = {"learner": {"variance": 0.04}, "schedule": {"knots_from": 4, "knots_to": 8}}
    default = validate_experiment(doc)
    tuned = validate_experiment({**doc, "learner": {"variance": 0.04, "cma_sigma0": 0.05}})
    for experiment, sigma in ((default, 0.2), (tuned, 0.05)):
        learner = make_learner("cma", experiment, FunctionTask(experiment.task), 0, 21)
        assert learner.es.sigma0 == pytest.approx(sigma)
