"""`evopolctl gait plan`: writes the pattern's arrays, draws the figures, refuses bad input."""

import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from evopolctl.commands import gait
from evopolctl.errors import BadInput, ConfigError, GaitError

REPO = Path(__file__).resolve().parents[2]
NAMES = ("t", "com", "zmp_ref", "foot_left", "foot_right", "contact", "foot_size", "joints", "joint_names")


@pytest.fixture
def invoke(tmp_path):
    root = typer.Typer()
    root.add_typer(gait.app, name="gait")  # mounted as evopolctl.cli mounts it
    cfg = tmp_path / "gait.toml"
    cfg.write_text("[gait]\nwait_1 = 0.2\ninitialization = 0.3\nwait_2 = 0.5\nwait_end = 0.3\nn_cycles = 1\n")

    def run(*args):
        return CliRunner().invoke(root, ["gait", "plan", *[str(a).replace("CFG", str(cfg)) for a in args]])

    return run


def test_plan_writes_the_named_arrays(invoke, tmp_path):
    out = tmp_path / "sub" / "pattern.npz"
    res = invoke("CFG", "--out", out, "--json")
    assert res.exit_code == 0, res.output
    with np.load(out) as d:
        assert set(NAMES) <= set(d.files)
        n = d["t"].shape[0]
        assert d["com"].shape == (n, 3) and d["zmp_ref"].shape == (n, 2) and d["contact"].shape == (n, 2)
        assert d["joints"].shape == (n, 12) and d["joint_names"].shape == (12,)
        assert np.all(d["com"][int(1.0 / 0.001):, 2] == 0.305)  # no --knots: constant nominal height
    doc = json.loads(res.stdout)
    assert doc["zmp_ref_inside_support"] is True and doc["samples"] == n


def test_plan_with_knots_and_plots(invoke, tmp_path):
    out = tmp_path / "p.npz"
    res = invoke("CFG", "--knots", "0.5,0.8,0.2,0.5", "--out", out, "--plot", tmp_path / "fig")
    assert res.exit_code == 0, res.output
    assert (tmp_path / "fig" / "gait-plan.png").stat().st_size > 10_000
    assert (tmp_path / "fig" / "gait-com.png").exists()
    with np.load(out) as d:
        assert np.ptp(d["com"][d["measured"], 2]) > 0.01


@pytest.mark.parametrize(
    "args, error",
    [(("--knots", "0.5,0.8,0.2"), GaitError), (("--knots", "0.5,x,0.5"), BadInput), (("--knots", "0.5,1.5,0.5"), GaitError)],
)
def test_bad_knots_are_bad_input(invoke, tmp_path, args, error):
    res = invoke("CFG", *args, "--out", tmp_path / "p.npz")
    assert isinstance(res.exception, error)  # the CLI maps BadInput to exit code 2
    assert not (tmp_path / "p.npz").exists()


def test_bad_config_names_the_field(invoke, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[gait]\nstep_length = -0.1\n")
    res = invoke(bad, "--out", tmp_path / "p.npz")
    assert isinstance(res.exception, ConfigError)
    assert "gait.step_length" in str(res.exception)


def test_the_documented_example_runs(invoke, tmp_path):
    res = invoke(REPO / "runs" / "gait.toml", "--out", tmp_path / "g.npz")
    assert res.exit_code == 0, res.output
    assert "steps: 10" in res.stdout
