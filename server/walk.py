"""The walk: joint trajectories and the robot's placement in the world, from a gait spec.

Single support. The joint angles follow cardinal Hermite splines through the critical
points (equations 4.2.1–4.2.4); the stance sole lies flat and still on the ground and the
pelvis hangs from it.

Double support. As in section 4.2, the waist (hip point) coordinates, the pelvis pitch and
each foot's angle to the ground are interpolated, and the leg angles come from the
closed-form inverse kinematics of equations (2.5.1)–(2.5.2). A foot flat at one end of the
double support and tilted at the other turns about the sole edge that stays on the
ground — the toe and heel virtual joints of section 3.1.3 — so no sole slides or sinks.

Critical points at the ends of a double support are made consistent with its contacts:
the landing foot's ankle is moved vertically until its lowest edge touches the ground, and
the leaving foot's ankle is put where its pivot edge is; the hip, the pelvis and the foot's
angle keep the table's values and the leg is re-solved by the same inverse kinematics. The
joint velocity at those points is the double support's own, so the trajectories are C¹
and a landing foot arrives, and a leaving foot departs, with its contact edge at rest.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from robot_description import JOINT_NAMES, RobotParameters, joint_positions_from_thesis
from server import _walk_kernels, hermite
from server.errors import GaitError
from server.gait_spec import GaitSpec
from server.kinematics import LegGeometry, down, rotate_sagittal, two_link_ik

SIDES = ("right", "left")
FLAT_TOLERANCE_RAD = np.radians(0.05)
# A foot that lands or leaves a double support tilted less than this is made flat there
# (the posture's least-norm contact change absorbs it): rolling on an edge by a sliver of
# a degree makes the closed loop graze the ground with the other edge, so a nudge of one
# slider would otherwise turn a flat landing into a refused gait.
FLAT_LANDING_RAD = np.radians(2.0)
# A sole point counts as below the ground deeper than this: a spline that brings a foot to
# rest on the ground can graze it by a few micrometres on the way.
GROUND_TOLERANCE_M = 1e-4
# The swing foot's clearance is checked and lifted on a grid of its own, whatever the output
# rate: 50 Hz, and at least 64 points per sub-interval, so a fast gait is sampled as finely
# relative to its motion. Between its points the sole's lowest height is off by about
# (spacing)² × its vertical acceleration / 8: under 0.03 mm for Table 4-1 (checked at 2 kHz).
CLEARANCE_GRID_HZ = 50.0
CLEARANCE_GRID_MIN_POINTS = 64
LEG_COLUMNS = {
    side: tuple(JOINT_NAMES.index(f"{side}_{joint}") for joint in ("hip", "knee", "ankle"))
    for side in SIDES
}
LEGS = [column for side in SIDES for column in LEG_COLUMNS[side]]
WAIST = JOINT_NAMES.index("waist")
# Row of Table 4-1 (θ1'..θ6', θT1') that drives each URDF joint, for its tension.
ROW_OF_JOINT = {
    "left_ankle": 0,
    "left_knee": 1,
    "left_hip": 2,
    "right_hip": 3,
    "right_knee": 4,
    "right_ankle": 5,
    "waist": 6,
}


def other(side: str) -> str:
    return "left" if side == "right" else "right"


@dataclass(frozen=True)
class FootContact:
    """How a foot touches the ground through a double support.

    `kind` is "flat" (the whole sole stays down) or "heel" / "toe" (the foot turns about
    that edge while tilted); `sole_x` is the world x of the sole centre when the foot is
    flat, `edge_x` the world x of the edge it turns about.
    """

    kind: str
    sole_x: float
    edge_x: float


@dataclass(frozen=True)
class Placement:
    """Hip point (x, z), pelvis pitch and each foot's pitch at one instant, world frame."""

    hip_xz: np.ndarray
    pelvis_pitch: float
    foot_pitch: dict[str, float]


@dataclass(frozen=True)
class Segment:
    """Consecutive sub-intervals with one support state.

    Single support: `stance_x` is the stance sole centre's world x. Double support:
    `contacts` per foot and the placements at both ends.
    """

    support: str
    first_knot: int
    last_knot: int
    stance_x: float = 0.0
    reference: str = "left"
    contacts: dict[str, FootContact] = field(default_factory=dict)
    start: Placement | None = None
    end: Placement | None = None


