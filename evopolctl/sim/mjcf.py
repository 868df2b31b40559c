"""MJCF of COMAN's compliant lower body, generated from the numbers in :mod:`evopolctl.coman`.

The model is written as text so that every number keeps one home (evopolctl/coman.py) and the
XML stays readable (``python -m evopolctl.sim.mjcf`` prints it). docs/coman-model.md lists
each number and its source.

Structure (MuJoCo Menagerie habits: default classes, radians, named everything):

- ``waist`` on a free joint ``root``. The waist's 3 DoF are held rigid (one body, 4.41 kg); a
  payload (``payload`` body, :attr:`Mechanics.payload_mass`) can ride on it.
- Every link's mass, centre of mass and inertia tensor are the public URDF's
  (:func:`~evopolctl.coman.leg_inertials`, :func:`~evopolctl.coman.waist_inertial`); the boxes
  are visuals only.
- Per leg ``{l,r}``: bodies ``hip_motor -> thigh_upper -> thigh_lower -> shank -> foot_motor
  -> foot``, each entered through one joint of :data:`~evopolctl.coman.LEG_JOINTS`.
- Rigid joints are one hinge named as in :data:`~evopolctl.coman.JOINT_NAMES`. A series
  elastic joint (:data:`~evopolctl.coman.SEA_JOINTS`) is two coaxial hinges in one body:
  ``<name>_motor`` (motor side: limits, friction, driven by the actuator) then
  ``<name>_spring`` (stiffness 156 Nm/rad, range +-11.25 deg). Link angle = motor + spring.
- One ``dcmotor`` per joint, named as the joint in :data:`~evopolctl.coman.JOINT_NAMES`,
  gear N = 100 on the motor-side hinge, rotor inertia as actuator armature (reflected N^2 J),
  current-controlled PD in rotor space with three inputs per actuator: ``pos vel ff``.
"""

from __future__ import annotations

from dataclasses import dataclass

from evopolctl.coman import (
    COULOMB_FRICTION_LINK,
    DRIVE,
    GEOMETRY,
    JOINT_NAMES,
    Inertial,
    SEA_DEFLECTION_LIMIT,
    SEA_JOINTS,
    SEA_STIFFNESS,
    Side,
    joint_limits,
    leg_inertials,
    payload_inertial,
    waist_inertial,
)

#: Name of the free joint of the waist.
ROOT_JOINT = "root"
#: Floor geom and per-side sole geom names (``l_sole``, ``r_sole``).
FLOOR_GEOM = "floor"
#: Site at the waist where the vertical shaker of ``sim resonance`` pushes.
SHAKER_SITE = "waist_shaker"
SHAKER_ACTUATOR = "waist_shaker"
#: Largest shaker force, N (the resonance test uses a few newtons).
SHAKER_FORCE_LIMIT = 200.0


def motor_joint(name: str) -> str:
    """MJCF hinge that a joint's actuator drives: ``<name>_motor`` for an SEA, else ``name``."""
    return f"{name}_motor" if name in SEA_JOINTS else name


def spring_joint(name: str) -> str:
    """MJCF spring hinge of an SEA joint: ``<name>_spring``."""
    return f"{name}_spring"


def sole_geom(side: Side) -> str:
    return f"{side.value}_sole"


def sole_site(side: Side) -> str:
    """Site on the sole directly below the ankle axes (the gait's foot point)."""
    return f"{side.value}_sole_point"


def sole_centre_site(side: Side) -> str:
    """Site at the centre of the sole box (``foot_x_offset`` ahead of the sole point)."""
    return f"{side.value}_sole_centre"


def foot_body(side: Side) -> str:
    return f"{side.value}_foot"


@dataclass(frozen=True)
class LinkShape:
    """A link's visual box: size (x, y, z) and centre in the body frame, m (the link lengths
    of :data:`~evopolctl.coman.GEOMETRY` and COMAN's outline; no mass: see :func:`_inertial`)."""

    size: tuple[float, float, float]
    centre: tuple[float, float, float]  # y is for the left leg; mirrored for the right


