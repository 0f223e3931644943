"""An assembly: a tray of parts, a board of several slots, and the part cells they refer to.

``load_assembly("cells/assembly.yaml")`` returns a frozen :class:`Assembly`. The file holds
only what the single-part cells do not: the board the slots share, each slot's pose on it and
its part cell (``ram.yaml``), the tray with its pockets, and the gripper's settings. Each slot
then runs as a cell of its own (:attr:`Assembly.cells`): its part cell with the assembly's
board and this slot's pose on it, so every node and table made for one part works slot by
slot. What belongs to the robot rather than to a part (camera, calibration, controller,
safety, reflexes, home pose, the uncertainty model) is the first slot's part cell's; the part
cells of one assembly must agree on it (one arm, one camera), and the loader says where not.

Frames: the tray frame is its top surface's centre, z up; a pocket's frame is the centre of its
floor (where the part's insertion edge rests), z up out of the pocket, x along its length.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skills.cell import (
    Board,
    Cell,
    FreeSpace,
    Pose,
    Randomisation,
    Vec3,
    check_trajectory_limits,
    load_cell,
)
from skills.config import Source, parse, spec
from skills.errors import ConfigError
from skills.transforms import inverse, pose_matrix

# A part cell's sections that describe the robot, not the part: one arm in one assembly.
ROBOT_SECTIONS = ("camera", "calibration", "controller", "safety", "franka", "home_q")


@dataclass(frozen=True)
class AssemblyBoard:
    """The board all slots are on: a textured plate, as a part cell's board without its slot."""

    size: Vec3 = spec("plate length, width, thickness", "m")
    pose: Pose | None = spec(
        "board top-surface centre in the robot base frame; the simulator requires it",
        default=None,
    )
    texture: str | None = spec(
        "PNG image of the board surface, relative to the assembly file; the simulator requires it",
        default=None,
    )
    randomisation: Randomisation = spec(
        "board pose randomisation ranges (simulation)", default=Randomisation()
    )


@dataclass(frozen=True)
class SlotEntry:
    """One slot of the board, the part cell that says what goes in it, and where that part
    waits."""

    name: str = spec("the slot's name (letters, digits, _), used by trees and results")
    cell: str = spec("the part cell file, relative to the assembly file (e.g. ram.yaml)")
    pose: Pose = spec("slot frame in the board frame (z out of the slot, x along it)")
    pocket: str = spec("the tray pocket its part is picked from")


@dataclass(frozen=True)
class Pocket:
    """A pocket of the tray: a part stands in it on its insertion edge, held upright by walls."""

    name: str = spec("the pocket's name")
    cell: str = spec("the part cell of the part it holds, relative to the assembly file")
    pose: Pose = spec("pocket floor centre in the tray frame (z up, x along the pocket)")
    end_play: float = spec("pocket length minus part width (total)", "m", gt=0, le=0.01)
    clearance: float = spec("pocket gap minus part thickness (total)", "m", gt=0, le=0.005)
    depth: float = spec("floor to the walls' top", "m", gt=0, le=0.05)
    wall_thickness: float = spec("thickness of each wall", "m", default=0.003, gt=0, le=0.02)


@dataclass(frozen=True)
class Tray:
    """The tray of parts: fixed in the cell (it is not randomised, nothing looks for it)."""

    pose: Pose = spec("tray top-surface centre in the robot base frame")
    size: Vec3 = spec("tray plate length, width, thickness", "m")
    pockets: tuple[Pocket, ...] = spec("the pockets, each holding one part")


@dataclass(frozen=True)
class GripperSettings:
    """How the Franka Hand picks (docs/specs.md: the hand's stroke 0.08 m, speed 0.05 m/s a
    finger, grasp force 70 N continuous), and the fingertips it picks with."""

    force: float = spec("grasp force, finger on part", "N", default=70.0, gt=0, le=70)
    speed: float = spec("closing and opening speed of the width", "m/s", default=0.05, gt=0, le=0.1)
    open_width: float = spec(
        "width the fingers open to above a pocket, and to let go", "m", default=0.02, gt=0, le=0.08
    )
    approach: float = spec(
        "height above the pick pose the hand descends from, along the tool axis",
        "m",
        default=0.05,
        gt=0,
        le=0.3,
    )
    fingertip: tuple[float, float] = spec(
        "the fingertips' pads: length along the part's edge, height along the tool axis "
        "(the Franka Hand's fingertips are exchangeable; its own are 17 x 17 mm)",
        "m",
        default=(0.017, 0.017),
    )
    release_back_off: float = spec(
        "distance the hand backs off along the tool axis after letting go",
        "m",
        default=0.03,
        gt=0,
        le=0.3,
    )


