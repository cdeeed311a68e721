"""Does the synergy hold the shapes when the fingers start where they could? (issue 13)

Run: .venv/bin/python benchmarks/synergy_settle.py
     [--data benchmarks/data/reachable/reachable_pads_1.5_links_0.3_5mm.json.gz]
     [--hand benchmarks/data/hands/fingertip_pads_3.0_links_0.6.yaml] [--shapes ...]
     [--eta 0.6 0.934] [--start chosen open] [--object pinned free] [--json out.json.gz]

The fifteenth pass asked whether the fourteenth pass's chosen postures are static equilibria of
the synergy, with no physics step; none was, and it could not say whether one a little away is.
This pass lets the twin answer (docs/twin.md, "Sixteenth pass"): for every power pose of the
stored ``reachable_contacts.py`` run whose ``one_per_finger.holds`` is true, the paper's trial is
run with two departures. The fingers start at the chosen set's ``q_rad`` (``--start chosen``;
the fingers without a contact open, as in the stored set) instead of open, and the synergy
torque is constant from the first step at ``--eta`` instead of the closing profile's ramp (a
ramp from zero would let the springs open the fingers first). So the physics carries the hand
from a posture the geometry says could hold to the synergy's nearest equilibrium, and phase 2
says whether that holds. ``--start open`` is the control: the same constant torque from the
open hand. ``--object pinned`` holds the object still in phase 1 (``canonical_grasps.py
--pin-object``, the tenth pass), ``free`` leaves it on its support as the trial does.

A hold here says that the synergy keeps such a grasp once the fingers are there, not that its
closing from open reaches it; no hold says that the equilibrium the physics reaches from the
geometry's holding posture does not hold either.

The --json file is a list, one object per shape: ``name``, ``hand`` (the hand file),
``runs`` (one per pose, start, object and eta), each with ``label``, ``start`` (``chosen`` or
``open``), ``object`` (``pinned`` or ``free``), ``eta_Nm`` (the constant synergy torque, N m;
``--eta 0.934`` runs at the motor's exact 0.93396),
``verdict`` and ``reason`` (the trial's), ``closure_index_pct`` (at the trial's end),
``contacts`` (points per finger at the end, ``canonical_grasps.contacts_per_finger``),
``start_fingers`` (the fingers the chosen set touches with), ``phase1_closure_index_pct`` and
``phase1_contacts`` (the closure index, %, and the points per finger at the end of phase 1, just
before the release), ``phase1_limit_excess_rad`` (how far the farthest joint is outside its
range then, rad: ``limit_excess_rad``), ``phase1_move_rad`` (per finger, the largest change of
a joint angle from the start to the end of phase 1, rad),
``release_force_closure`` (pinned only: ``canonical_grasps.release_record``'s
``force_closure.touching``, whether forces in the cones of the contacts at the release could
balance the weight, null for a free object) and ``cpu_s`` (CPU seconds of the run).
"""

from __future__ import annotations

import argparse
import gzip
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import sim_twin  # noqa: F401  (quiet PyBullet import)

import pybullet as p  # isort: skip  (after sim_twin, which imports it without its banner)
from descriptions.objects import load_object
from planner.campaign_config import load_campaign
from planner.canonical import CANONICAL_SHAPES, side_palm_pose
from sim_twin.hand import SoftHandTwin
from sim_twin.hand_config import HandConfig, TorqueProfile, load_hand
from sim_twin.world import contact_points

sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/ is not a package
import canonical_grasps as canonical  # its pinned-object runner and records
from synergy_statics import DEFAULT_DATA, DEFAULT_HAND, ETA_MAX_NM, posture

STARTS = ("chosen", "open")
OBJECTS = ("pinned", "free")
LIMIT_EXCESS_TOLERANCE_RAD = 0.15
"""A joint farther than this outside its range counts as pushed past it in the summary. At the
motor's 0.934 N m some free index and middle fingers overshoot into their stops and stay up
to 0.107 rad past them (this script's runs, docs/twin.md); a jammed finger against the pinned
object goes 0.2 rad and more past."""


