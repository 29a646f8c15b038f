"""The HTTP API (FastAPI): a thin shell that translates requests into the pure functions.

Errors the science raises on purpose (`BipedWorkbenchError`) become 422 with a `detail`
naming the field, in one handler; request bodies are validated by pydantic. Bodies are
capped at 1 MiB, the work a request may ask for is capped (samples, loop ticks, setpoint
rows), and no JSON response carries NaN or Infinity.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from importlib import resources
from typing import Annotated, Any, Literal

import numpy as np
import orjson
from fastapi import Body, FastAPI, HTTPException, Path, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from robot_description import (
    JOINT_NAMES,
    BipedWorkbenchError,
    RobotDescription,
    RobotParameters,
    default_parameters,
    generate_urdf,
)
from robot_description.urdf import parameters_digest
from server import __version__, joint_loop, motor_sizing, setpoints
from server.gait_repair import RepairSettings, repair_gait
from server.gait_spec import GaitSpec, default_gait
from server.solver import MAX_RATE_HZ, MIN_RATE_HZ, GaitSolution, solve_gait

MAX_BODY_BYTES = 1 << 20
# Work caps: the contract's 32 s walk at 2000 Hz is 64 001 samples, at Ts = 0.05 ms
# 640 000 loop ticks and at 0.1 ms 320 001 setpoint rows; these leave room for twice that.
MAX_WALK_SAMPLES = 131_072
MAX_LOOP_TICKS = 1_300_000
MAX_SETPOINT_ROWS = 650_000
# No number of a table-top biped's parameter table comes near this (the largest is the
# motor's no-load speed, 8780 rpm); beyond it the mesh and dynamics code overflow.
MAX_TABLE_MAGNITUDE = 1e6
# The repair solves thousands of walks: one request may search for at most this long.
MAX_REPAIR_ITERATIONS = 40
MAX_REPAIR_RATE_HZ = 200.0
MAX_REPAIR_DURATION_S = 64.0

XML_MEDIA_TYPE = "application/xml"
STL_MEDIA_TYPE = "model/stl"
_MESH_NAME = re.compile(r"^[a-z_]+-(?P<digest>[0-9a-f]{12})\.stl$")
_MESH_CACHE_SIZE = 32


class DescriptionCache:
    """Generated robot descriptions by mesh digest, so a URDF's meshes can be fetched after."""

    def __init__(self, capacity: int = _MESH_CACHE_SIZE) -> None:
        self._capacity = capacity
        self._by_digest: OrderedDict[str, RobotDescription] = OrderedDict()

    def describe(self, params: RobotParameters) -> RobotDescription:
        description = generate_urdf(params, mesh_prefix="meshes/")
        digest = parameters_digest(params)
        self._by_digest[digest] = description
        self._by_digest.move_to_end(digest)
        while len(self._by_digest) > self._capacity:
            self._by_digest.popitem(last=False)
        return description

    def mesh(self, filename: str) -> bytes | None:
        match = _MESH_NAME.match(filename)
        description = match and self._by_digest.get(match["digest"])
        if not description or filename not in description.meshes:
            return None
        return description.mesh_bytes(filename)


def _numbers(data: Any, where: str) -> Iterator[tuple[str, float]]:
    if isinstance(data, dict):
        for key, value in data.items():
            yield from _numbers(value, f"{where}.{key}")
    elif isinstance(data, list | tuple):
        for index, value in enumerate(data):
            yield from _numbers(value, f"{where}.{index}")
    elif isinstance(data, int | float) and not isinstance(data, bool):
        yield where, data


def _bounded_table(params: RobotParameters) -> RobotParameters:
    """Refuse a table with a number beyond ±MAX_TABLE_MAGNITUDE, naming the field."""
    for where, value in _numbers(params.to_dict(), "robot"):
        if abs(value) > MAX_TABLE_MAGNITUDE:
            raise ValueError(
                f"{where}: {value:g} is beyond ±{MAX_TABLE_MAGNITUDE:g} in its SI unit; "
                f"no part of this robot is that large"
            )
    return params


RobotTable = Annotated[RobotParameters, AfterValidator(_bounded_table)]


def _gait_duration_s(gait: GaitSpec | None) -> float:
    return (gait or default_gait()).duration_s


def _check_walk_samples(gait: GaitSpec | None, rate_hz: float, field: str) -> None:
    samples = _gait_duration_s(gait) * rate_hz + 1
    if samples > MAX_WALK_SAMPLES:
        raise ValueError(
            f"{field}: a {_gait_duration_s(gait):g} s walk at {rate_hz:g} Hz is {samples:.0f} "
            f"samples, more than the {MAX_WALK_SAMPLES} one request may ask for"
        )


