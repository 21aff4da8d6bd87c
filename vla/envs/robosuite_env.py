"""One robosuite 1.5 env behind a small, seeded interface shared by experts, data and rollouts. Its config
is the `robosuite` kind's (`vla.envs.config.RobosuiteConfig`), whose `make()` builds it."""

from __future__ import annotations

import logging

import numpy as np

from vla.envs.base import checked_action, make_gl_current, render_video_frame
from vla.envs.perturb import PerturbationConfig, Perturber
from vla.envs.rendering import check_offscreen_gl, configure_gl

logging.getLogger("robosuite_logs").setLevel(logging.ERROR)


class RobosuiteEnv:
    """Deterministic resets from a seed; success from `_check_success()`; images in opencv order."""

    def __init__(self, cfg) -> None:
        """`cfg`: a RobosuiteConfig; the task's facts (`spec`) are the ones it looked up."""
        if cfg.kind != "robosuite":
            raise ValueError(
                f"a RobosuiteEnv takes a config of kind 'robosuite', got {cfg.kind!r} ({cfg.task})"
            )
        self.cfg, self.spec = cfg, cfg.facts
        if cfg.cameras or cfg.video_camera:
            configure_gl(cfg.gl_backend)
            check_offscreen_gl()
        import robosuite

        logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
        robosuite.macros.IMAGE_CONVENTION = "opencv"  # one convention end to end: row 0 is the top
        self.env_kwargs = robosuite_kwargs(cfg)
        self.env = robosuite.make(cfg.task, seed=0, **self.env_kwargs)
        self._apply_render_settings()
        self.steps = 0
        self.perturb_cfg = None
        self.perturber = None

    def set_perturbation(self, cfg) -> None:
        """Perturb the next episodes (vla.envs.perturb.PerturbationConfig or its fields; None = nominal)."""
        from vla.utils.config import build_dataclass

        self.perturb_cfg = None if cfg is None else build_dataclass(PerturbationConfig, cfg, "perturbation")

    def _apply_render_settings(self) -> None:
        model = self.env.sim.model
        if not self.cfg.shadows:
            for i in range(model.nlight):
                model.light_castshadow[i] = 0
        if not self.cfg.reflections:
            model.mat_reflectance[:] = 0.0
        model.vis.quality.offsamples = self.cfg.multisamples

    @property
    def action_dim(self) -> int:
        return int(self.env.action_spec[0].shape[0])

    @property
    def instruction(self) -> str:
        return self.spec.instruction

    def reset(self, seed: int, options: dict | None = None) -> dict[str, np.ndarray]:
        if options:
            raise ValueError(
                f"{self.cfg.task}: reset takes no options {sorted(options)} (a robosuite task starts from its seed)"
            )

        # drawn from the episode seed alone: every strategy meets the same perturbations
        self.perturber = Perturber(self.perturb_cfg, seed)
        self.perturber.before_reset(self)
        # The placement sampler shares env.rng: reseeding it in place makes the reset a function of seed.
        # Nothing else survives an episode: robosuite's reset starts with mj_resetData (warm start, ctrl,
        # act, applied forces, mocap, userdata) and builds new controllers and gripper state (issue #44;
        # tests/envs/test_reset_determinism.py resets seeds in two orders).
        self.env.rng.bit_generator.state = np.random.default_rng(seed).bit_generator.state
        self.steps = 0
        make_gl_current(self.env.sim)
        return self.perturber.noisy(self.observe(self.env.reset()))

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, dict]:
        """Returns (obs, reward, done, info); done when the task succeeds or the cap is reached."""
        action = checked_action(action, self.action_dim)
        make_gl_current(self.env.sim)
        obs, reward, _, _ = self.env.step(action)
        self.steps += 1
        success = self.is_success()
        truncated = self.steps >= self.cfg.cap
        info = {"success": success, "truncated": truncated}
        obs = self.observe(obs)
        if self.perturber is not None:
            obs = self.perturber.noisy(self.perturber.after_step(self, self.steps, obs))
            if success or truncated:
                info["perturbations"] = list(self.perturber.events)
        return obs, float(reward), success or truncated, info

    def render_frame(self) -> np.ndarray:
        """One video frame [S, S, 3] uint8 from `video_camera`, top row first."""
        return np.ascontiguousarray(render_video_frame(self.env.sim, self.cfg)[::-1])

    def is_success(self) -> bool:
        return bool(self.env._check_success())

    def get_state(self) -> np.ndarray:
        return np.asarray(self.env.sim.get_state().flatten())

    def observe(self, obs: dict) -> dict[str, np.ndarray]:
        """A raw robosuite observation as ours (arrays); what a Perturber asks of an env (PerturbedEnv)."""
        out = {k: np.asarray(v) for k, v in obs.items()}
        return out

    def close(self) -> None:
        self.env.close()


def robosuite_kwargs(cfg) -> dict:
    """The keyword arguments of `robosuite.make` for this config (controller config included)."""
    from robosuite.controllers import load_composite_controller_config

    return {
        "robots": cfg.robot,
        "controller_configs": load_composite_controller_config(controller=cfg.controller, robot=cfg.robot),
        "has_renderer": False,
        "has_offscreen_renderer": bool(cfg.cameras or cfg.video_camera),
        "use_camera_obs": bool(cfg.cameras),
        "use_object_obs": cfg.use_object_obs,
        "camera_names": cfg.cameras or "agentview",
        "camera_heights": cfg.image_size,
        "camera_widths": cfg.image_size,
        "control_freq": cfg.control_freq,
        "horizon": cfg.cap + 1,  # robosuite's own cap, past ours
        "ignore_done": True,  # episodes are capped by the wrapper
        "hard_reset": False,  # reset in ~2 ms instead of ~190 ms
        "reward_shaping": False,
    }


def env_args(cfg) -> dict:
    """robomimic's `env_args` record, so a demo file says how to rebuild its env."""
    import robosuite

    return {
        "env_name": cfg.task,
        "type": 1,
        "env_version": robosuite.__version__,
        "env_kwargs": robosuite_kwargs(cfg),
    }
