"""Dynamics of the walk: the ground wrench, its split between the feet, joint torques.

Pinocchio's recursive Newton-Euler algorithm on the floating-base model gives, per sample,
the wrench the environment must apply to produce the motion (its base rows) and the joint
torques if that wrench acted on the pelvis. The ground is the only environment, so the base
rows are the total ground wrench. Applying it where it acts — on the soles — changes each
leg joint's torque by the moment of the foot's contact wrench about the joint's axis,
τ = RNEA(q, v, a)_joints − Σ_c J_cᵀ λ_c (equation 3.2.12 with the contact forces as λ).

Double support — where the thesis stopped (section 5.3) — has six equations for twelve
unknowns. We split the ground wrench physically: both feet's forces parallel to the total
(so each foot's friction ratio is the robot's, and friction holds for both exactly when it
holds for the whole), the vertical share α of one foot as close to ½ (the least-norm split)
as keeps both centres of pressure inside their contact regions, and each CoP as close to
its region's centre as that allows; the free vertical moment is shared by α too.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robot_description import JOINT_NAMES
from server import _dynamics_kernels


@dataclass(frozen=True)
class ContactRegion:
    """Axis-aligned box on the ground a foot's centre of pressure may lie in, per sample.

    (N, 2) lower and upper corners; a sole edge is a box of zero length in x.
    """

    lower: np.ndarray
    upper: np.ndarray


def floating_base_state(walk, lateral_y: float = 0.0):
    """Pinocchio's free-flyer state and the base's world motion, (N, 3) arrays.

    Returns origin [m], velocity [m/s], acceleration [m/s²] (world), ω and ω̇ (world, about
    +y), and the local twist's linear part v_local [m/s] and its derivative a_local [m/s²].
    Columns are filled in place: this runs on every sample, and np.stack of (N,) columns
    costs several times more than the arithmetic.
    """
    beta = walk.pelvis_pitch
    n = len(beta)
    c, s = np.cos(beta), np.sin(beta)
    hip, hip_d, hip_dd = walk.hip_xz, walk.hip_xz_dot, walk.hip_xz_ddot
    origin = np.zeros((n, 3))
    velocity = np.zeros((n, 3))
    acceleration = np.zeros((n, 3))
    origin[:, 0], origin[:, 1], origin[:, 2] = hip[:, 0], lateral_y, hip[:, 1]
    velocity[:, 0], velocity[:, 2] = hip_d[:, 0], hip_d[:, 1]
    acceleration[:, 0], acceleration[:, 2] = hip_dd[:, 0], hip_dd[:, 1]
    omega = np.zeros((n, 3))
    omega_dot = np.zeros((n, 3))
    omega[:, 1], omega_dot[:, 1] = walk.pelvis_pitch_dot, walk.pelvis_pitch_ddot
    # Rotation about +y by β: local = Rᵀ world.
    v_local = np.zeros((n, 3))
    v_local[:, 0] = c * hip_d[:, 0] - s * hip_d[:, 1]
    v_local[:, 2] = s * hip_d[:, 0] + c * hip_d[:, 1]
    # Pinocchio's free-flyer acceleration is the derivative of the local twist:
    # a_local = Rᵀ a − ω × v_local, with ω = (0, β̇, 0).
    rate = walk.pelvis_pitch_dot
    a_local = np.zeros((n, 3))
    a_local[:, 0] = (c * hip_dd[:, 0] - s * hip_dd[:, 1]) - rate * v_local[:, 2]
    a_local[:, 2] = (s * hip_dd[:, 0] + c * hip_dd[:, 1]) + rate * v_local[:, 0]
    return origin, velocity, acceleration, omega, omega_dot, v_local, a_local


class DynamicsModel:
    """Pinocchio's floating-base model of the URDF and the columns of its joints.

    RNEA runs through `pinocchio.rneaInParallel` over all samples at once (one C++ call,
    `threads` OpenMP threads, each with its own `Data` from a `ModelPool`): the same
    per-sample algorithm as `pinocchio.rnea`, without a Python call per sample. One thread
    by default: two threads shorten the RNEA (measured on a 2-core machine, median of 40
    solves: 3.3 → 2.0 ms at 100 Hz, 33 → 19 ms at 1 kHz) yet lengthen the whole solve
    (13.0 → 13.7 ms, 121 → 127 ms), the numpy work after the parallel region running slower.
    A lock keeps two requests from sharing the pool's `Data` at once.
    """

    def __init__(self, model: pin.Model, threads: int = 1) -> None:
        self.model = model
        self.threads = max(1, threads)
        self._pool = pin.ModelPool(model, self.threads)
        self._lock = threading.Lock()
        self.q_index = [model.joints[model.getJointId(name)].idx_q for name in JOINT_NAMES]
        self.v_index = [model.joints[model.getJointId(name)].idx_v for name in JOINT_NAMES]
        self._q_index, self._v_index = np.array(self.q_index), np.array(self.v_index)

    def rnea(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Pinocchio's RNEA for every row of q (N, nq), v and a (N, nv): τ (N, nv)."""
        tau = np.empty((len(q), self.model.nv))
        # Pinocchio takes one sample per column: the transposes are views, not copies.
        with self._lock:
            pin.rneaInParallel(self.threads, self._pool, q.T, v.T, a.T, tau.T)
        return tau

    def inverse_dynamics(self, walk, lateral_y: float = 0.0, base_state=None):
        """RNEA per sample: (N, 6) base wrench in the world and (N, 7) joint torques.

        The base wrench is the total ground reaction: force (N, 3) and moment about the
        world origin (N, 3). Joint torques are RNEA's, with that wrench on the pelvis.
        `base_state` is `floating_base_state(walk, lateral_y)` if the caller has it.
        """
        if base_state is None:
            base_state = floating_base_state(walk, lateral_y)
        origin, _, _, _, _, v_local, a_local = base_state
        q, v, a = _dynamics_kernels.pack_state(
            origin,
            walk.pelvis_pitch,
            walk.pelvis_pitch_dot,
            walk.pelvis_pitch_ddot,
            v_local,
            a_local,
            walk.q,
            walk.qd,
            walk.qdd,
            self._q_index,
            self._v_index,
            self.model.nq,
            self.model.nv,
        )
        tau = self.rnea(q, v, a)
        return _dynamics_kernels.unpack_wrench(tau, origin, walk.pelvis_pitch, self._v_index)