class GaitRequest(BaseModel):
    """Body of `POST /api/gait`: every field optional."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    robot: RobotTable | None = None
    gait: GaitSpec | None = None
    rate_hz: float = Field(default=100.0, ge=MIN_RATE_HZ, le=MAX_RATE_HZ)

    @model_validator(mode="after")
    def _bounded_work(self) -> GaitRequest:
        _check_walk_samples(self.gait, self.rate_hz, "rate_hz")
        return self


JointName = Literal[
    "right_ankle", "right_knee", "right_hip", "left_hip", "left_knee", "left_ankle", "waist"
]
Method = Literal["round", "floor", "ceil"]
C_MEDIA_TYPE = "text/x-c"
CSV_MEDIA_TYPE = "text/csv"
# The loop follows the walk solved at this rate, linear in between (< 0.01° off).
_LOOP_WALK_RATE_HZ = 200.0


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class RepairRequest(_Strict):
    """Body of `POST /api/gait/repair`: the walk to repair and how far it may move."""

    robot: RobotTable | None = None
    gait: GaitSpec | None = None
    rate_hz: float = Field(default=100.0, ge=MIN_RATE_HZ, le=MAX_REPAIR_RATE_HZ)
    bound_deg: float = Field(default=RepairSettings.bound_deg, ge=0.0, le=45.0)
    trunk_bound_deg: float = Field(default=RepairSettings.trunk_bound_deg, ge=0.0, le=45.0)
    max_iterations: int = Field(
        default=RepairSettings.max_iterations, ge=1, le=MAX_REPAIR_ITERATIONS
    )

    @model_validator(mode="after")
    def _bounded_work(self) -> RepairRequest:
        if _gait_duration_s(self.gait) > MAX_REPAIR_DURATION_S:
            raise ValueError(
                f"gait: a {_gait_duration_s(self.gait):g} s walk is longer than the "
                f"{MAX_REPAIR_DURATION_S:g} s one repair may search"
            )
        return self


class GainsBody(_Strict):
    """PID gains in the thesis's units: p [1/count], i [1/(count·s)], d [ms/count]."""

    p: float = Field(ge=0.0, le=10.0)
    i: float = Field(ge=0.0, le=100.0)
    d: float = Field(ge=0.0, le=10.0)


class SetpointBody(_Strict):
    method: Method = "round"
    period_ms: float | None = Field(default=None, ge=0.1, le=1000.0)


class SineBody(_Strict):
    amplitude_deg: float = Field(ge=-180.0, le=180.0)
    period_s: float = Field(ge=0.01, le=120.0)
    duration_s: float = Field(gt=0.0, le=120.0)


class SineReferenceBody(_Strict):
    sine: SineBody


class MassLoadBody(_Strict):
    mass_kg: float = Field(gt=0.0, le=50.0)
    arm_m: float = Field(gt=0.0, le=2.0)


class JointLoopRequest(_Strict):
    """Body of `POST /api/joint-loop`: every field optional except `joint`."""

    joint: JointName
    ts_ms: float | None = Field(default=None, ge=0.05, le=50.0)
    gains: GainsBody | None = None
    setpoint: SetpointBody = SetpointBody()
    reference: Literal["gait"] | SineReferenceBody = "gait"
    load: Literal["gait", "none"] | MassLoadBody = "gait"
    robot: RobotTable | None = None
    gait: GaitSpec | None = None

    @model_validator(mode="after")
    def _bounded_work(self) -> JointLoopRequest:
        if self.reference == "gait" or self.load == "gait":
            _check_walk_samples(self.gait, _LOOP_WALK_RATE_HZ, "gait")
        if isinstance(self.reference, SineReferenceBody):
            duration_s = self.reference.sine.duration_s
        else:
            duration_s = _gait_duration_s(self.gait)
        ts_ms = self.ts_ms or (self.robot or default_parameters()).controller.ts_ms
        ticks = duration_s / (ts_ms * 1e-3)
        if ticks > MAX_LOOP_TICKS:
            raise ValueError(
                f"ts_ms: {duration_s:g} s at Ts = {ts_ms:g} ms is {ticks:.0f} control periods, "
                f"more than the {MAX_LOOP_TICKS} one request may ask for"
            )
        return self


