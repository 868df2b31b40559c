"""The walking report of a short run with a sweep: every figure, the summary's numbers, the video."""

import json

import numpy as np
import pytest

from evopolctl.comparison import run_comparison
from evopolctl.config import load_experiment
from evopolctl.report import render
from evopolctl.report.summary import build_report
from evopolctl.report.walking import spectrum
from evopolctl.store.store import RolloutStore

from tests.walking.conftest import short_toml

pytestmark = pytest.mark.slow

FIGURES = ("energy.png", "com.png", "joint_energy.png", "zmp.png", "deflection_r_knee.png",
           "deflection_r_ankle_pitch.png", "spectrum.png", "sweep.png", "comparison.png", "rewards.png")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    exp = load_experiment(short_toml(tmp, n_iter=5))
    with RolloutStore(str(tmp / "s.db")) as store:
        run_comparison(store, exp, seeds=1, variants=("evolving", "sweep"), sweep_points=3, group="g")
        run = store.get_run(1)
        render.BACKENDS = ("no-such-gl",)  # the video's fallback; the real renderer is tested below
        try:
            summary = build_report(store, run, tmp / "out")
        finally:
            render.BACKENDS = ("egl", "osmesa")
        traces = store.traces(1, summary["best_rollout"])
    return tmp / "out", summary, traces


def test_every_figure_is_drawn_and_indexed(report):
    out, _, _ = report
    index = (out / "index.html").read_text()
    for name in FIGURES:
        assert (out / name).stat().st_size > 1000, name
        assert name in index


def test_the_summary_has_the_must_hold_numbers(report):
    out, summary, _ = report
    assert json.loads((out / "summary.json").read_text()) == summary
    assert summary["initial_energy"] > 0 and summary["best_energy"] <= summary["initial_energy"]
    assert summary["saving_vs_initial"] == pytest.approx(1 - summary["best_energy"] / summary["initial_energy"])
    assert 0 <= summary["best_rollout"] < 6
    assert summary["best_constant"]["energy"] > 0
    lo, hi = summary["resonance_band_hz"]
    assert 3 < lo <= hi < 20
    assert summary["dominant_in_resonance_band"] == (lo <= summary["dominant_frequency_hz"] <= hi)
    assert summary["best_max_deflection_deg"] < summary["deflection_limit_deg"]
    assert summary["heel_strike_phases"] == pytest.approx([0.3846, 0.8846], abs=1e-3)
    assert summary["video"].startswith("no video:") and "no-such-gl" in summary["video"]


def test_the_spectrum_finds_a_sine_between_bins():
    dt = 0.01
    t = np.arange(0, 5.2, dt)
    freq, amp = spectrum(0.3 + 0.002 * np.sin(2 * np.pi * 1.54 * t), dt)
    assert freq[np.argmax(amp)] == pytest.approx(1.54, abs=0.02)
    assert amp.max() == pytest.approx(0.002, rel=0.05)


def test_the_best_rollout_renders_to_a_gif_where_offscreen_gl_exists(report, tmp_path):
    _, _, traces = report
    short = {k: v[:60] for k, v in traces.items() if k in ("t", "waist_pos", "waist_rpy", "link_angle", "deflection")}
    message = render.render_rollout(short, tmp_path / "best.gif", fps=10)
    if message is not None:
        pytest.skip(message)
    assert (tmp_path / "best.gif").read_bytes()[:6] in (b"GIF87a", b"GIF89a")


@pytest.mark.parametrize("kind", ["function", "walking"])
def test_report_of_a_run_whose_first_rollout_was_aborted_counts_told_rollouts_only(kind, tmp_path):
    """The first stored rollout is an aborted attempt (a fault before anything ran): the report
    draws the told rollouts; its baseline is the first told one, never the aborted attempt."""
    from evopolctl.cli import main
    from evopolctl.config import Experiment, LearnerParams
    from evopolctl.errors import RolloutAborted
    from evopolctl.loop import RunAborted, learn, start_run
    from evopolctl.tasks import make_task

    exp = (load_experiment(short_toml(tmp_path, n_iter=3)) if kind == "walking"
           else Experiment(learner=LearnerParams(n_iter=6)))
    healthy = make_task(exp)

    class FaultFirst:
        dims, cyclic, name, executor_name = healthy.dims, healthy.cyclic, healthy.name, "test bench"
        initial = healthy.initial

        def evaluate(self, policies):
            raise RolloutAborted("connection: refused before the rollout started")

    db = str(tmp_path / "a.db")
    with RolloutStore(db) as store:
        run = start_run(store, exp, seed=2)
        with pytest.raises(RunAborted):
            learn(store, run, experiment=exp, task=FaultFirst())
        learn(store, store.get_run(run.run_id), experiment=exp, task=healthy)
        first = store.rollout(run.run_id, 0)
        assert first.status.value == "aborted" and first.executor == "test bench"
    main(["report", str(run.run_id), "--db", db, "--out", str(tmp_path / "r"), "--no-video"])
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["n_aborted"] == 1 and summary["n_rollouts"] == exp.learner.n_rollouts + 1
    if kind == "walking":
        with RolloutStore(db, create=False) as store:
            assert summary["initial_energy"] == store.rollout(run.run_id, 1).energy
