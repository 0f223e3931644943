"""The clearance check: the hand, its camera and the part must pass the board and the slot's
housing on the way from the detailed view down to the seat.

The cell's scene is built once and the hand's geoms (hand, fingers, camera, part) are placed
along the straight descent, the tool point from the detailed view to where a part stands at
the success depth, in ``STEPS`` poses; MuJoCo's ``mj_geomDistance`` gives each geom's distance
to every geom of the board. A cell whose angled socket lies away from the board's edge, or
whose part's body hangs over the housing, is refused before anything is taught.
"""

from __future__ import annotations

import mujoco
import numpy as np

from skills.cell import Cell, require_simulation
from skills.errors import ConfigError
from skills.transforms import inverse, make_transform

STEPS = 40  # poses along the descent: 3 mm apart for a 100 mm one, finer than any housing
PART_MARGIN = 0.0  # [m] the part may come as near as touching: it is centred in the opening


def hand_margin(cell: Cell) -> float:
    """How near the hand and the camera may come to the board [m]: the fine insert starts up
    to ``rl.initial_error``'s largest error off the axis, and wanders within it."""
    return float(max(cell.rl.initial_error))


def check_clearance(cell: Cell, detailed_in_board: np.ndarray | None = None) -> float:
    """Check the descent from the detailed view (board frame; default: the cell's
    ``taught.detailed_view``) to the seat; return the smallest clearance found [m].

    Raises:
        ConfigError: at the line of ``taught.detailed_view`` (or ``board.slot_pose``), naming
            the body that comes too near, what it comes near, the pose and the distance.
    """
    from skills.sim.scene import build_spec  # the scene imports the cell module

    require_simulation(cell)
    if detailed_in_board is None:
        detailed_in_board = cell.taught.detailed_view.matrix()
    model = build_spec(cell).compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    carried, board = _geoms(model)
    tcp = model.site("tcp").id
    tcp_inv = inverse(_pose(data.site_xpos[tcp], data.site_xmat[tcp]))
    # each carried geom's pose in the tool-point frame
    local = {g: tcp_inv @ _pose(data.geom_xpos[g], data.geom_xmat[g]) for g in carried}
    T_board = cell.board.pose.matrix()
    start = T_board @ detailed_in_board
    stop = T_board @ cell.slot_in_board() @ cell.ee_in_slot(-cell.slot.success_depth)
    part = {g for g in carried if model.body(model.geom_bodyid[g]).name == "part"}
    margins = {g: PART_MARGIN if g in part else hand_margin(cell) for g in carried}
    worst = np.inf
    first = None  # the first pose on the way down where a geom is too near
    for k in range(STEPS + 1):
        s = k / STEPS
        T = start.copy()
        T[:3, 3] = (1 - s) * start[:3, 3] + s * stop[:3, 3]
        for g, L in local.items():
            G = T @ L
            data.geom_xpos[g] = G[:3, 3]
            data.geom_xmat[g] = G[:3, :3].ravel()
        for g, margin in margins.items():
            for b in board:
                d = mujoco.mj_geomDistance(model, data, g, b, margin + 0.05, None)
                worst = min(worst, d - margin)
                if d - margin <= 0 and first is None:
                    first = (g, b, T.copy(), d, margin)
        if first is not None:
            raise _refusal(cell, model, *first, stop)
    return float(worst)


def _refusal(cell, model, g, b, T, d, margin, stop) -> ConfigError:
    where = np.linalg.norm(T[:3, 3] - stop[:3, 3])
    if d < 0:
        near = f"{-d * 1000:.1f} mm into the board's {model.geom(b).name}"
    else:
        near = f"within {d * 1000:.1f} mm of the board's {model.geom(b).name}"
        if margin > 0:
            near += (
                f" (it needs {margin * 1000:.1f} mm: the fine insert starts up to "
                "rl.initial_error off)"
            )
    return cell.error(
        "taught.detailed_view" if cell.taught.detailed_view is not None else "board.slot_pose",
        f"leads the {_name(model, g)} {near} on the way down to the seat, "
        f"{where * 1000:.0f} mm before the part reaches the success depth, the tool point at "
        f"{[round(float(v), 4) for v in T[:3, 3]]} m (base frame, board at its nominal pose). "
        + _advice(model, g),
    )


def _advice(model: mujoco.MjModel, g: int) -> str:
    if model.body(model.geom_bodyid[g]).name == "part":
        return (
            "The part itself meets it: check board.slot_pose (the opening stands on the board, "
            "its z out of the slot) and part.body against the slot's housing"
        )
    return (
        "Move the slot nearer the board's edge, or turn the hand about the slot's axis so that "
        'it leans away from the board (docs/skill.md, "Teaching a new part")'
    )


def _name(model: mujoco.MjModel, g: int) -> str:
    """The carried geom as people call it."""
    body = model.body(model.geom_bodyid[g]).name
    label = {"hand": "hand", "camera_body": "camera", "part": "part"}.get(body, body)
    return f"{label} ({model.geom(g).name})"


def _geoms(model: mujoco.MjModel) -> tuple[list[int], list[int]]:
    """The geoms the hand carries (every body under it), and the board's."""
    hand = model.body("hand").id
    board = model.body("board").id

    def under(body: int, root: int) -> bool:
        while body > 0:
            if body == root:
                return True
            body = model.body_parentid[body]
        return False

    carried = [g for g in range(model.ngeom) if under(model.geom_bodyid[g], hand)]
    boards = [g for g in range(model.ngeom) if model.geom_bodyid[g] == board]
    return carried, boards


def _pose(pos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    """A MuJoCo position and flat rotation matrix as a 4x4 transform."""
    return make_transform(np.asarray(xmat).reshape(3, 3), pos)
