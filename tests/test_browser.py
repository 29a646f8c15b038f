"""The workbench in a real headless Chromium (Debian's), against the real server on a real port."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page, expect, sync_playwright

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from harness import CHROMIUM, CHROMIUM_ARGS, free_port, wait_until_serving

MARGIN = re.compile(r"Minimum stability margin:\s*([+-]?\d+\.\d) mm")


@pytest.fixture(scope="module")
def server_url():
    executable = shutil.which("biped-workbench") or str(
        Path(sys.executable).parent / "biped-workbench"
    )
    port = free_port()
    process = subprocess.Popen(
        [executable, "serve", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until_serving(url, process)
    except RuntimeError:
        process.kill()
        raise
    yield url
    process.terminate()
    try:
        process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()


@pytest.fixture(scope="module")
def browser():
    assert Path(CHROMIUM).exists(), "Debian's chromium is required (apt-get install chromium)"
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield browser
        browser.close()


def open_workbench(browser: Browser, server_url: str) -> tuple[Page, object]:
    context = browser.new_context(viewport={"width": 1400, "height": 1000}, accept_downloads=True)
    page = context.new_page()
    page.goto(server_url + "/")
    scene = page.frame_locator("iframe#scene")
    expect(scene.get_by_text("Minimum stability margin")).to_be_visible(timeout=60_000)
    return page, scene


def readout(scene):
    return scene.locator("p", has_text="Minimum stability margin").first


def margin_mm(scene) -> float:
    text = readout(scene).inner_text()
    match = MARGIN.search(text)
    assert match, text
    return float(match.group(1))


def set_slider(scene, label: str, value: float) -> None:
    """Type a value into the number box of the visible slider labelled `label`."""
    row = (
        scene.locator(f'label:text-is("{label}")')
        .locator("visible=true")
        .first.locator("xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]")
    )
    box = row.locator("input.mantine-NumberInput-input").first
    box.fill(str(value))
    box.press("Enter")


def open_critical_point(scene, heading: str) -> None:
    scene.get_by_role("tab", name="Gait").click()
    scene.get_by_text(heading).first.click()


def test_the_page_shows_the_3d_scene_and_the_panel(browser, server_url):
    """One address serves a WebGL canvas, the walk's readouts and the editing tabs."""
    page, scene = open_workbench(browser, server_url)
    expect(scene.locator("canvas").first).to_be_visible()
    for tab in ("Walk", "Gait", "Robot", "Plots", "Files"):
        expect(scene.get_by_role("tab", name=tab)).to_be_visible()
    assert margin_mm(scene) == pytest.approx(-92.4, abs=0.2)
    page.context.close()


def test_moving_a_critical_point_slider_changes_the_margin(browser, server_url):
    """Setting critical point 4's left ankle re-solves the walk and the margin readout changes."""
    page, scene = open_workbench(browser, server_url)
    before = margin_mm(scene)
    open_critical_point(scene, "Critical point 4 — 32/25")
    set_slider(scene, "θ1' left ankle (°)", 6.0)
    scene.get_by_role("tab", name="Walk").click()
    expect(readout(scene)).not_to_contain_text(f"{before:+.1f} mm", timeout=15_000)
    assert margin_mm(scene) != before
    page.context.close()


def test_a_refused_edit_keeps_the_last_good_walk(browser, server_url):
    """An unreachable posture shows a message naming the double support; the readout stays."""
    page, scene = open_workbench(browser, server_url)
    before = margin_mm(scene)
    open_critical_point(scene, "Critical point 5 — 39/25")
    set_slider(scene, "θ1' left ankle (°)", -20.0)
    expect(scene.get_by_text("Refused")).to_be_visible(timeout=15_000)
    expect(scene.get_by_text("double support from critical point 32/25")).to_be_visible()
    scene.get_by_role("tab", name="Walk").click()
    assert margin_mm(scene) == before
    page.context.close()


def test_the_gait_downloads_and_uploads_back(browser, server_url, tmp_path):
    """The gait file downloads as JSON; an edited copy uploaded back is solved; a bad file is refused."""
    page, scene = open_workbench(browser, server_url)
    scene.get_by_role("tab", name="Files").click()
    with page.expect_download() as download:
        scene.get_by_role("button", name="Download gait (JSON)").click()
    gait = json.loads(Path(download.value.path()).read_text())
    assert gait["critical_points"][3]["label"] == "32/25"
    before = margin_mm(scene)
    gait["critical_points"][3]["theta_deg"][0] = 6.0
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(gait))
    scene.locator("input[type=file]").first.set_input_files(str(edited))
    scene.get_by_role("tab", name="Walk").click()
    expect(readout(scene)).not_to_contain_text(f"{before:+.1f} mm", timeout=15_000)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    scene.get_by_role("tab", name="Files").click()
    scene.locator("input[type=file]").first.set_input_files(str(bad))
    expect(scene.get_by_text("Refused bad.json")).to_be_visible(timeout=15_000)
    page.context.close()


