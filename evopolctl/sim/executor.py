"""Run a planned gait on the MuJoCo model of COMAN and measure it.

:class:`MujocoExecutor` turns a :class:`~evopolctl.gait.pattern.GaitPattern` into drive
references (spring and inverse-dynamics feed-forward, :mod:`evopolctl.sim.feedforward`),
simulates with ``mujoco.rollout`` in chunks of ``check_interval`` seconds (a fall ends the
rollout at the next check; the feed-forward of the next chunk is computed while one is
simulated, on a thread of its own, and never for chunks after a fall), reads the robot's
measurement channels off the recorded sensors (:func:`channels`) and measures them with
:func:`evopolctl.execution.measure`, as the robot executor measures its telemetry.

Traces are returned at the pattern's sample times; energy is integrated at the simulation step.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from mujoco import rollout

from evopolctl.coman import DRIVE, Side, coulomb_friction
from evopolctl.errors import BadInput
from evopolctl.execution import Outcome, measure, tilt
from evopolctl.sim import motor
from evopolctl.sim.controller import (ClosedLoop, ComanReferences, LoadFriction, Stabilizer, coman_references,
                                      steps_per_period)
from evopolctl.sim.feedforward import DriveReference, InverseDynamics
from evopolctl.sim.model import STATE_SPEC, ComanModel, load_model
from evopolctl.sim.params import Controller, SimParams, steps_per_sample

if TYPE_CHECKING:
    from evopolctl.gait.pattern import GaitPattern


@dataclass(frozen=True)
class _Plan:
    """The pattern's references on the simulation grid (``ratio`` steps per pattern sample)."""

    waist: np.ndarray
    joints: np.ndarray
    contact: np.ndarray
    zmp: np.ndarray
    ratio: int


def _on_sim_grid(pattern: GaitPattern, timestep: float) -> _Plan:
    try:
        ratio = steps_per_sample(pattern.dt, timestep)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    if ratio == 1:
        return _Plan(pattern.waist, pattern.joints, pattern.contact, pattern.zmp_ref, 1)
    t_sim = np.arange(pattern.n * ratio) * timestep

    def lerp(x: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(t_sim, pattern.t, c) for c in x.T])

    return _Plan(
        waist=lerp(pattern.waist),
        joints=lerp(pattern.joints),
        contact=np.repeat(pattern.contact, ratio, axis=0),
        zmp=lerp(pattern.zmp_ref),
        ratio=ratio,
    )


#: Motor speed over which the friction compensation reaches its full value, rad/s (joint side).
FRICTION_COMPENSATION_SPEED = 0.02


def drive_controls(cm: ComanModel, ref: DriveReference, params: SimParams) -> np.ndarray:
    """The dcmotors' inputs per step, shape (n, nu): rotor angle, rotor speed, rotor torque.

    Without ``spring_feedforward`` the motor side aims at the link reference; without
    ``torque_feedforward`` the torque input is zero (position PD alone). ``friction_compensation``
    adds the modelled Coulomb friction in the direction of the planned motor speed (a tanh over
    :data:`FRICTION_COMPENSATION_SPEED`, so the torque does not jump where the motion reverses).
    """
    n_gear = DRIVE.gear_ratio
    if params.spring_feedforward:
        angle, speed = ref.motor_angle, ref.motor_speed
    else:
        angle, speed = ref.link_angle, ref.link_speed
    ctrl = np.zeros((angle.shape[0], cm.model.nu))
    ctrl[:, cm.ctrl_pos] = n_gear * angle
    ctrl[:, cm.ctrl_vel] = n_gear * speed
    torque = ref.motor_torque if params.torque_feedforward else np.zeros_like(angle)
    if params.friction_compensation:
        torque = torque + coulomb_friction() * np.tanh(ref.motor_speed / FRICTION_COMPENSATION_SPEED)
    ctrl[:, cm.ctrl_ff] = torque / n_gear
    return ctrl


def initial_state(cm: ComanModel, qpos: np.ndarray) -> np.ndarray:
    """Rollout state at rest in configuration ``qpos`` at time 0."""
    d = mujoco.MjData(cm.model)
    d.qpos[:] = qpos
    mujoco.mj_forward(cm.model, d)
    state = np.empty(cm.nstate)
    mujoco.mj_getState(cm.model, d, state, STATE_SPEC)
    return state


