"""Benchmark: 30 concurrent sessions editing sliders and playing walks, through the relay.

Starts the real `biped-workbench serve` on a free port of 127.0.0.1 and drives it with
protocol clients (`benchmarks/viser_client.py`) at `ws://127.0.0.1:<port>/viser`, the
address the page's browser uses (the app relays it to the viser server). In one run it
measures, for one session alone and then for 30 at once: the edit-to-update latency (a
change of critical point 4's left-ankle slider until the margin readout's new content
arrives), the playback frames delivered per session and second, and the server process's
CPU and resident memory (from /proc). Prints each figure beside its target.

Run: python benchmarks/bench_load.py [--sessions 30] [--seconds 40]
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import random
import re
import shutil
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from harness import descendants, free_port, wait_until_serving
from viser_client import ViserClient, percentile

EDIT_FOLDER = "Critical point 4 — 32/25"
EDIT_LABEL = "θ1' left ankle (°)"
EDIT_VALUES = (11.0, 12.0)  # both reachable; the readout's margin differs between them
UPDATE_TIMEOUT_S = 30.0
P95_RATIO_TARGET = 3.0
RSS_TARGET_BYTES = 1.5 * 2**30
FPS_TARGET = 25.0
CLK_TCK = os.sysconf("SC_CLK_TCK")


@dataclass
class ProcessSample:
    """CPU time, resident memory and thread count of a process and its descendants."""

    wall_s: float
    cpu_s: float
    rss_bytes: int
    threads: int
    processes: int = 1


def _sample_one(pid: int) -> tuple[float, int, int]:
    stat = Path(f"/proc/{pid}/stat").read_text()
    fields = stat[stat.rindex(")") + 2 :].split()
    cpu_s = (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime (fields 14, 15)
    rss_bytes = threads = 0
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            rss_bytes = int(line.split()[1]) * 1024
        elif line.startswith("Threads:"):
            threads = int(line.split()[1])
    return cpu_s, rss_bytes, threads


def sample_process(pid: int) -> ProcessSample:
    """The server's whole process tree: /proc/<pid>/stat (utime + stime) and /status (VmRSS,
    Threads) summed over the server and its descendants."""
    cpu_s, rss_bytes, threads = _sample_one(pid)
    processes = 1
    for child in descendants(pid):
        try:
            c, r, t = _sample_one(child)
        except OSError:
            continue
        cpu_s, rss_bytes, threads, processes = cpu_s + c, rss_bytes + r, threads + t, processes + 1
    return ProcessSample(time.monotonic(), cpu_s, rss_bytes, threads, processes)


def session_threads(pid: int) -> int | None:
    """Threads named `solve-*` or `joint-loop` (two per session) in the process and its
    descendants (the scene processes), or None.

    Python threads' names are not the kernel's, so they are read from outside with
    `py-spy dump` (ptrace; None when py-spy is missing or not permitted).
    """
    py_spy = shutil.which("py-spy") or str(Path(sys.executable).parent / "py-spy")
    count = 0
    for index, one in enumerate([pid, *descendants(pid)]):
        try:
            out = subprocess.run(
                [py_spy, "dump", "--pid", str(one)], capture_output=True, text=True, timeout=30
            )
        except (OSError, subprocess.TimeoutExpired):
            return None
        if out.returncode != 0:
            if index == 0:
                return None
            continue  # a child that has just ended, or is no Python process
        names = re.findall(r'^Thread \d+ \([^)]*\): "([^"]*)"', out.stdout, flags=re.MULTILINE)
        count += sum(1 for name in names if name.startswith("solve-") or name == "joint-loop")
    return count


class WorkbenchProcess:
    """The real `biped-workbench serve` on a free port of 127.0.0.1, as a context manager."""

    def __init__(self) -> None:
        self.port = free_port()
        self.process: subprocess.Popen | None = None

    @property
    def pid(self) -> int:
        assert self.process is not None
        return self.process.pid

    @property
    def relay_url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/viser"

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def __enter__(self) -> WorkbenchProcess:
        executable = shutil.which("biped-workbench") or str(
            Path(sys.executable).parent / "biped-workbench"
        )
        self.process = subprocess.Popen(
            [executable, "serve", "--host", "127.0.0.1", "--port", str(self.port)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        try:
            wait_until_serving(f"http://127.0.0.1:{self.port}", self.process)
        except RuntimeError:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *_) -> None:
        if self.process is None:
            return
        self.process.terminate()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()

    def stderr_tail(self, limit: int = 4000) -> str:
        """What the server wrote to stderr (only once it has exited)."""
        if self.process is None or self.process.stderr is None or self.alive():
            return ""
        return self.process.stderr.read().decode(errors="replace")[-limit:]


@dataclass
class SessionRun:
    """What one client measured."""

    latencies_s: list[float] = field(default_factory=list)
    fps: float = 0.0
    errors: list[str] = field(default_factory=list)


async def open_sessions(
    url: str, count: int, timeout_s: float
) -> list[tuple[ViserClient, str, str]]:
    """Connect `count` clients; for each, its readout uuid and the edited slider's uuid."""

    async def one() -> tuple[ViserClient, str, str]:
        client = ViserClient(url)
        await client.connect()
        readout = await client.wait_ready(timeout_s)
        await client.wait_until(lambda: _has_slider(client), timeout_s)
        return client, readout, client.find(EDIT_LABEL, EDIT_FOLDER).uuid

    return list(await asyncio.gather(*(one() for _ in range(count))))


