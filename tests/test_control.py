"""The compiled control maths against its references: pinocchio, ruckig, numpy."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from skills.control.chain import chain_from_pinocchio, chain_pose, chain_terms, new_terms
from skills.control.impedance import impedance_torque, limit_torque, rotation_error
from skills.control.model import ArmModel, Payload
from skills.control.trajectory import CartesianTrajectory, sample
from skills.control.wrench import (
    lowpass_gain,
    new_observer,
    observer_update,
    wrench_from_torques,
)
from skills.transforms import pose_matrix, rotvec_matrix

MODEL_ATOL = 1e-10  # [m, Nm, kg m^2] compiled terms vs pinocchio (both double precision)
TRAJ_ATOL = 1e-12  # [m, rad] compiled profile sampling vs ruckig's at_time
# [Nm] MuJoCo's joint torque sensor vs the torque balance of the joint; not exact because the
# implicit integrator revises qacc after the sensors are computed (well under the 0.05 Nm noise)
SENSOR_ATOL = 0.01


@pytest.fixture(scope="module")
def arm():
    return ArmModel(Payload(0.25, (0.01, -0.005, 0.12)), np.linspace(0.92, 1.08, 7))


@pytest.mark.parametrize("seed", range(5))
def test_chain_terms_equal_pinocchio(arm, seed):
    rng = np.random.default_rng(seed)
    lo, hi = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
    q, dq = rng.uniform(lo, hi), rng.uniform(-2.0, 2.0, 7)
    out = new_terms()
    chain_terms(chain_from_pinocchio(arm.model, arm.frame), q, dq, out)
    m, d = arm.model, arm.data
    pin.computeAllTerms(m, d, q, dq)
    pin.updateFramePlacement(m, d, arm.frame)
    J = pin.getFrameJacobian(m, d, arm.frame, pin.LOCAL_WORLD_ALIGNED)
    M = np.triu(d.M) + np.triu(d.M, 1).T
    np.testing.assert_allclose(out.T, d.oMf[arm.frame].homogeneous, atol=MODEL_ATOL)
    np.testing.assert_allclose(out.J, J, atol=MODEL_ATOL)
    np.testing.assert_allclose(out.g, pin.computeGeneralizedGravity(m, d, q), atol=MODEL_ATOL)
    np.testing.assert_allclose(out.M, M, atol=MODEL_ATOL)
    np.testing.assert_allclose(out.nle, d.nle, atol=MODEL_ATOL)


def test_chain_pose_is_the_kinematics_of_chain_terms(arm):
    rng = np.random.default_rng(7)
    chain = chain_from_pinocchio(arm.model, arm.frame)
    q = rng.uniform(arm.model.lowerPositionLimit, arm.model.upperPositionLimit)
    full, pose = new_terms(), new_terms()
    chain_terms(chain, q, np.zeros(7), full)
    chain_pose(chain, q, pose)
    np.testing.assert_array_equal(pose.T, full.T)
    np.testing.assert_array_equal(pose.J, full.J)
    assert not pose.M.any()  # the dynamics are left alone


def test_chain_refuses_a_frame_off_the_last_joint(arm):
    frame = arm.model.addFrame(pin.Frame("elbow", 4, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    with pytest.raises(ValueError, match="last joint"):
        chain_from_pinocchio(arm.model, frame)


def test_trajectory_sampling_equals_ruckig():
    start = pose_matrix((0.4, 0.0, 0.3), (3.1, 0.0, 0.0))
    goal = pose_matrix((0.46, 0.03, 0.22), (2.9, 0.15, 0.4))
    trajectory = CartesianTrajectory(start, goal, (0.2, 1.0), (1.0, 3.0), (10.0, 30.0))
    pos, vel = np.zeros(4), np.zeros(4)
    for t in np.linspace(-0.05, trajectory.duration + 0.1, 301):
        sample(trajectory.profiles, t, pos, vel)
        ref = trajectory._trajectory.at_time(min(max(t, 0.0), trajectory.duration))
        np.testing.assert_allclose(pos, ref[0], atol=TRAJ_ATOL)
        np.testing.assert_allclose(vel, ref[1], atol=TRAJ_ATOL)


def test_joint_space_profiles_sample_as_ruckig():
    from ruckig import InputParameter, Ruckig, Trajectory

    from skills.control.joint_move import _profiles

    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785])
    q1 = q0 + np.array([-0.2, 0.2, -0.3, 1.1, 1.5, 0.1, -2.4])
    v, a, j = np.full(7, 1.8), np.full(7, 7.0), np.full(7, 150.0)
    duration, profiles = _profiles(q0, q1, v, a, j)
    inp = InputParameter(7)
    inp.current_position, inp.target_position = list(q0), list(q1)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(v), list(a), list(j)
    reference = Trajectory(7)
    Ruckig(7).calculate(inp, reference)
    assert duration == reference.duration
    pos, vel = np.zeros(7), np.zeros(7)
    for t in np.linspace(0.0, duration + 0.1, 201):
        sample(profiles, t, pos, vel)
        ref = reference.at_time(min(t, duration))
        np.testing.assert_allclose(pos, ref[0], atol=1e-9)
        np.testing.assert_allclose(vel, ref[1], atol=1e-9)


@pytest.mark.parametrize("angle", [0.0, 1e-8, 0.3, 2.0, np.pi - 1e-6, np.pi])
def test_rotation_error_is_the_rotation_vector(angle):
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    R_set = rotvec_matrix([0.2, 0.1, -0.4])
    R = rotvec_matrix(axis * angle) @ R_set
    w = rotation_error(R, R_set)
    np.testing.assert_allclose(np.linalg.norm(w), angle, atol=1e-9)
    np.testing.assert_allclose(rotvec_matrix(w) @ R_set, R, atol=1e-6)


def test_impedance_and_torque_limits_match_numpy():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(6, 7))
    err, verr, ff, g = (
        rng.normal(size=6),
        rng.normal(size=6),
        rng.normal(size=6),
        rng.normal(size=7),
    )
    K, D = np.full(6, 3000.0), np.full(6, 110.0)
    tau = impedance_torque(J, err, verr, K, D, g, ff)
    np.testing.assert_allclose(tau, J.T @ (ff - K * err - D * verr) + g, atol=1e-9)
    limited = limit_torque(tau, np.zeros(7), 1000.0, 0.001, np.full(7, 0.5))
    np.testing.assert_allclose(limited, np.clip(tau, -0.5, 0.5))


def test_wrench_from_torques_inverts_the_jacobian_transpose():
    rng = np.random.default_rng(1)
    J = rng.normal(size=(6, 7))
    R = rotvec_matrix([0.4, -0.2, 1.0])
    wrench_base = rng.normal(size=6)
    wrench_ee = wrench_from_torques(J, J.T @ wrench_base, R)
    np.testing.assert_allclose(wrench_ee[:3], R.T @ wrench_base[:3], atol=1e-6)
    np.testing.assert_allclose(wrench_ee[3:], R.T @ wrench_base[3:], atol=1e-6)


def test_observer_converges_to_a_constant_external_torque():
    dt, gain = 0.001, 50.0
    state = new_observer()
    tau_ext = np.array([1.0, -2.0, 0.5, 0.0, 0.3, -0.1, 0.2])
    g = np.full(7, 3.0)
    # At rest: the sensors read gravity minus the external torque (M ddq = 0 = tau_J + ext - g).
    for _ in range(400):
        out = observer_update(
            state, gain, lowpass_gain(1000.0, dt), dt, np.zeros(7), g - tau_ext, -g
        )
    np.testing.assert_allclose(out, tau_ext, atol=1e-6)


@pytest.mark.sim
def test_joint_torque_sensor_is_the_link_side_torque(ram_robot, ram_cell):
    """MuJoCo's torque sensors read motor + damping + friction - armature * acceleration."""
    robot = ram_robot
    robot.reset_to_pose(robot.slot_pose() @ ram_cell.ee_in_slot(0.001, dx=0.001))
    robot.press(25.0, 0.005, 1.0)
    m, d = robot.model, robot.data
    adr = robot._params.torque_adr
    n_friction = int(np.count_nonzero(m.dof_frictionloss[:7]))
    contact_ticks = 0
    for _ in range(800):
        robot.advance(0.001)
        friction = np.zeros(7)
        for row in range(d.nefc):
            if d.efc_type[row] == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF:
                friction[d.efc_id[row]] += d.efc_force[row]

        balance = (
            d.qfrc_actuator[:7] + d.qfrc_passive[:7] + friction - m.dof_armature[:7] * d.qacc[:7]
        )
        np.testing.assert_allclose(d.sensordata[adr], balance, atol=SENSOR_ATOL)
        contact_ticks += d.ncon > 0
    assert n_friction == 7
    assert contact_ticks > 50
