"""Can the synergy's own torques hold the one-posture-per-finger sets? (issue 13)

Run: .venv/bin/python benchmarks/synergy_statics.py
     [--data benchmarks/data/reachable/reachable_pads_1.5_links_0.3_5mm.json.gz]
     [--hand benchmarks/data/hands/fingertip_pads_3.0_links_0.6.yaml] [--shapes ...]
     [--twin-check] [--json out.json]

No physics step and no search (docs/twin.md, "Fifteenth pass"). For every power pose of the
stored ``reachable_contacts.py`` run whose ``one_per_finger.holds`` is true, the trial's scene is
rebuilt (``TrialRunner.build_scene`` at ``side_palm_pose`` with the run's standoff, the hand
file given), the touching fingers are put at their chosen ``q_rad`` (``set_joint_angles``); the
fingers without a contact are left open (q = 0), which does not enter the statics: no contact
force acts on their links and their joints are not in the programme. At each stored contact
point, PyBullet's ``calculateJacobian`` of the touching link gives the point's velocity over the
half-joints. One linear programme (SciPy ``linprog``, HiGHS) per pose then asks for

- the cone-edge weights of every contact (``canonical_grasps.wrench_matrix``'s pyramids, each
  link's friction times the object's, as the search used), the synergy torque eta >= 0 and a
  non-negative reaction at every half-joint within ``LIMIT_BAND_RAD`` of a limit, pushing out
  of it,
- with the object's force and moment balancing its weight (``wrench_matrix``'s rows) and, for
  every joint of every touching finger, the statics of ``SoftHandTwin.apply_synergy``: each half
  of a joint carries the whole joint's ``R eta - K q`` (q the sum of the halves), the contact
  forces on the hand (minus the pushes on the object) act through ``J^T``, the links' weight
  through their centres of mass' Jacobians, and the gear between a rolling joint's halves,
  equal and opposite on the two, drops out of the sum of the halves' equations, which is the
  row. Damping is zero at rest.

minimising eta: ``eta_min_Nm`` is the least synergy torque at which the chosen set is a static
equilibrium of the hand and the object (null: none at any eta). It holds at ``ETA_MAX`` when
``eta_min_Nm <= ETA_MAX``: the closing profile's 0.6 N m and the motor's 1.5 N m through the
pulleys, 0.934 N m. The same programme without the object's rows (``eta_min_fingers_Nm``) says
whether the fingers' joints alone can be in equilibrium with some contact forces. Where it
cannot hold, ``torque_shortfall`` grades how far: the least sum over the balanced joints of the
torque (either sign, N m) that would have to be added to the synergy's at each joint, at any
eta in [0, ETA_MAX], with the object's rows kept exact. A set "holds within the tolerance" when
that is at most ``SHORTFALL_TOLERANCE_NM``.

``--twin-check`` runs the other way round, as the check of the rows against the twin: the
trial at the poses the twin holds (``TWIN_CHECK``), its end state read back (posture and
PyBullet's contact points and forces), the same rows on them.

A "no" is about the chosen set at its grid posture only: another set, or the same contacts at
a posture a little different, may hold. A "yes" would say a static equilibrium exists, not
that the closing reaches it.

The --json file is a list, one object per shape: ``name``, ``poses`` (those held in the stored
run) and per pose ``label``, ``n_points``, ``fingers`` (the fingers, and ``palm``, the chosen
set touches with), ``limit_joints`` (the half-joints at a limit, URDF joint names),
``unloaded_joints`` (the touching fingers' hand joints no contact force turns,
``Programme.unloaded``),
``point_check_mm`` (the largest distance from a stored contact point to the nearest point of
the object to its link in the rebuilt scene, mm: it checks the rebuild), ``object_only_holds``
(``weight_balance_feasible`` on the rebuilt contacts: true wherever the stored run says the set
holds, another check of the rebuild), ``eta_min_Nm`` and ``eta_min_fingers_Nm`` (N m, null where
infeasible), ``eta_min_each_finger_Nm`` (per touching finger, its own contacts and joints
alone: the least eta at which some forces in its cones balance its joints, N m, null if none),
``holds`` (keyed by ETA_MAX as text, ``"0.6"`` and ``"0.934"``: ``eta_min_Nm`` at
or under it), ``shortfall_Nm`` (the same keys: ``torque_shortfall``'s sum, N m, 0 where it
holds), ``shortfall_joint`` (the same keys: the hand joint needing the most added torque, null
when none), ``holds_within_tolerance`` (the same keys: ``shortfall_Nm`` at most
``SHORTFALL_TOLERANCE_NM``) and ``cpu_s`` (CPU seconds for the pose). With ``--twin-check`` the
file is a list of rows: ``pose`` (shape and label), ``verdict`` (the trial's), ``n_points``,
``object_force_residual_N`` (the norm of the weight plus the measured contact forces on the
object, N), ``joint_residual_max_Nm`` (the largest torque left at a touching finger's joint by
the synergy at the closing eta, the links' weight and the measured forces, N m),
``synergy_max_Nm`` (the largest synergy torque of those joints, for scale), ``eta_min_Nm`` (the
exact programme's, null if infeasible) and ``shortfall_Nm`` (at the closing eta, N m).
"""

