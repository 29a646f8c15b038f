"""Bad input over HTTP: limits, body caps, non-finite values and path-like strings."""

from __future__ import annotations

import copy
import json
import math
import re

import httpx
import numpy as np
import orjson
import pytest
from fastapi.testclient import TestClient

from server import api
from server.api import MAX_BODY_BYTES, NonFiniteResultError, NumpyJSONResponse, create_app
from server.gait_spec import default_gait


@pytest.fixture(scope="module")
def client() -> TestClient:
    return TestClient(create_app(), raise_server_exceptions=False)


@pytest.fixture(scope="module")
def table(client) -> dict:
    return client.get("/api/robot").json()


@pytest.fixture(scope="module")
def gait(client) -> dict:
    return client.get("/api/gait/default").json()


def _set(data: dict, path: tuple, value) -> dict:
    data = copy.deepcopy(data)
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


def _assert_refused(response: httpx.Response, field: str) -> None:
    assert response.status_code in (400, 413, 422), response.text[:300]
    assert field in json.dumps(response.json()["detail"])


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"rate_hz": 0.5}, "rate_hz"),
        ({"rate_hz": 2000.5}, "rate_hz"),
        ({"rate_hz": "fast"}, "rate_hz"),
        ({"rate_hz": 100, "colour": "red"}, "colour"),
    ],
)
def test_gait_request_limits_are_refused_naming_the_field(client, body, field):
    """rate_hz outside 1–2000, of the wrong type, or an unknown field gets 422 naming it."""
    _assert_refused(client.post("/api/gait", json=body), field)


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"joint": "right_knee", "ts_ms": 0.01}, "ts_ms"),
        ({"joint": "right_knee", "ts_ms": 51}, "ts_ms"),
        ({"joint": "right_knee", "setpoint": {"period_ms": 0}}, "period_ms"),
        ({"joint": "right_knee", "setpoint": {"period_ms": 1001}}, "period_ms"),
        (
            {
                "joint": "right_knee",
                "ts_ms": 0.05,
                "reference": {"sine": {"amplitude_deg": 10, "period_s": 1, "duration_s": 120}},
                "load": "none",
            },
            "ts_ms",
        ),
    ],
)
def test_joint_loop_limits_are_refused_naming_the_field(client, body, field):
    """ts_ms and period_ms outside their bounds, or too many control periods, get 422 naming the field."""
    _assert_refused(client.post("/api/joint-loop", json=body), field)


@pytest.mark.parametrize("query", ["period_ms=0.05", "period_ms=1001", "period_ms=nan"])
def test_setpoint_query_limits_are_refused_naming_period_ms(client, query):
    """A setpoint period outside 0.1–1000 ms, or NaN, gets 422 naming period_ms."""
    _assert_refused(client.get(f"/api/setpoints.csv?{query}"), "period_ms")


@pytest.mark.parametrize("value", [-0.1, 1.1])
def test_a_tension_outside_0_1_is_refused_naming_the_row(client, gait, value):
    """A Hermite tension outside [0, 1] gets 422 naming the tension row."""
    body = {"gait": _set(gait, ("tension", "theta2"), value)}
    _assert_refused(client.post("/api/gait", json=body), "tension.theta2")


def test_an_angle_outside_its_joint_limit_is_refused_naming_the_critical_point(client, gait):
    """A left knee beyond its joint limit at 45/25 gets 422 naming 45/25 and the joint."""
    body = {"gait": _set(gait, ("critical_points", 5, "theta_deg", 1), -110.0)}
    response = client.post("/api/gait", json=body)
    assert response.status_code == 422
    assert "45/25" in response.json()["detail"] and "knee" in response.json()["detail"]


def test_an_angle_beyond_a_full_turn_is_refused_by_validation(client, gait):
    """An angle beyond ±360° is refused by the gait's validation, naming theta_deg."""
    body = {"gait": _set(gait, ("critical_points", 5, "theta_deg", 1), 1e300)}
    _assert_refused(client.post("/api/gait", json=body), "theta_deg")


