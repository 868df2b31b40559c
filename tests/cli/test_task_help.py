"""`runs list --task` names every task kind in its help (issue 22, item 13)."""

import re

from evopolctl.kinds import kind_names

from tests.cli.conftest import cli


def test_runs_list_task_help_names_every_task_kind_python_and_gymnasium_too():
    help_text = cli("runs", "list", "--help", env={"NO_COLOR": "1"}).stdout
    # the help wraps inside a box: the option's text, its lines joined
    text = " ".join(help_text.replace("\u2502", " ").split())
    assert re.search(r"--task <str> Only runs of this task: function, obstacles, walking, python, gymnasium\.", text), text
    assert set(kind_names()) == {"function", "obstacles", "walking", "python", "gymnasium"}