from __future__ import annotations

import argparse
import gzip
import json
import sys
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
from planner.canonical import CANONICAL_SHAPES, side_palm_pose
from sim_twin.hand import SoftHandTwin
from sim_twin.hand_config import HandConfig, load_hand
from sim_twin.hand_model import PALM_LINK
from sim_twin.trial import TrialRunner
from sim_twin.world import GRAVITY_MPS2, contact_points, force_on_a

sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/ is not a package
import canonical_grasps as canonical  # its pyramids and weight balance
import reachable_contacts as reachable  # its finger chains

DEFAULT_DATA = Path("benchmarks/data/reachable/reachable_pads_1.5_links_0.3_5mm.json.gz")
DEFAULT_HAND = "benchmarks/data/hands/fingertip_pads_3.0_links_0.6.yaml"
ETA_MAX_NM = (0.6, 0.934)
"""The closing profile's eta (softhand.yaml ``closing_profile``) and the motor's 1.5 N m through
its 5.3 mm pulley onto the 3.3 mm joint pulleys (1.5 x 3.3 / 5.3)."""
LIMIT_BAND_RAD = 1e-3  # a half-joint this close to a limit may take a reaction from it
SHORTFALL_TOLERANCE_NM = 0.25
"""A set whose ``torque_shortfall`` is at most this holds within the tolerance: the twin's own
held grasps, read back from PyBullet (``--twin-check``), need 0.01-0.11 N m: their measured
contacts give more equations than unknowns, the solver leaves about 1 % of the torques, and the
inscribed pyramid cuts off friction the twin uses near its cone's edge."""
TWIN_CHECK = (
    ("bottle", ("h0.33/roll-30", "h0.50/roll-30", "h0.67/roll-30")),
    ("box", ("h0.33/roll-30", "h0.50/roll-30")),
)
"""The poses the twin holds with these frictions (docs/twin.md, "Fourteenth pass")."""


@dataclass(frozen=True)
class Contact:
    """A contact of a hand link with the object: the point (world, m), the unit push of the
    link on the object (world) and the effective friction."""

    link: str
    point_m: np.ndarray
    push: np.ndarray
    mu: float


def _dofs(client: int, body: int) -> list[int]:
    """The movable joints of ``body`` in PyBullet's degree-of-freedom order."""
    return [
        j
        for j in range(p.getNumJoints(body, physicsClientId=client))
        if p.getJointInfo(body, j, physicsClientId=client)[2] != p.JOINT_FIXED
    ]


def half_angles(twin: SoftHandTwin) -> dict[int, float]:
    """Every movable joint's angle (rad), by joint index."""
    dofs = _dofs(twin.client, twin.body)
    states = p.getJointStates(twin.body, dofs, physicsClientId=twin.client)
    return {j: float(s[0]) for j, s in zip(dofs, states, strict=True)}