def test_two_browser_contexts_keep_independent_state(browser, server_url):
    """An edit in one student's tab changes neither the other's readout nor its sliders."""
    page_a, scene_a = open_workbench(browser, server_url)
    page_b, scene_b = open_workbench(browser, server_url)
    before_b = margin_mm(scene_b)
    open_critical_point(scene_a, "Critical point 4 — 32/25")
    set_slider(scene_a, "θ1' left ankle (°)", 6.0)
    scene_a.get_by_role("tab", name="Walk").click()
    expect(readout(scene_a)).not_to_contain_text(f"{before_b:+.1f} mm", timeout=15_000)
    time.sleep(1.0)
    assert margin_mm(scene_b) == before_b
    open_critical_point(scene_b, "Critical point 4 — 32/25")
    row = (
        scene_b.locator('label:text-is("θ1\' left ankle (°)")')
        .locator("visible=true")
        .first.locator("xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]")
    )
    assert float(
        row.locator("input.mantine-NumberInput-input").first.input_value()
    ) == pytest.approx(11.5)
    page_a.context.close()
    page_b.context.close()


def test_the_setpoint_table_downloads_as_csv(browser, server_url):
    """Files → Download setpoints (CSV) saves the table with the contract's header and 1601 rows at 20 ms."""
    page, scene = open_workbench(browser, server_url)
    scene.get_by_role("tab", name="Files").click()
    with page.expect_download(timeout=60_000) as download:
        scene.get_by_role("button", name="Download setpoints (CSV)").click()
    lines = Path(download.value.path()).read_text().strip().splitlines()
    header = lines[0].split(",")
    assert header[0] == "t_s"
    assert header[1:3] == ["right_ankle_deg", "right_ankle_adc"]
    assert len(header) == 1 + 2 * 7
    assert len(lines) - 1 == 1601
    page.context.close()


def test_the_joint_loop_panel_reruns_when_ts_changes(browser, server_url):
    """Setting Ts to 5 ms in the joint-loop tab re-runs the loop and shows Table 8-1's metrics for it."""
    page, scene = open_workbench(browser, server_url)
    scene.get_by_role("tab", name="Joint loop").click()
    result = scene.locator("p", has_text="error RMS").first
    expect(result).to_contain_text("Ts 1.0 ms", timeout=30_000)
    set_slider(scene, "Ts (ms)", 5.0)
    expect(result).to_contain_text("Ts 5.0 ms", timeout=30_000)
    expect(result).to_contain_text("Recommended Ts: 1.59–12.73 ms")
    page.context.close()


def test_a_robot_edit_regenerates_the_robot_and_the_walk(browser, server_url):
    """A longer thigh in the Robot tab re-solves the walk: the step-length readout changes."""
    page, scene = open_workbench(browser, server_url)
    step = scene.locator("p", has_text=re.compile(r"Step \d+ mm")).first
    step_before = re.search(r"Step (\d+) mm", step.inner_text()).group(1)
    scene.get_by_role("tab", name="Robot").click()
    set_slider(scene, "thigh length a (m)", 0.22)
    scene.get_by_role("tab", name="Walk").click()
    expect(step).not_to_contain_text(f"Step {step_before} mm", timeout=30_000)
    page.context.close()


def test_the_motors_tab_plots_the_operating_points_over_the_envelope(browser, server_url):
    """The Motors tab flags the left ankle's peak and draws the envelope plot (a uPlot canvas)."""
    page, scene = open_workbench(browser, server_url)
    scene.get_by_role("tab", name="Motors").click()
    expect(scene.get_by_text("1.69× the gearhead's intermittent limit").first).to_be_visible()
    plot = scene.locator(".uplot", has_text="operating points over the actuator's envelope")
    expect(plot).to_be_visible(timeout=30_000)
    expect(plot.locator("canvas")).to_be_visible()
    for label in ("speed–torque line", "left_ankle", "intermittent limit"):
        expect(plot.get_by_text(label).first).to_be_visible()
    page.context.close()


def open_repair(scene) -> None:
    scene.get_by_role("tab", name="Gait").click()
    scene.get_by_text("Make it stable (gait repair)").first.click()


def test_make_it_stable_raises_the_margin_and_can_be_undone(browser, server_url):
    """Three iterations of "Make it stable" raise the margin readout; "Back" restores −92.4 mm."""
    page, scene = open_workbench(browser, server_url)
    open_repair(scene)
    set_slider(scene, "iterations (≈1 s each)", 3)
    scene.get_by_role("button", name="Make it stable", exact=True).click()
    expect(scene.get_by_text("Done in").first).to_be_visible(timeout=120_000)
    expect(scene.get_by_text("minimum ZMP margin (mm)").first).to_be_visible()
    scene.get_by_role("tab", name="Walk").click()
    expect(readout(scene)).not_to_contain_text("-92.4 mm", timeout=15_000)
    assert margin_mm(scene) > -92.4 + 10.0
    scene.get_by_role("tab", name="Gait").click()
    scene.get_by_role("button", name="Back to the gait before the repair").click()
    scene.get_by_role("tab", name="Walk").click()
    expect(readout(scene)).to_contain_text("-92.4 mm", timeout=15_000)
    page.context.close()


def test_make_it_stable_reports_progress_and_can_be_cancelled(browser, server_url):
    """A running repair shows its iteration and margin so far; Cancel ends it early."""
    page, scene = open_workbench(browser, server_url)
    open_repair(scene)
    scene.get_by_role("button", name="Make it stable", exact=True).click()
    expect(scene.get_by_text(re.compile(r"iteration \d+ of 25")).first).to_be_visible(
        timeout=30_000
    )
    scene.get_by_role("button", name="Cancel", exact=True).click()
    expect(scene.get_by_text("Cancelled in").first).to_be_visible(timeout=30_000)
    page.context.close()