def test_a_walk_longer_than_ten_minutes_is_refused(client, gait):
    """Phases that add up to more than 600 s get 422 naming phases."""
    phases = [{**phase, "duration_s": 300.0} for phase in gait["phases"]]
    _assert_refused(client.post("/api/gait", json={"gait": {**gait, "phases": phases}}), "phases")


def test_too_many_samples_are_refused_naming_rate_hz(client, gait):
    """A 240 s walk at 2000 Hz (480 001 samples) gets 422 naming rate_hz before any solving."""
    phases = [{**phase, "duration_s": 80.0} for phase in gait["phases"]]
    body = {"gait": {**gait, "phases": phases}, "rate_hz": 2000}
    _assert_refused(client.post("/api/gait", json=body), "rate_hz")


def test_every_list_and_string_of_the_gait_has_a_bound(client, gait):
    """A 41-character label, 21 phases or 201 critical points get 422 naming the field."""
    cases = [
        (_set(gait, ("critical_points", 0, "label"), "x" * 41), "label"),
        ({**gait, "phases": gait["phases"] * 7}, "phases"),
        ({**gait, "critical_points": gait["critical_points"] * 16}, "critical_points"),
    ]
    for body, field in cases:
        _assert_refused(client.post("/api/gait", json={"gait": body}), field)


@pytest.mark.parametrize(
    "path",
    [
        ("bodies", "right_shank", "a_m"),
        ("bodies", "trunk", "d_m"),
        ("bodies", "trunk", "mass_kg"),
        ("bodies", "trunk", "com_m", 1),
        ("bodies", "pelvis", "inertia_box_m", 0),
        ("sole", "length_m"),
        ("visual", "plate_thickness_m"),
        ("controller", "ts_ms"),
    ],
)
@pytest.mark.parametrize("value", [1e300, -1e300])
def test_an_absurd_number_in_the_table_is_refused_naming_the_field(client, table, path, value):
    """A ±1e300 anywhere in the table gets 422 naming the field, from every endpoint, never 500."""
    robot = _set(table, path, value)
    field = ".".join(str(p) for p in path)
    _assert_refused(client.post("/api/robot/urdf", json=robot), field)
    _assert_refused(client.post("/api/gait", json={"robot": robot, "rate_hz": 20}), field)
    _assert_refused(client.post("/api/setpoints", json={"robot": robot}), field)
    loop = {"joint": "right_knee", "robot": robot, "load": "none"}
    _assert_refused(client.post("/api/joint-loop", json=loop), field)


@pytest.mark.parametrize("literal", [b"NaN", b"Infinity", b"-Infinity", b"1e999"])
def test_non_finite_json_numbers_get_422_not_500(client, literal):
    """NaN, ±Infinity and an overflowing literal in a body get 422 naming the field, never 500."""
    response = client.post(
        "/api/gait",
        content=b'{"rate_hz": ' + literal + b"}",
        headers={"content-type": "application/json"},
    )
    _assert_refused(response, "rate_hz")
    assert "NaN" not in response.text and "Infinity" not in response.text


def test_a_nan_deep_in_the_table_gets_422_naming_the_field(client, table):
    """A NaN mass in an uploaded table gets 422 naming bodies.trunk.mass_kg."""
    text = json.dumps(_set(table, ("bodies", "trunk", "mass_kg"), math.nan))
    response = client.post(
        "/api/robot/urdf", content=text, headers={"content-type": "application/json"}
    )
    _assert_refused(response, "bodies.trunk.mass_kg")


def test_malformed_json_is_refused_with_a_detail(client):
    """A body that is no JSON gets 422 with a detail, not 500."""
    response = client.post(
        "/api/gait", content=b'{"rate_hz": ', headers={"content-type": "application/json"}
    )
    assert response.status_code == 422 and response.json()["detail"]