def contact_jacobian(twin: SoftHandTwin, link: str, point_m: np.ndarray) -> np.ndarray:
    """(3, halves): the world velocity of the hand's point ``point_m`` (world, m), fixed to
    ``link``, per unit speed of each half-joint, in ``twin.half_indices`` order. PyBullet's
    ``calculateJacobian`` takes the point in the link's centre-of-mass frame."""
    client, body = twin.client, twin.body
    dofs = _dofs(client, body)
    index = twin.link_index[link]
    if index < 0:
        raise ValueError("the palm does not move")
    state = p.getLinkState(body, index, computeForwardKinematics=True, physicsClientId=client)
    origin, orn = state[4], state[5]  # the link frame (URDF), not the centre of mass
    rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
    local = rot.T @ (np.asarray(point_m, float) - np.array(origin))
    angles = half_angles(twin)
    zeros = [0.0] * len(dofs)
    linear, _ = p.calculateJacobian(
        body,
        index,
        local.tolist(),
        [angles[j] for j in dofs],
        zeros,
        zeros,
        physicsClientId=client,
    )
    # PyBullet gives it in the base's frame (the palm's, at its centre of mass), not the world's.
    base = p.getBasePositionAndOrientation(body, physicsClientId=client)[1]
    jac = np.array(p.getMatrixFromQuaternion(base)).reshape(3, 3) @ np.array(linear, float)
    column = {j: c for c, j in enumerate(dofs)}
    return jac[:, [column[j] for j in twin.half_indices]]


def gravity_torques(twin: SoftHandTwin) -> np.ndarray:
    """The half-joint torques that hold the hand's links still against their weight (the palm
    fixed), in ``twin.half_indices`` order: minus the sum over the links of their centre of
    mass's Jacobian times their weight. (PyBullet's inverse dynamics takes the gravity in the
    base's frame, wrong for a turned palm.)"""
    client, body = twin.client, twin.body
    engine = p.getPhysicsEngineParameters(physicsClientId=client)
    weight_per_kg = np.array([engine[f"gravityAcceleration{axis}"] for axis in "XYZ"], float)
    tau = np.zeros(len(twin.half_indices))
    for name, index in twin.link_index.items():
        if index < 0:
            continue
        mass = p.getDynamicsInfo(body, index, physicsClientId=client)[0]
        com = p.getLinkState(body, index, computeForwardKinematics=True, physicsClientId=client)[0]
        tau -= contact_jacobian(twin, name, np.array(com)).T @ (mass * weight_per_kg)
    return tau


def finger_of_link(twin: SoftHandTwin, hand: HandConfig) -> dict[str, tuple[str, tuple[int, ...]]]:
    """Each finger link's finger and that finger's hand joints (indices of the 19)."""
    out: dict[str, tuple[str, tuple[int, ...]]] = {}
    first = 0
    for chain in reachable.finger_chains(twin, hand):
        joints = tuple(range(first, first + len(chain.joints)))
        for name in chain.link_names:
            out[name] = (chain.name, joints)
        first += len(joints)
    return out


@dataclass(frozen=True)
class StaticsResult:
    """The programme's answer: the least eta (None: infeasible), and at it the normal force of
    every contact (N) and the limit reactions (N m, by URDF joint index)."""

    eta_min_Nm: float | None
    normal_forces_N: np.ndarray | None
    limit_reactions_Nm: dict[int, float]
    limit_joints: tuple[int, ...]

    def holds(self, eta_max_Nm: float) -> bool:
        return self.eta_min_Nm is not None and self.eta_min_Nm <= eta_max_Nm + 1e-9


