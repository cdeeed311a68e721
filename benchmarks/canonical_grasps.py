"""Does the twin hold plain objects at natural power-grasp poses? (issue 13, docs/twin.md)

Run: .venv/bin/python benchmarks/canonical_grasps.py [--shapes ball65 ball100 bottle box]
     [--campaign-attempts 400] [--hand softhand] [--json out.json]
     [--actuation torque|position [--position-ramp-s S] [--current-limit-mA I]]
     [--support-rolling-friction R] [--support-spinning-friction S] [--first-contact]
     [--rolls DEG [DEG ...]] [--heights FRAC [FRAC ...]] [--pin-object] [--standoff-mm MM]
     [--compliant-wrist N_PER_M,NM_PER_RAD [--wrist-damping-ratio Z] [--wrist-phase2 hold|spring]]
     .venv/bin/python benchmarks/canonical_grasps.py --report out.json[.gz]

Generates the four canonical shapes (planner.canonical) as mesh files in a temporary folder,
runs the grasp trial at every power-grasp pose of each and then the paper campaign's first
stage (its 50 points x 8 rolls, or the first ``--campaign-attempts`` of them; 0 skips it), and
prints per shape: the stable share at the power poses and in the campaign, the closure index
and the contacts per finger at the end of each power-pose trial. It asserts nothing.
``--rolls`` and ``--heights`` replace the issue's power-pose rolls (degrees about the palm
normal, 0: fingers across the axis, thumb up) and heights (fractions of the shape's height) with
the same geometry (``planner.canonical.side_palm_pose``): a map of where the twin holds a shape.
Either one alone keeps the issue's other set (for a sphere: the equator, every 45 degrees).
``--standoff-mm`` moves the power poses' palm along its normal: its origin that far outside the
side (default 5, the issue's and the paper's); the campaign's poses keep their own.

Experiments of issue 13 (docs/twin.md), none of them the model's default:
``--actuation position`` closes the hand as the real firmware does in position mode: the
firmware's position loop (``softhand_hw.emulator.plant.PositionLoop``, through the twin cell's
``TwinHandPlant``) drives the tendon to the hand's full closure along a ramp of
``--position-ramp-s`` (default: the closing profile's length) under the board's current limit,
so the tendon keeps pulling while fingers are blocked (the loop's gains without its damping
term, which chatters on the twin: see ``PositionActuation``); ``torque`` is the trial's closing
profile. ``--support-rolling-friction`` / ``--support-spinning-friction`` set the support's
PyBullet rolling/spinning friction (Bullet combines them with the object's lateral friction:
the support-object value is the given one times the object's friction), a property of the
trial setup, not of the hand.

The --json file holds one object per shape: ``name``, ``mass_kg``, ``power`` (a list of
``label``, ``height_fraction``, ``roll_deg`` (the pose's height fraction and roll in degrees,
as given), ``standoff_mm`` (the palm origin's distance outside the side, mm), ``verdict``,
``reason``, ``closure_index_pct``, ``contacts`` (finger -> contact points), ``cpu_s``),
``power_stable``, ``power_attempts``, ``campaign_stable``,
``campaign_feasible``, ``campaign_attempts`` and ``cpu_s`` (CPU seconds for the shape). With
``--actuation position`` each power row also has ``eta_end_Nm`` and ``eta_max_Nm`` (the synergy
torque at the end and its peak, N m). Every shape also has ``campaign`` (one row per
first-stage attempt, in the campaign's order: ``attempt``, ``point`` (pool index), ``roll``
(index of the roll at that point), ``verdict``, ``reason``, ``closure_index_pct``,
``contacts``, ``palm_normal`` (palm +z in the object frame, unit; +z up) and ``palm_origin_m``).
With ``--first-contact`` every power row has ``first_contact``: null if no hand link other than
the palm ever pushed on the object, else ``time_s`` (the first record, every 10 ms, with a
finger contact of positive normal force) and ``links`` (per touching finger link: ``link``,
``point_mm`` and ``push`` (the unit direction the link pushes the object, the contact normal)
in the palm frame P, ``normal_force_N``, ``elevation_deg`` (the push's angle out of the palm
plane, positive into the palm) and ``mu_needed`` (tan of the angle between the push and the
palm's inward normal: the friction a hold between that contact and the palm would need; null
when the push does not point into the palm)). ``--report F`` prints the summary of such a file
(plain or gzipped) without simulating.

``--pin-object`` (a diagnostic, docs/twin.md "Tenth pass") holds the object at its start pose
through phase 1 with a fixed joint to the world (``PIN_MAX_FORCE_N``), so the fingers close around
a still object, and removes the joint together with the support at the start of phase 2
(``TrialRunner._release``); the verdict is then judged as usual. Each power row then has
``release``: what the pinned grasp was just before the release, in the object frame O (the world
frame; +z up, gravity along -z): ``closure_index_pct``, ``drift_mm`` (how far the object's centre
of mass moved from its start while pinned), ``pin_force_N`` (magnitude of the pin's reaction force)
and ``pin_force_xyz_N`` (that force on the object, [x, y, z]), ``hand_force_N`` (the hand's
resultant force on the object, [x, y, z]), ``support_force_N`` (the support's, [x, y, z]),
``weight_N``, ``com_mm`` (the centre of mass, the moments' origin), ``links`` (per touching hand
link: ``link``, ``normal_force_N`` summed over its points, ``points``), ``points`` (every
hand-object contact point: ``link``, ``point_mm``, ``push`` (unit, the direction the link pushes
the object), ``normal_force_N``, ``friction_N`` (its friction force on the object, [x, y, z]),
``mu`` (the effective friction: the link's times the object's), ``distance_mm``) and
``force_closure`` with ``pressed`` (the points with a positive normal force) and ``touching`` (all
points), each ``n_points``, ``wrench`` (whether forces inside the friction cones at ``mu`` can
balance the weight, force and moment about the centre of mass: a linear programme over an inscribed
8-edge pyramid, no bound on the forces), ``force_only`` (the same for the force alone),
``at_recorded_normals`` (the wrench with each point's normal force fixed at its recorded value,
only the friction free) and ``mu_min`` (the least friction, the same at every point, at which
``wrench`` holds; null if not even at 10). Without the option nothing of this runs and the trial is
the campaign's, bit for bit.

``--compliant-wrist N_PER_M,NM_PER_RAD`` (docs/twin.md "Thirteenth pass") loads the hand with a
free base: in phase 1 an isotropic spring-damper of those linear and rotational stiffnesses
(N/m at the palm origin, N m/rad) holds the palm at its start pose, with ``--wrist-damping-ratio``
(default 0.7) of the critical damping for the hand's mass and the palm link's inertia, and the
open hand's weight is compensated (``CompliantWrist``); in phase 2 ``--wrist-phase2 hold`` (the
default) fixes the palm where phase 1 left it, ``spring`` keeps the spring. Stiffnesses the
explicit spring cannot hold steady at the trial's step exit 2. Every power row then has
``wrist``: ``stiffness_N_per_m``, ``stiffness_Nm_per_rad``, ``damping_ratio``,
``damping_Ns_per_m``, ``damping_Nms_per_rad``, ``hand_mass_kg``, ``phase2``, and ``phase1_end``
(at the release; null if the pose was infeasible) and ``end`` (at the end of the trial), each
with ``shift_mm`` (the palm origin's distance from its start, mm), ``shift_P_mm`` (that shift
in the start palm frame P, [x, y, z] mm: +z out of the palm towards the object, +y towards the
fingers) and ``turn_deg`` (the palm's rotation from its start, degrees); ``phase1_end`` also
has ``max_shift_mm`` and ``max_turn_deg``, the largest over phase 1. Every power row also has
``release`` as with ``--pin-object``; for a free object its points are in the world frame (the
object frame at the start; the object where phase 1 left it), ``drift_mm`` is how far the free
object moved in phase 1, and ``pin_force_N`` and ``pin_force_xyz_N`` are null. With the wrist,
``--first-contact``'s palm frame is the start pose's.
"""

