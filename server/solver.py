"""Solve a whole walk: kinematics, world placement, balance and dynamics, in one call.

`solve_gait(params, spec, rate_hz)` is what the API, the scene and the benchmarks call.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import itertools
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from robot_description import JOINT_NAMES, RobotParameters, generate_urdf
from server import balance, dynamics
from server.errors import GaitError
from server.gait_spec import GaitSpec
from server.kinematics import TreeKinematics, cross, leg_geometry, rotate_sagittal
from server.walk import SIDES, WalkKinematics, WalkSolver

MIN_RATE_HZ = 1.0
MAX_RATE_HZ = 2000.0

# glibc's malloc options (malloc.h): M_TRIM_THRESHOLD, M_MMAP_THRESHOLD.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD_BYTES = 32 * 2**20
_TRIM_THRESHOLD_BYTES = 128 * 2**20


def _glibc(name: str) -> Callable[..., Any] | None:
    """glibc's function `name` on Linux; None elsewhere or where the C library lacks it."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        return getattr(ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6"), name)
    except (OSError, AttributeError):
        return None


def _keep_freed_arrays_mapped() -> None:
    """Let glibc reuse freed memory for the walk's array temporaries instead of unmapping it.

    A 1 kHz walk computes on hundreds of (32001,) temporaries of 256 KB. glibc serves
    blocks that size with a fresh mmap, or trims them from its heap as soon as they are
    freed, so every temporary costs page faults on first touch — about a third of the body
    kinematics at 1 kHz. With these thresholds blocks up to 32 MB come from the heap and up
    to 128 MB of freed heap stays mapped for the next temporary. It changes no value, only
    where the memory comes from; it is process-wide, which is why it is done once, here,
    where the walk's solver is loaded. Other C libraries (musl, macOS) are left alone.
    """
    mallopt = _glibc("mallopt")
    if mallopt is None:
        return
    mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_BYTES)
    mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD_BYTES)


_keep_freed_arrays_mapped()


def release_free_memory() -> None:
    """Hand the C heap's free memory back to the system (glibc's `malloc_trim`).

    The thresholds above keep freed walk arrays mapped for the next solve, and every
    thread that solved has its own glibc arena; so when sessions end, their memory stays
    with the process unless it is trimmed. The web scene calls this after a tab has left.
    Other C libraries are left alone.
    """
    malloc_trim = _glibc("malloc_trim")
    if malloc_trim is not None:
        malloc_trim(0)


@dataclass(frozen=True)
class RobotModel:
    """Everything derived once from a parameter table: URDF, pinocchio model, geometry."""

    params: RobotParameters
    pin_model: pin.Model
    dynamics: dynamics.DynamicsModel
    tree: TreeKinematics
    walk_solver: WalkSolver
    sole_y: dict[str, float]
    body_masses: np.ndarray


@functools.lru_cache(maxsize=16)
def robot_model(params: RobotParameters) -> RobotModel:
    """The models of one robot, cached: tables are frozen and hashable."""
    model = pin.buildModelFromXML(generate_urdf(params).urdf_xml, pin.JointModelFreeFlyer())
    geometry = {side: leg_geometry(model, side, params.sole.length_m) for side in SIDES}
    sole_y = {}
    for side in SIDES:
        y = sum(
            model.jointPlacements[model.getJointId(f"{side}_{j}")].translation[1]
            for j in ("hip", "knee", "ankle")
        )
        y += model.frames[model.getFrameId(f"{side}_sole")].placement.translation[1]
        sole_y[side] = float(y)
    tree = TreeKinematics(model)
    masses = np.array([tree.mass[i] for i in range(1, model.njoints)])
    return RobotModel(
        params=params,
        pin_model=model,
        dynamics=dynamics.DynamicsModel(model),
        tree=tree,
        walk_solver=WalkSolver(geometry, params),
        sole_y=sole_y,
        body_masses=masses,
    )


@dataclass(frozen=True)
class GaitSolution:
    """A solved walk; every array has N rows (samples). Field meanings as in the contract."""

    spec: GaitSpec
    walk: WalkKinematics
    phase: list[str]
    support: np.ndarray
    base: np.ndarray
    feet: dict[str, np.ndarray]
    com: np.ndarray
    zmp: np.ndarray
    zmp_simplified: np.ndarray
    support_polygon: list[np.ndarray]
    margin: np.ndarray
    torque: np.ndarray
    power: np.ndarray
    ground_force: np.ndarray
    ground_moment: np.ndarray
    contact_wrench: dict[str, np.ndarray]
    summary: dict[str, Any]

    def to_json_dict(self) -> dict[str, Any]:
        """The response of `POST /api/gait` (arrays as nested lists of floats)."""
        w = self.walk
        return {
            "joints": list(JOINT_NAMES),
            "t": w.t,
            "phase": self.phase,
            "support": self.support.tolist(),
            "q": w.q,
            "qd": w.qd,
            "qdd": w.qdd,
            "base": self.base,
            "feet": self.feet,
            "com": self.com,
            "zmp": self.zmp,
            "zmp_simplified": self.zmp_simplified,
            "support_polygon": _polygon_lists(self.support_polygon),
            "margin": self.margin,
            "torque": self.torque,
            "power": self.power,
            "contact_wrench": self.contact_wrench,
            "summary": self.summary,
        }


