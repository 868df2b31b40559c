"""The operator's prompt before each rollout: run, skip, abort; --yes for a supervised batch."""

import io

import pytest
from rich.console import Console

from evopolctl.robot.client.errors import AbortCode, RobotAborted
from evopolctl.robot.client.operator import AutoConfirm, ConsolePrompt, Decision, RolloutSummary, operator_for
from evopolctl.execution import RolloutStatus

from tests.robot.conftest import robot_executor

pytestmark = pytest.mark.exclusive  # wall-clock timing (heartbeats, stops within a second)


def _prompt(answers: str) -> tuple[ConsolePrompt, io.StringIO]:
    shown = io.StringIO()
    return ConsolePrompt(stdin=io.StringIO(answers), console=Console(file=shown, width=200)), shown


SUMMARY = RolloutSummary(label="run 1 rollout 7", address="tcp://127.0.0.1:1", duration_s=4.95, samples=4951,
                         com_height_range=(0.305, 0.34), max_predicted_deflection_deg=4.4,
                         deflection_limit_deg=11.25, max_joint_speed=3.0)


@pytest.mark.parametrize("answer, decision", [("r\n", Decision.RUN), ("run\n", Decision.RUN), ("S\n", Decision.SKIP),
                                              ("abort\n", Decision.ABORT), ("what\nmaybe\ns\n", Decision.SKIP)])
def test_the_prompt_reads_run_skip_or_abort(answer, decision):
    prompt, shown = _prompt(answer)
    assert prompt.confirm(SUMMARY) is decision
    assert "run 1 rollout 7" in shown.getvalue() and "4.40 of 11.25 deg" in shown.getvalue()


@pytest.mark.parametrize("answer", ["", "x\ny\nz\n"])
def test_end_of_input_or_no_answer_aborts(answer):
    assert _prompt(answer)[0].confirm(SUMMARY) is Decision.ABORT


def test_yes_confirms_every_rollout_and_announces_it():
    shown = io.StringIO()
    assert AutoConfirm(Console(file=shown, width=200)).confirm(SUMMARY) is Decision.RUN
    assert "robot: running run 1 rollout 7" in shown.getvalue()
    assert isinstance(operator_for(True), AutoConfirm) and isinstance(operator_for(False), ConsolePrompt)


def test_a_skipped_rollout_is_failed_and_never_sent(bridge, short_pattern):
    server = bridge()
    out = robot_executor(server, operator=_prompt("s\n")[0]).run(short_pattern)
    assert out.status is RolloutStatus.FAILED and out.reason == "skipped by the operator"
    assert out.metrics["rejected_by"] == "operator"
    assert [e.event for e in server.events] == ["listening"]


def test_an_abort_at_the_prompt_raises_before_anything_is_sent(bridge, short_pattern):
    server = bridge()
    with pytest.raises(RobotAborted) as info:
        robot_executor(server, operator=_prompt("a\n")[0]).run(short_pattern, label="run 3 rollout 12")
    assert info.value.code is AbortCode.OPERATOR and "run 3 rollout 12" in info.value.reason
    assert [e.event for e in server.events] == ["listening"]


def test_the_prompt_comes_after_the_safety_checks_and_names_the_bridge(bridge, short_pattern):
    server = bridge()
    prompt, shown = _prompt("r\n")
    assert robot_executor(server, operator=prompt).run(short_pattern, label="L1").status is RolloutStatus.OK
    assert f"L1 on {server.address}" in shown.getvalue()
    assert server.events_of("upload")[0].detail["rollout"] == "L1"