from __future__ import annotations

import argparse
import gzip
import json
import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linprog

import sim_twin  # noqa: F401  (quiet PyBullet import)

import pybullet as p  # isort: skip  (after sim_twin, which imports it without its banner)
from descriptions.objects import load_object
from planner.campaign_config import load_campaign
from planner.canonical import (
    CANONICAL_SHAPES,
    STANDOFF_M,
    CanonicalShape,
    PowerPose,
    contacts_per_finger,
    power_poses,
    side_palm_pose,
)
from planner.poses import campaign_points, point_poses
from sim_twin.cell.hand_plant import TwinHandPlant
from sim_twin.hand import SoftHandTwin
from sim_twin.hand_config import HandConfig, load_hand
from sim_twin.outcome import Verdict
from sim_twin.trial import TrialFrame, TrialObjectLike, TrialRunner
from sim_twin.trial_settings import TrialSettings
from sim_twin.world import GRAVITY_MPS2, close_world, contact_points, force_on_a, new_world
from softhand_hw.emulator.plant import MotorCommand, PositionLoop
from softhand_hw.protocol import ControlMode

WRIST_DAMPING_RATIO = 0.7  # KUKA LWR's normalised damping, the SoMa recipes' value (docs/twin.md)
WRIST_PHASE2 = ("hold", "spring")
WRIST_HOLD_MAX_FORCE_N = 1.0e5  # phase 2 "hold": the arm keeps the palm where phase 1 left it
# The spring is explicit (a force each step), so at the trial's 2 ms step it is stable only
# below some omega * dt on the palm link (3.9e-4 kg m^2 about its origin, default hand). Measured
# (docs/twin.md "Thirteenth pass"): 50 N m/rad (0.72) steady; 80 (0.91) steady on the hand alone
# but, pinned ball65 at h0.50/roll 0, its turn grows from 0.03 to 7 degrees within 50 ms of the
# closure's start before it decays; 300 diverges.
WRIST_MAX_OMEGA_DT = 0.75


@dataclass(frozen=True)
class WristSpring:
    """The arm's impedance seen at the palm in phase 1 (``--compliant-wrist``), isotropic.

    ``phase2``: "hold" fixes the palm where phase 1 left it (the arm holds its pose), "spring"
    keeps the spring about the start pose. ``weight_compensation``: the arm carries the hand's
    weight (its load data), as a real impedance controller does.
    """

    stiffness_N_per_m: float
    stiffness_Nm_per_rad: float
    damping_ratio: float = WRIST_DAMPING_RATIO
    phase2: str = "hold"
    weight_compensation: bool = True


@dataclass(frozen=True)
class Experiment:
    """How the trial departs from the campaign's: actuation and the support's friction."""

    actuation: str = "torque"  # or "position"
    position_ramp_s: float | None = None  # None: the closing profile's length
    current_limit_mA: float = 1500.0
    support_rolling_friction: float | None = None
    support_spinning_friction: float | None = None
    pin_object: bool = False  # hold the object still in phase 1, release it with the support
    compliant_wrist: WristSpring | None = None  # None: the palm fixed, the trial's own


