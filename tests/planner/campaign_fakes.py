"""Cheap stand-ins for the campaign machinery tests: a deterministic trial and a sphere.

The fake trial's verdict is a pure function of the palm pose (a hash of its bytes), so any
executor, any order and any resume must give the same rows; its cost is an optional sleep.
"""

from __future__ import annotations

import hashlib
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from planner.campaign_tasks import CampaignGeometry, TrialSpec
from sim_twin.outcome import Contact, TrialOutcome, Verdict


def pose_uniforms(T: np.ndarray) -> tuple[float, float, float]:
    """Three numbers in [0, 1) drawn from the pose's bytes (rounded against float noise)."""
    digest = hashlib.sha256(np.round(np.asarray(T, dtype=float), 9).tobytes()).digest()
    a, b, c = (int.from_bytes(digest[i : i + 8], "big") / 2**64 for i in (0, 8, 16))
    return a, b, c


def fake_verdict(T: np.ndarray, stable_fraction: float = 0.3) -> Verdict:
    u, _, _ = pose_uniforms(T)
    if u < stable_fraction:
        return Verdict.STABLE
    if u > 0.9:
        return Verdict.INFEASIBLE
    return Verdict.UNSTABLE


class FakeRunner:
    """Quacks like ``sim_twin.trial.TrialRunner``: ``run(T_O_P)`` and ``close()``."""

    def __init__(self, spec: TrialSpec) -> None:
        self.options = dict(spec.options)
        self.runs = 0
        marker = self.options.get("runner_marker_dir")
        if marker:  # lets a test count how many runners (PyBullet connections) were built
            Path(marker, f"runner-{os.getpid()}-{time.monotonic_ns()}").touch()

    def run(self, T_O_P: np.ndarray) -> TrialOutcome:
        self.runs += 1
        sleep_s = float(os.environ.get("FAKE_TRIAL_SLEEP_S", self.options.get("sleep_s", 0.0)))
        mark_dir = os.environ.get("FAKE_TRIAL_MARK_DIR")  # a file as each trial starts and ends
        name = hashlib.sha256(np.round(np.asarray(T_O_P, dtype=float), 9).tobytes()).hexdigest()
        if mark_dir:
            Path(mark_dir, f"started-{name}").touch()
        if sleep_s:
            time.sleep(sleep_s)
        if mark_dir:
            Path(mark_dir, f"ended-{name}").touch()
        u, v, w = pose_uniforms(T_O_P)
        crash_below = self.options.get("crash_below")
        if crash_below is not None and u < crash_below:
            raise ValueError("fake physics blew up")
        error_below = float(os.environ.get("FAKE_TRIAL_ERROR_BELOW", "0"))
        if u < error_below:  # the simulation itself failed (a broken hand file, say)
            return TrialOutcome(Verdict.ERROR, None, None, reason="fake physics returned NaN")
        verdict = fake_verdict(T_O_P, float(self.options.get("stable_fraction", 0.3)))
        if verdict is Verdict.INFEASIBLE:
            return TrialOutcome(verdict, None, None, reason="penetration 3.0 mm")
        return TrialOutcome(
            verdict,
            closure_index_pct=40.0 + 35.0 * v,
            net_force_N=1.0 + 50.0 * w,
            final_q_rad={"index_j1": 0.5 + v, "thumb_abd": 0.1},
            contacts=[Contact("index_d", (0.01, 0.02, 0.03), 2.0 * w)],
            object_displacement_m=0.001 * v,
            object_final_speed_mps=0.0 if verdict is Verdict.STABLE else 0.5,
            sim_time_s=5.0,
            wall_time_s=sleep_s,
            physics_steps=5000,
            reason="" if verdict is Verdict.STABLE else "object fell",
        )

    def close(self) -> None:
        pass


def fake_factory(spec: TrialSpec) -> FakeRunner:
    return FakeRunner(spec)


def sphere_geometry(
    n_pool: int = 60,
    n_stage1: int = 6,
    n_rolls: int = 4,
    k: int = 8,
    m: int = 3,
    seed: int = 7,
    radius_m: float = 0.05,
    standoff_m: float = 0.005,
) -> CampaignGeometry:
    """Points spread on a sphere (golden spiral), palm facing the centre, rolls about its normal."""
    i = np.arange(n_pool) + 0.5
    polar = np.arccos(1 - 2 * i / n_pool)
    azimuth = np.pi * (1 + 5**0.5) * i
    normals = np.stack(
        [np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)], axis=1
    )
    points = radius_m * normals
    stage1 = [int(p) for p in np.random.default_rng(seed).choice(n_pool, n_stage1, replace=False)]

    def poses(point: int) -> list[np.ndarray]:
        z = -normals[point]
        helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
        x0 = np.cross(helper, z)
        x0 /= np.linalg.norm(x0)
        y0 = np.cross(z, x0)
        out = []
        for r in range(n_rolls):
            a = 2 * np.pi * r / n_rolls
            x = np.cos(a) * x0 + np.sin(a) * y0
            T = np.eye(4)
            T[:3, 0], T[:3, 1], T[:3, 2] = x, np.cross(z, x), z
            T[:3, 3] = points[point] + standoff_m * normals[point]
            out.append(T)
        return out

    def cloud_members(center: int) -> list[int]:
        d = np.linalg.norm(points - points[center], axis=1)
        nearest = [int(j) for j in np.argsort(d, kind="stable") if j != center][:k]
        rng = np.random.default_rng([seed, center])
        return sorted(int(j) for j in rng.choice(nearest, m, replace=False))

    return CampaignGeometry(points, normals, stage1, poses, cloud_members)


def fake_spec(identity: str = "f" * 64, **options: Any) -> TrialSpec:
    return TrialSpec(
        factory=fake_factory,
        identity=identity,
        object_ref="sphere",
        mass_kg=0.2,
        scale=1.0,
        hand_ref="softhand",
        campaign=None,
        options=options,
    )
