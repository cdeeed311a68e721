"""Typed description of a work cell: where the robot, the table and the objects are, how the
hand is mounted on the flange, and the motion settings the cell allows.

Frames: the cell frame W (z up); the robot base frame B placed in W; the table top frame
(origin at the centre of the top surface, z up); an object frame O placed on the table top; the
flange frame F; the palm frame P (origin at the centre of the palm's inner surface, +z out of the
palm, +y from the wrist towards the middle finger). The hand mount stacks coupler, clamp and hand
base along the flange z axis, which gives ``T_flange_P``.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from softhand_common.loading import StrictModel, config_path, load_model
from softhand_common.quantities import (
    Acceleration_m_s2,
    Angle_rad,
    Clearance_m,
    Jerk_m_s3,
    Length_m,
    Period_s,
    Position_m,
    Speed_m_s,
    Timeout_s,
    Wait_s,
)

Real = Annotated[float, Field(allow_inf_nan=False)]
Positive = Length_m  # every positive number of the cell besides the motion settings: a length
Vec3 = Annotated[list[Position_m], Field(min_length=3, max_length=3)]  # a point or translation
Direction3 = Annotated[list[Real], Field(min_length=3, max_length=3)]  # any non-zero length
Angles3_rad = Annotated[list[Angle_rad], Field(min_length=3, max_length=3)]
PositiveVec3 = Annotated[list[Positive], Field(min_length=3, max_length=3)]
# docs/motion.md, "Lines that would crawl": the lab cell's lines that pass after slowing need
# at most 2.3 times in all or at least 5.8 (10 s and more for 0.1 m): 3 keeps the first only
DEFAULT_MAX_LINE_SLOWDOWN = 3.0


def rpy_matrix(rpy_rad: list[float] | tuple[float, float, float]) -> np.ndarray:
    """Rotation matrix of URDF roll-pitch-yaw angles (fixed axes x, then y, then z)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("xyz", rpy_rad).as_matrix()


def transform(xyz_m: list[float], rpy_rad: list[float]) -> np.ndarray:
    """4x4 homogeneous transform from a translation and URDF roll-pitch-yaw angles."""
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(rpy_rad)
    T[:3, 3] = xyz_m
    return T


class Placement(StrictModel):
    """A frame given by its origin and URDF roll-pitch-yaw angles relative to a parent frame."""

    xyz_m: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy_rad: Angles3_rad = Field(default_factory=lambda: [0.0, 0.0, 0.0])

    def matrix(self) -> np.ndarray:
        """The 4x4 transform parent <- this frame."""
        return transform(self.xyz_m, self.rpy_rad)


class TableConfig(StrictModel):
    """The table as a box; its top frame has its origin at the centre of the top surface."""

    top: Placement  # table top frame in the cell frame
    size_m: PositiveVec3  # length along top x, width along top y, thickness


class ObjectEnvelope(StrictModel):
    """A simple solid around an object, used for collision checks until meshes are wired in.

    ``size_m`` is the bounding size along the object's x, y, z; a cylinder has its axis on z and
    radius ``size_m[0] / 2``; a sphere has radius ``size_m[0] / 2``.
    """

    shape: Literal["box", "cylinder", "sphere"]
    size_m: PositiveVec3
    center_xyz_m: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])  # in the object frame


class ObjectPlacement(StrictModel):
    """Where an object rests: its frame O relative to the table top frame."""

    pose: Placement = Field(default_factory=Placement)
    envelope: ObjectEnvelope


class CouplerConfig(StrictModel):
    """KUKA coupler: a cylinder on the flange, axis along flange z."""

    radius_m: Positive = 0.033
    length_m: Positive = 0.023


class BoxPart(StrictModel):
    """A box of the mount: its frame sits ``offset_z_m`` above the previous part's top frame."""

    size_m: PositiveVec3
    offset_z_m: Position_m
    center_z_m: Position_m  # box centre above this part's own frame


class HandEnvelope(StrictModel):
    """A box around the open hand in the palm frame P (collision stand-in for the hand)."""

    size_m: PositiveVec3 = Field(default_factory=lambda: [0.092, 0.20, 0.040])
    center_xyz_m: Vec3 = Field(default_factory=lambda: [0.0, 0.045, -0.018])


