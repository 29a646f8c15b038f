"""The scene poses the robot's joints directly; the poses are those ViserUrdf would set."""

from __future__ import annotations

import numpy as np
import pytest
import viser
import viser.transforms as vtf
import yourdfpy
from viser.extras import ViserUrdf

from robot_description import JOINT_NAMES, default_parameters
from server.gait_spec import default_gait
from server.scene import (
    _quaternion_product,
    _urdf_on_disk,
    pose_revolute_frames,
    revolute_frames,
)
from server.solver import solve_gait


@pytest.fixture(scope="module")
def scene_urdf():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    urdf = yourdfpy.URDF.load(str(_urdf_on_disk(default_parameters())))
    yield ViserUrdf(server, urdf, root_node_name="/biped"), urdf
    server.stop()


def test_direct_poses_equal_viser_urdfs_at_every_tenth_of_the_walk(scene_urdf):
    """At samples across the walk, every joint frame's rotation and position after
    `pose_revolute_frames` equals what `ViserUrdf.update_cfg` sets for the same angles."""
    viser_urdf, urdf = scene_urdf
    frames = revolute_frames(viser_urdf)
    assert sorted(f.column for f in frames) == list(range(len(JOINT_NAMES)))  # all 7, once
    order = [JOINT_NAMES.index(name) for name in urdf.actuated_joint_names]
    walk = solve_gait(default_parameters(), default_gait(), 20.0).walk
    for i in np.linspace(0, len(walk.t) - 1, 11).astype(int):
        viser_urdf.update_cfg(walk.q[i, order])
        expected = [(h.wxyz.copy(), h.position.copy()) for h in viser_urdf._joint_frames]
        # Scramble the revolute frames so that the check cannot pass by leaving them alone.
        for frame in frames:
            frame.handle.wxyz = (0.0, 1.0, 0.0, 0.0)
        pose_revolute_frames(frames, walk.q[i])
        for handle, (wxyz, position) in zip(viser_urdf._joint_frames, expected, strict=True):
            # q and −q are one rotation.
            sign = 1.0 if np.dot(handle.wxyz, wxyz) >= 0 else -1.0
            np.testing.assert_allclose(sign * handle.wxyz, wxyz, atol=1e-12)
            np.testing.assert_allclose(handle.position, position, atol=1e-12)


def test_the_quaternion_product_composes_rotations_as_so3_does():
    """(w, x, y, z) products of random rotations equal viser's SO3 composition a · b."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        a, b = (vtf.SO3.exp(rng.normal(size=3)) for _ in range(2))
        expected = (a @ b).wxyz
        got = _quaternion_product(a.wxyz, b.wxyz)
        sign = 1.0 if np.dot(got, expected) >= 0 else -1.0
        np.testing.assert_allclose(sign * got, expected, atol=1e-12)
