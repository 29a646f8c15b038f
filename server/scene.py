"""The viser scene and panel: one live biped per browser tab.

A thin shell around the science: every edit calls `solve_gait` — the function the HTTP
API calls — and shows its result. Each browser tab is a viser client with its own
session (gait, robot, playback, panel); sessions share nothing but the process. A
rejected edit shows its message and leaves the last good walk on screen.
"""

from __future__ import annotations

import collections
import contextlib
import copy
import gc
import io
import json
import shutil
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
import viser
import viser.transforms as vtf
import viser.uplot
import yourdfpy
from viser.extras import ViserUrdf

from robot_description import (
    JOINT_NAMES,
    BipedWorkbenchError,
    RobotParameters,
    default_parameters,
    from_dict,
    generate_urdf,
)
from robot_description.data_files import parse_data
from robot_description.urdf import parameters_digest
from server import joint_loop, motor_sizing, setpoints
from server.errors import GaitError
from server.gait_spec import GaitSpec, default_gait, gait_from_dict
from server.repair_panel import RepairPanel
from server.solver import GaitSolution, release_free_memory, solve_gait

# The scene's walks are solved at 50 Hz: the walk is the same at every rate (its samples
# are the 1 kHz walk's), 50 Hz is more than the 30 frames a second it is shown at, and
# half the samples of 100 Hz make a class's edits answer sooner (tests/test_walk.py checks
# the readout's margin, torque and power against the 1 kHz walk's).
SCENE_RATE_HZ = 50.0
FRAME_PERIOD_S = 1.0 / 30.0
# The share of the process's time playback may take to pose every session's scene.
POSE_SHARE = 0.5
POSE_SHARE_WHILE_EDITING = 0.15
SOLVE_SLOTS = 1  # walks solved at once for the scene (see EditTracker)
MEMORY_RELEASE_DELAY_S = 1.0  # after a tab leaves: its threads end within this time
PLOT_PERIOD_S = 1.0  # plot cursors: a browser without a GPU redraws seven charts slowly
PLOT_POINTS = 400
MAX_UPLOAD_BYTES = 1 << 20
SPEEDS = ("0.25", "0.5", "1", "2", "4")
ROW_NAMES = (
    "θ1' left ankle",
    "θ2' left knee",
    "θ3' left hip",
    "θ4' right hip",
    "θ5' right knee",
    "θ6' right ankle",
    "θT1' waist",
)
JOINT_COLOURS = ("#d62728", "#ff7f0e", "#bcbd22", "#2ca02c", "#17becf", "#1f77b4", "#9467bd")
# Robot table entries a student may edit: label → (path, min, max, step). The left leg
# follows the right leg, so the robot stays symmetric.
ROBOT_EDITS = {
    "thigh length a (m)": (("bodies", "right_thigh", "a_m"), 0.12, 0.30, 0.005),
    "shank length b (m)": (("bodies", "right_shank", "a_m"), 0.12, 0.30, 0.005),
    "hip distance d3 (m)": (("bodies", "pelvis", "d_m"), 0.06, 0.20, 0.002),
    "trunk mass (kg)": (("bodies", "trunk", "mass_kg"), 0.2, 5.0, 0.05),
    "trunk length a_T1 (m)": (("bodies", "trunk", "a_m"), 0.10, 0.50, 0.01),
    "sole length (m)": (("sole", "length_m"), 0.08, 0.30, 0.005),
    "sole width (m)": (("sole", "width_m"), 0.03, 0.12, 0.005),
}
MIRRORED = {"right_thigh": "left_thigh", "right_shank": "left_shank"}


def margin_colour(margin_m: float) -> tuple[int, int, int]:
    """Green well inside the polygon, amber near its edge, red outside (20 mm scale)."""
    s = float(np.clip(margin_m / 0.02, -1.0, 1.0))
    if s >= 0:
        return (int(240 - 190 * s), int(180 + 40 * s), 60)
    return (220, int(180 + 140 * s), 60)


_URDF_FOLDERS: collections.OrderedDict[str, Path] = collections.OrderedDict()
_URDF_FOLDERS_LOCK = threading.Lock()
_URDF_FOLDERS_KEPT = 32


def _urdf_on_disk(params: RobotParameters) -> Path:
    """The robot's URDF and meshes in a temporary folder (yourdfpy reads files).

    The most recent tables' folders are kept; older ones are deleted, so a class editing
    robots all day does not fill the disk.
    """
    digest = parameters_digest(params)
    with _URDF_FOLDERS_LOCK:
        if digest in _URDF_FOLDERS:
            _URDF_FOLDERS.move_to_end(digest)
            return _URDF_FOLDERS[digest] / "biped.urdf"
        folder = Path(tempfile.mkdtemp(prefix=f"biped-{digest}-"))
        generate_urdf(params).write(folder / "biped.urdf")
        _URDF_FOLDERS[digest] = folder
        while len(_URDF_FOLDERS) > _URDF_FOLDERS_KEPT:
            _, old = _URDF_FOLDERS.popitem(last=False)
            shutil.rmtree(old, ignore_errors=True)
        return folder / "biped.urdf"


def _get(data: dict, path: tuple[str, ...]) -> Any:
    for key in path:
        data = data[key]
    return data


def _set(data: dict, path: tuple[str, ...], value: Any) -> None:
    for key in path[:-1]:
        data = data[key]
    data[path[-1]] = value


@dataclass(frozen=True)
class JointFrame:
    """A revolute joint's frame in the scene: it turns about its axis from its rest pose."""

    handle: Any
    rest_wxyz: np.ndarray  # the joint origin's rotation in its parent, (w, x, y, z)
    axis: np.ndarray  # unit axis in the joint origin's frame
    column: int  # the joint's column in JOINT_NAMES order


