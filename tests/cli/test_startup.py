"""The CLI starts at once (issue 22, item 14): --version, --help and completing a command's name
import no command module, and the command table they read says what each command says."""

import json
import os
import subprocess
import sys

import pytest
import typer

from evopolctl import cli

#: What a command module pulls in and the entry point must not (about two seconds of imports).
HEAVY = ["numpy", "scipy", "sqlalchemy", "pydantic", "mujoco", "evopolctl.commands.common"]

PROBE = """
import json, sys
from evopolctl.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in {"numpy", "scipy", "sqlalchemy", "pydantic",
      "mujoco"} or m.startswith("evopolctl.commands.") and m != "evopolctl.commands.console")), file=sys.stderr)
"""


def imported_by(*argv: str, env: dict | None = None) -> tuple[str, list[str]]:
    proc = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True,
                          env={**os.environ, **(env or {})}, timeout=120)
    return proc.stdout, json.loads(proc.stderr.strip().splitlines()[-1])


@pytest.mark.parametrize("argv", [["--version"], ["--help"]])
def test_version_and_help_import_no_command_module(argv):
    out, heavy = imported_by(*argv)
    assert heavy == [], heavy
    assert "evopolctl 0.1.0" in out if argv == ["--version"] else "runs      List, inspect" in out


def test_completing_a_command_name_imports_no_command_module():
    out, heavy = imported_by(env={"_EVOPOLCTL_COMPLETE": "complete_bash", "COMP_WORDS": "evopolctl ru", "COMP_CWORD": "1"})
    assert heavy == [], heavy
    assert out.split() == ["runs"], out


def test_a_command_loads_its_module_when_it_runs_and_the_store_only_when_it_reads_one(tmp_path):
    _, heavy = imported_by("runs", "--help")
    assert "evopolctl.commands.inspect" in heavy and "sqlalchemy" not in heavy
    _, heavy = imported_by("runs", "list", "--db", str(tmp_path / "none.db"))
    assert "sqlalchemy" in heavy


def test_completing_inside_a_command_loads_only_that_command_and_nothing_heavy():
    out, heavy = imported_by(env={"_EVOPOLCTL_COMPLETE": "complete_bash", "COMP_WORDS": "evopolctl runs sh", "COMP_CWORD": "2"})
    # typer's coercion (pydantic) is skipped while completing; the task kinds are named, not imported
    assert [m for m in heavy if m.split(".")[0] in {"numpy", "scipy", "sqlalchemy", "pydantic", "mujoco"}] == [], heavy
    assert "evopolctl.commands.inspect" in heavy
    assert out.split() == ["show"], out


def test_completing_an_option_s_value_still_offers_its_choices():
    out, heavy = imported_by(env={"_EVOPOLCTL_COMPLETE": "complete_bash", "COMP_WORDS": "evopolctl runs list --status f",
                                  "COMP_CWORD": "4"})
    assert out.split() == ["finished", "failed"] and "pydantic" not in heavy, (out, heavy)


def test_the_command_table_says_what_each_command_says_and_lists_every_command():
    registered = typer.Typer()
    from evopolctl.commands import admin, gait, inspect, learning, report, robot, serve, sim, study

    for module in (learning, report, study, inspect, admin, serve):
        module.register(registered)
    for name, module in (("gait", gait), ("sim", sim), ("robot", robot)):
        registered.add_typer(module.app, name=name)
    group = typer.main.get_group(registered)
    assert sorted(group.commands) == sorted(cli.COMMANDS)
    for name, (_, text) in cli.COMMANDS.items():
        assert cli.load_command(name).get_short_help_str(limit=10_000) == text, name


def test_completing_a_run_id_reads_a_sqlite_store_without_sqlalchemy(tmp_path):
    from evopolctl.store import RolloutStore

    db = str(tmp_path / "store.db")
    with RolloutStore(db) as store:
        store.create_run(name="walk-a", task="function", config={"study": "st"}, config_hash="a", seed=0)
        store.create_run(name="walk-b", task="function", config={}, config_hash="b", seed=1)
    env = {"_EVOPOLCTL_COMPLETE": "complete_bash", "EVOPOL_DB": db}
    out, heavy = imported_by(env={**env, "COMP_WORDS": "evopolctl runs show walk-", "COMP_CWORD": "3"})
    assert out.split() == ["walk-a", "walk-b"] and [m for m in heavy if m.startswith(("sqlalchemy", "numpy"))] == [], heavy
    out, _ = imported_by(env={**env, "COMP_WORDS": "evopolctl study ", "COMP_CWORD": "2"})
    assert out.split() == ["st"]
