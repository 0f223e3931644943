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

from skills import outline
from skills.cell import Cell, keying_notch, require_simulation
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
BOARD_GROUP = 2  # collision bit of the board and slot (and an assembly's tray)
FINGER_GROUP = 4  # collision bit of the fingers, in a scene where they hold the part
BOARD_AFFINITY = PART_GROUP | FINGER_GROUP  # what the board and tray touch when fingers hold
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
    affinity=None,
    friction=None,
):
    """Add a geom to ``body``: a box unless ``kind`` says otherwise, ``half`` its MuJoCo size
    (half-lengths for a box; radius and half-length for a capsule). It collides with the other
    group when ``collide`` is a group bit (or with the groups of ``affinity``, if given)."""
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
        geom.conaffinity = (PART_GROUP | BOARD_GROUP) ^ collide if affinity is None else affinity
        geom.solref = CONTACT.solref
        geom.solimp = CONTACT.solimp
        geom.friction = CONTACT.friction if friction is None else friction
        geom.margin = CONTACT.margin
        geom.condim = CONTACT.condim
    else:
        geom.contype = 0
        geom.conaffinity = 0
    return geom


def _add_arm(spec: mujoco.MjSpec, fingers: bool = False):
    """Add the FR3 and its hand; ``fingers``: the hand's two fingers as actuated joints that
    hold the part by friction (an assembly), else fixed shapes beside a part fixed in the hand."""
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
    # with fingers, the fingers are bodies of their own
    hand.mass = fr3.HAND_MASS - (2 * FINGER_MASS if fingers else 0.0)
    hand.ipos = fr3.HAND_COM
    hand.inertia = fr3.HAND_DIAG_INERTIA
    hand.explicitinertial = True
    _geom(
        hand, "hand_body", [0.03, 0.1, 0.03], [0, 0, 0.035], [0.9, 0.9, 0.92, 1], collide=PART_GROUP
    )
    if not fingers:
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
    if fingers:  # after the arm's: its torques are actuators 0-6, as the 1 kHz loop writes them
        _add_fingers(spec, hand)
    return hand


# The Franka Hand (docs/specs.md): two fingers on one drive, 0-0.04 m each (0.08 m stroke),
# 0.015 kg each; the width servo below stands in for its controller.
FINGER_STROKE = 0.04  # [m] per finger
FINGER_MASS = 0.015  # [kg]
FINGER_ARMATURE = 0.1  # [kg] the drive's inertia seen at a finger (the panda model's armature)
FINGER_BASE = 0.0584  # [m] the fingers' joint origin along the hand's z (the Franka Hand's)
PAD_HALF = (0.0085, 0.004, 0.0085)  # [m] the fingertip pad, 17 x 17 mm
PAD_FRICTION = (0.8, 0.005, 0.0001)  # the pads' friction [C]: docs/specs.md
WIDTH_KP = 5000.0  # [N/m] the width servo's stiffness on its set-point
WIDTH_KV = 40.0  # [N s/m] near critical for the 0.06 kg the width moves
WIDTH_BEYOND = 0.02  # [m] a grasp's set-point goes this far past closed: 5000 N/m x 20 mm
# saturates the servo at any grasp force up to 100 N, whatever the part's thickness
GRASP_FORCE_MAX = 70.0  # [N] continuous grasp force
# The pad-part contacts: MuJoCo's soft constraints let a share 1 - d of the force that would
# accelerate a body through, which makes a held part creep through the fingers (with the
# slot's solimp, 4.6 mm under a 6 N push in 2 s: docs/simulation.md), and let the pads sink in
# (0.2 mm into each face of a 0.8 mm card at 70 N: the width read 0.37 mm). The grip's pairs
# leak a thousandth at any depth and reach full impedance within 0.1 mm: the pads sink 0.01 mm.
GRIP_SOLIMP = (0.999, 0.9999, 0.0001, 0.5, 2.0)
# ... with the slot's time constant: at the 2 ms the step would allow, a card wedged between
# the pads and its socket's walls met single-millisecond spikes of 160-320 N and slid 2-4 mm
# along the fingers (docs/results.md, the assembly study)
GRIP_SOLREF = CONTACT.solref


