"""Forward kinematics of a serial chain given as in ``ArmConfig`` (numpy, no robotics library).

Each joint frame is the previous one translated by the joint's ``origin_xyz_m`` and rotated
about its ``axis`` by the joint angle; the flange is the last frame translated by
``flange_xyz_m``. This is what the simulated controller reports as Cartesian pose and Jacobian.
"""

from __future__ import annotations

import numpy as np

from arm_driver.config import ArmConfig


class ChainKinematics:
    """Flange pose and geometric Jacobian of the chain, in the base frame."""

    def __init__(self, arm: ArmConfig) -> None:
        self.n = len(arm.joints)
        self._origins = np.array([j.origin_xyz_m for j in arm.joints], dtype=float)
        self._axes = np.array([j.axis for j in arm.joints], dtype=float)
        self._flange = np.array(arm.flange_xyz_m, dtype=float)
        # Rodrigues terms per joint: R(q) = I cos q + (1 - cos q) a a^T + sin q [a]x
        self._outer = np.einsum("ni,nj->nij", self._axes, self._axes)
        cross = np.zeros((self.n, 3, 3))
        for i, (x, y, z) in enumerate(self._axes):
            cross[i] = [[0, -z, y], [z, 0, -x], [-y, x, 0]]
        self._cross = cross
        self._eye = np.eye(3)

    def _frames(self, q_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Joint origins, world joint axes, flange rotation and flange position.

        Runs in both FRI loops every cycle (the controller's packet, the remote's checks), so
        the joint rotations are built in one array operation and only the chain's product is
        a loop: a third of the time of a joint-by-joint loop.
        """
        c = np.cos(q_rad)[:, None, None]
        s = np.sin(q_rad)[:, None, None]
        joint_R = self._eye * c + self._outer * (1.0 - c) + self._cross * s
        chain = np.empty((self.n + 1, 3, 3))  # chain[i]: rotation of the frame before joint i
        chain[0] = self._eye
        for i in range(self.n):
            np.matmul(chain[i], joint_R[i], out=chain[i + 1])
        before = chain[:-1]
        origins = np.cumsum(np.einsum("nij,nj->ni", before, self._origins), axis=0)
        axes = np.einsum("nij,nj->ni", before, self._axes)
        R = chain[-1]
        return origins, axes, R, origins[-1] + R @ self._flange

    def flange_pose(self, q_rad: np.ndarray) -> np.ndarray:
        """4x4 homogeneous pose of the flange in the base frame."""
        _, _, R, p = self._frames(np.asarray(q_rad, dtype=float))
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = p
        return T

    def pose_and_jacobian(self, q_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(3x4 pose [R | p] of the flange, 6xN Jacobian: linear rows then angular rows)."""
        origins, axes, R, p = self._frames(np.asarray(q_rad, dtype=float))
        J = np.empty((6, self.n))
        J[:3] = np.cross(axes, p - origins).T
        J[3:] = axes.T
        return np.hstack([R, p[:, None]]), J