G = GEOMETRY
#: Per-leg link shapes, keyed as :data:`~evopolctl.coman.URDF_LEG_INERTIALS`.
LEG_SHAPES: dict[str, LinkShape] = {
    "hip_motor": LinkShape((0.08, 0.05, 0.08), (0.0, G.hip_roll_y / 2, 0.0)),
    "thigh_upper": LinkShape((0.07, 0.07, G.roll_to_yaw_z), (0.0, 0.0, -G.roll_to_yaw_z / 2)),
    "thigh_lower": LinkShape((0.07, 0.07, G.yaw_to_knee_z), (0.0, 0.0, -G.yaw_to_knee_z / 2)),
    "shank": LinkShape((0.06, 0.06, G.shank), (0.0, 0.0, -G.shank / 2)),
    "foot_motor": LinkShape((0.05, 0.05, 0.04), (0.0, 0.0, 0.0)),
    "foot": LinkShape((G.foot_length, G.foot_width, 0.03), (G.foot_x_offset, 0.0, -G.ankle_to_sole + 0.015)),
}
#: Waist (pelvis) block: centre a little above the hip pitch axes.
WAIST_SHAPE = LinkShape((0.12, 0.20, 0.10), (0.0, 0.0, 0.04))
#: Sole box half-thickness, m (the box's lower face is the sole, 60.3 mm below the ankle).
SOLE_HALF_THICKNESS = 0.01


@dataclass(frozen=True)
class Mechanics:
    """The joints' passive mechanics: springs and friction (the ``[sim]`` table's settings).

    Attributes
    ----------
    spring_stiffness : float
        Of each SEA spring hinge, Nm/rad (COMAN: 156; a large value is practically rigid).
    spring_damping : float
        Viscous damping of each SEA spring hinge, Nm s/rad.
    joint_friction : bool
        Coulomb friction on every joint, link side, at :data:`~evopolctl.coman.COULOMB_FRICTION_LINK`
        (MuJoCo's ``frictionloss`` on the motor-side hinge); False: none.
    joint_damping : float
        Viscous friction on every joint, link side, Nm s/rad (MuJoCo's joint ``damping``).
    payload_mass : float
        A load fixed on the waist, kg (:func:`~evopolctl.coman.payload_inertial`; 0: none).
    payload_height : float
        Height of the payload's CoM above the waist origin, m.
    """

    spring_stiffness: float = SEA_STIFFNESS
    spring_damping: float = 0.0
    joint_friction: bool = True
    joint_damping: float = 0.0
    payload_mass: float = 0.0
    payload_height: float = 0.0


@dataclass(frozen=True)
class DriveGains:
    """Joint-space PD gains of the motor-side servo; the MJCF gets them in rotor space (/N^2)."""

    kp: float  # Nm/rad
    kd: float  # Nm s/rad


def _f(*xs: float) -> str:
    return " ".join(f"{x:.12g}" for x in xs)


def _inertial(inertial: Inertial) -> str:
    return (f'<inertial pos="{_f(*inertial.com)}" mass="{inertial.mass:.12g}" '
            f'fullinertia="{_f(*inertial.inertia)}"/>')


def _visual(shape: LinkShape, sign: float) -> str:
    x, y, z = shape.centre
    return f'<geom class="visual" type="box" size="{_f(*(s / 2 for s in shape.size))}" pos="{_f(x, sign * y, z)}"/>'


_AXES = {"hip_pitch": "0 1 0", "hip_roll": "1 0 0", "hip_yaw": "0 0 1", "knee": "0 1 0", "ankle_roll": "1 0 0", "ankle_pitch": "0 1 0"}


def _joints(name: str, mech: Mechanics) -> list[str]:
    joint = name.split("_", 1)[1]
    lo, hi = joint_limits(name)
    fric = COULOMB_FRICTION_LINK[joint] if mech.joint_friction else 0.0
    axis = _AXES[joint]
    common = f'axis="{axis}" range="{_f(lo, hi)}" frictionloss="{fric:.12g}"'
    if mech.joint_damping:
        common += f' damping="{mech.joint_damping:.12g}"'
    if name not in SEA_JOINTS:
        return [f'<joint name="{name}" class="drive_joint" {common}/>  <!-- link angle, rad; friction Nm -->']
    return [
        f'<joint name="{motor_joint(name)}" class="drive_joint" {common}/>  <!-- motor side, rad -->',
        f'<joint name="{spring_joint(name)}" class="sea_spring" axis="{axis}"/>  <!-- spring deflection, rad -->',
    ]