def grip_pairs(spec: mujoco.MjSpec, part_body) -> None:
    """Add the contact pairs of both finger pads with every geom of a free part."""
    for geom in part_body.geoms:
        for label in ("left", "right"):
            pair = spec.add_pair()
            pair.geomname1, pair.geomname2 = f"finger_{label}_pad", geom.name
            pair.condim = 4
            pair.friction = [PAD_FRICTION[0], PAD_FRICTION[0], PAD_FRICTION[1],
                             PAD_FRICTION[2], PAD_FRICTION[2]]
            pair.solref = GRIP_SOLREF
            pair.solimp = GRIP_SOLIMP


def _add_fingers(spec: mujoco.MjSpec, hand) -> None:
    """The hand's fingers: two slide joints along the hand's y, kept equal (one drive), each
    with a pad whose inner face is at the joint's position (the width is the two joints' sum),
    and a force-limited servo on the width whose set-point moves at the commanded speed."""
    tcp_z = fr3.TCP_OFFSET - FINGER_BASE
    for side, label in ((1.0, "left"), (-1.0, "right")):
        quat = (1, 0, 0, 0) if side > 0 else (0, 0, 0, 1)  # the right one turned about z
        body = hand.add_body(name=f"finger_{label}", pos=[0, 0, FINGER_BASE], quat=quat)
        body.mass = FINGER_MASS
        body.inertia = [2.4e-6, 2.4e-6, 7.5e-7]
        body.explicitinertial = True
        joint = body.add_joint(name=f"finger_{label}", axis=[0, 1, 0])
        joint.type = mujoco.mjtJoint.mjJNT_SLIDE
        joint.range = [0.0, FINGER_STROKE]
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.armature = FINGER_ARMATURE
        joint.damping = [1.0, 0, 0]
        # closed on nothing, the fingers stop at their stops: as stiff as a contact, so the
        # width reads ~0 under the grasp force (the default, softer stop gave -9 mm)
        joint.solref_limit = CONTACT.solref
        joint.solimp_limit = CONTACT.solimp
        pad = _geom(
            body,
            f"finger_{label}_pad",
            list(PAD_HALF),
            [0, PAD_HALF[1], tcp_z],
            [0.15, 0.15, 0.15, 1],
            collide=FINGER_GROUP,
            affinity=BOARD_GROUP,  # the parts it holds: explicit pairs (grip_pairs)
            friction=PAD_FRICTION,
        )
        pad.condim = 4  # the pad's area resists a turn about its normal
        stem_h = (tcp_z - PAD_HALF[2]) / 2
        _geom(
            body,
            f"finger_{label}_stem",
            [0.0095, 0.005, stem_h],
            [0, 0.002 + 0.005, stem_h],
            [0.2, 0.2, 0.2, 1],
            collide=FINGER_GROUP,
            affinity=BOARD_GROUP,
        )
    equal = spec.add_equality()
    equal.name = "fingers_together"
    equal.type = mujoco.mjtEq.mjEQ_JOINT
    equal.objtype = mujoco.mjtObj.mjOBJ_JOINT
    equal.name1, equal.name2 = "finger_left", "finger_right"
    equal.data[:5] = [0.0, 1.0, 0.0, 0.0, 0.0]  # left = right
    tendon = spec.add_tendon(name="width")
    tendon.wrap_joint("finger_left", 1.0)
    tendon.wrap_joint("finger_right", 1.0)
    act = spec.add_actuator(name="width", target="width")
    act.trntype = mujoco.mjtTrn.mjTRN_TENDON
    act.dyntype = mujoco.mjtDyn.mjDYN_INTEGRATOR  # ctrl: the set-point's speed [m/s]
    act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    act.gainprm[0] = WIDTH_KP
    act.biasprm[:3] = [0.0, -WIDTH_KP, -WIDTH_KV]
    act.actlimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.actrange = [-WIDTH_BEYOND, 2 * FINGER_STROKE]
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.ctrlrange = [-0.1, 0.1]
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.forcerange = [-GRASP_FORCE_MAX, GRASP_FORCE_MAX]
    for label in ("left", "right"):
        exclude = spec.add_exclude()
        exclude.bodyname1, exclude.bodyname2 = "hand", f"finger_{label}"