def constant_torque(hand: HandConfig, eta_Nm: float) -> HandConfig:
    """The hand with its closing profile replaced by ``eta_Nm`` from t = 0 on (N m); every
    other field is the hand's own (a copy, not validated again: the thumb's axis would be
    normalised anew, to the last bit). ``ValueError`` above what the motor gives."""
    if eta_Nm > hand.max_eta_Nm:
        raise ValueError(f"eta {eta_Nm} N m is above the motor's {hand.max_eta_Nm:.3f} N m")
    profile = TorqueProfile(time_s=[0.0], eta_Nm=[eta_Nm])
    return hand.model_copy(update={"closing_profile": profile})


class SettleRunner(canonical.ExperimentRunner):
    """The trial with the hand put at ``start_q_rad`` (19 joint angles) before the first step;
    it also keeps the posture, its closure index (%) and the touching links (one entry per
    contact point) at the end of phase 1."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.start_q_rad: np.ndarray | None = None
        self.phase1_end_q_rad: np.ndarray | None = None
        self.phase1_end_links: list[str] = []
        self.phase1_closure_pct: float | None = None

    def build_scene(self, T_O_P: np.ndarray) -> tuple[int, SoftHandTwin, int, int]:
        client, twin, obj, support = super().build_scene(T_O_P)
        self.phase1_end_q_rad = None
        self.phase1_end_links = []
        self.phase1_closure_pct = None
        if self.start_q_rad is not None:
            twin.set_joint_angles(self.start_q_rad)
            p.performCollisionDetection(physicsClientId=client)  # the trial reads the start
        return client, twin, obj, support

    def _release(self, client: int, twin: SoftHandTwin, obj: int, support: int) -> None:
        self.phase1_end_q_rad = twin.joint_angles()
        self.phase1_closure_pct = float(twin.closure_index(self.phase1_end_q_rad))
        points = contact_points(client, twin.body, obj)
        self.phase1_end_links = [twin.link_names.get(c.link_a, "palm") for c in points]
        super()._release(client, twin, obj, support)


def limit_excess_rad(hand: HandConfig, q_rad: np.ndarray) -> float:
    """How far (rad) the posture's farthest joint lies outside its range, 0 inside every one.

    Why: PyBullet's joint limits are constraints the solver may give up on, and against a
    pinned object (held by a 1e5 N joint) a jammed finger can be pushed far past them, which
    no real hand does; such a run says nothing of the real hand.
    """
    limits = hand.joint_limits_rad
    below = limits[:, 0] - q_rad
    above = q_rad - limits[:, 1]
    return float(max(0.0, below.max(), above.max()))


def finger_moves(hand: HandConfig, start: np.ndarray, end: np.ndarray) -> dict[str, float]:
    """Per finger, the largest change of one of its joint angles (rad)."""
    moves, at = {}, 0
    for finger in hand.fingers:
        n = 1 + len(finger.phalanges)
        moves[finger.name] = round(float(np.abs(end[at : at + n] - start[at : at + n]).max()), 4)
        at += n
    return moves


def run_shape(
    shape_record: dict[str, Any],
    hand_name: str,
    etas_Nm: list[float],
    starts: list[str],
    objects: list[str],
) -> dict[str, Any]:
    """Every run of one stored shape's poses whose chosen set holds."""
    shape = next(s for s in CANONICAL_SHAPES if s.name == shape_record["name"])
    base = load_hand(hand_name)
    paper = load_campaign("paper")
    standoff_m = shape_record["standoff_mm"] / 1000.0
    chosen = [
        stored
        for stored in shape_record["poses"]
        if stored.get("one_per_finger") and stored["one_per_finger"]["holds"]
    ]
    runs = []
    with tempfile.TemporaryDirectory(prefix="settle-") as folder:
        obj_file = load_object(shape.write(Path(folder)), mass_kg=shape.mass_kg, cache=Path(folder))
        for eta in etas_Nm:
            hand = constant_torque(base, eta)
            for held in objects:
                experiment = canonical.Experiment(pin_object=held == "pinned")
                with SettleRunner(hand, obj_file, paper.trial_settings, experiment) as runner:
                    for stored in chosen:
                        fingers = stored["one_per_finger"]["fingers"]
                        T_O_P = side_palm_pose(
                            shape, stored["height_fraction"], stored["roll_deg"], standoff_m
                        )
                        for start in starts:
                            q0 = posture(hand, fingers if start == "chosen" else {})
                            runner.start_q_rad = q0
                            t0 = time.process_time()
                            out = runner.run(T_O_P)
                            end = runner.phase1_end_q_rad
                            release = runner.release
                            runs.append(
                                {
                                    "label": stored["label"],
                                    "start": start,
                                    "object": held,
                                    "eta_Nm": eta,
                                    "verdict": out.verdict.value,
                                    "reason": out.reason,
                                    "closure_index_pct": out.closure_index_pct,
                                    "contacts": canonical.contacts_per_finger(
                                        [c.link for c in out.contacts]
                                    ),
                                    "start_fingers": sorted(k for k, v in fingers.items() if v),
                                    "phase1_closure_index_pct": runner.phase1_closure_pct,
                                    "phase1_contacts": canonical.contacts_per_finger(
                                        runner.phase1_end_links
                                    ),
                                    "phase1_limit_excess_rad": None
                                    if end is None
                                    else round(limit_excess_rad(hand, end), 4),
                                    "phase1_move_rad": None
                                    if end is None
                                    else finger_moves(hand, q0, end),
                                    "release_force_closure": None
                                    if release is None
                                    else release["force_closure"]["touching"],
                                    "cpu_s": round(time.process_time() - t0, 3),
                                }
                            )
    return {"name": shape.name, "hand": hand_name, "runs": runs}


