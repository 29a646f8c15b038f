"""What `biped-workbench serve` exposes: every listening socket follows --host."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from server.cli import SCENE_PROCESSES

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from harness import descendants


def _command() -> list[str]:
    return [shutil.which("biped-workbench") or str(Path(sys.executable).parent / "biped-workbench")]


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _listening(pid: int) -> set[tuple[str, int]]:
    """(address, port) of every TCP socket the process or its descendants listen on."""
    inodes = set()
    for one in [pid, *descendants(pid)]:
        with contextlib.suppress(OSError):  # a process that ended meanwhile
            for fd in Path(f"/proc/{one}/fd").iterdir():
                try:
                    target = os.readlink(fd)
                except OSError:
                    continue
                if target.startswith("socket:["):
                    inodes.add(target[8:-1])
    found = set()
    for table in ("tcp", "tcp6"):
        for line in Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state != "0A" or inode not in inodes:  # 0A: LISTEN
                continue
            address_hex, port_hex = local.split(":")
            raw = bytes.fromhex(address_hex)
            if table == "tcp":
                address = socket.inet_ntop(socket.AF_INET, raw[::-1])
            else:
                words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
                address = socket.inet_ntop(socket.AF_INET6, words)
            found.add((address, int(port_hex, 16)))
    return found


def _serve_and_list(extra: list[str]) -> tuple[int, set[tuple[str, int]]]:
    port = _free_port()
    process = subprocess.Popen(
        [*_command(), "serve", "--port", str(port), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        deadline = time.monotonic() + 180  # the scene processes warm up before the app listens
        while True:
            sockets = _listening(process.pid)
            if len(sockets) >= 1 + SCENE_PROCESSES and any(p == port for _, p in sockets):
                return port, sockets
            assert process.poll() is None, "serve exited"
            assert time.monotonic() < deadline, f"listening only on {sockets}"
            time.sleep(0.2)
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


@pytest.mark.parametrize(("extra", "host"), [([], "127.0.0.1"), (["--host", "0.0.0.0"], "0.0.0.0")])
def test_every_listening_socket_follows_the_host_setting(extra, host):
    """Every listening socket of serve (uvicorn's, and each scene process's viser server)
    binds 127.0.0.1 by default and 0.0.0.0 with --host 0.0.0.0."""
    port, sockets = _serve_and_list(extra)
    assert (host, port) in sockets
    assert len(sockets) == 1 + SCENE_PROCESSES, sockets
    assert {address for address, _ in sockets} == {host}
