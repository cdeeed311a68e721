"""Trial throughput levers against a fixed reference set: verdict agreement and CPU seconds.

The reference set is the paper campaign's first-stage poses of the four presets, taken in the
campaign's order, infeasible starts skipped, until ``--per-object`` feasible attempts per preset
(100 by default: 400 in all). It is run once with the trial settings of ``paper.yaml`` as they
were when the set was made, and stored (``benchmarks/data/throughput_reference.json``, keys in
docs/campaigns.md). A set describes the hand it was made with (its name and file SHA-256 are in
the file since issue 13's default hand); the sets of older hands are kept in subfolders of
``benchmarks/data/`` and are run with ``--reference FOLDER/throughput_reference.json`` and, for
the one before the fourth pass, ``--hand benchmarks/data/hands/before_fourth_pass.yaml``. Each
lever is a named variant of the trial run on the same poses:

    .venv/bin/python benchmarks/throughput.py reference            # build the stored set (once)
    .venv/bin/python benchmarks/throughput.py compare step_2ms     # one lever against it
    .venv/bin/python benchmarks/throughput.py compare --list       # the variants
    .venv/bin/python benchmarks/throughput.py setup-share          # the world set-up's share

A variant agrees when its verdict equals the reference's; agreeing stable attempts must also
keep CI within 2 points and NF within max(1 N, 10 %) (issue 17). Costs are CPU seconds of the
worker process (``time.process_time`` around each attempt), which other jobs on the machine
disturb far less than wall time. Prints figures; it asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
REFERENCE = HERE / "data" / "throughput_reference.json"
PRESETS = ("cup", "plate", "pot", "colander")
CI_TOLERANCE_PCT = 2.0
NF_TOLERANCE_N = 1.0
NF_TOLERANCE_REL = 0.10


@dataclass(frozen=True)
class Variant:
    """One lever: changes to the trial settings (``timing`` and ``early_stop`` fields) and,
    optionally, to the object's decomposition (CoACD ``threshold``)."""

    about: str
    timing: dict[str, Any] = field(default_factory=dict)
    early_stop: dict[str, Any] = field(default_factory=dict)
    decomposition_threshold: float | None = None


# Settings of the reference (paper.yaml before issue 17): written out so that a later change of
# paper.yaml's defaults does not silently change the reference variant.
REFERENCE_TIMING = {
    "time_step_s": 0.001,
    "solver_iterations": 50,
}
REFERENCE_EARLY_STOP = {"enabled": True}

