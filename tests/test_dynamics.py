"""Dynamics and balance of the solved walk, against independent pinocchio computations."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robot_description import JOINT_NAMES
from server.balance import GRAVITY_M_S2, signed_margin, zmp_from_body_motion
from server.dynamics import floating_base_state
from server.gait_spec import default_gait
from server.solver import robot_model, solve_gait
from server.walk import SIDES


@pytest.fixture(scope="module")
def solution(params):
    return solve_gait(params, default_gait(), 50.0)


def pin_state(model, solution, i):
    """Pinocchio's free-flyer q, v, a of sample i."""
    walk = solution.walk
    _, _, _, _, _, v_local, a_local = floating_base_state(walk)
    q, v, a = pin.neutral(model), np.zeros(model.nv), np.zeros(model.nv)
    x, y, z, qw, qx, qy, qz = solution.base[i]
    q[:7] = [x, y, z, qx, qy, qz, qw]
    v[:3], v[4] = v_local[i], walk.pelvis_pitch_dot[i]
    a[:3], a[4] = a_local[i], walk.pelvis_pitch_ddot[i]
    for k, name in enumerate(JOINT_NAMES):
        joint = model.joints[model.getJointId(name)]
        q[joint.idx_q], v[joint.idx_v], a[joint.idx_v] = walk.q[i, k], walk.qd[i, k], walk.qdd[i, k]
    return q, v, a


def sample_rows(solution, step=23):
    return range(0, len(solution.walk.t), step)


def test_zmp_from_the_wrench_equals_the_zmp_formula(params, solution):
    """ZMP from the ground wrench (RNEA) equals equation (3.4.1)–(3.4.2) summed over the links,
    and the simplified ZMP equals the same sums without the angular terms.

    The formula's terms come from pinocchio's per-body kinematics: each link's CoM, its
    classical acceleration and the rate of its angular momentum about its CoM.
    """
    model = robot_model(params).pin_model
    data = model.createData()
    for i in sample_rows(solution):
        q, v, a = pin_state(model, solution, i)
        pin.forwardKinematics(model, data, q, v, a)
        masses, coms, accs, rates = [], [], [], []
        for j in range(1, model.njoints):
            inertia = model.inertias[j]
            placement = data.oMi[j]
            com = placement.act(inertia.lever)
            velocity = data.v[j]
            acceleration = data.a[j]
            omega_local = velocity.angular
            classical = acceleration.linear + np.cross(omega_local, velocity.linear)
            lever = inertia.lever
            acc_com_local = (
                classical
                + np.cross(acceleration.angular, lever)
                + np.cross(omega_local, np.cross(omega_local, lever))
            )
            i_c = inertia.inertia
            rate_local = i_c @ acceleration.angular + np.cross(omega_local, i_c @ omega_local)
            masses.append(inertia.mass)
            coms.append(com)
            accs.append(placement.rotation @ acc_com_local)
            rates.append(placement.rotation @ rate_local)
        expected = zmp_from_body_motion(
            np.array(masses), np.array([coms]), np.array([accs]), np.array([rates])
        )[0]
        np.testing.assert_allclose(solution.zmp[i], expected, atol=1e-9)
        # Without the angular terms the same formula is the thesis's simplified ZMP (5.4.1).
        linear_only = zmp_from_body_motion(
            np.array(masses), np.array([coms]), np.array([accs]), np.zeros((1, len(rates), 3))
        )[0]
        np.testing.assert_allclose(solution.zmp_simplified[i], linear_only, atol=1e-9)


def test_contact_wrenches_sum_to_the_total_ground_wrench(solution):
    """Left plus right contact wrench, moved to the origin, is the ground wrench from RNEA."""
    total_force = solution.contact_wrench["left"][:, :3] + solution.contact_wrench["right"][:, :3]
    np.testing.assert_allclose(total_force, solution.ground_force, atol=1e-9)
    moment = np.zeros_like(total_force)
    for side in SIDES:
        w = solution.contact_wrench[side]
        moment += w[:, 3:] + np.cross(solution.feet[side], w[:, :3])
    np.testing.assert_allclose(moment, solution.ground_moment, atol=1e-9)


def test_the_ground_carries_the_robots_weight(params, solution):
    """The vertical ground force averages the robot's weight, 7.146 kg · 9.81 m/s²."""
    weight = params.total_mass_kg * GRAVITY_M_S2
    assert solution.ground_force[:, 2].mean() == pytest.approx(weight, rel=1e-3)


