"""The servo law both arms run, apart from either arm's sensing."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from skills.control import servo


def test_the_franka_control_process_imports_no_mujoco():
    """The real arm's processes import the law, never the simulator (a fresh interpreter):
    its control process, its backend, and the run on a Franka."""
    code = (
        "import sys\n"
        "import skills.robot.franka_loop, skills.robot.franka, skills.apps.hardware\n"
        "print('mujoco' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_the_command_slots_are_named_once_and_cover_the_state():
    """Every slot of the state's arrays has one name (a renumbered slot would collide)."""
    state = servo.new_state(*_buffers())
    for names, array in ((servo.Slot, state.command), (servo.Int, state.ints)):
        assert sorted(int(s) for s in names) == list(range(array.shape[0]))
    assert sorted(int(v) for v in servo.Vector) == list(range(state.vectors.shape[0]))


def _buffers():
    from skills.control.chain import new_terms
    from skills.control.wrench import new_observer

    return new_terms(), new_observer()


def test_a_hold_pulls_back_to_the_set_point_with_the_stiffness():
    """The law alone, on a made-up measurement: 1 mm off along x gives -K 1 mm at the tool."""
    from skills.control.chain import chain_from_pinocchio
    from skills.control.model import ArmModel

    arm = ArmModel()
    state = servo.new_state(*_buffers())
    state.terms.J[:, :6] = np.eye(6)  # the tool's twist is the first six joints' speeds
    state.terms.T[:, :] = np.eye(4)
    state.T_sp[:, :] = np.eye(4)
    state.T_sp[0, 3] = -0.001
    state.K[:] = (3000.0,) * 3 + (300.0,) * 3
    state.tau[:] = 0.0
    limits = np.full(7, 1e3)
    workspace = np.array([[-1.0] * 3, [1.0] * 3])
    law = servo.Params(
        0.001,
        limits,
        1e6,
        servo.PRESS_SPEED,
        60.0,
        workspace,
        1.0,
        np.array([[-3.0] * 7, [3.0] * 7]),
        0.1,
        chain_from_pinocchio(arm.model, arm.frame),
    )
    tau = servo.command(law, state, 0.0)
    assert tau[0] == -3.0  # N: J^T (-K x~) along x
    assert not tau[1:].any()


def test_a_far_frame_lets_the_hand_count_as_still_at_a_higher_speed_until_the_next_command():
    """The law's stillness: under STILL_SPEED by default, under a far frame's limit once set."""
    from skills.control.servo import STILL_SPEED, Slot, _track_stillness

    state = servo.new_state(*_buffers())
    state.command[Slot.STILL_SINCE] = -1.0
    state.twist[:] = 0.0
    state.twist[0] = 2.5 * STILL_SPEED  # creeping at 5 mm/s
    _track_stillness(state, 1.0)
    assert state.command[Slot.STILL_SINCE] == -1.0  # moving, by the near views' limit
    state.command[Slot.STILL_LIMIT] = 4 * STILL_SPEED
    _track_stillness(state, 1.001)
    assert state.command[Slot.STILL_SINCE] == 1.001  # still, for a frame of something far
    state.twist[3] = 0.03  # turning: blurs at any distance
    _track_stillness(state, 1.002)
    assert state.command[Slot.STILL_SINCE] == -1.0
