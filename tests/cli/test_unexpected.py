"""An exception evopolctl did not expect: its own exit code and one line asking for a report;
the traceback under --debug or EVOPOLCTL_DEBUG=1. Missing extras are one kind of bad input."""

from __future__ import annotations

import json

import pytest
import sqlalchemy as sa

from evopolctl.errors import ExitCode, StoredRunUnreadable


@pytest.fixture
def broken_listing(monkeypatch, db):
    """`runs list` of a store meets an exception that is none of evopolctl's (a bug in the code it calls)."""
    from evopolctl.store.store import RolloutStore

    RolloutStore(db).close()

    def broken(self, *args, **kwargs):
        return {}["no such key"]

    monkeypatch.setattr(RolloutStore, "runs_with_scores", broken)  # what runs list reads


def test_an_unexpected_exception_exits_3_in_one_line_asking_for_a_report(broken_listing, run_cli, db, monkeypatch):
    monkeypatch.delenv("EVOPOLCTL_DEBUG", raising=False)
    code, out, err = run_cli("runs", "list", "--db", db)
    assert code == ExitCode.UNEXPECTED == 3
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "unexpected KeyError" in err and "bug in evopolctl" in err and "--debug" in err


@pytest.mark.parametrize("how", ["--debug", "EVOPOLCTL_DEBUG=1"])
def test_debug_prints_the_full_traceback_of_an_unexpected_exception(how, broken_listing, run_cli, db, monkeypatch):
    monkeypatch.delenv("EVOPOLCTL_DEBUG", raising=False)
    if how == "--debug":
        code, _, err = run_cli("--debug", "runs", "list", "--db", db)
    else:
        monkeypatch.setenv("EVOPOLCTL_DEBUG", "1")
        code, _, err = run_cli("runs", "list", "--db", db)
    assert code == 3
    assert err.startswith("Traceback") and "in broken" in err and "KeyError: 'no such key'" in err


def test_documented_failures_keep_their_codes(run_cli, db, tmp_path):
    assert run_cli("runs", "show", "7", "--db", db)[0] == ExitCode.BAD_INPUT
    assert run_cli("report", "--db", str(tmp_path / "missing" / "s.db"), "1")[0] == ExitCode.BAD_INPUT


def test_a_missing_extra_is_bad_input_the_same_way_everywhere(monkeypatch):
    """cma (was exit 1), ray and pyarrow: MissingExtra, exit 2, one message shape."""
    import sys

    from evopolctl import export, ray_backend
    from evopolctl.extras import MissingExtra
    from evopolctl.learners import cmaes

    for name in ("cma", "ray", "pyarrow", "pyarrow.parquet"):
        monkeypatch.setitem(sys.modules, name, None)  # as if not installed: importing it raises ImportError
    for load, extra, module in ((cmaes._cma, "cma", "cma"), (ray_backend._ray, "ray", "ray"),
                                (export._pyarrow, "parquet", "pyarrow")):
        with pytest.raises(MissingExtra, match=rf"needs the `{module}` package: pip install 'evopolctl\[{extra}\]'"):
            load()


def test_a_held_run_that_cannot_be_learned_is_not_left_holding_its_lease(tmp_path):
    from evopolctl.config import load_experiment
    from evopolctl.loop import HeldRun, start_run
    from evopolctl.store import RolloutStore

    from tests.cli.conftest import RUNS

    db = str(tmp_path / "s.db")
    with RolloutStore(db) as store:
        run = start_run(store, load_experiment(RUNS / "function.toml"), source=None)
    engine = sa.create_engine(f"sqlite:///{db}")
    with engine.begin() as c:  # a stored experiment no migration makes valid
        config = json.loads(c.execute(sa.text("SELECT config FROM runs")).scalar_one())
        config["experiment"]["learner"]["sigma"] = 0
        c.execute(sa.text("UPDATE runs SET config = :c"), {"c": json.dumps(config)})
    engine.dispose()
    with RolloutStore(db, create=False) as store:
        with pytest.raises(StoredRunUnreadable, match="learner.sigma"):
            HeldRun(store, store.get_run(run.run_id))
        after = store.get_run(run.run_id)
        assert (after.holder, after.status.value) == (None, "pending")
