"""A real tiny stiffness study (runs/walking-short.toml, two stiffnesses, two seeds, a 3-point
sweep): its summary against numbers recomputed here from the stored rollouts, the `study`
command, the report's study figures, continuing the study, and resuming one of its runs."""

import json
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from evopolctl.config import load_experiment
from evopolctl.gait import plan_gait
from evopolctl.runs import with_overrides
from evopolctl.sim.modes import standing_modes
from evopolctl.spectrum import dominant_frequency
from evopolctl.store.domain import RolloutStatus
from evopolctl.store.store import RolloutStore
from evopolctl.study import summarize_study

from tests.walking.conftest import WALKING_SHORT, short_toml

pytestmark = pytest.mark.slow

STUDY = "tiny"
#: 5 rollouts per learned run; a small exploration variance, so some seed beats its initial gait.
N_ITER, VARIANCE = 4, 0.004


def cli(*args: str, check: int | None = 0) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "evopolctl.cli", *args], capture_output=True, text=True, timeout=600)
    if check is not None:
        assert proc.returncode == check, f"exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc


def compare_args(file, db) -> list[str]:
    return ["compare", str(file), "--variants", "evolving,sweep", "--seeds", "2", "--sweep-points", "3",
            "--sweep-param", "sim.spring_stiffness=156,2000", "--group", STUDY, "--db", str(db)]


def fingerprint(db) -> dict[str, tuple]:
    """Every run of the store by name: its status and its rollouts (index, status, energy, knots)."""
    with RolloutStore(str(db), create=False) as store:
        return {run.name: (run.status.value, [(r.index, r.status.value, r.energy, tuple(np.asarray(r.knots).ravel()))
                                              for r in store.rollouts(run.run_id)]) for run in store.list_runs()}


@pytest.fixture(scope="module")
def experiment_file(tmp_path_factory):
    path = short_toml(tmp_path_factory.mktemp("study"), n_iter=N_ITER)
    text = path.read_text()
    assert "variance = 0.04 " in text
    path.write_text(text.replace("variance = 0.04 ", f"variance = {VARIANCE} ", 1))
    return path


@pytest.fixture(scope="module")
def study_db(experiment_file, tmp_path_factory):
    db = tmp_path_factory.mktemp("study-db") / "store.db"
    proc = cli(*compare_args(experiment_file, db))
    assert f"next: evopolctl study {STUDY} --db {db}" in proc.stderr
    return db


# -- recomputed here, from the stored rollouts, without evopolctl.study --------------------------

def energy_under(metric: str, r) -> float:
    m = r.metrics
    return {"reward": m["energy_per_cycle"], "ideal": m["energy_variants"]["ideal"],
            "all_drives": sum(m["energy_by_joint"].values())}[metric]


def expected_points(db) -> dict[float, dict]:
    """Per stiffness: the sweep's best constant per metric, and each evolving seed's numbers."""
    points: dict[float, dict] = {}
    with RolloutStore(str(db), create=False) as store:
        for run in store.list_runs():
            stiffness = run.config["overrides"]["task.sim.spring_stiffness"]
            point = points.setdefault(stiffness, {"seeds": {}})
            rollouts = store.rollouts(run.run_id, told=True)
            ok = [r for r in rollouts if r.status is RolloutStatus.OK]
            if run.config["variant"] == "sweep":
                point["constant"] = {m: min(energy_under(m, r) for r in ok) for m in ("reward", "ideal", "all_drives")}
                least = min(ok, key=lambda r: r.metrics["energy_per_cycle"])
                point["constant_deflection"] = least.metrics["max_deflection_deg"]
                point["constant_spring"] = least.metrics["spring_energy_per_cycle"]
                continue
            best = min(ok, key=lambda r: (r.metrics["energy_per_cycle"], r.index))
            point["seeds"][run.seed] = {
                "best": best, "run": run.run_id, "baseline": rollouts[0].metrics["energy_per_cycle"],
                "traces": store.traces(run.run_id, best.index)}
    return points


