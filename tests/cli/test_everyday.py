"""Everyday use (issue 22): default names from the experiment file, export formats by suffix,
rollouts show as a table, notes, listings with the task's headline, sorting and filtering,
progress totals."""

import json
import os
import re
from pathlib import Path

import pytest

from evopolctl.store.store import RolloutStore
from tests.cli.conftest import RUNS, cli

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def learn_json(run_cli, file, db, *extra):
    code, out, err = run_cli("learn", str(file), "--db", db, "--json", *extra)
    assert code == 0, err
    return json.loads(out)


# -- item 6: the experiment's name is the default run name ------------------------------------

@pytest.mark.slow
def test_the_experiment_files_name_is_the_default_run_name_with_the_run_id_as_counter(tmp_path, db):
    reach = tmp_path / "reach.toml"
    reach.write_text((EXAMPLES / "reach-task" / "reach.toml").read_text()
                     .replace('entry = "reach"', 'entry = "evopolctl_reach:make_task"').replace("n_iter = 30", "n_iter = 3"))
    env = {"PYTHONPATH": os.pathsep.join([str(EXAMPLES / "reach-task"), os.environ.get("PYTHONPATH", "")])}
    first = json.loads(cli("learn", str(reach), "--db", db, "--json", env=env).stdout)
    second = json.loads(cli("learn", str(reach), "--db", db, "--json", env=env).stdout)
    assert (first["name"], second["name"]) == ("reach-1", "reach-2")
    # a name taken by a rename is not given again: the default gets a further counter
    cli("runs", "rename", "2", "reach-3", "--db", db)
    third = json.loads(cli("learn", str(reach), "--db", db, "--json", env=env).stdout)
    assert third["name"] == "reach-3-2"
    with RolloutStore(db, create=False) as store:
        assert sorted(r.name for r in store.list_runs()) == ["reach-1", "reach-3", "reach-3-2"]


def test_a_file_without_a_name_still_names_runs_after_the_task(run_cli, tmp_path, db):
    nameless = tmp_path / "nameless.toml"
    nameless.write_text(re.sub(r'(?m)^name = .*$', "", (RUNS / "function.toml").read_text()).replace("n_iter = 100", "n_iter = 3"))
    assert learn_json(run_cli, nameless, db)["name"] == "function-1"


# -- item 7: export takes its format from --out's suffix --------------------------------------