class SetpointsRequest(_Strict):
    """Body of `POST /api/setpoints`: every field optional."""

    period_ms: float = Field(default=20.0, ge=setpoints.MIN_PERIOD_MS, le=setpoints.MAX_PERIOD_MS)
    method: Method = "round"
    format: Literal["csv", "c"] = "csv"
    robot: RobotTable | None = None
    gait: GaitSpec | None = None

    @model_validator(mode="after")
    def _bounded_work(self) -> SetpointsRequest:
        _check_walk_samples(self.gait, setpoints.WALK_RATE_HZ, "gait")
        _check_setpoint_rows(self.gait, self.period_ms)
        return self


def _check_setpoint_rows(gait: GaitSpec | None, period_ms: float) -> None:
    rows = _gait_duration_s(gait) / (period_ms * 1e-3) + 1
    if rows > MAX_SETPOINT_ROWS:
        raise ValueError(
            f"period_ms: {_gait_duration_s(gait):g} s every {period_ms:g} ms is {rows:.0f} "
            f"setpoints, more than the {MAX_SETPOINT_ROWS} one request may ask for"
        )


@functools.cache
def _default_walk(rate_hz: float) -> GaitSolution:
    """The default robot's default walk, solved once per rate (the Ts slider re-runs the loop)."""
    return solve_gait(default_parameters(), default_gait(), rate_hz)


def _walk(robot: RobotParameters | None, gait: GaitSpec | None, rate_hz: float) -> GaitSolution:
    if robot is None and gait is None:
        return _default_walk(rate_hz)
    return solve_gait(robot or default_parameters(), gait or default_gait(), rate_hz)


def motor_sizing_report(params: RobotParameters, solution: GaitSolution) -> dict:
    """`POST /api/motor-sizing`'s body: the envelope at the joint and every joint's demand."""
    envelope = motor_sizing.actuator_envelope(params)
    demand = motor_sizing.size_motors(params, solution.torque, solution.walk.qd)
    curves = motor_sizing.envelope_curves(params, solution.torque, solution.walk.qd)

    def nullable(values: np.ndarray) -> list[float | None]:
        # Past a joint's peak torque its frontier is undefined: null, never NaN, in JSON.
        return [None if np.isnan(v) else float(v) for v in values]

    return {
        "joints": list(JOINT_NAMES),
        "envelope": dataclasses.asdict(envelope),
        "demand": {
            name: dataclasses.asdict(d) | {"exceeded": list(d.exceeded)}
            for name, d in demand.items()
        },
        "curves": {
            "torque_nm": curves.torque_nm,
            "speed_line_rad_s": curves.speed_line_rad_s,
            "frontier_rad_s": {name: nullable(curves.frontier_rad_s[name]) for name in JOINT_NAMES},
        },
    }


def run_joint_loop(request: JointLoopRequest) -> dict:
    """`POST /api/joint-loop`: translate the request into `simulate_joint_loop`."""
    params = request.robot or default_parameters()
    column = JOINT_NAMES.index(request.joint)
    gains = (
        joint_loop.Gains(p=request.gains.p, i=request.gains.i, d=request.gains.d)
        if request.gains
        else getattr(params.controller.march, request.joint)
    )
    walk = None
    if request.reference == "gait" or request.load == "gait":
        walk = _walk(request.robot, request.gait, _LOOP_WALK_RATE_HZ)
    reference: joint_loop.Reference
    if isinstance(request.reference, SineReferenceBody):
        sine = request.reference.sine
        reference = joint_loop.SineReference(sine.amplitude_deg, sine.period_s, sine.duration_s)
    else:
        assert walk is not None
        reference = joint_loop.TrajectoryReference(walk.walk.t, np.degrees(walk.walk.q[:, column]))
    load: joint_loop.Load
    inertia = None
    if isinstance(request.load, MassLoadBody):
        load = joint_loop.PointMassLoad(request.load.mass_kg, request.load.arm_m)
    elif request.load == "gait":
        assert walk is not None
        load = joint_loop.TorqueSeriesLoad(walk.walk.t, walk.torque[:, column])
        # The walk's torque already includes the links' inertia; held past the walk's end.
        inertia = 0.0
    else:
        load = joint_loop.NoLoad()
    result = joint_loop.simulate_joint_loop(
        params,
        gains,
        reference,
        ts_ms=request.ts_ms,
        setpoint_method=request.setpoint.method,
        setpoint_period_ms=request.setpoint.period_ms,
        load=load,
        load_inertia_kgm2=inertia,
    )
    m = result.metrics
    return {
        "joint": request.joint,
        "ts_ms": request.ts_ms or params.controller.ts_ms,
        "gains": {"p": gains.p, "i": gains.i, "d": gains.d},
        "t": result.t_s,
        "setpoint_deg": result.setpoint_deg,
        "response_deg": result.response_deg,
        "measured_deg": result.measured_deg,
        "duty": result.duty,
        "error_deg": result.error_deg,
        "reference_deg": result.reference_deg,
        "metrics": {
            "rms_deg": m.rms_deg,
            "abs_deg": m.abs_deg,
            "max_deg": m.max_deg,
            "delay_s": m.delay_s,
            "raw_rms_deg": m.raw_rms_deg,
        },
        "recommended_ts_ms": {key: list(pair) for key, pair in result.recommended_ts_ms.items()},
        "saturated_fraction": result.saturated_fraction,
        "compiled": joint_loop.COMPILED,
    }


