"""The clearance check: the hand, its camera and the part pass the board and the slot's housing
on the way from the detailed view to the seat, or teach refuses the cell, saying where."""

from __future__ import annotations

import pytest

from skills.apps.teach import teach_in_simulation
from skills.cell import load_cell
from skills.errors import ConfigError
from skills.sim.clearance import check_clearance, hand_margin
from tests.test_cell import CELLS, write_cell

pytestmark = pytest.mark.sim

# The M.2 socket moved 10.5 cm in from the board's edge, its detailed view with it: the hand's
# body, leaning over the socket at 20 deg, goes into the board plate on the way down.
INBOARD = {
    "slot_pose: {xyz: [-0.125, 0.02, 0.0040]": "slot_pose: {xyz: [-0.02, 0.02, 0.0040]",
    "detailed_view: {xyz: [-0.1936, 0.02, 0.029]": "detailed_view: {xyz: [-0.0886, 0.02, 0.029]",
}


def inboard_ssd(tmp_path):
    text = (CELLS / "ssd.yaml").read_text(encoding="utf-8")
    for old, new in INBOARD.items():
        assert old in text
        text = text.replace(old, new)
    return write_cell(tmp_path, text, "ssd.yaml"), text


@pytest.mark.parametrize("name", ["ram", "ssd", "pcie"])
def test_the_shipped_cells_clear_the_board(name):
    cell = load_cell(CELLS / f"{name}.yaml")
    clearance = check_clearance(cell)
    # the nearest thing is the part in its opening: half the slot's clearance on either side
    assert 0 < clearance <= cell.slot.clearance / 2 + 1e-6


def test_a_socket_away_from_the_edge_is_refused_naming_body_pose_and_distance(tmp_path):
    path, text = inboard_ssd(tmp_path)
    cell = load_cell(path)  # the loader alone cannot know: it builds no scene
    with pytest.raises(ConfigError) as info:
        check_clearance(cell)
    message = str(info.value)
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "detailed_view:" in s)
    assert message.startswith(f"{path}:{line}: taught.detailed_view leads the hand (hand_body)")
    assert "mm into the board's board_plate" in message
    assert "tool point at [" in message and "before the part reaches the success depth" in message


def test_teach_refuses_the_cell_before_any_robot(tmp_path):
    path, _ = inboard_ssd(tmp_path)
    with pytest.raises(ConfigError, match="board_plate"):
        teach_in_simulation(load_cell(path), 0, tmp_path / "teach", force=False)
    assert not (tmp_path / "teach").exists()  # nothing written


def test_the_hand_keeps_the_fine_inserts_start_error_away(tmp_path):
    """The M.2 socket 9 cm in from the board's edge: the hand passes the plate 2.4 mm away,
    inside the 3 mm the fine insert's start error may take it, and is refused though nothing
    touches."""
    cell = load_cell(CELLS / "ssd.yaml")
    assert hand_margin(cell) == pytest.approx(0.003)
    text = (CELLS / "ssd.yaml").read_text(encoding="utf-8")
    text = text.replace(
        "slot_pose: {xyz: [-0.125, 0.02, 0.0040]", "slot_pose: {xyz: [-0.035, 0.02, 0.0040]"
    ).replace(
        "detailed_view: {xyz: [-0.1936, 0.02, 0.029]", "detailed_view: {xyz: [-0.1036, 0.02, 0.029]"
    )
    with pytest.raises(
        ConfigError,
        match=r"hand \(hand_body\) within 2\.\d mm of the board's board_plate \(it needs 3\.0 mm",
    ):
        check_clearance(load_cell(write_cell(tmp_path, text, "ssd.yaml")))