@dataclass(frozen=True)
class Programme:
    """The statics' rows over the unknowns (cone-edge weights, eta, limit reactions): the
    object's (``A_obj x = b_obj``, none for a fixed object) and one per balanced hand joint
    (``A_joint x = b_joint``, N m), with the unknowns' count and what they are."""

    A_obj: np.ndarray
    b_obj: np.ndarray
    A_joint: np.ndarray
    b_joint: np.ndarray
    joints: tuple[int, ...]  # the balanced hand joints (of the 19), one per joint row
    n_x: int  # cone-edge weights, ``edges`` per contact
    limit_joints: tuple[int, ...]  # URDF joint index of each limit reaction
    edges: int

    @property
    def n_var(self) -> int:
        return self.n_x + 1 + len(self.limit_joints)

    @property
    def unloaded(self) -> tuple[int, ...]:
        """The balanced hand joints no contact force turns (no contact on their links or
        beyond): each must balance the synergy with its spring, its weight and its stops."""
        return tuple(
            j
            for j, row in zip(self.joints, self.A_joint, strict=True)
            if not np.abs(row[: self.n_x]).max(initial=0.0) > 1e-12
        )


def programme(
    twin: SoftHandTwin,
    contacts: list[Contact],
    com_m: np.ndarray | None,
    weight_N: np.ndarray | None,
    edges: int = canonical.PYRAMID_EDGES,
    also_fingers: tuple[str, ...] = (),
) -> Programme:
    """The statics of ``contacts`` with the hand at its current posture (module docstring).
    ``com_m`` None: the object is fixed (no object rows; the tests' ball). The joints of the
    fingers in ``also_fingers`` are balanced too, touching or not."""
    hand = twin.config
    n_half = len(twin.half_indices)
    q_hand = twin.joint_angles()
    owners = finger_of_link(twin, hand)
    loaded = sorted(
        {j for c in contacts if c.link != PALM_LINK for j in owners[c.link][1]}
        | {j for finger, joints in owners.values() if finger in also_fingers for j in joints}
    )
    # The half-joints at a limit, and the sign a reaction from it has (+: out of the lower).
    limit_cols, signs = [], []
    angles = half_angles(twin)
    for col, j in enumerate(twin.half_indices):
        if int(np.argmax(twin.half_to_hand[:, col])) not in loaded:
            continue
        info = p.getJointInfo(twin.body, j, physicsClientId=twin.client)
        if angles[j] - info[8] <= LIMIT_BAND_RAD:
            limit_cols.append(col)
            signs.append(1.0)
        elif info[9] - angles[j] <= LIMIT_BAND_RAD:
            limit_cols.append(col)
            signs.append(-1.0)
    n_x = len(contacts) * edges
    n_var = n_x + 1 + len(limit_cols)
    A_obj, b_obj = np.zeros((0, n_var)), np.zeros(0)
    if com_m is not None and contacts:
        A, b_obj = canonical.wrench_matrix(
            np.array([c.point_m for c in contacts]),
            np.array([c.push for c in contacts]),
            np.array([c.mu for c in contacts]),
            com_m,
            weight_N,
            edges=edges,
        )
        A_obj = np.hstack([A, np.zeros((A.shape[0], n_var - n_x))])
    # The half-joint torque of every edge's unit force on the hand: J^T (-edge).
    cones = canonical._cone_edges(
        np.array([c.push for c in contacts]).reshape(-1, 3),
        np.array([c.mu for c in contacts]),
        edges,
    )
    torque_of_x = np.zeros((n_half, n_x))
    for i, c in enumerate(contacts):
        if c.link == PALM_LINK:
            continue
        jac = contact_jacobian(twin, c.link, c.point_m)
        torque_of_x[:, i * edges : (i + 1) * edges] = jac.T @ (-cones[i].T)
    gravity = gravity_torques(twin)
    R, K = np.asarray(twin.R, float), np.asarray(twin.K, float)
    A_joint, b_joint = np.zeros((len(loaded), n_var)), np.zeros(len(loaded))
    for r, joint in enumerate(loaded):  # the sum of the joint's halves: the gear drops out
        halves = np.nonzero(twin.half_to_hand[joint])[0]
        A_joint[r, :n_x] = torque_of_x[halves].sum(axis=0)
        A_joint[r, n_x] = len(halves) * R[joint]  # each half: the whole joint's R eta
        for k, (col, sign) in enumerate(zip(limit_cols, signs, strict=True)):
            if col in halves:
                A_joint[r, n_x + 1 + k] = sign
        b_joint[r] = len(halves) * K[joint] * q_hand[joint] + gravity[halves].sum()
    return Programme(
        A_obj,
        b_obj,
        A_joint,
        b_joint,
        tuple(loaded),
        n_x,
        tuple(twin.half_indices[c] for c in limit_cols),
        edges,
    )