def setpoint_response(
    robot: RobotParameters | None,
    gait: GaitSpec | None,
    period_ms: float,
    method: str,
    output_format: str,
) -> Response:
    """The setpoint table as CSV or as an AVR C header; the flash check in `X-Flash-*` headers."""
    params = robot or default_parameters()
    walk = _walk(robot, gait, setpoints.WALK_RATE_HZ)
    table = setpoints.setpoint_table(
        walk.walk.t,
        walk.walk.q,
        params.actuation.sensor,
        period_ms,
        method,  # type: ignore[arg-type]
    )
    flash = table.flash
    headers = {
        "X-Setpoint-Entries": str(table.entries),
        "X-Flash-Bytes-Per-Joint": str(flash.bytes_per_joint),
        "X-Flash-Fits": "true" if flash.fits else "false",
        "X-Flash-Min-Period-Ms": f"{flash.min_period_ms:g}",
    }
    if flash.warning:
        headers["X-Flash-Warning"] = flash.warning
    if output_format == "c":
        return Response(setpoints.to_c_header(table), media_type=C_MEDIA_TYPE, headers=headers)
    return Response(setpoints.to_csv(table), media_type=CSV_MEDIA_TYPE, headers=headers)


class NonFiniteResultError(BipedWorkbenchError):
    """A result with NaN or Infinity in it: refused (422) rather than sent as null."""


def _first_non_finite(content: Any, seen: set[int] | None = None) -> str | None:
    """Where the first NaN or Infinity in a JSON-bound value is (a path such as
    `.torque[2][4]`), or None.

    Numpy arrays are checked whole; a list or dict shared by many samples (the walk's
    support polygons) is visited once; the path is only spelled out once something is found.
    """
    if isinstance(content, float):
        return None if math.isfinite(content) else ""
    if isinstance(content, np.ndarray | np.floating):
        array = np.asarray(content)
        if array.dtype.kind not in "fc" or np.all(np.isfinite(array)):
            return None
        index = np.argwhere(~np.isfinite(array))[0]
        return "".join(f"[{i}]" for i in index)
    if not isinstance(content, dict | list | tuple):
        return None
    seen = set() if seen is None else seen
    if id(content) in seen:
        return None
    seen.add(id(content))
    if isinstance(content, dict):
        items: Any = content.items()
    else:
        if content and all(isinstance(value, str) for value in content[:1]):
            return None  # lists of names (phase, support) hold no numbers
        items = enumerate(content)
    for key, value in items:
        if id(value) in seen:
            continue  # a shared list already checked (cheaper than the call)
        found = _first_non_finite(value, seen)
        if found is not None:
            return (f".{key}" if isinstance(key, str) else f"[{key}]") + found
    return None


def _serialise_shared_once(content: Any) -> Any:
    """`content` with every list that many entries of a list share replaced by one orjson
    Fragment of its JSON: the walk's support polygon is one of a few lists repeated over
    thousands of samples, and formatting its numbers once each is most of its cost. The
    bytes orjson writes are the same."""
    if isinstance(content, dict):
        return {key: _serialise_shared_once(value) for key, value in content.items()}
    if not (isinstance(content, list) and len(content) > 1 and isinstance(content[0], list)):
        return content
    fragments: dict[int, orjson.Fragment] = {}
    for item in content:
        if id(item) not in fragments:
            fragments[id(item)] = orjson.Fragment(orjson.dumps(item))
    if len(fragments) == len(content):
        return content  # nothing shared
    return [fragments[id(item)] for item in content]