@dataclass(frozen=True)
class AssemblyFile:
    """The assembly file as written (``docs/cell-reference.md``)."""

    name: str = spec("short name of the assembly")
    description: str = spec("one line for people")
    board: AssemblyBoard = spec("the board carrying the slots")
    slots: tuple[SlotEntry, ...] = spec("the slots, in the order a tree fills them")
    tray: Tray = spec("the tray the parts are picked from")
    gripper: GripperSettings = spec("grasp settings", default=GripperSettings())
    free_space: FreeSpace | None = spec(
        "limits of the free-space moves while a part is held in the fingers (default: the "
        "part cells' controller limits, not their free_space: a part held by friction only "
        "creeps along the fingers in simulation as the hand moves fast, docs/cells.md)",
        default=None,
    )


@dataclass(frozen=True)
class Assembly:
    """A loaded assembly: the file, and each slot as a cell of its own."""

    spec: AssemblyFile
    path: str
    cells: dict[str, Cell]  # slot name -> its part cell on this board, at this slot
    pockets: dict[str, Pocket]  # slot name -> the pocket its part is picked from
    source: Source | None = field(default=None, compare=False, repr=False)

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def slots(self) -> tuple[str, ...]:
        """The slot names, in the file's order."""
        return tuple(s.name for s in self.spec.slots)

    @property
    def directory(self) -> Path:
        return Path(self.path).parent

    @property
    def robot_cell(self) -> Cell:
        """The cell whose robot sections (camera, controller, ...) the whole assembly uses."""
        return self.cells[self.slots[0]]

    def pocket_in_base(self, slot: str) -> np.ndarray:
        """Return the 4x4 frame of ``slot``'s pocket floor in the base frame."""
        return self.spec.tray.pose.matrix() @ self.pockets[slot].pose.matrix()

    def pick_pose(self, slot: str) -> np.ndarray:
        """Return the nominal EE pose grasping ``slot``'s part in its pocket (base frame): the
        tool point ``part.tcp_to_edge`` above the floor (and ``part.grip.along`` along the
        pocket from its centre), the tool axis down into the pocket."""
        part = self.cells[slot].part
        return self.pocket_in_base(slot) @ pose_matrix(
            (part.grip.along, 0.0, part.tcp_to_edge), (180, 0, 0)
        )

    def error(self, key: str, message: str) -> ConfigError:
        if self.source is not None:
            return self.source.error(key, message)
        return ConfigError(f"{self.path}: {key} {message}")


def is_assembly(path: str | Path) -> bool:
    """Return whether a YAML file is an assembly (it has ``slots:`` and ``tray:``) rather than
    a part cell; reads only the top-level keys."""
    import yaml

    from skills.config import read_input

    try:
        doc = yaml.safe_load(read_input(Path(path)))
    except (ConfigError, yaml.YAMLError, UnicodeDecodeError):
        return False
    return isinstance(doc, dict) and "slots" in doc and "tray" in doc


def part_cells(folder: str | Path) -> list[Path]:
    """Return the part cell files of a folder of cells (its YAML files that are no
    assembly), sorted."""
    return [p for p in sorted(Path(folder).glob("*.yaml")) if not is_assembly(p)]


def _slot_cell(part_cell: Cell, entry: SlotEntry, board: AssemblyBoard, folder: Path) -> Cell:
    """The part cell at this slot of the assembly's board (its taught views: from teach data)."""
    texture = str((folder / board.texture).resolve()) if board.texture else None
    new_board = Board(
        size=board.size,
        pose=board.pose,
        slot_pose=entry.pose,
        texture=texture,
        randomisation=board.randomisation,
    )
    # The part cell's views, where it gives them, go with the slot: the same views of the slot
    # (and the arm in the same turns) as the part was taught and trained with. Without them,
    # teaching derives the views from the seat (skills.teach_views).
    moved = {}
    to_slot = entry.pose.matrix() @ inverse(part_cell.board.slot_pose.matrix())
    for name in ("global_view", "detailed_view"):
        view = getattr(part_cell.taught, name)
        if view is not None:
            moved[name] = pose_record_of(to_slot @ view.matrix())
        else:
            moved[name] = None
    taught = dataclasses.replace(part_cell.taught, **moved)
    return dataclasses.replace(part_cell, board=new_board, taught=taught)


def pose_record_of(T: np.ndarray) -> Pose:
    """The :class:`Pose` of a 4x4 transform (xyz [m], fixed-axis roll, pitch, yaw [deg])."""
    from skills.transforms import pose_record

    record = pose_record(T)
    return Pose(tuple(record["xyz"]), tuple(record["rpy_deg"]))


