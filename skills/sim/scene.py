"""Build the MuJoCo scene of a cell with ``mujoco.MjSpec``: arm, hand, part, board, slot, camera.

The arm is the FR3 of ``skills.control.fr3``, drawn with primitives (no meshes: fast to load
and to render) and driven by joint torques only. The part is rigid in the hand. The board is a
mocap body, so its pose is randomised per trial without recompiling; the slot is box walls, a
floor and the key. Solver settings for tight clearance are in :data:`CONTACT` (see
``docs/simulation.md`` for the why).
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from skills.cell import Cell, require_simulation
from skills.control import fr3
from skills.transforms import pose_matrix
from skills.vision import charuco

TIMESTEP = 0.001  # [s] the controller's 1 kHz period, one physics step per tick


class ContactParams(NamedTuple):
    """Contact parameters of the part and the slot (tight clearance; see docs/simulation.md)."""

    solref: tuple[float, float] = (0.004, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.0005, 0.5, 2.0)
    friction: tuple[float, float, float] = (0.5, 0.005, 0.0001)
    margin: float = 0.0
    condim: int = 3


CONTACT = ContactParams()

# The corners of the card's inserted edge are rounded by this (a routed PCB edge, bevelled at its
# contacts). Square, the edge chattered on a wall's flat top (a box sliding on a box) and
# dropped off it at 5-7 mm/s under a press: 60-67 N for a millisecond (docs/results.md).
EDGE_RADIUS = 0.0002  # [m]

PART_GROUP = 1  # collision bit of the part and hand
BOARD_GROUP = 2  # collision bit of the board and slot
# Contact sensor output: count, net force and torque (base frame), centre of pressure.
CONTACT_DATA = sum(
    1 << int(f)
    for f in (
        mujoco.mjtConDataField.mjCONDATA_FOUND,
        mujoco.mjtConDataField.mjCONDATA_FORCE,
        mujoco.mjtConDataField.mjCONDATA_TORQUE,
        mujoco.mjtConDataField.mjCONDATA_POS,
    )
)
CONTACT_NETFORCE = 3  # the contact sensor's reduce="netforce": all contacts as one wrench


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    return q


def _geom(
    body,
    name,
    half,
    pos,
    rgba,
    *,
    collide,
    quat=(1, 0, 0, 0),
    mass=None,
    material=None,
    kind=mujoco.mjtGeom.mjGEOM_BOX,
):
    """Add a geom to ``body``: a box unless ``kind`` says otherwise, ``half`` its MuJoCo size
    (half-lengths for a box; radius and half-length for a capsule). It collides with the other
    group when ``collide`` is a group bit."""
    geom = body.add_geom()
    geom.name = name
    geom.type = kind
    geom.size = half
    geom.pos = pos
    geom.quat = quat
    geom.rgba = rgba
    if material:
        geom.material = material
    if mass is not None:
        geom.mass = mass
    if collide:
        geom.contype = collide
        geom.conaffinity = (PART_GROUP | BOARD_GROUP) ^ collide
        geom.solref = CONTACT.solref
        geom.solimp = CONTACT.solimp
        geom.friction = CONTACT.friction
        geom.margin = CONTACT.margin
        geom.condim = CONTACT.condim
    else:
        geom.contype = 0
        geom.conaffinity = 0
    return geom


def _add_arm(spec: mujoco.MjSpec):
    parent = spec.worldbody.add_body(name="link0")
    geom = parent.add_geom(
        type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.06, 0.07, 0], pos=[0, 0, 0.07]
    )
    geom.rgba, geom.contype, geom.conaffinity = [0.9, 0.9, 0.9, 1], 0, 0
    for link in fr3.LINKS:
        body = parent.add_body(
            name=link.name, pos=link.pos, quat=np.array(link.quat) / np.linalg.norm(link.quat)
        )
        body.mass = link.mass
        body.ipos = link.com
        body.iquat = np.array(link.inertia_quat) / np.linalg.norm(link.inertia_quat)
        body.inertia = link.diag_inertia
        body.explicitinertial = True
        joint = body.add_joint(name=link.name.replace("link", "joint"), axis=[0, 0, 1])
        joint.range = link.joint_range
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.damping = [link.damping, 0, 0]
        joint.frictionloss = link.frictionloss
        joint.armature = link.armature
        joint.actfrcrange = [-link.torque_limit, link.torque_limit]
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint_geom = body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.055, 0.06, 0], rgba=[0.95, 0.95, 0.95, 1]
        )
        joint_geom.contype, joint_geom.conaffinity = 0, 0
        # The FR3's link-side joint torque sensor: the torque one link passes to the next
        # (motor, friction, damping and limits; not the motor's own inertia), computed inside
        # mj_step. The joint axis is the site's z.
        body.add_site(name=f"{joint.name}_torque").size = [0.001, 0, 0]
        spec.add_sensor(
            name=f"{joint.name}_torque",
            type=mujoco.mjtSensor.mjSENS_TORQUE,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=f"{joint.name}_torque",
        )
        parent = body
    # Visual links between joint origins, drawn in the frame of the body that carries them.
    bodies = [spec.body("link0")] + [spec.body(link.name) for link in fr3.LINKS]
    for body, child in zip(bodies[:-1], fr3.LINKS, strict=False):
        end = np.array(child.pos if body.name != "link0" else (0, 0, child.pos[2]))
        if np.linalg.norm(end) > 1e-6:
            seg = body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.045, 0, 0])
            seg.fromto = np.concatenate([np.zeros(3), end])
            seg.rgba, seg.contype, seg.conaffinity = [0.85, 0.85, 0.87, 1], 0, 0
    hand = parent.add_body(name="hand", pos=fr3.HAND_POS, quat=fr3.HAND_QUAT)
    hand.mass = fr3.HAND_MASS
    hand.ipos = fr3.HAND_COM
    hand.inertia = fr3.HAND_DIAG_INERTIA
    hand.explicitinertial = True
    _geom(
        hand, "hand_body", [0.03, 0.1, 0.03], [0, 0, 0.035], [0.9, 0.9, 0.92, 1], collide=PART_GROUP
    )
    for side in (-1, 1):
        _geom(
            hand,
            f"finger_{'lr'[side > 0]}",
            [0.01, 0.009, 0.025],
            [0, side * 0.011, 0.084],
            [0.2, 0.2, 0.2, 1],
            collide=0,
        )
    for link in fr3.LINKS:
        joint = spec.joint(link.name.replace("link", "joint"))
        act = spec.add_actuator(name=joint.name, target=joint.name)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.gainprm[0] = 1.0
        act.ctrlrange = [-link.torque_limit, link.torque_limit]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    return hand


def wrong_notch_offset(cell: Cell) -> float:
    """Where the notch of a part keyed for another slot is (the ``wrong_part`` fault) [m]: the
    mirror of the right one, or else 3 notch widths from it towards the part's middle (or
    away from it, if that would leave the part), so that the slot's key meets the edge."""
    part, slot = cell.part, cell.slot
    play = (part.notch_width + slot.key_width) / 2  # the notch clears the key within this
    if abs(-part.notch_offset - slot.key_offset) > play:
        return -part.notch_offset
    shift = 3 * part.notch_width * (1.0 if part.notch_offset <= 0 else -1.0)
    inside = part.width / 2 - part.notch_width / 2
    return part.notch_offset + (shift if abs(part.notch_offset + shift) < inside else -shift)