class NumpyJSONResponse(JSONResponse):
    """JSON with numpy arrays, via orjson, which would write NaN as null: refused instead.

    Raises:
        NonFiniteResultError: naming the first non-finite field (the API answers 422).
    """

    media_type = "application/json"

    def render(self, content: Any) -> bytes:
        where = _first_non_finite(content)
        if where is not None:
            raise NonFiniteResultError(
                f"the result has a non-finite value at {where.lstrip('.') or 'top level'}; "
                f"the input is degenerate"
            )
        return orjson.dumps(_serialise_shared_once(content), option=orjson.OPT_SERIALIZE_NUMPY)


class BodySizeLimit:
    """ASGI middleware: a request body over `limit` bytes gets 413 before the app reads it.

    The body is read whole (up to the limit) first, so a chunked body without
    Content-Length is counted too; the app then receives it as one message.
    """

    def __init__(self, app: ASGIApp, limit: int = MAX_BODY_BYTES) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > self.limit):
            await self._refuse(scope, receive, send)
            return
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] != "http.request":
                return  # the client left before sending its body
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.limit:
                await self._refuse(scope, receive, send)
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if replayed:
                return await receive()
            replayed = True
            return {"type": "http.request", "body": b"".join(chunks), "more_body": False}

        await self.app(scope, replay, send)

    async def _refuse(self, scope: Scope, receive: Receive, send: Send) -> None:
        response = JSONResponse(
            status_code=413,
            content={"detail": f"body: request body larger than {self.limit} bytes (1 MiB)"},
        )
        await response(scope, receive, send)


