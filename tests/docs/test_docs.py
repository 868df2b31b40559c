"""The examples of README.md and docs/*.md print what the docs show (docs/cli.md, "How the
examples are checked").

Sybil parses each document: ```` ```python ```` blocks run (a ``>>>`` block as a doctest), and
the parsers of :mod:`tests.docs.shell` run ```` ```console ```` sessions, comparing their output
with the shown output, and ```` ```bash ```` scripts, which must exit 0. A block that must not
run here (it moves the real robot, takes minutes, needs a cluster) is preceded by
``<!-- skip: next "the reason" -->``, which Sybil reports as a skip with that reason.

One test per document, its examples in order, because a document is a session: a later example
reads what an earlier one stored (run 1 of docs/cli.md is its `learn` example). Each document runs
in a folder of its own with a copy of runs/*.toml, its default store that folder's runs/evopol.db.
Sybil's own pytest collection would make an item per example, which pytest-xdist may hand to
different workers, and it only collects files under the conftest's folder, where README.md is not.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path
from unittest import SkipTest

import pytest
from sybil import Sybil
from sybil.parsers.markdown import PythonCodeBlockParser, SkipParser

from tests.docs.shell import BashParser, ConsoleParser, line_matches, mismatch, run_session, session

ROOT = Path(__file__).resolve().parents[2]
DOCS = ["README.md", *sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").glob("*.md"))]
#: documents whose examples take more than a few seconds, and what takes the time
SLOW = {
    "docs/cli.md": "learns runs/walking-short.toml, plans a gait, runs sim run, modes, resonance: about 45 s",
    "docs/api.md": "learns, resumes and compares its example task: 369 rollouts, about 7 s",
    "docs/benchmarks.md": "plans the walking gait 21 times, about 4 s",
}
#: fenced blocks of other languages are data or diagrams, never run
LANGUAGES = {"console", "bash", "python", "text", "toml", "sql", "json"}
RUN = {"console", "bash", "python"}
SYBIL = Sybil(parsers=[ConsoleParser(), BashParser(), PythonCodeBlockParser(), SkipParser()], path=str(ROOT))
FENCE = re.compile(r"^\s*```(\S*)\s*$")
SKIP = re.compile(r'^\s*<!-- skip: next (?P<reason>"[^"]+") -->$')


def _folder(tmp_path: Path) -> Path:
    (tmp_path / "runs").mkdir()
    for toml in (ROOT / "runs").glob("*.toml"):
        shutil.copy(toml, tmp_path / "runs" / toml.name)
    for name in ("examples", "benchmarks", "schemas"):
        (tmp_path / name).symlink_to(ROOT / name)
    return tmp_path


@pytest.mark.parametrize("doc", [pytest.param(d, marks=[pytest.mark.slow] if d in SLOW else []) for d in DOCS])
def test_every_example_of_the_doc_prints_what_it_shows_or_says_why_it_is_not_run(doc, tmp_path, monkeypatch):
    folder = _folder(tmp_path)
    monkeypatch.chdir(folder)
    monkeypatch.delenv("EVOPOL_DB", raising=False)
    document = SYBIL.parse(ROOT / doc)
    document.namespace["folder"] = folder
    for example in document:
        try:
            example.evaluate()
        except SkipTest:
            pass


def _fences(doc: str):
    """(line number, language, the line before the block) of every fenced block."""
    lines = (ROOT / doc).read_text().splitlines()
    inside = False
    for number, line in enumerate(lines, 1):
        m = FENCE.match(line)
        if not m:
            continue
        if not inside:
            previous = next((lines[k] for k in range(number - 2, -1, -1) if lines[k].strip()), "")
            yield number, m.group(1), previous
        inside = not inside


@pytest.mark.parametrize("doc", DOCS)
def test_every_block_is_run_or_marked_illustrative_with_a_reason(doc):
    problems = []
    for number, language, previous in _fences(doc):
        if language not in LANGUAGES:
            problems.append(f"{doc}:{number}: a block of language {language or 'none'!r}; give one of {sorted(LANGUAGES)}")
        if previous.strip().startswith("<!-- skip") and not SKIP.match(previous):
            problems.append(f"{doc}:{number}: a skip without a reason; write <!-- skip: next \"why\" -->")
        if SKIP.match(previous) and language not in RUN:
            problems.append(f"{doc}:{number}: a skip before a block that never runs")
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("shown, printed, agree", [
    ("best energy 21.23 J per cycle", "best energy 21.2312 J per cycle", True),
    ("best energy 21.23 J per cycle", "best energy 21.24 J per cycle", False),
    ("best energy 16.41 J per cycle", "best energy 21.23 J per cycle", False),
    ("resonance_hz: 1.733...", "resonance_hz: 1.7", False),
    ("resonance_hz: 1.7", "resonance_hz: 1.7", True),
    ("8 columns x 496 samples", "8 columns x 1106 samples", False),
    ("4.73e-05", "4.7312e-05", True),
    ("4.73e-05", "4.74e-05", False),
    ("run 1 (walking-short-1): finished, ...; best", "run 1 (walking-short-1): finished, 8 rollouts, 0:00:04; best", True),
    ("run 1 (walking-short-1)", "run 1 (walking-short-2)", False),
    ("id  name   best", "id     name best", True),
])
def test_a_shown_number_agrees_with_the_printed_one_to_the_digits_it_shows(shown, printed, agree):
    assert line_matches(shown, printed) is agree


def test_a_line_of_dots_stands_for_any_lines_and_every_other_line_must_be_printed():
    assert mismatch(["a 1", "...", "z 2"], ["a 1", "b", "c", "z 2"]) is None
    assert mismatch(["a 1", "...", "z 2"], ["a 1", "z 2"]) is None
    assert mismatch(["a 1", "z 2"], ["a 1", "b", "z 2"]) is not None
    assert mismatch(["a 1", "z 2"], ["a 1"]) is not None


def test_a_session_is_commands_with_their_output_and_backslashes_continue_a_command():
    assert session("$ a \\\n  b\nout 1\n$ c\n") == [("a \\\n  b", ["out 1"]), ("c", [])]


@pytest.mark.parametrize("in_process", [True, False])
def test_a_session_that_prints_other_than_shown_fails_naming_the_command_both_in_process_and_in_bash(
        in_process, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run_session("$ evopolctl --version\nevopolctl 0.1.0\n", tmp_path, in_process=in_process) is None
    problem = run_session("$ evopolctl --version\nevopolctl 0.2.0\n", tmp_path, in_process=in_process)
    assert problem.startswith("$ evopolctl --version\nthe docs show:\nevopolctl 0.2.0") and "evopolctl 0.1.0" in problem
