"""The twin cell's one PyBullet world: the arm carrying mount and SoftHand, the table, an object.

Poses come from the cell config alone (robot base, table top, the object's placement on the
table), shifted only by an explicit object offset for robustness tests. The arm and the hand
are one multibody loaded from the URDF ``descriptions.arm_urdf.arm_urdf`` writes (arm, coupler,
clamp, hand base, then the hand's own URDF at the palm); the hand's joints are actuated by
``sim_twin.hand.SoftHandTwin`` exactly as in a grasp trial.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from arm_driver.config import ArmConfig
from descriptions.arm_urdf import PALM_LINK, arm_urdf
from descriptions.cell import CellConfig, transform
from sim_twin.hand import SoftHandTwin
from sim_twin.hand_config import HandConfig
from sim_twin.hand_model import hand_urdf
from sim_twin.object_body import ObjectBodyFactory, ObjectLike
from sim_twin.trial_settings import TrialTiming
from sim_twin.world import close_world, new_world

DROP_CLEARANCE_M = 0.0005
"""The object starts this far above the table top: resting on it, never inside it."""


@dataclass(frozen=True)
class ObjectOffset:
    """How far the twin's object stands from its cell pose (the executor is not told).

    ``dx_m``/``dy_m`` along the table top's x and y, ``dyaw_deg`` about the object's own z.
    """

    dx_m: float = 0.0
    dy_m: float = 0.0
    dyaw_deg: float = 0.0

    def matrix(self) -> tuple[np.ndarray, np.ndarray]:
        """(shift applied in the table top frame, turn applied in the object frame), 4x4 each."""
        shift = np.eye(4)
        shift[:2, 3] = (self.dx_m, self.dy_m)
        turn = np.eye(4)
        turn[:3, :3] = Rotation.from_euler("z", math.radians(self.dyaw_deg)).as_matrix()
        return shift, turn


def object_cell_pose(cell: CellConfig, object_name: str, offset: ObjectOffset) -> np.ndarray:
    """T_W_O: where the object stands in the cell frame (its cell pose, then the offset).

    An object the cell does not list (a mesh file) stands at the cell's default object pose.
    """
    placement = cell.objects.get(object_name)
    T_top_O = (placement.pose if placement is not None else cell.default_object_pose).matrix()
    shift, turn = offset.matrix()
    return cell.T_W_table_top() @ shift @ T_top_O @ turn


def _pose(T: np.ndarray) -> tuple[list[float], list[float]]:
    return list(map(float, T[:3, 3])), list(map(float, Rotation.from_matrix(T[:3, :3]).as_quat()))


class CellWorld:
    """Builds and owns the world; the plants read and drive it, one physics step at a time.

    ``physics`` is the grasp trial's timing (its step, the solver's iterations and residual
    threshold, the contact breaking threshold and the object's hull vertex cap; the phases
    are not used), so that a grasp closes and holds here as it did in the campaign that chose
    it.
    """

    def __init__(
        self,
        cell: CellConfig,
        arm: ArmConfig,
        hand: HandConfig,
        obj: ObjectLike,
        offset: ObjectOffset | None = None,
        physics: TrialTiming | None = None,
    ) -> None:
        self.cell = cell
        self.arm_config = arm
        self.hand_config = hand
        self.obj = obj
        self.offset = offset or ObjectOffset()
        self.physics = physics or TrialTiming()
        self.time_step_s = self.physics.time_step_s
        self.solver_iterations = self.physics.solver_iterations
        self.client = new_world(
            self.time_step_s,
            solver_iterations=self.solver_iterations,
            solver_residual_threshold=self.physics.solver_residual_threshold,
            contact_breaking_threshold_m=self.physics.contact_breaking_threshold_m,
        )
        self._objects = ObjectBodyFactory(obj, self.physics.hull_vertex_cap)
        try:
            self._build()
        except BaseException:
            self.close()
            raise

    def _build(self) -> None:
        cid = self.client
        cell = self.cell
        text = arm_urdf(self.arm_config, cell.hand_mount, hand_urdf(self.hand_config))
        with tempfile.TemporaryDirectory(prefix="softhand-cell-") as folder:
            path = os.path.join(folder, "cell_arm.urdf")
            with open(path, "w", encoding="utf-8") as f:
                f.write(text)
            base_pos, base_quat = _pose(cell.T_W_B())
            self.robot = p.loadURDF(
                path,
                basePosition=base_pos,
                baseOrientation=base_quat,
                useFixedBase=True,
                flags=p.URDF_USE_INERTIA_FROM_FILE,
                physicsClientId=cid,
            )
        by_name: dict[str, int] = {}
        self.link_of: dict[str, int] = {}
        for j in range(p.getNumJoints(self.robot, physicsClientId=cid)):
            info = p.getJointInfo(self.robot, j, physicsClientId=cid)
            by_name[info[1].decode()] = j
            self.link_of[info[12].decode()] = j
        self.link_names = {j: name for name, j in self.link_of.items()}
        self.arm_joints = [by_name[name] for name in self.arm_config.joint_names]
        self.palm_link = self.link_of[PALM_LINK]
        self.hand = SoftHandTwin(cid, self.hand_config, body=self.robot)
        self.movable = [
            j
            for j in range(p.getNumJoints(self.robot, physicsClientId=cid))
            if p.getJointInfo(self.robot, j, physicsClientId=cid)[2] != p.JOINT_FIXED
        ]
        # the arm's joints: no damping of their own, PyBullet's motors hold them (ArmPlant)
        for link in [-1, *self.link_of.values()]:
            if link in self.hand.link_index.values():
                continue
            p.changeDynamics(
                self.robot,
                link,
                linearDamping=0.0,
                angularDamping=0.0,
                jointDamping=0.0,
                physicsClientId=cid,
            )
        self.table = self._add_table()
        self.T_W_O0 = object_cell_pose(cell, self.obj.name, self.offset)
        T = self.T_W_O0.copy()
        T[2, 3] += DROP_CLEARANCE_M
        self.object = self._objects.create(cid, *_pose(T))
        # the base stands on the table: their touching is not a contact of the cell
        for link in (-1, 0):
            p.setCollisionFilterPair(self.robot, self.table, link, -1, 0, physicsClientId=cid)

    def _add_table(self) -> int:
        cid = self.client
        table = self.cell.table
        sx, sy, sz = table.size_m
        T = self.cell.T_W_table_top() @ transform([0.0, 0.0, -sz / 2.0], [0.0, 0.0, 0.0])
        shape = p.createCollisionShape(
            p.GEOM_BOX, halfExtents=[sx / 2, sy / 2, sz / 2], physicsClientId=cid
        )
        pos, quat = _pose(T)
        body = p.createMultiBody(
            0.0, shape, basePosition=pos, baseOrientation=quat, physicsClientId=cid
        )
        p.changeDynamics(body, -1, lateralFriction=self.obj.friction, physicsClientId=cid)
        return body

    def set_arm_positions(self, q_rad: np.ndarray) -> None:
        """Put the arm at ``q_rad`` at rest (before the run: resets the joint states)."""
        for j, q in zip(self.arm_joints, q_rad, strict=True):
            p.resetJointState(self.robot, j, float(q), 0.0, physicsClientId=self.client)

    def close(self) -> None:
        close_world(self.client)
        self._objects.close()