@dataclass(frozen=True)
class WalkKinematics:
    """The solved walk's kinematics over N samples.

    Attributes:
        t: (N,) time in [s].
        interval: (N,) index of each sample's sub-interval.
        q, qd, qdd: (N, 7) URDF joint positions [rad], velocities [rad/s], accelerations
            [rad/s²], in JOINT_NAMES order.
        hip_xz, hip_xz_dot, hip_xz_ddot: (N, 2) pelvis origin in the sagittal plane
            (x forward, z up) [m], [m/s], [m/s²].
        pelvis_pitch, pelvis_pitch_dot, pelvis_pitch_ddot: (N,) about +y.
        foot_pitch: per foot, (N,) pitch about +y [rad].
        contact_kind: per foot, (N,) "flat", "heel", "toe", or "" in the air.
        contact_x: per foot, (N,) world x of the sole centre (flat) or the contact edge.
        segments: the support segments.
        knot_times: (K,) [s]; knot_q: (K, 7) the critical points' joint positions after the
            double-support adjustment (waist NaN where the table has no knot).
        clearance_lifts: (interval name, lift [m]) of each single support whose swing foot
            had to be lifted clear of the ground.
    """

    t: np.ndarray
    interval: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    hip_xz: np.ndarray
    hip_xz_dot: np.ndarray
    hip_xz_ddot: np.ndarray
    pelvis_pitch: np.ndarray
    pelvis_pitch_dot: np.ndarray
    pelvis_pitch_ddot: np.ndarray
    foot_pitch: dict[str, np.ndarray]
    contact_kind: dict[str, np.ndarray]
    contact_x: dict[str, np.ndarray]
    segments: tuple[Segment, ...]
    knot_times: np.ndarray
    knot_q: np.ndarray
    clearance_lifts: tuple[tuple[str, float], ...] = ()

    def in_contact(self, side: str) -> np.ndarray:
        return self.contact_kind[side] != ""


def knot_joint_positions(spec: GaitSpec, params: RobotParameters) -> np.ndarray:
    """(K, 7) URDF joint positions of the critical points; waist NaN where not a knot.

    Raises:
        GaitError: if an angle is outside its joint's limits, naming the critical point.
    """
    rows = []
    for point in spec.critical_points:
        waist = point.theta_t1_deg if point.theta_t1_deg is not None else np.nan
        q = joint_positions_from_thesis(np.radians([*point.theta_deg, waist]), "left")
        for column, name in enumerate(JOINT_NAMES):
            if np.isnan(q[column]):
                continue
            limit = getattr(params.joints, name)
            value = np.degrees(q[column])
            if not limit.lower_deg <= value <= limit.upper_deg:
                raise GaitError(
                    f"critical point {point.label}: {name} at {value:.1f}° (URDF sign) is "
                    f"outside its limits [{limit.lower_deg:g}°, {limit.upper_deg:g}°]"
                )
        rows.append(q)
    return np.array(rows)


def _segments(spec: GaitSpec) -> list[tuple[str, int, int]]:
    """(support, first knot, last knot) of each run of sub-intervals with one support."""
    runs: list[tuple[str, int, int]] = []
    start = 0
    for index in range(1, len(spec.intervals) + 1):
        if index == len(spec.intervals) or (
            spec.intervals[index].support != spec.intervals[start].support
        ):
            runs.append((spec.intervals[start].support, start, index))
            start = index
    return runs


def _tilt_kind(pitch: float) -> str:
    """The edge that stays down: a positive pitch about +y lowers the toe."""
    if abs(pitch) < FLAT_LANDING_RAD:
        return "flat"
    return "toe" if pitch > 0 else "heel"


