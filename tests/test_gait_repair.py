"""Gait repair: bounded changes of Table 4-1 that raise the walk's minimum ZMP margin."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from fastapi.testclient import TestClient

from robot_description import JOINT_NAMES, default_parameters
from robot_description.denavit_hartenberg import CHAIN_JOINTS
from server.api import create_app
from server.errors import GaitError
from server.gait_repair import RepairSettings, repair_gait
from server.gait_spec import default_gait
from server.solver import solve_gait

RATE_HZ = 100.0
SETTINGS = RepairSettings(bound_deg=8.0, trunk_bound_deg=12.0, max_iterations=6)


@pytest.fixture(scope="module")
def repaired():
    return repair_gait(default_parameters(), default_gait(), SETTINGS, rate_hz=RATE_HZ)


def _angles(spec) -> np.ndarray:
    """(K, 7) thesis angles of every critical point, NaN where θT1' is not a knot."""
    rows = []
    for point in spec.critical_points:
        waist = np.nan if point.theta_t1_deg is None else point.theta_t1_deg
        rows.append([*point.theta_deg, waist])
    return np.array(rows)


def test_the_repair_raises_the_minimum_margin_of_the_thesis_gait(repaired):
    """Six iterations raise Table 4-1's minimum ZMP margin (−92.4 mm) by more than 25 mm."""
    before = repaired.before.summary["min_margin_m"]
    after = repaired.after.summary["min_margin_m"]
    assert repaired.improved
    assert before == pytest.approx(-0.0924, abs=5e-4)
    assert after - before > 0.025


def test_the_reported_after_walk_is_what_the_solver_gives_for_the_repaired_gait(repaired):
    """Solving the returned gait afresh reproduces the reported margin and ZMP exactly."""
    fresh = solve_gait(default_parameters(), repaired.gait, RATE_HZ)
    assert fresh.summary["min_margin_m"] == repaired.after.summary["min_margin_m"]
    np.testing.assert_array_equal(fresh.zmp, repaired.after.zmp)


def test_the_repair_keeps_the_schedule_the_ends_and_the_tension(repaired):
    """Phases, critical times, labels, support intervals, tension and the standing ends are unchanged."""
    before, after = default_gait(), repaired.gait
    assert after.phases == before.phases
    assert after.intervals == before.intervals
    assert after.tension == before.tension
    assert [p.label for p in after.critical_points] == [p.label for p in before.critical_points]
    assert [p.t_norm for p in after.critical_points] == [p.t_norm for p in before.critical_points]
    assert after.critical_points[0] == before.critical_points[0]
    assert after.critical_points[-1] == before.critical_points[-1]
    # Blank cells of Table 4-1 stay blank: the trunk's knots are where they were.
    assert [p.theta_t1_deg is None for p in after.critical_points] == [
        p.theta_t1_deg is None for p in before.critical_points
    ]


def test_every_change_is_within_its_bound_its_joint_limits_and_the_table_resolution(repaired):
    """Leg angles move ≤ bound_deg, trunk knots ≤ trunk_bound_deg, all within limits, in 0.1° steps."""
    before, after = _angles(default_gait()), _angles(repaired.gait)
    change = np.abs(after - before)
    assert np.nanmax(change[:, :6]) <= SETTINGS.bound_deg + 1e-9
    assert np.nanmax(change[:, 6]) <= SETTINGS.trunk_bound_deg + 1e-9
    assert np.nanmax(change) > 1.0  # it did move something
    tenths = after[~np.isnan(after)] * 10
    np.testing.assert_allclose(tenths, np.round(tenths), atol=1e-6)
    params = default_parameters()
    for row, (joint, sign) in enumerate(CHAIN_JOINTS["left"]):
        limit = getattr(params.joints, joint)
        urdf_deg = sign * after[:, row]
        urdf_deg = urdf_deg[~np.isnan(urdf_deg)]
        assert np.all(urdf_deg >= limit.lower_deg) and np.all(urdf_deg <= limit.upper_deg)


def test_the_listed_changes_are_exactly_the_angles_that_moved(repaired):
    """`changes` names every moved angle with its old and new value, and nothing else."""
    before, after = _angles(default_gait()), _angles(repaired.gait)
    moved = {
        (default_gait().critical_points[k].label, row)
        for k, row in itertools.product(range(len(before)), range(7))
        if not np.isnan(before[k, row]) and before[k, row] != after[k, row]
    }
    rows = ("theta1", "theta2", "theta3", "theta4", "theta5", "theta6", "theta_t1")
    listed = {(c.label, rows.index(c.row)) for c in repaired.changes}
    assert listed == moved
    for c in repaired.changes:
        k = [p.label for p in repaired.gait.critical_points].index(c.label)
        assert after[k, rows.index(c.row)] == pytest.approx(c.after_deg)
        assert before[k, rows.index(c.row)] == pytest.approx(c.before_deg)


