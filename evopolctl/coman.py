"""COMAN's numbers, in one place: geometry, joint order and limits, masses, drives.

Sources (../shared/coman-facts.md; docs/coman-model.md lists each number): the paper's
Table 2 and section 4 win over the public URDF where the two disagree. SI units throughout:
metres, kilograms, radians, seconds, ohms, volts, amperes.

Frames: x forward, y to the robot's left, z up. Every pitch joint turns about +y, roll about
+x, yaw about +z (right-hand rule). A rotation about +y takes +z to +x and +x to -z, so:
a positive hip pitch swings the leg backward (hip flexion is negative, as in the URDF limits),
a positive knee angle flexes the knee (the shank swings back), and a positive ankle pitch
turns the toes down.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np


#: Version of the walking model (robot numbers, planner, controller) that walking runs store:
#: a run learned on another version is not resumed (docs/coman-model.md, "Model versions").
#: 1: uniform-box links, the waist a fixed 0.14 m above a point-mass CoM. 2 (issue 11): the
#: URDF's inertials, the planner placing the model's whole-body CoM, friction compensation.
MODEL_VERSION = 2


class Side(str, Enum):
    LEFT = "l"
    RIGHT = "r"

    @property
    def sign(self) -> float:
        """+1 for the left leg (at +y), -1 for the right."""
        return 1.0 if self is Side.LEFT else -1.0


#: Per-leg joint order on COMAN (hip PITCH comes before roll and yaw, unlike textbook legs).
LEG_JOINTS: tuple[str, ...] = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_roll", "ankle_pitch")

#: All 12 leg joints, left leg first: ``l_hip_pitch, ..., l_ankle_pitch, r_hip_pitch, ...``.
JOINT_NAMES: tuple[str, ...] = tuple(f"{s.value}_{j}" for s in (Side.LEFT, Side.RIGHT) for j in LEG_JOINTS)

#: The 6 sagittal joints of the paper's energy metric (eq. 4): hip, knee and ankle pitch.
SAGITTAL_JOINTS: tuple[str, ...] = tuple(
    f"{s.value}_{j}" for s in (Side.LEFT, Side.RIGHT) for j in ("hip_pitch", "knee", "ankle_pitch")
)

#: Joints driven through a series elastic actuator (paper section 4.1, Fig. 8).
SEA_JOINTS: tuple[str, ...] = ("l_knee", "l_ankle_pitch", "r_knee", "r_ankle_pitch")


@dataclass(frozen=True)
class LegGeometry:
    """Offsets along the leg chain, metres (paper Table 2 for the lengths, URDF for the rest).

    The thigh (hip pitch axis to knee axis, 0.22663 m) is split as in the URDF between the hip
    roll -> hip yaw and hip yaw -> knee segments.
    """

    hip_pitch_y: float = 0.023  # waist origin -> hip pitch axis, lateral
    hip_roll_y: float = 0.0496  # hip pitch -> hip roll, lateral
    roll_to_yaw_z: float = 0.1024  # hip roll -> hip yaw, down
    yaw_to_knee_z: float = 0.22663 - 0.1024  # hip yaw -> knee, down (thigh = 0.22663)
    shank: float = 0.2033  # knee -> ankle (roll and pitch axes intersect)
    ankle_to_sole: float = 0.0603  # ankle axes -> sole, down
    foot_length: float = 0.20
    foot_width: float = 0.10
    foot_x_offset: float = 0.03  # sole centre ahead of the ankle

    @property
    def hip_y(self) -> float:
        """Lateral distance of the hip joint chain from the waist centre."""
        return self.hip_pitch_y + self.hip_roll_y

    @property
    def thigh(self) -> float:
        return self.roll_to_yaw_z + self.yaw_to_knee_z


GEOMETRY = LegGeometry()

#: Joint limits per leg joint, radians, for the LEFT leg; the right leg mirrors roll and yaw.
JOINT_LIMITS_LEFT: dict[str, tuple[float, float]] = {
    "hip_pitch": (-1.9199, 0.7854),
    "hip_roll": (-0.4363, 1.0472),
    "hip_yaw": (-0.8727, 0.8727),
    "knee": (-0.1745, 1.9199),
    "ankle_roll": (-0.6109, 0.6109),
    "ankle_pitch": (-1.2217, 1.2217),
}


def joint_limits(name: str) -> tuple[float, float]:
    """Limits of a joint of :data:`JOINT_NAMES`, with roll and yaw mirrored for the right leg."""
    side, joint = name.split("_", 1)
    lo, hi = JOINT_LIMITS_LEFT[joint]
    if side == Side.RIGHT.value and joint in ("hip_roll", "hip_yaw", "ankle_roll"):
        lo, hi = -hi, -lo
    return lo, hi


def joint_limit_arrays() -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper limits, shape (12,), in :data:`JOINT_NAMES` order."""
    lims = np.array([joint_limits(n) for n in JOINT_NAMES])
    return lims[:, 0], lims[:, 1]