def print_shape(result: dict[str, Any]) -> None:
    """Held runs per start, object and eta, then each run's line."""
    runs = result["runs"]
    labels = sorted({r["label"] for r in runs})
    print(f"{result['name']}: {len(labels)} poses whose chosen set holds")
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in runs:
        groups.setdefault((r["start"], r["object"], r["eta_Nm"]), []).append(r)
    for (start, held, eta), group in groups.items():
        stable = sum(r["verdict"] == "stable" for r in group)
        past = sum(
            (r["phase1_limit_excess_rad"] or 0.0) > LIMIT_EXCESS_TOLERANCE_RAD for r in group
        )
        print(
            f"  start {start:6s} object {held:6s} eta {eta:.3f} N m: {stable}/{len(group)} held, "
            f"{past} with a joint past its range at the end of phase 1"
        )
    for r in runs:
        moved = r["phase1_move_rad"] or {}
        fingers = " ".join(f"{k[:2]}{v:.2f}" for k, v in moved.items())
        touching = " ".join(f"{k[:2]}{v}" for k, v in r["phase1_contacts"].items() if v)
        print(
            f"    {r['label']:16s} {r['start']:6s} {r['object']:6s} {r['eta_Nm']:.3f} "
            f"{r['verdict']:10s} phase 1 end: CI {r['phase1_closure_index_pct'] or 0:5.1f} "
            f"moved {fingers} touching {touching or 'none'} "
            f"past range {r['phase1_limit_excess_rad'] or 0:.2f}; {r['reason']}"
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="a reachable_contacts run")
    parser.add_argument("--hand", default=DEFAULT_HAND, help="the hand file of that run")
    parser.add_argument("--shapes", nargs="+", help="shape names (default: all in the data)")
    parser.add_argument(
        "--eta", type=float, nargs="+", default=list(ETA_MAX_NM), help="constant eta, N m"
    )
    parser.add_argument("--start", nargs="+", choices=STARTS, default=list(STARTS))
    parser.add_argument("--object", nargs="+", choices=OBJECTS, default=list(OBJECTS))
    parser.add_argument("--json", type=Path, help="write the runs here (.gz: gzipped)")
    args = parser.parse_args(argv)
    max_eta = load_hand(args.hand).max_eta_Nm
    for eta in args.eta:  # 0.934 is the motor's 0.93396 rounded, as synergy_statics gives it
        if not 0.0 <= eta <= round(max_eta, 3):
            parser.error(f"--eta {eta}: outside 0..{max_eta:.3f} N m, the hand's motor")
    etas_Nm = [min(eta, max_eta) for eta in args.eta]
    with gzip.open(args.data, "rt") if args.data.suffix == ".gz" else open(args.data) as f:
        stored = json.load(f)
    names = args.shapes or [s["name"] for s in stored]
    missing = set(names) - {s["name"] for s in stored}
    if missing:
        parser.error(f"--shapes: not in {args.data}: {', '.join(sorted(missing))}")
    t0 = time.process_time()
    results = []
    for record in stored:
        if record["name"] in names:
            result = run_shape(record, args.hand, etas_Nm, args.start, args.object)
            print_shape(result)
            results.append(result)
    print(f"CPU {time.process_time() - t0:.1f} s")
    if args.json:
        canonical.save_results(args.json, results)


if __name__ == "__main__":
    main()