def _has_slider(client: ViserClient) -> bool:
    try:
        client.find(EDIT_LABEL, EDIT_FOLDER)
    except KeyError:
        return False
    return True


async def drive(
    client: ViserClient,
    readout: str,
    slider: str,
    seconds: float,
    pause_s: tuple[float, float],
    seed: int,
) -> SessionRun:
    """Edit the slider, wait for the readout, pause (a student's think time); for `seconds`."""
    rng = random.Random(seed)
    run = SessionRun()
    await asyncio.sleep(rng.uniform(*pause_s))  # so thirty students do not edit in lockstep
    frames0, start = client.frames, time.monotonic()
    k = 0
    while time.monotonic() - start < seconds:
        value = EDIT_VALUES[k % 2]
        k += 1
        try:
            run.latencies_s.append(
                await client.edit_until_update(slider, value, readout, UPDATE_TIMEOUT_S)
            )
        except TimeoutError:
            run.latencies_s.append(math.inf)  # counted in the percentiles, as "never"
            run.errors.append(f"no readout update within {UPDATE_TIMEOUT_S:.0f} s")
        except Exception as error:  # a closed connection ends this session's run
            run.errors.append(f"{type(error).__name__}: {error}")
            break
        await asyncio.sleep(rng.uniform(*pause_s))
    run.fps = (client.frames - frames0) / (time.monotonic() - start)
    if client.closed_reason:
        run.errors.append(client.closed_reason)
    return run


async def phase(
    server: WorkbenchProcess, sessions: int, seconds: float, pause_s: tuple[float, float]
) -> dict:
    """Open `sessions` clients, drive them together for `seconds`, close them; the figures."""
    clients = await open_sessions(server.relay_url, sessions, timeout_s=180.0)
    before = sample_process(server.pid)
    samples = [before]
    runs_task = asyncio.gather(
        *(
            drive(client, readout, slider, seconds, pause_s, seed)
            for seed, (client, readout, slider) in enumerate(clients)
        )
    )
    while not runs_task.done():
        await asyncio.wait([runs_task], timeout=1.0)
        if server.alive():
            samples.append(sample_process(server.pid))
    runs: list[SessionRun] = runs_task.result()
    for client, _, _ in clients:
        await client.close()
    after = samples[-1]
    latencies = [s for run in runs for s in run.latencies_s]
    return {
        "sessions": sessions,
        "edits": len(latencies),
        "median_ms": 1000 * percentile(latencies, 50),
        "p95_ms": 1000 * percentile(latencies, 95),
        "fps": [run.fps for run in runs],
        "cpu_percent": 100 * (after.cpu_s - before.cpu_s) / (after.wall_s - before.wall_s),
        "rss_peak_bytes": max(s.rss_bytes for s in samples),
        "threads": after.threads,
        "errors": [e for run in runs for e in run.errors],
    }


