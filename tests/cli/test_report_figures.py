"""The report's figures as a reader of the paper reads them, checked on their matplotlib
objects (axes labels, legends, limits, patches), drawn through `evopolctl report`."""

import json
from pathlib import Path

import numpy as np
import pytest

from evopolctl.config import load_experiment
from evopolctl.report import figures, study, walking

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "reach-task"


@pytest.fixture
def drawn(monkeypatch) -> dict:
    """Every figure the report draws, by file name: the real save_figure runs, and is watched."""
    figs: dict = {}
    real = figures.save_figure

    def save(fig, path):
        figs[Path(path).name] = fig
        return real(fig, path)

    for module in (figures, walking, study):
        monkeypatch.setattr(module, "save_figure", save)
    return figs


def legend_texts(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_the_convergence_figure_says_reward_and_its_legend_gives_the_knots(run_cli, small_function, db, tmp_path, drawn):
    assert run_cli("compare", str(small_function), "--seeds", "2", "--group", "g", "--db", db)[0] == 0
    code, _, err = run_cli("report", "2", "--out", str(tmp_path / "r"), "--db", db)
    assert code == 0, err
    ax = drawn["convergence.png"].axes[0]
    sp = load_experiment(small_function).schedule
    assert ax.get_ylabel() == "reward" and "return" not in ax.get_ylabel()
    assert legend_texts(ax) == [f"fixed: {sp.knots_to} knots", f"evolving: {sp.knots_from} -> {sp.knots_to} knots ({sp.kind.value})"]


def test_the_report_page_shows_code_not_backticks_and_every_experiment_setting(run_cli, small_function, db, tmp_path):
    assert run_cli("learn", str(small_function), "--db", db)[0] == 0
    run_cli("runs", "note", "1", "redo with `evopolctl compare` <soon>", "--db", db)
    assert run_cli("report", "1", "--out", str(tmp_path / "r"), "--db", db)[0] == 0
    page = (tmp_path / "r" / "index.html").read_text()
    assert "redo with <code>evopolctl compare</code> &lt;soon&gt;" in page and "`" not in page
    settings = page[page.index("<details><summary>Experiment settings"):]
    experiment = load_experiment(small_function)
    for path, value in (("learner.n_iter", experiment.learner.n_iter), ("learner.variance", experiment.learner.variance),
                        ("schedule.kind", experiment.schedule.kind.value), ("task.kind", "function")):
        assert f"<tr><td>{path}</td><td>{value}</td></tr>" in settings, path
    # each figure opens at full size from the page
    assert '<a href="rewards.png"><img src="rewards.png"' in page


def test_traces_png_labels_each_column_of_a_trace(run_cli, db, tmp_path, monkeypatch, drawn):
    monkeypatch.syspath_prepend(str(EXAMPLE))
    exp = tmp_path / "reach.toml"
    exp.write_text((EXAMPLE / "reach.toml").read_text().replace("n_iter = 30", "n_iter = 4")
                   .replace('entry = "reach" ', 'entry = "evopolctl_reach:make_task" '))
    code, _, err = run_cli("learn", str(exp), "--db", db)
    assert code == 0, err
    assert run_cli("report", "1", "--out", str(tmp_path / "r"), "--db", db)[0] == 0
    ax = drawn["traces.png"].axes[0]
    assert ax.get_ylabel() == "path" and legend_texts(ax) == ["path[0]", "path[1]"]
    assert [line.get_label() for line in ax.get_lines()] == ["path[0]", "path[1]"]


@pytest.mark.slow
def test_the_walking_figures_agree_with_summary_json_and_draw_what_they_name(run_cli, walking_store, tmp_path,
                                                                             monkeypatch, drawn):
    monkeypatch.chdir(walking_store)  # its default store
    monkeypatch.delenv("EVOPOL_DB", raising=False)
    out = tmp_path / "r"
    code, _, err = run_cli("report", "2", "--out", str(out), "--no-video")
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    # --no-video: every figure, no video, and the report says why
    assert summary["video"] == "no video: drawn with --no-video" and not (out / "best.gif").exists()
    assert "best.gif" not in (out / "index.html").read_text() and "joint_energy.png" in drawn

    # Fig. 10: one number per panel title, the legend's per joint those of summary.json
    initial, best = drawn["joint_energy.png"].axes[:2]
    assert initial.get_title() == f"initial, rollout 0: {summary['initial_energy']:.2f} J per cycle (sagittal)"
    assert best.get_title() == f"best, rollout {summary['best_rollout']}: {summary['best_energy']:.2f} J per cycle (sagittal)"
    for ax, by_joint in ((initial, summary["initial_energy_by_joint"]), (best, summary["best_energy_by_joint"])):
        assert legend_texts(ax) == [f"{j} {e:.2f} J/cycle" for j, e in by_joint.items()]
    n = summary.get("n_cycles") or load_experiment(walking_store / "walking.toml").task.gait.n_cycles
    assert f"during the {n} measured cycle" in drawn["joint_energy.png"]._suptitle.get_text()

    # the spectrum's y axis spans the data it draws, not decades below it
    ax = drawn["spectrum.png"].axes[0]
    x_top = ax.get_xlim()[1]
    shown = np.concatenate([y[(x > 0) & (x <= x_top)] for x, y in (l.get_data() for l in ax.get_lines())])
    low, high = ax.get_ylim()
    assert shown.min() / 2.5 <= low <= shown.min() and shown.max() <= high <= shown.max() * 2.5

    # Fig. 16, 17: the limit is in the legend
    for name in ("deflection_r_knee.png", "deflection_r_ankle_pitch.png"):
        assert f"limit +-{summary['deflection_limit_deg']:g} deg (deflection_limit_deg)" in legend_texts(drawn[name].axes[0])

    # Fig. 15: a double-support polygon between each two successive footholds of the two feet,
    # the convex hull of both soles; the axes end just past what is drawn
    ax = drawn["zmp.png"].axes[0]
    soles = [p for p in ax.patches if type(p).__name__ == "Rectangle"]
    polygons = [p.get_xy() for p in ax.patches if type(p).__name__ == "Polygon"]
    assert len(soles) >= 4 and len(polygons) >= 2 and "double-support polygons" in legend_texts(ax)
    width, height = soles[0].get_width(), soles[0].get_height()
    for hull in polygons:  # two soles side by side: as wide as both, and at least one sole long
        assert np.ptp(hull[:, 1]) > 1.5 * height and np.ptp(hull[:, 0]) >= width - 1e-9
    x_lo = min(p.get_x() for p in soles)
    x_hi = max(p.get_x() + p.get_width() for p in soles)
    assert min(h[:, 0].min() for h in polygons) == pytest.approx(x_lo) or min(h[:, 0].min() for h in polygons) > x_lo
    assert max(h[:, 0].max() for h in polygons) == pytest.approx(x_hi, abs=1e-6)  # the last step's too
    zmp = next(l for l in ax.get_lines() if l.get_label().startswith("measured ZMP")).get_xydata()
    reference = next(l for l in ax.get_lines() if l.get_label() == "ZMP reference").get_xydata()
    # the line starts where the robot stands, at the reference, not at the first sample's start-up
    # transient (a point up to 16 cm away, stroked across the figure)
    assert np.linalg.norm(zmp[0] - reference[0]) < 0.01 and len(zmp) == len(reference)
    left, right = ax.get_xlim()
    assert left == pytest.approx(min(x_lo, zmp[:, 0].min()) - 0.01, abs=1e-6)
    assert right == pytest.approx(max(x_hi, zmp[:, 0].max()) + 0.01, abs=1e-6)
