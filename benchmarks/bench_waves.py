"""Benchmark: waves of a class's tabs opening and leaving; does the server's memory level off?

Starts the real `biped-workbench serve` (as `bench_load.py` does), then, wave after wave,
opens `--sessions` protocol clients through the relay, closes them all, and prints the
resident memory summed over the server's process tree with the tabs open and a few seconds
after they have left. Memory that returns to a level, wave after wave, is held by the
allocators and caches; memory that keeps climbing by the same amount is a leak.

Run: python benchmarks/bench_waves.py [--sessions 30] [--waves 7]
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_load import WorkbenchProcess, open_sessions, sample_process

SETTLE_S = 4.0  # a tab's session threads end, and its memory is freed, within a second or two


async def waves(sessions: int, count: int) -> None:
    mib = 2**20
    with WorkbenchProcess() as server:
        print(f"idle: {sample_process(server.pid).rss_bytes / mib:.0f} MiB")
        for wave in range(1, count + 1):
            clients = await open_sessions(server.relay_url, sessions, timeout_s=180.0)
            open_rss = sample_process(server.pid).rss_bytes
            for client, _, _ in clients:
                await client.close()
            await asyncio.sleep(SETTLE_S)
            left_rss = sample_process(server.pid).rss_bytes
            print(
                f"wave {wave}: {sessions} tabs open {open_rss / mib:.0f} MiB, "
                f"after they left {left_rss / mib:.0f} MiB"
            )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=30)
    parser.add_argument("--waves", type=int, default=7)
    args = parser.parse_args()
    asyncio.run(waves(args.sessions, args.waves))
    return 0


if __name__ == "__main__":
    sys.exit(main())
