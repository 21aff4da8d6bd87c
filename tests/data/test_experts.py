"""Scripted experts: each succeeds on seeded episodes, and its randomness is seeded and real."""

from __future__ import annotations

import numpy as np
import pytest

from vla.data.collect import run_expert_episode
from vla.data.experts import EXPERTS, ExpertNoise, make_expert
from vla.data.experts.base import CLOSE, OPEN
from vla.data.experts.geometry import nearest_yaw, top_down
from vla.data.experts.phases import PhasedExpert
from vla.envs import EnvConfig, RobosuiteEnv

TASKS = ["Stack", "PickPlaceCan", "Door", "NutAssemblyRound"]
# Stack in make test; the other experts' episodes (10-15 s each) in the slow tier
PARAMS = [t if t == "Stack" else pytest.param(t, marks=pytest.mark.slow) for t in TASKS]


@pytest.fixture(scope="module", params=PARAMS)
def env(request):
    env = RobosuiteEnv(EnvConfig(task=request.param))
    yield env
    env.close()


def rollout(
    env: RobosuiteEnv, env_seed: int, rng_seed: int, max_steps: int | None = None
) -> tuple[bool, np.ndarray]:
    """One expert episode, stopped at success or the cap (default: the task's horizon): (success, actions)."""
    success, episode = run_expert_episode(
        env, env.cfg.task, env_seed, expert_seed=rng_seed, max_steps=max_steps
    )
    return success, episode.actions


def test_expert_succeeds(env: RobosuiteEnv) -> None:
    for i in range(3):
        success, actions = rollout(env, env_seed=i, rng_seed=1000 + i)
        assert success, f"{env.cfg.task}: episode {i} failed after {len(actions)} steps"
        assert np.all(np.abs(actions) <= 1.0)


def test_expert_randomness_is_seeded(env: RobosuiteEnv) -> None:
    first = rollout(env, env_seed=7, rng_seed=1, max_steps=150)[1]
    again = rollout(env, env_seed=7, rng_seed=1, max_steps=150)[1]
    other = rollout(env, env_seed=7, rng_seed=2, max_steps=150)[1]
    np.testing.assert_array_equal(first, again)  # same env seed and expert seed: the same episode
    # another expert seed, same scene: another demonstration. Action noise alone (std 0.05) gives a mean
    # gap of ~0.06; other waypoints, speeds and pauses give 0.12-0.3 (measured).
    steps = min(len(first), len(other))
    assert np.abs(first[:steps, :3] - other[:steps, :3]).mean() > 0.08


def test_every_task_has_an_expert() -> None:
    assert {"Lift", "Stack", "PickPlaceCan", "PickPlaceBread", "Door", "NutAssemblyRound"} <= set(EXPERTS)
    with pytest.raises(ValueError, match="no scripted expert"):
        make_expert("NoSuchTask", np.random.default_rng(0))


def test_geometry_turns_the_short_way() -> None:
    assert nearest_yaw(0.1, np.pi + 0.2, np.pi) == pytest.approx(0.2)  # a two-finger grip: half a turn
    assert nearest_yaw(3.0, -3.0, 2 * np.pi) == pytest.approx(2 * np.pi - 3.0)  # across the wrap
    rot = top_down(0.3)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0) and rot[2, 2] == -1.0  # a rotation, fingers down


class _CloseThenRetreat(PhasedExpert):
    """The smallest phase sequence: hold the fingers closed for 3 steps, then back off open-handed."""

    def plan(self, env, obs: dict) -> None:
        self.begin("close")

    def step(self, env, obs: dict) -> np.ndarray:
        if self.phase == "close":
            return self.hold(obs["eef"], CLOSE, None, 3, then="retreat")
        return self.retreat(obs["eef"], None)


def test_hold_lasts_its_steps_then_advances() -> None:
    expert = _CloseThenRetreat(np.random.default_rng(0), ExpertNoise(action_std=0.0))
    expert.reset(None, {})
    obs = {"eef": np.zeros(3)}
    grips = [expert.act(None, obs)[6] for _ in range(5)]
    assert grips == [CLOSE, CLOSE, CLOSE, OPEN, OPEN]
    assert expert.phase == "retreat" and expert.steps_in_phase == 2


def test_the_path_wobble_is_smooth_and_fades_at_contact() -> None:
    """path_std > 0: every target moves by an Ornstein-Uhlenbeck offset, correlated over path_tau steps,
    full in free space and gone at the target; path_std = 0 draws nothing (the default demos unchanged)."""
    from vla.data.experts.base import POS_SCALE
    from vla.data.experts.lift import LiftExpert

    noise = ExpertNoise(
        action_std=0.0, speed_range=(1.0, 1.0), path_std=0.01, path_tau=20.0, contact_distance=0.05
    )
    expert = LiftExpert(np.random.default_rng(3), noise)
    expert.speed, expert.path_offset = 1.0, np.zeros(3)
    eef, target = np.zeros(3), np.array([0.02, 0.0, 0.0])  # 2 cm away: within the 5 cm fade
    far = np.array([0.5, 0.0, 0.0])  # 50 cm away: free space, no fade (x is clipped, y is not)
    y = np.array([expert.move_towards(eef, far, -1.0)[1] * POS_SCALE for _ in range(400)])
    lag1 = np.corrcoef(y[:-1], y[1:])[0, 1]
    assert lag1 > 0.9 and 0.003 < y.std() < 0.03  # smooth, about path_std
    at_target = expert.move_towards(target, target, 1.0)
    assert np.allclose(at_target[:3], 0.0)  # at the target (contact): no offset at all
    near = expert.move_towards(eef, target, -1.0)[:3] * POS_SCALE - target
    assert np.linalg.norm(near) <= 0.4 * np.linalg.norm(expert.path_offset) + 1e-9  # faded to 2/5 at 2 cm
    with pytest.raises(ValueError, match="path_tau"):
        ExpertNoise(path_tau=0.0)
    plain, rng = LiftExpert(np.random.default_rng(3), ExpertNoise()), np.random.default_rng(3)
    plain.move_towards(eef, target, -1.0)
    rng.normal(0.0, 0.05, 3)  # the one draw of the i.i.d. action noise
    assert not hasattr(plain, "path_offset") and plain.rng.random() == rng.random()  # off: nothing else drawn