def _add_part(spec: mujoco.MjSpec, hand, cell: Cell, faults: bool) -> None:
    part = cell.part
    wrong = faults and cell.faults.wrong_part
    notch_offset = wrong_notch_offset(cell) if wrong else part.notch_offset
    tcp = fr3.TCP_OFFSET
    site = hand.add_site(name="tcp", pos=[0, 0, tcp])
    site.size = [0.002, 0, 0]
    body = hand.add_body(name="part")
    edge = tcp + part.tcp_to_edge
    top = edge - part.height
    upper = edge - part.notch_depth
    green = [0.05, 0.45, 0.2, 1]
    mass_per_volume = part.mass / (part.width * part.thickness * part.height)
    half_t = part.thickness / 2

    def piece(name, x0, x1, z0, z1):
        half = [(x1 - x0) / 2, half_t, (z1 - z0) / 2]
        mass = mass_per_volume * 8 * half[0] * half[1] * half[2]
        _geom(
            body,
            name,
            half,
            [(x0 + x1) / 2, 0, (z0 + z1) / 2],
            green,
            collide=PART_GROUP,
            mass=mass,
        )

    w2, n0, n1 = (
        part.width / 2,
        notch_offset - part.notch_width / 2,
        notch_offset + part.notch_width / 2,
    )
    r = min(EDGE_RADIUS, half_t)
    piece("part_upper", -w2, w2, top, upper)
    piece("part_left", -w2, n0, upper, edge - r)
    piece("part_right", n1, w2, upper, edge - r)
    along_x = (np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0)  # a capsule's axis (its z) turned onto x
    for name, x0, x1 in (("part_left", -w2, n0), ("part_right", n1, w2)):
        # the edge's last r: a flat strip between two rounded corners (capsules along x)
        half_x, centre = (x1 - x0) / 2, (x0 + x1) / 2
        strip = [half_x, half_t - r, r / 2]
        if strip[1] > 0:
            _geom(
                body,
                f"{name}_edge",
                strip,
                [centre, 0, edge - r / 2],
                green,
                collide=PART_GROUP,
                mass=mass_per_volume * 8 * strip[0] * strip[1] * strip[2],
            )
        for k, side in enumerate((-1.0, 1.0)):
            _geom(
                body,
                f"{name}_corner{k}",
                [r, half_x - r, 0],
                [centre, side * (half_t - r), edge - r],
                green,
                collide=PART_GROUP,
                quat=along_x,
                mass=mass_per_volume * 2 * half_x * r * r,
                kind=mujoco.mjtGeom.mjGEOM_CAPSULE,
            )
    body.add_site(name="part_edge", pos=[0, 0, edge]).size = [0.001, 0, 0]
    # The board's contact wrench on the part, summed inside mj_step (scoring only).
    contact = spec.add_sensor(
        name="part_board_contact",
        type=mujoco.mjtSensor.mjSENS_CONTACT,
        objtype=mujoco.mjtObj.mjOBJ_XBODY,
        objname="part",
        reftype=mujoco.mjtObj.mjOBJ_BODY,
        refname="board",
    )
    contact.intprm = [CONTACT_DATA, CONTACT_NETFORCE, 1]


