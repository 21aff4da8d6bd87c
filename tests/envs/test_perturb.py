"""Perturbations: paired draws per episode seed, wider initial ranges, one displacement, obs noise."""

from __future__ import annotations

import numpy as np
import pytest

from vla.envs import EnvConfig, RobosuiteEnv
from vla.envs.perturb import PerturbationConfig, Perturber, set_init_range_scale

LIFT_HALF_RANGE = 0.03  # robosuite Lift: cube x, y uniform in table centre +- 0.03


@pytest.fixture(scope="module")
def lift_env():
    env = RobosuiteEnv(EnvConfig(task="Lift"))
    yield env
    env.close()


def test_same_episode_seed_gives_the_same_draws() -> None:
    cfg = PerturbationConfig(displace_prob=0.5, obs_noise_std=0.01)
    a, b = Perturber(cfg, 7), Perturber(cfg, 7)
    assert (a.displace, a.displace_step) == (b.displace, b.displace_step)
    np.testing.assert_array_equal(a.displace_offset, b.displace_offset)
    obs = {"robot0_eef_pos": np.zeros(3)}
    np.testing.assert_array_equal(a.noisy(obs)["robot0_eef_pos"], b.noisy(obs)["robot0_eef_pos"])
    lo, hi = cfg.displace_distance
    assert lo <= np.linalg.norm(a.displace_offset) <= hi
    assert cfg.displace_window[0] <= a.displace_step <= cfg.displace_window[1]
    plans = {(p.displace_step, tuple(p.displace_offset)) for p in (Perturber(cfg, s) for s in range(20))}
    assert len(plans) == 20, "different episodes get different draws"
    # the draws do not depend on the probability: episodes displaced at 0.3 are displaced at 0.6 too
    low = [Perturber(PerturbationConfig(displace_prob=0.3), s) for s in range(50)]
    high = [Perturber(PerturbationConfig(displace_prob=0.6), s) for s in range(50)]
    assert all(h.displace for lo_, h in zip(low, high) if lo_.displace)
    assert sum(h.displace for h in high) > sum(lo_.displace for lo_ in low) > 0


def _cube_offsets(env: RobosuiteEnv, scale: float, n: int = 20) -> np.ndarray:
    env.set_perturbation(PerturbationConfig(init_range_scale=scale))
    out = []
    for seed in range(n):
        obs = env.reset(seed)
        out.append(obs["cube_pos"][:2] - env.env.table_offset[:2])
    env.set_perturbation(None)
    return np.array(out)


def test_init_range_scale_spreads_initial_positions(lift_env: RobosuiteEnv) -> None:
    nominal = _cube_offsets(lift_env, 1.0)
    assert np.abs(nominal).max() <= LIFT_HALF_RANGE + 1e-6
    wide = _cube_offsets(lift_env, 2.0)
    assert np.abs(wide).max() > LIFT_HALF_RANGE
    assert np.abs(wide).max() <= 2 * LIFT_HALF_RANGE + 1e-6
    # the same uniform draws, stretched: paired with the nominal episode of the same seed
    np.testing.assert_allclose(wide, 2 * nominal, atol=1e-9)
    # and scale 1 restores the task's ranges
    np.testing.assert_allclose(_cube_offsets(lift_env, 1.0), nominal, atol=1e-12)
    assert lift_env.env.placement_initializer.x_range == [-LIFT_HALF_RANGE, LIFT_HALF_RANGE]
    set_init_range_scale(lift_env.env, 1.0)


