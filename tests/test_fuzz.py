"""Random valid walks and robots, and the project's own OpenAPI spec fuzzed with schemathesis."""

from __future__ import annotations

import math

import numpy as np
import orjson
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from robot_description import BipedWorkbenchError, default_parameters, from_dict
from server.api import create_app
from server.gait_spec import default_gait, gait_from_dict
from server.solver import GaitSolution, solve_gait

RATE_HZ = 20.0
_ROWS = ("theta1", "theta2", "theta3", "theta4", "theta5", "theta6", "theta_t1")


def _assert_finite(solution: GaitSolution) -> None:
    arrays = [solution.com, solution.zmp, solution.margin, solution.torque, solution.base]
    arrays += [solution.walk.q, solution.walk.qd, solution.walk.qdd]
    arrays += list(solution.feet.values()) + list(solution.contact_wrench.values())
    assert all(np.all(np.isfinite(a)) for a in arrays)
    orjson.dumps(solution.to_json_dict(), option=orjson.OPT_SERIALIZE_NUMPY)
    assert all(math.isfinite(v) for v in solution.summary.values() if isinstance(v, float))


def _solve_or_refuse(params, spec) -> None:
    try:
        solution = solve_gait(params, spec, RATE_HZ)
    except BipedWorkbenchError:
        return
    _assert_finite(solution)


@st.composite
def gaits(draw):
    """Table 4-1 with every angle moved by up to ±4°, random tensions and phase durations."""
    data = default_gait().to_dict()
    for point in data["critical_points"]:
        point["theta_deg"] = [
            angle + draw(st.floats(-4.0, 4.0, allow_nan=False)) for angle in point["theta_deg"]
        ]
        if point["theta_t1_deg"] is not None:
            point["theta_t1_deg"] += draw(st.floats(-4.0, 4.0))
    data["tension"] = {row: draw(st.floats(0.0, 1.0)) for row in _ROWS}
    for phase in data["phases"]:
        phase["duration_s"] = draw(st.floats(2.0, 30.0))
    return gait_from_dict(data)


@st.composite
def robots(draw):
    """The default table with thigh and shank (both legs alike), masses, hips and sole scaled."""
    data = default_parameters().to_dict()
    bodies = data["bodies"]
    for link in ("thigh", "shank"):
        scale = draw(st.floats(0.85, 1.15))
        for side in ("left", "right"):
            bodies[f"{side}_{link}"]["a_m"] *= scale
    for name in bodies:
        bodies[name]["mass_kg"] *= draw(st.floats(0.5, 2.0))
    bodies["pelvis"]["d_m"] *= draw(st.floats(0.8, 1.2))
    data["sole"]["length_m"] *= draw(st.floats(0.8, 1.5))
    data["sole"]["width_m"] *= draw(st.floats(0.8, 1.5))
    return from_dict(data)


_PROPERTY = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@_PROPERTY
@given(spec=gaits())
def test_random_valid_gaits_solve_to_finite_walks_or_are_refused(spec):
    """A perturbed Table 4-1 gait either solves to finite arrays or raises BipedWorkbenchError."""
    _solve_or_refuse(default_parameters(), spec)


@_PROPERTY
@given(params=robots())
def test_random_robots_walk_to_finite_results_or_are_refused(params):
    """A robot with random sane lengths, masses and sole either walks finitely or raises BipedWorkbenchError."""
    _solve_or_refuse(params, default_gait())


schema = schemathesis.openapi.from_asgi("/openapi.json", create_app())
REPAIR_PATH = "/api/gait/repair"
MAX_REPAIR_ITERATIONS = 40


def _bounded_repair(case) -> None:
    """Fuzz the repair (about 1 s per iteration) with one iteration, so the run stays bounded.

    Only a valid (or absent) iteration count is lowered; an invalid one reaches the endpoint
    as drawn.
    """
    if case.path != REPAIR_PATH or not isinstance(case.body, dict):
        return
    iterations = case.body.get("max_iterations", 1)
    if type(iterations) is int and 1 <= iterations <= MAX_REPAIR_ITERATIONS:
        case.body = {**case.body, "max_iterations": 1}


def _json_has_no_nan(response) -> None:
    if response.headers.get("content-type", [""])[0].startswith("application/json"):
        # orjson parses strict RFC 8259 JSON: a NaN or Infinity literal raises.
        orjson.loads(response.content)


@schema.parametrize()
@settings(max_examples=5, deadline=None, suppress_health_check=list(HealthCheck))
def test_the_openapi_spec_fuzzed_gives_no_server_error(case):
    """Schema-driven requests to every endpoint get no 5xx, only documented status codes, and JSON without NaN."""
    _bounded_repair(case)
    response = case.call_and_validate(
        checks=[
            not_a_server_error,
            status_code_conformance,
            content_type_conformance,
            response_schema_conformance,
        ]
    )
    _json_has_no_nan(response)


@pytest.mark.parametrize(
    "path", ["/api/gait", "/api/setpoints", "/api/joint-loop", REPAIR_PATH, "/api/motor-sizing"]
)
def test_the_spec_documents_refusals(path):
    """The POST endpoints document 413 and 422 in the OpenAPI spec, so refusals conform."""
    responses = schema.raw_schema["paths"][path]["post"]["responses"]
    assert {"413", "422"} <= set(responses)
