"""The one interface every env family implements (robosuite tasks, LIBERO tasks): what experts, data
collection, rollouts, workers and the gymnasium wrapper rely on, and nothing more."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

StepResult = tuple[dict[str, np.ndarray], float, bool, dict[str, Any]]


@runtime_checkable
class Env(Protocol):
    """Seeded resets (the same seed, the same initial state, for every strategy), 7-D actions in [-1, 1],
    `done` on success or at the cap with `info["success"]` / `info["truncated"]`, images row 0 at the top."""

    cfg: Any
    steps: int

    @property
    def action_dim(self) -> int: ...

    @property
    def instruction(self) -> str: ...

    def set_perturbation(self, cfg: Any) -> None: ...

    def reset(self, seed: int, options: dict | None = None) -> dict[str, np.ndarray]: ...

    def step(self, action: np.ndarray) -> StepResult: ...

    def is_success(self) -> bool: ...

    def get_state(self) -> np.ndarray: ...

    def render_frame(self) -> np.ndarray: ...

    def close(self) -> None: ...


def checked_action(action: np.ndarray, action_dim: int) -> np.ndarray:
    """`action` as float64 [action_dim], clipped to [-1, 1]; a wrong shape or a non-finite value is refused
    before it reaches the simulator."""
    action = np.asarray(action, dtype=np.float64)
    if action.shape != (action_dim,):
        raise ValueError(f"action has shape {action.shape}, expected ({action_dim},)")
    if not np.all(np.isfinite(action)):
        raise ValueError(f"action is not finite: {action}")
    return np.clip(action, -1.0, 1.0)


def make_gl_current(sim: Any) -> None:
    """robosuite's offscreen render never makes its own GL context current, so with several camera envs
    in one process each would draw through the context created last (right only while every env loads
    the same model and textures). Each env makes its own current before it steps or renders."""
    context = getattr(sim, "_render_context_offscreen", None)
    if context is not None:
        context.gl_ctx.make_current()


def render_video_frame(sim: Any, cfg: Any) -> np.ndarray:
    """`cfg.video_camera` at `cfg.video_size`, as MuJoCo renders it (bottom row first): each env family
    flips it to its own convention."""
    if not cfg.video_camera:
        raise ValueError("render_frame needs EnvConfig.video_camera")
    make_gl_current(sim)
    return sim.render(camera_name=cfg.video_camera, width=cfg.video_size, height=cfg.video_size)
