"""A study of experiment 1 (not walking): `study` summarises each point's comparison."""

import json

from evopolctl.groups import summarize
from evopolctl.store.store import RolloutStore


def test_a_study_of_experiment_1_prints_each_points_final_rewards(run_cli, small_function, db):
    code, _, err = run_cli("compare", str(small_function), "--seeds", "2", "--sweep-param", "learner.decay=0.9,0.98",
                           "--group", "fn", "--db", db)
    assert code == 0, err
    code, out, _ = run_cli("study", "fn", "--db", db)
    assert code == 0
    rows = [line.split() for line in out.splitlines()]
    assert rows[0] == ["decay", "variant", "seeds", "final", "reward", "unfinished"]
    with RolloutStore(db, create=False) as store:
        want = {g: summarize(store, f"fn:decay={g}")["variants"] for g in ("0.9", "0.98")}
    assert [(r[0], r[1]) for r in rows[1:]] == [("0.9", "fixed"), ("0.9", "evolving"), ("0.98", "fixed"),
                                                ("0.98", "evolving")]
    assert rows[2][3] == f"{want['0.9']['evolving']['final_mean']:.4g}"
    code, out, _ = run_cli("study", "fn", "--json", "--db", db)
    doc = json.loads(out)
    assert [p["overrides"] for p in doc["points"]] == [{"learner.decay": 0.9}, {"learner.decay": 0.98}]
    assert doc["points"][1]["comparison"]["fixed"]["final_std"] == want["0.98"]["fixed"]["final_std"]