def test_export_without_format_writes_what_the_suffix_names_and_refuses_a_contradiction(run_cli, small_function, db, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    learn_json(run_cli, small_function, db)
    code, _, err = run_cli("export", "1", "--out", str(tmp_path / "r.parquet"), "--db", db)
    assert code == 0, err
    assert (tmp_path / "r.parquet").read_bytes()[:4] == b"PAR1"
    assert pq.read_table(tmp_path / "r.parquet").num_rows == 21
    code, _, err = run_cli("export", "1", "--out", str(tmp_path / "r.CSV"), "--db", db)
    assert code == 0 and (tmp_path / "r.CSV").read_text().startswith("run_id,index,")
    # another suffix, no --format: CSV as before
    code, _, _ = run_cli("export", "1", "--out", str(tmp_path / "r.txt"), "--db", db)
    assert code == 0 and (tmp_path / "r.txt").read_text().startswith("run_id,index,")
    for out, fmt in (("x.parquet", "csv"), ("x.csv", "parquet")):
        code, _, err = run_cli("export", "1", "--out", str(tmp_path / out), "--format", fmt, "--db", db)
        assert code == 2 and f".{out.split('.')[1]} file" in err and f"--format is {fmt}" in err, err
        assert not (tmp_path / out).exists()
    code, _, _ = run_cli("export", "1", "--out", str(tmp_path / "y.parquet"), "--format", "parquet", "--db", db)
    assert code == 0 and (tmp_path / "y.parquet").read_bytes()[:4] == b"PAR1"


# -- item 8: rollouts show is a table, or JSON ------------------------------------------------

def test_rollouts_show_prints_a_row_per_field_and_metric_never_a_python_dict(run_cli, db, tmp_path):
    obstacles = tmp_path / "obstacles.toml"
    obstacles.write_text(re.sub(r"n_iter = \d+", "n_iter = 3", (RUNS / "obstacles.toml").read_text()))
    learn_json(run_cli, obstacles, db)
    code, out, _ = run_cli("rollouts", "show", "1", "2", "--db", db)
    assert code == 0 and "{" not in out and "[[" not in out and "'" not in out, out
    rows = dict(line.split(None, 1) if len(line.split()) > 1 else (line.strip(), "") for line in out.splitlines())
    _, doc, _ = run_cli("rollouts", "show", "1", "2", "--db", db, "--json")
    doc = json.loads(doc)
    assert float(rows["metrics.distance"]) == pytest.approx(doc["metrics"]["distance"], rel=1e-5)
    assert [float(v) for v in rows["knots[1]"].split(",")] == pytest.approx(doc["knots"][1], rel=1e-5)
    assert float(rows["reward"]) == pytest.approx(doc["reward"], rel=1e-5) and rows["status"] == "ok"


# -- item 5: a free-text note on a run ---------------------------------------------------------

def test_runs_note_keeps_a_note_shown_by_runs_show_and_the_report_and_removes_it(run_cli, small_function, db, tmp_path):
    learn_json(run_cli, small_function, db)
    code, _, err = run_cli("runs", "note", "1", "first day, new springs", "--db", db)
    assert code == 0 and "run 1 (function-1) note: first day, new springs" in err
    _, out, _ = run_cli("runs", "show", "1", "--db", db)
    assert any(line.split(None, 1) == ["note", "first day, new springs"] for line in out.splitlines()), out
    assert json.loads(run_cli("runs", "show", "function-1", "--db", db, "--json")[1])["note"] == "first day, new springs"
    assert json.loads(run_cli("runs", "list", "--db", db, "--json")[1])[0]["note"] == "first day, new springs"
    code, _, err = run_cli("report", "1", "--out", str(tmp_path / "r"), "--db", db)
    assert code == 0, err
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["note"] == "first day, new springs"
    assert "<td>note</td><td>first day, new springs</td>" in (tmp_path / "r" / "index.html").read_text()
    # a note replaces the last; a control character is refused; "" removes it
    code, _, err = run_cli("runs", "note", "1", "bad \x1b[2J", "--db", db)
    assert code == 2 and "control character" in err
    assert json.loads(run_cli("runs", "note", "1", "two\nlines", "--db", db, "--json")[1])["note"] == "two\nlines"
    code, _, err = run_cli("runs", "note", "1", "", "--db", db)
    assert code == 0 and "note: none" in err
    assert json.loads(run_cli("runs", "show", "1", "--db", db, "--json")[1])["note"] is None
    assert run_cli("runs", "note", "7", "x", "--db", db)[0] == 2


# -- item 3: runs list on a terminal, readable default groups ---------------------------------

def plain(text: str) -> str:
    """A terminal's output without its colour and bold escapes."""
    return re.sub(r"\x1b\[[0-9;]*m", "", text)


def terminal_rows(text: str) -> list[list[str]]:
    """The rows of a boxed rich table, each cell's wrapped lines joined (a row starts where the
    id column has a value)."""
    rows: list[list[str]] = []
    for line in text.splitlines():
        if not line.startswith("\u2502"):
            continue
        cells = [c.strip() for c in line.strip("\u2502").split("\u2502")]
        if cells[0]:
            rows.append(cells)
        else:
            rows[-1] = [a + b for a, b in zip(rows[-1], cells)]
    return rows


@pytest.mark.slow
@pytest.mark.parametrize("width", [80, 100])
def test_runs_list_on_a_narrow_terminal_shows_variant_and_headline_and_never_cuts_a_name(small_function, db, width):
    cli("compare", str(small_function), "--seeds", "1", "--db", db)
    cli("compare", str(small_function), "--seeds", "1", "--db", db, "--sweep-param", "learner.variance=0.01,0.02")
    names = [r["name"] for r in json.loads(cli("runs", "list", "--db", db, "--json").stdout)]
    shown = plain(cli("runs", "list", "--db", db, env={"TTY_COMPATIBLE": "1", "COLUMNS": str(width)}).stdout)
    assert "\u2501" in shown and "\u2026" not in shown  # boxed, as on a terminal; nothing cut with an ellipsis
    assert max(len(line) for line in shown.splitlines()) <= width
    header = [h.strip() for h in next(line for line in shown.splitlines() if "\u2503" in line).strip("\u2503").split("\u2503")]
    assert header[:2] == ["id", "name"] and {"status", "variant", "best"} <= set(header)
    rows = terminal_rows(shown)
    assert [r[1] for r in rows] == names  # every name whole, wrapped where it must be
    assert [r[header.index("variant")] for r in rows] == ["fixed", "evolving"] * 3
    docs = json.loads(cli("runs", "list", "--db", db, "--json").stdout)
    assert [float(r[header.index("best")]) for r in rows] == pytest.approx([d["headline_value"] for d in docs], rel=1e-3)
    wide = plain(cli("runs", "list", "--db", db, env={"TTY_COMPATIBLE": "1", "COLUMNS": "250"}).stdout)
    header = [h.strip() for h in next(line for line in wide.splitlines() if "\u2503" in line).strip("\u2503").split("\u2503")]
    assert {"group", "point", "reward", "task", "rollouts", "created"} <= set(header)


@pytest.mark.slow
def test_default_groups_are_the_files_name_and_the_minute_and_never_join_an_existing_group(small_function, db):
    first = json.loads(cli("compare", str(small_function), "--seeds", "1", "--db", db, "--json").stdout)["group"]
    second = json.loads(cli("compare", str(small_function), "--seeds", "1", "--db", db, "--json").stdout)["group"]
    study = json.loads(cli("compare", str(small_function), "--seeds", "1", "--db", db, "--json",
                           "--sweep-param", "learner.variance=0.01,0.02").stdout)["study"]
    assert re.fullmatch(r"function-\d{4}-\d\d-\d\d-\d{4}", first), first
    # the same minute: a counter; the next minute: its own name
    assert second == f"{first}-2" or (second > first and re.fullmatch(r"function-\d{4}-\d\d-\d\d-\d{4}", second))
    assert re.fullmatch(r"function-study-\d{4}-\d\d-\d\d-\d{4}(-\d+)?", study), study
    with RolloutStore(db, create=False) as store:
        assert [len(store.list_runs(group=g)) for g in (first, second)] == [2, 2]
        assert {r.config["variant"] for r in store.list_runs(group=first)} == {"fixed", "evolving"}


def test_default_group_adds_a_counter_for_a_taken_name_and_a_study_point_takes_it_too(db):
    from datetime import datetime, timezone

    from evopolctl.comparison import default_group
    from evopolctl.config import load_experiment

    experiment = load_experiment(RUNS / "walking-sim.toml")
    now = datetime(2026, 12, 17, 17, 14, 59, tzinfo=timezone.utc)
    with RolloutStore(db) as store:
        assert default_group(store, experiment, study=False, now=now) == "walking-sim-2026-12-17-1714"
        for group in ("walking-sim-2026-12-17-1714", "walking-sim-study-2026-12-17-1714:spring_stiffness=156"):
            store.create_run(name=None, task="walking", config={"group": group}, config_hash="h", seed=0)
        assert default_group(store, experiment, study=False, now=now) == "walking-sim-2026-12-17-1714-2"
        assert default_group(store, experiment, study=True, now=now) == "walking-sim-study-2026-12-17-1714-2"


# -- items 1 and 2: results lead with the task's own quantity, numbers as numbers -------------

@pytest.mark.slow
def test_walking_runs_list_and_show_lead_with_energy_in_j_per_cycle(walking_store):
    db = str(walking_store / "runs" / "evopol.db")
    docs = json.loads(cli("runs", "list", "--db", db, "--json").stdout)
    with RolloutStore(db, create=False) as store:
        for d in docs:
            best = store.rollout(d["run_id"], d["best_rollout"])
            assert (d["headline"], d["headline_unit"]) == ("energy", "J per cycle")
            assert d["headline_value"] == best.energy and d["headline_initial"] == store.rollout(d["run_id"], 0).energy
            assert d["saving"] == pytest.approx(1 - best.energy / d["headline_initial"])
    table = cli("runs", "list", "--db", db).stdout.splitlines()
    assert f"{docs[0]['headline_value']:.4g} J per cycle" in table[1]
    shown = dict(line.split(None, 1) for line in cli("runs", "show", "1", "--db", db).stdout.splitlines() if " " in line)
    assert shown["headline"].strip() == "energy" and shown["headline_unit"].strip() == "J per cycle"
    assert list(shown).index("headline_value") < list(shown).index("best_reward")


@pytest.mark.slow
def test_compare_summary_overview_json_and_the_report_lead_with_the_tasks_figure(small_function, db, tmp_path):
    done = cli("compare", str(small_function), "--seeds", "2", "--db", db)
    doc = json.loads(cli("compare", str(small_function), "--seeds", "2", "--db", db, "--json",
                         "--group", json.loads(cli("runs", "show", "1", "--db", db, "--json").stdout)["group"]).stdout)
    for variant, v in doc["variants"].items():
        with RolloutStore(db, create=False) as store:
            sse = [store.rollout(r, store.get_run(r).best_rollout).metrics["sse"] for r in v["runs"]]
        assert v["headline"] == "squared error" and v["headline_mean"] == pytest.approx(sum(sse) / len(sse))
        line = next(line for line in done.stderr.splitlines() if line.startswith(variant))
        assert line.split()[1:5] == ["best", "squared", "error", f"{v['headline_mean']:.4g}"], line
        assert line.index("best squared error") < line.index("final reward")
    cli("report", "--all", "--out", str(tmp_path / "all"), "--db", db)
    overview = json.loads((tmp_path / "all" / "overview.json").read_text())
    for run in overview["runs"]:
        assert isinstance(run["headline_value"], float) and isinstance(run["best_reward"], float)
        assert run["headline"] == "squared error" and run["headline_unit"] == "" and "best" not in run
    group = overview["groups"][0]["variants"]["evolving"]
    assert group["headline_mean"] == doc["variants"]["evolving"]["headline_mean"]
    summary = json.loads((tmp_path / "all" / "3" / "summary.json").read_text())
    assert summary["headline"] == "squared error" and isinstance(summary["headline_value"], float)
    page = (tmp_path / "all" / "3" / "index.html").read_text()
    assert f"<td>best squared error</td><td>{summary['headline_value']:.4g}, rollout" in page
    assert page.index("best squared error") < page.index("best reward")
    assert "Squared error and reward per rollout" in page


@pytest.mark.slow
def test_a_gymnasium_run_leads_with_its_return_and_a_python_task_with_the_metric_it_declares(tmp_path, db):
    pytest.importorskip("gymnasium")
    gym = tmp_path / "pendulum.toml"
    gym.write_text((EXAMPLES / "gym-pendulum.toml").read_text().replace("n_iter = 100", "n_iter = 3")
                   .replace("steps = 200", "steps = 20"))
    learned = cli("learn", str(gym), "--db", db)
    assert "best return" in learned.stderr, learned.stderr
    doc = json.loads(cli("runs", "show", "pendulum-1", "--db", db, "--json").stdout)
    with RolloutStore(db, create=False) as store:
        best = store.rollout(doc["run_id"], doc["best_rollout"])
    assert (doc["headline"], doc["headline_value"], doc["saving"]) == ("return", best.metrics["return"], None)
    reach = tmp_path / "reach.toml"
    reach.write_text((EXAMPLES / "reach-task" / "reach.toml").read_text()
                     .replace('entry = "reach"', 'entry = "evopolctl_reach:make_task"').replace("n_iter = 30", "n_iter = 3")
                     + '\n[task.headline]\nmetric = "distance"\nunit = "m"\n')
    env = {"PYTHONPATH": str(EXAMPLES / "reach-task")}
    learned = cli("learn", str(reach), "--db", db, env=env)
    assert "best distance" in learned.stderr and " m at rollout" in learned.stderr, learned.stderr
    doc = json.loads(cli("runs", "show", "reach-2", "--db", db, "--json").stdout)
    with RolloutStore(db, create=False) as store:
        best = store.rollout(doc["run_id"], doc["best_rollout"])
        first = store.rollout(doc["run_id"], 0)
    assert (doc["headline"], doc["headline_unit"], doc["headline_value"]) == ("distance", "m", best.metrics["distance"])
    assert doc["saving"] == pytest.approx(1 - best.metrics["distance"] / first.metrics["distance"])
    assert f"{best.metrics['distance']:.4g} m" in cli("runs", "list", "--db", db).stdout
    # how results are shown is not what was learned: the file's headline may change, resume goes on
    assert json.loads(cli("learn", str(reach), "--db", db, "--json", "--rollouts", "1", env=env).stdout)["status"] == "interrupted"
    reach.write_text(reach.read_text().replace('unit = "m"', 'unit = "metres"'))
    cli("resume", "reach-3", "--db", db, env=env)


# -- item 4: sort and filter runs, on the command line and in Python --------------------------

@pytest.fixture
def study_store(run_cli, small_function, db):
    """A study over learner.variance (2 points x fixed, evolving x 2 seeds) and a run of its own, tagged."""
    code, _, err = run_cli("compare", str(small_function), "--seeds", "2", "--db", db, "--group", "var",
                           "--sweep-param", "learner.variance=0.005,0.02")
    assert code == 0, err
    learn_json(run_cli, small_function, db, "--seed", "7")
    run_cli("runs", "tag", "9", "robot=coman", "--db", db)
    with RolloutStore(db, create=False) as store:
        sse = {r.run_id: store.rollout(r.run_id, r.best_rollout).metrics["sse"] for r in store.list_runs()}
    return db, sse


def listed(run_cli, db, *args) -> list[dict]:
    code, out, err = run_cli("runs", "list", "--db", db, "--json", *args)
    assert code == 0, err
    return json.loads(out)


def test_runs_list_where_filters_on_metrics_settings_fields_and_tags(run_cli, study_store):
    db, sse = study_store
    cut = sorted(sse.values())[len(sse) // 2]
    assert [d["run_id"] for d in listed(run_cli, db, "--where", f"sse < {cut}")] == [i for i in sse if sse[i] < cut]
    assert [d["run_id"] for d in listed(run_cli, db, "--where", "learner.variance >= 0.02")] == [5, 6, 7, 8]
    assert [d["run_id"] for d in listed(run_cli, db, "--where", "params.learner.variance = 0.005 and variant = evolving")] == [3, 4]
    assert [d["run_id"] for d in listed(run_cli, db, "--where", "variant = 'fixed' and (seed = 1 or tags.robot = coman)")] == [2, 6]
    assert [d["run_id"] for d in listed(run_cli, db, "--where", "tags.robot = coman or seed > 6")] == [9]
    assert [d["run_id"] for d in listed(run_cli, db, "--where", f"headline < {cut} and status = finished")] == \
        [i for i in sse if sse[i] < cut]
    assert listed(run_cli, db, "--where", "metrics.sse < 0") == []
    # the table and CSV take the same filter
    code, out, _ = run_cli("runs", "list", "--db", db, "--where", "learner.variance >= 0.02", "--format", "csv")
    assert code == 0 and len(out.splitlines()) == 5


def test_runs_list_sort_orders_by_headline_best_first_or_any_key_asc_or_desc(run_cli, study_store):
    db, sse = study_store
    assert [d["run_id"] for d in listed(run_cli, db, "--sort", "headline")] == sorted(sse, key=lambda i: (sse[i], i))
    assert [d["run_id"] for d in listed(run_cli, db, "--sort", "sse desc")] == sorted(sse, key=lambda i: (-sse[i], i))
    by_seed = [d["seed"] for d in listed(run_cli, db, "--sort", "seed desc", "--where", "variant = fixed")]
    assert by_seed == sorted(by_seed, reverse=True)
    # a run without the key (the run of its own has no variant) comes last
    assert [d["variant"] for d in listed(run_cli, db, "--sort", "variant")][-1] is None


@pytest.mark.parametrize("where, token", [
    ("sse < < 3", "'<'"), ("sse < 3 and", "the end"), ("sse 3", "'3'"), ("(sse < 3", "the end"),
    ("sse < 3; rm -rf /", "'; rm -rf /'"), ("__import__('os') < 1", "got '('"), ("sse_typo < 1", "'sse_typo'"),
    ("sse < 1 or", "the end"), ("3 < sse", "'3'"),
])
def test_a_bad_filter_is_exit_2_naming_the_offending_token(run_cli, study_store, where, token):
    db, _ = study_store
    code, out, err = run_cli("runs", "list", "--db", db, "--where", where)
    assert code == 2 and out == "" and token in err and "--where" in err, err


def test_a_bad_sort_is_exit_2_naming_it(run_cli, study_store):
    db, _ = study_store
    for sort, says in (("sse sideways", "asc or desc"), ("nope", "'nope'")):
        code, _, err = run_cli("runs", "list", "--db", db, "--sort", sort)
        assert code == 2 and says in err and "--sort" in err, err


def test_a_filter_and_a_sort_of_no_runs_list_nothing_on_the_cli_and_the_runs_page(run_cli, db):
    from evopolctl.serve.queries import RunsQuery, runs_page

    RolloutStore(db).close()
    code, out, err = run_cli("runs", "list", "--db", db, "--where", "energy_per_cycle < 19", "--sort", "headline",
                             "--json")
    assert code == 0 and json.loads(out) == [], err
    with RolloutStore(db) as store:  # the dashboard's runs page with no running run
        assert runs_page(store, RunsQuery(status=("running",), sort="headline")) == ([], 0)
        assert runs_page(store, RunsQuery(where="sim.spring_stiffness > 1")) == ([], 0)
    code, _, err = run_cli("runs", "list", "--db", db, "--where", "energy <")
    assert code == 2 and "--where" in err, err  # a filter that does not parse is refused all the same


def test_search_runs_in_python_gives_the_cli_listing_as_dicts_or_a_dataframe(run_cli, study_store):
    import evopolctl

    db, sse = study_store
    found = evopolctl.search_runs("learner.variance >= 0.02 and variant = evolving", db=db, sort="headline")
    assert [d["run_id"] for d in found] == sorted([7, 8], key=lambda i: (sse[i], i))
    cli_docs = listed(run_cli, db, "--where", "learner.variance >= 0.02 and variant = evolving", "--sort", "headline")
    assert [(d["run_id"], d["headline_value"]) for d in found] == [(d["run_id"], d["headline_value"]) for d in cli_docs]
    with pytest.raises(evopolctl.BadInput, match="'<'"):
        evopolctl.search_runs("sse < <", db=db)
    pandas = pytest.importorskip("pandas")
    frame = evopolctl.search_runs("sse >= 0", db=db, sort="sse", as_frame=True)
    assert isinstance(frame, pandas.DataFrame) and list(frame["run_id"]) == sorted(sse, key=lambda i: (sse[i], i))
    assert frame["headline_value"].tolist() == sorted(sse.values())


# -- item 9: progress counts what this command runs ------------------------------------------

def counts(stderr: str) -> list[tuple[int, int]]:
    return [(int(a), int(b)) for a, b in re.findall(r": (\d+)/(\d+) rollouts", stderr)]


def stored_rollouts(db) -> int:
    with RolloutStore(db, create=False) as store:
        return sum(r.n_rollouts for r in store.list_runs())


@pytest.mark.slow
def test_a_studys_progress_ends_at_its_total_with_swept_budgets_and_a_sweep_off_the_initial_constant(small_function, db):
    done = cli("compare", str(small_function), "--seeds", "1", "--variants", "evolving,sweep", "--sweep-points", "4",
               "--sweep-param", "learner.n_iter=3,6", "--db", db, env={"EVOPOL_PROGRESS_EVERY": "0"})
    seen = counts(done.stderr)
    assert seen[-1][0] == seen[-1][1] == stored_rollouts(db) == len(seen), done.stderr
    assert {total for _, total in seen} == {stored_rollouts(db)}


@pytest.mark.slow
def test_a_continued_comparison_and_a_resumed_sweep_count_only_the_rollouts_they_run(small_function, db):
    from evopolctl.config import load_experiment
    from evopolctl.loop import start_run

    env = {"EVOPOL_PROGRESS_EVERY": "0"}
    cli("compare", str(small_function), "--seeds", "1", "--group", "G", "--db", db, env=env)
    before = stored_rollouts(db)
    done = cli("compare", str(small_function), "--seeds", "3", "--group", "G", "--db", db, env=env)
    seen = counts(done.stderr)
    assert seen[-1] == (stored_rollouts(db) - before, stored_rollouts(db) - before) == (2 * before, 2 * before), done.stderr
    with RolloutStore(db) as store:  # a sweep run of 4 points, not started: resume runs it whole
        run = start_run(store, load_experiment(small_function), seed=0, name="sw", source=str(small_function),
                        variant="sweep", sweep_points=4)
    done = cli("resume", "sw", "--db", db, env=env)
    with RolloutStore(db, create=False) as store:
        n = store.get_run(run.run_id).n_rollouts
    assert n >= 4 and counts(done.stderr)[-1] == (n, n), done.stderr


# -- item 14: completion from the store -------------------------------------------------------

def bash_completion(words: str, env: dict | None = None) -> list[str]:
    import subprocess
    import sys

    script = str(Path(sys.executable).with_name("evopolctl"))  # the console script, as the shell calls it
    proc = subprocess.run([script], capture_output=True, text=True, timeout=120, env={
        **os.environ, **(env or {}), "_EVOPOLCTL_COMPLETE": "complete_bash", "COMP_WORDS": words,
        "COMP_CWORD": str(len(words.split()) - (0 if words.endswith(" ") else 1))})
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.split()


@pytest.mark.slow
def test_tab_completes_run_ids_and_names_groups_and_studies_from_the_store(small_function, db):
    cli("compare", str(small_function), "--seeds", "1", "--group", "grp", "--db", db)
    cli("compare", str(small_function), "--seeds", "1", "--group", "stud", "--db", db, "--sweep-param", "learner.variance=0.01,0.02")
    assert bash_completion(f"evopolctl runs show --db {db} grp-") == ["grp-fixed-s0", "grp-evolving-s0"]
    assert bash_completion("evopolctl runs show ", env={"EVOPOL_DB": db})[:2] == ["1", "grp-fixed-s0"]
    assert bash_completion(f"evopolctl resume --db {db} 1") == ["1"]
    assert bash_completion(f"evopolctl report --db {db} stud:variance=0.02-e") == ["stud:variance=0.02-evolving-s0"]
    assert bash_completion(f"evopolctl runs list --db {db} --group s") == ["stud:variance=0.01", "stud:variance=0.02"]
    assert bash_completion(f"evopolctl study --db {db} ") == ["stud"]
    # no store there: nothing to complete, and no error
    assert bash_completion("evopolctl runs show --db /nonexistent/x.db ") == []


def bar_frames(stderr: str) -> list[tuple[int, int, int]]:
    """(done, total, seconds left) of every redraw of a rich bar that shows a time left."""
    found = []
    for frame in re.split(r"[\r\n]", plain(stderr)):
        count, left = re.search(r" (\d+)/(\d+) ", frame), re.search(r"(\d+):(\d\d):(\d\d)\s*$", frame)
        if count and left:
            h, m, sec = map(int, left.groups())
            found.append((int(count[1]), int(count[2]), 3600 * h + 60 * m + sec))
    return found


@pytest.mark.slow
@pytest.mark.exclusive  # its time left is checked against the wall clock
def test_the_bar_on_a_terminal_counts_to_what_runs_and_its_time_left_is_at_the_measured_rate(small_function, db):
    import time

    cli("compare", str(small_function), "--seeds", "1", "--group", "G", "--db", db)
    before = stored_rollouts(db)
    start = time.monotonic()
    done = cli("compare", str(small_function), "--seeds", "2", "--group", "G", "--workers", "2", "--db", db,
               env={"TTY_COMPATIBLE": "1", "COLUMNS": "250"})
    wall = time.monotonic() - start
    shown = bar_frames(done.stderr)
    ran = stored_rollouts(db) - before
    assert shown and shown[-1][:2] == (ran, ran), shown[-3:]
    # Once a quarter has run, the estimate is of the order of the command's own time (the
    # 0:11:11 of a 9 s run is what this catches); before that the forkserver's start-up is in
    # the measured rate, and a loaded machine makes the first rollouts slow.
    assert all(left <= 2 * wall + 1 for done_, total, left in shown if done_ >= total / 4), shown
