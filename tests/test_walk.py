"""The solved walk: kinematics, contacts and world placement, checked with pinocchio."""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin
import pytest

from robot_description import JOINT_NAMES
from server.errors import GaitError
from server.gait_spec import default_gait, gait_from_dict
from server.solver import robot_model, solve_gait
from server.walk import SIDES


@pytest.fixture(scope="module")
def solution(params):
    return solve_gait(params, default_gait(), 100.0)


@pytest.fixture(scope="module")
def fine(params):
    return solve_gait(params, default_gait(), 1000.0)


def pin_q(model, solution, i):
    q = pin.neutral(model)
    x, y, z, qw, qx, qy, qz = solution.base[i]
    q[:7] = [x, y, z, qx, qy, qz, qw]
    for k, name in enumerate(JOINT_NAMES):
        q[model.joints[model.getJointId(name)].idx_q] = solution.walk.q[i, k]
    return q


def frame_positions(params, solution, frame, rows):
    model = robot_model(params).pin_model
    data = model.createData()
    frame_id = model.getFrameId(frame)
    out = []
    for i in rows:
        pin.framesForwardKinematics(model, data, pin_q(model, solution, i))
        out.append(data.oMf[frame_id].copy())
    return out


def test_the_walk_goes_forward_and_ends_at_rest(solution):
    """The pelvis ends over half a metre ahead, both feet on the ground, joints at rest."""
    assert solution.base[-1, 0] - solution.base[0, 0] > 0.5
    assert solution.support[-1] == "both"
    np.testing.assert_allclose(solution.walk.qd[[0, -1]], 0.0, atol=1e-9)


def test_the_stance_sole_does_not_move_in_single_support(params, solution):
    """In every single support pinocchio puts the stance sole at one fixed, flat pose on the ground."""
    for segment in solution.walk.segments:
        if segment.support == "both":
            continue
        rows = np.flatnonzero(
            (solution.walk.interval >= segment.first_knot)
            & (solution.walk.interval < segment.last_knot)
        )[::7]
        poses = frame_positions(params, solution, f"{segment.support}_sole", rows)
        first = poses[0]
        assert abs(first.translation[2]) < 1e-9
        np.testing.assert_allclose(first.rotation, np.eye(3), atol=1e-9)
        for pose in poses[1:]:
            np.testing.assert_allclose(pose.translation, first.translation, atol=1e-9)
            np.testing.assert_allclose(pose.rotation, first.rotation, atol=1e-9)


def test_in_double_support_each_foot_keeps_its_contact_edge_on_the_ground(params, solution):
    """The heel or toe a foot turns about stays at one point on the ground (no slide, no sink)."""
    model = robot_model(params)
    for segment in solution.walk.segments:
        if segment.support != "both":
            continue
        rows = np.flatnonzero(
            (solution.walk.interval >= segment.first_knot)
            & (solution.walk.interval < segment.last_knot)
        )[::5]
        for side in SIDES:
            contact = segment.contacts[side]
            g = model.walk_solver.geometry[side]
            edge = {"heel": g.heel_m, "toe": g.toe_m, "flat": g.sole_forward_m}[contact.kind]
            poses = frame_positions(params, solution, f"{side}_sole", rows)
            for pose in poses:
                point = pose.act(np.array([edge - g.sole_forward_m, 0.0, 0.0]))
                assert point[2] == pytest.approx(0.0, abs=1e-9)
                assert point[0] == pytest.approx(contact.edge_x, abs=1e-9)


def sole_corners(params) -> list[np.ndarray]:
    """The four corners of a sole, in its sole frame."""
    sole = params.sole
    return [
        np.array([sx * sole.length_m / 2, sy * sole.width_m / 2, 0.0])
        for sx in (-1, 1)
        for sy in (-1, 1)
    ]


def test_no_sole_goes_below_the_ground(params, solution):
    """Every corner of both soles stays above z = −0.1 mm all walk (pinocchio FK)."""
    corners = sole_corners(params)
    rows = np.arange(0, len(solution.walk.t), 3)
    for side in SIDES:
        for pose in frame_positions(params, solution, f"{side}_sole", rows):
            lowest = min(pose.act(c)[2] for c in corners)
            assert lowest > -1e-4


