"""A cell: the part, its slot on the board, the camera, the controller and the uncertainty model.

``load_cell("cells/ram.yaml")`` returns a frozen :class:`Cell`. Every key, its unit and its
allowed range is declared here once; ``docs/cell-reference.md`` is generated from this module.
Frames: the robot base (``base``), the board (top surface centre), the slot (origin at the
centre of the slot opening, z out of the slot, x along its length) and the end effector
(``ee``, Franka's tool point, z along the insertion direction).

A real cell's file may leave out what only the simulator uses: the uncertainty model and the
board's randomisation have defaults, and the simulator asks for the board's pose and texture
itself (:func:`require_simulation`). The taught views may come from teach data instead
(:func:`taught_view`, :func:`nominal_board`).
"""

from __future__ import annotations

import dataclasses
import os
import stat
import struct
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from skills.config import Source, parse, spec
from skills.control import fr3
from skills.errors import ConfigError
from skills.transforms import inverse, pose_matrix

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Pose:
    """A pose: translation [m] and roll-pitch-yaw [deg] (extrinsic x, y, z)."""

    xyz: Vec3 = spec("translation", "m")
    rpy_deg: Vec3 = spec("roll, pitch, yaw about the fixed x, y, z axes", "deg")

    def matrix(self) -> np.ndarray:
        """Return the 4x4 homogeneous transform."""
        return pose_matrix(self.xyz, self.rpy_deg)


@dataclass(frozen=True)
class Notch:
    """A notch in the part's insertion edge, where the slot's key goes (docs/skill.md draws
    the offsets' signs)."""

    offset: float = spec("notch centre from the edge's centre, along the edge (EE x)", "m")
    width: float = spec("notch width, along the edge", "m", gt=0, le=0.05)
    depth: float = spec("notch depth, from the insertion edge", "m", gt=0, le=0.05)


@dataclass(frozen=True)
class PartBody:
    """The part above its tab, where it is wider, thicker or offset (a PCIe card's board above
    its edge fingers). ``part.width`` and ``part.height`` are then the tab's."""

    width: float = spec("length along the edge", "m", gt=0, le=0.5)
    height: float = spec(
        "extent along the insertion axis, from the tab's top up", "m", gt=0, le=0.3
    )
    offset: float = spec(
        "its centre from the edge's centre, along the edge (EE x)", "m", default=0.0
    )
    thickness: float | None = spec(
        "across the edge (default: part.thickness; components or a cooler make it more)",
        "m",
        default=None,
        gt=0,
        le=0.1,
    )


@dataclass(frozen=True)
class Grip:
    """Where the fingers hold the part: the tool point (between the fingertips' centres)."""

    along: float = spec(
        "the tool point from the edge's centre, along the edge (EE x)", "m", default=0.0
    )
    below_top: float = spec("the tool point below the part's top", "m", gt=0, le=0.3)


@dataclass(frozen=True)
class CentreOfMass:
    """The part's centre of mass, in the edge's frame (what the payload model uses)."""

    along: float = spec("from the edge's centre, along the edge (EE x)", "m", default=0.0)
    across: float = spec("across the edge (EE y)", "m", default=0.0)
    above_edge: float = spec("above the insertion edge, along the insertion axis", "m", gt=0)


@dataclass(frozen=True)
class Part:
    """A card-edge part held rigidly by the hand, insertion edge first.

    Its outline is a tab (``width`` x ``height``, with its notches) and, where the part is
    larger above it, a ``body``. One notch may be given by the three ``notch_`` keys or as
    ``notches``; the hold by ``tcp_to_edge`` or as ``grip``. After loading, ``notches``,
    ``grip``, ``tcp_to_edge`` and ``center_of_mass`` are always set.
    """

    name: str = spec("what the part is, for people")
    width: float = spec("length of the insertion edge (along the slot)", "m", gt=0, le=0.3)
    thickness: float = spec("board thickness of the part", "m", gt=0, le=0.01)
    height: float = spec(
        "extent along the insertion axis: the tab's, below part.body; the whole part's without "
        "one",
        "m",
        gt=0,
        le=0.2,
    )
    mass: float = spec("mass", "kg", gt=0, le=3.0)
    notch_offset: float | None = spec(
        "one key notch: its centre from the part centre, along the edge (or give part.notches)",
        "m",
        default=None,
    )
    notch_width: float | None = spec("one key notch: its width", "m", default=None, gt=0)
    notch_depth: float | None = spec(
        "one key notch: its depth from the insertion edge", "m", default=None, gt=0
    )
    notches: tuple[Notch, ...] | None = spec(
        "one or two notches (an M.2 B+M card has two); instead of the notch_ keys", default=None
    )
    tcp_to_edge: float | None = spec(
        "tool point to insertion edge, along EE z (or give part.grip)",
        "m",
        default=None,
        gt=0,
        le=0.3,
    )
    grip: Grip | None = spec(
        "where the fingers hold the part (default: over the edge's centre, tcp_to_edge from "
        "the edge)",
        default=None,
    )
    body: PartBody | None = spec("the part above its tab, where it differs", default=None)
    center_of_mass: CentreOfMass | None = spec(
        "the centre of mass (default: the outline's centre, at uniform density)", default=None
    )
    chamfer: float = spec(
        "45 deg bevel on both faces of the insertion edge (at least the 0.2 mm round of a "
        "routed edge; at most half the thickness)",
        "m",
        default=0.0,
        ge=0,
        le=0.005,
    )

    @property
    def total_height(self) -> float:
        """The whole outline's extent along the insertion axis [m]: the tab and the body."""
        return self.height + (self.body.height if self.body is not None else 0.0)