def fall_check(qpos: np.ndarray, t: np.ndarray, waist_plan_z: np.ndarray, params: SimParams) -> tuple[int, str] | None:
    """First sample where the robot has fallen, and why; None if it stands.

    Parameters
    ----------
    qpos : ndarray, shape (n, nq)
    t : ndarray, shape (n,)
        Times, s.
    waist_plan_z : ndarray, shape (n,)
        Planned waist height, m.
    params : SimParams
        ``fall_height_drop`` and ``fall_tilt_deg``.
    """
    drop = waist_plan_z - qpos[:, 2]
    tilt_deg = np.rad2deg(tilt(qpos[:, 3:7]))
    bad = (drop > params.fall_height_drop) | (tilt_deg > params.fall_tilt_deg) | ~np.isfinite(qpos).all(axis=1)
    if not bad.any():
        return None
    i = int(np.argmax(bad))
    if not np.isfinite(qpos[i]).all():
        return i, f"simulation diverged at t = {t[i]:.3f} s"
    if drop[i] > params.fall_height_drop:
        return i, (f"fell: waist {drop[i] * 100:.1f} cm below its planned height at t = {t[i]:.3f} s "
                   f"(limit {params.fall_height_drop * 100:.1f} cm)")
    return i, f"fell: waist tilted {tilt_deg[i]:.1f} deg at t = {t[i]:.3f} s (limit {params.fall_tilt_deg:.1f} deg)"


#: Control rows of steps ``start`` to ``stop`` (excluded), shape (stop - start, nu).
Controls = Callable[[int, int], np.ndarray]
#: One chunk as simulated: time (c,), qpos (c, nq) and sensors (c, nsensordata) at each step's start.
_Chunk = tuple[np.ndarray, np.ndarray, np.ndarray]


def _rollout_chunks(cm: ComanModel, data: mujoco.MjData, state0: np.ndarray, controls: Controls,
                    bounds: list[tuple[int, int]], loop: ClosedLoop | None) -> Iterator[_Chunk]:
    """``mujoco.rollout`` of each chunk, the next chunk's inputs computed meanwhile; with
    ``loop``, the controller's per-step work runs in MuJoCo's control callback."""
    m = cm.model

    def physics(state: np.ndarray, ctrl: np.ndarray, stop: int) -> tuple[np.ndarray, np.ndarray]:
        if loop is None:
            return rollout.rollout(m, data, state[None], ctrl[None])
        with loop.installed():
            out = rollout.rollout(m, data, state[None], ctrl[None])
        # once per step (implicitfast: one forward pass), unless a divergence cut the rollout short
        if loop.step != stop and not data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            raise RuntimeError(f"closed loop out of step: {loop.step} control calls for {stop} steps")
        return out

    state = state0
    with ThreadPoolExecutor(max_workers=1) as pool:
        next_ctrl = controls(*bounds[0])
        for j, (_, stop) in enumerate(bounds):
            running = pool.submit(physics, state, next_ctrl, stop)
            if j + 1 < len(bounds):
                next_ctrl = controls(*bounds[j + 1])
            states, sensors = running.result()
            states, sensors = states[0], sensors[0]
            # state k is after step k; the sensors of step k were computed before it
            before = np.vstack([state[None], states[:-1]])
            yield before[:, 0], before[:, cm.state_qpos : cm.state_qpos + m.nq], sensors
            state = states[-1]


def closed_loop(cm: ComanModel, data: mujoco.MjData, ctrl: Controls | ComanReferences,
                params: SimParams) -> ClosedLoop | None:
    """The per-step work of a rollout, if it has any: the ``coman`` controller's feedback, and
    the drives' load-dependent friction under either controller."""
    coman = isinstance(ctrl, ComanReferences)
    if not (coman or params.joint_friction_load):
        return None
    return ClosedLoop(cm, data, ctrl.tick if coman else steps_per_period(params, cm.timestep),
                      Stabilizer(cm, ctrl, params, data) if coman else None,
                      LoadFriction(cm, params.joint_friction_load, data) if params.joint_friction_load else None)


