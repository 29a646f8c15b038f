"""Benchmark: solving the default walk, against pinocchio's floor, in process and over HTTP.

Prints, for 100 Hz and 1 kHz: the median time of `solve_gait`, the time pinocchio alone
takes for `rnea` plus `centerOfMass` over the same samples (the floor; the two run in
turns), their ratio (target ≤ 1.5), and the time of `POST /api/gait` on a real uvicorn server on loopback,
JSON included (target ≤ 2× the floor).

Run: python benchmarks/bench_walk.py [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pinocchio as pin
import uvicorn
from fastapi import FastAPI
from fastapi.responses import Response

from robot_description import JOINT_NAMES, default_parameters
from server.api import NumpyJSONResponse
from server.dynamics import floating_base_state
from server.gait_spec import default_gait
from server.solver import robot_model, solve_gait

sys.path.insert(0, str(Path(__file__).resolve().parent))

from harness import free_port, wait_until_serving


def median_time(function, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def interleaved_medians(first, second, repeats: int) -> tuple[float, float]:
    """Median times of two functions run in turns, so that a machine getting busier or
    quieter during the run moves both alike (each is run once first, to warm up)."""
    first(), second()
    times: tuple[list[float], list[float]] = ([], [])
    for _ in range(repeats):
        for function, out in ((first, times[0]), (second, times[1])):
            start = time.perf_counter()
            function()
            out.append(time.perf_counter() - start)
    return statistics.median(times[0]), statistics.median(times[1])


def pinocchio_floor(params, rate_hz: float):
    """A function running rnea + centerOfMass for every sample of the walk, nothing else."""
    model = robot_model(params).pin_model
    data = model.createData()
    walk = solve_gait(params, default_gait(), rate_hz).walk
    n = len(walk.t)
    _, _, _, _, _, v_local, a_local = floating_base_state(walk)
    q = np.tile(pin.neutral(model), (n, 1))
    v = np.zeros((n, model.nv))
    a = np.zeros((n, model.nv))
    q[:, :3] = np.stack([walk.hip_xz[:, 0], np.zeros(n), walk.hip_xz[:, 1]], -1)
    q[:, 4], q[:, 6] = np.sin(walk.pelvis_pitch / 2), np.cos(walk.pelvis_pitch / 2)
    v[:, :3], v[:, 4] = v_local, walk.pelvis_pitch_dot
    a[:, :3], a[:, 4] = a_local, walk.pelvis_pitch_ddot
    for k, name in enumerate(JOINT_NAMES):
        joint = model.joints[model.getJointId(name)]
        q[:, joint.idx_q], v[:, joint.idx_v], a[:, joint.idx_v] = (
            walk.q[:, k],
            walk.qd[:, k],
            walk.qdd[:, k],
        )

    def floor():
        for i in range(n):
            pin.rnea(model, data, q[i], v[i], a[i])
            pin.centerOfMass(model, data, q[i])

    return floor


def http_times(rates, repeats: int) -> dict[float, float]:
    port = free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "server.cli", "serve", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        url = f"http://127.0.0.1:{port}"
        wait_until_serving(url, server)
        results = {}
        for rate in rates:
            body = json.dumps({"rate_hz": rate}).encode()

            def post(body=body):
                request = urllib.request.Request(
                    f"{url}/api/gait", data=body, headers={"Content-Type": "application/json"}
                )
                with urllib.request.urlopen(request, timeout=60) as response:
                    response.read()  # the bytes arrive; parsing them is the client's cost

            post()
            results[rate] = median_time(post, repeats)
        return results
    finally:
        server.terminate()
        server.wait(timeout=10)


def http_parts(params, gait, rate_hz: float, repeats: int) -> tuple[float, float, int]:
    """Where the HTTP time beyond the solve goes: rendering the response (the API's own
    `NumpyJSONResponse`, non-finite scan included) and moving those bytes over loopback
    (the same bytes served ready-made by a bare uvicorn app in a thread of this process)."""
    solution = solve_gait(params, gait, rate_hz)
    render = median_time(lambda: NumpyJSONResponse(solution.to_json_dict()), repeats)
    body = NumpyJSONResponse(solution.to_json_dict()).body
    app = FastAPI()
    # GET, no request body: a body the handler never reads makes uvicorn close the connection
    # after the response, and the reset could cut a 45 MB response short at the client.
    app.get("/bytes")(lambda: Response(body, media_type="application/json"))
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        while not server.started:
            time.sleep(0.05)

        def post():
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/bytes", timeout=60) as response:
                response.read()

        post()
        transport = median_time(post, repeats)
    finally:
        server.should_exit = True
        thread.join(timeout=10)
    return render, transport, len(body)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    params, gait = default_parameters(), default_gait()
    solve_gait(params, gait, 100.0)  # build and cache the models
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    )
    rates = (100.0, 1000.0)
    http = http_times(rates, max(3, args.repeats // 2))
    for rate in rates:
        solve, floor = interleaved_medians(
            lambda rate=rate: solve_gait(params, gait, rate),
            pinocchio_floor(params, rate),
            args.repeats,
        )
        n = round(gait.duration_s * rate) + 1
        print(
            f"walk {rate:6.0f} Hz ({n} samples): solve {solve * 1e3:7.1f} ms | pinocchio floor "
            f"(rnea + centerOfMass) {floor * 1e3:7.1f} ms | ratio {solve / floor:4.2f} (target ≤ 1.5) | "
            f"HTTP POST /api/gait {http[rate] * 1e3:7.1f} ms, ratio {http[rate] / floor:4.2f} (target ≤ 2)"
        )
        render, transport, size = http_parts(params, gait, rate, args.repeats)
        print(
            f"    of the HTTP time: rendering the JSON {render * 1e3:.1f} ms, moving its "
            f"{size / 1e6:.1f} MB over loopback {transport * 1e3:.1f} ms"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
