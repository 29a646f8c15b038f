"""Run every benchmark of the project, one after another, each printing its figures and targets.

The walk solve against pinocchio's floor (`bench_walk.py`), the joint loop
(`bench_joint_loop.py`), the scene's frames per second in Chromium (`bench_scene.py`), the
edit-to-update latency against a bare viser round trip (`bench_latency.py`), 30 concurrent
sessions (`bench_load.py`) and the soak (`bench_soak.py`, 180 s here; `--soak-seconds` to
change). The benchmarks run one at a time, in their own processes, so none loads another.
Exits 1 if any benchmark exited non-zero. `bench_walk.py` and `bench_scene.py` exit 0
whatever their figures, so read their verdicts in their own lines.

Run: python benchmarks/bench_all.py [--soak-seconds 180] [--skip scene]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def benchmarks(soak_seconds: float) -> dict[str, list[str]]:
    return {
        "walk": ["bench_walk.py"],
        "joint_loop": ["bench_joint_loop.py"],
        "scene": ["bench_scene.py"],
        "latency": ["bench_latency.py"],
        "load": ["bench_load.py"],
        "soak": ["bench_soak.py", "--seconds", str(soak_seconds)],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--soak-seconds", type=float, default=180.0)
    parser.add_argument("--skip", action="append", default=[], help="a benchmark to leave out")
    args = parser.parse_args()
    outcomes = {}
    for name, command in benchmarks(args.soak_seconds).items():
        if name in args.skip:
            continue
        print(f"\n=== {name}: python benchmarks/{' '.join(command)}", flush=True)
        started = time.monotonic()
        code = subprocess.call(
            [sys.executable, str(HERE / command[0]), *command[1:]], cwd=HERE.parent
        )
        outcomes[name] = code
        print(f"--- {name}: exit {code} in {time.monotonic() - started:.0f} s", flush=True)
    print("\n=== summary (latency, load, soak, joint_loop exit 1 when a target is missed)")
    for name, code in outcomes.items():
        print(f"{name:>12}: exit {code}")
    return 0 if all(code == 0 for code in outcomes.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