VARIANTS: dict[str, Variant] = {
    "reference": Variant("the reference settings again (determinism check)"),
    "step_2ms": Variant("2 ms physics step", timing={"time_step_s": 0.002}),
    "iterations_30": Variant("30 solver iterations", timing={"solver_iterations": 30}),
    "collision_groups": Variant(
        "collision groups: the hand's links pair with the object only (broadphase), hand first",
        timing={"collision_groups": True, "collision_groups_order": "hand_first"},
    ),
    "collision_groups_creation_order": Variant(
        "collision groups given in the bodies' creation order",
        timing={"collision_groups": True, "collision_groups_order": "creation"},
    ),
    "decomposition_0.08": Variant(
        "CoACD threshold 0.08 (fewer, larger parts)", decomposition_threshold=0.08
    ),
    "phase1_rest": Variant(
        "phase 1 ends at rest: torque final, joints and object still for 0.5 s",
        early_stop={"phase1_at_rest": True},
    ),
    "phase1_rest_1s": Variant(
        "phase 1 ends at rest: torque final, joints and object still for 1 s",
        early_stop={"phase1_at_rest": True, "phase1_settle_window_s": 1.0},
    ),
    "step_2ms_phase1_rest": Variant(
        "2 ms step and phase 1 at rest (0.5 s)",
        timing={"time_step_s": 0.002},
        early_stop={"phase1_at_rest": True},
    ),
    "step_2ms_phase1_rest_groups": Variant(
        "2 ms step, phase 1 at rest (0.5 s), collision groups (hand first, as first accepted)",
        timing={
            "time_step_s": 0.002,
            "collision_groups": True,
            "collision_groups_order": "hand_first",
        },
        early_stop={"phase1_at_rest": True},
    ),
}
# The settings paper.yaml accepted in the first round of issue 17 (collision groups given hand
# first, as they were then), and levers on top of them.
ACCEPTED_TIMING = {
    "time_step_s": 0.002,
    "collision_groups": True,
    "collision_groups_order": "hand_first",
}
CREATION_ORDER = {"collision_groups_order": "creation"}
ACCEPTED_EARLY_STOP = {"phase1_at_rest": True}
VARIANTS |= {
    "accepted_p1_window_0.25": Variant(
        "accepted, phase-1 rest window 0.25 s with the creep bounds halved (the same creep rate)",
        timing=ACCEPTED_TIMING,
        early_stop=ACCEPTED_EARLY_STOP
        | {"phase1_settle_window_s": 0.25, "phase1_creep_rad": 0.0025, "phase1_creep_m": 0.0005},
    ),
    "accepted_p2_window_0.25": Variant(
        "accepted, phase-2 rest window 0.25 s",
        timing=ACCEPTED_TIMING,
        early_stop=ACCEPTED_EARLY_STOP | {"settle_window_s": 0.25},
    ),
    "accepted_iterations_30": Variant(
        "accepted, 30 solver iterations",
        timing=ACCEPTED_TIMING | {"solver_iterations": 30},
        early_stop=ACCEPTED_EARLY_STOP,
    ),
    "accepted_drop_20mm": Variant(
        "accepted, surely dropped after a 20 mm fall (still out of reach and falling)",
        timing=ACCEPTED_TIMING,
        early_stop=ACCEPTED_EARLY_STOP | {"fall_drop_m": 0.02},
    ),
    "accepted_check_0.02": Variant(
        "accepted, the early-stop tests every 20 ms instead of 50 ms",
        timing=ACCEPTED_TIMING,
        early_stop=ACCEPTED_EARLY_STOP | {"check_period_s": 0.02},
    ),
    "accepted_creation_order": Variant(
        "accepted with the collision groups in creation order (paper.yaml since round 2)",
        timing=ACCEPTED_TIMING | CREATION_ORDER,
        early_stop=ACCEPTED_EARLY_STOP,
    ),
    "accepted_creation_order_step_2.5ms": Variant(
        "accepted with the collision groups in creation order and a 2.5 ms step",
        timing=ACCEPTED_TIMING | CREATION_ORDER | {"time_step_s": 0.0025},
        early_stop=ACCEPTED_EARLY_STOP,
    ),
    "accepted_step_2.5ms_p1_window_0.25": Variant(
        "accepted with a 2.5 ms step and the phase-1 window of 0.25 s (creep bounds halved)",
        timing=ACCEPTED_TIMING | {"time_step_s": 0.0025},
        early_stop=ACCEPTED_EARLY_STOP
        | {"phase1_settle_window_s": 0.25, "phase1_creep_rad": 0.0025, "phase1_creep_m": 0.0005},
    ),
    "accepted_step_2.5ms": Variant(
        "accepted with a 2.5 ms step",
        timing=ACCEPTED_TIMING | {"time_step_s": 0.0025},
        early_stop=ACCEPTED_EARLY_STOP,
    ),
}
# Fourth round: per-step costs on top of the campaign files' settings (creation order).
CAMPAIGN_TIMING = ACCEPTED_TIMING | CREATION_ORDER
VARIANTS |= {
    f"accepted_residual_{r:g}": Variant(
        f"accepted, solver stops once its residual is below {r:g} (PyBullet's default 1e-7)",
        timing=CAMPAIGN_TIMING | {"solver_residual_threshold": r},
        early_stop=ACCEPTED_EARLY_STOP,
    )
    for r in (1e-5, 1e-4, 1e-3)
}
VARIANTS |= {
    f"accepted_breaking_{1000 * b:g}mm": Variant(
        f"accepted, contact breaking threshold {1000 * b:g} mm (Bullet's default 20 mm)",
        timing=CAMPAIGN_TIMING | {"contact_breaking_threshold_m": b},
        early_stop=ACCEPTED_EARLY_STOP,
    )
    for b in (0.005, 0.002)
}
VARIANTS |= {
    f"accepted_residual_{r:g}_breaking_5mm": Variant(
        f"accepted, solver residual threshold {r:g} and contact breaking threshold 5 mm",
        timing=CAMPAIGN_TIMING
        | {"solver_residual_threshold": r, "contact_breaking_threshold_m": 0.005},
        early_stop=ACCEPTED_EARLY_STOP,
    )
    for r in (1e-4, 1e-3)
}
VARIANTS |= {
    f"accepted_hull_cap_{cap}": Variant(
        f"accepted, at most {cap} vertices per convex part of the object",
        timing=CAMPAIGN_TIMING | {"hull_vertex_cap": cap},
        early_stop=ACCEPTED_EARLY_STOP,
    )
    for cap in (32, 16)
}
VARIANTS |= {
    f"accepted_residual_1e-4_hull_cap_{cap}": Variant(
        f"accepted, solver residual threshold 1e-4 and at most {cap} vertices per convex part",
        timing=CAMPAIGN_TIMING | {"solver_residual_threshold": 1e-4, "hull_vertex_cap": cap},
        early_stop=ACCEPTED_EARLY_STOP,
    )
    for cap in (32, 16)
}
VARIANTS["accepted_residual_1e-4_breaking_5mm_hull_cap_32"] = Variant(
    "accepted, solver residual threshold 1e-4, contact breaking threshold 5 mm, at most 32"
    " vertices per convex part",
    timing=CAMPAIGN_TIMING
    | {
        "solver_residual_threshold": 1e-4,
        "contact_breaking_threshold_m": 0.005,
        "hull_vertex_cap": 32,
    },
    early_stop=ACCEPTED_EARLY_STOP,
)
VARIANTS["accepted_residual_1e-4_step_2.5ms"] = Variant(
    "accepted, solver residual threshold 1e-4 and a 2.5 ms step (blocked by the twin cell's FRI"
    " period)",
    timing=CAMPAIGN_TIMING | {"solver_residual_threshold": 1e-4, "time_step_s": 0.0025},
    early_stop=ACCEPTED_EARLY_STOP,
)
# Fifth round: the rest windows and the solver's iterations, on top of the campaign files'
# settings (residual threshold 1e-4); the creep bounds of phase 1 are kept as they are.
ACCEPTED_RESIDUAL_TIMING = CAMPAIGN_TIMING | {"solver_residual_threshold": 1e-4}
VARIANTS |= {
    f"accepted_residual_1e-4_p1_window_{w:g}": Variant(
        f"accepted (residual 1e-4), phase-1 rest window {w:g} s (creep bounds unchanged)",
        timing=ACCEPTED_RESIDUAL_TIMING,
        early_stop=ACCEPTED_EARLY_STOP | {"phase1_settle_window_s": w},
    )
    for w in (0.3, 0.25)
}
VARIANTS |= {
    f"accepted_residual_1e-4_p2_window_{w:g}": Variant(
        f"accepted (residual 1e-4), phase-2 rest window {w:g} s",
        timing=ACCEPTED_RESIDUAL_TIMING,
        early_stop=ACCEPTED_EARLY_STOP | {"settle_window_s": w},
    )
    for w in (0.3, 0.25)
}
VARIANTS["accepted_residual_1e-4_windows_0.25"] = Variant(
    "accepted (residual 1e-4), rest windows of 0.25 s in phase 1 and in phase 2",
    timing=ACCEPTED_RESIDUAL_TIMING,
    early_stop=ACCEPTED_EARLY_STOP | {"phase1_settle_window_s": 0.25, "settle_window_s": 0.25},
)
VARIANTS |= {
    f"accepted_residual_1e-4_iterations_{n}": Variant(
        f"accepted (residual 1e-4), {n} solver iterations at most",
        timing=ACCEPTED_RESIDUAL_TIMING | {"solver_iterations": n},
        early_stop=ACCEPTED_EARLY_STOP,
    )
    for n in (40, 30)
}
VARIANTS["accepted_creation_order_again"] = Variant(
    "the campaign files' settings again, run beside the fourth round's variants (same load)",
    timing=CAMPAIGN_TIMING,
    early_stop=ACCEPTED_EARLY_STOP,
)


def trial_settings(variant: Variant) -> Any:
    """The reference's trial settings with the variant's changes on top."""
    from sim_twin.trial_settings import EarlyStop, TrialSettings, TrialTiming

    base = TrialSettings()
    timing = base.timing.model_dump() | REFERENCE_TIMING | variant.timing
    early = base.early_stop.model_dump() | REFERENCE_EARLY_STOP | variant.early_stop
    return TrialSettings(timing=TrialTiming(**timing), early_stop=EarlyStop(**early))