def test_torques_are_those_the_contact_wrenches_imply(params, solution):
    """RNEA with the contact wrenches on the feet needs no wrench at the base and gives our torques."""
    model = robot_model(params).pin_model
    data = model.createData()
    foot_joint = {side: model.getJointId(f"{side}_ankle") for side in SIDES}
    for i in sample_rows(solution):
        q, v, a = pin_state(model, solution, i)
        pin.forwardKinematics(model, data, q)
        fext = [pin.Force.Zero() for _ in range(model.njoints)]
        for side in SIDES:
            w = solution.contact_wrench[side][i]
            placement = data.oMi[foot_joint[side]]
            moment_about_joint = w[3:] + np.cross(
                solution.feet[side][i] - placement.translation, w[:3]
            )
            fext[foot_joint[side]] = pin.Force(
                placement.rotation.T @ w[:3], placement.rotation.T @ moment_about_joint
            )
        tau = pin.rnea(model, data, q, v, a, fext)
        np.testing.assert_allclose(tau[:6], 0.0, atol=1e-8)
        for k, name in enumerate(JOINT_NAMES):
            idx = model.joints[model.getJointId(name)].idx_v
            assert tau[idx] == pytest.approx(solution.torque[i, k], abs=1e-8)


def test_power_is_velocity_times_torque(solution):
    """Equation (5.3.1): P = ω·τ for every joint and sample."""
    np.testing.assert_allclose(solution.power, solution.walk.qd * solution.torque)


def test_com_equals_pinocchios(params, solution):
    """The vectorised centre of mass equals pinocchio's centerOfMass."""
    model = robot_model(params).pin_model
    data = model.createData()
    for i in sample_rows(solution):
        q, _, _ = pin_state(model, solution, i)
        np.testing.assert_allclose(solution.com[i], pin.centerOfMass(model, data, q), atol=1e-12)


def test_the_body_kinematics_equal_pinocchios(params, solution):
    """Vectorised joint-frame poses, angular velocities and CoM accelerations match pinocchio."""
    rm = robot_model(params)
    model, data = rm.pin_model, rm.pin_model.createData()
    origin, velocity, acceleration, _, _, _, _ = floating_base_state(solution.walk)
    w = solution.walk
    pitch = (w.pelvis_pitch, w.pelvis_pitch_dot, w.pelvis_pitch_ddot)
    motion = rm.tree.motion(
        pitch, origin, velocity, acceleration, w.q, w.qd, w.qdd, everything=True
    )
    for i in sample_rows(solution, 61):
        q, v, a = pin_state(model, solution, i)
        pin.forwardKinematics(model, data, q, v, a)
        for j in range(1, model.njoints):
            np.testing.assert_allclose(motion.origin[j][i], data.oMi[j].translation, atol=1e-12)
            np.testing.assert_allclose(motion.rotation[j][i], data.oMi[j].rotation, atol=1e-12)
            omega_world = data.oMi[j].rotation @ data.v[j].angular
            np.testing.assert_allclose(motion.omega[j][i], omega_world, atol=1e-12)
            # The CoM's classical acceleration, from pinocchio's spatial one.
            v_j, a_j, lever = data.v[j], data.a[j], model.inertias[j].lever
            classical = a_j.linear + np.cross(v_j.angular, v_j.linear)
            acc = (
                classical
                + np.cross(a_j.angular, lever)
                + np.cross(v_j.angular, np.cross(v_j.angular, lever))
            )
            np.testing.assert_allclose(
                motion.com_acceleration[j][i], data.oMi[j].rotation @ acc, atol=1e-9
            )


def test_each_foot_pushes_and_keeps_its_cop_inside_its_contact(params, solution):
    """Every contact force pushes (fz > 0); where the ZMP is inside the polygon each foot's CoP
    lies on the part of its sole that touches the ground (the whole sole, or the heel or toe edge)."""
    sole = params.sole
    rm = robot_model(params)
    for side in SIDES:
        w = solution.contact_wrench[side]
        touching = solution.walk.contact_kind[side] != ""
        assert np.all(w[touching, 2] > 0.0)
        np.testing.assert_allclose(w[~touching], 0.0)
        inside = touching & (solution.margin > 0)
        moment_o = w[inside, 3:] + np.cross(solution.feet[side][inside], w[inside, :3])
        cop = np.stack([-moment_o[:, 1] / w[inside, 2], moment_o[:, 0] / w[inside, 2]], -1)
        kind = solution.walk.contact_kind[side][inside]
        x = solution.walk.contact_x[side][inside]
        half = np.where(kind == "flat", sole.length_m / 2, 0.0)
        assert np.all(cop[:, 0] >= x - half - 1e-9)
        assert np.all(cop[:, 0] <= x + half + 1e-9)
        assert np.all(np.abs(cop[:, 1] - rm.sole_y[side]) <= sole.width_m / 2 + 1e-9)


def test_margin_is_the_signed_distance_to_the_polygon(solution):
    """margin is positive inside the support polygon, negative outside, equal to the edge distance."""
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    points = np.array([[0.5, 0.5], [0.5, 0.9], [1.5, 0.5], [2.0, 2.0]])
    np.testing.assert_allclose(signed_margin(points, square), [0.5, 0.1, -0.5, -np.sqrt(2)])
    for i in range(0, len(solution.walk.t), 37):
        polygon = solution.support_polygon[i]
        assert signed_margin(solution.zmp[i : i + 1], polygon)[0] == pytest.approx(
            solution.margin[i]
        )
        # Counter-clockwise: positive signed area.
        x, y = polygon[:, 0], polygon[:, 1]
        assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0
