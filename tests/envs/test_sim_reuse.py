"""Resets that reuse the compiled scene give the same episodes as robosuite's own resets, compile once, and
keep what an episode changes in its model to that episode."""

from __future__ import annotations

import numpy as np

import vla.envs.sim_reuse as sim_reuse
from tests.helpers import RunIf

XML = '<mujoco><worldbody><body><geom size="{}"/></body></worldbody></mujoco>'


def test_one_compile_per_scene_and_every_caller_gets_its_own_copy():
    sim_reuse.clear()
    before = sim_reuse.compiles
    first, second = sim_reuse.compiled_model(XML.format(1)), sim_reuse.compiled_model(XML.format(1))
    assert sim_reuse.compiles - before == 1
    first.geom_size[0, 0] = 5.0  # as a perturbation might
    assert second.geom_size[0, 0] == 1.0 and sim_reuse.compiled_model(XML.format(1)).geom_size[0, 0] == 1.0
    for size in range(2, 2 + sim_reuse.MAX_MODELS):  # the cache keeps the scenes seen last
        sim_reuse.compiled_model(XML.format(size))
    assert len(sim_reuse._models) == sim_reuse.MAX_MODELS
    sim_reuse.compiled_model(XML.format(1))
    assert sim_reuse.compiles - before == 2 + sim_reuse.MAX_MODELS


def episode(env, seed: int, steps: int = 15) -> np.ndarray:
    env.reset(seed)
    rng = np.random.default_rng(seed % 1000)
    states = [env.get_state()]
    for _ in range(steps):
        env.step(rng.uniform(-1, 1, 7))
        states.append(env.get_state())
    return np.stack(states)


@RunIf(libero=True)
def test_libero_starts_and_episodes_are_bit_identical_with_one_compile():
    """Official and sampled starts of one LIBERO task, under robosuite's own hard resets and then through
    the cache (a fresh env each): the same states, step by step, from one compiled model."""
    from vla.envs import EnvConfig
    from vla.envs.libero import LiberoEnv
    from vla.envs.libero_tasks import official_seed

    seeds = [official_seed(0), official_seed(1), 3, official_seed(0)]
    with sim_reuse.disabled():
        env = LiberoEnv(EnvConfig(task="libero_goal-3"))
        plain = [episode(env, s) for s in seeds]
        env.close()
    sim_reuse.uninstall()  # the env installs it itself
    sim_reuse.clear()
    before = sim_reuse.compiles
    env = LiberoEnv(EnvConfig(task="libero_goal-3"))
    env.reset(seeds[0])
    env.env.sim.model.geom_size[:] *= 2.0  # an episode that changes its model: the next reset forgets it
    reused = [episode(env, s) for s in seeds]
    env.close()
    for seed, a, b in zip(seeds, plain, reused, strict=True):
        assert np.array_equal(a, b), f"seed {seed}: the episode changed"
    assert sim_reuse.compiles - before == 1  # the env's build; its 5 hard resets took copies