def load_trial_object(name: str, threshold: float | None) -> Any:
    """A preset with the default decomposition, or with CoACD at another threshold."""
    from descriptions.objects import load_object

    if threshold is None:
        return load_object(name)
    from descriptions.objects.decomposition import DecompositionSettings

    return load_object(name, settings=DecompositionSettings(threshold=threshold))


def load_run_hand(hand_file: Path | None) -> Any:
    """The hand a run uses: the default one, or the file given with ``--hand``."""
    from sim_twin.hand_config import load_hand

    return load_hand(hand_file or "softhand")


def hand_record(hand_file: Path | None) -> dict[str, str | None]:
    """Which hand a set is made with (as the grasp database keys it): stored data describes
    that hand only."""
    from planner.campaign_setup import hand_record as db_hand_record

    record = db_hand_record(hand_file or "softhand")
    return {
        "name": record.name,
        "sha256": record.sha256,
        "file": None if hand_file is None else str(hand_file),
    }


def _hand_text(record: dict) -> str:
    return f"{record['name']} {record['sha256'][:12]}" + (
        f" ({record['file']})" if record.get("file") else ""
    )


def hand_mismatch(
    recorded: dict | None, current: dict, what: str, other: str = "the hand now"
) -> str | None:
    """One line when ``what`` was made with another hand than ``current`` (or says nothing)."""
    if recorded is None:
        return f"{what} records no hand (made before hands were); {other}: {_hand_text(current)}"
    if recorded["sha256"] != current["sha256"]:
        return (
            f"{what} was made with hand {_hand_text(recorded)}, not with {other},"
            f" {_hand_text(current)} (see --hand)"
        )
    return None


_WORKER_RUNNERS: dict[tuple[str, str, Path | None], Any] = {}


def _runner(variant_name: str, object_name: str, hand_file: Path | None) -> Any:
    key = (variant_name, object_name, hand_file)
    if key not in _WORKER_RUNNERS:
        import sim_twin  # noqa: F401  (quiet PyBullet import)
        from sim_twin.trial import TrialRunner

        variant = VARIANTS[variant_name]
        obj = load_trial_object(object_name, variant.decomposition_threshold)
        hand = load_run_hand(hand_file)
        _WORKER_RUNNERS[key] = TrialRunner(hand, obj, trial_settings(variant))
    return _WORKER_RUNNERS[key]


def run_chunk(
    variant_name: str, object_name: str, items: list[dict], hand_file: Path | None = None
) -> list[dict]:
    """Worker side: run the attempts of one chunk and time each in CPU seconds."""
    runner = _runner(variant_name, object_name, hand_file)
    rows = []
    phase_ends: list[tuple[int, str]] = []  # (steps at the end, how it ended), per phase
    run_phase = type(runner)._run_phase

    def watched(*args: Any, **kwargs: Any) -> Any:
        steps, ending = run_phase(runner, *args, **kwargs)
        phase_ends.append((steps, ending.value))
        return steps, ending

    runner._run_phase = watched
    for item in items:
        phase_ends.clear()
        cpu0 = time.process_time()
        outcome = runner.run(np.array(item["T_O_P"], dtype=float))
        cpu_s = time.process_time() - cpu0
        rows.append(
            {
                "object": object_name,
                "point": item["point"],
                "roll": item["roll"],
                "verdict": outcome.verdict.value,
                "ci_pct": outcome.closure_index_pct,
                "nf_N": outcome.net_force_N,
                "steps": outcome.physics_steps,
                "sim_s": outcome.sim_time_s,
                "cpu_s": cpu_s,
                "wall_s": outcome.wall_time_s,
                "ended_early": outcome.ended_early,
                "speed_mps": outcome.object_final_speed_mps,
                "displacement_m": outcome.object_displacement_m,
                "reason": outcome.reason,
                "phase1_steps": phase_ends[0][0] if phase_ends else 0,
                "phase_endings": [e for _, e in phase_ends],
            }
        )
    return rows


def run_items(
    variant_name: str,
    items_by_object: dict[str, list[dict]],
    workers: int,
    chunk: int = 5,
    on_chunk: Any = None,
    hand_file: Path | None = None,
) -> tuple[list[dict], float]:
    """All attempts on ``workers`` spawned processes, the presets' chunks taken in turn.

    ``on_chunk(rows, wall_s)`` is called with the rows so far after every finished chunk, so a
    run cut short still leaves every finished attempt on disk.
    """
    import multiprocessing
    from concurrent.futures import as_completed

    per_object = [
        [(name, items[i : i + chunk]) for i in range(0, len(items), chunk)]
        for name, items in items_by_object.items()
    ]
    jobs = [job for turn in zip_longest_all(per_object) for job in turn]
    t0 = time.perf_counter()
    rows: list[dict] = []
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [
            pool.submit(run_chunk, variant_name, name, part, hand_file) for name, part in jobs
        ]
        for future in as_completed(futures):
            rows.extend(future.result())
            if on_chunk is not None:
                on_chunk(rows, time.perf_counter() - t0)
    return rows, time.perf_counter() - t0


def _row_key(row: dict) -> tuple[str, int, int]:
    return (row["object"], row["point"], row["roll"])


def zip_longest_all(lists: list[list]) -> list[list]:
    """Round-robin turns over lists of unequal length: [[a0, b0], [a1, b1], [a2], ...]."""
    longest = max((len(x) for x in lists), default=0)
    return [[x[i] for x in lists if i < len(x)] for i in range(longest)]