def _polygon_lists(polygons: list[np.ndarray]) -> list[list[list[float]]]:
    """Polygons as nested lists; samples sharing one polygon array share one list."""
    # The walk has a few distinct polygons over thousands of samples: convert each once.
    converted: dict[int, list[list[float]]] = {}
    lists = []
    for polygon in polygons:
        key = id(polygon)
        if key not in converted:
            converted[key] = polygon.tolist()
        lists.append(converted[key])
    return lists


def _regions(walk: WalkKinematics, model: RobotModel):
    """Each foot's contact box per sample (NaN in the air)."""
    sole = model.params.sole
    regions = {}
    for side in SIDES:
        kind = walk.contact_kind[side]
        x = walk.contact_x[side]
        flat = kind == "flat"
        half = np.where(flat, sole.length_m / 2, 0.0)
        y = model.sole_y[side]
        lower, upper = np.empty((len(x), 2)), np.empty((len(x), 2))
        lower[:, 0], lower[:, 1] = x - half, y - sole.width_m / 2
        upper[:, 0], upper[:, 1] = x + half, y + sole.width_m / 2
        air = kind == ""
        lower[air] = np.nan
        upper[air] = np.nan
        regions[side] = dynamics.ContactRegion(lower, upper)
    return regions


def _polygons(walk: WalkKinematics, regions) -> tuple[list[np.ndarray], np.ndarray]:
    """The distinct support polygons of the walk and, per sample, which one applies.

    The contact regions only change when a foot lands, lifts or starts to roll, so the
    samples share a few polygons: group them by their regions and hull each group once.
    """
    columns = []
    for side in SIDES:
        columns += [regions[side].lower, regions[side].upper]
    key = np.nan_to_num(np.round(np.concatenate(columns, axis=1), 9), nan=1e9)
    # Runs of equal regions (they change only at a few instants).
    change = np.concatenate([[True], np.any(key[1:] != key[:-1], axis=1)])
    index = np.cumsum(change) - 1
    hulls = []
    for row in key[change]:
        points = []
        for k in range(len(SIDES)):
            lo, hi = row[4 * k : 4 * k + 2], row[4 * k + 2 : 4 * k + 4]
            if lo[0] < 1e8:
                points += [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]
        hulls.append(balance.convex_hull(np.array(points)))
    return hulls, index


def _per_sample(hulls: list[np.ndarray], index: np.ndarray) -> list[np.ndarray]:
    """`[hulls[k] for k in index]`, the samples sharing the hull arrays, in one indexing."""
    table = np.empty(len(hulls), dtype=object)
    for k, hull in enumerate(hulls):  # item by item: numpy would stack equal-shaped hulls
        table[k] = hull
    return table[index].tolist()