@dataclass(frozen=True)
class Inertial:
    """A rigid link's mass properties in its own frame (the frame its joint turns).

    Attributes
    ----------
    mass : float
        kg.
    com : tuple of 3 floats
        Centre of mass in the link frame, m.
    inertia : tuple of 6 floats
        Inertia tensor about the CoM, kg m^2: ixx, iyy, izz, ixy, ixz, iyz (MJCF's fullinertia order).
    """

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]

    def scaled(self, mass: float) -> "Inertial":
        """The same shape at another mass (uniform density: the CoM stays, the inertia scales)."""
        f = mass / self.mass
        return Inertial(mass, self.com, tuple(f * i for i in self.inertia))  # type: ignore[arg-type]

    def mirrored(self) -> "Inertial":
        """Mirrored through the x-z plane (right leg to left): y, ixy and iyz change sign."""
        x, y, z = self.com
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return Inertial(self.mass, (x, -y, z), (ixx, iyy, izz, -ixy, ixz, -iyz))


#: Link inertials of the RIGHT leg from the public URDF (../shared/coman-facts.md), keyed by
#: the body each joint of :data:`LEG_JOINTS` enters, in chain order: hip_pitch enters
#: ``hip_motor`` (URDF RHipMot), hip_roll ``thigh_upper`` (RThighUpLeg), hip_yaw ``thigh_lower``
#: (RThighLowLeg), knee ``shank`` (RLowLeg), ankle_roll ``foot_motor`` (RFootmot), ankle_pitch
#: ``foot`` (RFoot). Unscaled: :func:`leg_inertials` scales them to the paper's leg mass.
URDF_LEG_INERTIALS: dict[str, Inertial] = {
    "hip_motor": Inertial(0.8926, (-0.0003, -0.0236, -0.0003),
                          (4.767e-04, 5.458e-04, 5.127e-04, -3.994e-06, -2.480e-06, -3.339e-06)),
    "thigh_upper": Inertial(1.0246, (0.0013, -0.0169, -0.0589),
                            (9.166e-04, 1.048e-03, 6.864e-04, -1.445e-06, -1.669e-05, 2.549e-05)),
    "thigh_lower": Inertial(1.7001, (0.0010, 0.0007, -0.0757),
                            (3.898e-03, 3.936e-03, 9.022e-04, 1.780e-06, 2.640e-05, 4.523e-05)),
    "shank": Inertial(1.4098, (0.0025, -0.0053, -0.0860),
                      (4.060e-03, 4.006e-03, 1.241e-03, 1.123e-05, 1.226e-05, 5.190e-04)),
    "foot_motor": Inertial(0.7299, (0.0009, -0.0009, 0.0002),
                           (3.203e-04, 3.658e-04, 3.607e-04, 7.635e-06, 2.543e-07, -3.689e-06)),
    "foot": Inertial(0.6665, (0.0097, -0.0090, -0.0431),
                     (1.294e-03, 1.585e-03, 1.333e-03, -9.239e-05, 2.008e-04, 2.760e-04)),
}
#: The URDF's Waist link (1.80 kg; the paper's waist is 4.41 kg: see :data:`MASSES`).
URDF_WAIST_INERTIAL = Inertial(1.8009, (-0.0264, -0.0006, 0.0526),
                               (5.103e-03, 6.242e-03, 2.452e-03, -5.717e-05, 1.692e-03, 1.723e-05))
#: The URDF's torso above the waist (DWYTorso; the upper body is DWL 0.5459 + DWS 0.7540 +
#: DWYTorso 6.3617 = 7.66 kg): the shape a payload on the waist takes (:func:`payload_inertial`).
URDF_TORSO_INERTIAL = Inertial(6.3617, (-0.0359, 0.0, 0.1176), (3.409e-02, 3.012e-02, 2.530e-02, 0.0, 0.0, 0.0))
#: The whole upper body of the full COMAN in the URDF, kg.
URDF_UPPER_BODY_MASS = 0.5459 + 0.7540 + 6.3617