def feasible_items(
    per_object: int, hand_file: Path | None = None
) -> tuple[dict[str, list[dict]], dict[str, dict]]:
    """First ``per_object`` feasible first-stage poses of each preset, in the campaign's order.

    Feasibility is the trial's own start test (penetration deeper than its tolerance), made
    without stepping.
    """
    import sim_twin  # noqa: F401
    from planner.campaign_config import load_campaign
    from planner.campaign_setup import collision_sha256
    from planner.poses import campaign_points, point_poses
    from sim_twin.trial import PENETRATION_TOLERANCE_M, TrialRunner
    from sim_twin.world import close_world

    campaign = load_campaign("paper")
    hand = load_run_hand(hand_file)
    items: dict[str, list[dict]] = {}
    meta: dict[str, dict] = {}
    for name in PRESETS:
        obj = load_trial_object(name, None)
        points = campaign_points(obj.mesh, campaign)
        chosen: list[dict] = []
        skipped = 0
        with TrialRunner(hand, obj, trial_settings(VARIANTS["reference"])) as runner:
            for index in points.stage1:
                for roll, pose in enumerate(point_poses(points, int(index), campaign)):
                    if len(chosen) >= per_object:
                        break
                    client, twin, body, _ = runner.build_scene(pose)
                    try:
                        depth, _ = runner._deepest_penetration(client, twin, body)
                    finally:
                        close_world(client)
                    if depth > PENETRATION_TOLERANCE_M:
                        skipped += 1
                        continue
                    chosen.append({"point": int(index), "roll": roll, "T_O_P": pose.tolist()})
        items[name] = chosen
        meta[name] = {
            "mesh_sha256": obj.mesh_sha256,
            "collision_sha256": collision_sha256(obj.convex_parts),
            "convex_parts": len(obj.convex_parts),
            "infeasible_skipped": skipped,
        }
        print(f"{name}: {len(chosen)} feasible poses ({skipped} infeasible skipped)", flush=True)
    return items, meta


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "-C", str(HERE), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(HERE), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return out + ("+changes" if dirty else "")


def build_reference(args: argparse.Namespace) -> int:
    from planner.campaign_worker import engine_versions

    if args.poses is not None and args.poses.exists():
        items = json.loads(args.poses.read_text(encoding="utf-8"))
        meta = {}
    else:
        items, meta = feasible_items(args.per_object, args.hand)
    if not meta:
        meta = object_meta(list(items))
    poses = {(name, it["point"], it["roll"]): it["T_O_P"] for name, v in items.items() for it in v}
    commit = _commit()
    hand = hand_record(args.hand)
    args.reference.parent.mkdir(parents=True, exist_ok=True)

    def write(rows: list[dict], wall_s: float, complete: bool = False) -> None:
        for row in rows:
            row["T_O_P"] = poses[(row["object"], row["point"], row["roll"])]
        data = {
            "format": 1,
            "complete": complete,
            "made_with": {
                "commit": commit,
                "hand": hand,
                "versions": engine_versions(),
                "trial_settings": trial_settings(VARIANTS["reference"]).model_dump(mode="json"),
                "campaign": "paper",
                "per_object": args.per_object,
                "workers": args.workers,
                "wall_s": wall_s,
                "load_average": os.getloadavg(),
            },
            "objects": meta,
            "attempts": sorted(rows, key=lambda r: (r["object"], r["point"], r["roll"])),
        }
        tmp = args.reference.with_suffix(".tmp")
        tmp.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
        tmp.replace(args.reference)

    rows, wall_s = run_items("reference", items, args.workers, on_chunk=write, hand_file=args.hand)
    write(rows, wall_s, complete=True)
    print(f"wrote {args.reference}: {len(rows)} attempts in {wall_s:.0f} s wall")
    summarise("reference", rows, rows)
    return 0


def merge(args: argparse.Namespace) -> int:
    """Add the attempts of reference files made in parallel (same settings) to the reference."""
    data = json.loads(args.reference.read_text(encoding="utf-8"))
    rows = {(r["object"], r["point"], r["roll"]): r for r in data["attempts"]}
    for path in args.parts:
        part = json.loads(path.read_text(encoding="utf-8"))
        if part["made_with"]["trial_settings"] != data["made_with"]["trial_settings"]:
            print(f"{path}: other trial settings, not merged", file=sys.stderr)
            return 2
        for r in part["attempts"]:
            rows.setdefault((r["object"], r["point"], r["roll"]), r)
        data["made_with"].setdefault("merged", []).append(part["made_with"])
    data["attempts"] = [rows[k] for k in sorted(rows)]
    args.reference.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    print(f"{args.reference}: {len(rows)} attempts")
    return 0


def object_meta(names: list[str]) -> dict[str, dict]:
    """Identity of each preset's geometry as the reference simulated it."""
    from planner.campaign_setup import collision_sha256

    meta = {}
    for name in names:
        obj = load_trial_object(name, None)
        meta[name] = {
            "mesh_sha256": obj.mesh_sha256,
            "collision_sha256": collision_sha256(obj.convex_parts),
            "convex_parts": len(obj.convex_parts),
        }
    return meta


def _stable_within(a: dict, b: dict) -> tuple[bool, float, float]:
    d_ci = abs(b["ci_pct"] - a["ci_pct"])
    d_nf = abs(b["nf_N"] - a["nf_N"])
    ok = d_ci <= CI_TOLERANCE_PCT and d_nf <= max(NF_TOLERANCE_N, NF_TOLERANCE_REL * a["nf_N"])
    return ok, d_ci, d_nf


