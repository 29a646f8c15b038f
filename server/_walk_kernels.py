"""Compiled per-sample loops of the walk: the Hermite spline and the support margin.

numpy evaluates these formulas as a dozen full-length temporaries each (a few hundred
small operations per walk at 100 Hz, and at 1 kHz 256 KB arrays that are faulted in
afresh); one compiled pass per sample does the same arithmetic without them. Every
formula is written term for term in the order the numpy version evaluated it, and numba
compiles without fastmath (no reassociation, no fused multiply-add), so the results are
bit for bit the ones of the numpy expressions they replace (the tests compare the spline
with scipy's and the margins with the geometry).

`cache=True` keeps the machine code on disk: the first solve in a fresh process loads it
instead of compiling (compiling, when the cache is cold, takes a few seconds once).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def hermite_segments(
    t_knots: np.ndarray, p: np.ndarray, velocity: np.ndarray, t: np.ndarray, k: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cubic Hermite value, first and second derivative, equations (4.2.1)–(4.2.3).

    Args:
        t_knots: (K,) knot times [s].
        p, velocity: (K, D) knot values and velocities (per second).
        t: (N,) sample times [s].
        k: (N,) the segment of each sample (its knot on the left).

    Returns:
        (N, D) each: value, its rate [1/s] and acceleration [1/s²].
    """
    n, dims = len(t), p.shape[1]
    value = np.empty((n, dims))
    d1 = np.empty((n, dims))
    d2 = np.empty((n, dims))
    for i in range(n):
        j = k[i]
        h = t_knots[j + 1] - t_knots[j]
        s = (t[i] - t_knots[j]) / h
        s2 = s * s
        s3 = s * s * s
        hh = h * h
        for c in range(dims):
            p0, p1 = p[j, c], p[j + 1, c]
            m0, m1 = velocity[j, c] * h, velocity[j + 1, c] * h
            value[i, c] = (
                (2 * s3 - 3 * s2 + 1) * p0
                + (s3 - 2 * s2 + s) * m0
                + (-2 * s3 + 3 * s2) * p1
                + (s3 - s2) * m1
            )
            d1[i, c] = (
                (6 * s2 - 6 * s) * p0
                + (3 * s2 - 4 * s + 1) * m0
                + (-6 * s2 + 6 * s) * p1
                + (3 * s2 - 2 * s) * m1
            ) / h
            d2[i, c] = (
                (12 * s - 6) * p0 + (6 * s - 4) * m0 + (-12 * s + 6) * p1 + (6 * s - 2) * m1
            ) / hh
    return value, d1, d2