def synergy_statics(
    twin: SoftHandTwin,
    contacts: list[Contact],
    com_m: np.ndarray | None,
    weight_N: np.ndarray | None,
    eta_max_Nm: float | None = None,
    eta_fixed_Nm: float | None = None,
    edges: int = canonical.PYRAMID_EDGES,
    also_fingers: tuple[str, ...] = (),
) -> StaticsResult:
    """The least synergy torque eta at which ``contacts`` are in static equilibrium with the
    hand at its current posture (``programme``'s rows, exactly). ``eta_max_Nm`` bounds eta;
    ``eta_fixed_Nm`` fixes it."""
    prog = programme(twin, contacts, com_m, weight_N, edges, also_fingers)
    n_x, n_r = prog.n_x, len(prog.limit_joints)
    eta_bounds = (0.0, eta_max_Nm) if eta_fixed_Nm is None else (eta_fixed_Nm, eta_fixed_Nm)
    bounds = [(0.0, None)] * n_x + [eta_bounds] + [(0.0, None)] * n_r
    cost = np.zeros(prog.n_var)
    cost[n_x] = 1.0
    A = np.vstack([prog.A_obj, prog.A_joint])
    if not len(A):
        return StaticsResult(0.0, np.zeros(len(contacts)), {}, prog.limit_joints)
    out = linprog(
        cost, A_eq=A, b_eq=np.concatenate([prog.b_obj, prog.b_joint]), bounds=bounds, method="highs"
    )
    if out.status == 2:
        return StaticsResult(None, None, {}, prog.limit_joints)
    if out.status != 0:
        raise RuntimeError(f"statics programme failed: {out.message}")
    x = out.x
    normals = x[:n_x].reshape(-1, edges).sum(axis=1)  # every edge has a unit normal component
    reactions = {prog.limit_joints[k]: float(x[n_x + 1 + k]) for k in range(n_r)}
    return StaticsResult(float(x[n_x]), normals, reactions, prog.limit_joints)


def torque_shortfall(
    twin: SoftHandTwin,
    contacts: list[Contact],
    com_m: np.ndarray | None,
    weight_N: np.ndarray | None,
    eta_max_Nm: float,
) -> tuple[float, int | None]:
    """How far the synergy is from holding the set: the least sum over the balanced joints of
    the torque (N m, either sign) that would have to be added at each, beyond the synergy's, for
    the object and the hand to be at rest with eta <= ``eta_max_Nm``; and the hand joint (of the
    19) needing the most (None when nothing is needed). 0 when the set holds."""
    prog = programme(twin, contacts, com_m, weight_N)
    n_rows = len(prog.joints)
    if not n_rows:
        return 0.0, None
    A = np.vstack(
        [
            np.hstack([prog.A_obj, np.zeros((len(prog.A_obj), 2 * n_rows))]),
            np.hstack([prog.A_joint, np.eye(n_rows), -np.eye(n_rows)]),
        ]
    )
    bounds = (
        [(0.0, None)] * prog.n_x
        + [(0.0, eta_max_Nm)]
        + [(0.0, None)] * (len(prog.limit_joints) + 2 * n_rows)
    )
    cost = np.r_[np.zeros(prog.n_var), np.ones(2 * n_rows)]
    out = linprog(
        cost, A_eq=A, b_eq=np.concatenate([prog.b_obj, prog.b_joint]), bounds=bounds, method="highs"
    )
    if out.status != 0:
        raise RuntimeError(f"shortfall programme failed: {out.message}")
    added = np.abs(out.x[prog.n_var : prog.n_var + n_rows] - out.x[prog.n_var + n_rows :])
    worst = int(np.argmax(added))
    return float(out.fun), (prog.joints[worst] if added[worst] > 1e-9 else None)