def check_summary(study_db, experiment_file) -> dict:
    """Assert that the study's summary has the numbers :func:`expected_points` recomputes; returns it."""
    with RolloutStore(str(study_db), create=False) as store:
        doc = summarize_study(store, STUDY)
    expected = expected_points(study_db)
    assert [p["overrides"] for p in doc["points"]] == [{"task.sim.spring_stiffness": 156},
                                                         {"task.sim.spring_stiffness": 2000}]
    for point in doc["points"]:
        want = expected[point["overrides"]["task.sim.spring_stiffness"]]
        assert point["unfinished"] == [] and list(point["variants"]) == ["evolving"]
        for metric, energy in want["constant"].items():
            assert point["best_constant"][metric]["energy"] == pytest.approx(energy, rel=1e-12)
        assert point["best_constant"]["max_deflection_deg"] == pytest.approx(want["constant_deflection"])
        assert point["best_constant"]["spring_energy_per_cycle"] == pytest.approx(want["constant_spring"])
        v = point["variants"]["evolving"]
        assert v["seeds"] == [0, 1]
        for s in v["per_seed"]:
            w = want["seeds"][s["seed"]]
            best = w["best"]
            assert (s["run"], s["best_rollout"]) == (w["run"], best.index)
            assert s["baseline_energy"] == pytest.approx(w["baseline"])
            assert s["best_energy"] == pytest.approx(best.metrics["energy_per_cycle"])
            assert s["saving_vs_initial"] == pytest.approx(1 - best.metrics["energy_per_cycle"] / w["baseline"])
            for metric, constant in want["constant"].items():
                assert s["saving_vs_best_constant"][metric] == pytest.approx(1 - energy_under(metric, best) / constant)
            assert s["max_deflection_deg"] == pytest.approx(best.metrics["max_deflection_deg"])
            assert s["spring_energy_per_cycle"] == pytest.approx(best.metrics["spring_energy_per_cycle"])
            assert s["com_offset_mm"] == pytest.approx(best.metrics["com_offset_mm"])
            win = w["traces"]["measured"].astype(bool)
            dt = float(np.diff(w["traces"]["t"][win]).mean())
            z, x = w["traces"]["com"][win, 2], w["traces"]["com"][win, 0]
            trend = np.polyval(np.polyfit(np.arange(x.size), x, 1), np.arange(x.size))
            assert s["com_dominant_hz"]["vertical"] == pytest.approx(dominant_frequency(z, dt))
            assert s["com_dominant_hz"]["fore_aft"] == pytest.approx(dominant_frequency(x - trend, dt))
        # mean and population std over the seeds
        for metric in want["constant"]:
            values = [s["saving_vs_best_constant"][metric] for s in v["per_seed"]]
            assert v["saving_vs_best_constant"][metric] == pytest.approx({"mean": np.mean(values), "std": np.std(values)})
        values = [s["max_deflection_deg"] for s in v["per_seed"]]
        assert v["max_deflection_deg"] == pytest.approx({"mean": np.mean(values), "std": np.std(values)})
        # the modes are those of this point's robot, the lightly damped ones
        task = with_overrides(load_experiment(experiment_file), point["overrides"]).task
        modes = [m.as_dict() for m in standing_modes(plan_gait(task.gait, body=task.sim.body()), task.sim)]
        assert point["modes"] == [m for m in modes if m["damping_ratio"] < 0.3]
    assert doc["points"][0]["modes"] != doc["points"][1]["modes"]
    return doc


def test_the_summary_equals_the_numbers_recomputed_from_the_stored_rollouts(study_db, experiment_file):
    doc = check_summary(study_db, experiment_file)
    # learning found something somewhere: a best that is not the initial gait is summarised too
    assert max(s["saving_vs_initial"] for p in doc["points"] for s in p["variants"]["evolving"]["per_seed"]) > 0


def test_failed_and_aborted_rollouts_are_never_a_best_nor_a_best_constant(study_db, experiment_file, tmp_path):
    """The same store with the best constant of the 2000 Nm/rad sweep marked failed and the
    learned best of its seed 0 (and the final rollout that re-executes it) marked failed and
    aborted: the summary moves to the next ok rollouts, as recomputed."""
    import sqlalchemy as sa

    db = tmp_path / "marked.db"
    shutil.copy(study_db, db)
    with RolloutStore(str(db), create=False) as store:
        before = summarize_study(store, STUDY)["points"][1]
    constant = before["best_constant"]["reward"]["rollout"]
    learned = before["variants"]["evolving"]["per_seed"][0]
    engine = sa.create_engine(f"sqlite:///{db}")
    with engine.begin() as conn:
        mark = sa.text("UPDATE rollouts SET status = :status WHERE run_id = :run AND idx = :idx")
        conn.execute(mark, {"status": "failed", "run": before["best_constant"]["run"], "idx": constant})
        conn.execute(mark, {"status": "failed", "run": learned["run"], "idx": learned["best_rollout"]})
        conn.execute(mark, {"status": "aborted", "run": learned["run"], "idx": N_ITER})
    engine.dispose()
    after = check_summary(db, experiment_file)["points"][1]
    assert after["best_constant"]["reward"]["rollout"] != constant
    assert after["best_constant"]["reward"]["energy"] > before["best_constant"]["reward"]["energy"]
    assert after["variants"]["evolving"]["per_seed"][0]["best_rollout"] not in (learned["best_rollout"], N_ITER)


