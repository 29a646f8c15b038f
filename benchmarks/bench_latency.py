"""Benchmark: the workbench's edit-to-update latency against a trivial viser slider round trip.

Both are measured the same way, in the same run, by the same protocol client
(`benchmarks/viser_client.py`): the time from sending a slider's new value until the
markdown it updates arrives with new content. The trivial server is a bare
`viser.ViserServer` with one slider whose callback rewrites one markdown, in its own
process like the workbench. The workbench is measured through its relay
(`ws://127.0.0.1:<port>/viser`, the browser's path) and directly at its viser port.
Target: workbench (relay) median at most 1.5× the trivial one.

Run: python benchmarks/bench_latency.py [--edits 40]
"""

from __future__ import annotations

import argparse
import asyncio
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_load import EDIT_VALUES, WorkbenchProcess, free_port, open_sessions
from harness import descendants
from viser_client import ViserClient, percentile

RATIO_TARGET = 1.5
TRIVIAL_PREFIX = "trivial value"


def serve_trivial(port: int, flush: bool) -> None:
    """A bare viser server: one slider, one markdown its callback rewrites (and, with
    `flush`, sends at once, as the workbench sends an edit's answer)."""
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)

    @server.on_client_connect
    def _(client: viser.ClientHandle) -> None:
        slider = client.gui.add_slider("x", min=0.0, max=100.0, step=0.1, initial_value=0.0)
        text = client.gui.add_markdown(f"{TRIVIAL_PREFIX} {slider.value:.1f}")

        @slider.on_update
        def _(_) -> None:
            text.content = f"{TRIVIAL_PREFIX} {slider.value:.1f}"
            if flush:
                client.flush()

    while True:
        time.sleep(3600)


async def _latencies(client: ViserClient, slider: str, readout: str, edits: int) -> list[float]:
    out = []
    for k in range(edits + 2):
        seconds = await client.edit_until_update(slider, EDIT_VALUES[k % 2], readout, 30.0)
        if k >= 2:  # the first two warm the path
            out.append(seconds)
        await asyncio.sleep(0.2)
    return out


async def trivial_latencies(edits: int, flush: bool) -> list[float]:
    port = free_port()
    process = subprocess.Popen(
        [sys.executable, __file__, "--trivial-server", str(port)] + (["--flush"] if flush else []),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.2)
        client = ViserClient(f"ws://127.0.0.1:{port}")
        await client.connect()
        await client.wait_until(lambda: client.markdown_uuid(TRIVIAL_PREFIX) is not None, 30)
        readout = client.markdown_uuid(TRIVIAL_PREFIX)
        assert readout is not None
        slider = client.find("x").uuid
        try:
            return await _latencies(client, slider, readout, edits)
        finally:
            await client.close()
    finally:
        process.terminate()
        process.wait(timeout=10)


def viser_port(server: WorkbenchProcess) -> int:
    """A viser port of the workbench: a socket its scene processes listen on (from ss)."""
    out = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True, check=True).stdout
    tree = {server.pid, *descendants(server.pid)}
    ports = {
        int(port)
        for line in out.splitlines()
        if any(f"pid={pid}," in line for pid in tree)
        for port in re.findall(r"127\.0\.0\.1:(\d+)", line)
    }
    return min(ports - {server.port})


async def workbench_latencies(edits: int) -> tuple[list[float], list[float]]:
    with WorkbenchProcess() as server:
        results = []
        for url in (server.relay_url, f"ws://127.0.0.1:{viser_port(server)}"):
            ((client, readout, slider),) = await open_sessions(url, 1, timeout_s=120.0)
            try:
                results.append(await _latencies(client, slider, readout, edits))
            finally:
                await client.close()
            await asyncio.sleep(1.5)  # the session's threads end before the next one starts
        return results[0], results[1]


def summary(values: list[float]) -> tuple[float, float]:
    return 1000 * percentile(values, 50), 1000 * percentile(values, 95)


async def measure(edits: int) -> dict:
    trivial = await trivial_latencies(edits, flush=False)
    flushed = await trivial_latencies(edits, flush=True)
    relay, direct = await workbench_latencies(edits)
    return {
        "trivial": summary(trivial),
        "flushed": summary(flushed),
        "relay": summary(relay),
        "direct": summary(direct),
    }


def report(figures: dict) -> bool:
    for name, label in (
        ("trivial", "bare viser, one slider → one markdown"),
        ("flushed", "the same, flushing its update"),
        ("direct", "workbench at its viser port"),
        ("relay", "workbench through the relay /viser (browser path)"),
    ):
        median, p95 = figures[name]
        print(f"{label:>52}: median {median:7.1f} ms, p95 {p95:7.1f} ms")
    ratio = figures["relay"][0] / figures["trivial"][0]
    print(
        f"edit-to-update, workbench (relay) / trivial viser, medians: {ratio:6.2f}×   "
        f"target ≤ {RATIO_TARGET:g}×: " + ("met" if ratio <= RATIO_TARGET else "NOT met")
    )
    # Like for like: both send their update at once. What the workbench itself adds.
    print(
        "edit-to-update, workbench (relay) / trivial viser flushing too, medians: "
        f"{figures['relay'][0] / figures['flushed'][0]:6.2f}×   (for comparison)"
    )
    return ratio <= RATIO_TARGET


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--edits", type=int, default=40)
    parser.add_argument("--trivial-server", type=int, metavar="PORT", help=argparse.SUPPRESS)
    parser.add_argument("--flush", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.trivial_server:
        serve_trivial(args.trivial_server, args.flush)
        return 0
    return 0 if report(asyncio.run(measure(args.edits))) else 1


if __name__ == "__main__":
    sys.exit(main())