def _leg(side: Side, mech: Mechanics) -> list[str]:
    s = side.sign
    inertials = leg_inertials(side)
    p = side.value
    # (body, joint, body position in its parent's frame)
    chain = [
        ("hip_motor", "hip_pitch", (0.0, s * G.hip_pitch_y, 0.0)),
        ("thigh_upper", "hip_roll", (0.0, s * G.hip_roll_y, 0.0)),
        ("thigh_lower", "hip_yaw", (0.0, 0.0, -G.roll_to_yaw_z)),
        ("shank", "knee", (0.0, 0.0, -G.yaw_to_knee_z)),
        ("foot_motor", "ankle_roll", (0.0, 0.0, -G.shank)),
        ("foot", "ankle_pitch", (0.0, 0.0, 0.0)),
    ]
    lines: list[str] = []
    for depth, (body, joint, pos) in enumerate(chain):
        pad = "  " * depth
        lines.append(f'{pad}<body name="{p}_{body}" pos="{_f(*pos)}">')
        lines.append(f"{pad}  {_inertial(inertials[body])}")
        lines += [f"{pad}  {j}" for j in _joints(f"{p}_{joint}", mech)]
        lines.append(f"{pad}  {_visual(LEG_SHAPES[body], s)}")
    pad = "  " * (len(chain) - 1)
    sole_z = -G.ankle_to_sole + SOLE_HALF_THICKNESS
    lines.append(
        f'{pad}  <geom name="{sole_geom(side)}" class="sole" type="box" '
        f'size="{_f(G.foot_length / 2, G.foot_width / 2, SOLE_HALF_THICKNESS)}" pos="{_f(G.foot_x_offset, 0, sole_z)}"/>'
    )
    lines.append(f'{pad}  <site name="{sole_site(side)}" pos="{_f(0, 0, -G.ankle_to_sole)}"/>  <!-- below the ankle axes -->')
    lines.append(f'{pad}  <site name="{sole_centre_site(side)}" pos="{_f(G.foot_x_offset, 0, -G.ankle_to_sole)}"/>')
    for depth in reversed(range(len(chain))):
        lines.append("  " * depth + "</body>")
    return lines


def _indent(lines: list[str], n: int) -> str:
    return "\n".join(" " * n + line for line in lines)