@dataclass(frozen=True)
class Masses:
    """Masses, kg. The paper's parts do not add up to its total (4.41 + 2 x 6.816 = 18.042 vs
    17.772); we take the parts as true, so the lower body weighs 18.042 kg.

    The paper's waist (4.41 kg) is 2.45 times the URDF's Waist link (1.80 kg): it must include
    the waist drives and the electronics, whose placement no public source gives. We keep the
    URDF's centre of mass (5.3 cm above the hip pitch axes, 2.6 cm behind them) and scale its
    inertia with the mass (uniform density), so the extra mass sits where the link's does.
    """

    leg: float = 6.816
    waist: float = 4.41

    @property
    def total(self) -> float:
        return self.waist + 2 * self.leg


MASSES = Masses()


def leg_inertials(side: Side) -> dict[str, Inertial]:
    """One leg's link inertials, keyed as :data:`URDF_LEG_INERTIALS`, scaled by one factor
    (1.061) so that they sum to the paper's :attr:`Masses.leg`; the left leg mirrored."""
    scale = MASSES.leg / sum(i.mass for i in URDF_LEG_INERTIALS.values())
    links = {k: i.scaled(i.mass * scale) for k, i in URDF_LEG_INERTIALS.items()}
    return {k: i.mirrored() for k, i in links.items()} if side is Side.LEFT else links


def waist_inertial() -> Inertial:
    """The waist at the paper's 4.41 kg, shaped as the URDF's Waist link (see :class:`Masses`)."""
    return URDF_WAIST_INERTIAL.scaled(MASSES.waist)


def payload_inertial(mass: float, height: float) -> Inertial:
    """A load carried rigidly on the waist (the upper body of the full robot, or a weight):
    the URDF torso's shape at ``mass`` kg, its CoM ``height`` m above the waist origin (the
    hip pitch axes' height) and 3.6 cm behind it, as the torso's."""
    x, y, _ = URDF_TORSO_INERTIAL.com
    return Inertial(mass, (x, y, height), URDF_TORSO_INERTIAL.scaled(mass).inertia)


@dataclass(frozen=True)
class Drive:
    """Kollmorgen RBE frameless motor with a 100:1 harmonic drive (public COMAN actuator tables)."""

    resistance: float = 0.664  # ohm
    inductance: float = 0.32e-3  # H; L/R = 0.48 ms, so a stateless model is fine at 0.5 ms
    torque_constant: float = 0.041  # Nm/A; K_t = K_e in SI
    gear_ratio: float = 100.0
    rotor_inertia: float = 1.387e-5  # kg m^2, motor side
    current_limit: float = 50.0  # A
    voltage_limit: float = 40.0  # V

    @property
    def back_emf_constant(self) -> float:
        return self.torque_constant

    @property
    def no_load_speed(self) -> float:
        """Joint speed at the voltage limit with no load, U_max / (K_e N), rad/s (9.76 rad/s)."""
        return self.voltage_limit / (self.back_emf_constant * self.gear_ratio)

    @property
    def reflected_inertia(self) -> float:
        """Rotor inertia seen at the joint, kg m^2 (N^2 J_rotor)."""
        return self.gear_ratio**2 * self.rotor_inertia


DRIVE = Drive()

#: Series elastic actuator stiffness, Nm/rad (paper section 4.1).
SEA_STIFFNESS = 156.0
#: Mechanical spring deflection limit, rad (11.25 deg).
SEA_DEFLECTION_LIMIT = float(np.deg2rad(11.25))

#: Coulomb friction, link side, Nm (mid values of the measured ranges).
COULOMB_FRICTION_LINK: dict[str, float] = {
    "hip_pitch": 2.2,
    "knee": 2.4,
    "ankle_pitch": 2.0,
    "hip_roll": 2.2,
    "hip_yaw": 2.0,
    "ankle_roll": 2.0,
}



def coulomb_friction() -> np.ndarray:
    """:data:`COULOMB_FRICTION_LINK` per joint, shape (12,), Nm, in :data:`JOINT_NAMES` order."""
    return np.array([COULOMB_FRICTION_LINK[name.split("_", 1)[1]] for name in JOINT_NAMES])


#: Vertical resonance band of the standing robot, Hz (paper section 6.2).
RESONANCE_BAND_HZ = (0.925, 1.04)

GRAVITY = 9.81
