"""The MuJoCo scene of an assembly: the arm with its fingers, the board with every slot, the
tray with its pockets, and each part a free body standing in its pocket.

The parts are held by the fingers' friction only (:func:`skills.sim.scene._add_fingers`): no
weld, so a part can slip or turn in the hand under the press and the fine insert's moments. A
part is named ``part_<slot>``, its slot's site ``<slot>_slot``, its contact sensor with the board
``part_<slot>_board_contact``. With ``faults``, an ``empty_pocket`` fault leaves its part out.
"""

from __future__ import annotations

import mujoco
import numpy as np

from skills.assembly import Assembly
from skills.sim import scene
from skills.transforms import pose_matrix

TRAY_COLOUR = [0.35, 0.38, 0.42, 1]
IMPRATIO = 10.0  # frictional to normal constraint impedance (MuJoCo's advice for grasping)


def part_name(slot: str) -> str:
    """The body (and geom prefix) of the part that goes into ``slot``."""
    return f"part_{slot}"


def rest_pose(assembly: Assembly, slot: str, along: float = 0.0, across: float = 0.0):
    """Return the 4x4 pose (base frame) of ``slot``'s part's tool-point frame as it stands in
    its pocket, its edge on the floor, ``along`` [m] along the pocket and ``across`` [m]
    across it off the pocket's centre."""
    part = assembly.cells[slot].part
    return assembly.pocket_in_base(slot) @ pose_matrix(
        (along + part.grip.along, across, part.tcp_to_edge), (180, 0, 0)
    )


def pocket_geoms(assembly: Assembly, slot: str) -> list[tuple[str, tuple, tuple]]:
    """Return (name, half sizes, centre) of the pocket's walls, in the pocket frame [m]."""
    part = assembly.cells[slot].part
    pocket = assembly.pockets[slot]
    gap = part.thickness + pocket.clearance
    length = part.width + pocket.end_play
    wt, d = pocket.wall_thickness, pocket.depth
    return [
        ("wall_a", (length / 2 + wt, wt / 2, d / 2), (0, gap / 2 + wt / 2, d / 2)),
        ("wall_b", (length / 2 + wt, wt / 2, d / 2), (0, -gap / 2 - wt / 2, d / 2)),
        ("end_l", (wt / 2, gap / 2, d / 2), (-length / 2 - wt / 2, 0, d / 2)),
        ("end_r", (wt / 2, gap / 2, d / 2), (length / 2 + wt / 2, 0, d / 2)),
    ]


def _add_tray(spec: mujoco.MjSpec, assembly: Assembly) -> None:
    tray = assembly.spec.tray
    T = tray.pose.matrix()
    body = spec.worldbody.add_body(name="tray", pos=T[:3, 3], quat=scene._quat(T[:3, :3]))
    lx, ly, lz = tray.size
    scene._geom(
        body, "tray_plate", [lx / 2, ly / 2, lz / 2], [0, 0, -lz / 2], TRAY_COLOUR,
        collide=scene.BOARD_GROUP, affinity=scene.BOARD_AFFINITY,
    )
    for slot in assembly.slots:
        P = assembly.pockets[slot].pose.matrix()
        for name, half, centre in pocket_geoms(assembly, slot):
            pos = P[:3, :3] @ np.array(centre) + P[:3, 3]
            scene._geom(
                body, f"pocket_{slot}_{name}", list(half), pos, TRAY_COLOUR,
                collide=scene.BOARD_GROUP, affinity=scene.BOARD_AFFINITY,
                quat=scene._quat(P[:3, :3]),
            )


def build_assembly_spec(assembly: Assembly, faults: bool = False, empty=()) -> mujoco.MjSpec:
    """Return the MjSpec of an assembly (not yet compiled); ``empty``: the slots whose pocket
    holds no part."""
    cell = assembly.robot_cell
    spec = scene.build_spec(cell, faults=False, parts=False)
    spec.modelname = assembly.name
    # Friction that holds: with the single-part cells' pyramidal cone and impratio 1, a part
    # held with 40 N (64 N of friction) crept 2.3 mm through the fingers under a 13.5 N press;
    # with an elliptic cone and friction ten times as stiff as the normal it moved 0.03 mm
    # under 26.5 N (docs/simulation.md, "Held by friction").
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = IMPRATIO
    hand = spec.body("hand")
    length, height = assembly.spec.gripper.fingertip
    for label in ("left", "right"):  # the assembly's fingertips, centred where the hand's are
        pad = spec.geom(f"finger_{label}_pad")
        pad.size = [length / 2, pad.size[1], height / 2]
    slots = [(f"{slot}_", assembly.cells[slot]) for slot in assembly.slots]
    scene._add_board(spec, cell, faults, slots=slots)
    _add_tray(spec, assembly)
    for slot in assembly.slots:
        if slot in empty:
            continue
        scene._add_part(
            spec, hand, assembly.cells[slot], faults, name=part_name(slot),
            free=rest_pose(assembly, slot),
        )
    return spec


def build_assembly_model(assembly: Assembly, faults: bool = False, empty=()) -> mujoco.MjModel:
    """Compile the assembly's MuJoCo model (:func:`build_assembly_spec`)."""
    return build_assembly_spec(assembly, faults, empty).compile()