def wrong_notch_offsets(cell: Cell) -> tuple[float, ...]:
    """Where the notches of a part keyed for another slot are (the ``wrong_part`` fault) [m]:
    the one the key goes into moves to the mirror of its place, or else 3 notch widths from it
    towards the part's middle (or away from it, if that would leave the part), so that the
    slot's key meets the edge; the others stay."""
    part, slot = cell.part, cell.slot
    notch = keying_notch(part, slot)
    play = (notch.width + slot.key_width) / 2  # the notch clears the key within this
    if abs(-notch.offset - slot.key_offset) > play:
        moved = -notch.offset
    else:
        shift = 3 * notch.width * (1.0 if notch.offset <= 0 else -1.0)
        inside = part.width / 2 - notch.width / 2
        moved = notch.offset + (shift if abs(notch.offset + shift) < inside else -shift)
    return tuple(moved if n is notch else n.offset for n in part.notches)


def _add_part(
    spec: mujoco.MjSpec, hand, cell: Cell, faults: bool, name: str = "part", free=None
) -> None:
    """Add the part: fixed in the hand (``free`` None), or a free body of its own at the 4x4
    pose ``free`` [base frame] of its tool-point frame (where the tool point is when the part
    sits in the hand as taught), held only by what it touches. Its geoms, site and contact
    sensor are named after ``name``; its mass, centre and inertia are the cell's
    (:mod:`skills.outline`)."""
    part = cell.part
    offsets = wrong_notch_offsets(cell) if faults and cell.faults.wrong_part else None
    if free is None:
        tcp = fr3.TCP_OFFSET
        site = hand.add_site(name="tcp", pos=[0, 0, tcp])
        site.size = [0.002, 0, 0]
        body = hand.add_body(name=name)
        collide = {"collide": PART_GROUP}
    else:
        tcp = 0.0
        body = spec.worldbody.add_body(name=name, pos=free[:3, 3], quat=_quat(free[:3, :3]))
        body.add_freejoint(name=f"{name}_free")
        collide = {"collide": PART_GROUP, "affinity": BOARD_GROUP}  # the pads: grip_pairs
    body.mass = part.mass
    body.ipos = outline.centre_of_mass_ee(part) + [0.0, 0.0, tcp]
    body.fullinertia = _full_inertia(outline.inertia_ee(part))
    body.explicitinertial = True
    edge = outline.edge_in_ee(part)[:3, 3] + [0.0, 0.0, tcp]  # the edge frame's origin
    green = [0.05, 0.45, 0.2, 1]
    half_t = part.thickness / 2
    r = min(max(EDGE_RADIUS, part.chamfer), half_t)
    along_x = (np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0)  # a capsule's axis (its z) turned onto x
    for piece in outline.pieces(part, offsets):
        label = f"{name}_{piece.name}"
        centre, half = np.array(piece.centre) + edge, np.array(piece.half)
        if not piece.at_edge:
            _geom(body, label, half, centre, green, mass=0, **collide)
            continue
        # the edge's last r: a flat strip between two rounded corners (capsules along x)
        bottom = centre[2] + half[2]
        _geom(
            body, label, [half[0], half[1], half[2] - r / 2], centre - [0, 0, r / 2], green,
            mass=0, **collide,
        )
        strip = [half[0], half_t - r, r / 2]
        if strip[1] > 0:
            pos = [centre[0], centre[1], bottom - r / 2]
            _geom(body, f"{label}_edge", strip, pos, green, mass=0, **collide)
        for k, side in enumerate((-1.0, 1.0)):
            _geom(
                body, f"{label}_corner{k}", [r, half[0] - r, 0],
                [centre[0], side * (half_t - r), bottom - r], green, quat=along_x, mass=0,
                kind=mujoco.mjtGeom.mjGEOM_CAPSULE, **collide,
            )
    body.add_site(name=f"{name}_edge", pos=edge).size = [0.001, 0, 0]
    # The board's contact wrench on the part, summed inside mj_step (scoring only).
    contact = spec.add_sensor(
        name=f"{name}_board_contact",
        type=mujoco.mjtSensor.mjSENS_CONTACT,
        objtype=mujoco.mjtObj.mjOBJ_XBODY,
        objname=name,
        reftype=mujoco.mjtObj.mjOBJ_BODY,
        refname="board",
    )
    contact.intprm = [CONTACT_DATA, CONTACT_NETFORCE, 1]
    if free is not None:
        grip_pairs(spec, body)


