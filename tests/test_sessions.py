"""Sessions under protocol clients: isolation between tabs and cleanup when a tab leaves."""

from __future__ import annotations

import asyncio
import sys
import threading
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from viser_client import ViserClient

from server.scene import Workbench

FOLDER = "Critical point 4 — 32/25"
LABEL = "θ1' left ankle (°)"
READOUT = "**Minimum stability margin:**"


@pytest.fixture(scope="module")
def workbench():
    workbench = Workbench(host="127.0.0.1", port=0)
    yield workbench
    workbench.stop()


async def _open(workbench: Workbench) -> tuple[ViserClient, str, int]:
    """A connected client, its readout's uuid and its session's client id."""
    known = set(workbench.sessions)
    client = ViserClient(f"ws://127.0.0.1:{workbench.port}")
    await client.connect()
    readout = await client.wait_ready(timeout_s=60)
    await client.wait_until(lambda: any(e.label == LABEL for e in client.elements.values()), 30)
    deadline = time.monotonic() + 10  # the session is registered once its panel is built
    while not set(workbench.sessions) - known and time.monotonic() < deadline:
        await asyncio.sleep(0.05)
    (client_id,) = set(workbench.sessions) - known
    return client, readout, client_id


def _solve_threads() -> set[str]:
    return {t.name for t in threading.enumerate() if t.name.startswith("solve-")}


def test_an_edit_changes_only_its_own_sessions_readout(workbench):
    """Client A's slider edit re-solves A's walk; B's readout, slider and gait stay as they were."""

    async def run() -> None:
        a, readout_a, id_a = await _open(workbench)
        b, readout_b, id_b = await _open(workbench)
        try:
            before_b = b.markdown[readout_b]
            slider_a = a.find(LABEL, FOLDER).uuid
            await a.edit_until_update(slider_a, 6.0, readout_a, timeout_s=30)
            await asyncio.sleep(1.0)
            assert b.markdown[readout_b] == before_b
            assert b.find(LABEL, FOLDER).value == pytest.approx(11.5)
            assert workbench.sessions[id_a].gait.critical_points[3].theta_deg[0] == 6.0
            assert workbench.sessions[id_b].gait.critical_points[3].theta_deg[0] == 11.5
        finally:
            await a.close()
            await b.close()

    asyncio.run(run())


def test_a_closed_client_leaves_no_session_and_no_solve_thread(workbench):
    """After a client disconnects, its session is removed and its solve thread has ended."""

    async def run() -> None:
        stays, _, id_stays = await _open(workbench)
        leaves, _, id_leaves = await _open(workbench)
        assert f"solve-{id_leaves}" in _solve_threads()
        await leaves.close()
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and (
            id_leaves in workbench.sessions or f"solve-{id_leaves}" in _solve_threads()
        ):
            await asyncio.sleep(0.1)
        try:
            assert id_leaves not in workbench.sessions
            assert f"solve-{id_leaves}" not in _solve_threads()
            assert id_stays in workbench.sessions
        finally:
            await stays.close()

    asyncio.run(run())


def test_edits_of_many_sessions_are_solved_one_at_a_time_and_all_arrive(workbench, monkeypatch):
    """Four clients editing at once: never more than SOLVE_SLOTS solves run together, every
    edit's readout arrives, and playback is told an edit is busy only while one is."""
    import server.scene as scene

    running, most = [0], [0]
    lock = threading.Lock()
    real_solve = scene.solve_gait

    def counted_solve(*args, **kwargs):
        with lock:
            running[0] += 1
            most[0] = max(most[0], running[0])
        try:
            return real_solve(*args, **kwargs)
        finally:
            with lock:
                running[0] -= 1

    async def run() -> None:
        clients = [await _open(workbench) for _ in range(4)]
        monkeypatch.setattr(scene, "solve_gait", counted_solve)
        try:
            assert not workbench.edits.busy
            edits = [
                client.edit_until_update(client.find(LABEL, FOLDER).uuid, value, readout, 60)
                for (client, readout, _), value in zip(clients, (6.0, 7.0, 8.0, 9.0), strict=True)
            ]
            latencies = await asyncio.gather(*edits)
            assert all(latency < 60 for latency in latencies)
            await asyncio.sleep(0.5)
            assert not workbench.edits.busy
        finally:
            for client, _, _ in clients:
                await client.close()

    asyncio.run(run())
    assert 1 <= most[0] <= scene.SOLVE_SLOTS


