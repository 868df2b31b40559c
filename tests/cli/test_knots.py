"""The fewest knots of a policy, one rule (config.MIN_KNOTS) at validation and in the policy:
a cyclic python task whose schedule starts at 2 knots is refused before its run exists."""

from __future__ import annotations

import textwrap

import pytest

from evopolctl.store import RolloutStore

CYCLIC = '''
import numpy as np
from evopolctl import Outcome


class Loop:
    dims = 1
    cyclic = True

    def initial(self, n_knots):
        return np.full((1, n_knots), 0.5)

    def evaluate(self, policies):
        return Outcome(reward=float(np.exp(-abs(policies[0](0.25) - 0.7))))


def make():
    return Loop()
'''


@pytest.fixture
def cyclic_task(tmp_path, monkeypatch):
    (tmp_path / "cyclic_loop.py").write_text(CYCLIC)
    monkeypatch.syspath_prepend(str(tmp_path))

    def experiment(schedule: str) -> str:
        path = tmp_path / "cyclic.toml"
        path.write_text(textwrap.dedent(f"""
            [learner]
            n_iter = 4
            [schedule]
            {schedule}
            [task]
            kind = "python"
            entry = "cyclic_loop:make"
        """))
        return str(path)

    return experiment


@pytest.mark.parametrize(("schedule", "field"), [
    ('kind = "linear"\nknots_from = 2\nknots_to = 5', "schedule.knots_from = 2"),
    ('kind = "fixed"\nknots_from = 2\nknots_to = 2', "schedule.knots_to = 2")])
def test_a_cyclic_python_task_with_too_few_knots_is_refused_before_its_run_exists(cyclic_task, schedule, field,
                                                                                   run_cli, tmp_path):
    db = str(tmp_path / "s.db")
    for command in (["learn"], ["compare", "--seeds", "1"]):
        code, _, err = run_cli(*command, cyclic_task(schedule), "--db", db)
        assert code == 2, err
        assert f"{field}: the python task's policy is cyclic and needs at least 3 knots" in err
        assert len(err.strip().splitlines()) == 1
    with RolloutStore(db) as store:
        assert store.list_runs() == []


def test_three_knots_learn_and_walking_is_refused_at_validation(cyclic_task, run_cli, tmp_path):
    db = str(tmp_path / "s.db")
    code, _, err = run_cli("learn", cyclic_task('kind = "linear"\nknots_from = 3\nknots_to = 5'), "--db", db)
    assert code == 0, err
    walking = tmp_path / "walking.toml"
    walking.write_text('[learner]\n[schedule]\nknots_from = 2\n[task]\nkind = "walking"\n')
    code, _, err = run_cli("learn", str(walking), "--db", db)
    assert code == 2 and "schedule.knots_from = 2: the walking task's policy is cyclic and needs at least 3 knots" in err
