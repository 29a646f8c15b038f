"""What the benchmarks, the tests and the screenshot share: Chromium, a free port, a process's
descendants."""

from __future__ import annotations

import socket
import subprocess
import time
import urllib.request
from pathlib import Path

# Debian's Chromium (`apt-get install chromium`), headless, without a GPU or a profile's
# background traffic.
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def free_port() -> int:
    """A TCP port of 127.0.0.1 that nothing listens on (at the moment of asking)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def wait_until_serving(url: str, process: subprocess.Popen, timeout_s: float = 60.0) -> None:
    """Return once `url`/api/health answers.

    Raises:
        RuntimeError: the process exited, or nothing answered within `timeout_s`.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            urllib.request.urlopen(f"{url}/api/health", timeout=2).read()
            return
        except OSError:
            if time.monotonic() > deadline or process.poll() is not None:
                raise RuntimeError(f"biped-workbench serve did not start at {url}") from None
            time.sleep(0.3)


def descendants(pid: int) -> list[int]:
    """Every process below `pid`, so that work moved to a child process is still counted."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:  # the process ended meanwhile
            continue
        ppid = int(stat[stat.rindex(")") + 2 :].split()[1])
        children.setdefault(ppid, []).append(int(entry.name))
    found, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found
