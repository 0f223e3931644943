"""Shared fixtures: cells, their compiled models (once per session), seeded generators."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from skills.assembly import part_cells
from skills.cell import Cell, load_cell

ROOT = Path(__file__).resolve().parents[1]
CELLS = part_cells(ROOT / "cells")


def ideal(cell: Cell, friction: float = 0.0) -> Cell:
    """Return the cell without model error, sensor noise or offset (and friction scaled)."""
    u = cell.uncertainty
    model = dataclasses.replace(
        u.model,
        payload_mass_error=0.0,
        payload_com_error=0.0,
        link_mass_error=0.0,
        joint_friction_scale=friction,
    )
    wrench = dataclasses.replace(u.wrench, torque_noise=0.0, torque_offset=0.0)
    return dataclasses.replace(cell, uncertainty=dataclasses.replace(u, model=model, wrench=wrench))


@pytest.fixture(scope="session")
def ram_cell() -> Cell:
    return load_cell(ROOT / "cells" / "ram.yaml")


@pytest.fixture(scope="session")
def ssd_cell() -> Cell:
    return load_cell(ROOT / "cells" / "ssd.yaml")


@pytest.fixture(scope="session")
def ram_model(ram_cell):
    from skills.sim.scene import build_model

    return build_model(ram_cell)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture
def ram_robot(ram_cell, ram_model, rng):
    from skills.robot.mujoco import MujocoRobot

    with MujocoRobot(ram_cell, rng, model=ram_model) as robot:
        yield robot


SIM_FIXTURES = {"ram_model", "ram_robot"}  # built once per session: the guard cannot see it


def pytest_addoption(parser):
    parser.addoption(
        "--hardware", action="store_true", help="also run the tests that need a physical robot"
    )


def pytest_collection_modifyitems(config, items):
    """Mark franky-sim's tests ``sim`` too (it simulates the arm in MuJoCo); deselect the
    tests that need a physical robot unless ``--hardware`` is given."""
    for item in items:
        if item.get_closest_marker("franky") is not None:
            item.add_marker(pytest.mark.sim)
    if config.getoption("--hardware"):
        return
    kept = [item for item in items if item.get_closest_marker("hardware") is None]
    if len(kept) < len(items):
        config.hook.pytest_deselected(items=[i for i in items if i not in kept])
        items[:] = kept


@pytest.fixture(autouse=True)
def _mujoco_only_in_sim_tests(request, monkeypatch):
    """A test that builds the MuJoCo cell must be marked ``sim`` (so ``-m "not sim"`` is the
    fast suite): building one in an unmarked test fails it, naming the mark to add."""
    if request.node.get_closest_marker("sim") is not None:
        return
    built = SIM_FIXTURES & set(request.fixturenames)
    assert not built, f"{request.node.nodeid} uses {sorted(built)}: mark it sim"
    import mujoco

    def refuse(*args, **kwargs):
        raise AssertionError(f"{request.node.nodeid} builds a MuJoCo model: mark it sim")

    for name in ("MjSpec", "MjModel", "MjData"):  # every model and its data starts here
        monkeypatch.setattr(mujoco, name, refuse)