def _full_inertia(inertia: np.ndarray) -> list[float]:
    """MuJoCo's fullinertia order: ixx, iyy, izz, ixy, ixz, iyz."""
    return [inertia[i, j] for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))]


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
    e = slot.end_lead_in
    if e > 0:
        # The same at the ends: the end walls rise e above the opening, chamfered 45 deg from
        # their inner top edge down to it, across the mouth's whole width.
        t = min(wt, 4 * e) / 2
        across = gap / 2 + c
        for name, sign in (("slot_end_lead_l", -1.0), ("slot_end_lead_r", 1.0)):
            top_x = sign * (length / 2 + e + (wt - e) / 2)
            boxes.append((f"{name}_top", ((wt - e) / 2, across, e / 2), (top_x, 0, e / 2), flat))
            face = np.array([sign * (length / 2 + e / 2), e / 2])  # (x, z) of the face's centre
            normal = np.array([-sign, 1.0]) / np.sqrt(2)  # into the mouth
            x, z = face - normal * t / 2
            half = (t / 2, across, e / np.sqrt(2))
            boxes.append((name, half, (x, 0, z), (0.0, sign * np.pi / 4)))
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


def _add_board(spec: mujoco.MjSpec, cell: Cell, faults: bool, slots=None) -> None:
    """Add the board and its slot, or (``slots``: a list of (name prefix, cell)) the slots of
    an assembly, each with its geoms and its site named after the prefix."""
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
        affinity=BOARD_AFFINITY if slots is not None else None,
    )
    for prefix, slot_cell in slots if slots is not None else [("", cell)]:
        T_slot = slot_cell.board.slot_pose.matrix()
        q_slot = _quat(T_slot[:3, :3])
        dark = [0.12, 0.12, 0.14, 1]
        for name, half, centre, (roll, pitch) in slot_geoms(slot_cell, faults):
            pos = T_slot[:3, :3] @ centre + T_slot[:3, 3]
            R = T_slot[:3, :3] @ pose_matrix((0, 0, 0), np.degrees((roll, pitch, 0.0)))[:3, :3]
            _geom(
                body, f"{prefix}{name}", half, pos, dark, collide=BOARD_GROUP, quat=_quat(R),
                affinity=BOARD_AFFINITY if slots is not None else None,
            )
        site = body.add_site(name=f"{prefix}slot", pos=T_slot[:3, 3], quat=q_slot)
        site.size = [0.001, 0, 0]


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


def build_spec(
    cell: Cell, faults: bool = False, calibration_target: bool = False, parts: bool = True
) -> mujoco.MjSpec:
    """Return the MjSpec of a cell (not yet compiled); ``calibration_target``: with the cell's
    ChArUco target (its ``calibration:`` section) in the scene; ``parts`` False: without the
    part and the board, and with the hand's fingers actuated (an assembly adds the rest:
    :mod:`skills.sim.assembly_scene`).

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
    hand = _add_arm(spec, fingers=not parts)
    if parts:
        _add_part(spec, hand, cell, faults)
    else:
        hand.add_site(name="tcp", pos=[0, 0, fr3.TCP_OFFSET]).size = [0.002, 0, 0]
    _add_camera(spec, hand, cell)
    if parts:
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