@dataclass(frozen=True)
class Slot:
    """The slot (socket) on the board, as real walls, key and floor."""

    clearance: float = spec("slot opening minus part thickness (total gap)", "m", gt=0, le=0.005)
    end_clearance: float = spec("slot length minus part width (total gap)", "m", gt=0, le=0.01)
    depth: float = spec("opening to floor", "m", gt=0, le=0.05)
    wall_thickness: float = spec("thickness of each long wall", "m", gt=0, le=0.02)
    key_offset: float = spec("key ridge centre from the slot centre, along the slot", "m")
    key_width: float = spec("width of the key ridge (fits the notch)", "m", gt=0)
    key_height: float = spec(
        "key ridge height above the floor, up to the slot's depth", "m", gt=0
    )
    success_depth: float = spec(
        "inserted depth of the edge below the opening that is seated", "m", gt=0
    )
    lead_in: float = spec(
        "45 deg lead-in chamfer on the opening's side walls; the key ridge's top is chamfered "
        "to a ridge line (0: square edges)",
        "m",
        default=0.0,
        ge=0,
        le=0.002,
    )
    end_lead_in: float = spec(
        "45 deg lead-in chamfer on the opening's end walls, where a part held off along the "
        "slot lands (0: square ends)",
        "m",
        default=0.0,
        ge=0,
        le=0.002,
    )


@dataclass(frozen=True)
class Randomisation:
    """Uniform ranges of the board pose around its nominal pose, for the simulator's trials.

    The defaults are the paper's "moved motherboard" comparison study: +-5 cm, +-15 deg.
    """

    xy: float = spec(
        "board offset in x and y, each uniform in +-xy", "m", default=0.05, ge=0, le=0.2
    )
    yaw_deg: float = spec(
        "board rotation about the base z, uniform in +-yaw_deg", "deg", default=15.0, ge=0, le=90
    )


@dataclass(frozen=True)
class Board:
    """The motherboard (a textured plate) and where its slot is."""

    size: Vec3 = spec("plate length, width, thickness", "m")
    pose: Pose | None = spec(
        "board top-surface centre in the robot base frame; the simulator requires it, a real "
        "cell gets it from the taught seat",
        default=None,
    )
    slot_pose: Pose = spec("slot frame in the board frame (z out of the slot)")
    texture: str | None = spec(
        "PNG image of the board surface: a regular file in the cell's folder, relative to the "
        "cell file (no links; at most 8192 px a side and 64 MB); the simulator requires it",
        default=None,
    )
    randomisation: Randomisation = spec(
        "board pose randomisation ranges (simulation)", default=Randomisation()
    )


@dataclass(frozen=True)
class Taught:
    """EE poses taught once, in the board frame (so they follow the board when it moves).

    The views may be left out: teach data (taught by guiding the arm) gives them instead.
    """

    global_view: Pose | None = spec(
        "EE pose for the global image (far, whole board), board frame; none: from the teach data",
        default=None,
    )
    detailed_view: Pose | None = spec(
        "EE pose for the detailed image, board frame: the part's edge approach_height over the "
        "slot, along the slot's axis (checked); none: from the teach data",
        default=None,
    )
    approach_height: float = spec(
        "part edge above the opening before insertion", "m", default=0.005, gt=0, le=0.1
    )


