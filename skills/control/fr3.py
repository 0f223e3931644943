"""Published kinematic, inertial and joint data of the Franka Research 3.

Kinematics, inertials, joint limits, damping and armature are those of the FR3 model in
MuJoCo Menagerie (``franka_fr3``, Apache-2.0, also shipped by franky-sim as ``fr3.xml``).
Joint friction is the Coulomb level that Gaz et al. (RA-L 2019, "Dynamic identification of
the Franka Emika Panda robot") identified at the torque interface: the mean of their
saturation values for positive and negative speed (0.12-0.70 Nm), i.e. the friction a
torque-controlled Franka leaves after its own joint torque loop. One table feeds both the
simulated arm (``skills.sim``) and the controller's own model (``skills.control.model``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Link(NamedTuple):
    """One link: its frame in the parent's, its inertia, and the joint at its origin (axis z)."""

    name: str
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]  # w, x, y, z; normalised on use
    com: tuple[float, float, float]
    inertia_quat: tuple[float, float, float, float]
    mass: float
    diag_inertia: tuple[float, float, float]
    joint_range: tuple[float, float]
    torque_limit: float  # [Nm]
    damping: float  # [Nm s/rad]
    frictionloss: float  # [Nm]
    armature: float  # [kg m^2]


LINKS: tuple[Link, ...] = (
    Link(
        "link1",
        (0, 0, 0.333),
        (1, 0, 0, 0),
        (4.128e-07, -0.0181251, -0.0386036),
        (0.998098, -0.0605364, 0.00380499, 0.0110109),
        2.92747,
        (0.0239286, 0.0227246, 0.00610634),
        (-2.7437, 2.7437),
        87.0,
        0.21,
        0.275,
        0.195,
    ),
    Link(
        "link2",
        (0, 0, 0),
        (1, -1, 0, 0),
        (0.00318289, -0.0743222, 0.00881461),
        (0.502599, 0.584437, -0.465998, 0.434366),
        2.93554,
        (0.0629567, 0.0411924, 0.0246371),
        (-1.7837, 1.7837),
        87.0,
        0.21,
        0.44,
        0.195,
    ),
    Link(
        "link3",
        (0, -0.316, 0),
        (1, 1, 0, 0),
        (0.0407016, -0.00482006, -0.0289731),
        (0.921025, -0.244161, 0.155272, 0.260745),
        2.2449,
        (0.0267409, 0.0189869, 0.0171587),
        (-2.9007, 2.9007),
        87.0,
        0.21,
        0.32,
        0.195,
    ),
    Link(
        "link4",
        (0.0825, 0, 0),
        (1, 1, 0, 0),
        (-0.0459101, 0.0630493, -0.00851879),
        (0.438018, 0.803311, 0.00937812, 0.403414),
        2.6156,
        (0.05139, 0.0372717, 0.0160047),
        (-3.0421, -0.1518),
        87.0,
        0.21,
        0.64,
        0.195,
    ),
    Link(
        "link5",
        (-0.0825, 0.384, 0),
        (1, -1, 0, 0),
        (-0.00160396, 0.0292536, -0.0972966),
        (0.919031, 0.125604, 0.0751531, -0.366003),
        2.32712,
        (0.0579335, 0.0449144, 0.0130634),
        (-2.8065, 2.8065),
        12.0,
        0.21,
        0.42,
        0.074,
    ),
    Link(
        "link6",
        (0, 0, 0),
        (1, 1, 0, 0),
        (0.0597131, -0.0410295, -0.0101693),
        (0.621301, 0.552665, 0.510011, 0.220081),
        1.81704,
        (0.0175039, 0.0161123, 0.00193529),
        (0.5445, 4.5169),
        12.0,
        0.21,
        0.15,
        0.074,
    ),
    Link(
        "link7",
        (0.088, 0, 0),
        (1, 1, 0, 0),
        (0.00452258, 0.00862619, -0.0161633),
        (0.727579, 0.0978688, -0.24906, 0.63168),
        0.627143,
        (0.000223836, 0.000223642, 5.64132e-07),
        (-3.0159, 3.0159),
        12.0,
        0.21,
        0.285,
        0.074,
    ),
)

# The Franka Hand, rigidly on the flange; the two fingers (15 g each) are folded into it.
HAND_POS = (0.0, 0.0, 0.107)
HAND_QUAT = (0.9238795, 0.0, 0.0, -0.3826834)
HAND_MASS = 0.73 + 2 * 0.015
HAND_COM = (-0.0096, 0.0, 0.0314)
HAND_DIAG_INERTIA = (0.0011, 0.0026, 0.0017)

# Franka's default end-effector (tool point) frame, in the hand frame.
TCP_OFFSET = 0.1034  # [m] along hand z

TORQUE_LIMITS = tuple(link.torque_limit for link in LINKS)
JOINT_RANGES = np.array([link.joint_range for link in LINKS], float).T.copy()  # (2, 7) [rad]
# Joint speed limits [rad/s] (Franka's FR3 control parameters, docs/specs.md section 4, S25a)
JOINT_SPEED_LIMITS = (2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26)
# The Cartesian limits libfranka holds a commanded trajectory to (translation [m/s, m/s^2,
# m/s^3], rotation [rad/s, rad/s^2, rad/s^3]; libfranka's rate_limiting.h, docs/specs.md S25a)
CARTESIAN_LIMITS = {
    "max_velocity": (1.7, 2.5),
    "max_acceleration": (13.0, 25.0),
    "max_jerk": (6500.0, 12500.0),
}