def _diverged(t: np.ndarray) -> tuple[int, str]:
    """Where MuJoCo reset a diverged state in a chunk (its clock restarts), and the reason."""
    back = np.flatnonzero(np.diff(t) <= 0)
    i = int(back[0]) if back.size else t.size - 1
    return i, (f"simulation diverged at t = {t[i]:.3f} s (MuJoCo: bad acceleration, the state was reset; "
               "a smaller sim.timestep or softer settings may help)")


def simulate_chunks(
    cm: ComanModel, state0: np.ndarray, ctrl: np.ndarray | Controls | ComanReferences, waist_plan_z: np.ndarray,
    params: SimParams,
) -> Iterator[tuple[np.ndarray, np.ndarray, str | None]]:
    """Roll out ``ctrl`` chunk by chunk (``check_interval`` s each), yielding each as it is simulated.

    A chunk in which MuJoCo found a diverged state (its ``mjWARN_BADQACC`` warning: it resets
    the state to the model's default and goes on, raising nothing) ends the rollout as a fall
    does, with the reason "simulation diverged".

    Parameters
    ----------
    ctrl : ndarray, shape (n, nu), Controls or ComanReferences
        The inputs of every step, or a function that computes those of a range of steps (called
        for the next chunk while the current one is simulated, as ``mujoco.rollout`` releases
        the GIL, and never for chunks after a fall), both open loop; or the ``coman``
        controller's references, run closed loop. ``mujoco.rollout`` steps every chunk; the
        closed loop's feedback, and ``joint_friction_load``, run in its control callback
        (:func:`closed_loop`).
    waist_plan_z : ndarray, shape (n,)
        Planned waist height, m (n is the number of steps).

    Yields
    ------
    qpos : ndarray, shape (c, nq)
        Configuration at the start of each step of the chunk.
    sensordata : ndarray, shape (c, nsensordata)
        Sensors of each step (computed at its start, like ``qpos``).
    reason : str or None
        The fall, if the robot fell in this chunk: the arrays end at the fallen sample and this
        is the last chunk.
    """
    m = cm.model
    n = waist_plan_z.shape[0]
    chunk = max(1, round(params.check_interval / m.opt.timestep))
    bounds = [(start, min(n, start + chunk)) for start in range(0, n, chunk)]
    if params.joint_friction_load:  # the friction changes the model: a copy of the rollout's own
        cm = dataclasses.replace(cm, model=copy.copy(m))
        m = cm.model
    data = mujoco.MjData(m)
    if isinstance(ctrl, ComanReferences):
        controls = ctrl.controls
    else:
        controls = ctrl if callable(ctrl) else lambda start, stop: ctrl[start:stop]
    chunks = _rollout_chunks(cm, data, state0, controls, bounds, closed_loop(cm, data, ctrl, params))
    bad_qacc = data.warning[mujoco.mjtWarning.mjWARN_BADQACC]
    for (start, stop), (t, qpos, sensors) in zip(bounds, chunks):
        fall = _diverged(t) if bad_qacc.number else fall_check(qpos, t, waist_plan_z[start:stop], params)
        if fall is not None:
            i, reason = fall
            yield qpos[: i + 1], sensors[: i + 1], reason
            return
        yield qpos, sensors, None


def simulate(
    cm: ComanModel, state0: np.ndarray, ctrl: np.ndarray | Controls | ComanReferences, waist_plan_z: np.ndarray,
    params: SimParams
) -> tuple[np.ndarray, np.ndarray, str | None]:
    """Roll out ``ctrl`` in chunks (:func:`simulate_chunks`), stopping at the first chunk that
    ends in a fall.

    Returns
    -------
    qpos : ndarray, shape (k, nq)
        Configuration at the start of each simulated step (k = n, or fewer after a fall).
    sensordata : ndarray, shape (k, nsensordata)
        Sensors of each step (computed at its start, like ``qpos``).
    reason : str or None
        The fall, if any (the arrays end at the fallen sample).
    """
    qpos, sensors, reasons = zip(*simulate_chunks(cm, state0, ctrl, waist_plan_z, params))
    return np.vstack(qpos), np.vstack(sensors), reasons[-1]


