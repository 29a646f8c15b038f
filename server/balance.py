"""Balance: ZMP from the ground wrench, the thesis's simplified ZMP, support polygons, margins."""

from __future__ import annotations

import numpy as np

from server import _walk_kernels

GRAVITY_M_S2 = 9.81


def zmp_from_wrench(force: np.ndarray, moment_about_origin: np.ndarray) -> np.ndarray:
    """Point on the ground (z = 0) about which the ground wrench has no horizontal moment.

    Args:
        force: (N, 3) total ground reaction force, world frame, in [N].
        moment_about_origin: (N, 3) its moment about the world origin, in [N·m].

    Returns:
        (N, 2) ZMP x, y in [m]: x = −n_y / f_z, y = n_x / f_z.
    """
    fz = force[:, 2]
    return np.stack([-moment_about_origin[:, 1] / fz, moment_about_origin[:, 0] / fz], -1)


def zmp_simplified(masses: np.ndarray, com: np.ndarray, com_acceleration: np.ndarray) -> np.ndarray:
    """ZMP of equations (5.4.1)–(5.4.2): the links' linear terms only.

    Args:
        masses: (B,) link masses in [kg].
        com: (N, B, 3) each link's CoM, world, in [m].
        com_acceleration: (N, B, 3) in [m/s²].
    """
    return _walk_kernels.zmp_simplified(
        np.ascontiguousarray(masses, dtype=float), com, com_acceleration, GRAVITY_M_S2
    )


def zmp_from_body_motion(
    masses: np.ndarray,
    com: np.ndarray,
    com_acceleration: np.ndarray,
    angular_momentum_rate: np.ndarray,
) -> np.ndarray:
    """ZMP of equations (3.4.1)–(3.4.2), with each link's full angular momentum rate.

    The thesis writes the angular term as Σ I_i Ω̈_i with scalar inertias; here it is
    Σ dL_i/dt = Σ (I_i ω̇_i + ω_i × I_i ω_i) about each link's CoM, world axes.

    Args:
        angular_momentum_rate: (N, B, 3) in [N·m].
    """
    weight = masses[None, :] * (com_acceleration[..., 2] + GRAVITY_M_S2)
    denominator = weight.sum(axis=1)
    x = (
        (weight * com[..., 0]).sum(1)
        - (masses * com_acceleration[..., 0] * com[..., 2]).sum(1)
        - angular_momentum_rate[..., 1].sum(1)
    )
    y = (
        (weight * com[..., 1]).sum(1)
        - (masses * com_acceleration[..., 1] * com[..., 2]).sum(1)
        + angular_momentum_rate[..., 0].sum(1)
    )
    return np.stack([x / denominator, y / denominator], -1)


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull of 2D points (Andrew's monotone chain), (M, 2)."""
    unique = sorted({(round(float(x), 12), round(float(y), 12)) for x, y in points})
    if len(unique) <= 2:
        return np.array(unique)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in unique:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(unique):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def signed_margin(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Signed distance from points to a convex polygon's boundary, positive inside.

    Args:
        points: (N, 2).
        polygon: (M, 2) counter-clockwise vertices (M ≥ 1; a segment or point is a
            degenerate polygon with no inside).
    """
    # One compiled pass per point (the numpy form builds (N, M, 2) temporaries).
    return _walk_kernels.signed_margin(
        np.ascontiguousarray(points, dtype=float), np.ascontiguousarray(polygon, dtype=float)
    )