def load_assembly(path: str | Path) -> Assembly:
    """Load and validate an assembly file and the part cells it refers to.

    Raises:
        ConfigError: naming file, line and key: a bad value, a part cell that does not exist
            or does not load, a slot whose pocket holds another part, a pocket too small for
            its part, part cells that disagree on the robot, two slots on one pocket.
    """
    path = Path(path)
    spec_, src = parse(path, AssemblyFile)
    folder = path.parent
    if spec_.board.texture is not None:
        from skills.cell import _check_asset

        _check_asset(folder, spec_.board.texture, "board.texture", src)
    length, height = spec_.gripper.fingertip
    if not (0.005 <= length <= 0.15 and 0.005 <= height <= 0.05):
        raise src.error(
            "gripper.fingertip",
            f"must be [length, height] within [0.005, 0.15] x [0.005, 0.05] m, got "
            f"[{length:g}, {height:g}]",
        )
    names = [s.name for s in spec_.slots]
    for i, s in enumerate(spec_.slots):
        if not s.name.replace("_", "").isalnum():
            raise src.error(f"slots[{i}].name", f"must be letters, digits and _, got {s.name!r}")
        if names.index(s.name) != i:
            raise src.error(f"slots[{i}].name", f"'{s.name}' names two slots")
    pockets = {p.name: p for p in spec_.tray.pockets}
    if len(pockets) != len(spec_.tray.pockets):
        seen = set()
        for i, p in enumerate(spec_.tray.pockets):
            if p.name in seen:
                raise src.error(f"tray.pockets[{i}].name", f"'{p.name}' names two pockets")
            seen.add(p.name)
    loaded: dict[str, Cell] = {}

    def part_cell(file: str, key: str) -> Cell:
        target = folder / file
        if Path(file).is_absolute() or not target.is_file():
            raise src.error(key, f"names a part cell that does not exist: {target}")
        resolved = str(target.resolve())
        if resolved not in loaded:
            try:
                loaded[resolved] = load_cell(target)
            except ConfigError as exc:
                raise src.error(key, f"names a part cell that does not load: {exc}") from None
        return loaded[resolved]

    cells: dict[str, Cell] = {}
    slot_pockets: dict[str, Pocket] = {}
    used: dict[str, str] = {}
    first: Cell | None = None
    for i, entry in enumerate(spec_.slots):
        key = f"slots[{i}]"
        cell = part_cell(entry.cell, f"{key}.cell")
        if entry.pocket not in pockets:
            raise src.error(
                f"{key}.pocket",
                f"names no pocket of the tray: '{entry.pocket}'; pockets: {', '.join(pockets)}",
            )
        if entry.pocket in used:
            raise src.error(
                f"{key}.pocket",
                f"'{entry.pocket}' is already the pocket of slot {used[entry.pocket]}",
            )
        used[entry.pocket] = entry.name
        pocket = pockets[entry.pocket]
        j = spec_.tray.pockets.index(pocket)
        held = part_cell(pocket.cell, f"tray.pockets[{j}].cell")
        if held.part != cell.part:
            raise src.error(
                f"{key}.pocket",
                f"pocket '{pocket.name}' holds {held.part.name} ({pocket.cell}), but slot "
                f"{entry.name} takes {cell.part.name} ({entry.cell}): the part does not fit "
                "its slot",
            )
        if first is None:
            first = cell
        else:
            for section in ROBOT_SECTIONS:
                if getattr(cell, section) != getattr(first, section):
                    raise src.error(
                        f"{key}.cell",
                        f"{entry.cell} gives another '{section}' than {spec_.slots[0].cell}; "
                        "one arm, one camera: the part cells of an assembly must agree on it",
                    )
        slot_cell = _slot_cell(cell, entry, spec_.board, folder)
        controller = dataclasses.replace(slot_cell.controller, free_space=spec_.free_space)
        cells[entry.name] = dataclasses.replace(slot_cell, controller=controller)
        slot_pockets[entry.name] = pocket
    if spec_.free_space is not None:
        check_trajectory_limits(spec_.free_space, "free_space", src)
        top, speed = spec_.free_space.max_velocity[0], first.safety.max_speed
        if top >= speed:
            raise src.error(
                "free_space.max_velocity",
                f"must be under the part cells' safety.max_speed ({speed} m/s), or every fast "
                f"move stops, got {top}",
            )
    return Assembly(spec_, str(path), cells, slot_pockets, src)