def slot_geoms(
    cell: Cell, faults: bool = False
) -> list[tuple[str, np.ndarray, np.ndarray, tuple[float, float]]]:
    """Return (name, half sizes, centre, (roll, pitch)) of each slot box in the slot frame
    [m, rad]; roll turns a box about the slot's x axis (along it), pitch about its y axis.
    With ``faults``, a ``jammed_part`` fault adds the thing in the slot that stops the part."""
    part, slot = cell.part, cell.slot
    gap = part.thickness + slot.clearance
    length = part.width + slot.end_clearance
    wt, d = slot.wall_thickness, slot.depth
    kw, kh, c = slot.key_width, slot.key_height, slot.lead_in
    flat = (0.0, 0.0)
    boxes = [
        ("slot_wall_a", (length / 2 + wt, wt / 2, d / 2), (0, gap / 2 + wt / 2, -d / 2), flat),
        ("slot_wall_b", (length / 2 + wt, wt / 2, d / 2), (0, -gap / 2 - wt / 2, -d / 2), flat),
        ("slot_end_l", (wt / 2, gap / 2, d / 2), (-length / 2 - wt / 2, 0, -d / 2), flat),
        ("slot_end_r", (wt / 2, gap / 2, d / 2), (length / 2 + wt / 2, 0, -d / 2), flat),
        ("slot_floor", (length / 2 + wt, gap / 2 + wt, wt / 2), (0, 0, -d - wt / 2), flat),
    ]
    if c > 0:
        # The lead-in: the side walls rise c above the opening, less a 45 deg chamfer from
        # their inner top edge down to the opening. The chamfer is the inner face of a plate
        # turned 45 deg, whose thickness lies inside the wall, never in the gap.
        t = min(wt, 4 * c) / 2
        for name, sign in (("slot_lead_a", 1.0), ("slot_lead_b", -1.0)):
            top_y = sign * (gap / 2 + c + (wt - c) / 2)
            boxes.append(
                (f"{name}_top", (length / 2 + wt, (wt - c) / 2, c / 2), (0, top_y, c / 2), flat)
            )
            face = np.array([sign * (gap / 2 + c / 2), c / 2])  # (y, z) of the face's centre
            normal = np.array([-sign, 1.0]) / np.sqrt(2)  # into the mouth
            y, z = face - normal * t / 2
            half = (length / 2 + wt, t / 2, c / np.sqrt(2))
            boxes.append((name, half, (0, y, z), (sign * -np.pi / 4, 0.0)))
    if c > 0 and kw / 2 < kh:
        # A square bar turned 45 deg on a shortened key: its upper half is the key's chamfered
        # top, two 45 deg faces meeting in a ridge line at the key's full height.
        low = kh - kw / 2
        side = kw / np.sqrt(2)
        boxes += [
            ("slot_key", (kw / 2, gap / 2, low / 2), (slot.key_offset, 0, -d + low / 2), flat),
            (
                "slot_key_top",
                (side / 2, gap / 2, side / 2),
                (slot.key_offset, 0, -d + low),
                (0.0, np.pi / 4),
            ),
        ]
    else:
        boxes.append(
            ("slot_key", (kw / 2, gap / 2, kh / 2), (slot.key_offset, 0, -d + kh / 2), flat)
        )
    jam = cell.faults.jammed_part if faults else 0.0
    if jam > 0:
        # a 0.5 mm bar across the whole gap, its top this far in: the part's edge lands on it
        bar = 0.0005
        boxes.append(("slot_debris", (length / 2, gap / 2, bar / 2), (0, 0, -jam - bar / 2), flat))
    return [(n, np.array(h, float), np.array(c_, float), r) for n, h, c_, r in boxes]


