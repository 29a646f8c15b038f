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


@numba.njit(cache=True, nogil=True)
def split_ground_wrench(
    force, moment, right_lower, right_upper, left_lower, left_upper, right_on, left_on
):
    """The ground wrench split between the feet, sample by sample (see dynamics.py).

    The same steps as the numpy version it replaced, per sample: a foot alone takes it all
    at the ZMP; in double support the right foot's share α is the one nearest ½ that keeps
    both centres of pressure inside their boxes (each bound on α is linear per axis), and
    each CoP the one nearest its box's centre with α·c_r + (1 − α)·c_l = ZMP.

    Returns:
        right force, right moment, left force, left moment (N, 3) — moments about the world
        origin — and the right and left centres of pressure (N, 2).
    """
    n = len(force)
    f_right, n_right = np.zeros((n, 3)), np.zeros((n, 3))
    f_left, n_left = np.zeros((n, 3)), np.zeros((n, 3))
    cop_right, cop_left = np.zeros((n, 2)), np.zeros((n, 2))
    for i in range(n):
        fz = force[i, 2]
        px, py = -moment[i, 1] / fz, moment[i, 0] / fz
        free = moment[i, 2] - (px * force[i, 1] - py * force[i, 0])  # vertical, about the ZMP
        alpha = 1.0 if right_on[i] else 0.0
        c_r = np.zeros(2)
        c_l = np.zeros(2)
        if right_on[i] and not left_on[i]:
            c_r[0], c_r[1] = px, py
        elif left_on[i] and not right_on[i]:
            c_l[0], c_l[1] = px, py
        elif right_on[i] and left_on[i]:
            p = (px, py)
            low, high = 0.0, 1.0
            for axis in range(2):
                # α·(r − l) + l must hold p between the boxes' lower and upper edges.
                for is_upper in (False, True):
                    if is_upper:
                        slope = right_upper[i, axis] - left_upper[i, axis]
                        gap = p[axis] - left_upper[i, axis]
                    else:
                        slope = right_lower[i, axis] - left_lower[i, axis]
                        gap = p[axis] - left_lower[i, axis]
                    if abs(slope) <= 1e-12:
                        continue
                    bound = gap / slope
                    if (slope > 0) == is_upper:
                        low = max(low, bound)
                    else:
                        high = min(high, bound)
            # Nearest ½ if the bounds leave room, else the middle of the (empty) range.
            a = min(max(0.5, low), high) if low <= high else min(max(0.5 * (low + high), 0.0), 1.0)
            a = min(max(a, 1e-9), 1 - 1e-9)
            alpha = a
            for axis in range(2):
                r_lo, r_hi = right_lower[i, axis], right_upper[i, axis]
                l_lo, l_hi = left_lower[i, axis], left_upper[i, axis]
                m_r, m_l = 0.5 * (r_lo + r_hi), 0.5 * (l_lo + l_hi)
                lam = (p[axis] - a * m_r - (1 - a) * m_l) / (a**2 + (1 - a) ** 2)
                x_r = m_r + a * lam
                # Keep c_r in its box and c_l = (p − α c_r)/(1 − α) in its box where possible.
                lo = max(r_lo, (p[axis] - (1 - a) * l_hi) / a)
                hi = min(r_hi, (p[axis] - (1 - a) * l_lo) / a)
                x_r = min(max(x_r, min(lo, hi)), max(lo, hi))
                c_r[axis] = x_r
                c_l[axis] = (p[axis] - a * x_r) / (1 - a)
        share_left = 1.0 - alpha if left_on[i] else 0.0
        for share, c, f_out, n_out, cop in (
            (alpha, c_r, f_right, n_right, cop_right),
            (share_left, c_l, f_left, n_left, cop_left),
        ):
            fx, fy, f_z = force[i, 0] * share, force[i, 1] * share, force[i, 2] * share
            f_out[i, 0], f_out[i, 1], f_out[i, 2] = fx, fy, f_z
            # The CoP (on the ground, z = 0) × f, plus the free moment's share.
            n_out[i, 0] = c[1] * f_z
            n_out[i, 1] = -c[0] * f_z
            n_out[i, 2] = c[0] * fy - c[1] * fx + free * share
            cop[i, 0], cop[i, 1] = c[0], c[1]
    return f_right, n_right, f_left, n_left, cop_right, cop_left