def summarise(name: str, ref_rows: list[dict], rows: list[dict]) -> dict:
    """Print and return agreement and cost of ``rows`` against the reference rows."""
    ref = {(r["object"], r["point"], r["roll"]): r for r in ref_rows}
    agree = 0
    disagreements = []
    out_of_tolerance = []
    max_ci = max_nf = 0.0
    per_object: dict[str, dict[str, float]] = {}
    for row in rows:
        key = (row["object"], row["point"], row["roll"])
        a = ref.get(key)
        if a is None:  # the reference has not reached this attempt (a partial reference)
            continue
        cost = per_object.setdefault(row["object"], {"n": 0, "cpu_ref": 0.0, "cpu": 0.0})
        cost["n"] += 1
        cost["cpu_ref"] += a["cpu_s"]
        cost["cpu"] += row["cpu_s"]
        if a["verdict"] != row["verdict"]:
            disagreements.append((a, row))
            continue
        agree += 1
        if a["verdict"] == "stable":
            ok, d_ci, d_nf = _stable_within(a, row)
            max_ci, max_nf = max(max_ci, d_ci), max(max_nf, d_nf)
            if not ok:
                out_of_tolerance.append((a, row))
    n = sum(int(v["n"]) for v in per_object.values())
    cpu_ref = sum(v["cpu_ref"] for v in per_object.values())
    cpu = sum(v["cpu"] for v in per_object.values())
    stable = sum(1 for r in rows if r["verdict"] == "stable")
    print(
        f"\n{name}: {VARIANTS[name].about if name in VARIANTS else ''}\n"
        f"  verdicts agree on {agree} of {n} ({100.0 * agree / max(n, 1):.2f} %); "
        f"{stable} stable; agreeing stable out of CI/NF tolerance: {len(out_of_tolerance)} "
        f"(max |dCI| {max_ci:.2f} points, max |dNF| {max_nf:.2f} N)\n"
        f"  CPU s per attempt: {cpu / max(n, 1):.3f} (reference {cpu_ref / max(n, 1):.3f}), "
        f"speed-up {cpu_ref / max(cpu, 1e-9):.2f}x; "
        f"mean physics steps {np.mean([r['steps'] for r in rows]):.0f}"
    )
    for obj_name, v in per_object.items():
        print(
            f"    {obj_name:<9} {v['n']:3.0f} attempts  CPU s/attempt {v['cpu'] / v['n']:.3f}"
            f"  (reference {v['cpu_ref'] / v['n']:.3f})"
        )
    for a, b in disagreements:
        print(
            f"  disagreement {a['object']} p{a['point']} r{a['roll']}: reference {a['verdict']}"
            f" ({a['reason'] or 'held'}; speed {a['speed_mps']:.4f} m/s, moved"
            f" {1000 * a['displacement_m']:.0f} mm, {a['sim_s']:.2f} s) -> {b['verdict']}"
            f" ({b['reason'] or 'held'}; speed {b['speed_mps'] or 0:.4f} m/s, moved"
            f" {1000 * (b['displacement_m'] or 0):.0f} mm, {b['sim_s']:.2f} s)"
        )
    for a, b in out_of_tolerance:
        print(
            f"  out of tolerance {a['object']} p{a['point']} r{a['roll']}: CI"
            f" {a['ci_pct']:.1f} -> {b['ci_pct']:.1f} %, NF {a['nf_N']:.2f} -> {b['nf_N']:.2f} N"
        )
    return {
        "variant": name,
        "attempts": n,
        "agree": agree,
        "disagreements": [
            {k: (a[k], b[k]) for k in ("object", "point", "roll", "verdict", "reason")}
            for a, b in disagreements
        ],
        "out_of_tolerance": len(out_of_tolerance),
        "max_dci_pct": max_ci,
        "max_dnf_N": max_nf,
        "cpu_s_per_attempt": cpu / max(n, 1),
        "reference_cpu_s_per_attempt": cpu_ref / max(n, 1),
    }


def compare(args: argparse.Namespace) -> int:
    if args.list:
        for name, v in VARIANTS.items():
            print(f"{name:<28} {v.about}")
        return 0
    ref_rows: list[dict] | None = None
    items: dict[str, list[dict]] = {}
    commit = _commit()
    hand = hand_record(args.hand)
    if args.reference.exists():
        data = json.loads(args.reference.read_text(encoding="utf-8"))
        ref_rows = data["attempts"]
        for row in ref_rows:
            items.setdefault(row["object"], []).append(
                {"point": row["point"], "roll": row["roll"], "T_O_P": row["T_O_P"]}
            )
        print(f"reference: {len(ref_rows)} attempts, made at {data['made_with']['commit']}")
        warning = hand_mismatch(data["made_with"].get("hand"), hand, "the reference")
        if warning:
            print(f"WARNING: {warning}")
    if args.poses is not None and args.poses.exists():  # the reference's poses, cached
        items = json.loads(args.poses.read_text(encoding="utf-8"))
    elif not items:  # the same poses, chosen again; compare later with `report`
        print(f"no {args.reference.name} yet: choosing the same poses again")
        items, _ = feasible_items(args.per_object, args.hand)
        if args.poses is not None:
            args.poses.write_text(json.dumps(items), encoding="utf-8")
    if args.objects:
        items = {k: v for k, v in items.items() if k in args.objects}
    if args.limit:
        items = {k: v[: args.limit] for k, v in items.items()}
    print(f"load average now {os.getloadavg()[0]:.1f}")
    for name in args.variants:
        if name not in VARIANTS:
            print(f"unknown variant {name!r} (see --list)", file=sys.stderr)
            return 2
        threshold = VARIANTS[name].decomposition_threshold
        if threshold is not None:  # decompose once here; workers read the disk cache
            for obj_name in items:
                obj = load_trial_object(obj_name, threshold)
                print(f"{obj_name}: {len(obj.convex_parts)} parts at threshold {threshold}")
        out = args.reference.parent / f"variant_{name}.json"
        done: list[dict] = []
        todo = items
        if args.resume and out.exists():  # keep the saved attempts, run only the others
            done = json.loads(out.read_text(encoding="utf-8"))["rows"]
            seen = {(r["object"], r["point"], r["roll"]) for r in done}
            todo = {
                k: [it for it in v if (k, it["point"], it["roll"]) not in seen]
                for k, v in items.items()
            }

        def save(
            rows: list[dict],
            wall_s: float,
            name: str = name,
            out: Path = out,
            done: list[dict] = done,
        ) -> None:
            if not args.save:
                return
            out.parent.mkdir(parents=True, exist_ok=True)
            saved = {
                "variant": name,
                "about": VARIANTS[name].about,
                "commit": commit,
                "hand": hand,
                "workers": args.workers,
                "wall_s": wall_s,
                "load_average": os.getloadavg(),
                "rows": sorted(done + rows, key=_row_key),
            }
            tmp = out.with_suffix(".tmp")
            tmp.write_text(json.dumps(saved, indent=1) + "\n", encoding="utf-8")
            tmp.replace(out)

        rows, wall_s = run_items(name, todo, args.workers, on_chunk=save, hand_file=args.hand)
        save(rows, wall_s)
        print(f"{name}: {len(rows)} attempts in {wall_s:.0f} s wall on {args.workers} workers")
        if ref_rows is not None:
            summarise(name, ref_rows, rows)
    return 0


