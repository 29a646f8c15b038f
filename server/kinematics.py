"""Kinematics of the biped, vectorised over time samples.

Pinocchio evaluates one configuration per call; a walk has thousands. The leg geometry
below runs on arrays of N samples at once, and the tree recursion in one compiled pass over
the samples, both with the joint placements, axes and inertias read from pinocchio's model
of the generated URDF (so the URDF stays the one source of geometry), and both are checked
against pinocchio in the tests. The legs move in the sagittal
plane: every leg joint turns about the world's y axis, so a link's orientation is one
pitch angle β (rotation about +y) and sagittal positions are (x, z) pairs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robot_description import JOINT_NAMES
from server import _tree_kernel

LEG_JOINTS = {side: (f"{side}_hip", f"{side}_knee", f"{side}_ankle") for side in ("right", "left")}


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (numpy's general one is several times slower)."""
    return np.stack(
        [
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        ],
        -1,
    )


@dataclass(frozen=True)
class BodyMotion:
    """Pose, velocity and acceleration of every body of the tree over N samples (world frame).

    Keyed by pinocchio joint index: `origin`, `omega`, `omega_dot` (N, 3) for the joint
    frame; `com`, `com_velocity`, `com_acceleration` (N, 3) for the body's centre of mass;
    `whole_com` (N, 3) the robot's;
    `rotation` (N, 3, 3). `omega`, `omega_dot`, `com_velocity` and `rotation` are empty
    unless `motion(..., everything=True)` asked for them. `all_com` and `all_com_acceleration` are (N, B, 3)
    for bodies 1..B in index order; the per-body arrays are views into the same memory.
    """

    origin: dict[int, np.ndarray]
    omega: dict[int, np.ndarray]
    omega_dot: dict[int, np.ndarray]
    com: dict[int, np.ndarray]
    com_velocity: dict[int, np.ndarray]
    com_acceleration: dict[int, np.ndarray]
    rotation: dict[int, np.ndarray]
    whole_com: np.ndarray
    all_com: np.ndarray
    all_com_acceleration: np.ndarray


class TreeKinematics:
    """Forward kinematics of pinocchio's free-flyer model of the URDF over all samples.

    The joint placements, axes and inertias are read from pinocchio's model (so the URDF
    stays the one source of geometry); the recursion itself is a compiled loop over the
    samples (server/_tree_kernel.py), checked against pinocchio in the tests.
    """

    def __init__(self, model: pin.Model) -> None:
        self.model = model
        self.joint_index = {name: model.getJointId(name) for name in JOINT_NAMES}
        count = model.njoints
        self._parents = np.array(model.parents, dtype=np.int64)
        self._columns = np.zeros(count, dtype=np.int64)
        self._axes = np.zeros(count, dtype=np.int64)
        unit_axis = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
        for k, name in enumerate(JOINT_NAMES):
            index = self.joint_index[name]
            self._columns[index] = k
            self._axes[index] = unit_axis[model.joints[index].shortname()]
        self._placement_rotation = np.array([m.rotation for m in model.jointPlacements])
        self._identity = np.array([np.array_equal(r, np.eye(3)) for r in self._placement_rotation])
        self._placement_translation = np.array([m.translation for m in model.jointPlacements])
        self.mass = {i: model.inertias[i].mass for i in range(1, count)}
        self._levers = np.array([inertia.lever for inertia in model.inertias])
        self._masses = np.array([inertia.mass for inertia in model.inertias])
        self.lever = {i: self._levers[i].copy() for i in range(1, count)}
        self.inertia = {i: model.inertias[i].inertia.copy() for i in range(1, count)}

    def motion(
        self,
        base_pitch: tuple[np.ndarray, np.ndarray, np.ndarray],
        base_origin: np.ndarray,
        base_velocity: np.ndarray,
        base_acceleration: np.ndarray,
        q: np.ndarray,
        qd: np.ndarray,
        qdd: np.ndarray,
        everything: bool = False,
    ) -> BodyMotion:
        """Every body's motion from the pelvis's (a pitch about +y) and the joints'.

        Args:
            base_pitch: pelvis pitch [rad], its rate [rad/s] and acceleration [rad/s²], (N,).
            base_origin, base_velocity, base_acceleration: (N, 3) pelvis origin in [m],
                [m/s], [m/s²], world frame.
            q, qd, qdd: (N, 7) joint positions, velocities, accelerations (order JOINT_NAMES).
            everything: also return every body's rotation (N, 3, 3), angular velocity and
                acceleration and CoM velocity (else those dicts are empty).
        """
        count = self.model.njoints  # index 0 (the universe) is unused
        stores = _tree_kernel.tree_motion(  # type: ignore[call-arg]  # numba stubs see a Dispatcher
            self._parents,
            self._columns,
            self._axes,
            self._identity,
            self._placement_rotation,
            self._placement_translation,
            self._levers,
            self._masses,
            *(np.ascontiguousarray(x, dtype=float) for x in base_pitch),
            *(
                np.ascontiguousarray(x, dtype=float)
                for x in (base_origin, base_velocity, base_acceleration, q, qd, qdd)
            ),
            everything,
        )
        whole_com, origin, com, com_acceleration, omega, omega_dot, com_velocity, rotation = stores

        def per_body(store):
            return {index: store[:, index] for index in range(1, count)}

        def if_kept(store):
            return per_body(store) if everything else {}

        return BodyMotion(
            per_body(origin),
            if_kept(omega),
            if_kept(omega_dot),
            per_body(com),
            if_kept(com_velocity),
            per_body(com_acceleration),
            if_kept(rotation),
            whole_com=whole_com,
            all_com=com[:, 1:],
            all_com_acceleration=com_acceleration[:, 1:],
        )