def _add_board(spec: mujoco.MjSpec, cell: Cell, faults: bool) -> None:
    board = cell.board
    tex = spec.add_texture(name="board_tex", type=mujoco.mjtTexture.mjTEXTURE_2D)
    tex.file = str(cell.texture_path.resolve())
    mat = spec.add_material(name="board_mat")
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "board_tex"
    mat.texuniform = False
    mat.texrepeat = [1, 1]
    body = spec.worldbody.add_body(name="board", mocap=True)
    T = board.pose.matrix()
    body.pos, body.quat = T[:3, 3], _quat(T[:3, :3])
    lx, ly, lz = board.size
    _geom(
        body,
        "board_plate",
        [lx / 2, ly / 2, lz / 2],
        [0, 0, -lz / 2],
        [1, 1, 1, 1],
        collide=BOARD_GROUP,
        material="board_mat",
    )
    T_slot = board.slot_pose.matrix()
    q_slot = _quat(T_slot[:3, :3])
    dark = [0.12, 0.12, 0.14, 1]
    for name, half, centre, (roll, pitch) in slot_geoms(cell, faults):
        pos = T_slot[:3, :3] @ centre + T_slot[:3, 3]
        R = T_slot[:3, :3] @ pose_matrix((0, 0, 0), np.degrees((roll, pitch, 0.0)))[:3, :3]
        _geom(body, name, half, pos, dark, collide=BOARD_GROUP, quat=_quat(R))
    body.add_site(name="slot", pos=T_slot[:3, 3], quat=q_slot).size = [0.001, 0, 0]