def stored_contacts(
    twin: SoftHandTwin, obj: int, record: dict[str, Any], T_O_P: np.ndarray
) -> list[Contact]:
    """The chosen set's contacts as the search stored them (points in O = the world, pushes
    turned from P), with each link's friction times the object's."""
    client = twin.client
    object_mu = p.getDynamicsInfo(obj, -1, physicsClientId=client)[1]
    out = []
    for c in record["points"]:
        link_mu = p.getDynamicsInfo(twin.body, twin.link_index[c["link"]], physicsClientId=client)
        push = T_O_P[:3, :3] @ np.array(c["push"], float)
        out.append(
            Contact(
                c["link"],
                np.array(c["point_mm"], float) / 1000.0,
                push / np.linalg.norm(push),
                float(link_mu[1] * object_mu),
            )
        )
    return out


def posture(hand: HandConfig, fingers: dict[str, Any]) -> np.ndarray:
    """The 19 hand joint angles: each finger's chosen ``q_rad``, the others open (0)."""
    q = []
    for finger in hand.fingers:
        chosen = fingers.get(finger.name)
        q.extend(chosen["q_rad"] if chosen else [0.0] * (1 + len(finger.phalanges)))
    return np.array(q, float)


def point_check_mm(twin: SoftHandTwin, obj: int, contacts: list[Contact]) -> float:
    """The largest distance (mm) from a stored point to its link's nearest point on the object
    in the rebuilt scene (the search's points lie on the object, within its touch band of the
    link): small when the scene and the posture are the ones searched."""
    worst = 0.0
    for c in contacts:
        index = twin.link_index[c.link]
        points = p.getClosestPoints(
            twin.body, obj, reachable.TOUCH_BAND_M + 0.001, index, -1, physicsClientId=twin.client
        )
        d = min((np.linalg.norm(np.array(q[6]) - c.point_m) for q in points), default=np.inf)
        worst = max(worst, float(d))
    return 1000.0 * worst


def run_shape(shape_record: dict[str, Any], hand_name: str) -> dict[str, Any]:
    """Every pose of one stored shape whose chosen set holds."""
    shape = next(s for s in CANONICAL_SHAPES if s.name == shape_record["name"])
    hand = load_hand(hand_name)
    paper = load_campaign("paper")
    standoff_m = shape_record["standoff_mm"] / 1000.0
    poses = {q.label: q for q in canonical.selected_poses(shape, standoff_m=standoff_m)}
    rows = []
    with tempfile.TemporaryDirectory(prefix="statics-") as folder:
        obj_file = load_object(shape.write(Path(folder)), mass_kg=shape.mass_kg, cache=Path(folder))
        with TrialRunner(hand, obj_file, paper.trial_settings) as runner:
            for stored in shape_record["poses"]:
                chosen = stored.get("one_per_finger")
                if not chosen or not chosen["holds"]:
                    continue
                t0 = time.process_time()
                pose = poses[stored["label"]]
                T_O_P = side_palm_pose(shape, pose.height_fraction, pose.roll_deg, standoff_m)
                if not np.allclose(T_O_P, pose.T_O_P):
                    raise RuntimeError(f"{pose.label}: not the searched palm pose")
                client, twin, obj, _support = runner.build_scene(T_O_P)
                twin.set_joint_angles(posture(hand, chosen["fingers"]))
                com_m = np.array(p.getBasePositionAndOrientation(obj, physicsClientId=client)[0])
                mass_kg = p.getDynamicsInfo(obj, -1, physicsClientId=client)[0]
                weight_N = np.array([0.0, 0.0, -mass_kg * GRAVITY_MPS2])
                contacts = stored_contacts(twin, obj, chosen, T_O_P)
                full = synergy_statics(twin, contacts, com_m, weight_N)
                unloaded = programme(twin, contacts, com_m, weight_N).unloaded
                owners = finger_of_link(twin, hand)
                per_finger = {}
                for finger in sorted({owners[c.link][0] for c in contacts if c.link in owners}):
                    own = [c for c in contacts if c.link in owners and owners[c.link][0] == finger]
                    per_finger[finger] = _round(synergy_statics(twin, own, None, None).eta_min_Nm)
                alone = synergy_statics(twin, contacts, None, None)
                object_only = canonical.weight_balance_feasible(
                    np.array([c.point_m for c in contacts]),
                    np.array([c.push for c in contacts]),
                    np.array([c.mu for c in contacts]),
                    com_m,
                    weight_N,
                )
                shortfall = {
                    str(e): torque_shortfall(twin, contacts, com_m, weight_N, e) for e in ETA_MAX_NM
                }
                names = {
                    j: p.getJointInfo(twin.body, j, physicsClientId=client)[1].decode()
                    for j in full.limit_joints
                }
                rows.append(
                    {
                        "label": stored["label"],
                        "n_points": len(contacts),
                        "fingers": sorted(k for k, v in chosen["fingers"].items() if v),
                        "limit_joints": [names[j] for j in full.limit_joints],
                        "unloaded_joints": [hand.joint_names[j] for j in unloaded],
                        "point_check_mm": round(point_check_mm(twin, obj, contacts), 3),
                        "object_only_holds": object_only,
                        "eta_min_Nm": _round(full.eta_min_Nm),
                        "eta_min_fingers_Nm": _round(alone.eta_min_Nm),
                        "eta_min_each_finger_Nm": per_finger,
                        "holds": {str(e): full.holds(e) for e in ETA_MAX_NM},
                        "shortfall_Nm": {k: round(v[0], 4) for k, v in shortfall.items()},
                        "holds_within_tolerance": {
                            k: v[0] <= SHORTFALL_TOLERANCE_NM for k, v in shortfall.items()
                        },
                        "shortfall_joint": {
                            k: None if v[1] is None else hand.joint_names[v[1]]
                            for k, v in shortfall.items()
                        },
                        "cpu_s": round(time.process_time() - t0, 3),
                    }
                )
    return {"name": shape.name, "poses": rows}