def test_displacement_moves_the_cube_by_the_drawn_offset(lift_env: RobosuiteEnv) -> None:
    cfg = PerturbationConfig(displace_prob=1.0, displace_window=(6, 9), displace_distance=(0.04, 0.05))
    runs = []
    for _ in range(2):  # the same episode seed twice: the same displacement
        lift_env.set_perturbation(cfg)
        obs = lift_env.reset(3)
        perturber = lift_env.perturber
        positions, jump = {0: obs["cube_pos"].copy()}, None
        for _ in range(12):
            before = obs["cube_pos"].copy()
            obs, _, _, _ = lift_env.step(np.zeros(7))
            if lift_env.steps == perturber.displace_step:
                jump = (before, obs["cube_pos"].copy())
            positions[lift_env.steps] = obs["cube_pos"].copy()
        assert jump is not None
        before, after = jump
        np.testing.assert_allclose(after[:2] - before[:2], perturber.displace_offset, atol=1e-3)
        assert abs(after[2] - before[2]) < 1e-3
        assert abs(positions[12][2] - before[2]) < 1e-3, "the cube stays on the table"
        np.testing.assert_allclose(positions[12][:2], after[:2], atol=2e-3)  # and stays where it was put
        assert perturber.events == [
            {
                "kind": "displace",
                "step": perturber.displace_step,
                "offset": list(perturber.displace_offset),
                "applied": True,
                "object": "cube",
            }
        ]
        runs.append((perturber.displace_step, positions[12]))
    lift_env.set_perturbation(None)
    assert runs[0][0] == runs[1][0]
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_displacement_is_skipped_while_the_gripper_touches_the_object(lift_env, monkeypatch) -> None:
    import vla.envs.perturb as perturb

    monkeypatch.setattr(perturb, "touches_gripper", lambda raw_env, obj: True)
    lift_env.set_perturbation(PerturbationConfig(displace_prob=1.0, displace_window=(1, 1)))
    lift_env.reset(0)
    lift_env.step(np.zeros(7))
    events = lift_env.perturber.events
    lift_env.set_perturbation(None)
    assert events[0]["applied"] is False and "gripper" in events[0]["reason"]


def test_door_records_that_no_displacement_applies() -> None:
    env = RobosuiteEnv(EnvConfig(task="Door"))
    try:
        env.set_perturbation(PerturbationConfig(displace_prob=1.0, displace_window=(2, 2)))
        env.reset(0)
        for _ in range(3):
            env.step(np.zeros(env.action_dim))
        (event,) = env.perturber.events
        assert event["kind"] == "displace" and event["step"] == 2 and event["applied"] is False
        assert "hinged" in event["reason"]
    finally:
        env.close()


def test_obs_noise_changes_low_dim_floats_only(lift_env: RobosuiteEnv) -> None:
    obs = lift_env.reset(0)
    obs["agentview_image"] = np.full((8, 8, 3), 7, dtype=np.uint8)
    obs["agentview_depth"] = np.ones((8, 8, 1), dtype=np.float32)
    noisy = Perturber(PerturbationConfig(obs_noise_std=0.01), 0).noisy(obs)
    assert set(noisy) == set(obs)
    for key, value in obs.items():
        if value.dtype.kind == "f" and value.ndim == 1:
            assert noisy[key].dtype == value.dtype and noisy[key].shape == value.shape
            assert not np.array_equal(noisy[key], value), key
            assert np.abs(noisy[key] - value).max() < 0.1
        else:
            np.testing.assert_array_equal(noisy[key], value)
    clean = Perturber(PerturbationConfig(), 0).noisy(obs)
    assert all(clean[k] is obs[k] for k in obs)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"init_range_scale": -1.0}, "init_range_scale"),
        ({"init_range_scale": float("nan")}, "init_range_scale"),
        ({"displace_prob": 1.5}, "displace_prob"),
        ({"displace_distance": (0.06, 0.03)}, "displace_distance"),
        ({"displace_distance": (0.03,)}, "displace_distance"),
        ({"displace_window": (0, 10)}, "displace_window"),
        ({"displace_window": (20, 10)}, "displace_window"),
        ({"displace_window": (1.5, 10)}, "displace_window"),
        ({"displace_only_if_free": "yes"}, "displace_only_if_free"),
        ({"obs_noise_std": -0.1}, "obs_noise_std"),
    ],
)
def test_invalid_config_names_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        PerturbationConfig(**kwargs)


def test_lists_from_yaml_are_accepted() -> None:
    cfg = PerturbationConfig(displace_distance=[0.01, 0.02], displace_window=[5, 6])
    assert cfg.displace_distance == (0.01, 0.02) and cfg.displace_window == (5, 6)
    assert not cfg.active and PerturbationConfig(displace_prob=0.1).active
