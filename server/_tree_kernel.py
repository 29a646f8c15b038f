"""Compiled forward kinematics of the biped's tree: every body's motion, sample by sample.

The numpy version held each quantity as (3, N) rows and evaluated a few hundred array
expressions per walk, each a fresh temporary: at 1 kHz that was 30 ms of memory traffic
for 9 bodies. One compiled pass per sample does the same recursion in registers. The
formulas are the classical ones (world frame): a child's origin is the parent's plus the
parent's rotation of the joint placement; velocities and accelerations add ω × r and
ω̇ × r + ω × (ω × r); a revolute joint adds its world axis times q̇ to ω, and q̈ times the
axis plus ω_parent × (axis q̇) to ω̇. tests/test_dynamics.py checks every output against
pinocchio's forwardKinematics.

`cache=True` keeps the machine code on disk (compiled once, a few seconds, when cold).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, inline="always")
def _point_motion(position, velocity, acceleration, omega, omega_dot, r, out_p, out_v, out_a):
    """Motion of a point at world offset r from a frame moving with (ω, ω̇): scalars only,
    so the loop allocates nothing per sample."""
    wx, wy, wz = omega[0], omega[1], omega[2]
    rx, ry, rz = r[0], r[1], r[2]
    vx, vy, vz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx  # ω × r
    out_p[0], out_p[1], out_p[2] = position[0] + rx, position[1] + ry, position[2] + rz
    out_v[0], out_v[1], out_v[2] = velocity[0] + vx, velocity[1] + vy, velocity[2] + vz
    ax, ay, az = omega_dot[0], omega_dot[1], omega_dot[2]
    out_a[0] = acceleration[0] + (ay * rz - az * ry) + (wy * vz - wz * vy)
    out_a[1] = acceleration[1] + (az * rx - ax * rz) + (wz * vx - wx * vz)
    out_a[2] = acceleration[2] + (ax * ry - ay * rx) + (wx * vy - wy * vx)


@numba.njit(cache=True, nogil=True, inline="always")
def _matvec_into(out, m, v):
    for row in range(3):
        out[row] = m[row, 0] * v[0] + m[row, 1] * v[1] + m[row, 2] * v[2]


@numba.njit(cache=True, nogil=True)
def tree_motion(
    parents: np.ndarray,
    columns: np.ndarray,
    axes: np.ndarray,
    identity: np.ndarray,
    placement_rotation: np.ndarray,
    placement_translation: np.ndarray,
    levers: np.ndarray,
    masses: np.ndarray,
    base_pitch: np.ndarray,
    base_pitch_d: np.ndarray,
    base_pitch_dd: np.ndarray,
    base_origin: np.ndarray,
    base_velocity: np.ndarray,
    base_acceleration: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    everything: bool,
):
    """Every body's frame and centre-of-mass motion over N samples, world frame.

    Args:
        parents: (B,) parent index of each body (index 0 the universe, 1 the pelvis).
        columns: (B,) column of q driving each body's joint (unused for 0 and 1).
        axes: (B,) joint axis of each body's joint in its frame: 0, 1, 2 for x, y, z.
        identity: (B,) whether the joint placement's rotation is the identity (a shortcut);
            placement_rotation (B, 3, 3) and placement_translation (B, 3) the joint
            placement in the parent frame;
            levers (B, 3) each body's CoM in its joint frame; masses (B,) [kg].
        base_pitch, base_pitch_d, base_pitch_dd: (N,) pelvis pitch about +y and its rates.
        base_origin, base_velocity, base_acceleration: (N, 3) pelvis origin motion.
        q, qd, qdd: (N, J) joint positions, velocities, accelerations.
        everything: also keep the rotations, angular rates and CoM velocities (else those
            arrays have no rows: the walk's solve needs only positions and accelerations,
            and at 1 kHz each stored quantity is 7 MB of memory traffic).

    Returns:
        whole_com: (N, 3) the robot's centre of mass; origin, com, com_acceleration:
        (N, B, 3); omega, omega_dot, com_velocity: (N, B, 3) or (0, B, 3); rotation:
        (N, B, 3, 3) or (0, B, 3, 3). Row 0 (the universe) is zero.
    """
    n, count = len(q), len(parents)
    kept = n if everything else 0
    origin = np.zeros((n, count, 3))
    whole_com = np.zeros((n, 3))
    total_mass = masses[1:].sum()
    com = np.zeros((n, count, 3))
    com_acceleration = np.zeros((n, count, 3))
    omega_kept = np.zeros((kept, count, 3))
    omega_dot_kept = np.zeros((kept, count, 3))
    com_velocity_kept = np.zeros((kept, count, 3))
    rotation_kept = np.zeros((kept, count, 3, 3))
    # This sample's rotations, angular rates and CoM velocities.
    rotation = np.zeros((count, 3, 3))
    omega = np.zeros((count, 3))
    omega_dot = np.zeros((count, 3))
    com_velocity = np.zeros((count, 3))
    fixed = np.empty((3, 3))
    velocity = np.zeros((count, 3))
    acceleration = np.zeros((count, 3))
    r = np.empty(3)
    axis = np.empty(3)
    spin = np.empty(3)
    turn = np.empty(3)
    for i in range(n):
        c, s = np.cos(base_pitch[i]), np.sin(base_pitch[i])
        rotation[1, 0, 0], rotation[1, 0, 1], rotation[1, 0, 2] = c, 0.0, s
        rotation[1, 1, 0], rotation[1, 1, 1], rotation[1, 1, 2] = 0.0, 1.0, 0.0
        rotation[1, 2, 0], rotation[1, 2, 1], rotation[1, 2, 2] = -s, 0.0, c
        for k in range(3):
            origin[i, 1, k] = base_origin[i, k]
            velocity[1, k] = base_velocity[i, k]
            acceleration[1, k] = base_acceleration[i, k]
        omega[1, 1] = base_pitch_d[i]
        omega_dot[1, 1] = base_pitch_dd[i]
        for j in range(2, count):
            p = parents[j]
            _matvec_into(r, rotation[p], placement_translation[j])
            _point_motion(
                origin[i, p], velocity[p], acceleration[p], omega[p], omega_dot[p], r,
                origin[i, j], velocity[j], acceleration[j],
            )  # fmt: skip
            if identity[j]:
                fixed[:] = rotation[p]
            else:
                for row in range(3):
                    for col in range(3):
                        fixed[row, col] = (
                            rotation[p, row, 0] * placement_rotation[j, 0, col]
                            + rotation[p, row, 1] * placement_rotation[j, 1, col]
                            + rotation[p, row, 2] * placement_rotation[j, 2, col]
                        )
            # Turning about the joint's own axis (column `along` of the frame) mixes the two
            # other columns: b' = b cos q + d sin q, d' = d cos q − b sin q.
            along = axes[j]
            b, d = (along + 1) % 3, (along + 2) % 3
            angle = q[i, columns[j]]
            ca, sa = np.cos(angle), np.sin(angle)
            for row in range(3):
                rotation[j, row, along] = fixed[row, along]
                rotation[j, row, b] = fixed[row, b] * ca + fixed[row, d] * sa
                rotation[j, row, d] = fixed[row, d] * ca - fixed[row, b] * sa
                axis[row] = fixed[row, along]
            rate, rate_d = qd[i, columns[j]], qdd[i, columns[j]]
            for k in range(3):
                spin[k] = axis[k] * rate
            wx, wy, wz = omega[p, 0], omega[p, 1], omega[p, 2]
            turn[0] = wy * spin[2] - wz * spin[1]  # ω_parent × (axis q̇)
            turn[1] = wz * spin[0] - wx * spin[2]
            turn[2] = wx * spin[1] - wy * spin[0]
            for k in range(3):
                omega[j, k] = omega[p, k] + spin[k]
                omega_dot[j, k] = omega_dot[p, k] + axis[k] * rate_d + turn[k]
        for j in range(1, count):
            _matvec_into(r, rotation[j], levers[j])
            _point_motion(
                origin[i, j], velocity[j], acceleration[j], omega[j], omega_dot[j], r,
                com[i, j], com_velocity[j], com_acceleration[i, j],
            )  # fmt: skip
        for k in range(3):
            weighted = 0.0
            for j in range(1, count):
                weighted += masses[j] * com[i, j, k]
            whole_com[i, k] = weighted / total_mass
        if everything:
            rotation_kept[i] = rotation
            omega_kept[i] = omega
            omega_dot_kept[i] = omega_dot
            com_velocity_kept[i] = com_velocity
    return (
        whole_com,
        origin,
        com,
        com_acceleration,
        omega_kept,
        omega_dot_kept,
        com_velocity_kept,
        rotation_kept,
    )