class PositionActuation:
    """The firmware's position mode on one trial's hand: the target ramps to full closure.

    Replaces the twin's ``apply_synergy`` so that every physics step takes ``eta`` from the
    position loop (current-limited) instead of the closing profile; the step count gives time.
    """

    def __init__(
        self, twin: SoftHandTwin, hand: HandConfig, experiment: Experiment, dt_s: float
    ) -> None:
        self.twin = twin
        # The firmware's loop gains without its damping term: that term acts on the motor's
        # speed, and the twin has no motor inertia between it and the fingers, so on the
        # hand's own speed it chatters (eta on and off every 2 ms step). The joints' damping
        # stays.
        self.plant = TwinHandPlant(hand, position_loop=PositionLoop(kd_mA_s_per_tick=0.0))
        self.plant.dt_s = dt_s  # the loop integrates over the trial's step
        ramp_s = experiment.position_ramp_s
        self.ramp_s = hand.closing_profile.time_s[-1] if ramp_s is None else ramp_s
        self.limit_mA = experiment.current_limit_mA
        self.dt_s = self.plant.dt_s
        self.steps = 0
        self.eta_Nm = 0.0
        self.eta_max_Nm = 0.0
        self._apply = twin.apply_synergy
        twin.apply_synergy = self.apply  # type: ignore[method-assign]

    def apply(self, eta_Nm: float, state: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """This step's torque from the position loop; the profile's ``eta_Nm`` is unused."""
        del eta_Nm
        q_half, dq_half = self.twin.half_state() if state is None else state
        M = self.twin.half_to_hand
        self.steps += 1
        fraction = min(1.0, self.steps * self.dt_s / self.ramp_s) if self.ramp_s > 0 else 1.0
        command = MotorCommand(
            active=True,
            mode=ControlMode.POSITION,
            position_ticks=fraction * self.plant.full_closure_ticks,
            current_limit_mA=self.limit_mA,
        )
        self.plant.step(command)
        self.eta_Nm = self.plant.advance(M @ q_half, M @ dq_half)
        self.eta_max_Nm = max(self.eta_max_Nm, self.eta_Nm)
        self._apply(self.eta_Nm, (q_half, dq_half))


class CompliantWrist:
    """The palm held at its start pose by a spring-damper, the hand's weight compensated.

    Why: the SoMa recipes switch the KUKA arm carrying the SoftHand to joint impedance before
    closing it (docs/twin.md, "Thirteenth pass"), so the palm can give way to the fingers'
    reaction while they close; the trial's palm is rigid. It wraps the twin's
    ``apply_synergy``, which the trial calls before every physics step, so the spring pushes
    every step without a hook in the trial's loop. Both act on the hand's base (the palm
    link): the spring's force at the palm origin with its torque, and the compensation, the
    open hand's weight upwards at its centre of mass fixed in the palm (what an arm's load data
    compensates). Damping: ``damping_ratio`` of the critical value for the hand's mass and for
    the palm link's inertia about the palm origin (the mean of its principal values there; the
    fingers hang on sprung joints and add little to what the spring turns at first).
    """

    def __init__(self, client: int, twin: SoftHandTwin, spring: WristSpring, dt_s: float) -> None:
        self.client = client
        self.body = body = twin.body
        self.spring = spring
        com_pos, com_quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
        info = p.getDynamicsInfo(body, -1, physicsClientId=client)
        # The palm frame's origin in the base's inertial frame, whose pose PyBullet reports.
        self._origin_in_com = tuple(p.invertTransform(info[3], info[4])[0])
        R0 = np.array(p.getMatrixFromQuaternion(com_quat)).reshape(3, 3)
        origin = np.array(com_pos) + R0 @ np.array(self._origin_in_com)
        self.R0 = R0  # the start palm frame's orientation (the inertial frame's: the same axes)
        self._origin0 = tuple(float(v) for v in origin)
        self._quat0_conj = (-com_quat[0], -com_quat[1], -com_quat[2], com_quat[3])
        masses, centres, palm_inertia = [], [], np.zeros((3, 3))
        for link in range(-1, p.getNumJoints(body, physicsClientId=client)):
            dyn = p.getDynamicsInfo(body, link, physicsClientId=client)
            if link == -1:
                pos, quat = com_pos, com_quat
            else:
                pos, quat = p.getLinkState(body, link, physicsClientId=client)[:2]
            R = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
            d = np.array(pos) - origin
            about_origin = R @ np.diag(dyn[2]) @ R.T + dyn[0] * (d @ d * np.eye(3) - np.outer(d, d))
            if link == -1:
                palm_inertia = about_origin
            masses.append(dyn[0])
            centres.append(pos)
        self.mass_kg = float(sum(masses))
        com = np.average(np.array(centres), axis=0, weights=masses)
        self.inertia_kg_m2 = float(np.trace(palm_inertia) / 3.0)
        # The compensation's point in the base's inertial frame, and its upward force.
        self._lift_at = tuple(float(v) for v in R0.T @ (com - np.array(com_pos)))
        self._lift_N = self.mass_kg * GRAVITY_MPS2 if spring.weight_compensation else 0.0
        zeta = spring.damping_ratio
        for stiffness, inertia, unit in (
            (spring.stiffness_N_per_m, self.mass_kg, "N/m"),
            (spring.stiffness_Nm_per_rad, self.inertia_kg_m2, "N m/rad"),
        ):
            if math.sqrt(stiffness / inertia) * dt_s > WRIST_MAX_OMEGA_DT:
                raise ValueError(
                    f"wrist stiffness {stiffness:g} {unit} is unstable at the {dt_s:g} s step "
                    f"(at most {WRIST_MAX_OMEGA_DT**2 * inertia / dt_s**2:.0f} {unit} here)"
                )
        self.damping_Ns_per_m = 2.0 * zeta * math.sqrt(spring.stiffness_N_per_m * self.mass_kg)
        self.damping_Nms_per_rad = (
            2.0 * zeta * math.sqrt(spring.stiffness_Nm_per_rad * self.inertia_kg_m2)
        )
        self.active = True
        self._max_shift_m2 = 0.0  # over phase 1, squared
        self._max_turn_rad = 0.0
        self.phase1_end: dict[str, Any] | None = None
        self._apply = twin.apply_synergy
        twin.apply_synergy = self.apply  # type: ignore[method-assign]

    def apply(self, eta_Nm: float, state: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """The wrist's push for this step, then the synergy's torques."""
        if self.active:
            self.push()
        self._apply(eta_Nm, state)

    def palm(self) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...], tuple]:
        """The base's centre of mass and the palm origin (world, m), the rotation vector since
        the start (world, rad) and the base's orientation matrix (row-major), now."""
        com, q = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        R = p.getMatrixFromQuaternion(q)
        ox, oy, oz = self._origin_in_com
        origin = (
            com[0] + R[0] * ox + R[1] * oy + R[2] * oz,
            com[1] + R[3] * ox + R[4] * oy + R[5] * oz,
            com[2] + R[6] * ox + R[7] * oy + R[8] * oz,
        )
        # q times the start's conjugate: the rotation since the start, in the world frame.
        ax, ay, az, aw = q
        bx, by, bz, bw = self._quat0_conj
        ex = aw * bx + bw * ax + ay * bz - az * by
        ey = aw * by + bw * ay + az * bx - ax * bz
        ez = aw * bz + bw * az + ax * by - ay * bx
        ew = aw * bw - ax * bx - ay * by - az * bz
        if ew < 0.0:
            ex, ey, ez, ew = -ex, -ey, -ez, -ew
        sine = math.sqrt(ex * ex + ey * ey + ez * ez)
        scale = 2.0 * math.atan2(sine, ew) / sine if sine > 1e-12 else 2.0
        return com, origin, (ex * scale, ey * scale, ez * scale), R

    def push(self) -> None:
        """This step's spring-damper force at the palm origin, its torque, and the lift."""
        client, body, spring = self.client, self.body, self.spring
        com, (px, py, pz), (tx, ty, tz), R = self.palm()
        (vx, vy, vz), (wx, wy, wz) = p.getBaseVelocity(body, physicsClientId=client)
        x0, y0, z0 = self._origin0
        dx, dy, dz = px - x0, py - y0, pz - z0
        rx, ry, rz = px - com[0], py - com[1], pz - com[2]  # centre of mass to origin
        ux, uy, uz = vx + wy * rz - wz * ry, vy + wz * rx - wx * rz, vz + wx * ry - wy * rx
        k, c = spring.stiffness_N_per_m, self.damping_Ns_per_m
        kr, cr = spring.stiffness_Nm_per_rad, self.damping_Nms_per_rad
        lift = self._lift_N
        # The lift acts at the open hand's centre of mass; moved to the origin it adds s x F,
        # s from the origin to that point (F vertical: (s_y F, -s_x F, 0)).
        lx, ly, lz = self._lift_at
        sx = com[0] + R[0] * lx + R[1] * ly + R[2] * lz - px
        sy = com[1] + R[3] * lx + R[4] * ly + R[5] * lz - py
        p.applyExternalForce(
            body,
            -1,
            (-k * dx - c * ux, -k * dy - c * uy, -k * dz - c * uz + lift),
            (px, py, pz),
            p.WORLD_FRAME,
            physicsClientId=client,
        )
        p.applyExternalTorque(
            body,
            -1,
            (-kr * tx - cr * wx + sy * lift, -kr * ty - cr * wy - sx * lift, -kr * tz - cr * wz),
            p.WORLD_FRAME,
            physicsClientId=client,
        )
        shift = dx * dx + dy * dy + dz * dz
        if shift > self._max_shift_m2:
            self._max_shift_m2 = shift
        turn = math.sqrt(tx * tx + ty * ty + tz * tz)
        if turn > self._max_turn_rad:
            self._max_turn_rad = turn

    def displacement(self) -> dict[str, Any]:
        """Where the palm is now against its start: origin shift (mm; also in the start palm
        frame P) and rotation (degrees)."""
        _, origin, turn, _ = self.palm()
        d = np.array(origin) - np.array(self._origin0)
        return {
            "shift_mm": round(1000.0 * float(np.linalg.norm(d)), 3),
            "shift_P_mm": [round(1000.0 * float(v), 3) for v in self.R0.T @ d],
            "turn_deg": round(math.degrees(float(np.linalg.norm(turn))), 3),
        }

    def end_phase1(self) -> None:
        """At the release: record phase 1; with ``phase2`` "hold" the palm is fixed where it is."""
        self.phase1_end = self.displacement()
        self.phase1_end["max_shift_mm"] = round(1000.0 * math.sqrt(self._max_shift_m2), 3)
        self.phase1_end["max_turn_deg"] = round(math.degrees(self._max_turn_rad), 3)
        if self.spring.phase2 != "hold":
            return
        self.active = False
        fix_in_place(self.client, self.body, WRIST_HOLD_MAX_FORCE_N)

    def record(self) -> dict[str, Any]:
        """The --json ``wrist`` entry of a power row (keys in the module's docstring)."""
        return {
            "stiffness_N_per_m": self.spring.stiffness_N_per_m,
            "stiffness_Nm_per_rad": self.spring.stiffness_Nm_per_rad,
            "damping_ratio": self.spring.damping_ratio,
            "damping_Ns_per_m": round(self.damping_Ns_per_m, 4),
            "damping_Nms_per_rad": round(self.damping_Nms_per_rad, 6),
            "hand_mass_kg": round(self.mass_kg, 4),
            "phase2": self.spring.phase2,
            "phase1_end": self.phase1_end,
            "end": self.displacement(),
        }


