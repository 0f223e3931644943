"""The part's outline (tab, notches, body, grip, centre of mass, chamfer), the slot's end lead-in
and the contact thresholds derived from the part: the schema's forms and errors, the boxes,
the mass properties, and the scene built from them."""

from __future__ import annotations

import numpy as np
import pytest

from skills import outline
from skills.cell import FORCE_SHARE, MOMENT_LEVER_SHARE, contact_thresholds, load_cell
from skills.robot.franka import part_load
from tests.test_cell import CELLS, RAM_TEXT, add_line, drop_key, expect_error, set_value, write_cell

PCIE = CELLS / "pcie.yaml"
NOTCHES = "notches: [{offset: 0.0043, width: 0.002, depth: 0.004}]"


def without_short_notch(text: str = RAM_TEXT) -> str:
    for key in ("part.notch_offset", "part.notch_width", "part.notch_depth"):
        text, _ = drop_key(key, text)
    return text


# --------------------------------------------------------------------------- thresholds


def test_the_thresholds_follow_the_press_and_the_edge():
    """The paper's 4 N and 0.4 Nm are what the formula gives for its part, a 133 mm DIMM
    pressed at 25 N; a 22 mm M.2 card gets a sixth of the moment."""
    ram, ssd = load_cell(CELLS / "ram.yaml"), load_cell(CELLS / "ssd.yaml")
    assert ram.contact.force_threshold == pytest.approx(4.0)
    assert ram.contact.moment_threshold == pytest.approx(0.4, abs=0.02)
    assert ssd.contact.moment_threshold == pytest.approx(25.0 * 0.022 / 8, abs=1e-4)
    force, moment = contact_thresholds(ram.part, ram.press)
    assert force == pytest.approx(FORCE_SHARE * ram.press.force)
    assert moment == pytest.approx(
        ram.press.force * MOMENT_LEVER_SHARE * ram.part.width / 2, abs=1e-4
    )


def test_a_threshold_in_the_cell_overrides_only_itself(tmp_path):
    text = RAM_TEXT + "\ncontact:\n  moment_threshold: 0.15\n"
    cell = load_cell(write_cell(tmp_path, text))
    assert cell.contact.moment_threshold == 0.15
    assert cell.contact.force_threshold == pytest.approx(4.0)  # derived still


def test_a_bad_threshold_names_its_key(tmp_path):
    text = RAM_TEXT + "\ncontact:\n  force_threshold: -1\n"
    line = text.splitlines().index("  force_threshold: -1") + 1
    expect_error(write_cell(tmp_path, text), line, "contact.force_threshold must be > 0 N")


# --------------------------------------------------------------------------- the schema


def test_the_old_and_the_new_forms_give_the_same_part(tmp_path):
    old = load_cell(CELLS / "ram.yaml")
    text, _ = add_line("part.mass", NOTCHES, without_short_notch())
    text, _ = drop_key("part.tcp_to_edge", text)
    text, _ = add_line("part.mass", "grip: {along: 0.0, below_top: 0.00975}", text)
    new = load_cell(write_cell(tmp_path, text))
    assert new.part.notches == old.part.notches
    assert new.part.tcp_to_edge == pytest.approx(old.part.tcp_to_edge)
    assert new.seated_in_board() == pytest.approx(old.seated_in_board())


def test_both_notch_forms_are_refused_at_the_short_one(tmp_path):
    text, line = add_line("part.mass", NOTCHES)
    path = write_cell(tmp_path, text)
    expect_error(path, line_of_key(text, "notch_offset"), "part.notch_offset and part.notches")


def line_of_key(text: str, key: str) -> int:
    return next(i for i, s in enumerate(text.splitlines(), 1) if s.strip().startswith(key + ":"))


def test_a_missing_notch_key_names_the_new_form(tmp_path):
    text, line = drop_key("part.notch_depth")
    expect_error(
        write_cell(tmp_path, text),
        line,
        "part is missing the required key 'notch_depth'",
        "part.notches: [{offset, width, depth}]",
    )


def test_three_notches_are_refused(tmp_path):
    three = (
        "notches: ["
        + ", ".join(f"{{offset: {x}, width: 0.002, depth: 0.004}}" for x in (-0.03, 0.0043, 0.03))
        + "]"
    )
    text, line = add_line("part.mass", three, without_short_notch())
    expect_error(
        write_cell(tmp_path, text), line, "part.notches has 3 notches; a part has one or 2"
    )


def test_overlapping_notches_are_refused(tmp_path):
    two = (
        "notches: [{offset: 0.0043, width: 0.002, depth: 0.004}, "
        "{offset: 0.005, width: 0.002, depth: 0.004}]"
    )
    text, line = add_line("part.mass", two, without_short_notch())
    expect_error(write_cell(tmp_path, text), line, "part.notches has notches that overlap")


def test_a_key_that_misses_every_notch_is_refused(tmp_path):
    text, line = set_value("slot.key_offset", "-0.0043")
    expect_error(write_cell(tmp_path, text), line, "slot.key_offset must put the key inside one of")


def test_a_key_as_tall_as_the_slot_is_deep_loads(tmp_path):
    text, _ = set_value("slot.key_height", "0.0060")
    text, _ = set_value("part.notch_depth", "0.0060", text)
    cell = load_cell(write_cell(tmp_path, text))
    assert cell.slot.key_height == cell.slot.depth


