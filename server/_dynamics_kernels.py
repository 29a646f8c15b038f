"""Compiled per-sample loops around pinocchio's RNEA: packing its state, reading its wrench.

Pinocchio takes one sample per column of (nq, N) column-major arrays, which numpy holds
as (N, nq) rows. Filling those rows column by column from the walk's (N,) arrays is a
strided write per column (7 ms at 1 kHz for 16 columns of three arrays); one pass per
sample writes each row once. The base rows of τ are read back the same way.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def pack_state(
    origin, pitch, pitch_d, pitch_dd, v_local, a_local, q, qd, qdd, q_index, v_index, nq, nv
):
    """Pinocchio's free-flyer (q, v, a), (N, nq) and (N, nv), of a pelvis pitching about +y.

    q: origin, then the quaternion (x, y, z, w) = (0, sin β/2, 0, cos β/2), then the joints at
    `q_index`; v and a: the local twist's linear part, its angular part (0, β̇, 0) or
    (0, β̈, 0), then the joints at `v_index`.
    """
    n = len(pitch)
    q_out = np.zeros((n, nq))
    v_out = np.zeros((n, nv))
    a_out = np.zeros((n, nv))
    for i in range(n):
        for k in range(3):
            q_out[i, k] = origin[i, k]
            v_out[i, k] = v_local[i, k]
            a_out[i, k] = a_local[i, k]
        q_out[i, 4] = np.sin(pitch[i] / 2)
        q_out[i, 6] = np.cos(pitch[i] / 2)
        v_out[i, 4] = pitch_d[i]
        a_out[i, 4] = pitch_dd[i]
        for j in range(len(q_index)):
            q_out[i, q_index[j]] = q[i, j]
            v_out[i, v_index[j]] = qd[i, j]
            a_out[i, v_index[j]] = qdd[i, j]
    return q_out, v_out, a_out


@numba.njit(cache=True, nogil=True)
def unpack_wrench(tau, origin, pitch, v_index):
    """The ground wrench and joint torques from RNEA's τ (N, nv).

    The base rows are the wrench on the pelvis in its own axes: rotated by the pitch into
    the world, the moment carried from the pelvis origin to the world origin (+ o × f).

    Returns:
        force (N, 3) [N], moment about the world origin (N, 3) [N·m], joint torques (N, J).
    """
    n = len(pitch)
    force = np.empty((n, 3))
    moment = np.empty((n, 3))
    joints = np.empty((n, len(v_index)))
    for i in range(n):
        c, s = np.cos(pitch[i]), np.sin(pitch[i])
        fx = c * tau[i, 0] + s * tau[i, 2]
        fy = tau[i, 1]
        fz = -s * tau[i, 0] + c * tau[i, 2]
        nx = c * tau[i, 3] + s * tau[i, 5]
        ny = tau[i, 4]
        nz = -s * tau[i, 3] + c * tau[i, 5]
        ox, oy, oz = origin[i, 0], origin[i, 1], origin[i, 2]
        force[i, 0], force[i, 1], force[i, 2] = fx, fy, fz
        moment[i, 0] = nx + (oy * fz - oz * fy)
        moment[i, 1] = ny + (oz * fx - ox * fz)
        moment[i, 2] = nz + (ox * fy - oy * fx)
        for j in range(len(v_index)):
            joints[i, j] = tau[i, v_index[j]]
    return force, moment, joints
