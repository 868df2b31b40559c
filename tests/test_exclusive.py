"""Under pytest-xdist a test marked ``exclusive`` runs while no other test does (tests/conftest.py)."""

import json
from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

SUITE = '''
import json, os, time
import pytest

def spans(name):
    start = time.monotonic()
    time.sleep(0.3)
    with open(os.environ["SPANS"], "a") as f:
        f.write(json.dumps([name, start, time.monotonic()]) + "\\n")

@pytest.mark.parametrize("i", range(6))
def test_shared(i):
    spans(f"shared-{i}")

@pytest.mark.exclusive
@pytest.mark.parametrize("i", range(3))
def test_alone(i):
    spans(f"alone-{i}")
'''


@pytest.mark.slow
def test_an_exclusive_test_overlaps_no_other_while_shared_ones_run_side_by_side(pytester, tmp_path, monkeypatch):
    pytester.makeconftest((Path(__file__).parent / "conftest.py").read_text())
    pytester.makeini('[pytest]\nmarkers =\n    exclusive: alone\n')
    pytester.makepyfile(test_suite=SUITE)
    monkeypatch.setenv("SPANS", str(tmp_path / "spans.jsonl"))
    result = pytester.runpytest_subprocess("-n", "2", "-p", "xdist")
    result.assert_outcomes(passed=9)
    spans = [json.loads(line) for line in (tmp_path / "spans.jsonl").read_text().splitlines()]

    def overlap(a, b):
        return a[1] < b[2] and b[1] < a[2]

    alone = [s for s in spans if s[0].startswith("alone")]
    assert len(alone) == 3
    assert not any(overlap(a, s) for a in alone for s in spans if s is not a)
    shared = [s for s in spans if s[0].startswith("shared")]
    assert any(overlap(a, b) for a in shared for b in shared if a is not b)  # the two workers do work side by side