def test_a_body_over_1_mib_is_refused_with_413(client, gait):
    """A body of more than 1 MiB with Content-Length gets 413 with a detail naming the body."""
    padding = " " * (MAX_BODY_BYTES + 1)
    response = client.post(
        "/api/gait", content=b"{}" + padding.encode(), headers={"content-type": "application/json"}
    )
    assert response.status_code == 413 and "body" in response.json()["detail"]


def test_a_chunked_body_over_1_mib_is_refused_with_413(client):
    """A chunked body (no Content-Length) of more than 1 MiB gets 413 too."""

    def chunks():
        yield b'{"rate_hz": 100'
        for _ in range(17):
            yield b" " * 65536
        yield b"}"

    response = client.post(
        "/api/robot/urdf", content=chunks(), headers={"content-type": "application/json"}
    )
    assert "content-length" not in {k.lower() for k in response.request.headers}
    assert response.status_code == 413 and "body" in response.json()["detail"]


def test_a_chunked_body_under_the_cap_is_served(client, table):
    """A chunked body under 1 MiB reaches the endpoint whole and is served."""
    text = json.dumps(table).encode()
    response = client.post(
        "/api/robot/urdf",
        content=(text[i : i + 1000] for i in range(0, len(text), 1000)),
        headers={"content-type": "application/json"},
    )
    assert response.status_code == 200 and response.text.startswith("<?xml")


def test_the_json_response_refuses_nan_rather_than_writing_null():
    """A NaN or Infinity anywhere in a JSON result raises NonFiniteResultError naming where."""
    torque = np.zeros((3, 7))
    torque[2, 4] = np.nan
    with pytest.raises(NonFiniteResultError, match=r"torque\[2\]\[4\]"):
        NumpyJSONResponse({"torque": torque})
    with pytest.raises(NonFiniteResultError, match=r"summary\.max\.waist"):
        NumpyJSONResponse({"summary": {"max": {"waist": math.inf}}})
    assert NumpyJSONResponse({"t": np.arange(3.0)}).body == b'{"t":[0.0,1.0,2.0]}'
    polygon = [[0.0, 0.0], [math.nan, 1.0]]  # one list shared by every sample, as the walk's
    with pytest.raises(NonFiniteResultError, match=r"support_polygon\[0\]\[1\]\[0\]"):
        NumpyJSONResponse({"support_polygon": [polygon, polygon]})


def test_the_json_response_writes_the_bytes_orjson_writes():
    """Shared support polygons serialised once each (orjson Fragments) give the very bytes of
    a plain orjson dump of the walk."""
    content = api._default_walk(20.0).to_json_dict()
    polygons = content["support_polygon"]
    assert len({id(p) for p in polygons}) < len(polygons) / 10  # the shortcut is exercised
    plain = orjson.dumps(content, option=orjson.OPT_SERIALIZE_NUMPY)
    assert NumpyJSONResponse(content).body == plain


def test_a_non_finite_result_becomes_422_not_500_or_null(client, monkeypatch):
    """An endpoint whose result holds NaN answers 422 naming the field, never 500 or null."""
    solution = api._default_walk(20.0)
    broken = solution.to_json_dict()
    broken["margin"] = np.array([0.0, np.nan])

    class _Broken:
        def to_json_dict(self):
            return broken

    monkeypatch.setattr(api, "solve_gait", lambda *args: _Broken())
    response = client.post("/api/gait", json={"rate_hz": 20})
    assert response.status_code == 422 and "margin[1]" in response.json()["detail"]


