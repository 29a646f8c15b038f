"""Benchmark: frames per second the scene poses the walking robot for one browser tab.

Starts the workbench's viser server, opens it in Debian's Chromium, lets the walk play at
×1 for a while and prints the frames the server sent per second (target ≥ 25).

Run: python benchmarks/bench_scene.py [--seconds 10]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

from server.scene import Workbench

sys.path.insert(0, str(Path(__file__).resolve().parent))

from harness import CHROMIUM, CHROMIUM_ARGS, free_port


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    port = free_port()
    workbench = Workbench(host="127.0.0.1", port=port)
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(f"http://127.0.0.1:{workbench.port}/")
            page.get_by_text("Minimum stability margin").wait_for(timeout=90_000)
            (session,) = workbench.sessions.values()
            start_frames, start = session.frames, time.monotonic()
            time.sleep(args.seconds)
            fps = (session.frames - start_frames) / (time.monotonic() - start)
            browser.close()
        print(f"scene frames per second at ×1, one tab: {fps:.1f} (target ≥ 25)")
    finally:
        workbench.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
