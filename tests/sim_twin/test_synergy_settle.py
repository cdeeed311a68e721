"""``benchmarks/synergy_settle.py`` (issue 13, docs/twin.md "Sixteenth pass").

The truth is the synergy's free equilibrium: with nothing to touch, a hand under a constant
synergy torque eta comes to rest where every joint's spring balances it, q = R eta / K (clipped
to the joint's limits), whatever posture it started from. The runner must start the hand where
it is told, hold eta from the first step, and report the posture at the end of phase 1.
"""

from __future__ import annotations

import numpy as np
import pytest
from canonical_bench import benchmark

from descriptions.objects import load_object
from planner.campaign_config import load_campaign
from planner.canonical import CANONICAL_SHAPES, side_palm_pose
from sim_twin.hand_config import load_hand

ETA_NM = 0.3
FAR_STANDOFF_M = 0.5  # the palm half a metre off the ball: nothing to touch
LINK_WEIGHT_RAD = 0.03  # the links' own weight (6-10 g at a few cm) bends a 0.5 N m/rad spring


def _settle():
    return benchmark("synergy_settle")


def test_constant_torque_holds_eta_from_the_first_step_and_changes_nothing_else():
    settle = _settle()
    hand = load_hand("softhand")
    constant = settle.constant_torque(hand, ETA_NM)
    assert [constant.closing_profile.eta_at(t) for t in (0.0, 0.5, 30.0)] == [ETA_NM] * 3
    with pytest.raises(ValueError, match="above the motor"):
        settle.constant_torque(hand, hand.max_eta_Nm + 0.01)
    assert hand.closing_profile.eta_at(0.0) == 0.0  # the original is untouched
    others = {k: v for k, v in hand.model_dump().items() if k != "closing_profile"}
    assert {k: v for k, v in constant.model_dump().items() if k != "closing_profile"} == others


@pytest.fixture(scope="module")
def far_run(tmp_path_factory):
    """The trial far from a ball, the hand started curled and thumb out, under eta 0.3 N m."""
    settle = _settle()
    canonical = benchmark("canonical_grasps")
    hand = settle.constant_torque(load_hand("softhand"), ETA_NM)
    shape = next(s for s in CANONICAL_SHAPES if s.name == "ball65")
    folder = tmp_path_factory.mktemp("settle")
    obj = load_object(shape.write(folder), mass_kg=shape.mass_kg, cache=folder)
    start = np.where(hand.is_flexion, 1.1, 0.0)
    start[0] = 0.1  # the thumb's abduction, far from its 0.49 rad equilibrium
    T_O_P = side_palm_pose(shape, 0.5, 0.0, FAR_STANDOFF_M)
    settings = load_campaign("paper").trial_settings
    with settle.SettleRunner(hand, obj, settings, canonical.Experiment()) as runner:
        runner.start_q_rad = start
        _client, twin, _obj, _support = runner.build_scene(T_O_P)
        at_start = twin.joint_angles()
        outcome = runner.run(T_O_P)
        return hand, start, at_start, runner.phase1_end_q_rad, runner.phase1_end_links, outcome


def test_the_hand_starts_at_the_given_posture(far_run):
    _hand, start, at_start, _end, _links, _outcome = far_run
    np.testing.assert_allclose(at_start, start, atol=1e-9)


def test_a_hand_touching_nothing_settles_at_the_synergys_free_equilibrium(far_run):
    hand, start, _at_start, end, links, outcome = far_run
    R = np.array(hand.synergy.R)
    K = np.array(hand.stiffness_Nm_per_rad)
    limits = hand.joint_limits_rad
    expected = np.clip(R * ETA_NM / K, limits[:, 0], limits[:, 1])
    assert links == []  # nothing touched
    assert np.abs(expected - start).max() > 0.4  # the start is far from it
    np.testing.assert_allclose(end, expected, atol=LINK_WEIGHT_RAD)
    assert outcome.verdict.value == "unstable"  # the ball, never touched, fell with its support
