"""The "Make it stable" panel: runs `repair_gait` for one session, with progress and cancel.

A thin shell: the search is `server.gait_repair.repair_gait`, the function the HTTP API
calls. It runs on its own thread so that the panel stays live (the Cancel button, the
walk playing); its result becomes the session's gait like any edit, so it can be tweaked,
downloaded and reset.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING, Any

import viser

from robot_description import BipedWorkbenchError
from server.gait_repair import RepairResult, RepairSettings, repair_gait

if TYPE_CHECKING:
    from server.scene import Session

_PROGRESS_PERIOD_S = 0.25  # the search solves ~100 walks a second; the panel needs 4 updates
_CHANGES_SHOWN = 8


class RepairPanel:
    """Bounds, the button, progress, cancel, and the before/after of the last repair."""

    def __init__(self, session: Session, gui: viser.GuiApi) -> None:
        self.session = session
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_progress = 0.0
        defaults = RepairSettings()
        with gui.add_folder("Make it stable (gait repair)", expand_by_default=False):
            gui.add_markdown(
                "Moves the critical-point angles (not the first and last) and the trunk "
                "swing, within the bounds, to maximise the walk's minimum ZMP margin. "
                "Times and the support schedule stay."
            )
            self.bound = gui.add_slider(
                "angle bound (°)", min=0.0, max=30.0, step=0.5, initial_value=defaults.bound_deg
            )
            self.trunk_bound = gui.add_slider(
                "trunk swing bound (°)",
                min=0.0,
                max=30.0,
                step=0.5,
                initial_value=defaults.trunk_bound_deg,
            )
            self.iterations = gui.add_slider(
                "iterations (≈1 s each)",
                min=1,
                max=60,
                step=1,
                initial_value=defaults.max_iterations,
            )
            self.start_button = gui.add_button("Make it stable", icon=viser.Icon.SCALE)
            self.cancel_button = gui.add_button("Cancel", disabled=True)
            # Any: viser types a progress bar's value read-only, but setting it is its API.
            self.progress: Any = gui.add_progress_bar(0.0, visible=False)
            self.status = gui.add_markdown("")
            self.show_before = gui.add_checkbox(
                "show the walk before the repair (grey)", initial_value=True, disabled=True
            )
            self.undo_button = gui.add_button("Back to the gait before the repair", disabled=True)

        @self.start_button.on_click
        def _(_) -> None:
            self.start()

        @self.cancel_button.on_click
        def _(_) -> None:
            self._stop.set()
            self.status.content = "Cancelling… the best gait so far is kept."

        @self.show_before.on_update
        def _(_) -> None:
            self.session.show_before(self.show_before.value)

        @self.undo_button.on_click
        def _(_) -> None:
            before = self.session.before_repair
            if before is not None:
                self.session.set_gait(before.spec)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Repair the session's current gait on a thread of its own."""
        if self.running:
            return
        try:
            settings = RepairSettings(
                bound_deg=float(self.bound.value),
                trunk_bound_deg=float(self.trunk_bound.value),
                max_iterations=int(self.iterations.value),
            )
        except BipedWorkbenchError as error:
            self.status.content = f"**Refused:** {error}"
            return
        self._stop.clear()
        self.start_button.disabled = True
        self.cancel_button.disabled = False
        self.progress.value = 0.0
        self.progress.visible = True
        self.status.content = "Searching…"
        self._thread = threading.Thread(
            target=self._run,
            args=(self.session.params, self.session.gait, settings),
            daemon=True,
            name=f"repair-{self.session.client.client_id}",
        )
        self._thread.start()

    def close(self) -> None:
        """The browser left: stop searching for it."""
        self._stop.set()

    def _report(self, fraction: float, message: str) -> None:
        now = time.monotonic()
        if self.session.closed:
            return
        if now - self._last_progress < _PROGRESS_PERIOD_S:
            return
        self._last_progress = now
        self.progress.value = 100.0 * min(max(fraction, 0.0), 1.0)
        self.status.content = message

    def _run(self, params, gait, settings: RepairSettings) -> None:
        try:
            result = repair_gait(
                params,
                gait,
                settings,
                rate_hz=self.session.rate_hz,
                progress=self._report,
                should_stop=self._stop.is_set,
            )
        except BipedWorkbenchError as error:
            result = None
            self.status.content = f"**Refused:** {error}"
        if self.session.closed:
            return  # the browser left: nothing to show it on
        self.progress.visible = False
        self.start_button.disabled = False
        self.cancel_button.disabled = True
        if result is None:
            return
        self.status.content = _describe(result)
        if result.improved:
            self.session.before_repair = result.before
            self.show_before.disabled = False
            self.undo_button.disabled = False
            self.session.show_before(self.show_before.value)
            self.session.set_gait(result.gait)


def _describe(result: RepairResult) -> str:
    """Before and after, with the largest changes, as markdown."""
    before, after = result.before.summary, result.after.summary
    lines = [
        f"**{'Cancelled' if result.cancelled else 'Done'}** in {result.seconds:.1f} s "
        f"({result.iterations} iterations, {result.evaluations} walks solved).",
        "",
        "| | before | after |",
        "|---|---|---|",
        f"| minimum ZMP margin (mm) | {1000 * before['min_margin_m']:+.1f} | "
        f"{1000 * after['min_margin_m']:+.1f} |",
        f"| at (s) | {before['min_margin_t_s']:.2f} | {after['min_margin_t_s']:.2f} |",
        f"| ZMP inside the polygon (%) | {100 * before['zmp_inside_fraction']:.0f} | "
        f"{100 * after['zmp_inside_fraction']:.0f} |",
    ]
    if not result.improved:
        lines += ["", "No change within the bounds raised the margin: the gait is unchanged."]
        return "\n".join(lines)
    largest = sorted(result.changes, key=lambda c: -abs(c.after_deg - c.before_deg))
    lines += [
        "",
        f"{len(result.changes)} angles changed; the largest (°):",
        "",
        "| critical point | row | before | after |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {c.label} | {c.row} | {c.before_deg:.1f} | {c.after_deg:.1f} |"
        for c in largest[:_CHANGES_SHOWN]
    ]
    return "\n".join(lines)