class WalkSolver:
    """Builds the walk's kinematics for one robot's leg geometry."""

    def __init__(self, geometry: dict[str, LegGeometry], params: RobotParameters) -> None:
        self.geometry = geometry
        self.params = params

    # -- geometry of one posture -------------------------------------------------------

    def _edge(self, side: str, kind: str) -> float:
        g = self.geometry[side]
        return {"heel": g.heel_m, "toe": g.toe_m, "flat": g.sole_forward_m}[kind]

    def _flat_ankle(self, side: str, sole_x: float) -> np.ndarray:
        g = self.geometry[side]
        return np.array([sole_x - g.sole_forward_m, g.ankle_height_m])

    def _hang_from(self, q: np.ndarray, side: str, foot_pitch: float, ankle_xz: np.ndarray):
        """Hip point and pelvis pitch of posture q when `side`'s foot is placed so."""
        g = self.geometry[side]
        hip_c, knee_c, ankle_c = LEG_COLUMNS[side]
        beta_shank = foot_pitch - q[ankle_c]
        beta_thigh = beta_shank - q[knee_c]
        knee = ankle_xz - g.shank_m * down(np.array(beta_shank))
        hip = knee - g.thigh_m * down(np.array(beta_thigh))
        return hip, float(beta_thigh - q[hip_c])

    def _foot_of(self, q: np.ndarray, side: str, hip_xz: np.ndarray, pelvis_pitch: float):
        """Ankle position and foot pitch of `side` in posture q from the hip and pelvis."""
        g = self.geometry[side]
        hip_c, knee_c, ankle_c = LEG_COLUMNS[side]
        beta_thigh = pelvis_pitch + q[hip_c]
        beta_shank = beta_thigh + q[knee_c]
        ankle = (
            hip_xz + g.thigh_m * down(np.array(beta_thigh)) + g.shank_m * down(np.array(beta_shank))
        )
        return ankle, float(beta_shank + q[ankle_c])

    def _placement(self, q: np.ndarray, side: str, sole_x: float) -> Placement:
        """Placement of posture q standing flat on `side`'s foot at `sole_x`."""
        hip, pelvis = self._hang_from(q, side, 0.0, self._flat_ankle(side, sole_x))
        _, pitch = self._foot_of(q, other(side), hip, pelvis)
        return Placement(hip, pelvis, {side: 0.0, other(side): pitch})

    def _ankle_on_edge(self, side: str, kind: str, edge_x: float, pitch: float) -> np.ndarray:
        """Ankle position of a foot tilted by `pitch` whose `kind` edge rests at edge_x."""
        dx, dz = rotate_sagittal(
            np.asarray(pitch), self._edge(side, kind), -self.geometry[side].ankle_height_m
        )
        return np.array([edge_x - float(dx), -float(dz)])

    def _resolve_leg(self, q, side, hip, pelvis, ankle, foot_pitch, label, interval_name):
        """Re-solve one leg of posture q (in place) to put its ankle at `ankle`."""
        g = self.geometry[side]
        try:
            beta_t, beta_s = two_link_ik(
                hip[None], ankle[None], g.thigh_m, g.shank_m, lambda _: f"critical point {label}"
            )
        except ValueError as error:
            raise GaitError(
                f"{error}: the {side} foot cannot reach its contact in '{interval_name}'"
            ) from None
        hip_c, knee_c, ankle_c = LEG_COLUMNS[side]
        q[hip_c] = beta_t[0] - pelvis
        q[knee_c] = beta_s[0] - beta_t[0]
        q[ankle_c] = foot_pitch - beta_s[0]

    # -- contacts ------------------------------------------------------------------------

    def _other_foot(self, q: np.ndarray, reference: str, sole_x: float):
        """Ankle (x, z), pitch of the other foot, and the hip and pelvis pitch, of posture q
        standing flat on `reference`'s foot with its sole centre at `sole_x`."""
        g = self.geometry[reference]
        hip_c, knee_c, ankle_c = LEG_COLUMNS[reference]
        beta_s = -q[ankle_c]
        beta_t = beta_s - q[knee_c]
        pelvis = beta_t - q[hip_c]
        hip_x = sole_x - g.sole_forward_m + g.shank_m * np.sin(beta_s) + g.thigh_m * np.sin(beta_t)
        hip_z = g.ankle_height_m + g.shank_m * np.cos(beta_s) + g.thigh_m * np.cos(beta_t)
        side = other(reference)
        h = self.geometry[side]
        hip_c, knee_c, ankle_c = LEG_COLUMNS[side]
        beta_t2 = pelvis + q[hip_c]
        beta_s2 = beta_t2 + q[knee_c]
        ankle = np.array(
            [
                hip_x - h.thigh_m * np.sin(beta_t2) - h.shank_m * np.sin(beta_s2),
                hip_z - h.thigh_m * np.cos(beta_t2) - h.shank_m * np.cos(beta_s2),
            ]
        )
        return ankle, beta_s2 + q[ankle_c], np.array([hip_x, hip_z]), pelvis

    def _edge_point(self, side: str, kind: str, ankle: np.ndarray, pitch: float) -> np.ndarray:
        dx, dz = rotate_sagittal(
            np.asarray(pitch), self._edge(side, kind), -self.geometry[side].ankle_height_m
        )
        return ankle + np.stack([dx, dz])

    def _make_contact(self, q, reference, sole_x, condition, label, what) -> None:
        """Move posture q (in place, six leg joints) by the least-norm change that puts the
        other foot in contact (Gauss-Newton, compiled: `_walk_kernels.make_contact`).

        `condition` is (point, target, rows): the point of the other foot, (x, z) from its
        ankle in the foot's frame, minus `target` (world x, z), and the foot's pitch; `rows`
        says which of those three must be zero.
        """
        point, target, rows = condition
        g, h = self.geometry[reference], self.geometry[other(reference)]
        try:
            solved = _walk_kernels.make_contact(
                q,
                np.array(LEG_COLUMNS[reference]),
                np.array(LEG_COLUMNS[other(reference)]),
                np.array([g.thigh_m, g.shank_m, g.ankle_height_m, g.sole_forward_m]),
                np.array([h.thigh_m, h.shank_m]),
                float(sole_x),
                np.array(point, dtype=float),
                np.array(target, dtype=float),
                np.array(rows),
            )
        except np.linalg.LinAlgError:
            solved = False  # a singular posture: no least-norm step exists
        if not solved:
            raise GaitError(f"critical point {label}: cannot {what}")

    def _double_support(self, spec, runs, index, knots_q, sole_x) -> Segment:
        """Contacts and end placements of one double support; adjusts its end knots.

        `sole_x` (world x of each sole centre when flat) is updated for the feet that land.
        """
        support, ka, kb = runs[index]
        before = runs[index - 1][0] if index > 0 else None
        after = runs[index + 1][0] if index + 1 < len(runs) else None
        labels = [point.label for point in spec.critical_points]

        # Start: the foot that carried the robot stands flat; the other touches down on its
        # lowest edge (or flat), wherever the table puts it along x.
        reference = before or "left"
        landing = other(reference)
        g_land = self.geometry[landing]
        _, pitch, _, _ = self._other_foot(knots_q[ka], reference, sole_x[reference])
        land_kind = _tilt_kind(pitch) if before else "flat"
        ankle_point = (0.0, 0.0)
        edge_point = (self._edge(landing, land_kind), -g_land.ankle_height_m)
        if land_kind == "flat" and before is None:
            target_x = sole_x[landing] - g_land.sole_forward_m
            condition = (ankle_point, (target_x, g_land.ankle_height_m), (True, True, True))
        elif land_kind == "flat":
            condition = (ankle_point, (0.0, g_land.ankle_height_m), (False, True, True))
        else:
            condition = (edge_point, (0.0, 0.0), (False, True, False))

        self._make_contact(
            knots_q[ka],
            reference,
            sole_x[reference],
            condition,
            labels[ka],
            f"put the {landing} foot's {land_kind if land_kind != 'flat' else 'sole'} on the ground",
        )
        ankle, land_pitch, hip_a, pelvis_a = self._other_foot(
            knots_q[ka], reference, sole_x[reference]
        )
        land_edge = self._edge_point(landing, land_kind, ankle, land_pitch)[0]
        # Where the landing sole's centre lies once it has rolled flat about that edge.
        sole_x[landing] = land_edge - self._edge(landing, land_kind) + g_land.sole_forward_m
        start = Placement(
            hip_a, pelvis_a, {reference: 0.0, landing: 0.0 if land_kind == "flat" else land_pitch}
        )

        # End: the foot that carries on stands flat; the other leaves on its edge, which stays
        # where it touched the ground.
        carrier = after or reference
        leaving = other(carrier)
        g_leave = self.geometry[leaving]
        _, pitch, _, _ = self._other_foot(knots_q[kb], carrier, sole_x[carrier])
        leave_kind = _tilt_kind(pitch) if after else "flat"
        if leaving == landing and land_kind != "flat" and leave_kind not in ("flat", land_kind):
            raise GaitError(
                f"critical point {labels[kb]}: the {leaving} foot would rock from its "
                f"{land_kind} onto its {leave_kind} within one double support"
            )
        edge_x = sole_x[leaving] - g_leave.sole_forward_m + self._edge(leaving, leave_kind)
        if leave_kind == "flat":
            flat_ankle = (sole_x[leaving] - g_leave.sole_forward_m, g_leave.ankle_height_m)
            condition = ((0.0, 0.0), flat_ankle, (True, True, True))
        else:
            edge_point = (self._edge(leaving, leave_kind), -g_leave.ankle_height_m)
            condition = (edge_point, (edge_x, 0.0), (True, True, False))

        self._make_contact(
            knots_q[kb],
            carrier,
            sole_x[carrier],
            condition,
            labels[kb],
            f"keep the {leaving} foot's {leave_kind if leave_kind != 'flat' else 'sole'} where it touched the ground",
        )
        _, leave_pitch, hip_b, pelvis_b = self._other_foot(knots_q[kb], carrier, sole_x[carrier])
        end = Placement(
            hip_b, pelvis_b, {carrier: 0.0, leaving: 0.0 if leave_kind == "flat" else leave_pitch}
        )

        kinds = {landing: {land_kind}, reference: {"flat"}}
        kinds[leaving].add(leave_kind)
        contacts = {}
        for side in SIDES:
            tilted = kinds[side] - {"flat"}
            kind = tilted.pop() if tilted else "flat"
            g = self.geometry[side]
            contacts[side] = FootContact(
                kind, sole_x[side], sole_x[side] - g.sole_forward_m + self._edge(side, kind)
            )
        return Segment(
            support, ka, kb, reference=reference, contacts=contacts, start=start, end=end
        )

    # -- the solve ----------------------------------------------------------------------

    def solve(self, spec: GaitSpec, rate_hz: float) -> WalkKinematics:
        knot_t = spec.knot_times_s()
        knots_q = knot_joint_positions(spec, self.params)
        self._labels = [point.label for point in spec.critical_points]
        tension = spec.tension.as_array()
        self._tension = np.array([tension[ROW_OF_JOINT[name]] for name in JOINT_NAMES])

        runs = _segments(spec)
        sole_x = {"right": 0.0, "left": 0.0}
        segments: list[Segment] = []
        for index, (support, ka, kb) in enumerate(runs):
            if support == "both":
                segments.append(self._double_support(spec, runs, index, knots_q, sole_x))
            else:
                segments.append(Segment(support, ka, kb, stance_x=sole_x[support]))

        t = np.arange(0.0, spec.duration_s + 0.5 / rate_hz, 1.0 / rate_hz)
        t[-1] = min(t[-1], spec.duration_s)
        interval = np.clip(np.searchsorted(knot_t, t, side="right") - 1, 0, len(spec.intervals) - 1)
        n = len(t)
        q, qd, qdd = np.zeros((n, 7)), np.zeros((n, 7)), np.zeros((n, 7))
        hip, hip_d, hip_dd = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2))
        pelvis, pelvis_d, pelvis_dd = np.zeros(n), np.zeros(n), np.zeros(n)
        foot_pitch = {side: np.zeros(n) for side in SIDES}
        # Fixed-width strings, not objects: comparisons on them run in C.
        contact_kind = {side: np.full(n, "", dtype="<U4") for side in SIDES}
        contact_x = {side: np.zeros(n) for side in SIDES}

        # Joint-space knot velocities: cardinal everywhere (C¹ splines through every critical
        # point), then, at a double support's ends, the loop-closing joints get the double
        # support's own velocity.
        velocity = hermite.cardinal_velocities(knot_t, knots_q[:, LEGS], self._tension[LEGS])
        velocities = {k: velocity[k].copy() for k in range(len(knot_t))}
        overrides: dict[tuple[int, int], float] = {}
        clearance_lifts: list[tuple[str, float]] = []

        for segment in segments:
            if segment.support != "both":
                continue
            ka, kb = segment.first_knot, segment.last_knot
            segment_rows = _rows_of(interval, ka, kb)
            samples = np.concatenate([t[segment_rows], knot_t[[ka, kb]]])
            solved = self._close_double_support(segment, knot_t, knots_q, velocity, samples)
            _, (sq, sqd, sqdd), (h, hd, hdd), (p, pd, pdd), pitches, dependent = solved
            q[segment_rows, LEGS], qd[segment_rows, LEGS], qdd[segment_rows, LEGS] = (
                sq[:-2],
                sqd[:-2],
                sqdd[:-2],
            )
            hip[segment_rows], hip_d[segment_rows], hip_dd[segment_rows] = h[:-2], hd[:-2], hdd[:-2]
            pelvis[segment_rows], pelvis_d[segment_rows], pelvis_dd[segment_rows] = (
                p[:-2],
                pd[:-2],
                pdd[:-2],
            )
            for leg_index in dependent:
                overrides[(ka, leg_index)] = sqd[-2, leg_index]
                overrides[(kb, leg_index)] = sqd[-1, leg_index]
            for side in SIDES:
                contact = segment.contacts[side]
                foot_pitch[side][segment_rows] = pitches[side][:-2]
                flat = np.abs(pitches[side][:-2]) < FLAT_TOLERANCE_RAD
                contact_kind[side][segment_rows] = np.where(flat, "flat", contact.kind)
                contact_x[side][segment_rows] = np.where(flat, contact.sole_x, contact.edge_x)

        for segment in segments:
            if segment.support == "both":
                continue
            ka, kb = segment.first_knot, segment.last_knot
            segment_rows = _rows_of(interval, ka, kb)
            knots = np.arange(ka, kb + 1)
            v = np.array([velocities[k] for k in knots])
            for (knot, leg_index), value in overrides.items():
                if knot in (ka, kb):
                    v[knots.tolist().index(knot), leg_index] = value
            value, d1, d2 = hermite.evaluate(
                knot_t[knots], knots_q[knots][:, LEGS], v, t[segment_rows]
            )
            q[segment_rows, LEGS], qd[segment_rows, LEGS], qdd[segment_rows, LEGS] = value, d1, d2
            stance = segment.support
            hang = self._hang_samples(
                stance, segment.stance_x, q[segment_rows], qd[segment_rows], qdd[segment_rows]
            )
            hip[segment_rows], hip_d[segment_rows], hip_dd[segment_rows] = hang[:3]
            pelvis[segment_rows], pelvis_d[segment_rows], pelvis_dd[segment_rows] = hang[3:]
            # The swing sole's clearance is found on a grid of its own, whatever the output
            # rate, so the walk does not depend on how it is sampled (a lift found on the
            # samples differed with the rate, and a coarse rate missed grazes between them).
            grid, lowest_on_grid, grid_hang, grid_q = self._swing_on_grid(
                stance, segment.stance_x, knot_t[knots], knots_q[knots][:, LEGS], v
            )
            for k in range(ka, kb):
                # One sub-interval at a time, so the lift is local and every knot is kept.
                on_grid = slice(
                    int(np.searchsorted(grid, knot_t[k], "left")),
                    int(np.searchsorted(grid, knot_t[k + 1], "right")),
                )
                if lowest_on_grid[on_grid].min() >= -GROUND_TOLERANCE_M:
                    continue
                lift, per_metre = self._ground_lift(
                    other(stance),
                    grid_hang[0][on_grid],
                    grid_hang[3][on_grid],
                    (knot_t[k], knot_t[k + 1]),
                    grid[on_grid],
                    grid_q[on_grid],
                )
                if lift <= 0.0:
                    continue
                rows = _rows_of(interval, k, k + 1)
                _apply_lift(
                    lift,
                    per_metre,
                    (knot_t[k], knot_t[k + 1]),
                    t[rows],
                    q,
                    qd,
                    qdd,
                    rows,
                    swing=other(stance),
                )
                clearance_lifts.append((spec.intervals[k].name, lift))
            contact_kind[stance][segment_rows] = "flat"
            contact_x[stance][segment_rows] = segment.stance_x
            swing = other(stance)
            foot_pitch[swing][segment_rows] = hang[3] + q[segment_rows][
                :, list(LEG_COLUMNS[swing])
            ].sum(axis=1)

        given = ~np.isnan(knots_q[:, WAIST])
        waist_t, waist_q = knot_t[given], knots_q[given, WAIST]
        waist_v = hermite.cardinal_velocities(waist_t, waist_q, self._tension[WAIST])
        q[:, WAIST], qd[:, WAIST], qdd[:, WAIST] = hermite.evaluate(waist_t, waist_q, waist_v, t)

        walk = WalkKinematics(
            t=t,
            interval=interval,
            q=q,
            qd=qd,
            qdd=qdd,
            hip_xz=hip,
            hip_xz_dot=hip_d,
            hip_xz_ddot=hip_dd,
            pelvis_pitch=pelvis,
            pelvis_pitch_dot=pelvis_d,
            pelvis_pitch_ddot=pelvis_dd,
            foot_pitch=foot_pitch,
            contact_kind=contact_kind,
            contact_x=contact_x,
            segments=tuple(segments),
            knot_times=knot_t,
            knot_q=knots_q,
            clearance_lifts=tuple(clearance_lifts),
        )
        self._check_limits(walk, spec)
        self._check_ground(walk, spec)
        return walk

    def _swing_sole(self, swing: str, hip, pelvis, q):
        """Ankle (N, 2), pitch and lowest sole height of the swing foot."""
        g = self.geometry[swing]
        hip_c, knee_c, ankle_c = LEG_COLUMNS[swing]
        beta_t = pelvis + q[:, hip_c]
        beta_s = beta_t + q[:, knee_c]
        ankle = hip + g.thigh_m * down(beta_t) + g.shank_m * down(beta_s)
        pitch = beta_s + q[:, ankle_c]
        lowest = ankle[:, 1] + _lowest_sole_drop(g, pitch)
        return ankle, pitch, lowest, beta_t, beta_s

    def _swing_on_grid(self, stance: str, stance_x: float, knot_t, knot_legs, knot_v):
        """A single support's legs, pelvis and swing sole on the clearance grid.

        Returns the grid's times (every knot among them), the swing sole's lowest height,
        the pelvis's `_hang_samples` and the joint positions (M, 7) there.
        """
        pieces = [
            np.linspace(
                t0,
                t1,
                max(CLEARANCE_GRID_MIN_POINTS, int(np.ceil((t1 - t0) * CLEARANCE_GRID_HZ))) + 1,
            )
            for t0, t1 in itertools.pairwise(knot_t)
        ]
        grid = np.unique(np.concatenate(pieces))
        q, qd, qdd = (np.zeros((len(grid), len(JOINT_NAMES))) for _ in range(3))
        q[:, LEGS], qd[:, LEGS], qdd[:, LEGS] = hermite.evaluate(knot_t, knot_legs, knot_v, grid)
        hang = self._hang_samples(stance, stance_x, q, qd, qdd)
        _, _, lowest, _, _ = self._swing_sole(other(stance), hang[0], hang[3], q)
        return grid, lowest, hang, q

    def _ground_lift(self, swing, hip, pelvis, span, t, q) -> tuple[float, np.ndarray]:
        """How far to lift a swing foot that the splines would drag through the ground.

        The swing leg's joints get δq·k·s(τ), with δq the joint change that raises the ankle
        by 1 m keeping its x and the foot's pitch (at the deepest point) and
        s(τ) = (4τ(1 − τ))³ over the sub-interval `span`, zero at both ends with its first
        two derivatives, so the walk stays C² there and every critical point keeps its posture.
        Found at the times `t` (the clearance grid): returns k [m] and δq (3,) [rad/m].
        """
        columns = list(LEG_COLUMNS[swing])
        local = q.copy()
        _, _, lowest, beta_t, beta_s = self._swing_sole(swing, hip, pelvis, local)
        g = self.geometry[swing]
        i = int(np.argmin(lowest))
        e_t = np.array([-np.cos(beta_t[i]), np.sin(beta_t[i])])
        e_s = np.array([-np.cos(beta_s[i]), np.sin(beta_s[i])])
        jacobian = np.array(
            [
                [*(g.thigh_m * e_t + g.shank_m * e_s), 1.0],
                [*(g.shank_m * e_s), 1.0],
                [0.0, 0.0, 1.0],
            ]
        ).T  # rows: ankle x, ankle z, pitch; columns: hip, knee, ankle joints
        try:
            per_metre = np.linalg.solve(jacobian, np.array([0.0, 1.0, 0.0]))
        except np.linalg.LinAlgError:
            raise GaitError(
                f"the {swing} foot drags through the ground at t = {t[i]:.2f} s and its leg is "
                f"straight there, so it cannot be lifted clear"
            ) from None
        bump = _bump(span, t)[0]
        lift = 0.0
        for _ in range(8):
            below = (lowest < -GROUND_TOLERANCE_M / 2) & (bump > 0.05)
            if not np.any(below):
                break
            step = float(np.max(-lowest[below] / bump[below])) * 1.05
            lift += step
            local[:, columns] += step * bump[:, None] * per_metre
            _, _, lowest, _, _ = self._swing_sole(swing, hip, pelvis, local)
        return lift, per_metre

    def _hang_samples(self, stance: str, sole_x: float, q, qd, qdd):
        """Pelvis placement and its rates over samples, the stance foot flat and still."""
        g = self.geometry[stance]
        legs = np.stack([q[:, LEGS], qd[:, LEGS], qdd[:, LEGS]])
        _, _, _, hip, pelvis, _ = _walk_kernels.stand_and_close(
            _walk_kernels.IN_THE_AIR,
            np.zeros((3, len(q))),
            legs,
            np.array([LEGS.index(c) for c in LEG_COLUMNS[stance]]),
            np.array([LEGS.index(c) for c in LEG_COLUMNS[other(stance)]]),
            np.array([sole_x, g.sole_forward_m, g.ankle_height_m]),
            np.array([g.thigh_m, g.shank_m]),
            np.zeros(2),
            np.zeros(3),
            np.zeros(2),
        )
        return hip[0], hip[1], hip[2], pelvis[0], pelvis[1], pelvis[2]

    def _close_double_support(self, segment, knot_t, knots_q, velocity, samples):
        """One double support: the reference foot's chain from the splines, the loop closed.

        The foot that stood flat at the start (the reference) turns about its contact edge
        by an angle interpolated between the ends; its leg's joints and, if the other foot
        turns about an edge too, the other hip follow the same joint splines as single
        support. The other leg then closes the loop in closed form: its ankle lies at the
        shank's length from its knee and at a fixed distance from its contact edge (the
        triangle knee–ankle–edge), or, for a foot flat throughout, its knee closes the
        hip–knee–ankle triangle of equations (2.5.1)–(2.5.2).

        Returns the six leg joints' (q, qd, qdd) at `samples`, the hip and pelvis motion,
        each foot's pitch, and the leg columns (indices into LEGS) that closed the loop.
        """
        ka, kb = segment.first_knot, segment.last_knot
        ref = segment.reference
        oth = other(ref)
        c_ref, c_oth = segment.contacts[ref], segment.contacts[oth]
        times = knot_t[ka : kb + 1]
        legs_q = knots_q[ka : kb + 1][:, LEGS]
        legs_v = velocity[ka : kb + 1].copy()
        ref_cols = [LEGS.index(c) for c in LEG_COLUMNS[ref]]
        oth_cols = [LEGS.index(c) for c in LEG_COLUMNS[oth]]
        dependent = oth_cols[1:] if c_oth.kind != "flat" else oth_cols

        # The reference foot's pitch: flat and still at the start; at the end its rate is
        # whatever leaves the other foot still, if the other carries on flat.
        end_pitch = segment.end.foot_pitch[ref] if c_ref.kind != "flat" else 0.0

        at_end = np.concatenate([samples, [knot_t[kb]]])
        joints = hermite.evaluate(times, legs_q, legs_v, at_end)
        pitch_t = knot_t[[ka, kb]]
        # The pitch spline is linear in its end rate: base curve plus rate times a basis.
        base = hermite.evaluate(pitch_t, np.array([0.0, end_pitch]), np.zeros(2), at_end)
        unit = hermite.evaluate(pitch_t, np.zeros(2), np.array([0.0, 1.0]), at_end)
        if c_ref.kind == "flat":
            base = unit = tuple(np.zeros_like(at_end) for _ in range(3))

        def closure(rate: float, rows: slice):
            pitch = tuple(b[rows] + rate * u[rows] for b, u in zip(base, unit, strict=True))
            return self._closure(
                segment,
                ref,
                oth,
                pitch,
                tuple(j[rows] for j in joints),
                ref_cols,
                oth_cols,
                at_end[rows],
            )

        rate = 0.0
        if c_ref.kind != "flat" and c_oth.kind != "flat":
            # The other foot must end flat and still: its pitch rate at the end is linear in
            # the reference foot's end rate.
            last = slice(-1, None)
            zero = closure(0.0, last)[3][oth][1][0]
            one = closure(1.0, last)[3][oth][1][0]
            rate = -zero / (one - zero) if abs(one - zero) > 1e-12 else 0.0
        jq, hipm, pelvism, pitch_motion = closure(rate, slice(0, len(samples)))
        pitches = {side: pitch_motion[side][0] for side in SIDES}
        return (
            LEGS,
            jq,
            hipm,
            pelvism,
            pitches,
            dependent,
        )

    def _closure(self, segment, ref, oth, ref_pitch, joints, ref_cols, oth_cols, at):
        """Kinematics of one double support given the reference foot's pitch and the splines.

        The per-sample work is one compiled pass (`_walk_kernels.stand_and_close`);
        here the contact geometry is set up and a broken reach limit becomes a GaitError.
        """
        g_r, g_o = self.geometry[ref], self.geometry[oth]
        c_ref, c_oth = segment.contacts[ref], segment.contacts[oth]
        target, start = np.zeros(3), np.zeros(2)
        if c_oth.kind == "flat":
            side_by_side = (
                c_ref.kind == "flat" and abs(c_ref.sole_x - c_oth.sole_x) < 1e-12 and g_r == g_o
            )
            # Feet side by side: the legs move alike (Table 2-2, start and stop).
            case = _walk_kernels.CLOSE_SIDE_BY_SIDE if side_by_side else _walk_kernels.CLOSE_FLAT
            target[:2] = self._flat_ankle(oth, c_oth.sole_x)
        else:
            case = _walk_kernels.CLOSE_EDGE
            edge_o = (self._edge(oth, c_oth.kind), -g_o.ankle_height_m)
            target[:] = (c_oth.edge_x, *edge_o)
            dx, dz = rotate_sagittal(np.asarray(segment.start.foot_pitch[oth]), *edge_o)
            start[:] = (c_oth.edge_x - float(dx), -float(dz))
        stacked = np.array(joints, dtype=float)  # (3, N, 6), a copy the kernel writes into
        status, i, distance, hip, pelvis, o_pitch = _walk_kernels.stand_and_close(
            case,
            np.array(ref_pitch, dtype=float),
            stacked,
            np.array(ref_cols),
            np.array(oth_cols),
            np.array([c_ref.edge_x, self._edge(ref, c_ref.kind), g_r.ankle_height_m]),
            np.array([g_r.thigh_m, g_r.shank_m]),
            np.array([g_o.thigh_m, g_o.shank_m]),
            target,
            start,
        )
        where = f"{self._where(segment)} at t = {at[i]:.2f} s"
        if status == _walk_kernels.ANKLE_OUT_OF_REACH:
            raise GaitError(
                f"{where}: ankle out of reach, hip-to-ankle L = {distance:.4f} m but "
                f"a + b = {g_o.thigh_m + g_o.shank_m:.4f} m (the {oth} foot's contact is out of "
                f"reach)"
            )
        if status == _walk_kernels.EDGE_OUT_OF_REACH:
            reach = g_o.shank_m + float(np.hypot(target[1], target[2]))
            raise GaitError(
                f"{self._where(segment)}: the {oth} foot's contact is out of reach at "
                f"t = {at[i]:.2f} s (knee to contact edge {distance:.4f} m, shank plus foot "
                f"{reach:.4f} m)"
            )
        pitches = {ref: tuple(ref_pitch), oth: (o_pitch[0], o_pitch[1], o_pitch[2])}
        return (
            (stacked[0], stacked[1], stacked[2]),
            (hip[0], hip[1], hip[2]),
            (pelvis[0], pelvis[1], pelvis[2]),
            pitches,
        )

    def _where(self, segment) -> str:
        return (
            f"double support from critical point {self._labels[segment.first_knot]} to "
            f"{self._labels[segment.last_knot]}"
        )

    # -- checks -------------------------------------------------------------------------

    def _check_limits(self, walk: WalkKinematics, spec: GaitSpec) -> None:
        for column, name in enumerate(JOINT_NAMES):
            limit = getattr(self.params.joints, name)
            values = np.degrees(walk.q[:, column])
            bad = (values < limit.lower_deg - 1e-9) | (values > limit.upper_deg + 1e-9)
            if np.any(bad):
                i = int(np.argmax(bad))
                raise GaitError(
                    f"interval '{spec.intervals[walk.interval[i]].name}': {name} reaches "
                    f"{values[i]:.1f}° at t = {walk.t[i]:.2f} s, outside its limits "
                    f"[{limit.lower_deg:g}°, {limit.upper_deg:g}°]"
                )

    def _check_ground(self, walk: WalkKinematics, spec: GaitSpec) -> None:
        """No sole point below the ground, in the air or in contact."""
        for side in SIDES:
            g = self.geometry[side]
            hip_c, knee_c, _ = LEG_COLUMNS[side]
            beta_t = walk.pelvis_pitch + walk.q[:, hip_c]
            beta_s = beta_t + walk.q[:, knee_c]
            ankle = walk.hip_xz + g.thigh_m * down(beta_t) + g.shank_m * down(beta_s)
            pitch = walk.foot_pitch[side]
            lowest = _lowest_sole_drop(g, pitch) + ankle[:, 1]
            bad = lowest < -GROUND_TOLERANCE_M
            if np.any(bad):
                i = int(np.argmax(bad))
                raise GaitError(
                    f"interval '{spec.intervals[walk.interval[i]].name}': the {side} sole goes "
                    f"{-lowest[i] * 1000:.1f} mm below the ground at t = {walk.t[i]:.2f} s"
                )