def twin_check(hand_name: str, cases=TWIN_CHECK) -> list[dict[str, Any]]:
    """The statics on the twin's own held grasps (``TWIN_CHECK``): the trial is run, and at its
    end the posture and PyBullet's contacts go into the same rows. Per pose: the object's force
    and each joint's torque left over by the measured forces (N, N m), the exact programme's
    ``eta_min_Nm`` on the measured points and normals, and its ``torque_shortfall``."""
    hand = load_hand(hand_name)
    paper = load_campaign("paper")
    eta_end = float(hand.closing_profile.eta_Nm[-1])
    rows = []
    for name, labels in cases:
        shape = next(s for s in CANONICAL_SHAPES if s.name == name)
        poses = {q.label: q for q in canonical.selected_poses(shape)}
        with tempfile.TemporaryDirectory(prefix="statics-") as folder:
            obj_file = load_object(
                shape.write(Path(folder)), mass_kg=shape.mass_kg, cache=Path(folder)
            )
            with TrialRunner(hand, obj_file, paper.trial_settings) as runner:
                for label in labels:
                    outcome = runner.run(poses[label].T_O_P)
                    client = runner._client  # the trial's world, left as it ended
                    rows.append(_twin_row(client, hand, f"{name} {label}", outcome, eta_end))
    return rows