@dataclass(frozen=True)
class Camera:
    """Eye-in-hand RGB-D camera (D435i-like)."""

    width: int = spec("image width", "px", ge=16, le=4096)
    height: int = spec("image height", "px", ge=16, le=4096)
    fx: float = spec("focal length x", "px", gt=0)
    fy: float = spec("focal length y", "px", gt=0)
    cx: float = spec("principal point x", "px", gt=0)
    cy: float = spec("principal point y", "px", gt=0)
    depth_min: float = spec("nearest valid depth", "m", gt=0)
    depth_max: float = spec("farthest valid depth", "m", gt=0)
    mount: Pose = spec("camera optical frame (z forward, x right, y down) in the EE frame")

    def matrix(self) -> np.ndarray:
        """Return the 3x3 intrinsics K [px]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class FreeSpace:
    """Trajectory limits of the moves through free space, where the camera is not capturing
    and nothing is near (to the views, the rough locate's steps, down to the approach pose)."""

    max_velocity: tuple[float, float] = spec("translation and rotation", "m/s, rad/s")
    max_acceleration: tuple[float, float] = spec("translation and rotation", "m/s^2, rad/s^2")
    max_jerk: tuple[float, float] = spec("translation and rotation", "m/s^3, rad/s^3")


@dataclass(frozen=True)
class Controller:
    """Cartesian impedance controller and trajectory limits."""

    translational_stiffness: float = spec("K_x, translation", "N/m", gt=0, le=3000)
    rotational_stiffness: float = spec("K_x, rotation", "Nm/rad", gt=0, le=300)
    damping_ratio: float = spec("D = 2 zeta sqrt(K)", "", gt=0, le=2)
    max_velocity: tuple[float, float] = spec(
        "trajectory limit, translation and rotation", "m/s, rad/s"
    )
    max_acceleration: tuple[float, float] = spec("trajectory limit", "m/s^2, rad/s^2")
    max_jerk: tuple[float, float] = spec("trajectory limit", "m/s^3, rad/s^3")
    torque_rate_limit: float = spec("joint torque rate limit", "Nm/s", gt=0, le=1000)
    free_space: FreeSpace | None = spec(
        "faster limits for moves through free space (default: the limits above)", default=None
    )

    def limits(self, free_space: bool = False) -> tuple[tuple, tuple, tuple]:
        """Return (velocity, acceleration, jerk), each (translation, rotation), of a move
        near the board, or (``free_space``) of one through free space."""
        src = self.free_space if free_space and self.free_space is not None else self
        return src.max_velocity, src.max_acceleration, src.max_jerk


@dataclass(frozen=True)
class Workspace:
    """A box the tool point must stay in, base frame."""

    low: Vec3 = spec("lowest x, y, z", "m")
    high: Vec3 = spec("highest x, y, z", "m")


@dataclass(frozen=True)
class Safety:
    """Limits the 1 kHz loop checks on every backend: past one, the motion stops and the arm
    holds where it is, stiffness kept, and the command fails naming the limit."""

    max_force: float = spec(
        "largest estimated contact force (magnitude) during a move or press", "N", gt=0, le=150
    )
    workspace: Workspace = spec("where the tool point may go")
    max_speed: float = spec("largest measured tool-point speed", "m/s", gt=0, le=2)
    joint_margin: float = spec(
        "how near each joint may come to either end of its range (the FR3's)", "rad", ge=0, le=0.25
    )


@dataclass(frozen=True)
class Franka:
    """The real arm's own collision reflexes (libfranka ``setCollisionBehavior``). Past an
    upper threshold the robot stops itself with a reflex error; the lower ones only flag
    contact. The load in the hand is the part (its mass and centre), set by the backend."""

    contact_torque: tuple[float, float, float, float, float, float, float] = spec(
        "joint torque at which contact is flagged, joints 1-7", "Nm", gt=0
    )
    collision_torque: tuple[float, float, float, float, float, float, float] = spec(
        "joint torque at which the robot stops, joints 1-7", "Nm", gt=0
    )
    contact_force: tuple[float, float, float, float, float, float] = spec(
        "Cartesian force and moment at which contact is flagged", "N, Nm", gt=0
    )
    collision_force: tuple[float, float, float, float, float, float] = spec(
        "Cartesian force and moment at which the robot stops", "N, Nm", gt=0
    )


# The contact thresholds from the press and the part (docs/cells.md, "Contact thresholds"):
# a lateral force over this share of the press force is a slope or a wall pushing back (the
# paper's 4 N of its 25 N press) ...
FORCE_SHARE = 0.16
# ... and a moment about the edge's centre over the press force at this share of the edge's
# half length is a contact that far out towards one end (the paper's 0.4 Nm is 25 N at 16 mm
# on a 133 mm module: a quarter of its half length).
MOMENT_LEVER_SHARE = 0.25


@dataclass(frozen=True)
class Contact:
    """Thresholds of the contact-state encoding (-1/0/+1 per wrench component). Each is
    derived from the press force and the part's edge unless the cell gives it."""

    force_threshold: float | None = spec(
        "|F| above this is contact (default: press.force x 0.16, the paper's 4 N at 25 N)",
        "N",
        default=None,
        gt=0,
    )
    moment_threshold: float | None = spec(
        "|M| about the insertion edge's centre above this is contact (default: press.force x "
        "part.width / 8: the press acting a quarter of the edge's half length off its centre)",
        "Nm",
        default=None,
        gt=0,
    )


def contact_thresholds(part: Part, press: Press) -> tuple[float, float]:
    """Return the derived (force [N], moment [Nm]) thresholds of a part pressed at its press
    force: a share of the press force, and the press's moment at a share of the edge's half
    length (see FORCE_SHARE and MOMENT_LEVER_SHARE)."""
    force = round(FORCE_SHARE * press.force, 4)
    moment = round(press.force * MOMENT_LEVER_SHARE * part.width / 2, 4)
    return force, moment


@dataclass(frozen=True)
class Press:
    """The investigative press: a force along EE z with stop conditions."""

    force: float = spec("commanded press force along the insertion axis", "N", gt=0, le=60)
    duration: float = spec("longest press", "s", gt=0, le=5)
    max_travel: float = spec("stop after this travel along the axis", "m", gt=0, le=0.02)
    ramp_time: float = spec("time to ramp the force up (avoids an impact)", "s", ge=0, le=1)
    reached_ratio: float = spec(
        "stop once the estimated force reaches this share of force", "", gt=0, le=1
    )
    hold_time: float = spec(
        "the force must stay reached this long (an impact spike is not a press)", "s", ge=0, le=1
    )


@dataclass(frozen=True)
class RL:
    """Constants of the residual Q-learning fine insert."""

    alpha: float = spec("weight of u_RL in u = (1-alpha) u_H + alpha u_RL", "", ge=0, le=1)
    step: float = spec("action size lambda", "m", gt=0, le=0.01)
    k_p: tuple[float, float, float, float, float, float] = spec("visual gain on s_v = (t, theta u)")
    reward_distance_weight: float = spec("w in r = 1 - w ||s_xy|| - s/s_max", "1/m", ge=0)
    max_steps: int = spec("steps per training episode", "", ge=1, le=1000)
    eval_max_steps: int = spec("steps per evaluation trial (ablation)", "", ge=1, le=1000)
    learning_rate: float = spec("Q-learning rate", "", gt=0, le=1)
    discount: float = spec("gamma", "", ge=0, le=1)
    epsilon: float = spec("exploration rate while training", "", ge=0, le=1)
    initial_error: tuple[float, float] = spec(
        "[min, max] of the initial EE error |e| in x and in y (random sign each)", "m"
    )
    alpha_far: float | None = spec(
        "dynamic schedule: the weight of u_RL far from the slot, blending to alpha at it "
        "(null: alpha everywhere)",
        "",
        default=None,
        ge=0,
        le=1,
    )
    alpha_range: float = spec(
        "dynamic schedule: the visual error s_xy at which alpha_far applies",
        "m",
        default=0.002,
        gt=0,
        le=0.05,
    )
    episodes: int = spec(
        "training episodes of the cell's table (tools/train.py's default)",
        "",
        default=500,
        ge=1,
        le=100000,
    )


@dataclass(frozen=True)
class ModelError:
    """How the controller's dynamic model differs from the simulated arm."""

    payload_mass_error: float = spec(
        "payload mass the model misses", "kg", default=0.1, ge=-1, le=1
    )
    payload_com_error: float = spec(
        "payload centre-of-mass error along EE z", "m", default=0.01, ge=-0.1, le=0.1
    )
    link_mass_error: float = spec(
        "relative link-mass error, uniform in +-", "", default=0.05, ge=0, le=0.5
    )
    joint_friction_scale: float = spec(
        "joint friction relative to the identified FR3", "", default=1.0, ge=0, le=5
    )


@dataclass(frozen=True)
class WrenchSensing:
    """Joint-torque sensing behind the external-wrench estimate."""

    torque_noise: float = spec("joint torque sensor noise, std", "Nm", default=0.05, ge=0, le=5)
    torque_offset: float = spec(
        "per-joint sensor offset, uniform in +-", "Nm", default=0.1, ge=0, le=5
    )
    observer_gain: float = spec(
        "momentum observer gain (its bandwidth)", "1/s", default=60.0, gt=0, le=1000
    )
    filter_hz: float = spec(
        "low-pass cut-off on the estimated wrench", "Hz", default=30.0, gt=0, le=500
    )


@dataclass(frozen=True)
class CameraError:
    """Depth noise and calibration error of the camera."""

    depth_subpixel: float = spec(
        "stereo subpixel RMS (sigma_z = z^2 sub / (f b))", "px", default=0.08, ge=0, le=1
    )
    depth_baseline: float = spec("stereo baseline", "m", default=0.05, gt=0, le=0.5)
    depth_dropout: float = spec("share of pixels with no depth", "", default=0.01, ge=0, le=0.5)
    focal_error: float = spec(
        "relative focal-length error of the model, uniform in +-", "", default=0.01, ge=0, le=0.1
    )
    mount_translation_error: float = spec(
        "hand-eye translation error, per axis +-", "m", default=0.001, ge=0, le=0.02
    )
    mount_rotation_error_deg: float = spec(
        "hand-eye rotation error, per axis +-", "deg", default=0.3, ge=0, le=5
    )


@dataclass(frozen=True)
class GraspError:
    """How the part sits in the hand at each pick, off the grasp it had when it was taught.

    The default is the RAM cell's: a pick from a storage slot with +-0.4 mm of end play, plus
    the arm's +-0.1 mm pose repeatability, along the edge; the parallel fingers centre the PCB
    across it; the pick height repeats to +-0.1 mm along the insertion axis.
    """

    translation: Vec3 = spec(
        "in the EE frame (x along the part's edge, y across it, z along the insertion axis), "
        "per axis +-",
        "m",
        default=(0.0005, 0.00005, 0.0001),
        ge=0,
        le=0.005,
    )


@dataclass(frozen=True)
class Faults:
    """Faults injected into the simulated cell's camera, wrench estimate, part and slot (tests
    and drills; all off by default). ``tools/run.py --fault NAME=VALUE`` sets one for a run."""

    camera_dropout: float = spec(
        "share of captures that give no frame at all", "", default=0.0, ge=0, le=1
    )
    camera_black: float = spec("share of frames that come out black", "", default=0.0, ge=0, le=1)
    camera_saturated: float = spec(
        "share of frames that come out white (saturated)", "", default=0.0, ge=0, le=1
    )
    depth_holes: float = spec(
        "share of the depth image lost in holes (patches with no depth)",
        "",
        default=0.0,
        ge=0,
        le=1,
    )
    slot_occluded: bool = spec(
        "something covers the slot in every frame (a cable, a hand)", default=False
    )
    wrench_spikes: float = spec(
        "a spike in the wrench estimate along the tool axis, 5 ms once a second",
        "N",
        default=0.0,
        ge=0,
        le=500,
    )
    wrench_drift: float = spec(
        "a bias in the wrench estimate along the tool axis, growing from the start",
        "N/s",
        default=0.0,
        ge=0,
        le=50,
    )
    wrong_part: bool = spec(
        "the hand holds a part keyed for another slot: its notch is elsewhere on the edge, so "
        "the slot's key stops it part-way in",
        default=False,
    )
    jammed_part: float = spec(
        "something in the slot (debris, a bent contact) stops the part this far in; 0: nothing",
        "m",
        default=0.0,
        ge=0,
        le=0.01,
    )


# ArUco dictionaries a printed ChArUco target may use (OpenCV's names)
ARUCO_DICTIONARIES = tuple(
    f"DICT_{bits}X{bits}_{n}" for bits in (4, 5, 6, 7) for n in (50, 100, 250, 1000)
)


@dataclass(frozen=True)
class Target:
    """A ChArUco calibration target (OpenCV's ``CharucoBoard``) as printed: measure the square
    on the print, a printer scales."""

    squares: tuple[int, int] = spec("chessboard squares along the target's x and y", "")
    square: float = spec("side of a chessboard square, as printed", "m", gt=0, le=0.2)
    marker: float = spec("side of an ArUco marker in a white square", "m", gt=0, le=0.2)
    dictionary: str = spec("the markers' ArUco dictionary", choices=ARUCO_DICTIONARIES)


@dataclass(frozen=True)
class Calibration:
    """Hand-eye calibration of the wrist camera (``tools/calibrate.py``): a ChArUco target fixed
    in the cell, and roughly where it lies; the views are planned around it."""

    target: Target = spec("the printed target")
    pose: Pose = spec(
        "the target's centre in the base frame, to a few centimetres and degrees (x along its "
        "squares' x, z out of its face)"
    )
    distance: float = spec(
        "camera to target centre in the views", "m", default=0.40, gt=0.1, le=1.0
    )
    tilt_deg: float = spec(
        "the views' largest tilt off the target's normal", "deg", default=30.0, ge=10, le=45
    )


@dataclass(frozen=True)
class Uncertainty:
    """Every source of uncertainty of the simulated cell (each drawn from a seeded rng).

    Every value has a default: the FR3's and the D435i's figures (``docs/cells.md`` gives their
    sources), and the RAM cell's grasp error. A section given in part keeps the defaults of
    what it leaves out.
    """

    model: ModelError = spec("controller model error", default=ModelError())
    wrench: WrenchSensing = spec("torque sensing and the wrench estimate", default=WrenchSensing())
    camera: CameraError = spec("depth noise and calibration error", default=CameraError())
    grasp: GraspError = spec(
        "the part's pose in the hand, drawn anew for every insertion", default=GraspError()
    )


@dataclass(frozen=True)
class Cell:
    """A whole cell definition, as loaded from one YAML file."""

    name: str = spec("short name of the cell")
    description: str = spec("one line for people")
    part: Part = spec("the part in the hand")
    slot: Slot = spec("the slot it goes into")
    board: Board = spec("the board carrying the slot")
    taught: Taught = spec("taught poses (teach data gives them instead)", default=Taught())
    camera: Camera = spec("eye-in-hand RGB-D camera")
    controller: Controller = spec("impedance controller")
    contact: Contact = spec(
        "contact-state thresholds (derived from the press and the part unless given)",
        default=Contact(),
    )
    press: Press = spec("investigative press")
    safety: Safety = spec("limits that stop a motion")
    franka: Franka = spec("a real Franka's own reflexes")
    rl: RL = spec("residual RL constants")
    uncertainty: Uncertainty = spec(
        "uncertainty model of the simulated cell (every value has a default)",
        default=Uncertainty(),
    )
    home_q: tuple[float, float, float, float, float, float, float] = spec(
        "joint configuration the arm starts from", "rad"
    )
    faults: Faults = spec("faults injected in simulation (none by default)", default=Faults())
    calibration: Calibration | None = spec(
        "hand-eye calibration target (optional; tools/calibrate.py needs it)", default=None
    )
    path: str = field(default="", metadata={"internal": True})  # set by load_cell, not from YAML
    # the lines of the file's keys, for errors raised after loading (set by load_cell)
    source: Source | None = field(
        default=None, compare=False, repr=False, metadata={"internal": True}
    )

    def slot_in_board(self) -> np.ndarray:
        """Return the 4x4 slot frame in the board frame."""
        return self.board.slot_pose.matrix()

    def ee_in_slot(self, edge_height: float, dx: float = 0.0, dy: float = 0.0) -> np.ndarray:
        """Return the EE pose, in the slot frame, with the part aligned over the slot.

        Args:
            edge_height: the part's insertion edge above the opening along the slot axis [m];
                negative is inserted (``-slot.depth`` is on the floor).
            dx, dy: offset of the edge centre along the slot's x and y [m].

        The tool point is ``part.grip.along`` from the edge's centre along the edge (the EE's
        x is the slot's, turned half a turn about it).
        """
        T = pose_matrix((dx + self.part.grip.along, dy, self.part.tcp_to_edge + edge_height))
        return T @ pose_matrix((0, 0, 0), (180, 0, 0))

    def seated_in_board(self) -> np.ndarray:
        """Return the EE pose of the seated part (edge on the slot floor), board frame."""
        return self.slot_in_board() @ self.ee_in_slot(-self.slot.depth)

    @property
    def directory(self) -> Path:
        """Folder of the cell file; assets and teach data are relative to it."""
        return Path(self.path).parent

    @property
    def texture_path(self) -> Path:
        """Path of the board texture.

        Raises:
            ConfigError: the cell gives no ``board.texture`` (see :func:`require_simulation`).
        """
        _require(self, "board.texture")
        return self.directory / self.board.texture

    def error(self, key: str, message: str) -> ConfigError:
        """Return a ConfigError located at ``key``'s line of the cell file (or its section's)."""
        if self.source is not None:
            return self.source.error(key, message)
        return ConfigError(f"{self.path or self.name}: {key} {message}")


def load_cell(path: str | Path) -> Cell:
    """Load and validate a cell file.

    Args:
        path: the cell YAML file.

    Returns:
        The validated cell, with ``path`` set to the file it came from.

    Raises:
        ConfigError: naming file, line, key path, value and what is allowed.
    """
    cell, src = parse(path, Cell)
    cell = dataclasses.replace(cell, part=_part(cell.part, src))
    cell = dataclasses.replace(
        cell, path=str(Path(path)), source=src, contact=_contact(cell)
    )
    _check_relations(cell, src)
    return cell


NOTCH_KEYS = ("notch_offset", "notch_width", "notch_depth")
MAX_NOTCHES = 2


def _part(part: Part, src: Source) -> Part:
    """The part with its short forms resolved: ``notches``, ``grip``, ``tcp_to_edge`` and
    ``center_of_mass`` set, whichever form the file used.

    Raises:
        ConfigError: both forms given, or neither, naming the key and the other form.
    """
    short = [k for k in NOTCH_KEYS if getattr(part, k) is not None]
    if part.notches is not None:
        if short:
            raise src.error(
                f"part.{short[0]}", "and part.notches both give the notch: give one of them"
            )
        notches = part.notches
        if len(notches) > MAX_NOTCHES:
            raise src.error(
                "part.notches", f"has {len(notches)} notches; a part has one or {MAX_NOTCHES}"
            )
    elif len(short) < len(NOTCH_KEYS):
        missing = next(k for k in NOTCH_KEYS if getattr(part, k) is None)
        raise src.error(
            "part",
            f"is missing the required key '{missing}' (or give part.notches: [{{offset, width, "
            "depth}]: one or two notches)",
        )
    else:
        notches = (Notch(part.notch_offset, part.notch_width, part.notch_depth),)
    total = part.total_height
    if part.grip is not None:
        if part.tcp_to_edge is not None:
            raise src.error(
                "part.tcp_to_edge", "and part.grip both say where the hand holds: give one of them"
            )
        grip = part.grip
        tcp_to_edge = total - grip.below_top
        if tcp_to_edge <= 0:
            raise src.error(
                "part.grip.below_top",
                f"must be less than the part's height ({total} m"
                + (", with part.body" if part.body is not None else "")
                + f"), got {grip.below_top}",
            )
    elif part.tcp_to_edge is None:
        raise src.error(
            "part", "is missing the required key 'tcp_to_edge' (or give part.grip: {along, "
            "below_top})"
        )
    else:
        tcp_to_edge = part.tcp_to_edge
        grip = Grip(along=0.0, below_top=total - tcp_to_edge)
    com = part.center_of_mass or _outline_centre(part)
    return dataclasses.replace(
        part, notches=tuple(notches), grip=grip, tcp_to_edge=tcp_to_edge, center_of_mass=com
    )


def _outline_centre(part: Part) -> CentreOfMass:
    """The centre of the part's outline (tab and body) at uniform density."""
    pieces = [(part.width * part.height * part.thickness, 0.0, part.height / 2)]
    if part.body is not None:
        b = part.body
        volume = b.width * b.height * (b.thickness or part.thickness)
        pieces.append((volume, b.offset, part.height + b.height / 2))
    total = sum(v for v, _, _ in pieces)
    return CentreOfMass(
        along=round(sum(v * x for v, x, _ in pieces) / total, 6),
        above_edge=round(sum(v * z for v, _, z in pieces) / total, 6),
    )


def keying_notch(part: Part, slot: Slot) -> Notch:
    """Return the notch the slot's key goes into: the one nearest the key."""
    return min(part.notches, key=lambda n: abs(n.offset - slot.key_offset))


def _contact(cell: Cell) -> Contact:
    """The cell's contact thresholds: those it gives, the derived ones for the rest."""
    force, moment = contact_thresholds(cell.part, cell.press)
    given = cell.contact
    return Contact(
        force_threshold=force if given.force_threshold is None else given.force_threshold,
        moment_threshold=moment if given.moment_threshold is None else given.moment_threshold,
    )


# What the simulator needs that a real cell's file does not give: (what it is, why a real
# cell has none); the message says both.
SIMULATION_KEYS = {
    "board.pose": (
        "where the simulated board lies, base frame",
        "a real cell gets it from the taught seat",
    ),
    "board.texture": (
        "the PNG image the simulated camera sees on the board",
        "a real camera sees the board itself",
    ),
}


def require_simulation(cell: Cell) -> None:
    """Check that ``cell`` gives what the simulator needs beyond a real cell's file.

    Call it wherever a simulated scene is built or the simulated board is placed.

    Raises:
        ConfigError: at the line of the ``board:`` section, naming the missing key, e.g.
            ``cells/x.yaml:24: board.pose is required in simulation (...)``.
    """
    missing = [k for k in SIMULATION_KEYS if getattr(cell.board, k.partition(".")[2]) is None]
    if missing:
        what, real = SIMULATION_KEYS[missing[0]]
        also = "".join(f"; {k} is too ({SIMULATION_KEYS[k][0]})" for k in missing[1:])
        raise cell.error(missing[0], f"is required in simulation ({what}); {real}{also}")


def _require(cell: Cell, key: str) -> None:
    if getattr(cell.board, key.partition(".")[2]) is None:
        what, real = SIMULATION_KEYS[key]
        raise cell.error(key, f"is required in simulation ({what}); {real}")


def _teach_hint(cell: Cell, key: str) -> str:
    return (
        f"teach the cell by guiding the arm (tools/teach.py --cell {cell.path or cell.name} "
        f"--guide), or give {key} in the cell"
    )


def taught_view(cell: Cell, name: str) -> Pose:
    """Return the cell's taught view ``name`` (``global_view`` or ``detailed_view``), board
    frame, for a tool that has no teach data.

    Raises:
        ConfigError: the cell gives no such view (the message says how to teach it).
    """
    pose = getattr(cell.taught, name)
    if pose is None:
        key = f"taught.{name}"
        raise cell.error(key, f"is not given and there is no teach data: {_teach_hint(cell, key)}")
    return pose


def nominal_board(cell: Cell) -> np.ndarray:
    """Return the board's nominal pose in the base frame (4x4), for a tool with no teach data.

    Raises:
        ConfigError: the cell gives no ``board.pose`` (the message says how to teach it).
    """
    if cell.board.pose is None:
        raise cell.error(
            "board.pose",
            f"is not given and there is no teach data: {_teach_hint(cell, 'board.pose')}",
        )
    return cell.board.pose.matrix()


MAX_ASSET_BYTES = 64 * 2**20  # an image file larger than this is not a board texture
MAX_TEXTURE_PX = 8192  # [px] a side; GL's texture limit on common hardware, 2x a 4K photo
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _check_asset(folder: Path, name: str, key: str, src) -> None:
    """An asset is a regular PNG file inside the cell's folder, of a sane size, decodable.

    Raises:
        ConfigError: naming the line of ``key``, what is wrong and what is allowed.
    """
    path = folder / name
    if Path(name).is_absolute() or ".." in Path(name).parts:
        raise src.error(key, f"must be a path inside the cell's folder ({folder}), got '{name}'")
    if not os.path.lexists(path):
        raise src.error(key, f"names a missing asset: {path}")
    if any(p.is_symlink() for p in [path, *path.parents] if folder in [p, *p.parents]):
        raise src.error(
            key, f"is a link ({path}); assets must be regular files in the cell's folder"
        )
    info = path.stat()
    if not stat.S_ISREG(info.st_mode):
        raise src.error(key, f"is not a regular file: {path}")
    if info.st_size > MAX_ASSET_BYTES:
        raise src.error(
            key, f"is {info.st_size / 2**20:.0f} MB, over {MAX_ASSET_BYTES // 2**20} MB: {path}"
        )
    with open(path, "rb") as f:
        header = f.read(24)
    if header[:8] != PNG_SIGNATURE or header[12:16] != b"IHDR":
        raise src.error(key, f"must be a PNG image: {path}")
    width, height = struct.unpack(">II", header[16:24])
    if not (0 < width <= MAX_TEXTURE_PX and 0 < height <= MAX_TEXTURE_PX):
        raise src.error(key, f"is {width}x{height} px; at most {MAX_TEXTURE_PX} px a side: {path}")
    image = cv2.imdecode(np.fromfile(path, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise src.error(key, f"cannot be decoded as a PNG image (damaged?): {path}")


def _check_relations(cell: Cell, src) -> None:
    """Checks that involve more than one key."""
    part, slot, cam = cell.part, cell.slot, cell.camera
    if cell.board.texture is not None:
        _check_asset(cell.directory, cell.board.texture, "board.texture", src)
    _check_outline(cell, src)
    notch = keying_notch(part, slot)
    where = "part.notch_width" if part.notch_width is not None else "the notch's width"
    if slot.key_width >= notch.width:
        raise src.error(
            "slot.key_width",
            f"must be < {where} ({notch.width}) or the part can never seat, "
            f"got {slot.key_width}",
        )
    if abs(slot.key_offset - notch.offset) + slot.key_width / 2 > notch.width / 2:
        raise src.error(
            "slot.key_offset",
            f"must put the key inside one of the part's notches (the nearest is at "
            f"{notch.offset} m, {notch.width} m wide), or the part can never seat, got "
            f"{slot.key_offset}",
        )
    if slot.key_height > slot.depth:
        raise src.error(
            "slot.key_height", f"must be <= slot.depth ({slot.depth}), got {slot.key_height}"
        )
    if slot.success_depth > slot.depth:
        raise src.error(
            "slot.success_depth", f"must be <= slot.depth ({slot.depth}), got {slot.success_depth}"
        )
    if slot.key_height > notch.depth + (slot.depth - slot.success_depth):
        raise src.error(
            "slot.key_height",
            f"is taller than the notch allows at the success depth, got {slot.key_height}",
        )
    for key in ("lead_in", "end_lead_in"):
        if getattr(slot, key) >= slot.wall_thickness:
            raise src.error(
                f"slot.{key}",
                f"must be < slot.wall_thickness ({slot.wall_thickness}), got "
                f"{getattr(slot, key)}",
            )
    if cam.depth_max <= cam.depth_min:
        raise src.error(
            "camera.depth_max", f"must be > camera.depth_min ({cam.depth_min}), got {cam.depth_max}"
        )
    for name, value in (("cx", cam.cx), ("cy", cam.cy)):
        limit = cam.width if name == "cx" else cam.height
        if value >= limit:
            raise src.error(
                f"camera.{name}", f"must be inside the image (< {limit} px), got {value}"
            )
    lo, hi = cell.rl.initial_error
    if not 0 <= lo <= hi:
        raise src.error(
            "rl.initial_error", f"must be 0 <= min <= max, got {list(cell.rl.initial_error)}"
        )
    check_trajectory_limits(cell.controller, "controller", src)
    if cell.controller.free_space is not None:
        check_trajectory_limits(cell.controller.free_space, "controller.free_space", src)
    if min(cell.board.size) <= 0:
        raise src.error("board.size", f"must be > 0 m each, got {list(cell.board.size)}")

    margin = cell.safety.joint_margin
    for i, (q, link) in enumerate(zip(cell.home_q, fr3.LINKS, strict=True)):
        lo, hi = link.joint_range
        if not lo + margin <= q <= hi - margin:
            raise src.error(
                "home_q",
                f"joint {i + 1} must be within [{lo}, {hi}] rad (the FR3's) less "
                f"safety.joint_margin ({margin} rad), got {q}",
            )
    if cell.taught.detailed_view is not None:
        _check_detailed_view(cell, src)
    _check_calibration(cell, src)
    _check_safety(cell, src)
    problem = jam_problem(cell)
    if problem:
        raise src.error("faults.jammed_part", problem)


def _check_outline(cell: Cell, src) -> None:
    """The notches on the edge and apart, the chamfer within the thickness, the hand on the
    part."""
    part = cell.part
    key = "part.notch_offset" if part.notch_offset is not None else "part.notches"
    spans = sorted((n.offset - n.width / 2, n.offset + n.width / 2) for n in part.notches)
    for n in part.notches:
        if abs(n.offset) + n.width / 2 >= part.width / 2:
            raise src.error(key, f"puts the notch off the part, got {n.offset}")
    if len(spans) == 2 and spans[0][1] >= spans[1][0]:
        raise src.error(key, f"has notches that overlap, got {[list(s) for s in spans]} m")
    if part.chamfer > part.thickness / 2:
        raise src.error(
            "part.chamfer",
            f"must be <= half of part.thickness ({part.thickness / 2} m), got {part.chamfer}",
        )
    total = part.total_height
    if part.tcp_to_edge >= total:  # only tcp_to_edge can: part.grip.below_top is > 0
        what = "part.height" if part.body is None else "part.height + part.body.height"
        raise src.error(
            "part.tcp_to_edge",
            f"must be < {what} ({total}) so the hand holds the part, got {part.tcp_to_edge}",
        )
    along = part.grip.along
    if part.tcp_to_edge <= part.height or part.body is None:
        inside = abs(along) <= part.width / 2
    else:
        inside = abs(along - part.body.offset) <= part.body.width / 2
    if not inside:
        raise src.error(
            "part.grip.along",
            f"puts the tool point off the part at its height ({part.tcp_to_edge} m above the "
            f"edge), got {along}",
        )


def _check_calibration(cell: Cell, src) -> None:
    """The target must have squares to detect and markers that fit in them."""
    calib = cell.calibration
    if calib is None:
        return
    target = calib.target
    if min(target.squares) < 3:
        raise src.error(
            "calibration.target.squares",
            f"must be at least 3 squares each way (a corner needs squares on all sides), got "
            f"{list(target.squares)}",
        )
    markers = target.squares[0] * target.squares[1] // 2
    size = int(target.dictionary.rsplit("_", 1)[1])
    if markers > size:
        raise src.error(
            "calibration.target.dictionary",
            f"has {size} markers, the target's {target.squares[0]}x{target.squares[1]} squares "
            f"need {markers}: choose a larger dictionary, got {target.dictionary}",
        )
    if target.marker >= target.square:
        raise src.error(
            "calibration.target.marker",
            f"must be smaller than calibration.target.square ({target.square} m), got "
            f"{target.marker}",
        )


def jam_problem(cell: Cell) -> str:
    """Why the ``jammed_part`` fault would not jam the part (at or past the seat), or ''."""
    jam, seat = cell.faults.jammed_part, cell.slot.success_depth
    if jam >= seat:
        return (
            f"must be less than slot.success_depth ({seat} m) to stop the part short of its "
            f"seat, got {jam}"
        )
    return ""


def _check_safety(cell: Cell, src) -> None:
    """The workspace must be a box holding the taught poses; the reflexes must be ordered."""
    box = cell.safety.workspace
    for axis, (lo, hi) in enumerate(zip(box.low, box.high, strict=True)):
        if lo >= hi:
            raise src.error(
                "safety.workspace.high",
                f"must be above safety.workspace.low on every axis, got {list(box.high)} "
                f"(low {list(box.low)}, axis {'xyz'[axis]})",
            )
    _check_workspace(cell, src)
    _check_reflexes(cell, src)


def _check_workspace(cell: Cell, src) -> None:
    """The workspace must hold the taught poses and the seat at the nominal board pose: those
    the cell gives, and only with a board pose (without one they are checked nowhere here)."""
    if cell.board.pose is None:
        return
    box = cell.safety.workspace
    board = cell.board.pose.matrix()
    poses = [
        (f"taught.{view}", pose.matrix())
        for view in ("global_view", "detailed_view")
        if (pose := getattr(cell.taught, view)) is not None
    ]
    for name, pose in [*poses, ("board.slot_pose", cell.seated_in_board())]:
        p = (board @ pose)[:3, 3]
        for side, outside in (("low", p < box.low), ("high", p > box.high)):
            if np.any(outside):
                raise src.error(
                    f"safety.workspace.{side}",
                    f"must leave the tool point at {name} inside the workspace (it is at "
                    f"{[round(float(v), 3) for v in p]} m, base frame), got "
                    f"{list(getattr(box, side))}",
                )


def check_trajectory_limits(limits, key: str, src) -> None:
    """Refuse trajectory limits (``max_velocity``, ``max_acceleration``, ``max_jerk``: each
    translation and rotation) that are not positive or pass the arm's Cartesian limits."""
    for name in ("max_velocity", "max_acceleration", "max_jerk"):
        values = getattr(limits, name)
        if min(values) <= 0:
            raise src.error(f"{key}.{name}", f"must be > 0, got {list(values)}")
        arm = fr3.CARTESIAN_LIMITS[name]
        if any(v > a for v, a in zip(values, arm, strict=True)):
            raise src.error(
                f"{key}.{name}",
                f"must be within the arm's Cartesian limits {list(arm)} (translation, "
                f"rotation; libfranka's), got {list(values)}",
            )


def check_speed_limit(controller: Controller, max_speed: float, src) -> None:
    """Refuse a ``safety.max_speed`` at or under the fastest planned speed: the controller's
    own, or its free-space one where that is faster."""
    planned, key = controller.max_velocity[0], "controller.max_velocity"
    free = controller.free_space
    if free is not None and free.max_velocity[0] > planned:
        planned, key = free.max_velocity[0], "controller.free_space.max_velocity"
    if max_speed <= planned:
        raise src.error(
            "safety.max_speed",
            f"must be above {key} ({planned} m/s), or every fast move stops, got {max_speed}",
        )


def _check_reflexes(cell: Cell, src) -> None:
    """The speed limit above the planned speed; the reflexes above the loop's limits, in order."""
    check_speed_limit(cell.controller, cell.safety.max_speed, src)
    franka = cell.franka
    reflex = min(franka.collision_force[:3])
    if reflex <= cell.safety.max_force:
        raise src.error(
            "franka.collision_force",
            f"must be above safety.max_force ({cell.safety.max_force} N) along x, y and z, so "
            f"the loop's limit acts before the arm's reflex, got {list(franka.collision_force)}",
        )
    for low, high in (("contact_torque", "collision_torque"), ("contact_force", "collision_force")):
        lows, highs = getattr(franka, low), getattr(franka, high)
        if any(h < lo for lo, h in zip(lows, highs, strict=True)):
            raise src.error(
                f"franka.{high}", f"must be >= franka.{low} ({list(lows)}), got {list(highs)}"
            )


DETAILED_VIEW_ATOL = 0.002  # [m] the detailed view's edge off the slot's axis
DETAILED_VIEW_ANGLE = 3.0  # [deg] its insertion axis off the slot's


def _check_detailed_view(cell: Cell, src) -> None:
    """The detailed view must hold the part over the slot, along the slot's axis."""
    # The edge's pose in the slot frame, for the taught detailed view.
    edge = inverse(cell.slot_in_board()) @ cell.taught.detailed_view.matrix()
    edge[:3, 3] += edge[:3, :3] @ (-cell.part.grip.along, 0.0, cell.part.tcp_to_edge)
    lateral = float(np.hypot(edge[0, 3], edge[1, 3]))
    # The EE's z (the insertion direction) must point down the slot's -z.
    tilt = np.degrees(np.arccos(np.clip(-edge[2, 2], -1.0, 1.0)))
    if lateral > DETAILED_VIEW_ATOL or edge[2, 3] <= 0:
        raise src.error(
            "taught.detailed_view",
            f"must hold the part's edge over the slot (board.slot_pose): the edge is "
            f"{lateral * 1000:.1f} mm off the slot's axis and {edge[2, 3] * 1000:.1f} mm above "
            f"its opening; for a part {cell.taught.approach_height * 1000:.0f} mm over the "
            "slot use board.slot_pose rotated 180 deg about x and raised by "
            "part.tcp_to_edge + taught.approach_height along the slot's axis",
        )
    if tilt > DETAILED_VIEW_ANGLE:
        raise src.error(
            "taught.detailed_view",
            f"must point the EE's z down the slot's axis, it is {tilt:.1f} deg off",
        )
