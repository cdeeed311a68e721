"""``benchmarks/canonical_grasps.py --pin-object`` (issue 13, docs/twin.md "Tenth pass").

The pin must hold the object still through phase 1 while the fingers push it, and let it go
when the support goes; without the option the benchmark's trial must be the plain trial's.
The force-closure check is tested on contact sets whose answer follows from statics alone.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
from canonical_bench import canonical_benchmark

from descriptions.objects import load_object
from planner.campaign_config import load_campaign
from planner.canonical import CANONICAL_SHAPES, side_palm_pose
from sim_twin.hand_config import load_hand
from sim_twin.trial import TrialFrame, TrialRunner


@pytest.fixture(scope="module")
def ball100(tmp_path_factory):
    """The 100 mm ball: at its roll-0 power pose the fingertips push it away along the palm."""
    shape = next(s for s in CANONICAL_SHAPES if s.name == "ball100")
    folder = tmp_path_factory.mktemp("ball100")
    obj = load_object(shape.write(folder), mass_kg=shape.mass_kg, cache=folder)
    return obj, side_palm_pose(shape, 0.5, 0.0)


def _traced(runner: TrialRunner, T_O_P: np.ndarray):
    frames: list[TrialFrame] = []
    out = runner.run(T_O_P, record=frames.append, record_every_s=0.05)
    return out, frames


def _phase1_travel_m(frames: list[TrialFrame]) -> float:
    """The object's largest distance from its start during phase 1 (world = O at the start)."""
    start = frames[0].object_pose[0]
    return max(float(np.linalg.norm(f.object_pose[0] - start)) for f in frames if f.support_present)


def _finger_push_N(frames: list[TrialFrame]) -> float:
    """The largest normal force of one finger contact (not the palm) in phase 1."""
    return max(
        (
            c.normal_force_N
            for f in frames
            if f.support_present
            for c in f.contacts
            if c.link != "palm"
        ),
        default=0.0,
    )


@pytest.mark.slow
def test_the_pin_holds_the_object_still_in_phase_1_and_lets_it_go_in_phase_2(ball100):
    bench = canonical_benchmark()
    obj, T_O_P = ball100
    settings = load_campaign("paper").trial_settings
    hand = load_hand()
    with bench.ExperimentRunner(hand, obj, settings, bench.Experiment()) as free:
        _, free_frames = _traced(free, T_O_P)
    with bench.ExperimentRunner(hand, obj, settings, bench.Experiment(pin_object=True)) as pinned:
        out, frames = _traced(pinned, T_O_P)
        release = pinned.release
    # Free, the first fingertip pushes the ball off along the palm (docs/twin.md).
    assert _phase1_travel_m(free_frames) > 0.010
    # Pinned, the fingers press it with newtons and it stays within 0.1 mm of its start.
    assert _finger_push_N(frames) > 1.0
    assert _phase1_travel_m(frames) < 1e-4
    assert release is not None and release["drift_mm"] < 0.1
    # The release saw what the fingers touch, with the hand's 1.0 x the object's 0.5.
    assert {q["link"] for q in release["points"]} >= {"little_distal"}
    assert all(q["mu"] == pytest.approx(0.5) for q in release["points"])
    assert release["closure_index_pct"] < 70.0  # the fingers stopped on the ball
    # The pinned ball is still: the forces on it (hand, support, weight, pin) sum to zero. This
    # checks the sign of the recorded friction, which PyBullet does not turn with the query.
    total_N = (
        np.array(release["hand_force_N"])
        + np.array(release["support_force_N"])
        + np.array([0.0, 0.0, -release["weight_N"]])
        + np.array(release["pin_force_xyz_N"])
    )
    friction_N = sum(np.linalg.norm(q["friction_N"]) for q in release["points"])
    assert friction_N > 1.0  # friction that a wrong sign would show
    assert np.linalg.norm(total_N) < 0.05 + 0.01 * release["pin_force_N"]
    # Released with the support, the object is free in phase 2: it moves off its start.
    after = [f for f in frames if not f.support_present]
    assert after, "phase 2 never recorded"
    moved = float(np.linalg.norm(after[-1].object_pose[0] - frames[0].object_pose[0]))
    assert moved > 0.005 or out.verdict.value == "stable"