@pytest.mark.parametrize(
    "name", ["../../etc/passwd", "meshes/../../../etc/passwd", "/etc/passwd", "C:\\boot.ini"]
)
def test_path_like_strings_in_an_upload_are_data_not_paths(client, table, gait, name, tmp_path):
    """A path-like body link name or phase label is kept as text or refused, never opened as a file."""
    robot = _set(table, ("bodies", "trunk", "thesis_link"), name)
    response = client.post("/api/robot/urdf", json=robot)
    assert response.status_code in (200, 422)
    if response.status_code == 200:
        assert "root:" not in response.text
        meshes = re.findall(r'filename="meshes/([^"]+)"', response.text)
        assert meshes and all(re.fullmatch(r"[a-z_]+-[0-9a-f]{12}\.stl", m) for m in meshes)
    labelled = _set(gait, ("intervals", 0, "name"), name)
    walk = client.post("/api/gait", json={"gait": labelled, "rate_hz": 20})
    assert walk.status_code == 200 and walk.json()["phase"][0] == name


@pytest.mark.parametrize(
    "url",
    [
        "/api/robot/meshes/..%2F..%2F..%2Fetc%2Fpasswd",
        "/api/robot/meshes/%2e%2e%2f%2e%2e%2fetc%2fpasswd",
        "/api/robot/meshes/..%252F..%252Fetc%252Fpasswd",
        "/api/robot/meshes/pelvis_plate-000000000000.stl%00.txt",
        "/static/../../../../etc/passwd",
        "/static/..%2F..%2F..%2F..%2Fetc%2Fpasswd",
        "/static/%2e%2e/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
        "/static/%2e%2e%2f%2e%2e%2f%2e%2e%2fserver%2fapi.py",
        "/static/....//....//etc/passwd",
    ],
)
def test_meshes_and_static_files_cannot_be_escaped(client, url):
    """`..`, URL-encoded or not, never serves a file outside the mesh cache or web_static."""
    response = client.get(url)
    assert response.status_code in (400, 404, 405, 422)
    assert b"root:" not in response.content and b"def create_app" not in response.content


def test_a_mesh_name_longer_than_200_characters_is_refused(client):
    """A mesh file name of 201 characters gets 422 naming filename."""
    _assert_refused(client.get("/api/robot/meshes/" + "a" * 201), "filename")


def test_uploads_are_parsed_as_data_only(tmp_path, monkeypatch):
    """Loading a table or gait never unpickles or evaluates: pickle and eval are never called."""
    import builtins
    import pickle

    from robot_description import load_parameters
    from robot_description.errors import BipedWorkbenchError
    from server.gait_spec import load_gait

    def forbidden(*args, **kwargs):
        raise AssertionError("an upload was evaluated or unpickled")

    monkeypatch.setattr(pickle, "loads", forbidden)
    monkeypatch.setattr(pickle, "load", forbidden)
    monkeypatch.setattr(builtins, "eval", forbidden)
    payload = tmp_path / "gait.json"
    payload.write_bytes(pickle.dumps({"phases": []}, protocol=0))
    with pytest.raises(BipedWorkbenchError):
        load_gait(payload)
    code = tmp_path / "robot.toml"
    code.write_text("bodies = \"__import__('os').system('touch pwned')\"\n")
    with pytest.raises(BipedWorkbenchError):
        load_parameters(code)
    assert not (tmp_path / "pwned").exists()
    assert load_gait(_write(tmp_path / "ok.json", default_gait().to_dict())) == default_gait()


def _write(path, data):
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize("command", ["setpoints --gait", "urdf --params"])
def test_a_binary_file_given_to_the_cli_exits_2_with_a_message(tmp_path, capsys, command):
    """A pickle (binary) given as the gait or table exits with status 2 and a message, no traceback."""
    import pickle

    from server.cli import main

    payload = tmp_path / "upload.json"
    payload.write_bytes(pickle.dumps({"phases": []}))
    assert main([*command.split(), str(payload)]) == 2
    assert "not a UTF-8 text file" in capsys.readouterr().err


def test_a_huge_but_finite_shank_is_refused_not_a_server_error(client, table):
    """A 185 km left shank (within ±1e6) gets 422 from POST /api/gait, not 500."""
    robot = _set(table, ("bodies", "left_shank", "a_m"), 185000.0)
    response = client.post("/api/gait", json={"robot": robot, "rate_hz": 20})
    assert response.status_code == 422
