"""A grasp database holding stored cup grasps judged with the current hand and mesh."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planner.campaign_setup import hand_record, object_record
from planner.grasp_db import GraspDB


def top_grasp(height_m: float = 0.105) -> np.ndarray:
    """Palm above the cup's axis facing down (z_P = -z_O)."""
    T = np.eye(4)
    T[:3, :3] = np.diag([-1.0, 1.0, -1.0])
    T[:3, 3] = [0.0, 0.0, height_m]
    return T


def bottom_grasp() -> np.ndarray:
    """Palm under the cup facing up: stable in a campaign, impossible on a table."""
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, -0.005]
    return T


def turned_top_grasp(axis_x_m: float = 0.02, axis_y_m: float = 0.05) -> np.ndarray:
    """Palm down 5 mm above the cup's rim, turned half a turn about the cup's axis, which
    passes through P (``axis_x_m``, ``axis_y_m``): the lab cell's table checks allow it, but
    on the rig's controller (2 ms, from home) the planner refuses it (the forearm in the
    coupler at every near pre-grasp configuration, approach lines that would crawl at the
    others); docs/execution.md measured such grasps refused on the twin too."""
    from descriptions.objects import load_object

    rim_m = float(load_object("cup", decompose_convex=False).mesh.bounds[1, 2])
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # palm down, then turned by pi about z_O
    T[:3, 3] = -T[:3, :3] @ np.array([axis_x_m, axis_y_m, 0.0])
    T[2, 3] = rim_m + 0.005
    return T


def make_db(
    path: Path, poses: list[tuple[np.ndarray, str]], hand_sha: str | None = None
) -> list[int]:
    """Store ``(T_O_P, verdict)`` trials of the cup; returns their trial ids."""
    from descriptions.objects import load_object

    obj = object_record(load_object("cup", decompose_convex=False))
    hand = hand_record("softhand")
    if hand_sha is not None:
        hand = type(hand)(hand.name, hand_sha, hand.content)
    with GraspDB(path) as db:
        campaign, _ = db.open_campaign(
            obj, hand, name="test", strategy="surface", seed=1, params={}, versions={}
        )
        for k, (T, verdict) in enumerate(poses):
            db.add_trial(
                campaign.id,
                task_key=f"s1:p{k}:r0",
                stage=1,
                cloud=None,
                point_index=k,
                roll_index=0,
                T_O_P=T,
                outcome={"verdict": verdict, "final_q_rad": {"index_j1": 0.8}},
                worker="test",
            )
        return [t.id for t in db.trials(campaign.id)]