def revolute_frames(viser_urdf: ViserUrdf) -> list[JointFrame]:
    """The scene frames of a ViserUrdf's revolute joints, for posing them directly.

    `ViserUrdf.update_cfg` re-runs yourdfpy's forward kinematics over trimesh's scene graph
    and sets every joint frame's rotation and position, fixed joints included, every frame
    of every session (its share of a loaded server's CPU was 6 %). A revolute joint's frame
    in its parent is origin · R(axis, q): its position never changes, and its rotation is
    the origin's times the axis-angle quaternion. This reads the joints and frame handles
    ViserUrdf keeps (`_joint_map_values`, `_joint_frames`, viser 1.x);
    tests/test_scene_pose.py checks the poses against `update_cfg`'s.
    """
    frames = []
    for joint, handle in zip(viser_urdf._joint_map_values, viser_urdf._joint_frames, strict=True):
        if joint.type not in ("revolute", "continuous"):
            continue
        origin = np.eye(4) if joint.origin is None else joint.origin
        axis = np.asarray(joint.axis, dtype=float)
        frames.append(
            JointFrame(
                handle,
                vtf.SO3.from_matrix(origin[:3, :3]).wxyz,
                axis / np.linalg.norm(axis),
                JOINT_NAMES.index(joint.name),
            )
        )
    return frames


def pose_revolute_frames(frames: list[JointFrame], q: np.ndarray) -> None:
    """Set each frame's rotation for joint positions q (JOINT_NAMES order) [rad]."""
    for frame in frames:
        half = 0.5 * float(q[frame.column])
        turn = np.array([np.cos(half), *(np.sin(half) * frame.axis)])
        frame.handle.wxyz = _quaternion_product(frame.rest_wxyz, turn)


def _quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (w, x, y, z) quaternions: the rotation a then, in a's frame, b."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