@dataclass(frozen=True)
class LegGeometry:
    """Sagittal geometry of one leg and its foot, from the URDF's joint placements."""

    thigh_m: float
    shank_m: float
    ankle_height_m: float
    sole_forward_m: float
    heel_m: float
    toe_m: float


def leg_geometry(model: pin.Model, side: str, sole_length_m: float) -> LegGeometry:
    """Thigh and shank lengths, ankle height and sole extent of a leg (x forward of the ankle)."""
    knee = model.jointPlacements[model.getJointId(f"{side}_knee")].translation
    ankle = model.jointPlacements[model.getJointId(f"{side}_ankle")].translation
    sole = model.frames[model.getFrameId(f"{side}_sole")].placement.translation
    return LegGeometry(
        thigh_m=float(-knee[2]),
        shank_m=float(-ankle[2]),
        ankle_height_m=float(-sole[2]),
        sole_forward_m=float(sole[0]),
        heel_m=float(sole[0] - sole_length_m / 2),
        toe_m=float(sole[0] + sole_length_m / 2),
    )


def rotate_sagittal(
    beta: np.ndarray, x: np.ndarray | float, z: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Rotate sagittal vectors (x, z) by pitch β about +y."""
    c, s = np.cos(beta), np.sin(beta)
    return c * x + s * z, -s * x + c * z


def two_link_ik(
    hip_xz: np.ndarray,
    ankle_xz: np.ndarray,
    thigh: float,
    shank: float,
    describe: Callable[[int], str] = str,
) -> tuple[np.ndarray, np.ndarray]:
    """Thigh and shank pitch putting the ankle at `ankle_xz` from the hip, knee forward.

    The triangle hip–knee–ankle of equations (2.5.1)–(2.5.2), solved by the law of
    cosines (Heron's formula in the thesis): the same triangle, without asin's loss of the
    obtuse case.

    Args:
        hip_xz, ankle_xz: (N, 2) sagittal positions in [m].
        thigh, shank: link lengths a and b in [m].
        describe: names sample i for the error message.

    Raises:
        ValueError: if the ankle is out of reach (L > a + b, or L < |a − b|), naming the
            first offending sample.
    """
    r = ankle_xz - hip_xz
    length = np.hypot(r[:, 0], r[:, 1])
    reach = thigh + shank
    bad = (length > reach * (1 + 1e-12)) | (length < abs(thigh - shank) * (1 - 1e-12))
    if np.any(bad):
        first = int(np.argmax(bad))
        raise ValueError(
            f"{describe(first)}: ankle out of reach, hip-to-ankle L = {length[first]:.4f} m "
            f"but a + b = {reach:.4f} m"
        )
    gamma = np.arctan2(-r[:, 0], -r[:, 1])  # direction of the leg line, 0 = straight down
    at_hip = np.arccos(np.clip((thigh**2 + length**2 - shank**2) / (2 * thigh * length), -1, 1))
    at_ankle = np.arccos(np.clip((shank**2 + length**2 - thigh**2) / (2 * shank * length), -1, 1))
    return gamma - at_hip, gamma + at_ankle


def down(beta: np.ndarray) -> np.ndarray:
    """Unit vector along a link's −z axis for pitch β, (N, 2) in (x, z)."""
    return np.stack([-np.sin(beta), -np.cos(beta)], -1)


def leg_rates(
    beta_thigh: np.ndarray,
    beta_shank: np.ndarray,
    r_dot: np.ndarray,
    r_ddot: np.ndarray,
    thigh: float,
    shank: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pitch rates and accelerations of thigh and shank from the hip-to-ankle vector's.

    r = a·down(β_t) + b·down(β_s), differentiated twice and solved as a 2×2 system.
    """
    e_t = np.stack([-np.cos(beta_thigh), np.sin(beta_thigh)], -1) * thigh
    e_s = np.stack([-np.cos(beta_shank), np.sin(beta_shank)], -1) * shank
    det = e_t[:, 0] * e_s[:, 1] - e_t[:, 1] * e_s[:, 0]

    def solve(rhs):
        return (
            (rhs[:, 0] * e_s[:, 1] - rhs[:, 1] * e_s[:, 0]) / det,
            (e_t[:, 0] * rhs[:, 1] - e_t[:, 1] * rhs[:, 0]) / det,
        )

    rate_t, rate_s = solve(r_dot)
    rhs = (
        r_ddot
        + thigh * (rate_t**2)[:, None] * down(beta_thigh)
        + shank * (rate_s**2)[:, None] * down(beta_shank)
    )
    acc_t, acc_s = solve(rhs)
    return rate_t, rate_s, acc_t, acc_s
