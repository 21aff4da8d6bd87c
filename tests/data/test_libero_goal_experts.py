"""The LIBERO-Goal experts (issue #38): the geometry their skills plan with (the hand's collision box, the
pushing path, the rack's inclined shelf), the skills each task's BDDL goal becomes, and, under slow, the
hardest tasks solved from a sampled placement within the cap."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tests.helpers import RunIf
from vla.data.experts import EXPERTS
from vla.data.experts.libero_goal import holds, skills_for
from vla.data.experts.libero_goal_fixtures import MoveDrawer, TurnKnob
from vla.data.experts.libero_goal_hand import hand_hits, pointing
from vla.data.experts.libero_goal_paths import clear_of, plan_path, segment_clear, swept_height
from vla.data.experts.libero_goal_pick import PickPlace, can_grasp
from vla.data.experts.libero_goal_places import FreeSpot
from vla.data.experts.libero_goal_push import Push
from vla.data.experts.libero_goal_scene import opened_drawer_boxes, position
from vla.data.experts.libero_goal_slope import LayOnSlope, axis_rotation, slope_frame
from vla.envs import EnvConfig
from vla.envs.libero import LiberoEnv, task_goal
from vla.envs.libero_tasks import LIBERO_TASKS, WAIT_STEPS, suite_tasks

pytestmark = RunIf(libero=True)


def box(low, high) -> tuple[np.ndarray, np.ndarray]:
    return np.array([low], dtype=float), np.array([high], dtype=float)


def test_the_hand_box_hits_what_is_under_it_and_not_what_its_bounding_box_only_covers() -> None:
    down = pointing([0.0, 0.0, -1.0], [1.0, 0.0, 0.0])  # fingers down, closing along x
    block = box([-0.02, -0.02, 0.0], [0.02, 0.02, 0.05])
    assert hand_hits(block, np.array([0.0, 0.0, 0.015]), down)  # the hand's bottom 3.1 cm up: at 4.6 cm
    assert not hand_hits(block, np.array([0.0, 0.0, 0.025]), down)  # at 5.6 cm, over the block's top
    assert not hand_hits(block, np.array([0.0, 0.14, 0.0]), down)  # beside it, 3.3 cm across the hand
    # the 21 cm hand turned 45 degrees: a box off its long side lies inside its world bounding box only
    turned = pointing([0.0, 0.0, -1.0], [1.0, 1.0, 0.0])
    corner = box([0.05, -0.09, 0.0], [0.08, -0.06, 0.2])
    assert not hand_hits(corner, np.zeros(3), turned)
    assert hand_hits(corner, np.zeros(3), pointing([0.0, 0.0, -1.0], [1.0, -1.0, 0.0]))


def test_a_pushing_path_goes_round_what_stands_in_the_way() -> None:
    wall = box([-0.05, 0.1, 0.9], [0.05, 0.12, 0.95])  # across the straight way, 5 cm tall on the table
    start, goal = np.array([0.0, 0.0]), np.array([0.0, 0.25])
    assert not segment_clear(wall, start, goal, 0.03, floor=0.91)
    way = plan_path(wall, start, goal, 0.03, floor=0.91)
    np.testing.assert_allclose(way[-1], goal)
    points = [start, *way]
    assert len(way) > 1 and all(segment_clear(wall, a, b, 0.03, 0.91) for a, b in itertools.pairwise(points))
    assert len(plan_path(wall, start, goal, 0.03, floor=0.96)) == 1  # lower than the floor: straight on
    assert swept_height(wall, start, goal, 0.03) == pytest.approx(0.95)
    assert swept_height(wall, start, np.array([0.0, 0.05]), 0.03) == pytest.approx(0.9)  # the table
    assert clear_of(wall, np.array([[0.0, 0.0], [0.0, 0.11]]), 0.03, 0.91).tolist() == [True, False]


def test_axis_rotation_turns_upright_onto_a_slope() -> None:
    slope = np.array([0.0, -np.cos(0.55), np.sin(0.55)])
    axis = np.cross([0.0, 0.0, 1.0], slope)
    turn = axis_rotation(axis, float(np.arccos(slope[2])))
    np.testing.assert_allclose(turn @ [0.0, 0.0, 1.0], slope, atol=1e-12)
    np.testing.assert_allclose(turn @ turn.T, np.eye(3), atol=1e-12)


GOAL_TASKS = suite_tasks("libero_goal")


@pytest.fixture(scope="module")
def scene():
    """The goal scene from a sampled placement (all ten tasks share it)."""
    env = LiberoEnv(EnvConfig(task="libero_goal-3"))
    env.reset(0)
    yield env.env
    env.close()


def plan(scene, task: str) -> list:
    rng = np.random.default_rng(0)
    return [
        skill for p in task_goal(task) if not holds(scene, p) for skill in skills_for(scene, p, rng, None)
    ]


def test_every_goal_task_has_an_expert() -> None:
    assert set(GOAL_TASKS) <= set(EXPERTS)
    assert {EXPERTS[t].__name__ for t in GOAL_TASKS} == {
        f"LiberoGoalExpert_{t.replace('-', '_')}" for t in GOAL_TASKS
    }


def test_each_goal_becomes_the_skills_that_reach_it(scene) -> None:
    kinds = {task: [type(s).__name__ for s in plan(scene, task)] for task in GOAL_TASKS}
    assert kinds == {
        "libero_goal-0": ["MoveDrawer"],
        "libero_goal-1": ["PickPlace"],
        "libero_goal-2": ["PickPlace"],
        "libero_goal-3": ["PickPlace", "MoveDrawer", "PickPlace"],  # the bowl set aside, the drawer, the bowl
        "libero_goal-4": ["PickPlace"],
        "libero_goal-5": ["Push"],
        "libero_goal-6": ["PickPlace"],
        "libero_goal-7": ["TurnKnob"],
        "libero_goal-8": ["PickPlace"],
        "libero_goal-9": ["LayOnSlope"],
    }
    aside, drawer, into = plan(scene, "libero_goal-3")
    assert isinstance(aside.place, FreeSpot) and isinstance(drawer, MoveDrawer) and drawer.open_to > 0.14
    assert into.place.name == "wooden_cabinet_1_top_region"
    (knob,) = plan(scene, "libero_goal-7")
    assert isinstance(knob, TurnKnob) and knob.to == pytest.approx(0.5)
    assert isinstance(plan(scene, "libero_goal-5")[0], Push) and isinstance(
        plan(scene, "libero_goal-9")[0], LayOnSlope
    )
    assert all(isinstance(s, PickPlace) for t in ("libero_goal-1", "libero_goal-8") for s in plan(scene, t))


def test_the_opened_top_drawer_hangs_over_the_bowl_and_the_spot_aside_is_clear_of_it(scene) -> None:
    opened = opened_drawer_boxes(scene, "wooden_cabinet_1_top_region", 0.148)
    bowl = "akita_black_bowl_1"
    assert can_grasp(scene, bowl, (np.zeros((0, 3)), np.zeros((0, 3))))  # the drawer shut: a grasp exists
    assert not can_grasp(scene, bowl, opened)  # opened, its front covers half the bowl 10 cm up
    spot = FreeSpot(opened)
    spot.draw(scene, np.random.default_rng(0), 0.054, bowl)
    start = position(scene, bowl)
    assert 0.04 < np.linalg.norm(spot.point(scene) - start[:2]) < 0.2
    state = scene.sim.get_state()
    joint = scene.objects_dict[bowl].joints[-1]
    qpos = scene.sim.data.get_joint_qpos(joint).copy()
    qpos[:2] = spot.point(scene)
    scene.sim.data.set_joint_qpos(joint, qpos)
    scene.sim.forward()
    try:
        assert can_grasp(scene, bowl, opened)  # set down there, the bowl is reachable beside the drawer
    finally:
        scene.sim.set_state(state)
        scene.sim.forward()


def surface_distance(scene, point: np.ndarray, direction: np.ndarray) -> float:
    """How far from `point` along `direction` the first colliding geom is (robosuite's collision geoms are
    group 0; the visual meshes, group 1, are not counted)."""
    import mujoco

    groups = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)
    geom = np.zeros(1, dtype=np.int32)
    sim = scene.sim
    start, way = np.asarray(point, dtype=np.float64), np.asarray(direction, dtype=np.float64)
    return float(mujoco.mj_ray(sim.model._model, sim.data._data, start, way, groups, 1, -1, geom))


def test_the_rack_shelf_frame_and_the_laid_bottle_fall_in_libero_s_region(scene) -> None:
    """`LayOnSlope.bottom` is where the tilted bottle's bottom is brought: a radius off the region's centre
    along the shelf's normal, and that centre stands 5 mm above the shelf's face, so the settle lowers the
    bottle a few millimetres more onto the face. LIBERO's `under` judges the bottle lying there (its axis a
    radius above the face), not the point it is brought to."""
    site = "wine_rack_1_top_region"
    centre, up_slope, normal, lip = slope_frame(scene, site)
    assert up_slope[2] > 0.3 and normal[2] > 0.7 and abs(lip[2]) < 1e-6
    np.testing.assert_allclose([up_slope @ normal, lip @ normal, lip @ up_slope], 0.0, atol=1e-9)
    (lay,) = plan(scene, "libero_goal-9")
    lay.reset(scene, scene._get_observations())
    gap = surface_distance(scene, lay.bottom, -normal) - lay.radius  # the bottle's side above the shelf
    assert 0.0 < gap < 0.01  # brought down clear of the shelf, and near enough that the settle reaches it
    resting = lay.bottom - gap * normal
    region = scene.object_sites_dict[site]
    mat = scene.sim.data.get_site_xmat(site)
    assert region.under(centre, mat, resting)  # lying where it is let go: inside `under`
    assert not region.under(centre, mat, resting + 0.15 * up_slope)  # a bottle's length up: outside


@pytest.mark.slow
@pytest.mark.parametrize("task", ["libero_goal-3", "libero_goal-9"])
def test_the_scripted_expert_reaches_the_goal_within_the_cap(task: str) -> None:
    """The bowl into the top drawer (three skills, the longest) and the bottle laid on the rack: from
    sampled placement 0 each succeeds within the cap."""
    from vla.data.collect import run_expert_episode

    env = LiberoEnv(EnvConfig(task=task))
    success, episode = run_expert_episode(env, task, seed=0)
    assert success and len(episode) < env.cfg.cap - WAIT_STEPS
    assert episode.attrs["instruction"] == LIBERO_TASKS[task].instruction
    env.close()