class ExperimentRunner(TrialRunner):
    """The campaign's trial with an ``Experiment``'s actuation and support friction."""

    def __init__(
        self,
        hand: HandConfig,
        obj: TrialObjectLike,
        settings: TrialSettings,
        experiment: Experiment,
    ) -> None:
        super().__init__(hand, obj, settings)
        self.experiment = experiment
        self.actuation: PositionActuation | None = None
        # Set by run_first_contact: the palm pose of the attempt and its first finger contact.
        self._first_T_O_P: np.ndarray | None = None
        self.first_contact: dict[str, Any] | None = None
        # With ``pin_object``: the pin of this attempt, its start pose and what the release saw.
        self._pin: int | None = None
        self._pin_start_m: np.ndarray | None = None
        self.release: dict[str, Any] | None = None
        # With ``compliant_wrist``: the palm is free and held by the wrist's spring.
        self.hand_fixed = experiment.compliant_wrist is None
        self.wrist: CompliantWrist | None = None
        self._object_start_m: np.ndarray | None = None

    def _add_support(self, client: int) -> int:
        body = super()._add_support(client)
        e = self.experiment
        extra = {}
        if e.support_rolling_friction is not None:
            extra["rollingFriction"] = e.support_rolling_friction
        if e.support_spinning_friction is not None:
            extra["spinningFriction"] = e.support_spinning_friction
        if extra:
            p.changeDynamics(body, -1, physicsClientId=client, **extra)
        return body

    def build_scene(self, T_O_P: np.ndarray) -> tuple[int, SoftHandTwin, int, int]:
        client, twin, obj, support = super().build_scene(T_O_P)
        self.actuation = None
        self._pin = None
        self.release = None
        self.wrist = None
        if self.experiment.pin_object:
            self._pin, self._pin_start_m = pin_body(client, obj)
        if self.experiment.compliant_wrist is not None:
            self.wrist = CompliantWrist(
                client, twin, self.experiment.compliant_wrist, self.settings.timing.time_step_s
            )
            start = p.getBasePositionAndOrientation(obj, physicsClientId=client)[0]
            self._object_start_m = np.array(start)
        if self.experiment.actuation == "position":
            self.actuation = PositionActuation(
                twin, self.hand, self.experiment, self.settings.timing.time_step_s
            )
        return client, twin, obj, support

    def _release(self, client: int, twin: SoftHandTwin, obj: int, support: int) -> None:
        """With ``pin_object``: record the pinned grasp, then free the object with the support.
        With ``compliant_wrist``: record the grasp (free or pinned) and the palm's travel, and
        hold the palm there if the wrist's ``phase2`` says so."""
        if self._pin is not None:
            self.release = release_record(client, twin, obj, self._pin, self._pin_start_m)
            p.removeConstraint(self._pin, physicsClientId=client)
            self._pin = None
        elif self.wrist is not None:
            self.release = release_record(client, twin, obj, None, self._object_start_m)
        if self.wrist is not None:
            self.wrist.end_phase1()
        super()._release(client, twin, obj, support)

    def _frame(
        self, client: int, twin: SoftHandTwin, obj: int, t: float, support_present: bool
    ) -> TrialFrame:
        frame = super()._frame(client, twin, obj, t, support_present)
        if self._first_T_O_P is not None and self.first_contact is None:
            self.first_contact = first_finger_contact(client, twin, obj, t, self._first_T_O_P)
        return frame

    def run_first_contact(self, T_O_P: np.ndarray) -> tuple[Any, dict[str, Any] | None]:
        """``run`` that also finds the first finger contact (records every 10 ms, reads only)."""
        self._first_T_O_P = np.asarray(T_O_P, dtype=float)
        self.first_contact = None
        try:
            out = self.run(T_O_P, record=lambda _frame: None, record_every_s=0.01)
        finally:
            self._first_T_O_P = None
        return out, self.first_contact


PIN_MAX_FORCE_N = 1.0e5  # far above any force of the hand (its contacts reach tens of N)
PYRAMID_EDGES = 8  # friction-cone edges of the force-closure check (inscribed pyramid)
MU_SEARCH_MAX = 10.0  # the mu_min search stops here, the bound a hand file's friction has


def fix_in_place(client: int, body: int, max_force_N: float) -> tuple[int, np.ndarray]:
    """A fixed joint from the body's base to the world at its present pose (the constraint's
    id), and that position (world, m)."""
    pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
    joint = p.createConstraint(
        body,
        -1,
        -1,
        -1,
        p.JOINT_FIXED,
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        list(pos),
        childFrameOrientation=list(quat),
        physicsClientId=client,
    )
    p.changeConstraint(joint, maxForce=max_force_N, physicsClientId=client)
    return joint, np.array(pos)


def pin_body(client: int, obj: int) -> tuple[int, np.ndarray]:
    """The object pinned where it is (``fix_in_place``).

    Why: with the object held still the fingers close fully around it, so phase 2 tests the
    closed hand's grasp and not what became of a free object during the closure.
    """
    return fix_in_place(client, obj, PIN_MAX_FORCE_N)


def release_record(
    client: int, twin: SoftHandTwin, obj: int, pin: int | None, start_m: np.ndarray | None
) -> dict[str, Any]:
    """The pinned grasp at the end of phase 1: contacts, closure index, and whether any forces
    within the contacts' friction cones could balance the object's weight (``force_closure``).

    The world frame is the object frame at the start, and the object is pinned there, so
    positions and directions are in the object frame O (+z up, gravity along -z). Without a
    pin (``pin`` None: a free object, ``--compliant-wrist``) they are in the world frame, the
    object where phase 1 left it, and the pin's entries are null.
    """
    com_m = np.array(p.getBasePositionAndOrientation(obj, physicsClientId=client)[0])
    mass_kg = p.getDynamicsInfo(obj, -1, physicsClientId=client)[0]
    object_mu = p.getDynamicsInfo(obj, -1, physicsClientId=client)[1]
    link_mu: dict[int, float] = {}
    points = []
    hand_force_N = np.zeros(3)
    for c in contact_points(client, twin.body, obj):
        if c.link_a not in link_mu:  # Bullet multiplies the two bodies' lateral friction
            hand_mu = p.getDynamicsInfo(twin.body, c.link_a, physicsClientId=client)[1]
            link_mu[c.link_a] = float(hand_mu * object_mu)
        push = -np.array(c.normal_on_b)  # the normal on the object points to the hand
        # the force on the object; the pin's reaction balances their sum
        # (tests/sim_twin/test_pin_object.py)
        on_object_N = -force_on_a(c)
        friction_N = on_object_N - c.normal_force_N * push
        hand_force_N += on_object_N
        points.append(
            {
                "link": twin.link_names.get(c.link_a, str(c.link_a)),
                "point_mm": [round(1000.0 * float(v), 2) for v in c.position_on_b_m],
                "push": [round(float(v), 4) for v in push],
                "normal_force_N": round(float(c.normal_force_N), 4),
                "friction_N": [round(float(v), 4) for v in friction_N],
                "mu": round(link_mu[c.link_a], 4),
                "distance_mm": round(1000.0 * float(c.distance_m), 3),
            }
        )
    links: dict[str, list[float]] = {}
    for point in points:
        tally = links.setdefault(point["link"], [0.0, 0.0])
        tally[0] += point["normal_force_N"]
        tally[1] += 1
    weight_N = np.array([0.0, 0.0, -mass_kg * GRAVITY_MPS2])
    pressed = [q for q in points if q["normal_force_N"] > 0.0]
    pin_force = None if pin is None else p.getConstraintState(pin, physicsClientId=client)
    support_N = np.zeros(3)
    for index in range(p.getNumBodies(physicsClientId=client)):
        body = p.getBodyUniqueId(index, physicsClientId=client)
        if body in (obj, twin.body):
            continue
        for c in contact_points(client, body, obj):
            support_N -= force_on_a(c)
    drift_m = 0.0 if start_m is None else float(np.linalg.norm(com_m - start_m))
    return {
        "closure_index_pct": twin.closure_index(twin.joint_angles()),
        "drift_mm": round(1000.0 * drift_m, 4),
        "pin_force_N": None
        if pin_force is None
        else round(float(np.linalg.norm(pin_force[:3])), 3),
        "pin_force_xyz_N": None
        if pin_force is None
        else [round(float(v), 3) for v in pin_force[:3]],
        "hand_force_N": [round(float(v), 3) for v in hand_force_N],
        "support_force_N": [round(float(v), 3) for v in support_N],
        "weight_N": round(float(-weight_N[2]), 4),
        "com_mm": [round(1000.0 * float(v), 3) for v in com_m],
        "links": [
            {"link": name, "normal_force_N": round(force, 3), "points": int(n)}
            for name, (force, n) in sorted(links.items())
        ],
        "points": points,
        "force_closure": {
            "pressed": force_closure_summary(pressed, com_m, weight_N),
            "touching": force_closure_summary(points, com_m, weight_N),
        },
    }