def report(args: argparse.Namespace) -> int:
    """Every saved variant against the reference, and the agreement table (Markdown)."""
    data = json.loads(args.reference.read_text(encoding="utf-8"))
    ref_rows = data["attempts"]
    ref_hand = data["made_with"].get("hand")
    warning = hand_mismatch(ref_hand, hand_record(args.hand), "the reference")
    if warning:
        print(f"WARNING: {warning}")
    table = []
    for path in sorted(args.reference.parent.glob("variant_*.json")):
        saved = json.loads(path.read_text(encoding="utf-8"))
        other = ref_hand and hand_mismatch(
            saved.get("hand"), ref_hand, path.name, "the reference's"
        )
        if other:
            print(f"WARNING: {other}")
        result = summarise(saved["variant"], ref_rows, saved["rows"])
        table.append((saved, result))
    print(
        "\n| variant | attempts | verdicts agree | CI/NF out of tolerance | max dCI (points) "
        "| max dNF (N) | CPU s per attempt | speed-up | load |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for saved, r in table:
        print(
            f"| {saved['variant']} ({saved['about']}) | {r['attempts']} | {r['agree']} "
            f"({100.0 * r['agree'] / max(r['attempts'], 1):.1f} %) | {r['out_of_tolerance']} "
            f"| {r['max_dci_pct']:.2f} | {r['max_dnf_N']:.2f} | {r['cpu_s_per_attempt']:.3f} "
            f"(ref. {r['reference_cpu_s_per_attempt']:.3f}) "
            f"| {r['reference_cpu_s_per_attempt'] / max(r['cpu_s_per_attempt'], 1e-9):.2f}x "
            f"| {saved['load_average'][1]:.1f} |"
        )
    return 0


def setup_share(args: argparse.Namespace) -> int:
    """CPU seconds of building and closing a world: what reusing one could save at most."""
    data = json.loads(args.reference.read_text(encoding="utf-8"))
    import sim_twin  # noqa: F401
    from sim_twin.trial import TrialRunner
    from sim_twin.world import close_world

    hand = load_run_hand(args.hand)
    print("world set-up per attempt (build_scene + close), CPU s, median of 20:")
    for name in PRESETS:
        rows = [r for r in data["attempts"] if r["object"] == name][:20]
        obj = load_trial_object(name, None)
        costs = []
        with TrialRunner(hand, obj, trial_settings(VARIANTS["reference"])) as runner:
            for row in rows:
                cpu0 = time.process_time()
                client, *_ = runner.build_scene(np.array(row["T_O_P"]))
                close_world(client)
                costs.append(time.process_time() - cpu0)
        per_attempt = np.mean([r["cpu_s"] for r in data["attempts"] if r["object"] == name])
        setup = float(np.median(costs))
        print(
            f"  {name:<9} {setup:.4f} s of {per_attempt:.3f} s per attempt "
            f"({100 * setup / per_attempt:.1f} %)"
        )
    return 0


def profile(args: argparse.Namespace) -> int:
    """CPU seconds of an attempt by part: world set-up, start test, phase 1, phase 2, verdict.

    One process, the variant's settings, the first ``--limit`` attempts of each preset. The
    parts are timed by wrapping the trial's own methods, so what they call is theirs; inside
    the phases, ``cProfile`` splits stepping from the actuation and the rest checks.
    """
    import cProfile
    import pstats

    import sim_twin  # noqa: F401
    import sim_twin.trial as trial_module
    from sim_twin.trial import TrialRunner

    data = json.loads(args.reference.read_text(encoding="utf-8"))
    variant = VARIANTS[args.variant]
    parts: dict[str, float] = {}

    def timed(name: str, fn: Any) -> Any:
        def wrapper(*a: Any, **k: Any) -> Any:
            key = name
            if name == "phase":
                key = "phase 2" if a[6] else "phase 1"  # (self, client, ..., support_gone)
            t0 = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                parts[key] = parts.get(key, 0.0) + time.process_time() - t0

        return wrapper

    originals = {
        n: getattr(TrialRunner, n) for n in ("build_scene", "_deepest_penetration", "_run_phase")
    }
    TrialRunner.build_scene = timed("world set-up", originals["build_scene"])
    TrialRunner._deepest_penetration = timed("start test", originals["_deepest_penetration"])
    TrialRunner._run_phase = timed("phase", originals["_run_phase"])
    trial_module.close_world = timed("world close", trial_module.close_world)
    hand = load_run_hand(args.hand)
    total = 0.0
    n = 0
    profiler = cProfile.Profile()
    for name in args.objects or PRESETS:
        rows = [r for r in data["attempts"] if r["object"] == name][: args.limit]
        t_load = time.process_time()
        obj = load_trial_object(name, variant.decomposition_threshold)
        runner = TrialRunner(hand, obj, trial_settings(variant))
        parts["object load + runner (once per preset)"] = parts.get(
            "object load + runner (once per preset)", 0.0
        ) + (time.process_time() - t_load)
        for row in rows:
            cpu0 = time.process_time()
            if args.top:
                profiler.enable()
            runner.run(np.array(row["T_O_P"], dtype=float))
            if args.top:
                profiler.disable()
            total += time.process_time() - cpu0
            n += 1
        runner.close()
    print(f"{args.variant}: {n} attempts, {total / max(n, 1):.4f} CPU s per attempt")
    accounted = 0.0
    for key in ("world set-up", "start test", "phase 1", "phase 2", "world close"):
        value = parts.get(key, 0.0)
        accounted += value
        print(f"  {key:<14} {value / n:.4f} s  {100 * value / total:5.1f} %")
    rest = total - accounted
    print(f"  {'verdict':<14} {rest / n:.4f} s  {100 * rest / total:5.1f} %")
    once = parts["object load + runner (once per preset)"]
    print(f"  (object load and runner, once per preset, not in the above: {once:.2f} s in all)")
    if args.top:
        pstats.Stats(profiler).sort_stats("tottime").print_stats(args.top)
    return 0


def paired(args: argparse.Namespace) -> int:
    """CPU seconds of several variants on the same attempts, taken in turn in one process.

    Each attempt runs under every variant one after the other (the order turning round from
    one attempt to the next), so a change of the machine's load falls on all of them alike:
    on a shared machine the CPU seconds of one run and of another made minutes later differ by
    up to 25 % for the same settings. Prints CPU s per attempt and per physics step.
    """
    import sim_twin  # noqa: F401
    from sim_twin.trial import TrialRunner

    data = json.loads(args.reference.read_text(encoding="utf-8"))
    for name in args.variants:
        if name not in VARIANTS:
            print(f"unknown variant {name!r} (see compare --list)", file=sys.stderr)
            return 2
    hand = load_run_hand(args.hand)
    cpu = dict.fromkeys(args.variants, 0.0)
    steps = dict.fromkeys(args.variants, 0)
    n = 0
    for obj_name in args.objects or PRESETS:
        rows = [r for r in data["attempts"] if r["object"] == obj_name][: args.limit]
        runners = {}
        for name in args.variants:
            variant = VARIANTS[name]
            obj = load_trial_object(obj_name, variant.decomposition_threshold)
            runners[name] = TrialRunner(hand, obj, trial_settings(variant))
        for i, row in enumerate(rows):
            turn = i % len(args.variants)
            for name in args.variants[turn:] + args.variants[:turn]:
                cpu0 = time.process_time()
                outcome = runners[name].run(np.array(row["T_O_P"], dtype=float))
                cpu[name] += time.process_time() - cpu0
                steps[name] += outcome.physics_steps
            n += 1
        for runner in runners.values():
            runner.close()
    first = args.variants[0]
    print(f"{n} attempts, load average now {os.getloadavg()[0]:.1f}")
    for name in args.variants:
        print(
            f"  {name:<40} {cpu[name] / n:.4f} CPU s per attempt, "
            f"{1e6 * cpu[name] / max(steps[name], 1):.0f} us per step, "
            f"{steps[name] / n:.0f} steps; {cpu[first] / max(cpu[name], 1e-9):.3f}x of {first}"
        )
    return 0


def _outcome_record(outcome: Any) -> str:
    """Everything an outcome holds but its wall time, as text: equal only if bit-identical."""
    data = outcome.to_json()
    data.pop("wall_time_s", None)
    return json.dumps(data, sort_keys=True)


def order_check(args: argparse.Namespace) -> int:
    """Whether a runner's reused connection changes any result: each attempt in a runner of
    its own, then all in one runner forwards and backwards; prints the mismatches."""
    import sim_twin  # noqa: F401
    from sim_twin.trial import TrialRunner

    data = json.loads(args.reference.read_text(encoding="utf-8"))
    variant = VARIANTS[args.variant]
    settings = trial_settings(variant)
    hand = load_run_hand(args.hand)
    checked = mismatched = 0
    for name in args.objects or PRESETS:
        rows = [r for r in data["attempts"] if r["object"] == name][: args.limit]
        poses = [np.array(r["T_O_P"], dtype=float) for r in rows]
        obj = load_trial_object(name, variant.decomposition_threshold)
        alone = []
        for pose in poses:
            with TrialRunner(hand, obj, settings) as runner:
                alone.append(_outcome_record(runner.run(pose)))
        with TrialRunner(hand, obj, settings) as runner:
            forwards = [_outcome_record(runner.run(pose)) for pose in poses]
            backwards = [_outcome_record(runner.run(pose)) for pose in reversed(poses)][::-1]
        for row, a, f, b in zip(rows, alone, forwards, backwards, strict=True):
            checked += 1
            if not a == f == b:
                mismatched += 1
                print(f"  {name} p{row['point']} r{row['roll']}: results differ")
        print(f"{name}: {len(rows)} attempts checked", flush=True)
    print(f"{args.variant}: {checked} attempts, {mismatched} not bit-identical")
    return 0


IDENTICAL_KEYS = (
    "verdict",
    "ci_pct",
    "nf_N",
    "steps",
    "speed_mps",
    "displacement_m",
    "reason",
    "phase1_steps",
    "phase_endings",
)


def identical(args: argparse.Namespace) -> int:
    """Whether the code now gives a saved variant run's results to the last bit.

    Runs the variant again on the saved run's attempts (``--limit`` per preset) and prints
    every attempt whose verdict, CI, NF, step counts, final speed, displacement or reason is
    not exactly equal (floats compared with ``==``), then CPU s per attempt and per step of
    both runs (the saved one was measured at another time and load).
    """
    saved_path = args.reference.parent / f"variant_{args.variant}.json"
    saved = json.loads(saved_path.read_text(encoding="utf-8"))
    ref = json.loads(args.reference.read_text(encoding="utf-8"))
    hand = hand_record(args.hand)
    if saved.get("hand") is not None and saved["hand"]["sha256"] != hand["sha256"]:
        print(f"refused: {hand_mismatch(saved['hand'], hand, saved_path.name)}", file=sys.stderr)
        return 2
    if saved.get("hand") is None:
        print(f"WARNING: {hand_mismatch(None, hand, saved_path.name)}")
    poses = {_row_key(r): r["T_O_P"] for r in ref["attempts"]}
    items: dict[str, list[dict]] = {}
    for row in saved["rows"]:
        items.setdefault(row["object"], []).append(
            {"point": row["point"], "roll": row["roll"], "T_O_P": poses[_row_key(row)]}
        )
    if args.limit:
        items = {k: v[: args.limit] for k, v in items.items()}
    print(f"load average now {os.getloadavg()[0]:.1f}", flush=True)
    rows, wall_s = run_items(args.variant, items, args.workers, hand_file=args.hand)
    old = {_row_key(r): r for r in saved["rows"]}
    differing = 0
    for row in sorted(rows, key=_row_key):
        before = old[_row_key(row)]
        keys = [k for k in IDENTICAL_KEYS if k in before and before[k] != row[k]]
        if keys:
            differing += 1
            print(f"  {row['object']} p{row['point']} r{row['roll']} differs in {', '.join(keys)}")
    cpu = sum(r["cpu_s"] for r in rows)
    steps = sum(r["steps"] for r in rows)
    cpu_old = sum(old[_row_key(r)]["cpu_s"] for r in rows)
    print(
        f"{args.variant}: {len(rows)} attempts, {differing} not identical to {saved_path.name}"
        f" (commit {saved['commit']}); {wall_s:.0f} s wall on {args.workers} workers, load"
        f" average now {os.getloadavg()[0]:.1f}\n  CPU s per attempt {cpu / len(rows):.4f}"
        f" ({1e6 * cpu / steps:.0f} us per step); saved run {cpu_old / len(rows):.4f}"
        f" ({1e6 * cpu_old / steps:.0f} us per step, load {saved['load_average'][1]:.1f})"
    )
    return 0


def trace(args: argparse.Namespace) -> int:
    """One attempt under several variants: verdict, CI, NF, how it ended, and NF over time.

    For tracing a disagreement or an NF out of tolerance: ``--shift-um`` also runs each variant
    with the palm moved by that much along its normal, to show how much NF moves for a change
    no setting makes. Prints figures; it asserts nothing.
    """
    import sim_twin  # noqa: F401
    from sim_twin.trial import TrialRunner, link_contact_forces, net_force
    from sim_twin.world import contact_points

    data = json.loads(args.reference.read_text(encoding="utf-8"))
    row = next(
        r
        for r in data["attempts"]
        if (r["object"], r["point"], r["roll"]) == (args.object, args.point, args.roll)
    )
    print(
        f"reference row: {row['verdict']} CI {row['ci_pct']:.2f} NF {row['nf_N']:.2f} N,"
        f" {row['sim_s']:.3f} s"
    )
    hand = load_run_hand(args.hand)
    obj = load_trial_object(args.object, None)
    for name in args.variants:
        for shift_um in sorted({0.0, *args.shift_um}):
            pose = np.array(row["T_O_P"], dtype=float)
            pose[:3, 3] -= pose[:3, 2] * shift_um * 1e-6  # along the palm normal, outwards
            series: list[tuple[float, float, str]] = []
            with TrialRunner(hand, obj, trial_settings(VARIANTS[name])) as runner:
                frame = runner._frame

                def spy(
                    client: int,
                    twin: Any,
                    body: int,
                    t: float,
                    present: bool,
                    series: list = series,
                    frame: Any = frame,
                ) -> Any:
                    points = [c for c in contact_points(client, twin.body, body) if c.link_a != -1]
                    nf = net_force(link_contact_forces(points), obj.mass_kg)
                    links = sorted({twin.link_names[c.link_a] for c in points})
                    series.append((t, nf, ",".join(links)))
                    return frame(client, twin, body, t, present)

                runner._frame = spy
                out = runner.run(pose, record=lambda _f: None, record_every_s=args.every_s)
            print(
                f"{name} shift {shift_um:g} um: {out.verdict.value} CI {out.closure_index_pct:.2f}"
                f" NF {out.net_force_N or 0:.2f} N, {out.sim_time_s:.3f} s, moved"
                f" {1000 * (out.object_displacement_m or 0):.1f} mm"
            )
            if args.series:
                for t, nf, links in series:
                    print(f"    t {t:.2f} s  NF {nf:6.2f} N  {links}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", type=Path, default=REFERENCE)
    sub = parser.add_subparsers(dest="command", required=True)
    ref = sub.add_parser("reference", help="build and store the reference set")
    ref.add_argument("--per-object", type=int, default=100)
    ref.add_argument("--workers", type=int, default=2)
    ref.add_argument("--poses", type=Path, default=None, help="the chosen poses, cached")
    cmp_ = sub.add_parser("compare", help="run variants on the stored set")
    cmp_.add_argument("variants", nargs="*")
    cmp_.add_argument("--list", action="store_true")
    cmp_.add_argument("--workers", type=int, default=2)
    cmp_.add_argument("--objects", nargs="*", default=None)
    cmp_.add_argument("--limit", type=int, default=0, help="first N attempts per object only")
    cmp_.add_argument("--per-object", type=int, default=100, help="without a stored reference")
    cmp_.add_argument("--resume", action="store_true", help="keep saved attempts, run the rest")
    cmp_.add_argument(
        "--poses", type=Path, default=None, help="without a stored reference: cache the poses here"
    )
    cmp_.add_argument(
        "--save", action="store_true", help="write variant_<variant>.json beside the reference file"
    )
    sub.add_parser("setup-share", help="CPU cost of building a world per attempt")
    sub.add_parser("report", help="saved variants against the reference, as a table")
    prf = sub.add_parser("profile", help="CPU of an attempt by part, one process")
    prf.add_argument("variant", nargs="?", default="accepted_creation_order")
    prf.add_argument("--limit", type=int, default=10, help="attempts per preset")
    prf.add_argument("--objects", nargs="*", default=None)
    prf.add_argument(
        "--top",
        type=int,
        default=0,
        help="cProfile entries to print (0: none; the parts then lack its overhead)",
    )
    par = sub.add_parser("paired", help="CPU of variants on the same attempts, in turn")
    par.add_argument("variants", nargs="+")
    par.add_argument("--limit", type=int, default=5, help="attempts per preset")
    par.add_argument("--objects", nargs="*", default=None)
    odr = sub.add_parser("order-check", help="a reused connection against a new one per attempt")
    odr.add_argument("variant", nargs="?", default="accepted_creation_order")
    odr.add_argument("--limit", type=int, default=5, help="attempts per preset")
    odr.add_argument("--objects", nargs="*", default=None)
    trc = sub.add_parser("trace", help="one attempt under several variants, NF over time")
    trc.add_argument("object")
    trc.add_argument("point", type=int)
    trc.add_argument("roll", type=int)
    trc.add_argument("variants", nargs="+")
    trc.add_argument("--shift-um", type=float, nargs="*", default=[], help="palm shifts, um")
    trc.add_argument("--series", action="store_true", help="print NF over time")
    trc.add_argument("--every-s", type=float, default=0.1, help="time between NF samples")
    idn = sub.add_parser("identical", help="a saved variant run again: bit-identical or not")
    idn.add_argument("variant")
    idn.add_argument("--limit", type=int, default=0, help="first N attempts per preset only")
    idn.add_argument("--workers", type=int, default=2)
    mrg = sub.add_parser("merge", help="add reference files made in parallel to the reference")
    mrg.add_argument("parts", nargs="+", type=Path)
    for command in sub.choices.values():
        command.add_argument(
            "--hand", type=Path, default=None, help="hand config YAML (default: the default hand)"
        )
    args = parser.parse_args()
    try:
        hand_record(args.hand)
    except ValueError as exc:  # the config loader's errors name the file and the field
        print(f"--hand: {exc}", file=sys.stderr)
        return 2
    if args.command == "reference":
        return build_reference(args)
    if args.command == "compare":
        return compare(args)
    if args.command == "report":
        return report(args)
    if args.command == "merge":
        return merge(args)
    if args.command == "profile":
        return profile(args)
    if args.command == "trace":
        return trace(args)
    if args.command == "paired":
        return paired(args)
    if args.command == "identical":
        return identical(args)
    if args.command == "order-check":
        return order_check(args)
    return setup_share(args)


if __name__ == "__main__":
    sys.exit(main())