def _bump(span: tuple[float, float], t: np.ndarray) -> tuple[np.ndarray, ...]:
    """s(τ) = (4τ(1 − τ))³ over `span` and its first two time derivatives at `t`."""
    t0, t1 = span
    tau = (t - t0) / (t1 - t0)
    bump = (4 * tau * (1 - tau)) ** 3
    bump_d = 3 * (4 * tau * (1 - tau)) ** 2 * 4 * (1 - 2 * tau) / (t1 - t0)
    bump_dd = (
        6 * (4 * tau * (1 - tau)) * (4 * (1 - 2 * tau)) ** 2 - 3 * (4 * tau * (1 - tau)) ** 2 * 8
    ) / (t1 - t0) ** 2
    return bump, bump_d, bump_dd


def _apply_lift(lift, per_metre, span, t, q, qd, qdd, rows, swing: str) -> None:
    """Add the swing leg's lift k·δq·s(τ) and its rates to the samples `rows` (times `t`)."""
    columns = list(LEG_COLUMNS[swing])
    bump, bump_d, bump_dd = _bump(span, t)
    q[rows, columns] += lift * bump[:, None] * per_metre
    qd[rows, columns] += lift * bump_d[:, None] * per_metre
    qdd[rows, columns] += lift * bump_dd[:, None] * per_metre


def _rows_of(interval: np.ndarray, first: int, stop: int) -> slice:
    """The samples of sub-intervals first..stop − 1: one run, as `interval` never decreases."""
    return slice(
        int(np.searchsorted(interval, first, "left")), int(np.searchsorted(interval, stop, "left"))
    )


def _lowest_sole_drop(g: LegGeometry, pitch: np.ndarray) -> np.ndarray:
    """Height [m] of a foot's lowest sole point (heel or toe edge) above its ankle, at pitch β.

    The z of `rotate_sagittal` for both edges, with the pitch's sine and cosine taken once.
    """
    c, s = np.cos(pitch), np.sin(pitch)
    z = -g.ankle_height_m
    return np.minimum(-s * g.heel_m + c * z, -s * g.toe_m + c * z)
