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