def split_ground_wrench(
    force: np.ndarray,
    moment: np.ndarray,
    regions: dict[str, ContactRegion],
    share: dict[str, np.ndarray],
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Split the total ground wrench between the feet in contact.

    Args:
        force, moment: (N, 3) total ground force and its moment about the world origin.
        regions: per foot, its contact region (NaN rows where the foot is in the air).
        share: per foot, (N,) bool, whether the foot touches the ground.

    Returns:
        Per foot: force (N, 3), moment about the world origin (N, 3), centre of pressure
        (N, 2). The feet's wrenches sum to the total exactly.
    """
    # One compiled pass per sample (server/_dynamics_kernels.py), same steps as described.
    f_r, n_r, f_l, n_l, cop_r, cop_l = _dynamics_kernels.split_ground_wrench(
        force,
        moment,
        regions["right"].lower,
        regions["right"].upper,
        regions["left"].lower,
        regions["left"].upper,
        share["right"],
        share["left"],
    )
    return {"right": f_r, "left": f_l}, {"right": n_r, "left": n_l}, {"right": cop_r, "left": cop_l}


def contact_torques(
    joint_torque: np.ndarray,
    forces: dict[str, np.ndarray],
    moments: dict[str, np.ndarray],
    joint_points: dict[str, np.ndarray],
) -> np.ndarray:
    """Joint torques with the ground wrench applied at the feet instead of the pelvis.

    Args:
        joint_torque: (N, 7) RNEA's joint torques.
        forces, moments: per foot, the contact force and its moment about the origin.
        joint_points: per leg joint name, (N, 3) a point on its axis (axes along world y).
    """
    torque = joint_torque.copy()
    for side in ("right", "left"):
        f, n_o = forces[side], moments[side]
        for joint in ("hip", "knee", "ankle"):
            name = f"{side}_{joint}"
            p = joint_points[name]
            # y-component of the contact wrench's moment about the joint's axis point.
            about_joint = n_o[:, 1] - (p[:, 2] * f[:, 0] - p[:, 0] * f[:, 2])
            torque[:, JOINT_NAMES.index(name)] -= about_joint
    return torque
