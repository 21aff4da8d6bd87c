"""The gymnasium ids `vla/<Task>-v0`, registered without importing any simulator: `import vla` registers
them, and the env class (vla.envs.gym.VLAEnv) loads only when one is made."""

from __future__ import annotations

from vla.envs.tasks import TASKS


def register_all() -> list[str]:
    """Register vla/<Task>-v0 for every task this package knows (idempotent), each with its rollout cap
    as `max_episode_steps` (lerobot-eval reads it from the spec)."""
    import gymnasium

    ids = []
    for task, spec in TASKS.items():
        env_id = f"vla/{task}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(
                env_id,
                entry_point="vla.envs.gym:VLAEnv",
                kwargs={"task": task},
                max_episode_steps=spec.max_steps,
            )
        ids.append(env_id)
    return ids
