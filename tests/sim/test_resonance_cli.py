"""`sim resonance` and `sim run` on the command line; the resonance figure itself."""

import json
from pathlib import Path

import numpy as np
import pytest

from evopolctl.cli import main
from evopolctl.sim.resonance import Direction, resonance

SIM_TOML = Path(__file__).resolve().parents[2] / "runs" / "sim.toml"


def _cli(args: list[str]) -> int:
    """Run the console entry point; its exit code (0 when it returns)."""
    try:
        main(args)
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


def test_vertical_resonance_of_the_standing_model_is_the_springs_mode(short_pattern):
    """156 Nm/rad springs under 18 kg at the nominal crouch: a mode near 9 Hz (docs/coman-model.md)."""
    r = resonance(short_pattern, duration=20.0)
    assert 5.0 < r.frequency_hz < 13.0
    assert not r.in_paper_band
    assert r.max_deflection_deg < 11.25


@pytest.mark.slow
def test_sim_run_json_and_npz_carry_the_named_traces(tmp_path, capsys):
    out = tmp_path / "r.npz"
    assert _cli(["sim", "run", str(SIM_TOML), "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for key in ("fell", "reason", "energy_per_cycle", "energy_by_joint", "energy_variants",
                "max_deflection_deg", "zmp_inside_fraction", "distance_walked", "realtime_factor"):
        assert key in doc
    z = np.load(out)
    n = z["t"].shape[0]
    assert z["current"].shape == (n, 12) and z["voltage"].shape == (n, 12)
    assert z["joint_names"].shape == (12,) and z["deflection"].shape == (n, 4)
    assert z["zmp_measured"].shape == (n, 2) and z["com"].shape == (n, 3)
    assert z["foot_left"].shape == (n, 3) and z["contact"].shape == (n, 2) and z["foot_size"].shape == (2,)


def test_sim_resonance_prints_a_frequency(capsys):
    assert _cli(["sim", "resonance", str(SIM_TOML), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["resonance_hz"] > 0 and doc["paper_band_hz"] == [0.925, 1.04]


def test_bad_sim_field_is_exit_code_2_naming_the_field(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[gait]\nwait_2 = 1.0\n[sim]\ntimestep = 0.01\n")
    assert _cli(["sim", "run", str(cfg), "--out", str(tmp_path / "x.npz")]) == 2
    assert "sim.timestep" in capsys.readouterr().err


def test_unknown_sim_field_is_refused(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[gait]\nwait_2 = 1.0\n[sim]\ngain = 3\n")
    assert _cli(["sim", "resonance", str(cfg)]) == 2
    assert "sim.gain" in capsys.readouterr().err


def test_the_linear_vertical_mode_is_the_shakers_vertical_peak(short_pattern):
    """The linearisation (sim modes) and the chirp (sim resonance) agree on the vertical mode."""
    from evopolctl.sim.modes import standing_modes

    modes = standing_modes(short_pattern)
    vertical = [m for m in modes if m.label == "vertical" and m.damping_ratio < 0.2]
    assert len(vertical) == 1
    shaken = resonance(short_pattern, duration=20.0)
    assert vertical[0].frequency_hz == pytest.approx(shaken.frequency_hz, rel=0.05)


def test_the_slowest_resonance_of_the_standing_robot_is_the_fore_aft_sway(short_pattern):
    from evopolctl.sim.modes import standing_modes

    # a resonance is a lightly damped mode (the slowest mode of all is a nearly critically
    # damped lateral one)
    slowest = next(m for m in standing_modes(short_pattern) if m.damping_ratio < 0.3)
    assert slowest.label == "fore-aft" and 0.5 < slowest.frequency_hz < 3.0
    assert slowest.com_direction[0] == 1.0


@pytest.mark.slow
def test_sim_modes_json_and_resonance_directions_on_the_command_line(capsys):
    assert _cli(["sim", "modes", str(SIM_TOML), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {"fore-aft", "lateral", "vertical"} <= {m["label"] for m in doc["modes"]}
    assert all(set(m) == {"frequency_hz", "damping_ratio", "label", "com_direction", "com_ratio", "dominant_joint"}
               for m in doc["modes"])
    assert _cli(["sim", "resonance", str(SIM_TOML), "--direction", "fore-aft", "--json"]) == 0
    shaken = json.loads(capsys.readouterr().out)
    assert shaken["direction"] == "fore-aft" and 0.5 < shaken["resonance_hz"] < 3.0
    assert _cli(["sim", "resonance", str(SIM_TOML), "--direction", "up"]) == 2
    assert "--direction 'up'" in capsys.readouterr().err


@pytest.mark.slow
def test_under_coman_the_standing_robot_is_shaken_under_its_balance_loop_and_modes_refuse(short_pattern, tmp_path,
                                                                                         capsys):
    from evopolctl.sim.params import SimParams

    ideal = resonance(short_pattern, direction=Direction.FORE_AFT, duration=20.0)
    closed = resonance(short_pattern, SimParams(controller="coman"), direction=Direction.FORE_AFT, duration=20.0)
    # the stabilizer pushes the CoM back toward the soles: the sway is stiffer, its peak higher
    assert 0.5 < ideal.frequency_hz < closed.frequency_hz < 3.0
    cfg = tmp_path / "coman.toml"
    cfg.write_text(SIM_TOML.read_text().replace("[sim]\n", '[sim]\ncontroller = "coman"\n', 1))
    assert _cli(["sim", "modes", str(cfg)]) == 2
    assert "sim resonance" in capsys.readouterr().err