def channels(cm: ComanModel, qpos: np.ndarray, sensordata: np.ndarray) -> dict[str, np.ndarray]:
    """The robot's measurement channels (:data:`evopolctl.execution.CHANNELS`) of simulated steps.

    Parameters
    ----------
    qpos : ndarray, shape (k, nq)
    sensordata : ndarray, shape (k, nsensordata)
        Of the same steps (as :func:`simulate` returns them).
    """
    current = motor.current(sensordata[:, cm.sensor_torque])
    wrench = np.stack([sensordata[:, a + 1:a + 10] for a in (cm.sensor_wrench[Side.LEFT], cm.sensor_wrench[Side.RIGHT])],
                      axis=1)
    return {
        "current": current,
        "voltage": motor.voltage(current, sensordata[:, cm.sensor_speed]),
        "motor_angle": qpos[:, cm.motor_qpos],
        "link_angle": cm.link_angles(qpos),
        "foot_wrench": wrench,
        "imu_quat": qpos[:, 3:7],
        "imu_gyro": sensordata[:, cm.sensor_gyro:cm.sensor_gyro + 3],
        "imu_acc": sensordata[:, cm.sensor_acc:cm.sensor_acc + 3],
        "base_pos": qpos[:, 0:3],
        "com": sensordata[:, cm.sensor_com:cm.sensor_com + 3],
    }


@dataclass(frozen=True)
class Actuation:
    """How the selected controller drives a planned motion (:func:`prepare`).

    Attributes
    ----------
    inputs : Controls or ComanReferences
        For :func:`simulate_chunks`: the ``ideal`` controller's open-loop inputs, computed a
        range of steps at a time, or the ``coman`` controller's references.
    state0 : ndarray, shape (nstate,)
        The initial state, at rest with the springs loaded as the controller's model predicts.
    deflection : callable
        ``deflection(k)``: the spring deflections that model predicts for the first k steps,
        rad, shape (k, 4).
    """

    inputs: Controls | ComanReferences
    state0: np.ndarray
    deflection: Callable[[int], np.ndarray]


def prepare(cm: ComanModel, waist: np.ndarray, joints: np.ndarray, contact: np.ndarray, zmp: np.ndarray,
            params: SimParams) -> Actuation:
    """The :class:`Actuation` of a planned motion on the simulation grid under ``params.controller``.

    Parameters
    ----------
    waist : ndarray, shape (n, 3)
        Planned waist origin, m.
    joints : ndarray, shape (n, 12)
        Planned link angles, rad.
    contact : ndarray of bool, shape (n, 2)
    zmp : ndarray, shape (n, 2)
        Planned ZMP, m.
    """
    if params.controller is Controller.COMAN:
        refs = coman_references(cm, waist, joints, contact, zmp, params)
        return Actuation(refs, initial_state(cm, refs.qpos0), refs.deflection)
    ff = InverseDynamics(cm, waist, joints, contact, zmp, cm.timestep)
    return Actuation(lambda start, stop: drive_controls(cm, ff.reference(start, stop), params),
                 initial_state(cm, ff.reference(0, 1).qpos[0]), lambda k: ff.reference(0, k).deflection)


class MujocoExecutor:
    """Executes gait patterns on the MuJoCo COMAN model (one rollout per :meth:`run`)."""

    name = "mujoco"

    def __init__(self, params: SimParams | None = None):
        self.params = params or SimParams()
        self.model = load_model(self.params)

    def run(self, pattern: GaitPattern) -> Outcome:
        """Simulate ``pattern`` and measure it; a fall gives status ``failed`` and the reason."""
        wall0 = time.perf_counter()
        cm, p = self.model, self.params
        plan = _on_sim_grid(pattern, cm.timestep)
        drive = prepare(cm, plan.waist, plan.joints, plan.contact, plan.zmp, p)
        qpos, sensors, reason = simulate(cm, drive.state0, drive.inputs, plan.waist[:, 2], p)
        return measure(pattern, channels(cm, qpos, sensors), step=cm.timestep, energy_variant=p.energy_variant,
                       deflection_planned=drive.deflection(qpos.shape[0])[::plan.ratio], reason=reason,
                       wall_s=time.perf_counter() - wall0,
                       execution={"timestep_s": cm.timestep, "controller": p.controller.value},
                       spring_stiffness=cm.spring_stiffness)