def _twin_row(client: int, hand: HandConfig, label: str, outcome, eta_Nm: float) -> dict:
    bodies = [
        p.getBodyUniqueId(i, physicsClientId=client)
        for i in range(p.getNumBodies(physicsClientId=client))
    ]
    body = max(bodies, key=lambda b: p.getNumJoints(b, physicsClientId=client))
    obj = next(b for b in bodies if b != body)  # the support is gone in phase 2
    twin = SoftHandTwin(client, hand, body=body)
    com_m = np.array(p.getBasePositionAndOrientation(obj, physicsClientId=client)[0])
    mass_kg, object_mu = p.getDynamicsInfo(obj, -1, physicsClientId=client)[:2]
    weight_N = np.array([0.0, 0.0, -mass_kg * GRAVITY_MPS2])
    contacts, forces = [], []
    for c in contact_points(client, body, obj):
        link = twin.link_names[c.link_a]
        mu = p.getDynamicsInfo(body, c.link_a, physicsClientId=client)[1] * object_mu
        contacts.append(Contact(link, np.array(c.position_on_a_m), -np.array(c.normal_on_b), mu))
        forces.append(force_on_a(c))  # on the hand
    q = twin.joint_angles()
    tau = twin.half_to_hand.T @ (twin.R * eta_Nm - twin.K * q) - gravity_torques(twin)
    for contact, force in zip(contacts, forces, strict=True):
        if contact.link != PALM_LINK:
            tau = tau + contact_jacobian(twin, contact.link, contact.point_m).T @ force
    joints = twin.half_to_hand @ tau
    touching = sorted(
        {j for c in contacts if c.link != PALM_LINK for j in finger_of_link(twin, hand)[c.link][1]}
    )
    exact = synergy_statics(twin, contacts, com_m, weight_N)
    short = torque_shortfall(twin, contacts, com_m, weight_N, eta_Nm)[0]
    return {
        "pose": label,
        "verdict": str(outcome.verdict),
        "n_points": len(contacts),
        "object_force_residual_N": round(float(np.linalg.norm(weight_N - sum(forces))), 4),
        "joint_residual_max_Nm": round(float(np.abs(joints[touching]).max()), 4),
        "synergy_max_Nm": round(
            float(
                np.abs(
                    (twin.half_to_hand @ (twin.half_to_hand.T @ (twin.R * eta_Nm - twin.K * q)))[
                        touching
                    ]
                ).max()
            ),
            4,
        ),
        "eta_min_Nm": _round(exact.eta_min_Nm),
        "shortfall_Nm": round(short, 4),
    }


def _round(value: float | None) -> float | None:
    return None if value is None else round(value, 4)


def print_shape(result: dict[str, Any]) -> None:
    rows = result["poses"]
    counts = [sum(r["holds"][str(e)] for r in rows) for e in ETA_MAX_NM]
    etas = [r["eta_min_Nm"] for r in rows if r["eta_min_Nm"] is not None]
    least = f"{min(etas):.3f} N m" if etas else "none"
    print(
        f"{result['name']}: {len(rows)} chosen sets; the synergy holds "
        + ", ".join(f"{c} at eta <= {e}" for c, e in zip(counts, ETA_MAX_NM, strict=True))
        + f"; least eta {least}; within {SHORTFALL_TOLERANCE_NM} N m: "
        + ", ".join(
            f"{sum(r['holds_within_tolerance'][str(e)] for r in rows)} at {e}" for e in ETA_MAX_NM
        )
    )
    for r in rows:
        print(
            f"  {r['label']:<24} points {r['n_points']:2d}  fingers {','.join(r['fingers'])}"
            f"  eta_min {r['eta_min_Nm']}  fingers alone {r['eta_min_fingers_Nm']}"
            f"  limits {len(r['limit_joints'])}  check {r['point_check_mm']} mm"
            f"  short {r['shortfall_Nm']['0.934']} N m ({r['shortfall_joint']['0.934']})"
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--hand", default=DEFAULT_HAND)
    parser.add_argument("--shapes", nargs="+", default=None)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--twin-check", action="store_true")
    args = parser.parse_args(argv)
    if args.twin_check:
        start = time.process_time()
        rows = twin_check(args.hand)
        for row in rows:
            print(row)
        print(f"CPU {time.process_time() - start:.1f} s")
        if args.json:
            args.json.write_text(json.dumps(rows, indent=1), encoding="utf-8")
        return
    opener = gzip.open if args.data.suffix == ".gz" else open
    with opener(args.data, "rt", encoding="utf-8") as f:
        stored = json.load(f)
    start = time.process_time()
    results = []
    for shape_record in stored:
        if args.shapes and shape_record["name"] not in args.shapes:
            continue
        result = run_shape(shape_record, args.hand)
        print_shape(result)
        results.append(result)
    print(f"CPU {time.process_time() - start:.1f} s")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