@pytest.mark.slow
def test_without_the_option_the_benchmark_runs_the_plain_trial_to_the_last_bit(ball100):
    bench = canonical_benchmark()
    obj, T_O_P = ball100
    settings = load_campaign("paper").trial_settings
    hand = load_hand()
    with TrialRunner(hand, obj, settings) as plain:
        a = plain.run(T_O_P)
    with bench.ExperimentRunner(hand, obj, settings, bench.Experiment()) as runner:
        b = runner.run(T_O_P)
        assert runner.release is None  # nothing pinned, nothing recorded
    assert (a.verdict, a.reason, a.physics_steps) == (b.verdict, b.reason, b.physics_steps)
    assert a.closure_index_pct == b.closure_index_pct
    assert a.final_q_rad == b.final_q_rad
    assert a.object_displacement_m == b.object_displacement_m
    assert a.contacts == b.contacts


def test_the_trials_release_removes_the_support_and_nothing_else(ball100):
    obj, T_O_P = ball100
    with TrialRunner(load_hand(), obj, load_campaign("paper").trial_settings) as runner:
        client, twin, body, support = runner.build_scene(T_O_P)
        bodies = p.getNumBodies(physicsClientId=client)
        constraints = p.getNumConstraints(physicsClientId=client)
        runner._release(client, twin, body, support)
        assert p.getNumBodies(physicsClientId=client) == bodies - 1
        assert p.getNumConstraints(physicsClientId=client) == constraints
        remaining = {p.getBodyUniqueId(i, physicsClientId=client) for i in range(bodies - 1)}
        assert remaining == {twin.body, body}


def test_the_pin_option_parses_and_is_off_by_default():
    bench = canonical_benchmark()
    assert bench.build_parser().parse_args([]).pin_object is False
    assert bench.build_parser().parse_args(["--pin-object"]).pin_object is True
    assert bench.Experiment().pin_object is False


# --- the force-closure check, against statics -----------------------------------------------

R_M = 0.05
WEIGHT_1N = np.array([0.0, 0.0, -1.0])
COM = np.zeros(3)


def _feasible(points, pushes, mu, **kwargs):
    bench = canonical_benchmark()
    points, pushes = np.array(points, float), np.array(pushes, float)
    pushes /= np.linalg.norm(pushes, axis=1, keepdims=True)
    mus = np.full(len(points), mu)
    return bench.weight_balance_feasible(points, pushes, mus, COM, WEIGHT_1N, **kwargs)


def test_a_contact_under_the_centre_of_mass_holds_without_friction():
    assert _feasible([[0, 0, -R_M]], [[0, 0, 1]], 0.0)


def test_a_contact_under_but_beside_the_centre_of_mass_balances_the_force_not_the_moment():
    assert _feasible([[0.03, 0, -R_M]], [[0, 0, 1]], 0.5, torque=False)
    assert not _feasible([[0.03, 0, -R_M]], [[0, 0, 1]], 0.5)


def test_one_side_contact_never_holds_and_a_pinch_needs_friction():
    bench = canonical_benchmark()
    side = [[R_M, 0, 0]], [[-1, 0, 0]]
    assert not _feasible(*side, 10.0)
    assert bench.minimum_mu(np.array(side[0]), np.array(side[1], float), COM, WEIGHT_1N) is None
    pinch = [[R_M, 0, 0], [-R_M, 0, 0]], [[-1, 0, 0], [1, 0, 0]]
    assert not _feasible(*pinch, 0.0)
    assert _feasible(*pinch, 0.05)  # any friction: the squeeze is unbounded
    mu = bench.minimum_mu(np.array(pinch[0], float), np.array(pinch[1], float), COM, WEIGHT_1N)
    assert mu is not None and 0.0 < mu < 0.01


def test_a_v_groove_below_the_equator_holds_without_friction():
    s = np.sqrt(0.5)
    assert _feasible(
        [[R_M * s, 0, -R_M * s], [-R_M * s, 0, -R_M * s]], [[-s, 0, s], [s, 0, s]], 0.0
    )


def test_at_recorded_normals_a_pinch_needs_half_the_weight_per_side_in_friction():
    pinch = [[R_M, 0, 0], [-R_M, 0, 0]], [[-1, 0, 0], [1, 0, 0]]
    normals = np.array([1.0, 1.0])  # 1 N each: friction 0.5 N each carries the 1 N weight
    assert _feasible(*pinch, 0.55, normal_forces_N=normals)
    assert not _feasible(*pinch, 0.45, normal_forces_N=normals)
