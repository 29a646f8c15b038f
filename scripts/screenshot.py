"""Take a screenshot of the workbench for the README: a real server, Debian's Chromium.

Run: python scripts/screenshot.py [-o docs/workbench.png] [--tab Plots]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from playwright.sync_api import sync_playwright

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from harness import CHROMIUM, CHROMIUM_ARGS, free_port


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", default="docs/workbench.png")
    parser.add_argument("--tab", default="Walk", help="panel tab to show")
    parser.add_argument("--at-s", type=float, default=14.0, help="walk time to show, in s")
    args = parser.parse_args()
    port = free_port()
    executable = shutil.which("biped-workbench") or str(
        Path(sys.executable).parent / "biped-workbench"
    )
    server = subprocess.Popen(
        [executable, "serve", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ},
    )
    try:
        url = f"http://127.0.0.1:{port}"
        for _ in range(200):
            try:
                urllib.request.urlopen(url + "/api/health", timeout=2).read()
                break
            except OSError:
                time.sleep(0.3)
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1500, "height": 950})
            page.goto(url + "/")
            scene = page.frame_locator("iframe#scene")
            scene.get_by_text("Minimum stability margin").wait_for(timeout=90_000)
            scene.get_by_role("button", name="Pause").click()
            box = (
                scene.locator('label:text-is("time (s)")')
                .first.locator("xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]")
                .locator("input.mantine-NumberInput-input")
                .first
            )
            box.fill(str(args.at_s))
            box.press("Enter")
            scene.get_by_role("tab", name=args.tab).click()
            time.sleep(4.0)
            Path(args.output).parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=args.output)
            browser.close()
        print(f"wrote {args.output}")
    finally:
        server.terminate()
        server.wait(timeout=10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