def test_the_dominant_frequency_detrends_and_ignores_what_the_window_cannot_resolve():
    dt = 0.01
    t = np.arange(0, 2.6, dt)
    walk = 0.2 * t + 0.003 * np.sin(2 * np.pi * 1.9 * t)  # advancing 0.2 m/s, swaying 3 mm at 1.9 Hz
    from evopolctl.spectrum import detrended

    assert dominant_frequency(detrended(walk), dt) == pytest.approx(1.9, abs=0.05)
    # without detrending, the ramp's leakage peaks at the lowest resolved frequency instead
    assert dominant_frequency(walk, dt) < 1.0


def test_study_prints_a_row_per_point_and_json_that_parses(study_db):
    table = cli("study", STUDY, "--db", str(study_db)).stdout.splitlines()
    assert table[0].split()[:3] == ["spring_stiffness", "variant", "seeds"]
    assert [line.split()[:2] for line in table[1:]] == [["156", "evolving"], ["2000", "evolving"]]
    doc = json.loads(cli("study", STUDY, "--json", "--db", str(study_db)).stdout)
    with RolloutStore(str(study_db), create=False) as store:
        assert doc == json.loads(json.dumps(summarize_study(store, STUDY)))
    listing = json.loads(cli("study", "--json", "--db", str(study_db)).stdout)
    assert listing == [{"study": STUDY, "swept": {"task.sim.spring_stiffness": [156, 2000]}, "n_points": 2,
                        "n_runs": 6, "n_finished": 6}]


def test_the_study_table_fits_100_columns_with_whole_setting_names_and_the_energies_in_j_per_cycle(study_db):
    from tests.cli.conftest import cli as tty_cli

    doc = json.loads(cli("study", STUDY, "--json", "--db", str(study_db)).stdout)
    proc = tty_cli("study", STUDY, "--db", str(study_db), env={"TTY_COMPATIBLE": "1", "COLUMNS": "100"})
    shown = re.sub(r"\x1b\[[0-9;]*m", "", proc.stdout)
    lines = shown.splitlines()
    assert "\u2501" in shown and "\u2026" not in shown and "..." not in shown  # boxed; nothing cut
    assert max(len(line) for line in lines) <= 100
    header = [h.strip() for h in next(line for line in lines if "\u2503" in line).strip("\u2503").split("\u2503")]
    assert header[:6] == ["spring_stiffness", "variant", "seeds", "initial J", "constant J", "learned J"]
    rows = [[c.strip() for c in line.strip("\u2502").split("\u2502")] for line in lines if line.startswith("\u2502")]
    assert len(rows) == 2  # one line per point and variant: no cell wrapped
    for row, point in zip(rows, doc["points"]):
        v = point["variants"]["evolving"]
        assert row[0] == str(point["overrides"]["task.sim.spring_stiffness"])
        assert float(row[3]) == pytest.approx(v["baseline_energy"]["mean"], abs=0.005)
        assert float(row[4]) == pytest.approx(point["best_constant"]["reward"]["energy"], abs=0.005)
        mean, std = (float(x) for x in row[5].split("+-"))
        assert (mean, std) == pytest.approx((v["best_energy"]["mean"], v["best_energy"]["std"]), abs=0.005)
    assert "J: energy per walk cycle" in proc.stderr and "--json has every number" in proc.stderr
    # a wide terminal shows the columns that gave way; --json keeps every field
    wide = re.sub(r"\x1b\[[0-9;]*m", "", tty_cli("study", STUDY, "--db", str(study_db),
                                                  env={"TTY_COMPATIBLE": "1", "COLUMNS": "220"}).stdout)
    assert {"vs initial %", "deflection deg", "CoM z Hz", "modes Hz"} <= {
        h.strip() for h in next(line for line in wide.splitlines() if "\u2503" in line).split("\u2503")}
    assert set(doc["points"][0]["variants"]["evolving"]) >= {"saving_vs_initial_by_metric", "spring_energy_per_cycle",
                                                             "com_offset_mm", "com_dominant_hz", "per_seed"}


