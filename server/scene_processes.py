"""The scene's viser servers, each in a process of its own, so a class uses every core.

One Python process runs one thread at a time under its GIL: thirty sessions' solves,
panels and playback shared a single core while the machine's others idled. Each scene
process here is a whole `Workbench` (viser server, sessions, playback) on its own port of
the same host; the app's relay sends each new browser tab to the one with the fewest tabs.
A scene process ends when the `serve` process that started it does: it waits on a pipe
whose other end only that parent holds.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
from multiprocessing.connection import Connection

STARTUP_TIMEOUT_S = 300.0


def _serve_scene(host: str, parent: Connection) -> None:
    """A scene process: a warmed-up Workbench on a free port, until the parent goes."""
    # Ctrl-C in a terminal reaches the whole process group: serve stops its scene processes.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from server.cli import freeze_startup_objects
    from server.scene import Workbench

    workbench = Workbench(host=host, port=0)
    freeze_startup_objects()
    parent.send(workbench.port)
    with contextlib.suppress(EOFError, OSError):
        parent.recv()  # nothing is ever sent: this raises EOFError once the parent has ended
    workbench.stop()
    os._exit(0)


class SceneProcesses:
    """`count` scene processes on `host`, started and warmed up; `ports` lists theirs."""

    def __init__(self, host: str, count: int) -> None:
        context = multiprocessing.get_context("spawn")  # a fresh interpreter, no copied threads
        self._pipes: list[Connection] = []
        self._processes = []
        for index in range(count):
            ours, theirs = context.Pipe()
            process = context.Process(
                target=_serve_scene, args=(host, theirs), name=f"scene-{index}", daemon=True
            )
            process.start()
            theirs.close()
            self._pipes.append(ours)
            self._processes.append(process)
        self.ports = []
        for pipe, process in zip(self._pipes, self._processes, strict=True):
            if not pipe.poll(STARTUP_TIMEOUT_S):
                self.stop()
                raise RuntimeError(f"{process.name} did not start within {STARTUP_TIMEOUT_S} s")
            self.ports.append(int(pipe.recv()))

    def stop(self) -> None:
        for pipe in self._pipes:
            pipe.close()
        for process in self._processes:
            process.join(timeout=10)
            if process.is_alive():
                process.terminate()