def _json_safe(value: Any) -> Any:
    """A validation error's context made JSON-safe: non-finite floats as text."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, str | int | float | bool) or value is None:
        return value
    return str(value)


_DETAIL = {"application/json": {"schema": {"type": "object", "required": ["detail"]}}}
_REFUSALS: dict[int | str, dict[str, Any]] = {
    400: {"description": "Body that cannot be parsed as JSON", "content": _DETAIL},
    413: {"description": "Request body larger than 1 MiB", "content": _DETAIL},
    422: {"description": "Invalid input, naming the field or critical point", "content": _DETAIL},
}


def _static_dir():
    return resources.files("web_static")


def create_app(scene_ports: Sequence[int] = ()) -> FastAPI:
    """The workbench's FastAPI application: API, OpenAPI docs and the page at `/`.

    Args:
        scene_ports: Ports of the viser servers whose scene the page embeds (relayed at
            `/viser/`, each new tab to the server with the fewest); none serves the API
            without the scene.
    """
    app = FastAPI(
        title="Biped Workbench",
        version=__version__,
        description="The 7-DOF biped of Li (2007): URDF, walk, balance, dynamics and joint loops.",
        default_response_class=NumpyJSONResponse,
    )
    app.add_middleware(BodySizeLimit)
    cache = DescriptionCache()
    default_description = cache.describe(default_parameters())

    @app.exception_handler(BipedWorkbenchError)
    async def _refused(_: Request, error: BipedWorkbenchError) -> JSONResponse:
        return JSONResponse(status_code=422, content={"detail": str(error)})

    @app.exception_handler(RequestValidationError)
    async def _invalid(_: Request, error: RequestValidationError) -> JSONResponse:
        # FastAPI's own handler echoes each input back, which fails on NaN (a 500) and
        # would return a 1 MiB body in full; the location and message name the field.
        detail = [
            {
                "field": ".".join(str(part) for part in item.get("loc", ())[1:]) or "body",
                "type": item.get("type"),
                "loc": _json_safe(item.get("loc", ())),
                "msg": item.get("msg", "").removeprefix("Value error, "),
                **({"ctx": _json_safe(item["ctx"])} if "ctx" in item else {}),
            }
            for item in error.errors()
        ]
        return JSONResponse(status_code=422, content={"detail": detail})

    @app.exception_handler(Exception)
    async def _unexpected(_: Request, error: Exception) -> JSONResponse:
        # A bug, not bad input: still JSON with a detail, and logged by the server.
        return JSONResponse(
            status_code=500,
            content={"detail": f"internal error ({type(error).__name__}); please report it"},
        )

    @app.get("/api/health")
    def health() -> dict[str, str]:
        """Liveness and the package version."""
        return {"status": "ok", "version": __version__}

    @app.get("/api/robot")
    def robot() -> dict:
        """The default parameter table, in the shape `POST /api/robot/urdf` accepts."""
        return default_parameters().to_dict()

    @app.get("/api/robot/urdf", response_class=Response)
    def robot_urdf() -> Response:
        """URDF of the default robot; its meshes are under `meshes/` relative to this URL."""
        return Response(default_description.urdf_xml, media_type=XML_MEDIA_TYPE)

    @app.post("/api/robot/urdf", response_class=Response, responses=_REFUSALS)
    def robot_urdf_from_table(params: Annotated[RobotTable, Body()]) -> Response:
        """URDF of the parameter table in the body (422 naming the field if it is no robot)."""
        return Response(cache.describe(params).urdf_xml, media_type=XML_MEDIA_TYPE)

    @app.get(
        "/api/robot/meshes/{filename}",
        response_class=Response,
        responses={404: {"description": "No such mesh"}},
    )
    def robot_mesh(filename: Annotated[str, Path(max_length=200)]) -> Response:
        """A mesh named by a URDF this server generated recently (binary STL)."""
        data = cache.mesh(filename)
        if data is None:
            raise HTTPException(status_code=404, detail=f"filename: no mesh named {filename!r}")
        return Response(data, media_type=STL_MEDIA_TYPE)

    @app.get("/api/gait/default")
    def gait_default() -> dict:
        """The default gait (Table 4-1 with our support reading), as `POST /api/gait` takes it."""
        return default_gait().to_dict()

    @app.post("/api/gait", response_class=NumpyJSONResponse, responses=_REFUSALS)
    def gait(request: GaitRequest | None = None) -> NumpyJSONResponse:
        """Solve the whole walk: joints, base, feet, CoM, ZMP, polygon, margin, torque, power."""
        request = request or GaitRequest()
        solution = solve_gait(
            request.robot or default_parameters(), request.gait or default_gait(), request.rate_hz
        )
        return NumpyJSONResponse(solution.to_json_dict())

    @app.post("/api/gait/repair", response_class=NumpyJSONResponse, responses=_REFUSALS)
    def gait_repair(request: RepairRequest) -> NumpyJSONResponse:
        """Move the critical-point angles within the bounds to maximise the minimum ZMP margin.

        Slow (about a second per iteration): the panel's "Make it stable" shows progress
        and can be cancelled; this endpoint answers when the search ends.
        """
        settings = RepairSettings(
            bound_deg=request.bound_deg,
            trunk_bound_deg=request.trunk_bound_deg,
            max_iterations=request.max_iterations,
        )
        result = repair_gait(
            request.robot or default_parameters(),
            request.gait or default_gait(),
            settings,
            rate_hz=request.rate_hz,
        )
        return NumpyJSONResponse(result.to_json_dict())

    @app.post("/api/motor-sizing", response_class=NumpyJSONResponse, responses=_REFUSALS)
    def motor_sizing_run(request: GaitRequest | None = None) -> NumpyJSONResponse:
        """Per joint: RMS and peak torque and speed of the walk against the actuator's ratings."""
        request = request or GaitRequest()
        params = request.robot or default_parameters()
        solution = solve_gait(params, request.gait or default_gait(), request.rate_hz)
        return NumpyJSONResponse(motor_sizing_report(params, solution))

    @app.post("/api/joint-loop", response_class=NumpyJSONResponse, responses=_REFUSALS)
    def joint_loop_run(request: JointLoopRequest) -> NumpyJSONResponse:
        """Simulate one joint's microcontroller loop (motor, gearhead, ADC, PWM, digital PID)."""
        return NumpyJSONResponse(run_joint_loop(request))

    @app.get("/api/setpoints.csv", response_class=Response, responses={422: _REFUSALS[422]})
    def setpoints_default(
        period_ms: Annotated[
            float, Query(ge=setpoints.MIN_PERIOD_MS, le=setpoints.MAX_PERIOD_MS)
        ] = 20.0,
        method: Method = "round",
        format: Literal["csv", "c"] = "csv",
    ) -> Response:
        """The default walk's setpoint table (CSV, or the AVR C header with `format=c`)."""
        return setpoint_response(None, None, period_ms, method, format)

    @app.post("/api/setpoints", response_class=Response, responses=_REFUSALS)
    def setpoints_for(request: SetpointsRequest | None = None) -> Response:
        """The setpoint table of the robot and gait in the body."""
        request = request or SetpointsRequest()
        return setpoint_response(
            request.robot, request.gait, request.period_ms, request.method, request.format
        )

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(str(_static_dir().joinpath("index.html")), media_type="text/html")

    if scene_ports:
        from server.viser_proxy import viser_router

        app.include_router(viser_router(scene_ports))
    app.mount("/static", StaticFiles(directory=str(_static_dir())), name="static")
    return app