def test_tcp_to_edge_and_grip_together_are_refused(tmp_path):
    text, _ = add_line("part.mass", "grip: {below_top: 0.01}")
    expect_error(write_cell(tmp_path, text), line_of_key(text, "tcp_to_edge"), "and part.grip both")


def test_a_grip_off_the_part_is_refused(tmp_path):
    text, _ = drop_key("part.tcp_to_edge")
    text, line = add_line("part.mass", "grip: {along: 0.07, below_top: 0.00975}", text)
    expect_error(
        write_cell(tmp_path, text), line, "part.grip.along puts the tool point off the part"
    )


def test_a_grip_below_the_part_is_refused(tmp_path):
    text, _ = drop_key("part.tcp_to_edge")
    text, line = add_line("part.mass", "grip: {below_top: 0.05}", text)
    expect_error(write_cell(tmp_path, text), line, "part.grip.below_top must be less than")


def test_a_chamfer_thicker_than_half_the_card_is_refused(tmp_path):
    text, line = set_value("part.chamfer", "0.001")
    expect_error(write_cell(tmp_path, text), line, "part.chamfer must be <= half of part.thickness")


def test_an_end_lead_in_as_thick_as_the_wall_is_refused(tmp_path):
    text, line = set_value("slot.end_lead_in", "0.002")
    expect_error(write_cell(tmp_path, text), line, "slot.end_lead_in must be < slot.wall_thickness")


def test_tcp_to_edge_past_the_body_is_refused(tmp_path):
    text = PCIE.read_text(encoding="utf-8").replace(
        "grip: {along: 0.0, below_top: 0.0085}", "tcp_to_edge: 0.12"
    )
    path = write_cell(tmp_path, text, "pcie.yaml")
    expect_error(path, line_of_key(text, "tcp_to_edge"), "part.height + part.body.height (0.11115)")


# --------------------------------------------------------------------------- the outline


def test_the_outline_cuts_the_notches_out_of_the_edge():
    cell = load_cell(CELLS / "ram.yaml")
    pieces = outline.pieces(cell.part)
    edge = [p for p in pieces if p.at_edge]
    assert len(edge) == 2  # either side of the one notch
    notch = cell.part.notches[0]
    gap = edge[1].centre[0] - edge[1].half[0] - (edge[0].centre[0] + edge[0].half[0])
    assert gap == pytest.approx(notch.width)
    volume = sum(p.volume for p in pieces)
    full = cell.part.width * cell.part.height * cell.part.thickness
    assert volume == pytest.approx(full - notch.width * notch.depth * cell.part.thickness)


def test_two_notches_of_two_depths():
    cell = load_cell(CELLS / "ssd.yaml")
    import dataclasses

    from skills.cell import Notch

    part = dataclasses.replace(
        cell.part, notches=(Notch(-0.006125, 0.0012, 0.0035), Notch(0.006, 0.0012, 0.002))
    )
    pieces = outline.pieces(part)
    edge = [p for p in pieces if p.at_edge]
    assert len(edge) == 3
    shallow = [p for p in pieces if not p.at_edge and p.name.startswith("column")]
    assert len(shallow) == 1  # the part of the tab above the shallower notch
    assert shallow[0].centre[2] + shallow[0].half[2] == pytest.approx(-0.002)


def test_the_mass_properties_of_a_card_with_a_body():
    cell = load_cell(PCIE)
    part = cell.part
    com = outline.centre_of_mass_ee(part)
    assert com == pytest.approx([0.060, 0.0, part.tcp_to_edge - 0.060])
    inertia = outline.inertia_ee(part)
    assert np.allclose(inertia, inertia.T) and np.all(np.linalg.eigvalsh(inertia) > 0)
    # a 312 x 111 mm plate of 0.9 kg: about 0.9 (0.312^2 + 0.1^2) / 12 about its normal (EE y)
    assert inertia[1, 1] == pytest.approx(0.9 * (0.312**2 + 0.103**2) / 12, rel=0.15)


def test_the_franka_load_is_the_outline_turned_into_the_flange():
    cell = load_cell(PCIE)
    mass, com, inertia = part_load(cell)
    assert mass == cell.part.mass
    ee = outline.centre_of_mass_ee(cell.part)
    # the flange's z is the EE's, 0.1034 m behind the tool point; x and y turned by 45 deg
    assert com[2] == pytest.approx(ee[2] + 0.1034)
    assert np.hypot(com[0], com[1]) == pytest.approx(np.hypot(ee[0], ee[1]))
    load = np.array(inertia).reshape(3, 3)
    expected = np.linalg.eigvalsh(outline.inertia_ee(cell.part))
    assert np.linalg.eigvalsh(load) == pytest.approx(expected)


@pytest.mark.sim
def test_the_scene_carries_the_outline_and_its_mass():
    from skills.sim.scene import build_model

    cell = load_cell(PCIE)
    model = build_model(cell)
    body = model.body("part")
    assert model.body_mass[body.id] == pytest.approx(cell.part.mass)
    from skills.control import fr3

    assert model.body_ipos[body.id] == pytest.approx(
        outline.centre_of_mass_ee(cell.part) + [0, 0, fr3.TCP_OFFSET]
    )
    assert "part_body" in [model.geom(i).name for i in range(model.ngeom)]
    # the edge's site is where the cell says the edge is
    site = model.site("part_edge").pos
    assert site == pytest.approx([0.0, 0.0, fr3.TCP_OFFSET + cell.part.tcp_to_edge])