def _cone_edges(pushes: np.ndarray, mus: np.ndarray, edges: int) -> np.ndarray:
    """(n, edges, 3): the edges of the pyramid inscribed in each point's friction cone about its
    push. Whole arrays at once (the reachable unions have a thousand points and the ``mu_min``
    searches rebuild them a few dozen times); each norm is the vector's own ``np.linalg.norm``,
    so the edges are bit for bit those of one point at a time."""
    pushes = np.asarray(pushes, float).reshape(-1, 3)
    n = pushes / np.array([np.linalg.norm(v) for v in pushes]).reshape(-1, 1)
    helper = np.where((np.abs(n[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    t1 = np.cross(n, helper)
    t1 /= np.array([np.linalg.norm(v) for v in t1]).reshape(-1, 1)
    t2 = np.cross(n, t1)
    angles = 2.0 * np.pi * np.arange(edges) / edges
    mu = np.asarray(mus, float).reshape(-1, 1, 1)
    return n[:, None, :] + mu * (
        np.cos(angles)[None, :, None] * t1[:, None, :]
        + np.sin(angles)[None, :, None] * t2[:, None, :]
    )


def wrench_matrix(
    points_m: np.ndarray,
    pushes: np.ndarray,
    mus: np.ndarray,
    com_m: np.ndarray,
    weight_N: np.ndarray,
    torque: bool = True,
    edges: int = PYRAMID_EDGES,
) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) of the weight balance: one column per friction-cone edge of every point (its
    force and, with ``torque``, its moment about ``com_m``), and the wrench the contacts must
    give, the weight's opposite; non-negative edge weights x with A x = b hold the object.

    Why its own function: the force-closure check here and other benchmarks of the same
    contacts (benchmarks/reachable_contacts.py) build the very same programme.
    """
    if len(pushes) != len(mus):
        raise ValueError(f"{len(pushes)} pushes but {len(mus)} frictions")
    columns = _cone_edges(pushes, mus, edges).reshape(-1, 3)  # point by point, edge by edge
    if torque:  # moments in N x (m / 0.05 m), on the forces' scale
        arms = np.repeat(np.asarray(points_m, float).reshape(-1, 3) - com_m, edges, axis=0)
        columns = np.hstack([columns, np.cross(arms, columns) / 0.05])
    b = np.array(list(-np.asarray(weight_N, float)) + ([0.0] * 3 if torque else []))
    return columns.T, b


def weight_balance_feasible(
    points_m: np.ndarray,
    pushes: np.ndarray,
    mus: np.ndarray,
    com_m: np.ndarray,
    weight_N: np.ndarray,
    torque: bool = True,
    normal_forces_N: np.ndarray | None = None,
    edges: int = PYRAMID_EDGES,
) -> bool:
    """Whether contact forces inside the friction cones (a pyramid of ``edges``) can balance
    the weight: the sum of forces cancels ``weight_N`` and, with ``torque``, their moment
    about the centre of mass ``com_m`` is zero. Points (n, 3) in metres, pushes unit (n, 3)
    into the object.

    Why: it tells a contact set that cannot hold the object whatever the hand squeezes
    (geometry) from one that could with the right forces. With ``normal_forces_N`` the normal
    forces are fixed at those values and only the friction is free (the squeeze as recorded).
    No bound on the forces otherwise: any squeeze counts.
    """
    n = len(points_m)
    if n == 0:
        return False
    A_eq, b_eq = wrench_matrix(points_m, pushes, mus, com_m, weight_N, torque, edges)
    if normal_forces_N is not None:  # every point's edge weights sum to its normal force
        A_eq = np.vstack([A_eq, np.kron(np.eye(n), np.ones(edges))])
        b_eq = np.concatenate([b_eq, np.asarray(normal_forces_N, float)])
    result = linprog(
        np.zeros(A_eq.shape[1]), A_eq=A_eq, b_eq=b_eq, bounds=(0, None), method="highs"
    )
    return bool(result.status == 0)


def minimum_mu(
    points_m: np.ndarray,
    pushes: np.ndarray,
    com_m: np.ndarray,
    weight_N: np.ndarray,
    searched: np.ndarray | None = None,
    fixed_mus: np.ndarray | None = None,
) -> float | None:
    """The least friction coefficient, the same at every point, at which the contact set can
    balance the weight (force and moment); None if not even at ``MU_SEARCH_MAX``.

    With ``searched`` (one bool per point) only those points' coefficient is searched, the same
    at each of them, and every other point keeps its ``fixed_mus`` entry: the least friction of
    one group of links (the padded fingertips) with the rest at a given value. Feasibility still
    grows with the searched coefficient, since only those cones widen.
    """
    vary = np.ones(len(points_m), bool) if searched is None else np.asarray(searched, bool)
    rest = np.zeros(len(points_m)) if fixed_mus is None else np.asarray(fixed_mus, float)

    def feasible(mu: float) -> bool:
        mus = np.where(vary, mu, rest)
        return weight_balance_feasible(points_m, pushes, mus, com_m, weight_N)

    if not feasible(MU_SEARCH_MAX):
        return None
    if feasible(0.0):
        return 0.0
    low, high = 0.0, MU_SEARCH_MAX
    while high - low > 1e-3:  # feasibility grows with mu: the cones only widen
        mid = 0.5 * (low + high)
        low, high = (low, mid) if feasible(mid) else (mid, high)
    return round(high, 3)


def force_closure_summary(
    points: list[dict[str, Any]], com_m: np.ndarray, weight_N: np.ndarray
) -> dict[str, Any]:
    """``weight_balance_feasible`` and ``minimum_mu`` for recorded contact points."""
    if not points:
        return {
            "n_points": 0,
            "wrench": False,
            "force_only": False,
            "at_recorded_normals": False,
            "mu_min": None,
        }
    at = np.array([q["point_mm"] for q in points]) / 1000.0
    pushes = np.array([q["push"] for q in points], dtype=float)
    pushes /= np.linalg.norm(pushes, axis=1, keepdims=True)
    mus = np.array([q["mu"] for q in points], dtype=float)
    normals = np.array([q["normal_force_N"] for q in points], dtype=float)
    return {
        "n_points": len(points),
        "wrench": weight_balance_feasible(at, pushes, mus, com_m, weight_N),
        "force_only": weight_balance_feasible(at, pushes, mus, com_m, weight_N, torque=False),
        "at_recorded_normals": weight_balance_feasible(
            at, pushes, mus, com_m, weight_N, normal_forces_N=normals
        ),
        "mu_min": minimum_mu(at, pushes, com_m, weight_N),
    }


def elevation_deg(z: float) -> float:
    """Angle (degrees) of a unit vector out of the plane whose normal gives its ``z``."""
    return math.degrees(math.asin(max(-1.0, min(1.0, z))))


def first_finger_contact(
    client: int, twin: SoftHandTwin, obj: int, t_s: float, T_O_P: np.ndarray
) -> dict[str, Any] | None:
    """The finger links pushing on the object now, in the palm frame; None if none.

    The world frame is the object frame at the start and the palm is fixed, so ``T_O_P`` maps
    world directions into P. The push of a link is its contact normal (Bullet's normal on the
    object points to the hand, so the push is its opposite), force-weighted over its points.
    """
    R = T_O_P[:3, :3]
    by_link: dict[str, list[Any]] = {}
    for c in contact_points(client, twin.body, obj):
        if c.link_a == -1 or c.normal_force_N <= 0.0:
            continue  # the palm itself, or a point inside the margin without force
        by_link.setdefault(twin.link_names.get(c.link_a, str(c.link_a)), []).append(c)
    if not by_link:
        return None
    links = []
    for link, points in sorted(by_link.items()):
        force_N = sum(c.normal_force_N for c in points)
        push = -sum(c.normal_force_N * np.array(c.normal_on_b) for c in points) / force_N
        push_P = R.T @ (push / np.linalg.norm(push))
        at_P = R.T @ (
            sum(c.normal_force_N * np.array(c.position_on_b_m) for c in points) / force_N
            - T_O_P[:3, 3]
        )
        inward = -float(push_P[2])  # the palm's normal is P +z, out of the palm
        tangential = float(np.hypot(push_P[0], push_P[1]))
        links.append(
            {
                "link": link,
                "point_mm": [round(1000.0 * float(v), 1) for v in at_P],
                "push": [round(float(v), 3) for v in push_P],
                "normal_force_N": round(force_N, 3),
                "elevation_deg": round(elevation_deg(inward), 1),
                "mu_needed": round(tangential / inward, 3) if inward > 1e-9 else None,
            }
        )
    return {"time_s": round(t_s, 3), "links": links}


def selected_poses(
    shape: CanonicalShape,
    rolls_deg: list[float] | None = None,
    height_fractions: list[float] | None = None,
    standoff_m: float = STANDOFF_M,
) -> list[PowerPose]:
    """The issue's power poses, or the same geometry at other rolls and heights (a roll map).

    Why: the issue's +-30 degrees may sit just outside a band the twin holds; ``--rolls`` and
    ``--heights`` replace its sets while ``side_palm_pose`` keeps the geometry. None keeps the
    issue's set (heights 1/3, 1/2, 2/3, the equator for a sphere), in ``power_poses``' order.
    ``standoff_m`` puts the palm origin that far outside the side (the issue's 5 mm by default),
    to see whether the contact set the hand closes to depends on it.
    """
    issue = power_poses(shape)
    if rolls_deg is None and height_fractions is None and standoff_m == STANDOFF_M:
        return issue
    if height_fractions is None:
        height_fractions = list(dict.fromkeys(pose.height_fraction for pose in issue))
    if rolls_deg is None:
        rolls_deg = list(dict.fromkeys(pose.roll_deg for pose in issue))
    return [
        PowerPose(h, r, side_palm_pose(shape, h, r, standoff_m=standoff_m))
        for h in height_fractions
        for r in rolls_deg
    ]


def run_shape(
    shape_name: str,
    hand_name: str,
    campaign_attempts: int,
    experiment: Experiment | None = None,
    first_contact: bool = False,
    rolls_deg: list[float] | None = None,
    height_fractions: list[float] | None = None,
    standoff_m: float = STANDOFF_M,
) -> dict[str, Any]:
    """Power poses (the issue's, or ``selected_poses``') then the campaign's first stage."""
    experiment = experiment or Experiment()
    shape = next(s for s in CANONICAL_SHAPES if s.name == shape_name)
    paper = load_campaign("paper")
    hand = load_hand(hand_name)
    start = time.process_time()
    with tempfile.TemporaryDirectory(prefix="canonical-") as folder:
        obj = load_object(shape.write(Path(folder)), mass_kg=shape.mass_kg, cache=Path(folder))
        rows = []
        with ExperimentRunner(hand, obj, paper.trial_settings, experiment) as runner:
            for pose in selected_poses(shape, rolls_deg, height_fractions, standoff_m):
                t0 = time.process_time()
                first = None
                if first_contact:
                    out, first = runner.run_first_contact(pose.T_O_P)
                else:
                    out = runner.run(pose.T_O_P)
                row: dict[str, Any] = {
                    "label": pose.label,
                    "height_fraction": pose.height_fraction,
                    "roll_deg": pose.roll_deg,
                    "standoff_mm": standoff_m * 1000.0,
                    "verdict": out.verdict.value,
                    "reason": out.reason,
                    "closure_index_pct": out.closure_index_pct,
                    "contacts": contacts_per_finger([c.link for c in out.contacts]),
                    "cpu_s": time.process_time() - t0,
                }
                if first_contact:
                    row["first_contact"] = first
                if experiment.pin_object or experiment.compliant_wrist is not None:
                    row["release"] = runner.release
                if runner.wrist is not None:
                    row["wrist"] = runner.wrist.record()
                if runner.actuation is not None:
                    row["eta_end_Nm"] = runner.actuation.eta_Nm
                    row["eta_max_Nm"] = runner.actuation.eta_max_Nm
                rows.append(row)
            stable = feasible = tried = 0
            campaign = []
            if campaign_attempts > 0:
                points = campaign_points(obj.mesh, paper)
                for index in points.stage1:
                    for roll, pose in enumerate(point_poses(points, index, paper)):
                        if tried >= campaign_attempts:
                            break
                        out = runner.run(pose)
                        campaign.append(
                            {
                                "attempt": tried,
                                "point": int(index),
                                "roll": roll,
                                "verdict": out.verdict.value,
                                "reason": out.reason,
                                "closure_index_pct": out.closure_index_pct,
                                "contacts": contacts_per_finger([c.link for c in out.contacts]),
                                "palm_normal": [round(float(v), 4) for v in pose[:3, 2]],
                                "palm_origin_m": [round(float(v), 5) for v in pose[:3, 3]],
                            }
                        )
                        tried += 1
                        feasible += out.verdict is not Verdict.INFEASIBLE
                        stable += out.verdict is Verdict.STABLE
    return {
        "name": shape.name,
        "mass_kg": shape.mass_kg,
        "power": rows,
        "power_stable": sum(r["verdict"] == "stable" for r in rows),
        "power_attempts": len(rows),
        "campaign_stable": stable,
        "campaign_feasible": feasible,
        "campaign_attempts": tried,
        "campaign": campaign,
        "cpu_s": time.process_time() - start,
    }


FINGER_KEYS = ("thumb", "index", "middle", "ring", "little", "palm")


def pose_kind(palm_normal: list[float]) -> str:
    """Where the palm is, from its normal's elevation: facing up (under), down (on top) or level."""
    up_deg = elevation_deg(palm_normal[2])
    if up_deg > 30.0:
        return "palm up"
    if up_deg < -30.0:
        return "palm down"
    return "side"


def _counts(contacts: dict[str, int]) -> str:
    return "/".join(str(contacts[k]) for k in FINGER_KEYS)


def print_shape(result: dict[str, Any]) -> None:
    """One block per shape: every power pose, then the two stable shares."""
    print(f"\n{result['name']} ({result['mass_kg']} kg)")
    print(f"  {'pose':<18}{'verdict':<11}{'CI %':>6}  contacts T/I/M/R/L/palm  reason")
    for r in result["power"]:
        ci = "-" if r["closure_index_pct"] is None else f"{r['closure_index_pct']:.1f}"
        eta = f" (eta end {r['eta_end_Nm']:.3f} N m)" if "eta_end_Nm" in r else ""
        print(
            f"  {r['label']:<18}{r['verdict']:<11}{ci:>6}  {_counts(r['contacts']):<24} "
            f"{r['reason']}{eta}"
        )
    n = result["power_attempts"]
    print(
        f"  power poses: {result['power_stable']}/{n} stable "
        f"({100.0 * result['power_stable'] / n:.0f} %)"
    )
    tried = result["campaign_attempts"]
    if tried:
        print(
            f"  paper campaign, first stage: {result['campaign_stable']}/{tried} stable "
            f"({100.0 * result['campaign_stable'] / tried:.1f} %), "
            f"{result['campaign_feasible']} feasible"
        )
    print(f"  CPU {result['cpu_s']:.0f} s")


def print_report(results: list[dict[str, Any]]) -> None:
    """The summary of a --json file: power poses, first contacts, the campaign's stable grasps."""
    for result in results:
        power = result["power"]
        cis = [r["closure_index_pct"] for r in power if r["closure_index_pct"] is not None]
        ci = f"{min(cis):.1f}-{max(cis):.1f} %" if cis else "-"
        ends = {k: sum(r["contacts"][k] > 0 for r in power) for k in FINGER_KEYS}
        standoffs = sorted({r["standoff_mm"] for r in power if "standoff_mm" in r})
        standoff = f", standoff {'/'.join(f'{v:g}' for v in standoffs)} mm" if standoffs else ""
        print(f"\n{result['name']} ({result['mass_kg']} kg), CPU {result['cpu_s']:.0f} s{standoff}")
        print(
            f"  power poses: {result['power_stable']}/{result['power_attempts']} stable, "
            f"closure index {ci}; poses with a contact at the end per T/I/M/R/L/palm: "
            f"{_counts(ends)}"
        )
        reasons: dict[str, int] = {}
        for r in power:
            key = r["reason"].split(" (")[0] if r["reason"] else "stable"
            reasons[key] = reasons.get(key, 0) + 1
        print(f"  power-pose endings: {reasons}")
        held: dict[str, list[str]] = {}
        for r in power:  # labels are h<height>/roll<deg>: the stable rolls per height
            height, roll = r["label"].split("/roll")
            held.setdefault(height, [])
            if r["verdict"] == "stable":
                held[height].append(roll)
        for height, rolls in held.items():
            print(f"  stable at {height}: rolls {' '.join(rolls) if rolls else 'none'}")
        firsts = [(r["label"], r.get("first_contact")) for r in power if "first_contact" in r]
        if firsts:
            print(
                "  first finger contact: pose, time, link, point and push in P (mm, unit), "
                "elevation, mu needed"
            )
            for label, first in firsts:
                if first is None:
                    print(f"    {label:<16} none")
                    continue
                for link in first["links"]:
                    mu = "none" if link["mu_needed"] is None else f"{link['mu_needed']:.2f}"
                    print(
                        f"    {label:<16} {first['time_s']:.2f} s {link['link']:<14} "
                        f"{link['point_mm']} {link['push']} {link['elevation_deg']:+.1f} deg "
                        f"mu {mu} "
                        f"({link['normal_force_N']:.2f} N)"
                    )
        wrists = [r["wrist"] for r in power if r.get("wrist") and r["wrist"]["phase1_end"]]
        if wrists:
            print_wrists(wrists)
        releases = [(r["label"], r["release"]) for r in power if r.get("release")]
        if releases:
            print_releases(releases)
        rows = result.get("campaign", [])
        if not rows:
            continue
        print(
            f"  campaign: {result['campaign_stable']} stable / {result['campaign_feasible']} "
            f"feasible / {result['campaign_attempts']} attempts"
        )
        by_kind: dict[str, list[int]] = {}
        for r in rows:
            tally = by_kind.setdefault(pose_kind(r["palm_normal"]), [0, 0, 0])
            tally[0] += 1
            tally[1] += r["verdict"] != "infeasible"
            tally[2] += r["verdict"] == "stable"
        for kind, (n, feasible, stable) in sorted(by_kind.items()):
            print(f"    {kind:<10} attempts {n:>3}, feasible {feasible:>3}, stable {stable:>3}")
        print("    stable: attempt, point, roll, palm normal elevation, kind, CI %, T/I/M/R/L/palm")
        for r in rows:
            if r["verdict"] != "stable":
                continue
            print(
                f"    {r['attempt']:>4} {r['point']:>5} {r['roll']:>2} "
                f"{elevation_deg(r['palm_normal'][2]):+6.1f} deg {pose_kind(r['palm_normal']):<10}"
                f"{r['closure_index_pct']:5.1f}  {_counts(r['contacts'])}"
            )


def _mu_text(mu: float | None) -> str:
    return "none" if mu is None else f"{mu:.2f}"


def print_wrists(wrists: list[dict[str, Any]]) -> None:
    """The palm's travel on the compliant wrist (``--compliant-wrist``), over a shape's poses."""
    first = wrists[0]

    def span(key: str, stage: str = "phase1_end") -> str:
        values = [w[stage][key] for w in wrists]
        return f"{min(values):.2f}-{max(values):.2f}"

    print(
        f"  wrist {first['stiffness_N_per_m']:g} N/m, {first['stiffness_Nm_per_rad']:g} N m/rad, "
        f"damping ratio {first['damping_ratio']:g}, phase 2 {first['phase2']}: palm at the end "
        f"of phase 1 shifted {span('shift_mm')} mm (largest in phase 1 {span('max_shift_mm')}), "
        f"turned {span('turn_deg')} deg (largest {span('max_turn_deg')}); at the end "
        f"{span('shift_mm', 'end')} mm, {span('turn_deg', 'end')} deg"
    )


def print_releases(releases: list[tuple[str, dict[str, Any]]]) -> None:
    """The grasps at their release (``--pin-object``, ``--compliant-wrist``): per pose, and
    the tallies."""
    pinned = any(rel.get("pin_force_N") is not None for _, rel in releases)
    print(
        f"  at the release ({'pinned' if pinned else 'free'}): pose, CI %, drift mm, links "
        "(normal N), force closure pressed: wrench/force/at recorded normals, mu_min; "
        "touching: mu_min"
    )
    tally = {"wrench": 0, "force_only": 0, "at_recorded_normals": 0}
    for label, rel in releases:
        links = " ".join(f"{q['link']}({q['normal_force_N']:.1f})" for q in rel["links"])
        fc, touching = rel["force_closure"]["pressed"], rel["force_closure"]["touching"]
        flags = "/".join("y" if fc[k] else "n" for k in tally)
        for k in tally:
            tally[k] += bool(fc[k])
        print(
            f"    {label:<16} {rel['closure_index_pct']:5.1f} {rel['drift_mm']:6.3f}  "
            f"{flags}  mu_min {_mu_text(fc['mu_min'])}; touching {_mu_text(touching['mu_min'])}"
            f"  {links or 'no contact'}"
        )
    mus = [rel["force_closure"]["pressed"]["mu_min"] for _, rel in releases]
    finite = sorted(m for m in mus if m is not None)
    print(
        f"  force closure of the pressed contacts at their friction (mu), of {len(releases)}: "
        f"wrench {tally['wrench']}, force only {tally['force_only']}, at the recorded normal "
        f"forces {tally['at_recorded_normals']}; mu_min "
        + (f"{finite[0]:.2f}-{finite[-1]:.2f}" if finite else "-")
        + f" ({len(finite)} poses), none up to {MU_SEARCH_MAX:g}: {len(mus) - len(finite)}"
    )


def load_results(path: Path) -> list[dict[str, Any]]:
    """A --json file, plain or gzipped."""
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", encoding="utf-8") as stream:
        return json.load(stream)


def save_results(path: Path, results: list[dict[str, Any]], indent: int = 2) -> None:
    """A --json file, gzipped when its name ends in .gz (``load_results`` reads either)."""
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "wt", encoding="utf-8") as stream:
        stream.write(json.dumps(results, indent=indent) + "\n")


def standoff_mm_to_m(standoff_mm: float) -> float:
    """The option's millimetres in metres; the default 5 gives ``STANDOFF_M`` itself."""
    return STANDOFF_M if standoff_mm == STANDOFF_M * 1000.0 else standoff_mm / 1000.0


def build_parser() -> argparse.ArgumentParser:
    """The command line (its own function so that tests can parse without simulating)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shapes", nargs="+", default=[s.name for s in CANONICAL_SHAPES])
    parser.add_argument("--campaign-attempts", type=int, default=400)
    parser.add_argument("--hand", default="softhand", help="hand preset name or YAML file")
    parser.add_argument(
        "--json",
        type=Path,
        default=None,
        help="write the results here, gzipped when the name ends in .gz",
    )
    parser.add_argument("--actuation", choices=("torque", "position"), default="torque")
    parser.add_argument("--position-ramp-s", type=float, default=None)
    parser.add_argument("--current-limit-mA", type=float, default=1500.0)
    parser.add_argument("--support-rolling-friction", type=float, default=None)
    parser.add_argument("--support-spinning-friction", type=float, default=None)
    parser.add_argument(
        "--pin-object",
        action="store_true",
        help="hold the object fixed in phase 1 and release it with the support (a diagnostic)",
    )
    parser.add_argument(
        "--first-contact",
        action="store_true",
        help="at the power poses, record the first finger contact's push in the palm frame",
    )
    parser.add_argument(
        "--rolls",
        type=float,
        nargs="+",
        default=None,
        metavar="DEG",
        help="power-pose rolls about the palm normal (degrees), instead of the issue's set",
    )
    parser.add_argument(
        "--heights",
        type=float,
        nargs="+",
        default=None,
        metavar="FRAC",
        help="power-pose heights (fractions of the shape's height), instead of the issue's",
    )
    parser.add_argument(
        "--standoff-mm",
        type=float,
        default=STANDOFF_M * 1000.0,
        metavar="MM",
        help="power poses: palm origin this far outside the side, mm (default 5, the issue's)",
    )
    parser.add_argument(
        "--compliant-wrist",
        default=None,
        metavar="N_PER_M,NM_PER_RAD",
        help="phase 1: the palm free, held at its pose by a spring of these linear and "
        "rotational stiffnesses (N/m, N m/rad), the hand's weight compensated",
    )
    parser.add_argument(
        "--wrist-damping-ratio",
        type=float,
        default=WRIST_DAMPING_RATIO,
        help="the wrist spring's damping, a fraction of critical (default 0.7, the LWR's)",
    )
    parser.add_argument(
        "--wrist-phase2",
        choices=WRIST_PHASE2,
        default="hold",
        help="phase 2: hold the palm where phase 1 left it (default) or keep the spring",
    )
    parser.add_argument("--report", type=Path, default=None, help="summarise this --json file")
    return parser


def check_wrist(hand: HandConfig, spring: WristSpring, dt_s: float) -> None:
    """``ValueError`` if the spring is unstable on this hand at ``dt_s`` (before any trial)."""
    client = new_world(dt_s)
    try:
        CompliantWrist(client, SoftHandTwin(client, hand, fixed=False), spring, dt_s)
    finally:
        close_world(client)


def parse_wrist(text: str | None, damping_ratio: float, phase2: str) -> WristSpring | None:
    """``--compliant-wrist``'s ``N_PER_M,NM_PER_RAD``; ``ValueError`` naming what is wrong."""
    if text is None:
        return None
    parts = text.split(",")
    if len(parts) != 2:
        raise ValueError(f"expected N_PER_M,NM_PER_RAD (two numbers), got {text!r}")
    try:
        linear, angular = (float(v) for v in parts)
    except ValueError:
        raise ValueError(f"expected two numbers, got {text!r}") from None
    if not all(math.isfinite(v) and v > 0 for v in (linear, angular)):
        raise ValueError(f"stiffnesses must be finite and > 0, got {text!r}")
    if not (math.isfinite(damping_ratio) and 0 <= damping_ratio <= 2):
        raise ValueError(f"--wrist-damping-ratio must be in [0, 2], got {damping_ratio}")
    return WristSpring(linear, angular, damping_ratio, phase2)


def main() -> None:
    parser = build_parser()
    args = parser.parse_args()
    if args.report is not None:
        try:
            results = load_results(args.report)
        except (OSError, ValueError) as error:
            print(f"{args.report}: cannot read: {error}")
            raise SystemExit(2) from error
        try:
            print_report(results)
        except (KeyError, TypeError, IndexError, ValueError) as error:
            print(f"{args.report}: not a canonical_grasps --json file: missing or bad {error}")
            raise SystemExit(2) from error
        return
    for name in ("position_ramp_s", "support_rolling_friction", "support_spinning_friction"):
        value = getattr(args, name)
        if value is not None and not (np.isfinite(value) and value >= 0):
            parser.error(f"--{name.replace('_', '-')}: must be finite and >= 0, got {value}")
    if args.rolls is not None and not all(np.isfinite(r) for r in args.rolls):
        parser.error(f"--rolls: must be finite degrees, got {args.rolls}")
    if args.heights is not None and not all(np.isfinite(h) and 0 <= h <= 1 for h in args.heights):
        parser.error(f"--heights: must be fractions in [0, 1], got {args.heights}")
    if not (np.isfinite(args.standoff_mm) and 0 <= args.standoff_mm < 100):
        parser.error(f"--standoff-mm: must be finite, >= 0 and < 100, got {args.standoff_mm}")
    if not (np.isfinite(args.current_limit_mA) and args.current_limit_mA > 0):
        parser.error(f"--current-limit-mA: must be finite and > 0, got {args.current_limit_mA}")
    try:
        wrist = parse_wrist(args.compliant_wrist, args.wrist_damping_ratio, args.wrist_phase2)
        if wrist is not None:
            dt_s = load_campaign("paper").trial_settings.timing.time_step_s
            check_wrist(load_hand(args.hand), wrist, dt_s)
    except ValueError as error:
        parser.error(f"--compliant-wrist: {error}")
    experiment = Experiment(
        actuation=args.actuation,
        position_ramp_s=args.position_ramp_s,
        current_limit_mA=args.current_limit_mA,
        support_rolling_friction=args.support_rolling_friction,
        support_spinning_friction=args.support_spinning_friction,
        pin_object=args.pin_object,
        compliant_wrist=wrist,
    )
    known = {s.name for s in CANONICAL_SHAPES}
    unknown = [s for s in args.shapes if s not in known]
    if unknown:
        parser.error(f"--shapes: unknown {unknown}; known: {sorted(known)}")
    results = []
    for name in args.shapes:
        result = run_shape(
            name,
            args.hand,
            args.campaign_attempts,
            experiment,
            first_contact=args.first_contact,
            rolls_deg=args.rolls,
            height_fractions=args.heights,
            standoff_m=standoff_mm_to_m(args.standoff_mm),
        )
        print_shape(result)
        results.append(result)
    if args.json is not None:
        save_results(args.json, results)
        print_report(results)


if __name__ == "__main__":
    main()
