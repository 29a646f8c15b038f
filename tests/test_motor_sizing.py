"""Motor sizing: the walk's demand per joint against the RE-max 29 through the GP 32 C."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient

from robot_description import JOINT_NAMES
from server.api import create_app
from server.gait_spec import default_gait
from server.motor_sizing import actuator_envelope, envelope_curves, joint_demand
from server.solver import solve_gait


def test_the_envelope_is_the_datasheets_through_the_gearhead(params):
    """Continuous 26.8 mN·m × 246 × 0.60, stall 262 mN·m × 246 × 0.60, no-load 8780 rpm / 246."""
    e = actuator_envelope(params)
    assert e.motor_continuous_torque_nm == pytest.approx(0.0268 * 246 * 0.60)
    assert e.continuous_torque_nm == pytest.approx(min(0.0268 * 246 * 0.60, 6.0))
    assert e.stall_torque_nm == pytest.approx(0.262 * 246 * 0.60)
    assert e.no_load_speed_rad_s == pytest.approx(8780 * 2 * np.pi / 60 / 246)
    assert e.intermittent_torque_nm == 7.5


def test_a_constant_demand_is_its_own_rms_and_peak(params):
    """A joint holding 2 N·m at 1 rad/s has RMS = peak = those values and exceeds nothing."""
    d = joint_demand(np.full(100, -2.0), np.full(100, 1.0), actuator_envelope(params))
    assert d.rms_torque_nm == pytest.approx(2.0) and d.peak_torque_nm == pytest.approx(2.0)
    assert d.rms_speed_rad_s == pytest.approx(1.0) and d.exceeded == ()


def test_exceeded_ratings_are_flagged_with_their_factor(params):
    """9 N·m peaks flag the 7.5 N·m intermittent limit at 1.20×; 5 N·m RMS flags the continuous rating."""
    e = actuator_envelope(params)
    d = joint_demand(np.array([9.0, -5.0, 3.0, -3.0]), np.zeros(4), e)
    assert any("1.20× the gearhead's intermittent" in text for text in d.exceeded)
    assert any("continuous rating" in text for text in d.exceeded)


def test_a_point_above_the_speed_torque_line_is_flagged(params):
    """Full no-load speed while giving half the stall torque lies above the line (2× what it allows)."""
    e = actuator_envelope(params)
    d = joint_demand(np.array([e.stall_torque_nm / 2]), np.array([e.no_load_speed_rad_s]), e)
    assert d.speed_line_ratio == pytest.approx(2.0)
    assert any("speed–torque line" in text for text in d.exceeded)


def test_the_api_reports_every_joint_of_the_default_walk():
    """POST /api/motor-sizing names all seven joints; the support ankles exceed the intermittent limit."""
    response = TestClient(create_app()).post("/api/motor-sizing", json={"rate_hz": 50})
    assert response.status_code == 200
    body = response.json()
    assert body["joints"] == list(JOINT_NAMES)
    assert set(body["demand"]) == set(JOINT_NAMES)
    for ankle in ("left_ankle", "right_ankle"):
        assert body["demand"][ankle]["peak_torque_nm"] > body["envelope"]["intermittent_torque_nm"]
        assert body["demand"][ankle]["exceeded"]


def test_the_api_carries_the_envelope_plot_with_frontiers_ending_at_each_peak():
    """POST /api/motor-sizing's curves: the frontier is null past exactly each joint's peak torque."""
    body = TestClient(create_app()).post("/api/motor-sizing", json={"rate_hz": 50}).json()
    curves = body["curves"]
    grid = np.array(curves["torque_nm"])
    assert len(curves["speed_line_rad_s"]) == len(grid)
    assert curves["speed_line_rad_s"][0] == pytest.approx(body["envelope"]["no_load_speed_rad_s"])
    for name in JOINT_NAMES:
        frontier = curves["frontier_rad_s"][name]
        defined = np.array([v is not None for v in frontier])
        peak = body["demand"][name]["peak_torque_nm"]
        np.testing.assert_array_equal(defined, grid <= peak)


def test_the_envelope_plot_frontier_is_the_fastest_point_at_or_above_each_torque(params):
    """For random demands: frontier(τ) = max |ω| over samples with |τ_k| ≥ τ, NaN past the peak."""
    rng = np.random.default_rng(7)
    torque = rng.normal(0.0, 4.0, (500, 7))
    speed = rng.normal(0.0, 1.5, (500, 7))
    curves = envelope_curves(params, torque, speed, points=120)
    grid = curves.torque_nm
    assert np.all(np.diff(grid) >= 0)
    for k, name in enumerate(JOINT_NAMES):
        frontier = curves.frontier_rad_s[name]
        for i in rng.choice(len(grid), 30, replace=False):
            above = np.abs(torque[:, k]) >= grid[i]
            if above.any():
                assert frontier[i] == pytest.approx(np.abs(speed[above, k]).max())
            else:
                assert np.isnan(frontier[i])
        assert frontier[0] == pytest.approx(np.abs(speed[:, k]).max())
        finite = frontier[np.isfinite(frontier)]
        assert np.all(np.diff(finite) <= 0)


def test_the_envelope_plot_draws_each_torque_limit_on_the_grid(params):
    """Each limit's torque sits twice on the grid at its indices; the line is the envelope's."""
    e = actuator_envelope(params)
    torque = np.full((10, 7), 1.0)
    curves = envelope_curves(params, torque, np.zeros((10, 7)))
    for label, value in (
        ("continuous", e.continuous_torque_nm),
        ("intermittent", e.intermittent_torque_nm),
    ):
        bottom, top = curves.limit_indices[label]
        assert curves.torque_nm[bottom] == curves.torque_nm[top] == pytest.approx(value)
    assert curves.torque_nm[-1] >= e.intermittent_torque_nm
    np.testing.assert_allclose(curves.speed_line_rad_s, e.max_speed_at(curves.torque_nm))


def test_a_frontier_above_the_line_means_the_table_flags_the_speed_torque_line(params):
    """Plot and table agree: on the default walk and on a joint pushed past the line."""
    e = actuator_envelope(params)
    solution = solve_gait(params, default_gait(), 50.0)
    torque, speed = solution.torque.copy(), solution.walk.qd.copy()
    torque[0, 0], speed[0, 0] = 0.5 * e.stall_torque_nm, e.no_load_speed_rad_s
    curves = envelope_curves(params, torque, speed)
    over = {n: np.any(curves.frontier_rad_s[n] > curves.speed_line_rad_s) for n in JOINT_NAMES}
    assert over[JOINT_NAMES[0]]
    for k, name in enumerate(JOINT_NAMES):
        demand = joint_demand(torque[:, k], speed[:, k], e)
        if over[name]:
            assert demand.speed_line_ratio > 1.0