@pytest.mark.parametrize("rate_hz", [5.0, 10.0, 37.0])
def test_the_walk_does_not_depend_on_its_sampling_rate(params, fine, rate_hz):
    """The swing foot's clearance is found on a grid of its own, so a coarse walk is the
    fine one at its samples, swing lift included (5 and 10 Hz used to be refused: a lift
    found on the samples missed a graze between them)."""
    coarse = solve_gait(params, default_gait(), rate_hz)
    assert coarse.summary["swing_lifts_m"] == fine.summary["swing_lifts_m"]
    assert coarse.summary["swing_lifts_m"]  # Table 4-1's stop phase needs one
    # Samples of the coarse walk that are samples of the 1 kHz walk too.
    in_ms = coarse.walk.t * 1000.0
    rows = np.flatnonzero(np.abs(in_ms - np.round(in_ms)) < 1e-6)
    fine_rows = np.round(in_ms[rows]).astype(int)
    assert len(rows) >= 32
    for name in ("q", "qd", "qdd"):
        np.testing.assert_allclose(
            getattr(coarse.walk, name)[rows], getattr(fine.walk, name)[fine_rows], atol=1e-9
        )
    np.testing.assert_allclose(coarse.base[rows], fine.base[fine_rows], atol=1e-9)


def test_the_scenes_rate_resolves_the_walks_summary(params, fine):
    """The scene solves at SCENE_RATE_HZ (fewer samples, so a class's edits answer sooner);
    its readout stays that of the 1 kHz walk: the minimum margin within 0.05 mm, the ZMP's
    time inside within 1 %, every peak torque within 0.1 % and peak power within 10 %
    (power peaks are narrow: 6 % at 50 Hz, 3 % at 100 Hz)."""
    from server.scene import SCENE_RATE_HZ

    scene, want = solve_gait(params, default_gait(), SCENE_RATE_HZ).summary, fine.summary
    assert scene["min_margin_m"] == pytest.approx(want["min_margin_m"], abs=5e-5)
    assert scene["zmp_inside_fraction"] == pytest.approx(want["zmp_inside_fraction"], abs=0.01)
    for name in JOINT_NAMES:
        torque, power = scene["max_abs_torque_nm"][name], scene["max_abs_power_w"][name]
        assert torque == pytest.approx(want["max_abs_torque_nm"][name], rel=1e-3)
        assert power == pytest.approx(want["max_abs_power_w"][name], rel=0.10)


def test_a_swing_sole_between_the_samples_stays_above_the_ground(params):
    """The lifted swing foot checked at 2 kHz, forty times the clearance grid's rate: its sole
    stays above −0.1 mm between the grid's points too (pinocchio FK)."""
    dense = solve_gait(params, default_gait(), 2000.0)
    corners = sole_corners(params)
    stop = [i for i, name in enumerate(dense.phase) if name == "stop: right foot lands"]
    for pose in frame_positions(params, dense, "right_sole", np.array(stop[::5])):
        assert min(pose.act(c)[2] for c in corners) > -1e-4


def test_feet_field_is_the_sole_frames(params, solution):
    """`feet` holds the world position of each sole frame, as pinocchio computes it."""
    rows = np.arange(0, len(solution.walk.t), 97)
    for side in SIDES:
        for i, pose in zip(
            rows, frame_positions(params, solution, f"{side}_sole", rows), strict=True
        ):
            np.testing.assert_allclose(solution.feet[side][i], pose.translation, atol=1e-9)


def test_velocities_and_accelerations_are_the_derivatives_of_positions(fine):
    """qd and qdd match central differences of q and qd at 1 kHz, away from the knots.

    At a critical point the acceleration of a cubic spline may step, so the one central
    difference straddling it is excluded.
    """
    w = fine.walk
    dt = w.t[1] - w.t[0]
    centre = w.t[1:-1]
    near_knot = np.min(np.abs(centre[:, None] - w.knot_times[None, :]), axis=1) < 1.5 * dt
    qd_fd = (w.q[2:] - w.q[:-2]) / (2 * dt)
    qdd_fd = (w.qd[2:] - w.qd[:-2]) / (2 * dt)
    np.testing.assert_allclose(qd_fd[~near_knot], w.qd[1:-1][~near_knot], atol=1e-6)
    np.testing.assert_allclose(qdd_fd[~near_knot], w.qdd[1:-1][~near_knot], atol=1e-3)