class RobotView:
    """The robot and its balance markers in one client's scene."""

    def __init__(self, client: viser.ClientHandle) -> None:
        self.client = client
        self.scene = client.scene
        self.scene.add_grid(
            "/ground",
            width=2.0,
            height=1.0,
            cell_size=0.05,
            section_size=0.25,
            position=(0.4, 0.0, 0.0),
        )
        client.camera.position = (0.55, -1.25, 0.75)
        client.camera.look_at = (0.3, 0.0, 0.3)
        self.urdf: ViserUrdf | None = None
        self.joint_frames: list[JointFrame] = []
        self.base = self.scene.add_frame("/biped", show_axes=False)
        self.zmp = self.scene.add_icosphere("/zmp", radius=0.008, color=(220, 40, 40))
        self.com = self.scene.add_icosphere("/com", radius=0.008, color=(40, 90, 220))
        self.soles = {
            side: self.scene.add_box(
                f"/contact/{side}", color=(255, 150, 30), dimensions=(0.14, 0.05, 0.002)
            )
            for side in ("left", "right")
        }
        self.show_forces = False
        self._polygon: Any = None
        self._polygon_vertices: np.ndarray | None = None  # the walk's array it shows
        self._trail: Any = None
        self._frame = 0
        self._before: list[Any] = []
        self._com_line: Any = None
        self._com_line_mm: int | None = None

    def load_robot(self, params: RobotParameters) -> None:
        if self.urdf is not None:
            self.urdf.remove()
        urdf = yourdfpy.URDF.load(str(_urdf_on_disk(params)))
        self.urdf = ViserUrdf(self.client, urdf, root_node_name="/biped")
        self.joint_frames = revolute_frames(self.urdf)
        sole = params.sole
        for side, box in self.soles.items():
            box.remove()
            self.soles[side] = self.scene.add_box(
                f"/contact/{side}",
                color=(255, 150, 30),
                dimensions=(sole.length_m, sole.width_m, 0.002),
            )

    def show_path(self, solution: GaitSolution) -> None:
        """The whole ZMP path, faint, and each foothold's outline."""
        zmp = solution.zmp[:: max(1, len(solution.zmp) // 800)]
        points = np.concatenate([zmp, np.full((len(zmp), 1), 0.001)], axis=1)
        segments = np.stack([points[:-1], points[1:]], axis=1)
        self.scene.add_line_segments("/zmp_path", segments, colors=(200, 120, 120), thickness=0.002)

    def show_before(self, solution: GaitSolution | None) -> None:
        """The walk before a repair, in grey: its ZMP path and its support polygons' outlines."""
        for handle in self._before:
            handle.remove()
        self._before = []
        if solution is None:
            return
        zmp = solution.zmp[:: max(1, len(solution.zmp) // 800)]
        points = np.concatenate([zmp, np.full((len(zmp), 1), 0.0012)], axis=1)
        outlines, seen = [], set()
        for polygon in solution.support_polygon:
            if id(polygon) in seen or len(polygon) < 2:
                continue
            seen.add(id(polygon))
            ring = np.concatenate([polygon, np.full((len(polygon), 1), 0.0012)], axis=1)
            outlines.append(np.stack([ring, np.roll(ring, -1, axis=0)], axis=1))
        self._before = [
            self.scene.add_line_segments(
                "/before/zmp_path",
                np.stack([points[:-1], points[1:]], axis=1),
                colors=(120, 120, 120),
                thickness=0.002,
            ),
            self.scene.add_line_segments(
                "/before/polygons",
                np.concatenate(outlines),
                colors=(150, 150, 150),
                thickness=0.0015,
            ),
        ]

    def _line(
        self, handle: Any, name: str, segments: np.ndarray, colour: tuple, thickness: float
    ) -> Any:
        """Draw line segments (S, 2, 3) at `name`, moving the existing handle's points if
        it has as many segments: a new scene node costs the server several times more
        (viser resolves a new handle's property types) and the browser a new object."""
        if handle is not None and handle.points.shape == segments.shape:
            handle.points = segments
            return handle
        return self.scene.add_line_segments(name, segments, colors=colour, thickness=thickness)

    def _show_polygon(self, polygon: np.ndarray, colour: tuple[int, int, int]) -> None:
        """The support polygon, filled in its margin's colour.

        The colour follows the margin every frame while the polygon changes only when a
        foot lands or lifts: a colour change is a property update, a new polygon a mesh."""
        if len(polygon) < 3:
            return
        if self._polygon is not None and self._polygon_vertices is polygon:
            if self._polygon.color != colour:
                self._polygon.color = colour
            return
        vertices = np.concatenate([polygon, np.full((len(polygon), 1), 0.0015)], axis=1)
        faces = np.array([[0, k, k + 1] for k in range(1, len(polygon) - 1)])
        self._polygon = self.scene.add_mesh_simple(
            "/support_polygon", vertices, faces, color=colour, opacity=0.6, side="double"
        )
        self._polygon_vertices = polygon

    def show(self, solution: GaitSolution, i: int) -> None:
        """Pose the robot and the markers at sample i."""
        base = solution.base[i]
        with self.client.atomic():
            self.base.position = base[:3]
            self.base.wxyz = base[3:]
            pose_revolute_frames(self.joint_frames, solution.walk.q[i])
            zmp, com = solution.zmp[i], solution.com[i]
            self.zmp.position = (zmp[0], zmp[1], 0.003)
            self.com.position = (com[0], com[1], 0.003)
            # The line from the CoM down to the ground moves with the CoM; its length is
            # updated only when the CoM's height changes by a millimetre.
            height_mm = round(1000 * com[2])
            if height_mm != self._com_line_mm:
                self._com_line = self._line(
                    self._com_line,
                    "/com_line",
                    np.array([[(0.0, 0.0, 0.0), (0.0, 0.0, -height_mm / 1000)]]),
                    colour=(40, 90, 220),
                    thickness=0.0015,
                )
                self._com_line_mm = height_mm
            self._com_line.position = com
            start = max(0, i - int(3.0 * SCENE_RATE_HZ))
            trail = solution.zmp[start : i + 1 : 3]
            self._frame += 1
            if len(trail) > 1 and self._frame % 3 == 0:  # the trail at 10 Hz is smooth enough
                pts = np.concatenate([trail, np.full((len(trail), 1), 0.002)], axis=1)
                self._trail = self._line(
                    self._trail,
                    "/zmp_trail",
                    np.stack([pts[:-1], pts[1:]], axis=1),
                    colour=(220, 40, 40),
                    thickness=0.003,
                )
            self._show_polygon(solution.support_polygon[i], margin_colour(solution.margin[i]))
            for side, box in self.soles.items():
                touching = solution.walk.contact_kind[side][i] != ""
                box.visible = touching
                if touching:
                    box.position = solution.feet[side][i] + np.array([0.0, 0.0, 0.001])
            if self.show_forces:
                arrows = []
                for side in ("left", "right"):
                    w = solution.contact_wrench[side][i]
                    if w[2] > 0:
                        start_point = solution.feet[side][i]
                        arrows.append([start_point, start_point + 0.002 * w[:3]])
                if arrows:
                    self.scene.add_line_segments(
                        "/forces", np.array(arrows), colors=(30, 160, 30), thickness=0.004
                    )


class EditTracker:
    """The sessions' edits: how many are waiting or being solved, and the slots they solve in.

    Playback gives way while any edit is waiting. At most SOLVE_SLOTS walks are solved at
    once, whatever the number of sessions: thirty solves interleaved on two cores each
    ran about four times slower than alone (the GIL handed between thirty threads, and
    thirty working sets of walk arrays through the caches), so a queue of whole solves
    answers every student sooner than all of them at once.
    """

    def __init__(self, slots: int = SOLVE_SLOTS) -> None:
        self._lock = threading.Lock()
        self._count = 0
        self.slots = threading.BoundedSemaphore(slots)

    def begin(self) -> None:
        with self._lock:
            self._count += 1

    def end(self) -> None:
        with self._lock:
            self._count -= 1

    @property
    def busy(self) -> bool:
        return self._count > 0

    @property
    def alone(self) -> bool:
        """At most one session (the caller's) has an edit waiting or being solved."""
        return self._count <= 1


class Session:
    """One browser tab: its robot, its gait, its last good walk, its playback and panel."""

    def __init__(self, client: viser.ClientHandle, edits: EditTracker | None = None) -> None:
        self.client = client
        self._edits = edits or EditTracker()
        self._editing = False
        self.params = default_parameters()
        self.gait = default_gait()
        started = time.perf_counter()
        self.solution = solve_gait(self.params, self.gait, SCENE_RATE_HZ)
        self.solve_ms = 1000 * (time.perf_counter() - started)
        self.time_s = 0.0
        self.playing = True
        self.speed = 1.0
        self.loop = True
        self.last_error = ""
        self.frames = 0
        self._last_shown: tuple[int, int] | None = None
        self.plot_period_s = PLOT_PERIOD_S
        self._pending: tuple[RobotParameters, GaitSpec] | None = None
        self._wake = threading.Condition()
        self._closed = False
        # Set while playback moves the scrubber, so its handler does not seek; a flag of its
        # own, because playback runs on another thread than the sliders' callbacks, and a
        # shared flag dropped a student's edit that arrived during the scrubber's update.
        self._moving_scrubber = False
        # Set while the panel's sliders are moved to a new gait or robot, so that moving
        # them is not taken for edits.
        self._setting_sliders = False
        self._last_plot = 0.0
        self._plot_cache_key: tuple[Any, ...] | None = None
        self._plot_cache: dict[str, tuple[np.ndarray, ...]] = {}
        self.before_repair: GaitSolution | None = None
        self._showing_before = False
        self.view = RobotView(client)
        self.view.load_robot(self.params)
        self.view.show_path(self.solution)
        self._build_panel()
        self._show_solution()
        self._worker = threading.Thread(
            target=self._solve_loop, daemon=True, name=f"solve-{client.client_id}"
        )
        self._worker.start()

    # -- solving (latest edit wins) ----------------------------------------------------

    def request(self, params: RobotParameters | None = None, gait: GaitSpec | None = None) -> None:
        """Queue a re-solve with an edited robot or gait; a newer request replaces it."""
        with self._wake:
            if not self._editing:
                self._editing = True
                self._edits.begin()
            self._pending = (params or self.params, gait or self.gait)
            self._wake.notify()

    def _solve_loop(self) -> None:
        while True:
            with self._wake:
                while self._pending is None and not self._closed:
                    self._wake.wait()
                if self._closed:
                    self._done_editing()
                    return
                params, gait = self._pending  # type: ignore[misc]  # set under the lock
                self._pending = None
            self._solve(params, gait)
            with self._wake:
                if self._pending is None:
                    self._done_editing()

    def _done_editing(self) -> None:
        """Called under the lock once no edit of this session is waiting or being solved."""
        if self._editing:
            self._editing = False
            self._edits.end()

    def _solve(self, params: RobotParameters, gait: GaitSpec) -> None:
        with self._edits.slots:
            try:
                self._solve_and_show(params, gait)
            finally:
                # A lone edit's answer goes out now, not at viser's next message window
                # (1/60 s). Under a class's storm of edits the windows batch the messages
                # instead: flushing every answer then lengthened the slowest edits
                # (30 sessions, p95 137–219 ms against 145 ms without).
                if self._edits.alone:
                    self.client.flush()

    def _solve_and_show(self, params: RobotParameters, gait: GaitSpec) -> None:
        started = time.perf_counter()
        try:
            solution = solve_gait(params, gait, SCENE_RATE_HZ)
        except BipedWorkbenchError as error:
            self.last_error = str(error)
            self._refuse(f"**Refused:** {error}\n\nThe last good walk stays on screen.")
            return
        robot_changed = params != self.params
        self.params, self.gait, self.solution = params, gait, solution
        self.solve_ms = 1000 * (time.perf_counter() - started)
        self.last_error = ""
        self.error_box.visible = False
        if robot_changed:
            self.view.load_robot(params)
        self._show_solution()
        self.view.show_path(solution)

    def _refuse(self, message: str) -> None:
        """Show why an edit or a file was refused; the last good walk stays."""
        self.error_box.content = message
        self.error_box.visible = True

    def close(self) -> None:
        self.repair_panel.close()
        with self._wake:
            self._closed = True
            self._wake.notify()

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def rate_hz(self) -> float:
        """The rate this session's walks are solved at, in [Hz]."""
        return SCENE_RATE_HZ

    def set_gait(self, gait: GaitSpec) -> None:
        """Make `gait` this session's gait, as if its sliders had been moved there."""
        self._set_gait_sliders(gait)
        self.request(gait=gait)

    def show_before(self, visible: bool) -> None:
        """Show or hide the walk before the last repair (scene and margin plot)."""
        self._showing_before = visible and self.before_repair is not None
        self.view.show_before(self.before_repair if self._showing_before else None)
        self.plots["margin"].data = self._plot_data("margin", cursor=self.sample_index())

    # -- playback ------------------------------------------------------------------------

    def tick(self, dt: float) -> None:
        """Advance playback by dt of wall time and pose the scene."""
        self.frames += 1
        duration = self.solution.summary["duration_s"]
        if self.playing:
            self.time_s += dt * self.speed
            if self.time_s > duration:
                self.time_s = self.time_s % duration if self.loop else duration
                if not self.loop:
                    self.playing = False
                    self.play_button.label = "Play"
        i = self.sample_index()
        shown = (i, id(self.solution))
        if shown == self._last_shown:
            return  # paused and unchanged: nothing to send
        self._last_shown = shown
        self.view.show(self.solution, i)
        if self.frames % 3 == 0:
            # The time readout and scrubber at 10 Hz: text redraws cost the browser more
            # than poses do.
            self._moving_scrubber = True
            self.scrubber.value = round(self.time_s, 2)
            self._moving_scrubber = False
            self.phase_box.content = (
                f"**t = {self.solution.walk.t[i]:5.2f} s** — {self.solution.phase[i]} "
                f"(support: {self.solution.support[i]}, margin "
                f"{1000 * self.solution.margin[i]:+.1f} mm)"
            )
        now = time.monotonic()
        if now - self._last_plot > self.plot_period_s:
            self._last_plot = now
            self._update_plot_cursor(i)

    def sample_index(self) -> int:
        t = self.solution.walk.t
        return int(np.clip(np.searchsorted(t, self.time_s), 0, len(t) - 1))

    # -- panel -------------------------------------------------------------------------

    def _build_panel(self) -> None:
        gui = self.client.gui
        self.error_box = gui.add_markdown("", visible=False)
        self.phase_box = gui.add_markdown("")
        tabs = gui.add_tab_group()
        with tabs.add_tab("Walk", viser.Icon.WALK):
            self._playback_controls(gui)
            self.readout = gui.add_markdown("")
        with tabs.add_tab("Gait", viser.Icon.ADJUSTMENTS):
            self._gait_controls(gui)
        with tabs.add_tab("Robot", viser.Icon.ROBOT):
            self._robot_controls(gui)
        with tabs.add_tab("Plots", viser.Icon.CHART_LINE):
            self._plots(gui)
        with tabs.add_tab("Motors", viser.Icon.ENGINE):
            self.motor_box = gui.add_markdown("")
            self.envelope_plot = self._envelope_plot(gui)
        with tabs.add_tab("Joint loop", viser.Icon.CPU):
            self.loop_panel = JointLoopPanel(self, gui)
        with tabs.add_tab("Files", viser.Icon.FILE):
            self._file_controls(gui)

    def _playback_controls(self, gui) -> None:
        self.play_button = gui.add_button("Pause")

        @self.play_button.on_click
        def _(_) -> None:
            self.playing = not self.playing
            self.play_button.label = "Pause" if self.playing else "Play"

        self.scrubber = gui.add_slider(
            "time (s)", min=0.0, max=self.gait.duration_s, step=0.01, initial_value=0.0
        )

        @self.scrubber.on_update
        def _(_) -> None:
            if not self._moving_scrubber:
                self.time_s = float(self.scrubber.value)

        speed = gui.add_dropdown("speed (×)", SPEEDS, initial_value="1")

        @speed.on_update
        def _(_) -> None:
            self.speed = float(speed.value)

        loop = gui.add_checkbox("loop", initial_value=True)

        @loop.on_update
        def _(_) -> None:
            self.loop = loop.value

        forces = gui.add_checkbox("contact force arrows (2 mm/N)", initial_value=False)

        @forces.on_update
        def _(_) -> None:
            self.view.show_forces = forces.value
            if not forces.value:
                self.view.scene.add_line_segments(
                    "/forces", np.zeros((1, 2, 3)), colors=(30, 160, 30)
                )

    def _gait_controls(self, gui) -> None:
        self.gait_sliders: list[tuple[int, int, Any]] = []
        reset = gui.add_button("Reset to the thesis's gait")

        @reset.on_click
        def _(_) -> None:
            self.set_gait(default_gait())

        self.repair_panel = RepairPanel(self, gui)

        with gui.add_folder("Hermite tension c", expand_by_default=False):
            self.tension_sliders = {}
            for key, name in zip(
                ("theta1", "theta2", "theta3", "theta4", "theta5", "theta6", "theta_t1"),
                ROW_NAMES,
                strict=True,
            ):
                slider = gui.add_slider(
                    f"c {name}",
                    min=0.0,
                    max=1.0,
                    step=0.01,
                    initial_value=getattr(self.gait.tension, key),
                )
                slider.on_update(
                    lambda _, key=key, slider=slider: self._edit_gait(
                        ("tension", key), slider.value
                    )
                )
                self.tension_sliders[key] = slider
        with gui.add_folder("Phase durations (s)", expand_by_default=False):
            self.phase_sliders = []
            for k, phase in enumerate(self.gait.phases):
                slider = gui.add_slider(
                    f"{phase.name} (s)", min=1.0, max=60.0, step=0.5, initial_value=phase.duration_s
                )
                slider.on_update(
                    lambda _, k=k, slider=slider: self._edit_gait(
                        ("phases", k, "duration_s"), slider.value
                    )
                )
                self.phase_sliders.append(slider)
        for index, point in enumerate(self.gait.critical_points):
            t_s = self.gait.knot_times_s()[index]
            with gui.add_folder(
                f"Critical point {index + 1} — {point.label} ({t_s:.2f} s)", expand_by_default=False
            ):
                for row, name in enumerate(ROW_NAMES):
                    value = point.theta_t1_deg if row == 6 else point.theta_deg[row]
                    if value is None:
                        continue
                    slider = gui.add_slider(
                        f"{name} (°)", min=-90.0, max=90.0, step=0.1, initial_value=value
                    )
                    slider.on_update(
                        lambda _, i=index, r=row, s=slider: self._edit_angle(i, r, s.value)
                    )
                    self.gait_sliders.append((index, row, slider))

    def _set_gait_sliders(self, gait: GaitSpec) -> None:
        self._setting_sliders = True
        for index, row, slider in self.gait_sliders:
            point = gait.critical_points[index]
            slider.value = point.theta_t1_deg if row == 6 else point.theta_deg[row]
        for key, tension_slider in self.tension_sliders.items():
            tension_slider.value = getattr(gait.tension, key)
        for k, slider in enumerate(self.phase_sliders):
            slider.value = gait.phases[k].duration_s
        self._setting_sliders = False

    def _edit_angle(self, index: int, row: int, value: float) -> None:
        if self._setting_sliders:
            return
        path = (
            ("critical_points", index, "theta_t1_deg")
            if row == 6
            else ("critical_points", index, "theta_deg", row)
        )
        self._edit_gait(path, value)

    def _edit_gait(self, path: tuple, value: float) -> None:
        if self._setting_sliders:
            return
        data = self.gait.to_dict()
        _set(data, path, float(value))
        try:
            gait = gait_from_dict(data)
        except BipedWorkbenchError as error:
            self._refuse(f"**Refused:** {error}\n\nThe last good walk stays on screen.")
            return
        self.request(gait=gait)

    def _robot_controls(self, gui) -> None:
        reset = gui.add_button("Reset to the thesis's robot")
        table = self.params.to_dict()
        self.robot_sliders = {}
        for label, (path, low, high, step) in ROBOT_EDITS.items():
            slider = gui.add_slider(
                label, min=low, max=high, step=step, initial_value=float(_get(table, path))
            )
            slider.on_update(
                lambda _, path=path, slider=slider: self._edit_robot(path, slider.value)
            )
            self.robot_sliders[label] = slider

        @reset.on_click
        def _(_) -> None:
            self._setting_sliders = True
            defaults = default_parameters().to_dict()
            for label, (path, *_rest) in ROBOT_EDITS.items():
                self.robot_sliders[label].value = float(_get(defaults, path))
            self._setting_sliders = False
            self.request(params=default_parameters())

    def _edit_robot(self, path: tuple, value: float) -> None:
        if self._setting_sliders:
            return
        data = copy.deepcopy(self.params.to_dict())
        _set(data, path, float(value))
        if path[0] == "bodies" and path[1] in MIRRORED:
            _set(data, ("bodies", MIRRORED[path[1]], path[2]), float(value))
        try:
            params = from_dict(data)
        except BipedWorkbenchError as error:
            self._refuse(f"**Refused:** {error}\n\nThe last good robot stays on screen.")
            return
        self.request(params=params)

    def _plots(self, gui) -> None:
        self.plots = {}
        specs = {
            "angle": ("joint angles (°)", [f"{n}" for n in JOINT_NAMES]),
            "velocity": ("joint velocities (rad/s)", list(JOINT_NAMES)),
            "acceleration": ("joint accelerations (rad/s²)", list(JOINT_NAMES)),
            "torque": ("joint torque (N·m)", list(JOINT_NAMES)),
            "power": ("joint power (W)", list(JOINT_NAMES)),
            "x": (
                "ZMP and CoM x (m) with the polygon's bounds",
                ["ZMP x", "CoM x", "polygon min x", "polygon max x"],
            ),
            "y": (
                "ZMP and CoM y (m) with the polygon's bounds",
                ["ZMP y", "CoM y", "polygon min y", "polygon max y"],
            ),
            "margin": (
                "ZMP margin (mm), positive inside the polygon; grey: before the repair",
                ["margin", "before the repair"],
            ),
        }
        for key, (title, names) in specs.items():
            colours: tuple[str, ...] = (
                JOINT_COLOURS if len(names) == 7 else ("#d62728", "#1f77b4", "#7f7f7f", "#7f7f7f")
            )
            if key == "margin":
                colours = ("#d62728", "#7f7f7f")
            series = [viser.uplot.Series(label="t (s)")]
            series += [
                viser.uplot.Series(label=name, stroke=colour, width=1.5)
                for name, colour in zip(names, colours, strict=False)
            ]
            series.append(
                viser.uplot.Series(
                    label="now",
                    stroke="#000000",
                    width=0,
                    points=viser.uplot.Series_Points(show=True, size=7, fill="#000000"),
                )
            )
            data = self._plot_data(key)
            self.plots[key] = gui.add_uplot(
                data=data,
                series=tuple(series),
                title=title,
                scales={"x": viser.uplot.Scale(time=False, auto=True)},
                legend=viser.uplot.Legend(show=True),
                aspect=1.6,
            )

    def _plot_data(self, key: str, cursor: int | None = None) -> tuple[np.ndarray, ...]:
        t, *columns = self._plot_columns(key)
        marker = np.full(len(t), np.nan)
        if cursor is not None:
            step = max(1, len(self.solution.walk.t) // PLOT_POINTS)
            k = min(len(t) - 1, cursor // step)
            marker[k] = columns[0][k]
        return (t, *columns, marker)

    def _plot_columns(self, key: str) -> tuple[np.ndarray, ...]:
        """A plot's time axis and curves, computed once per walk: the cursor moves every
        second while the curves only change with the walk (or the before-repair overlay)."""
        # The objects themselves, compared by identity: an id could be reused by a new walk.
        shown = (self.solution, self._showing_before, self.before_repair)
        cached = self._plot_cache_key
        if cached is None or any(a is not b for a, b in zip(cached, shown, strict=True)):
            self._plot_cache_key, self._plot_cache = shown, {}
        if key not in self._plot_cache:
            self._plot_cache[key] = self._compute_plot_columns(key)
        return self._plot_cache[key]

    def _compute_plot_columns(self, key: str) -> tuple[np.ndarray, ...]:
        s = self.solution
        step = max(1, len(s.walk.t) // PLOT_POINTS)
        rows = slice(0, None, step)
        t = s.walk.t[rows]
        if key in ("angle", "velocity", "acceleration", "torque", "power"):
            values = {
                "angle": np.degrees(s.walk.q),
                "velocity": s.walk.qd,
                "acceleration": s.walk.qdd,
                "torque": s.torque,
                "power": s.power,
            }[key][rows]
            columns = [values[:, k] for k in range(7)]
        elif key == "margin":
            before = np.full(len(t), np.nan)
            if self._showing_before and self.before_repair is not None:
                b = self.before_repair
                before = np.interp(t, b.walk.t, 1000 * b.margin, left=np.nan, right=np.nan)
            columns = [1000 * s.margin[rows], before]
        else:
            axis = 0 if key == "x" else 1
            # A walk has a few distinct polygons, each shared by many samples: bound each once.
            bounds: dict[int, tuple[float, float]] = {}
            for polygon in s.support_polygon[rows]:
                if id(polygon) not in bounds:
                    bounds[id(polygon)] = (polygon[:, axis].min(), polygon[:, axis].max())
            low, high = np.array([bounds[id(p)] for p in s.support_polygon[rows]]).T
            columns = [s.zmp[rows, axis], s.com[rows, axis], low, high]
        return (t, *columns)

    def _envelope_plot(self, gui) -> viser.GuiUplotHandle:
        """Each joint's speed frontier over the actuator's speed–torque line and torque limits."""
        series = [viser.uplot.Series(label="|τ| (N·m)")]
        series.append(viser.uplot.Series(label="speed–torque line", stroke="#000000", width=2))
        series += [
            viser.uplot.Series(label=name, stroke=colour, width=1.5)
            for name, colour in zip(JOINT_NAMES, JOINT_COLOURS, strict=True)
        ]
        series += [
            viser.uplot.Series(label=label, stroke="#7f7f7f", width=1, dash=(6, 4))
            for label in ("continuous limit", "intermittent limit")
        ]
        return gui.add_uplot(
            data=self._envelope_data(),
            series=tuple(series),
            title="operating points over the actuator's envelope: fastest |ω| (rad/s) at ≥ |τ| (N·m)",
            scales={"x": viser.uplot.Scale(time=False, auto=True)},
            legend=viser.uplot.Legend(show=True),
            aspect=1.2,
        )

    def _envelope_data(self) -> tuple[np.ndarray, ...]:
        s = self.solution
        curves = motor_sizing.envelope_curves(self.params, s.torque, s.walk.qd)

        def limit(label: str) -> np.ndarray:
            # The region's boundary: the speed–torque line up to the limit, then straight down
            # (the limit's torque is on the grid twice). A NaN tail like the frontiers': a
            # series of two points between NaNs left this plot without a y scale.
            column = curves.speed_line_rad_s.copy()
            _, top = curves.limit_indices[label]
            column[top], column[top + 1 :] = 0.0, np.nan
            return column

        return (
            curves.torque_nm,
            curves.speed_line_rad_s,
            *(curves.frontier_rad_s[n] for n in JOINT_NAMES),
            limit("continuous"),
            limit("intermittent"),
        )

    def _update_plot_cursor(self, i: int) -> None:
        for key, handle in self.plots.items():
            handle.data = self._plot_data(key, cursor=i)

    def _show_solution(self) -> None:
        s = self.solution
        summary = s.summary
        torque, power = summary["max_abs_torque_nm"], summary["max_abs_power_w"]
        rows = "\n".join(f"| {n} | {torque[n]:.2f} | {power[n]:.2f} |" for n in JOINT_NAMES)
        self.readout.content = (
            f"**Minimum stability margin:** {1000 * summary['min_margin_m']:+.1f} mm at "
            f"{summary['min_margin_t_s']:.2f} s ({summary['min_margin_phase']}); ZMP inside the "
            f"polygon {100 * summary['zmp_inside_fraction']:.0f} % of the walk.\n\n"
            f"Step {1000 * summary['step_length_m']:.0f} mm · walk {summary['duration_s']:.1f} s · "
            f"solved in {self.solve_ms:.0f} ms\n\n"
            f"| joint | peak torque (N·m) | peak power (W) |\n|---|---|---|\n{rows}"
        )
        envelope = motor_sizing.actuator_envelope(self.params)
        demand = motor_sizing.size_motors(self.params, s.torque, s.walk.qd)
        motor_rows = "\n".join(
            f"| {n} | {d.rms_torque_nm:.2f} | {d.peak_torque_nm:.2f} | {d.peak_speed_rad_s:.2f} | "
            f"{'; '.join(d.exceeded) or 'within ratings'} |"
            for n, d in demand.items()
        )
        self.motor_box.content = (
            f"RE-max 29 through GP 32 C 246:1, at the joint: continuous "
            f"{envelope.continuous_torque_nm:.2f} N·m, intermittent "
            f"{envelope.intermittent_torque_nm:.2f} N·m, stall {envelope.stall_torque_nm:.1f} N·m, "
            f"no-load {envelope.no_load_speed_rad_s:.2f} rad/s.\n\n"
            f"| joint | RMS torque (N·m) | peak torque (N·m) | peak speed (rad/s) | ratings |\n"
            f"|---|---|---|---|---|\n{motor_rows}"
        )
        self.envelope_plot.data = self._envelope_data()
        self.scrubber.max = s.summary["duration_s"]
        self._update_plot_cursor(self.sample_index())

    def _file_controls(self, gui) -> None:
        gait_button = gui.add_button("Download gait (JSON)")

        @gait_button.on_click
        def _(_) -> None:
            self.client.send_file_download(
                "gait.json",
                json.dumps(self.gait.to_dict(), indent=2).encode(),
                save_immediately=True,
            )

        urdf_button = gui.add_button("Download URDF")

        @urdf_button.on_click
        def _(_) -> None:
            self.client.send_file_download(
                "biped.urdf", generate_urdf(self.params).urdf_xml.encode(), save_immediately=True
            )

        period = gui.add_slider(
            "setpoint period (ms)", min=1.0, max=100.0, step=1.0, initial_value=20.0
        )
        method = gui.add_dropdown(
            "setpoint sampling", ("round", "floor", "ceil"), initial_value="round"
        )
        self.flash_box = gui.add_markdown("")
        for label, kind in (
            ("Download setpoints (CSV)", "csv"),
            ("Download setpoints (C header)", "c"),
        ):
            button = gui.add_button(label)
            button.on_click(
                lambda _, kind=kind: self._download_setpoints(kind, period.value, method.value)
            )

        figures_button = gui.add_button("Download the thesis's figures (zip of PNG)")
        self.figures_progress = gui.add_progress_bar(0.0, visible=False)

        @figures_button.on_click
        def _(_) -> None:
            figures_button.disabled = True
            try:
                self._download_figures()
            finally:
                figures_button.disabled = False

        upload = gui.add_upload_button("Upload gait (JSON or TOML)", mime_type="*/*")

        @upload.on_upload
        def _(_) -> None:
            file = upload.value
            self.load_gait_file(file.name, file.content)

    def _download_setpoints(self, kind: str, period_ms: float, method: str) -> None:
        """The setpoint table the joint controllers are loaded with, as the API builds it."""
        try:
            table = setpoints.walk_setpoint_table(
                self.params, self.gait, float(period_ms), cast(joint_loop.SetpointMethod, method)
            )
        except BipedWorkbenchError as error:
            self.flash_box.content = f"**Refused:** {error}"
            return
        report = table.flash
        self.flash_box.content = (
            f"{len(table.t_s)} setpoints per joint, {report.bytes_per_joint} B each "
            + ("— fits the ATmega48's 4 KiB flash." if report.fits else f"— **{report.warning}**")
        )
        if kind == "csv":
            self.client.send_file_download(
                "setpoints.csv", setpoints.to_csv(table).encode(), save_immediately=True
            )
        else:
            self.client.send_file_download(
                "setpoints.h", setpoints.to_c_header(table).encode(), save_immediately=True
            )

    def _download_figures(self) -> None:
        """The counterparts of the thesis's figures for this robot and gait, as a zip."""
        from server.figures import figures_zip

        self.figures_progress.value = 0.0
        self.figures_progress.visible = True

        def progress(done: int, total: int, _name: str) -> None:
            self.figures_progress.value = 100.0 * done / max(total, 1)

        try:
            archive = figures_zip(self.params, self.gait, progress=progress)
        except BipedWorkbenchError as error:
            self._refuse(f"**Refused:** {error}")
            return
        finally:
            self.figures_progress.visible = False
        self.client.send_file_download("thesis_figures.zip", archive, save_immediately=True)

    def load_gait_file(self, name: str, content: bytes) -> None:
        """Restore a gait from an uploaded file: parsed as data only, validated."""
        if len(content) > MAX_UPLOAD_BYTES:
            self._refuse(f"**Refused {name}:** larger than 1 MiB.")
            return
        try:
            gait = gait_from_dict(parse_data(name, content, GaitError))
        except BipedWorkbenchError as error:
            self._refuse(f"**Refused {name}:** {error}")
            return
        self.set_gait(gait)


class JointLoopPanel:
    """One joint's microcontroller loop tracking this session's walk (tab *Joint loop*).

    Every control change re-runs the loop (the newest change wins while one runs), through
    `joint_loop.simulate_joint_loops`, which `POST /api/joint-loop` uses too.
    """

    def __init__(self, session: Session, gui) -> None:
        self.session = session
        march = session.params.controller.march
        self.joint = gui.add_dropdown("joint", JOINT_NAMES, initial_value="left_ankle")
        self.ts = gui.add_slider(
            "Ts (ms)", min=0.1, max=20.0, step=0.1, initial_value=session.params.controller.ts_ms
        )
        gains = march.left_ankle
        self.p = gui.add_number("P gain", gains.p, min=0.0, max=1.0, step=0.0001)
        self.i = gui.add_number("I gain", gains.i, min=0.0, max=1.0, step=0.0001)
        self.d = gui.add_number("D gain", gains.d, min=0.0, max=1.0, step=0.0001)
        self.method = gui.add_dropdown(
            "setpoint sampling", ("round", "floor", "ceil"), initial_value="round"
        )
        self.period = gui.add_slider(
            "setpoint period (ms)", min=0.1, max=50.0, step=0.1, initial_value=1.0
        )
        self.load = gui.add_dropdown("load", ("walk torque", "none"), initial_value="walk torque")
        self.result_box = gui.add_markdown("")
        self.plot = gui.add_uplot(
            data=(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2)),
            series=(
                viser.uplot.Series(label="t (s)"),
                viser.uplot.Series(label="setpoint (°)", stroke="#1f77b4", width=1.5),
                viser.uplot.Series(label="response (°)", stroke="#d62728", width=1.5),
                viser.uplot.Series(label="error (°)", stroke="#7f7f7f", width=1.0),
            ),
            title="joint loop: setpoint, response and error (°)",
            scales={"x": viser.uplot.Scale(time=False, auto=True)},
            legend=viser.uplot.Legend(show=True),
            aspect=1.4,
        )

        @self.joint.on_update
        def _(_) -> None:
            g = getattr(self.session.params.controller.march, self.joint.value)
            self.p.value, self.i.value, self.d.value = g.p, g.i, g.d
            self.request()

        for control in (self.ts, self.p, self.i, self.d, self.method, self.period, self.load):
            control.on_update(lambda _: self.request())
        self._pending = False
        self._wake = threading.Condition()
        threading.Thread(target=self._run_loop, daemon=True, name="joint-loop").start()
        self.request()

    def request(self) -> None:
        with self._wake:
            self._pending = True
            self._wake.notify()

    def _run_loop(self) -> None:
        while not self.session._closed:
            with self._wake:
                while not self._pending and not self.session._closed:
                    self._wake.wait(timeout=1.0)
                self._pending = False
            if not self.session._closed:
                self.run()

    def run(self) -> None:
        """Simulate the chosen joint tracking the walk and show the metrics of Table 8-1."""
        s = self.session
        solution, params = s.solution, s.params
        column = JOINT_NAMES.index(self.joint.value)
        gains = joint_loop.Gains(
            p=float(self.p.value), i=float(self.i.value), d=float(self.d.value)
        )
        t, q = solution.walk.t, solution.walk.q[:, column]
        if self.load.value == "walk torque":
            case = joint_loop.walk_loop_case(t, q, solution.torque[:, column], gains)
        else:
            case = joint_loop.LoopCase(
                gains, joint_loop.TrajectoryReference(t, np.degrees(q)), joint_loop.NoLoad()
            )
        started = time.perf_counter()
        try:
            (result,) = joint_loop.simulate_joint_loops(
                params,
                [case],
                ts_ms=float(self.ts.value),
                setpoint_method=self.method.value,
                setpoint_period_ms=float(self.period.value),
            )
        except BipedWorkbenchError as error:
            self.result_box.content = f"**Refused:** {error}"
            return
        elapsed = 1000 * (time.perf_counter() - started)
        m = result.metrics
        rec = result.recommended_ts_ms
        warning = (
            f"\n\n**Warning: the duty saturates in {100 * result.saturated_fraction:.1f} % of the periods.**"
            if result.saturated_fraction > 0
            else ""
        )
        self.result_box.content = (
            f"**{self.joint.value}**, Ts {float(self.ts.value):.1f} ms: error RMS {m.rms_deg:.3f}°, "
            f"ABS {m.abs_deg:.3f}°, max {m.max_deg:.3f}°, delay {m.delay_s:.3f} s "
            f"(raw RMS {m.raw_rms_deg:.3f}°; Table 8-1's metrics). Recommended Ts: "
            f"{rec['sensor'][0]:.2f}–{rec['sensor'][1]:.2f} ms by the sensor (6.3.1), "
            f"{rec['controller'][0]:.2f}–{rec['controller'][1]:.2f} ms by the controller (6.3.2). "
            f"Simulated in {elapsed:.0f} ms.{warning}"
        )
        step = max(1, len(result.t_s) // PLOT_POINTS)
        self.plot.data = (
            result.t_s[::step],
            result.setpoint_deg[::step],
            result.response_deg[::step],
            result.error_deg[::step],
        )


class Workbench:
    """The viser server: a session per connected browser tab and one playback clock."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        # viser prints its own address; the page's is the one to open, so keep it quiet.
        with contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        self.sessions: dict[int, Session] = {}
        self.edits = EditTracker()
        self._lock = threading.Lock()
        self._running = True
        self._left_at: float | None = None  # when a tab last left, until its memory is freed

        @self.server.on_client_connect
        def _(client: viser.ClientHandle) -> None:
            session = Session(client, self.edits)
            with self._lock:
                self.sessions[client.client_id] = session

        @self.server.on_client_disconnect
        def _(client: viser.ClientHandle) -> None:
            with self._lock:
                session = self.sessions.pop(client.client_id, None)
            if session is not None:
                session.close()
                self._left_at = time.monotonic()

        self._clock = threading.Thread(target=self._play, daemon=True, name="playback")
        self._clock.start()

    @property
    def port(self) -> int:
        return self.server.get_port()

    def _play(self) -> None:
        """Pose every session's scene on a fixed schedule (no drift).

        The period is FRAME_PERIOD_S while the posing takes at most half of it; with many
        sessions it stretches so posing never takes more than half the process's time —
        and no more than POSE_SHARE_WHILE_EDITING of it while any session has an edit being
        solved: a student waiting for an edit's result waits on the walk solve, not behind
        thirty scenes being posed. Every tab's animation slows down a little under load
        rather than edits waiting seconds.
        """
        last = time.monotonic()
        deadline = last
        period = FRAME_PERIOD_S
        while self._running:
            now = time.monotonic()
            dt, last = now - last, now
            with self._lock:
                sessions = list(self.sessions.values())
            for session in sessions:
                session.plot_period_s = PLOT_PERIOD_S * max(1.0, len(sessions) / 4)
                with contextlib.suppress(Exception):  # a tab that closed mid-frame
                    session.tick(dt)
            self._release_left_memory()
            busy = time.monotonic() - now
            editing = self.edits.busy
            needed = busy / (POSE_SHARE_WHILE_EDITING if editing else POSE_SHARE)
            # While an edit waits, stretch at once; otherwise follow the posing time smoothly,
            # so that one slow frame (a collection, a busy core) does not halve the rate.
            stretch_now = editing and needed > period
            period = max(FRAME_PERIOD_S, needed if stretch_now else 0.8 * period + 0.2 * needed)
            deadline = max(deadline + period, time.monotonic() - period)
            time.sleep(max(0.0, deadline - time.monotonic()))

    def _release_left_memory(self) -> None:
        """Once tabs have left (and their threads have ended), give their memory back.

        A session's panel callbacks and handles refer to one another, so only the cyclic
        garbage collector frees a closed session; then the C heap is trimmed.
        """
        left_at = self._left_at
        if left_at is None or time.monotonic() - left_at < MEMORY_RELEASE_DELAY_S:
            return
        self._left_at = None
        gc.collect()
        release_free_memory()

    def stop(self) -> None:
        self._running = False
        self.server.stop()
