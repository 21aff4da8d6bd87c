"""The LIBERO-10 experts (issue #38): the geometry their skills plan with (pitched grips and their twins,
oriented collision boxes, how far the pitched hand reaches ahead of its fingers, where two objects bound for
one place go), the skills each task's BDDL goal becomes, and, under slow, the hardest task solved from a
sampled placement within the cap."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import RunIf
from vla.data.experts import EXPERTS
from vla.data.experts.libero_long import SLOTS, shared_slots, skills_for
from vla.data.experts.libero_long_fixtures import PushDrawer, TurnKnob
from vla.data.experts.libero_long_geometry import HAND_POINTS, Solids, hand_front, hand_hits, pointing
from vla.data.experts.libero_long_microwave import IntoMicrowave, SwingDoor
from vla.data.experts.libero_long_pick import PickPlace
from vla.data.experts.libero_long_scene import category
from vla.envs import EnvConfig
from vla.envs.libero import LiberoEnv
from vla.envs.libero_bddl import Predicate
from vla.envs.libero_tasks import WAIT_STEPS, suite_tasks

pytestmark = RunIf(libero=True)


def test_a_pitched_grip_tilts_the_fingers_towards_the_push_and_its_twin_points_them_the_same_way() -> None:
    yaw, pitch = 0.4, 1.1
    hand = pointing(yaw, pitch)
    np.testing.assert_allclose(hand.T @ hand, np.eye(3), atol=1e-12)
    assert np.linalg.det(hand) == pytest.approx(1.0)
    np.testing.assert_allclose(hand[:, 0], [np.cos(yaw), np.sin(yaw), 0.0], atol=1e-12)  # closing axis
    lean = np.array([np.cos(yaw + np.pi / 2), np.sin(yaw + np.pi / 2), 0.0])
    assert hand[:, 2] @ lean == pytest.approx(np.sin(pitch))  # the fingers lean that way
    assert hand[2, 2] == pytest.approx(-np.cos(pitch))  # and point down
    twin = pointing(yaw + np.pi, -pitch)  # a half-turn about the fingers: the same approach
    np.testing.assert_allclose(twin[:, 2], hand[:, 2], atol=1e-12)
    np.testing.assert_allclose(twin[:, 0], -hand[:, 0], atol=1e-12)
    np.testing.assert_allclose(pointing(yaw, 0.0)[:, 2], [0.0, 0.0, -1.0], atol=1e-12)


def test_oriented_boxes_hit_what_is_inside_them_and_not_their_world_bounding_box() -> None:
    turn = np.pi / 4
    rot = np.array([[np.cos(turn), -np.sin(turn), 0.0], [np.sin(turn), np.cos(turn), 0.0], [0.0, 0.0, 1.0]])
    leaf = Solids(np.zeros((1, 3)), rot[None], np.array([[0.13, 0.012, 0.09]]))  # a door swung 45 degrees
    along = rot[:, 0]
    on_it = np.array([0.1 * along, -0.1 * along])
    corner = np.array([[0.08, -0.08, 0.0]])  # inside the world box (+-0.1 m), 11 cm off the leaf
    assert leaf.hits(on_it) == 2
    assert leaf.hits(corner) == 0
    assert leaf.hits(np.array([0.1 * along + 0.015 * rot[:, 1]]), margin=0.0) == 0  # 1.5 cm off its face
    assert leaf.hits(np.array([0.1 * along + 0.015 * rot[:, 1]]), margin=0.005) == 1


def test_the_hand_is_hit_where_it_stands_and_not_beside_it() -> None:
    """A 4 x 4 x 5 cm block, fingers pointing down and closing along x (7.8 cm apart when open)."""
    block = Solids(np.zeros((1, 3)), np.eye(3)[None], np.array([[0.02, 0.02, 0.025]]))
    down = pointing(0.0, 0.0)
    assert hand_hits(block, np.zeros(3), down) > 0  # the hand's bottom, 3.1 cm up, on the block's top
    assert hand_hits(block, np.array([0.0, 0.0, 0.012]), down) == 0  # the fingers straddle it, clear
    assert hand_hits(block, np.array([0.05, 0.0, 0.0]), down) > 0  # off centre: a finger comes down on it
    assert hand_hits(block, np.array([0.0, 0.1, 0.0]), down) == 0  # beside it, across the 6.4 cm thick hand
    assert HAND_POINTS.shape[1] == 3


def test_a_hand_pitched_well_over_stays_behind_its_fingers() -> None:
    """The microwave's mug goes in past the door's line with the hand outside: at the pitches used the
    hand's lowest edge is behind the grip site; pointing down, the hand's thickness reaches ahead of it."""
    assert hand_front(0.0) == pytest.approx(0.032)
    assert hand_front(1.05) < -0.01 and hand_front(1.2) < -0.015
    assert hand_front(-1.1) == pytest.approx(hand_front(1.1))  # the twin grip


def test_objects_bound_for_one_place_are_set_down_apart_and_alone_at_its_middle() -> None:
    goal = [
        Predicate("in", ("alphabet_soup_1", "basket_1_contain_region")),
        Predicate("in", ("tomato_sauce_1", "basket_1_contain_region")),
        Predicate("on", ("porcelain_mug_1", "plate_1")),
    ]
    soup, sauce, mug = shared_slots(goal)
    assert (soup.target, sauce.target, mug.target) == ("alphabet_soup_1", "tomato_sauce_1", "porcelain_mug_1")
    assert soup.slot != sauce.slot and set(SLOTS["in"]) == {soup.slot, sauce.slot}
    assert mug.slot == (0.0, 0.0)
    # the second one set down nearer the robot (smaller x), so the hand never reaches over the first
    pots = shared_slots([Predicate("on", (f"moka_pot_{i}", "flat_stove_1_cook_region")) for i in (1, 2)])
    assert pots[1].slot[0] < pots[0].slot[0]
    assert all(max(abs(np.array(s))) < 0.075 for s in SLOTS["on"])  # inside the burner's 15 cm region
    assert category("moka_pot_2") == "moka_pot" and category("flat_stove_1") == "flat_stove"


def test_every_libero_10_task_has_an_expert() -> None:
    assert all(task in EXPERTS for task in suite_tasks("libero_10"))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("task", "kinds"),
    [
        ("libero_10-2", [TurnKnob, PickPlace]),  # turn the stove on first, then the pot onto it
        ("libero_10-8", [PickPlace, PickPlace]),  # the stove starts on: only the two pots
        ("libero_10-3", [PickPlace, PushDrawer]),  # into the open drawer, then shut it
    ],
)
def test_the_goal_becomes_skills_in_order(task: str, kinds: list[type]) -> None:
    env = LiberoEnv(EnvConfig(task=task))
    env.reset(0)
    skills = skills_for(task, env.env, np.random.default_rng(0), None)
    assert [type(s) for s in skills] == kinds
    env.close()


@pytest.mark.slow
def test_the_microwave_mug_is_carried_in_by_its_handle_then_the_door_swung_shut() -> None:
    env = LiberoEnv(EnvConfig(task="libero_10-9"))
    env.reset(0)
    skills = skills_for("libero_10-9", env.env, np.random.default_rng(0), None)
    assert isinstance(skills[-2], IntoMicrowave) and isinstance(skills[-1], SwingDoor)
    assert skills[-1].to is None  # shut, not swung wide
    env.close()


@pytest.mark.slow
def test_the_hardest_task_is_solved_from_a_sampled_placement_within_the_cap() -> None:
    """The microwave (libero_10-9): a door swung wide, the mug set down in front of the mouth and gripped
    afresh by its handle with the hand pitched over, carried in, the door shut; 3 of seeds 0-3 within the cap.

    Not every one: the expert solves 9 of 10 sampled placements here, and seed 0 runs out of the cap (510
    steps; seeds 1-3 take 314-365 on an AMD EPYC, 2026-12-22)."""
    from vla.data.collect import run_expert_episode

    env = LiberoEnv(EnvConfig(task="libero_10-9"))
    lengths = {}
    for seed in range(4):
        success, episode = run_expert_episode(env, "libero_10-9", seed=seed)
        if success and len(episode) < env.cfg.cap - WAIT_STEPS:
            lengths[seed] = len(episode)
    env.close()
    assert len(lengths) >= 3, f"solved within the cap: {lengths} of seeds 0-3"