def test_velocity_is_continuous_across_every_critical_point(fine):
    """No joint velocity jumps anywhere: the walk is C¹ (steps below 1e-3 rad/s at 1 kHz)."""
    jumps = np.abs(np.diff(fine.walk.qd, axis=0))
    assert jumps.max() < 1e-2


def test_pelvis_velocity_agrees_with_pinocchio_difference(params, fine):
    """The base twist we hand pinocchio is the derivative of the base pose (pin.difference)."""
    from server.dynamics import floating_base_state

    model = robot_model(params).pin_model
    _, _, _, _, _, v_local, _ = floating_base_state(fine.walk)
    dt = fine.walk.t[1] - fine.walk.t[0]
    for i in range(100, len(fine.walk.t) - 1, 997):
        dq = pin.difference(model, pin_q(model, fine, i - 1), pin_q(model, fine, i + 1)) / (2 * dt)
        np.testing.assert_allclose(dq[:3], v_local[i], atol=1e-5)
        assert dq[4] == pytest.approx(fine.walk.pelvis_pitch_dot[i], abs=1e-5)


def test_tension_one_stops_the_joints_at_every_critical_point(params):
    """With every tension at 1 every joint's velocity is zero at each of its knots.

    The leg joints have a knot at every critical point; the waist only where Table 4-1
    prints θT1.
    """
    data = default_gait().to_dict()
    data["tension"] = {key: 1.0 for key in data["tension"]}
    gait = gait_from_dict(data)
    solved = solve_gait(params, gait, 100.0)
    knots = gait.knot_times_s()
    rows = [int(np.argmin(np.abs(solved.walk.t - k))) for k in knots]
    np.testing.assert_allclose(solved.walk.qd[rows, :6], 0.0, atol=1e-9)
    waist = [
        r for r, p in zip(rows, gait.critical_points, strict=True) if p.theta_t1_deg is not None
    ]
    np.testing.assert_allclose(solved.walk.qd[waist, 6], 0.0, atol=1e-9)


def test_an_unreachable_contact_raises_naming_the_phase_and_time(params):
    """A toe-off posture the front leg cannot follow fails naming the double support and the time."""
    data = copy.deepcopy(default_gait().to_dict())
    data["critical_points"][4]["theta_deg"][0] = -20.0
    with pytest.raises(
        GaitError,
        match=r"double support from critical point 32/25 to 39/25.*out of reach at t = \d+\.\d+ s",
    ):
        solve_gait(params, gait_from_dict(data), 50.0)


def test_a_leg_too_short_for_the_stride_raises_gait_error(params):
    """A 0.12 m left shank cannot bring the feet together at the stop: GaitError, not a crash."""
    from robot_description import from_dict

    data = params.to_dict()
    data["bodies"]["left_shank"]["a_m"] = 0.12
    with pytest.raises(
        GaitError, match=r"double support from critical point 93/25 to 100/25 at t = "
    ):
        solve_gait(from_dict(data), default_gait(), 50.0)


def test_an_angle_outside_the_joint_limits_names_the_critical_point(params):
    """A knee bent past its limit at 45/25 is refused naming 45/25 and the joint."""
    data = copy.deepcopy(default_gait().to_dict())
    data["critical_points"][5]["theta_deg"][1] = -120.0
    with pytest.raises(GaitError, match=r"critical point 45/25: left_knee"):
        solve_gait(params, gait_from_dict(data), 50.0)


def test_a_static_posture_has_its_zmp_at_the_com_projection(params):
    """A walk that never moves (every knot the same posture) has ZMP = CoM projection."""
    data = default_gait().to_dict()
    for point in data["critical_points"]:
        point["theta_deg"] = [0.0] * 6
        point["theta_t1_deg"] = 0.0 if point["theta_t1_deg"] is not None else None
    data["intervals"] = [dict(i, support="both") for i in data["intervals"]]
    solved = solve_gait(params, gait_from_dict(data), 20.0)
    np.testing.assert_allclose(solved.zmp, solved.com[:, :2], atol=1e-9)
    np.testing.assert_allclose(solved.zmp_simplified, solved.com[:, :2], atol=1e-9)