def coman_mjcf(timestep: float, gains: DriveGains, mech: Mechanics = Mechanics()) -> str:
    """The MJCF text of the model.

    Parameters
    ----------
    timestep : float
        Integration step, s (0.5 to 1 ms).
    gains : DriveGains
        Joint-space PD gains of every drive's motor-side servo.
    mech : Mechanics
        Springs and friction [default: COMAN's 156 Nm/rad springs, Coulomb friction].

    Returns
    -------
    str
        MJCF text; compile it with ``mujoco.MjModel.from_xml_string``.
    """
    n = DRIVE.gear_ratio
    k = DRIVE.torque_constant
    kp_rotor = gains.kp / n**2  # rotor-space gains: joint torque = N * kp_rotor * N * error
    kd_rotor = gains.kd / n**2
    payload = (f'<body name="payload"><!-- kg, CoM m above the waist origin -->\n        '
               f'{_inertial(payload_inertial(mech.payload_mass, mech.payload_height))}\n      </body>'
               if mech.payload_mass > 0 else "")
    legs = [line for side in (Side.LEFT, Side.RIGHT) for line in _leg(side, mech)]
    actuators = [
        f'<dcmotor name="{name}" class="drive" joint="{motor_joint(name)}"/>' for name in JOINT_NAMES
    ]
    sensors = [f'<actuatorfrc name="{name}_rotor_torque" actuator="{name}"/>  <!-- Nm, rotor side -->' for name in JOINT_NAMES]
    sensors += [f'<actuatorvel name="{name}_rotor_speed" actuator="{name}"/>  <!-- rad/s, rotor side -->' for name in JOINT_NAMES]
    sensors.append('<subtreecom name="com" body="waist"/>  <!-- m, world frame -->')
    # The pelvis IMU the robot streams; sensors do not act on the physics.
    sensors.append('<gyro name="imu_gyro" site="imu"/>  <!-- rad/s, body frame -->')
    sensors.append('<accelerometer name="imu_acc" site="imu"/>  <!-- m/s^2, body frame -->')
    sensors += [
        f'<contact name="{side.value}_foot_wrench" geom1="{FLOOR_GEOM}" geom2="{sole_geom(side)}" '
        f'data="found force torque pos" reduce="netforce"/>  <!-- N, Nm, m; world frame -->'
        for side in (Side.LEFT, Side.RIGHT)
    ]
    return f"""<mujoco model="coman_lower_body">
  <!-- Generated by evopolctl.sim.mjcf from evopolctl/coman.py; docs/coman-model.md. SI units. -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep:.12g}" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <default>
    <default class="coman">
      <geom contype="0" conaffinity="0"/>
      <default class="visual">
        <geom group="1" rgba="0.7 0.7 0.75 1"/>
      </default>
      <default class="sole">
        <!-- feet touch the floor only (no self-collision): contype 1 meets the floor's conaffinity 1 -->
        <geom contype="1" conaffinity="0" condim="3" friction="1 0.005 0.0001" group="3" rgba="0.2 0.2 0.25 1"/>
      </default>
      <default class="drive_joint">
        <joint type="hinge"/>
      </default>
      <default class="sea_spring">
        <!-- Nm/rad (COMAN: 156), mechanical stop at +-11.25 deg -->
        <joint type="hinge" stiffness="{mech.spring_stiffness:.12g}" damping="{mech.spring_damping:.12g}"
               range="{_f(-SEA_DEFLECTION_LIMIT, SEA_DEFLECTION_LIMIT)}"/>
      </default>
      <default class="drive">
        <!-- Kollmorgen RBE + 100:1 harmonic drive: R ohm, K_t = K_e Nm/A, rotor inertia kg m^2;
             PD gains in rotor space (joint kp {gains.kp:.12g} Nm/rad, kd {gains.kd:.12g} Nm s/rad, divided by N^2);
             voltage clamp {DRIVE.voltage_limit:.12g} V, current limit {DRIVE.current_limit:.12g} A -->
        <dcmotor gear="{n:.12g}" resistance="{DRIVE.resistance:.12g}" motorconst="{_f(k, DRIVE.back_emf_constant)}"
                 armature="{DRIVE.rotor_inertia:.12g}" input="pos vel ff"
                 controller="{_f(kp_rotor, 0, kd_rotor, 0, 0, DRIVE.voltage_limit)}"
                 saturation="{_f(0, DRIVE.current_limit, 0)}"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="{FLOOR_GEOM}" type="plane" size="0 0 0.05" contype="0" conaffinity="1" condim="3" rgba="0.8 0.8 0.8 1"/>
    <body name="waist" childclass="coman" pos="0 0 {G.thigh + G.shank + G.ankle_to_sole:.12g}">
      <freejoint name="{ROOT_JOINT}"/>
      {_inertial(waist_inertial())}  <!-- waist 3 DoF held rigid; the paper's 4.41 kg in the URDF Waist's shape -->
      {_visual(WAIST_SHAPE, 1.0)}
      <site name="imu" pos="0 0 0"/>
      <site name="{SHAKER_SITE}" pos="0 0 0"/>
      {payload}
{_indent(legs, 6)}
    </body>
  </worldbody>

  <actuator>
{_indent(actuators, 4)}
    <!-- vertical force on the waist for `sim resonance`; zero in walking rollouts -->
    <general name="{SHAKER_ACTUATOR}" site="{SHAKER_SITE}" gear="0 0 1 0 0 0"
             ctrlrange="{_f(-SHAKER_FORCE_LIMIT, SHAKER_FORCE_LIMIT)}"/>
  </actuator>

  <sensor>
{_indent(sensors, 4)}
  </sensor>
</mujoco>
"""


if __name__ == "__main__":
    print(coman_mjcf(0.001, DriveGains(kp=300.0, kd=10.0)))