class HandMount(StrictModel):
    """Coupler, clamp and hand base stacked on the flange, then the palm frame P."""

    coupler: CouplerConfig = Field(default_factory=CouplerConfig)
    clamp: BoxPart
    hand_base: BoxPart
    palm: Placement  # palm frame P in the hand base frame
    hand_envelope: HandEnvelope = Field(default_factory=HandEnvelope)
    # the touch probe's tip in the palm frame P (`softhand arm touch`, docs/calibration.md);
    # None: the cell has no probe and registration by touch is refused
    probe_xyz_P_m: Vec3 | None = None

    def flange_to_parts(self) -> dict[str, np.ndarray]:
        """Frames of the coupler, clamp, hand base and palm in the flange frame (4x4 each)."""
        coupler = np.eye(4)
        clamp = coupler.copy()
        clamp[2, 3] += self.coupler.length_m + self.clamp.offset_z_m
        base = clamp.copy()
        base[2, 3] += self.hand_base.offset_z_m
        palm = base @ self.palm.matrix()
        return {"coupler": coupler, "clamp": clamp, "hand_base": base, "palm": palm}

    def T_flange_P(self) -> np.ndarray:
        """The palm frame P in the flange frame (4x4): the tool frame of the arm."""
        return self.flange_to_parts()["palm"]


class MotionSettings(StrictModel):
    """Motion limits and distances the cell allows (speeds in the robot base frame)."""

    @model_validator(mode="before")
    @classmethod
    def _single_via_height(cls, data: object) -> object:
        """One height may be given alone: ``via_height_m: H`` means ``via_heights_m: [H]``."""
        if not isinstance(data, dict) or "via_height_m" not in data:
            return data
        if "via_heights_m" in data:
            raise ValueError("give via_heights_m (a list) or via_height_m (one height), not both")
        data = dict(data)
        height = data.pop("via_height_m")
        number = isinstance(height, int | float) and not isinstance(height, bool)
        if not (number and 0 < height < math.inf):
            raise ValueError(f"via_height_m: expected a positive length in metres, got {height!r}")
        data["via_heights_m"] = [height]
        return data

    @field_validator("via_heights_m")
    @classmethod
    def _via_heights_increasing(cls, heights_m: list[float]) -> list[float]:
        """Tried in the order given, lowest first: an unordered list is a typo, not a wish."""
        if any(b <= a for a, b in itertools.pairwise(heights_m)):
            raise ValueError(f"must be strictly increasing (lowest first), got {heights_m}")
        return heights_m

    @model_validator(mode="after")
    def _directions_nonzero(self) -> MotionSettings:
        for name in ("approach_direction_P", "lift_direction_W"):
            if math.hypot(*getattr(self, name)) < 1e-9:
                raise ValueError(f"{name} must not be the zero vector")
        return self

    cycle_s: Period_s = 0.001  # FRI cycle the trajectory is sampled at
    joint_limit_scale: Annotated[float, Field(gt=0, le=1)] = 0.95  # planned fraction of v/a/j
    approach_distance_m: Positive = 0.10  # length of the straight approach into the grasp
    # direction the palm travels on the approach, in the palm frame P (+z: along its normal)
    approach_direction_P: Direction3 = Field(default_factory=lambda: [0.0, 0.0, 1.0])
    lift_height_m: Positive = 0.10  # length of the straight lift after the grasp
    # direction of the lift, in the cell frame
    lift_direction_W: Direction3 = Field(default_factory=lambda: [0.0, 0.0, 1.0])
    # detours above the pre-grasp when the direct transfer fails, tried lowest first (m)
    via_heights_m: Annotated[list[Positive], Field(min_length=1, max_length=8)] = Field(
        default_factory=lambda: [0.15]
    )
    # a straight line (approach, lift, a via's way down) that the joints could follow only
    # slowed by more than this factor in all is refused: it would crawl (a joint runs into its
    # limit mid-line, or the line passes near a singularity)
    max_line_slowdown: Annotated[float, Field(ge=1.0, allow_inf_nan=False)] = (
        DEFAULT_MAX_LINE_SLOWDOWN
    )
    cartesian_speed_m_s: Speed_m_s = 0.10
    cartesian_acceleration_m_s2: Acceleration_m_s2 = 0.5
    cartesian_jerk_m_s3: Jerk_m_s3 = 5.0
    clearance_m: Clearance_m = 0.005  # least distance kept from the table and the object