def test_docs_cli_md_shows_the_tiny_study_as_the_study_command_prints_it(study_db, tmp_path):
    """docs/cli.md's `study tiny` block (not run by tests/docs, which would learn the study again)."""
    from tests.docs.shell import run_session

    doc = (Path(__file__).resolve().parents[2] / "docs" / "cli.md").read_text()
    (block,) = re.findall(r"```console\n(\$ evopolctl study tiny\n.*?)```", doc, flags=re.S)
    problem = run_session(block, tmp_path, db=str(study_db))
    assert problem is None, problem


def test_an_unknown_study_exits_2_naming_it_and_the_studies_there_are(study_db):
    proc = cli("study", "nope", "--db", str(study_db), check=2)
    assert "no study 'nope'" in proc.stderr and f"studies: {STUDY}" in proc.stderr


@pytest.fixture(scope="module")
def study_report(study_db, tmp_path_factory):
    """The report of the study's run 1, drawn once, and the matplotlib figure of each file it saved."""
    from evopolctl.cli import main
    from evopolctl.report import study as study_figures

    out, drawn, real = tmp_path_factory.mktemp("study-report"), {}, study_figures.save_figure

    def save(fig, path):  # the real one, watched: its matplotlib figure is what is checked
        drawn[path.name] = fig
        return real(fig, path)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(study_figures, "save_figure", save)
        main(["report", "1", "--db", str(study_db), "--out", str(out), "--no-video"])  # returns: exit 0
    return out, drawn


def test_the_report_of_a_study_run_draws_the_study(study_db, study_report):
    out, _ = study_report
    for name in ("study_savings.png", "study_deflection.png", "study_spring_energy.png", "study_spectra.png"):
        assert (out / name).stat().st_size > 10_000, name
    with RolloutStore(str(study_db), create=False) as store:
        assert json.loads((out / "study.json").read_text()) == json.loads(json.dumps(summarize_study(store, STUDY)))
    page = (out / "index.html").read_text()
    assert f"Study {STUDY}: this run is one of its points" in page and 'src="study_spectra.png"' in page


def test_the_study_figures_name_the_swept_setting_with_its_unit(study_report):
    _, drawn = study_report
    for name in ("study_savings.png", "study_deflection.png", "study_spring_energy.png"):
        labelled = [ax.get_xlabel() for ax in drawn[name].axes if ax.get_xlabel()]
        assert labelled and set(labelled) == {"spring_stiffness, Nm/rad"}, name
    legend = [t.get_text() for t in drawn["study_deflection.png"].axes[0].get_legend().get_texts()]
    limit = [text for text in legend if text.startswith("limit")]
    assert limit == [f"limit {load_experiment(WALKING_SHORT).task.deflection_limit_deg:g} deg (deflection_limit_deg)"]


def test_continuing_a_finished_study_adds_nothing(study_db, experiment_file, tmp_path):
    db = tmp_path / "copy.db"
    shutil.copy(study_db, db)
    cli(*compare_args(experiment_file, db))
    assert fingerprint(db) == fingerprint(study_db)