def test_the_scene_markers_follow_the_walk_and_keep_their_nodes(workbench):
    """Frame by frame across a foot's landing, the support polygon shows that sample's
    polygon in its margin's colour, the CoM line and the ZMP trail are those of the sample,
    and the trail and the polygon (while it stays the same) keep their scene nodes."""
    import numpy as np

    from server.scene import SCENE_RATE_HZ, margin_colour

    async def run() -> None:
        client, _, client_id = await _open(workbench)
        try:
            session = workbench.sessions[client_id]
            session.playing = False
            await asyncio.sleep(0.3)  # playback has posed its last frame
            s, view = session.solution, session.view
            polygons = s.support_polygon
            # A support change well after the first 3 s, so the trail has its full length.
            change = next(
                i
                for i in range(int(4 * SCENE_RATE_HZ), len(polygons) - 1)
                if polygons[i + 1] is not polygons[i]
            )
            trails, polygon_nodes = [], {}  # the handles themselves: an id can be reused
            for i in range(change - 12, change + 12):
                view.show(s, i)
                expected = polygons[i]
                np.testing.assert_allclose(view._polygon.vertices[:, :2], expected, atol=1e-6)
                assert tuple(view._polygon.color) == margin_colour(s.margin[i])
                polygon_nodes.setdefault(id(expected), []).append(view._polygon)
                np.testing.assert_allclose(view._com_line.position, s.com[i], atol=1e-6)
                height = view._com_line.points[0, 1, 2]
                assert height == pytest.approx(-round(1000 * s.com[i, 2]) / 1000, abs=1e-6)
                if view._frame % 3 == 0:  # the frames that redraw the trail
                    start = max(0, i - int(3.0 * SCENE_RATE_HZ))
                    zmp = s.zmp[start : i + 1 : 3]
                    np.testing.assert_allclose(view._trail.points[:, 0, :2], zmp[:-1], atol=1e-6)
                    np.testing.assert_allclose(view._trail.points[:, 1, :2], zmp[1:], atol=1e-6)
                    trails.append(view._trail)
            assert len(trails) >= 4 and all(trail is trails[0] for trail in trails)
            assert len(polygon_nodes) >= 2  # the change was crossed
            assert all(all(n is nodes[0] for n in nodes) for nodes in polygon_nodes.values())
        finally:
            await client.close()

    asyncio.run(run())


def test_the_relay_sends_each_new_tab_to_the_scene_with_the_fewest(workbench):
    """Two scene servers behind the app's relay: two tabs land one on each, and after the
    second leaves, the next tab goes where it left (not to the next scene in turn)."""
    import socket

    import uvicorn

    from server.api import create_app

    other = Workbench(host="127.0.0.1", port=0)
    scenes = [workbench, other]
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    app = create_app(scene_ports=[s.port for s in scenes])
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()

    async def tab() -> ViserClient:
        client = ViserClient(f"ws://127.0.0.1:{port}/viser")
        await client.connect()
        await client.wait_ready(timeout_s=60)
        return client

    async def counts(total: int) -> list[int]:
        """Tabs per scene once `total` are open (a tab registers once its panel is built)."""
        deadline = time.monotonic() + 20
        while sum(len(s.sessions) for s in scenes) != total and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        return [len(s.sessions) for s in scenes]

    async def run() -> None:
        assert await counts(0) == [0, 0]
        first = await tab()
        second = await tab()
        try:
            assert await counts(2) == [1, 1]
            await second.close()
            left = await counts(1)
            assert sorted(left) == [0, 1]
            third = await tab()  # not simply the next in turn: the scene the second left
            assert await counts(2) == [1, 1]
            await third.close()
        finally:
            await first.close()

    try:
        deadline = time.monotonic() + 30
        while not server.started and time.monotonic() < deadline:
            time.sleep(0.05)
        asyncio.run(run())
    finally:
        server.should_exit = True
        thread.join(timeout=10)
        other.stop()