@numba.njit(cache=True, nogil=True)
def signed_margin(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Signed distance [m] from points (N, 2) to a convex polygon's boundary (M, 2), + inside.

    The polygon is counter-clockwise; with fewer than three vertices it has no inside.
    """
    n, m = len(points), len(polygon)
    out = np.empty(n)
    for i in range(n):
        px, py = points[i, 0], points[i, 1]
        nearest = np.inf
        inside = m >= 3
        for e in range(m):
            sx, sy = polygon[e, 0], polygon[e, 1]
            f = (e + 1) % m
            ex, ey = polygon[f, 0] - sx, polygon[f, 1] - sy
            rx, ry = px - sx, py - sy
            length2 = max(ex * ex + ey * ey, 1e-300)
            along = min(max((rx * ex + ry * ey) / length2, 0.0), 1.0)
            dx, dy = px - (sx + along * ex), py - (sy + along * ey)
            nearest = min(nearest, np.sqrt(dx * dx + dy * dy))
            if not ex * ry - ey * rx >= 0.0:  # as numpy's all(cross >= 0): NaN is outside
                inside = False
        out[i] = nearest if inside else -nearest
    return out


@numba.njit(cache=True, nogil=True)
def zmp_simplified(
    masses: np.ndarray, com: np.ndarray, com_acceleration: np.ndarray, gravity: float
) -> np.ndarray:
    """Equations (5.4.1)–(5.4.2), one pass per sample (see balance.zmp_simplified).

    numpy evaluated them as ten (N, B) temporaries and their sums; this is the same
    arithmetic per sample, summed over the bodies in the same order.
    """
    n, bodies = com.shape[0], com.shape[1]
    out = np.empty((n, 2))
    for i in range(n):
        denominator = 0.0
        x = 0.0
        y = 0.0
        x_tilt = 0.0
        y_tilt = 0.0
        for b in range(bodies):
            weight = masses[b] * (com_acceleration[i, b, 2] + gravity)
            denominator += weight
            x += weight * com[i, b, 0]
            y += weight * com[i, b, 1]
            x_tilt += masses[b] * com_acceleration[i, b, 0] * com[i, b, 2]
            y_tilt += masses[b] * com_acceleration[i, b, 1] * com[i, b, 2]
        out[i, 0] = (x - x_tilt) / denominator
        out[i, 1] = (y - y_tilt) / denominator
    return out


# How the other foot closes the loop in a double support (server/walk.py `_closure`), or
# that it is in the air (single support: nothing to close).
CLOSE_SIDE_BY_SIDE, CLOSE_FLAT, CLOSE_EDGE, IN_THE_AIR = 0, 1, 2, 3
# What `stand_and_close` reports: solved, or which reach limit sample i broke.
CLOSED, ANKLE_OUT_OF_REACH, EDGE_OUT_OF_REACH = 0, 1, 2


@numba.njit(cache=True, nogil=True)
def stand_and_close(
    case, ref_pitch, joints, ref_cols, oth_cols, ref_edge, ref_legs, oth_legs, target, start
):
    """The pelvis hung from the standing foot, and in double support the loop closed.

    Sample by sample, the per-sample form of the numpy chains it replaced (server/walk.py
    `_closure` and `_hang_samples`): the reference foot turns by β about its contact edge
    (β = 0, flat, in single support); its leg follows the joint splines up to the hip and
    pelvis; the other leg then closes the loop — copied from the reference leg (feet side
    by side), by the hip–knee–ankle triangle to a flat ankle (2.5.1)–(2.5.2), or by the
    knee–ankle–edge triangle for a foot turning about an edge — or, in the air, is left
    to its splines. Each step is differentiated twice in closed form.

    Args:
        case: CLOSE_SIDE_BY_SIDE, CLOSE_FLAT, CLOSE_EDGE or IN_THE_AIR.
        ref_pitch: (3, N) the reference foot's pitch, rate, acceleration.
        joints: (3, N, 6) the six leg joints' splines (q, q̇, q̈), modified in place.
        ref_cols, oth_cols: (3,) hip, knee, ankle columns of each leg in `joints`.
        ref_edge: (edge_x, edge forward of the ankle, ankle height) of the reference foot.
        ref_legs, oth_legs: (thigh, shank) lengths of each leg [m].
        target: CLOSE_FLAT: the other ankle's (x, z); CLOSE_EDGE: (pivot x, edge forward
            of the ankle, −ankle height).
        start: CLOSE_EDGE: the other ankle's (x, z) at the first critical point, choosing
            the triangle's branch.

    Returns:
        status, the sample it concerns, the offending distance [m]; hip (3, N, 2);
        pelvis (3, N); the other foot's pitch (3, N).
    """
    n = joints.shape[1]
    hip = np.zeros((3, n, 2))
    pelvis = np.zeros((3, n))
    o_pitch = np.zeros((3, n))
    edge_x, cx, height = ref_edge[0], ref_edge[1], ref_edge[2]
    cz = -height
    thigh_r, shank_r = ref_legs[0], ref_legs[1]
    thigh_o, shank_o = oth_legs[0], oth_legs[1]
    branch = 1.0
    for i in range(n):
        b, bd, bdd = ref_pitch[0, i], ref_pitch[1, i], ref_pitch[2, i]
        c, s = np.cos(b), np.sin(b)
        # The reference ankle turning about its edge at (edge_x, 0).
        rx, rz = c * cx + s * cz, -s * cx + c * cz
        drx, drz = -s * cx + c * cz, -c * cx - s * cz
        ax, az = edge_x - rx, -rz
        axd, azd = -bd * drx, -bd * drz
        axdd, azdd = -bdd * drx + bd * bd * rx, -bdd * drz + bd * bd * rz
        # Up the shank, then the thigh: each link is length · down(β) from its top.
        hx, hz, hxd, hzd, hxdd, hzdd = ax, az, axd, azd, axdd, azdd
        link = b
        link_d, link_dd = bd, bdd
        for step in range(2):
            column = ref_cols[2 - step]  # ankle, then knee
            length = shank_r if step == 0 else thigh_r
            link -= joints[0, i, column]
            link_d -= joints[1, i, column]
            link_dd -= joints[2, i, column]
            sl, cl = np.sin(link), np.cos(link)
            # down = (−sin, −cos), its derivative direction e = (−cos, sin).
            hx -= -length * sl
            hz -= -length * cl
            hxd -= length * link_d * -cl
            hzd -= length * link_d * sl
            hxdd -= length * (link_dd * -cl - link_d * link_d * -sl)
            hzdd -= length * (link_dd * sl - link_d * link_d * -cl)
        hip[0, i, 0], hip[0, i, 1] = hx, hz
        hip[1, i, 0], hip[1, i, 1] = hxd, hzd
        hip[2, i, 0], hip[2, i, 1] = hxdd, hzdd
        p0 = link - joints[0, i, ref_cols[0]]
        p1 = link_d - joints[1, i, ref_cols[0]]
        p2 = link_dd - joints[2, i, ref_cols[0]]
        pelvis[0, i], pelvis[1, i], pelvis[2, i] = p0, p1, p2

        if case == CLOSE_SIDE_BY_SIDE:
            for k in range(3):
                for j in range(3):
                    joints[k, i, oth_cols[j]] = joints[k, i, ref_cols[j]]
        elif case == IN_THE_AIR:
            continue
        elif case == CLOSE_FLAT:
            rx, rz = target[0] - hx, target[1] - hz
            dist = np.hypot(rx, rz)
            reach = thigh_o + shank_o
            if dist > reach * (1 + 1e-12) or dist < abs(thigh_o - shank_o) * (1 - 1e-12):
                return ANKLE_OUT_OF_REACH, i, dist, hip, pelvis, o_pitch
            gamma = np.arctan2(-rx, -rz)
            cos_hip = (thigh_o**2 + dist**2 - shank_o**2) / (2 * thigh_o * dist)
            cos_ankle = (shank_o**2 + dist**2 - thigh_o**2) / (2 * shank_o * dist)
            bt = gamma - np.arccos(min(max(cos_hip, -1.0), 1.0))
            bs = gamma + np.arccos(min(max(cos_ankle, -1.0), 1.0))
            # Rates from r = a·down(β_t) + b·down(β_s), with r = target − hip.
            etx, etz = -np.cos(bt) * thigh_o, np.sin(bt) * thigh_o
            esx, esz = -np.cos(bs) * shank_o, np.sin(bs) * shank_o
            det = etx * esz - etz * esx
            r1x, r1z = -hxd, -hzd
            rate_t = (r1x * esz - r1z * esx) / det
            rate_s = (etx * r1z - etz * r1x) / det
            r2x = -hxdd + thigh_o * rate_t**2 * -np.sin(bt) + shank_o * rate_s**2 * -np.sin(bs)
            r2z = -hzdd + thigh_o * rate_t**2 * -np.cos(bt) + shank_o * rate_s**2 * -np.cos(bs)
            acc_t = (r2x * esz - r2z * esx) / det
            acc_s = (etx * r2z - etz * r2x) / det
            oh, ok, oa = oth_cols[0], oth_cols[1], oth_cols[2]
            joints[0, i, oh], joints[0, i, ok], joints[0, i, oa] = bt - p0, bs - bt, -bs
            joints[1, i, oh], joints[1, i, ok], joints[1, i, oa] = (
                rate_t - p1,
                rate_s - rate_t,
                -rate_s,
            )
            joints[2, i, oh], joints[2, i, ok], joints[2, i, oa] = acc_t - p2, acc_s - acc_t, -acc_s
        else:
            oh, ok, oa = oth_cols[0], oth_cols[1], oth_cols[2]
            t0, t1, t2 = p0 + joints[0, i, oh], p1 + joints[1, i, oh], p2 + joints[2, i, oh]
            st, ct = np.sin(t0), np.cos(t0)
            kx, kz = hx - thigh_o * st, hz - thigh_o * ct
            kxd, kzd = hxd - thigh_o * t1 * ct, hzd + thigh_o * t1 * st
            kxdd = hxdd + thigh_o * (-t2 * ct + t1 * t1 * st)
            kzdd = hzdd + thigh_o * (t2 * st + t1 * t1 * ct)
            pivot_x, ex, ez = target[0], target[1], target[2]
            radius = np.hypot(ex, ez)
            dx, dz = pivot_x - kx, -kz
            dist = np.hypot(dx, dz)
            if dist > shank_o + radius or dist < abs(shank_o - radius):
                return EDGE_OUT_OF_REACH, i, dist, hip, pelvis, o_pitch
            along = (shank_o**2 - radius**2 + dist**2) / (2 * dist)
            rise = np.sqrt(max(shank_o**2 - along**2, 0.0))
            ux, uz = dx / dist, dz / dist
            if i == 0:
                # Follow the intersection the ankle starts on.
                side = np.sign(ux * (start[1] - kz) - uz * (start[0] - kx))
                branch = side if side != 0.0 else 1.0
            ankle_x = kx + along * ux + branch * rise * -uz
            ankle_z = kz + along * uz + branch * rise * ux
            u0, u1 = ankle_x - kx, ankle_z - kz
            w0, w1 = ankle_x - pivot_x, ankle_z
            det = u0 * w1 - u1 * w0
            ru = u0 * kxd + u1 * kzd
            axd, azd = (ru * w1) / det, (-w0 * ru) / det
            relx, relz = axd - kxd, azd - kzd
            ru = u0 * kxdd + u1 * kzdd - (relx * relx + relz * relz)
            rw = -(axd * axd + azd * azd)
            axdd, azdd = (ru * w1 - rw * u1) / det, (u0 * rw - w0 * ru) / det
            # The shank's pitch from its end points.
            vx, vz = ankle_x - kx, ankle_z - kz
            vxd, vzd, vxdd, vzdd = axd - kxd, azd - kzd, axdd - kxdd, azdd - kzdd
            sh = np.arctan2(-vx, -vz)
            e0, e1 = -np.cos(sh), np.sin(sh)
            sh_d = (vxd * e0 + vzd * e1) / shank_o
            sh_dd = (vxdd * e0 + vzdd * e1) / shank_o
            # The foot's pitch about its resting edge: pivot − ankle = R(β)·(ex, ez).
            qx, qz = pivot_x - ankle_x, -ankle_z
            fb = np.arctan2(ez * qx - ex * qz, ex * qx + ez * qz)
            dr0 = -np.sin(fb) * ex + np.cos(fb) * ez
            dr1 = -np.cos(fb) * ex - np.sin(fb) * ez
            norm2 = ex * ex + ez * ez
            fb_d = (-axd * dr0 - azd * dr1) / norm2
            fb_dd = (-axdd * dr0 - azdd * dr1) / norm2
            o_pitch[0, i], o_pitch[1, i], o_pitch[2, i] = fb, fb_d, fb_dd
            joints[0, i, ok], joints[1, i, ok], joints[2, i, ok] = sh - t0, sh_d - t1, sh_dd - t2
            joints[0, i, oa], joints[1, i, oa], joints[2, i, oa] = (
                fb - sh,
                fb_d - sh_d,
                fb_dd - sh_dd,
            )
    return CLOSED, -1, 0.0, hip, pelvis, o_pitch


@numba.njit(cache=True, nogil=True)
def _contact_residual(q, ref_cols, oth_cols, ref_leg, oth_leg, sole_x, point, target, rows):
    """The other foot's contact residual of posture q standing flat on the reference foot.

    A point fixed in the other foot (`point`, (x, z) from its ankle) minus `target`, and
    the foot's pitch; `rows` picks which of (x, z, pitch) are conditions.
    """
    thigh, shank, ankle_height, sole_forward = ref_leg[0], ref_leg[1], ref_leg[2], ref_leg[3]
    beta_s = -q[ref_cols[2]]
    beta_t = beta_s - q[ref_cols[1]]
    pelvis = beta_t - q[ref_cols[0]]
    hip_x = sole_x - sole_forward + shank * np.sin(beta_s) + thigh * np.sin(beta_t)
    hip_z = ankle_height + shank * np.cos(beta_s) + thigh * np.cos(beta_t)
    beta_t2 = pelvis + q[oth_cols[0]]
    beta_s2 = beta_t2 + q[oth_cols[1]]
    ankle_x = hip_x - oth_leg[0] * np.sin(beta_t2) - oth_leg[1] * np.sin(beta_s2)
    ankle_z = hip_z - oth_leg[0] * np.cos(beta_t2) - oth_leg[1] * np.cos(beta_s2)
    pitch = beta_s2 + q[oth_cols[2]]
    c, s = np.cos(pitch), np.sin(pitch)
    full = np.empty(3)
    full[0] = ankle_x + c * point[0] + s * point[1] - target[0]
    full[1] = ankle_z - s * point[0] + c * point[1] - target[1]
    full[2] = pitch
    out = np.empty(rows.sum())
    k = 0
    for row in range(3):
        if rows[row]:
            out[k] = full[row]
            k += 1
    return out


@numba.njit(cache=True, nogil=True)
def make_contact(q, ref_cols, oth_cols, ref_leg, oth_leg, sole_x, point, target, rows):
    """Least-norm change of the six leg joints of q (in place) zeroing the contact residual.

    Gauss-Newton with a forward-difference Jacobian (step 1e-7) and the minimum-norm step
    Jᵀ(JJᵀ + 10⁻¹⁴ I)⁻¹ r, at most 30 iterations, converged when every |r| < 10⁻¹¹.

    Args:
        q: (7,) joint positions, changed in place on success.
        ref_cols, oth_cols: (3,) hip, knee, ankle columns of the reference and other leg.
        ref_leg: (thigh, shank, ankle height, sole centre forward of the ankle) [m].
        oth_leg: (thigh, shank) [m].
        sole_x: world x of the reference sole's centre [m].
        point, target, rows: the residual (see `_contact_residual`).

    Returns:
        Whether it converged.

    Raises:
        numpy.linalg.LinAlgError: a singular posture, where no least-norm step exists.
    """
    legs = np.concatenate((ref_cols, oth_cols))
    x = q.copy()
    for _ in range(30):
        r = _contact_residual(x, ref_cols, oth_cols, ref_leg, oth_leg, sole_x, point, target, rows)
        if np.max(np.abs(r)) < 1e-11:
            q[:] = x
            return True
        k = len(r)
        jac = np.empty((k, 6))
        for j in range(6):
            trial = x.copy()
            trial[legs[j]] += 1e-7
            bumped = _contact_residual(
                trial, ref_cols, oth_cols, ref_leg, oth_leg, sole_x, point, target, rows
            )
            jac[:, j] = (bumped - r) / 1e-7
        # LAPACK's solve, as numpy's (a singular matrix raises LinAlgError to the caller).
        y = np.linalg.solve(jac @ jac.T + 1e-14 * np.eye(k), r)
        step = jac.T @ y
        for j in range(6):
            x[legs[j]] -= step[j]
    return False