async def measure(sessions: int, seconds: float, single_seconds: float) -> dict:
    with WorkbenchProcess() as server:
        idle = sample_process(server.pid)
        single = await phase(server, 1, single_seconds, pause_s=(0.3, 0.6))
        many = await phase(server, sessions, seconds, pause_s=(0.5, 1.5))
        await asyncio.sleep(3.0)  # the sessions' threads end within a second of a disconnect
        left = sample_process(server.pid)
        alive = server.alive()
        return {
            "path": server.relay_url,
            "idle": idle,
            "single": single,
            "many": many,
            "left": left,
            "alive": alive,
            "stderr": server.stderr_tail(),
        }


def report(result: dict) -> bool:
    single, many = result["single"], result["many"]
    mib = 2**20
    ratio = many["p95_ms"] / single["p95_ms"]
    fps = many["fps"]
    rss_ok = many["rss_peak_bytes"] < RSS_TARGET_BYTES
    errors = single["errors"] + many["errors"] + ([] if result["alive"] else ["server exited"])
    print(f"path measured: {result['path']} (the app's relay, as the browser connects)")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    print(
        f"server CPU and RSS: summed over its {result['idle'].processes} process(es), the server"
        " and any it started (pages they share counted in each)"
    )
    for name, figures in (("1 session", single), (f"{many['sessions']} sessions", many)):
        print(
            f"{name:>12}: edit-to-update median {figures['median_ms']:7.1f} ms, "
            f"p95 {figures['p95_ms']:7.1f} ms over {figures['edits']} edits; "
            f"frames/s per session median {statistics.median(figures['fps']):5.1f} "
            f"(min {min(figures['fps']):5.1f}); server CPU {figures['cpu_percent']:5.0f} %, "
            f"RSS peak {figures['rss_peak_bytes'] / mib:6.0f} MiB"
        )
    print(
        f"p95 ratio {many['sessions']} sessions / 1: {ratio:5.2f}   target ≤ {P95_RATIO_TARGET:g}: "
        + ("met" if ratio <= P95_RATIO_TARGET else "NOT met")
    )
    print(
        f"RSS peak {many['rss_peak_bytes'] / mib:.0f} MiB   target < 1536 MiB: "
        + ("met" if rss_ok else "NOT met")
    )
    print(
        f"frames/s per session at {many['sessions']} sessions, median {statistics.median(fps):.1f}"
        f" (min {min(fps):.1f})   reference ≥ {FPS_TARGET:g} (one tab's target)"
    )
    print(
        f"errors: {len(errors)}   target 0: "
        + ("met" if not errors else "NOT met")
        + "".join(f"\n  {e}" for e in sorted(set(errors))[:10])
    )
    print(
        f"server after the clients left: threads {result['left'].threads} "
        f"(idle before any session: {result['idle'].threads}), "
        f"RSS {result['left'].rss_bytes / mib:.0f} MiB (idle {result['idle'].rss_bytes / mib:.0f} MiB)"
    )
    if result["stderr"]:
        print("server stderr:\n" + result["stderr"])
    return ratio <= P95_RATIO_TARGET and rss_ok and not errors


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=30)
    parser.add_argument("--seconds", type=float, default=40.0, help="the concurrent phase")
    parser.add_argument("--single-seconds", type=float, default=15.0)
    args = parser.parse_args()
    result = asyncio.run(measure(args.sessions, args.seconds, args.single_seconds))
    return 0 if report(result) else 1


if __name__ == "__main__":
    sys.exit(main())