def _add_camera(spec: mujoco.MjSpec, hand, cell: Cell) -> None:
    cam = cell.camera
    T = pose_matrix((0, 0, fr3.TCP_OFFSET)) @ cell.camera.mount.matrix()
    # MuJoCo cameras look along -z with y up; the optical frame looks along +z with y down.
    R = T[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    camera = hand.add_camera(name="wrist", pos=T[:3, 3], quat=_quat(R))
    camera.fovy = float(np.degrees(2 * np.arctan(cam.height / (2 * cam.fy))))
    camera.resolution = [cam.width, cam.height]
    body = hand.add_body(name="camera_body", pos=T[:3, 3], quat=_quat(T[:3, :3]))
    _geom(
        body,
        "camera_case",
        [0.045, 0.0125, 0.0125],
        [0, 0, -0.013],
        [0.15, 0.15, 0.16, 1],
        collide=0,
    )
    body.mass = 0.072  # D435i
    body.inertia = [1e-5, 1e-5, 1e-5]
    body.explicitinertial = True


HIDDEN_GROUP = 3  # geoms in this group are not drawn (mujoco.MjvOption's default hides 3-5)
TARGET_THICKNESS = 0.003  # [m] a print on a 3 mm plate


def _add_target(spec: mujoco.MjSpec, cell: Cell) -> None:
    """The cell's ChArUco calibration target, printed on a plate at ``calibration.pose``."""
    calib = cell.calibration
    picture = charuco.image(calib.target)
    tex = spec.add_texture(name="target_tex", type=mujoco.mjtTexture.mjTEXTURE_2D)
    tex.height, tex.width, tex.nchannel = picture.shape[0], picture.shape[1], 3
    tex.data = picture.tobytes()
    mat = spec.add_material(name="target_mat")
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "target_tex"
    mat.texuniform = False
    mat.texrepeat = [1, 1]
    T = charuco.target_matrix(calib)
    body = spec.worldbody.add_body(name="calibration_target", pos=T[:3, 3], quat=_quat(T[:3, :3]))
    sx, sy = charuco.size(calib.target)
    half = [sx / 2, sy / 2, TARGET_THICKNESS / 2]
    _geom(
        body, "target_plate", half, [0, 0, -half[2]], [1, 1, 1, 1], collide=0, material="target_mat"
    )


def build_spec(cell: Cell, faults: bool = False, calibration_target: bool = False) -> mujoco.MjSpec:
    """Return the MjSpec of a cell (not yet compiled); ``calibration_target``: with the cell's
    ChArUco target (its ``calibration:`` section) in the scene.

    Raises:
        ConfigError: the cell lacks what the simulator needs (:func:`require_simulation`).
    """
    require_simulation(cell)
    spec = mujoco.MjSpec()
    spec.modelname = cell.name
    spec.compiler.degree = False
    opt = spec.option
    opt.timestep = TIMESTEP
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    opt.impratio = 1.0
    spec.visual.quality.offsamples = 0
    spec.visual.quality.shadowsize = 0
    spec.visual.global_.offwidth = max(cell.camera.width, 1280)
    spec.visual.global_.offheight = max(cell.camera.height, 960)
    spec.visual.map.znear = 0.01
    spec.stat.extent = 1.5
    spec.stat.center = [0.4, 0, 0.3]
    light = spec.worldbody.add_light(name="top", pos=[0.4, 0.0, 1.5], dir=[0, 0, -1])
    light.castshadow = False
    light.diffuse = [0.7, 0.7, 0.7]
    light.ambient = [0.35, 0.35, 0.35]
    floor = spec.worldbody.add_geom(
        type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1], rgba=[0.55, 0.55, 0.6, 1]
    )
    floor.pos = [0, 0, -0.001]
    floor.contype, floor.conaffinity = 0, 0
    hand = _add_arm(spec)
    _add_part(spec, hand, cell, faults)
    _add_camera(spec, hand, cell)
    _add_board(spec, cell, faults)
    if calibration_target:
        _add_target(spec, cell)
        # The hand is calibrated empty (a part in it would hide the target): the part stays in
        # the physics, too light to matter, but the cameras do not draw it.
        for geom in spec.body("part").geoms:
            geom.group = HIDDEN_GROUP
    return spec


def build_model(
    cell: Cell, faults: bool = False, calibration_target: bool = False
) -> mujoco.MjModel:
    """Compile the cell's MuJoCo model; ``faults``: with the part and slot faults of the
    cell's ``faults:`` (the wrong part, a jam); ``calibration_target``: with its ChArUco
    target."""
    return build_spec(cell, faults, calibration_target).compile()


def hand_payload(model: mujoco.MjModel) -> tuple[float, np.ndarray]:
    """Return the true mass [kg] and centre of mass [m, hand frame] of what the hand carries."""
    hand = model.body("hand").id
    mass, moment = 0.0, np.zeros(3)
    for body in range(model.nbody):
        if model.body_parentid[body] == hand:
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, model.body_quat[body])
            com = R.reshape(3, 3) @ model.body_ipos[body] + model.body_pos[body]
            mass += model.body_mass[body]
            moment += model.body_mass[body] * com
    return mass, moment / mass