def test_an_interrupted_study_run_resumes_on_its_own_robot_and_a_finished_one_refuses(study_db, experiment_file, tmp_path):
    """Ctrl-C while the 2000 Nm/rad point learns; `resume` of that run must learn it with its
    overrides (at 156 Nm/rad its energies would differ), to the same rollouts as the
    uninterrupted study; the rest of the study then continues to the same store."""
    db = tmp_path / "int.db"
    name = f"{STUDY}:spring_stiffness=2000-evolving-s0"
    proc = subprocess.Popen([sys.executable, "-m", "evopolctl.cli", *compare_args(experiment_file, db)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline, n = time.monotonic() + 300, 0
    while time.monotonic() < deadline and proc.poll() is None and n < 2:
        try:
            with RolloutStore(str(db), create=False) as store:
                n = next((r.n_rollouts for r in store.list_runs() if r.name == name), 0)
        except Exception:  # the store is still being created
            pass
        time.sleep(0.02)
    assert proc.poll() is None, "the study ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    with RolloutStore(str(db), create=False) as store:
        run = next(r for r in store.list_runs() if r.name == name)
        finished = next(r for r in store.list_runs() if r.status.value == "finished")
    assert run.status.value == "interrupted" and 2 <= run.n_rollouts < N_ITER + 1

    refused = cli("resume", str(finished.run_id), "--db", str(db), check=2)
    assert "finished" in refused.stderr
    cli("resume", str(run.run_id), "--db", str(db))
    assert fingerprint(db)[name] == fingerprint(study_db)[name]
    cli(*compare_args(experiment_file, db))
    assert fingerprint(db) == fingerprint(study_db)


def test_the_study_figures_draw_a_switch_against_a_second_setting(tmp_path):
    """A boolean setting is a categorical axis; each value of a second swept setting is a line."""
    from evopolctl.report.study import Axis, _lines, savings_figure, spring_figure

    def point(friction, payload, saving):
        spread = {"mean": saving, "std": 0.01}
        return {"overrides": {"task.sim.joint_friction": friction, "task.sim.payload_mass": payload},
                "best_constant": {"max_deflection_deg": 4.0, "spring_energy_per_cycle": 2.0},
                "variants": {"evolving": {"saving_vs_initial": spread, "max_deflection_deg": spread,
                                          "saving_vs_best_constant": {m: spread for m in ("reward", "ideal", "all_drives")},
                                          "spring_energy_per_cycle": spread}}}

    points = [point(f, p, i / 10) for i, (f, p) in enumerate([(True, 0), (True, 2), (False, 0), (False, 2)])]
    axis = Axis(points)
    assert (axis.path, axis.others, axis.numeric, axis.log) == ("task.sim.joint_friction", ["task.sim.payload_mass"],
                                                              False, False)
    assert _lines(points, axis, lambda v: v["saving_vs_initial"]) == {
        ("evolving", "payload_mass=0"): [(0.0, 0.0, 0.01), (1.0, 0.2, 0.01)],
        ("evolving", "payload_mass=2"): [(0.0, 0.1, 0.01), (1.0, 0.3, 0.01)]}
    assert savings_figure(tmp_path / "s.png", points, axis).stat().st_size > 10_000
    assert spring_figure(tmp_path / "d.png", points, axis, "max_deflection_deg", "deg", "t", 11.25).stat().st_size > 10_000


def test_a_study_under_the_coman_controller_summarises_with_the_robots_servo_modes(experiment_file, tmp_path):
    path = tmp_path / "coman.toml"
    # as runs/walking-sim-closed-loop.toml: a compliant servo, the ZMP rule on the measured feet
    path.write_text(experiment_file.read_text()
                    .replace("[task.sim]\n", '[task.sim]\ncontroller = "coman"\nkp = 50.0\nkd = 4.08\n', 1)
                    .replace("[task.gait]\n", 'zmp_polygon = "measured"\n\n[task.gait]\n', 1))
    db = tmp_path / "coman.db"
    cli("compare", str(path), "--variants", "evolving,sweep", "--seeds", "1", "--sweep-points", "2",
        "--sweep-param", "sim.spring_stiffness=156,2000", "--group", "coman-tiny", "--db", str(db))
    doc = json.loads(cli("study", "coman-tiny", "--json", "--db", str(db)).stdout)
    assert [p["overrides"] for p in doc["points"]] == [{"task.sim.spring_stiffness": 156}, {"task.sim.spring_stiffness": 2000}]
    for point in doc["points"]:
        assert point["best_constant"] is not None and "evolving" in point["variants"]
        assert point["modes"], point["overrides"]
        for seed in point["variants"]["evolving"]["per_seed"]:
            by_metric = seed["saving_vs_initial_by_metric"]
            assert by_metric["reward"] == pytest.approx(seed["saving_vs_initial"], abs=1e-12)
            assert set(by_metric) == {"reward", "ideal", "all_drives"}
    with RolloutStore(str(db), create=False) as store:
        controllers = {r.metrics["execution"]["controller"] for run in store.list_runs()
                       for r in store.rollouts(run.run_id) if r.metrics.get("execution")}
    assert controllers == {"coman"}