def solve_gait(params: RobotParameters, spec: GaitSpec, rate_hz: float = 100.0) -> GaitSolution:
    """Solve the walk of `spec` on robot `params`, sampled at `rate_hz`.

    Raises:
        GaitError: the gait cannot be realised (naming the critical point or phase).
    """
    if not MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ or not np.isfinite(rate_hz):
        raise GaitError(
            f"rate_hz must be between {MIN_RATE_HZ:g} and {MAX_RATE_HZ:g}, got {rate_hz}"
        )
    model = robot_model(params)
    walk = model.walk_solver.solve(spec, rate_hz)
    n = len(walk.t)

    # Bodies (vectorised) for the CoM, the simplified ZMP and the joint axes.
    base_state = dynamics.floating_base_state(walk)
    origin, velocity, acceleration, _, _, _, _ = base_state
    base_pitch = (walk.pelvis_pitch, walk.pelvis_pitch_dot, walk.pelvis_pitch_ddot)
    motion = model.tree.motion(
        base_pitch, origin, velocity, acceleration, walk.q, walk.qd, walk.qdd
    )
    com_b, acc_b = motion.all_com, motion.all_com_acceleration
    masses = model.body_masses
    com = motion.whole_com
    zmp_simple = balance.zmp_simplified(masses, com_b, acc_b)

    force, moment, rnea_torque = model.dynamics.inverse_dynamics(walk, base_state=base_state)
    if np.any(force[:, 2] <= 0.0):
        i = int(np.argmax(force[:, 2] <= 0.0))
        raise GaitError(
            f"interval '{spec.intervals[walk.interval[i]].name}': the ground would have to pull "
            f"(vertical force {force[i, 2]:.1f} N at t = {walk.t[i]:.2f} s)"
        )
    zmp = balance.zmp_from_wrench(force, moment)

    regions = _regions(walk, model)
    touching = {side: walk.contact_kind[side] != "" for side in SIDES}
    forces, moments, _ = dynamics.split_ground_wrench(force, moment, regions, touching)

    joint_points, feet = {}, {}
    for side in SIDES:
        g = model.walk_solver.geometry[side]
        for joint in ("hip", "knee", "ankle"):
            name = f"{side}_{joint}"
            joint_points[name] = motion.origin[model.tree.joint_index[name]]
        ankle = joint_points[f"{side}_ankle"]
        pitch = walk.foot_pitch[side]
        dx, dz = rotate_sagittal(pitch, g.sole_forward_m, -g.ankle_height_m)
        foot = np.empty((n, 3))
        foot[:, 0], foot[:, 1], foot[:, 2] = ankle[:, 0] + dx, model.sole_y[side], ankle[:, 2] + dz
        feet[side] = foot
    torque = dynamics.contact_torques(rnea_torque, forces, moments, joint_points)
    power = walk.qd * torque

    hulls, polygon_index = _polygons(walk, regions)
    margin = np.empty(n)
    for k, hull in enumerate(hulls):
        rows = polygon_index == k
        margin[rows] = balance.signed_margin(zmp[rows], hull)

    contact_wrench = {}
    for side in SIDES:
        # At the sole frame, world axes: moment about the sole point.
        n_at_sole = moments[side] - cross(feet[side], forces[side])
        wrench = np.concatenate([forces[side], n_at_sole], -1)
        wrench[~touching[side]] = 0.0
        contact_wrench[side] = wrench

    # Index arrays of names, then lists: far fewer Python steps than a loop per sample.
    code = np.where(touching["right"], 1, 0) + np.where(touching["left"], 2, 0)
    support = np.array(["left", "right", "left", "both"])[code]
    names = np.array([interval.name for interval in spec.intervals], dtype=object)
    phase = names[walk.interval].tolist()
    base = np.zeros((n, 7))  # position, then the (w, x, y, z) quaternion of a pitch about +y
    base[:, :3] = origin
    base[:, 3], base[:, 5] = np.cos(walk.pelvis_pitch / 2), np.sin(walk.pelvis_pitch / 2)
    summary = _summary(spec, walk, model, margin, torque, power, zmp, hulls, polygon_index, phase)
    solution = GaitSolution(
        spec=spec,
        walk=walk,
        phase=phase,
        support=support,
        base=base,
        feet=feet,
        com=com,
        zmp=zmp,
        zmp_simplified=zmp_simple,
        support_polygon=_per_sample(hulls, polygon_index),
        margin=margin,
        torque=torque,
        power=power,
        ground_force=force,
        ground_moment=moment,
        contact_wrench=contact_wrench,
        summary=summary,
    )
    _assert_finite(solution)
    return solution


def _summary(spec, walk, model, margin, torque, power, zmp, hulls, polygon_index, phase):
    worst = int(np.argmin(margin))
    footholds = []
    for segment in walk.segments:
        if segment.support != "both":
            footholds.append({"foot": segment.support, "sole_x_m": float(segment.stance_x)})
    steps = [b["sole_x_m"] - a["sole_x_m"] for a, b in itertools.pairwise(footholds)]
    walking = [s for s in steps if abs(s) > 1e-6]

    def per_joint(values):
        peaks = np.max(np.abs(values), axis=0).tolist()  # one pass over the (N, 7) array
        return dict(zip(JOINT_NAMES, peaks, strict=True))

    return {
        "duration_s": float(spec.duration_s),
        "samples": len(walk.t),
        "min_margin_m": float(margin[worst]),
        "min_margin_t_s": float(walk.t[worst]),
        "min_margin_phase": phase[worst],
        "zmp_inside_fraction": float(np.mean(margin >= 0.0)),
        "step_length_m": float(np.mean(walking)) if walking else 0.0,
        "footholds": footholds,
        "max_abs_torque_nm": per_joint(torque),
        "max_abs_power_w": per_joint(power),
        "max_abs_velocity_rad_s": per_joint(walk.qd),
        "max_abs_acceleration_rad_s2": per_joint(walk.qdd),
        "swing_lifts_m": {name: float(lift) for name, lift in walk.clearance_lifts},
    }


def _assert_finite(solution: GaitSolution) -> None:
    for name in ("com", "zmp", "zmp_simplified", "margin", "torque", "power", "base"):
        if not np.all(np.isfinite(getattr(solution, name))):
            raise GaitError(f"the walk produced non-finite {name}; the gait is degenerate")
    if not all(
        np.all(np.isfinite(a)) for a in (solution.walk.q, solution.walk.qd, solution.walk.qdd)
    ):
        raise GaitError("the walk produced non-finite joint trajectories; the gait is degenerate")
