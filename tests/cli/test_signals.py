"""SIGTERM and SIGHUP stop learning as Ctrl-C does, and a run deleted while it is learned says so."""

import signal

import pytest

from evopolctl.store.store import RolloutStore

from .conftest import cli
from .test_interrupts import long_function, start, wait_for_rollouts

pytestmark = [pytest.mark.slow, pytest.mark.exclusive]  # exclusive: wall-clock timing


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_leave_a_resumable_run_and_print_the_resume_command(tmp_path, sig, code):
    db = str(tmp_path / "sig.db")
    proc = start("learn", str(long_function(tmp_path, 3000)), "--db", db, "--seed", "5")
    wait_for_rollouts(db, 20)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert f"stopped by {sig.name}: run 1 is stored and resumable; resume with:" in err
    assert f"evopolctl resume 1 --db {db}" in err
    with RolloutStore(db, create=False) as store:
        run = store.get_run(1)
        assert run.status.value == "interrupted"
        assert [r.index for r in store.rollouts(1)] == list(range(run.n_rollouts))


def test_a_run_deleted_while_it_is_learned_stops_its_learner_saying_so(tmp_path):
    db = str(tmp_path / "del.db")
    proc = start("learn", str(long_function(tmp_path, 3000)), "--db", db)
    wait_for_rollouts(db, 20)
    cli("runs", "delete", "1", "--yes", "--db", db)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1, err
    assert "run 1 was deleted by another command (evopolctl runs delete) while this process learned it" in err, err
    assert "no run with id" not in err


def test_two_compares_of_one_group_started_together_the_second_names_the_first(tmp_path):
    exp = long_function(tmp_path, 400)
    db = str(tmp_path / "race.db")
    cli("runs", "list", "--db", db, check=2)  # no store yet: both start from nothing
    first, second = (start("compare", str(exp), "--seeds", "2", "--group", "G1", "--db", db) for _ in range(2))
    (_, err1), (_, err2) = first.communicate(timeout=300), second.communicate(timeout=300)
    codes = sorted([(first.returncode, err1, second.pid), (second.returncode, err2, first.pid)])
    (ok, _, _), (refused, says, winner) = codes
    assert (ok, refused) == (0, 2), (err1, err2)
    assert f"group 'G1' is being learned by another process (pid {winner} on host " in says, says
    assert "choose another name" not in says