class LiftVerification(StrictModel):
    """Thresholds of the lift verification (``softhand execute``), each with its reason.

    The verifier decides from the robot's own signals only: the motor position at stall
    against the empty-hand closure at the same current, the holding current, and the change
    of the arm's estimated external force over the lift against the object's weight.
    """

    # An object between the fingers stops the tendon thousands of ticks short of the empty
    # closure; the hand model's empty-closure estimate is off by the fingers' weight and the
    # unsettled damping (a few hundred ticks): a smaller shortfall is not evidence of an object.
    stall_margin_ticks: Annotated[float, Field(gt=0, allow_inf_nan=False)] = 600.0
    # The board must deliver this share of the commanded holding current (less: the motor is
    # not holding, e.g. deactivated or limited), else the outcome is unknown.
    min_holding_current_share: Annotated[float, Field(gt=0, le=1)] = 0.8
    # Noise and load-dependent bias of the LWR's external force estimate ("a few newtons").
    wrench_noise_N: Annotated[float, Field(gt=0, le=100.0, allow_inf_nan=False)] = 3.0
    # The wrench signal abstains when the weight is below this many times the noise.
    wrench_abstain_factor: Annotated[float, Field(gt=0, le=100.0, allow_inf_nan=False)] = 2.0
    # The force change counts as the object's weight from this share of m g up to twice m g.
    weight_share_min: Annotated[float, Field(gt=0, lt=1)] = 0.5
    hold_period_s: Wait_s = 1.0  # held still after the lift: a slipping object shows
    # closure settled: the motor moved less than this (ticks)...
    settle_band_ticks: Annotated[float, Field(gt=0, le=32767, allow_inf_nan=False)] = 40.0
    settle_window_s: Period_s = 0.3  # ...over this long
    settle_timeout_s: Timeout_s = 4.0  # after the closing profile ended: give up waiting
    wrench_window_s: Period_s = 0.2  # averaging window of the force before and after the lift


class CellConfig(StrictModel):
    """One real (or twin) work cell."""

    name: str
    arm: str = "lwr4"  # arm config name (configs/arm/)
    robot_base: Placement = Field(default_factory=Placement)  # base frame B in the cell frame
    home_q_rad: Annotated[list[Angle_rad], Field(min_length=1)]  # start configuration by default
    table: TableConfig
    objects: dict[str, ObjectPlacement] = Field(default_factory=dict)
    # where an object the cell does not list (a mesh file) stands, in the table top frame
    default_object_pose: Placement = Field(default_factory=Placement)
    hand: str | None = "softhand"  # hand config (configs/hand/); None: the mount's box envelope
    hand_mount: HandMount
    motion: MotionSettings = Field(default_factory=MotionSettings)
    verification: LiftVerification = Field(default_factory=LiftVerification)

    def T_W_B(self) -> np.ndarray:
        """Robot base frame in the cell frame (4x4)."""
        return self.robot_base.matrix()

    def T_W_table_top(self) -> np.ndarray:
        """Table top frame in the cell frame (4x4)."""
        return self.table.top.matrix()

    def T_B_O(self, object_name: str) -> np.ndarray:
        """Object frame O in the robot base frame (4x4); ``KeyError`` if not placed here."""
        placement = self.objects[object_name]
        T_W_O = self.T_W_table_top() @ placement.pose.matrix()
        return np.linalg.inv(self.T_W_B()) @ T_W_O


def load_cell(name_or_path: str | Path = "lab") -> CellConfig:
    """Load ``configs/cells/<name>.yaml`` (or a file path) into a ``CellConfig``."""
    return load_model(CellConfig, config_path("cells", name_or_path))
