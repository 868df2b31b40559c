"""`evopolctl sim ...` commands: one MuJoCo rollout, a shake test, the standing robot's modes."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from evopolctl.commands.common import JsonOpt, err, out, parse_knots, print_json, writable

app = typer.Typer(help="Simulate COMAN in MuJoCo (series elastic knees and ankles, DC motors).", no_args_is_help=True)

FileArg = Annotated[Path, typer.Argument(help="TOML file with a [gait] table and an optional [sim] table.")]

#: Metrics `sim run --json` prints, in this order.
RUN_KEYS = (
    "fell", "reason", "energy_per_cycle", "energy_variant", "energy_by_joint", "energy_variants",
    "max_deflection_deg", "spring_energy_per_cycle", "com_offset_mm", "zmp_inside_fraction", "zmp_inside_fraction_measured_feet", "distance_walked", "distance_planned",
    "max_tilt_deg", "realtime_factor", "wall_time_s",
)


def _print(doc: dict[str, Any], json_out: bool) -> None:
    if json_out:
        print_json(doc)
        return
    for key, value in doc.items():
        out.print(f"{key}: {value}", highlight=False)


@app.command("run")
def run(
    file: FileArg,
    out_path: Annotated[Path, typer.Option("--out", help="Where to write the traces (.npz).")],
    knots: Annotated[str | None, typer.Option("--knots", help="Cyclic CoM-height policy knot values in [0, 1], first = last [default: constant nominal height].")] = None,
    json_out: JsonOpt = False,
) -> None:
    """Run one rollout of the file's gait and write its traces (t, current, voltage, deflection, zmp_measured, com, ...).

    Exits 1 when the robot falls (the traces up to the fall are still written).
    """
    import numpy as np

    from evopolctl.gait.com_height import policy_from_knots
    from evopolctl.gait.params import load_gait_params
    from evopolctl.gait.pattern import plan_gait
    from evopolctl.sim.executor import MujocoExecutor
    from evopolctl.sim.params import checked_sampling, load_sim_params

    writable(out_path)
    gait_params, sim_params = load_gait_params(file), load_sim_params(file)
    checked_sampling(gait_params, sim_params, str(file))
    values = parse_knots(knots)
    pattern = plan_gait(gait_params, None if values is None else policy_from_knots(values), sim_params.body())
    outcome = MujocoExecutor(sim_params).run(pattern)
    with out_path.open("wb") as fh:  # a file object: numpy must not append its own suffix
        np.savez_compressed(fh, **outcome.traces)
    err.print(f"wrote {out_path}", highlight=False)
    _print({"out": str(out_path), **{k: outcome.metrics[k] for k in RUN_KEYS}}, json_out)
    if outcome.metrics.get("fell"):
        raise typer.Exit(1)


@app.command("resonance")
def resonance(
    file: FileArg,
    direction: Annotated[str, typer.Option("--direction", help="Axis of the push and of the CoM response: vertical, fore-aft or lateral.")] = "vertical",
    force: Annotated[float, typer.Option("--force", min=0.1, max=100.0, help="Shaker force amplitude, N.")] = 10.0,
    json_out: JsonOpt = False,
) -> None:
    """Shake the standing robot (chirp 0.3-20 Hz on the waist, along --direction) and print the frequency of the CoM's response peak."""
    from evopolctl.coman import RESONANCE_BAND_HZ
    from evopolctl.errors import BadInput
    from evopolctl.gait.params import load_gait_params
    from evopolctl.gait.pattern import plan_gait
    from evopolctl.sim.params import load_sim_params
    from evopolctl.sim.resonance import Direction, resonance as shake

    try:
        axis = Direction(direction)
    except ValueError:
        raise BadInput(f"--direction {direction!r}: choose vertical, fore-aft or lateral") from None
    sim = load_sim_params(file)
    result = shake(plan_gait(load_gait_params(file), body=sim.body()), sim, direction=axis, force=force)
    _print(
        {
            "direction": axis.value,
            "resonance_hz": result.frequency_hz,
            "paper_band_hz": list(RESONANCE_BAND_HZ),
            "in_paper_band": result.in_paper_band,
            "com_height_m": result.com_height,
            "force_n": force,
            "max_deflection_deg": result.max_deflection_deg,
        },
        json_out,
    )


@app.command("modes")
def modes(file: FileArg, json_out: JsonOpt = False) -> None:
    """The linear modes of the robot standing in the file's gait posture: frequency, damping ratio and a label from the mode shape (fore-aft, lateral, vertical, internal)."""
    from evopolctl.coman import RESONANCE_BAND_HZ
    from evopolctl.gait.params import load_gait_params
    from evopolctl.gait.pattern import plan_gait
    from evopolctl.sim.modes import standing_modes
    from evopolctl.sim.params import load_sim_params

    sim = load_sim_params(file)
    found = standing_modes(plan_gait(load_gait_params(file), body=sim.body()), sim)
    if json_out:
        print_json({"paper_band_hz": list(RESONANCE_BAND_HZ), "modes": [m.as_dict() for m in found]})
        return
    for m in found:
        out.print(f"{m.frequency_hz:7.3f} Hz  damping {m.damping_ratio:5.3f}  {m.label:9s}  "
                  f"CoM x,y,z {m.com_direction}  most: {m.dominant_joint}", highlight=False, soft_wrap=True)