def test_zero_bounds_leave_the_gait_unchanged():
    """With both bounds 0 nothing may move: the gait comes back as it was, marked not improved."""
    result = repair_gait(
        default_parameters(),
        default_gait(),
        RepairSettings(bound_deg=0.0, trunk_bound_deg=0.0, max_iterations=3),
        rate_hz=25.0,
    )
    assert not result.improved
    assert result.gait == default_gait()
    assert result.changes == ()
    assert "unchanged" in result.message


def test_a_cancelled_repair_stops_early_and_returns_a_valid_gait():
    """should_stop ends the search within one walk solve; the result is a gait that solves."""
    calls = []

    def stop_after_100() -> bool:
        calls.append(1)
        return len(calls) > 100

    result = repair_gait(
        default_parameters(),
        default_gait(),
        RepairSettings(max_iterations=40),
        rate_hz=25.0,
        should_stop=stop_after_100,
    )
    assert result.cancelled
    assert result.evaluations <= 101
    assert "cancelled" in result.message
    solved = solve_gait(default_parameters(), result.gait, 25.0)
    assert solved.summary["min_margin_m"] >= result.before.summary["min_margin_m"]


def test_progress_reports_fractions_in_zero_one_with_the_margin_so_far():
    """The progress callback gets fractions in [0, 1] and messages naming the margin in mm."""
    reports = []
    repair_gait(
        default_parameters(),
        default_gait(),
        RepairSettings(max_iterations=2),
        rate_hz=25.0,
        progress=lambda fraction, message: reports.append((fraction, message)),
    )
    assert len(reports) > 50
    assert all(0.0 <= f <= 1.0 for f, _ in reports)
    assert all("mm so far" in m for _, m in reports)


def test_settings_out_of_range_raise_gait_error_naming_the_setting():
    """A negative bound or zero iterations is refused with the setting's name."""
    with pytest.raises(GaitError, match="bound_deg"):
        RepairSettings(bound_deg=-1.0)
    with pytest.raises(GaitError, match="max_iterations"):
        RepairSettings(max_iterations=0)


@pytest.fixture(scope="module")
def client():
    return TestClient(create_app())


def test_the_repair_endpoint_returns_a_gait_the_gait_endpoint_accepts(client):
    """POST /api/gait/repair's gait solves through POST /api/gait to the reported margin."""
    response = client.post("/api/gait/repair", json={"max_iterations": 2, "rate_hz": 50})
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["improved"] and body["after"]["min_margin_m"] > body["before"]["min_margin_m"]
    assert body["changes"] and {"critical_point", "row", "before_deg", "after_deg"} <= set(
        body["changes"][0]
    )
    walk = client.post("/api/gait", json={"gait": body["gait"], "rate_hz": 50}).json()
    assert walk["summary"]["min_margin_m"] == pytest.approx(body["after"]["min_margin_m"])
    assert walk["joints"] == list(JOINT_NAMES)


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"bound_deg": 60}, "bound_deg"),
        ({"max_iterations": 1000}, "max_iterations"),
        ({"rate_hz": 1000}, "rate_hz"),
    ],
)
def test_the_repair_endpoint_refuses_out_of_range_settings_naming_them(client, body, field):
    """Bounds, iterations and rate beyond their limits get 422 naming the field."""
    response = client.post("/api/gait/repair", json=body)
    assert response.status_code == 422
    assert field in response.text


def test_the_repair_endpoint_refuses_a_walk_longer_than_it_may_search(client):
    """A gait lasting more than 64 s gets 422 naming the gait's duration."""
    gait = default_gait().to_dict()
    for phase in gait["phases"]:
        phase["duration_s"] = 30.0
    response = client.post("/api/gait/repair", json={"gait": gait})
    assert response.status_code == 422
    assert "90 s walk" in response.text


def test_the_repaired_gait_downloads_as_a_setpoint_table_of_its_own(client, repaired):
    """POST /api/setpoints takes the repaired gait like any gait; its table differs from Table 4-1's."""
    body = {"gait": repaired.gait.to_dict(), "period_ms": 20, "format": "csv"}
    response = client.post("/api/setpoints", json=body)
    assert response.status_code == 200, response.text
    default = client.post("/api/setpoints", json={"period_ms": 20, "format": "csv"}).text
    assert response.text.splitlines()[0] == default.splitlines()[0]  # same header and units
    assert len(response.text.splitlines()) == len(default.splitlines())  # same schedule
    assert response.text != default
