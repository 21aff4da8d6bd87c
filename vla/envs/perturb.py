"""Evaluation-time perturbations, paired across strategies: wider initial object ranges (LIBERO-Pro-style
position shifts), one mid-episode displacement of the task object, Gaussian noise on low-dim observations,
and a wrong instruction (`instruction_shift`: another task's of the same suite, which shows whether a policy
reads its instruction at all; the rollout runner applies it, `vla.envs.libero_tasks.shifted_instruction`).

Every random choice of an episode comes from its seed alone (`derive_seed(seed, "perturb")`), so each
strategy evaluated on episode seed s meets the same perturbation. The draws are made in a fixed order
whatever the config, so configs differing only in `displace_prob` displace nested sets of episodes
(every episode displaced at p=0.3 is displaced at p=0.5, by the same offset at the same step).

`RobosuiteEnv` applies them itself: `env.set_perturbation(PerturbationConfig(...))`, then every
`env.reset(seed)` makes this episode's `Perturber(cfg, seed)` (`env.perturber`), scales the placement
ranges (`before_reset`), and every `env.step` applies `after_step` and `noisy`; the last step's
`info["perturbations"]` holds the events ([{"kind", "step", "offset", "applied", ...}]). The
rollout runner passes `perturbation=` to every env, in this process or in worker processes.

Step numbering: `step` is the number of control steps taken in the episode (`RobosuiteEnv.steps` after
the increment), so the displacement drawn for step k happens right after the k-th action and the
observation that follows it (the input of action k+1) already shows the object at its new place.

Hinged tasks (Door: `TaskSpec.object_key` is None) have no free object: the door's frame could be moved,
but that changes the task (the handle leaves the reachable, trained-on region) rather than disturbing
it, so the displacement is not applied and its event records `applied=False` with the reason.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from vla.utils.seeding import derive_seed


class PerturbedEnv(Protocol):
    """What a Perturber needs of the env it perturbs: the simulator (`env`), the task's facts (`spec`:
    its object key) and how a raw observation becomes the env's own. RobosuiteEnv is one; nothing here
    imports it, so the env imports this module and not the other way round."""

    env: Any
    spec: Any

    def observe(self, raw: dict) -> dict[str, np.ndarray]: ...


_NOMINAL_RANGES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # sampler -> (x_range, y_range)
_FREE_JOINT = 0  # mujoco.mjtJoint.mjJNT_FREE
_NON_LOW_DIM_SUFFIXES = ("_image", "_depth", "_segmentation_instance", "_segmentation_class")


@dataclass
class PerturbationConfig:
    """What to perturb in an evaluation episode. The defaults perturb nothing."""

    init_range_scale: float = 1.0  # placement x/y ranges scaled about their centres; >1 leaves the demo range
    displace_prob: float = 0.0  # probability that an episode gets one mid-episode displacement
    displace_distance: tuple[float, float] = (0.03, 0.06)  # metres, in a random planar direction
    displace_window: tuple[int, int] = (10, 40)  # control steps (inclusive) in which it happens
    displace_only_if_free: bool = True  # skip it when the object touches the gripper (held or pushed)
    obs_noise_std: float = 0.0  # Gaussian noise on low-dim float observations (never on images)
    instruction_shift: int = 0  # >0: the instruction of the task this many places on in its suite

    def __post_init__(self) -> None:
        self.init_range_scale = _number(self.init_range_scale, "init_range_scale")
        if self.init_range_scale < 0:
            raise ValueError(f"PerturbationConfig.init_range_scale must be >= 0, got {self.init_range_scale}")
        self.displace_prob = _number(self.displace_prob, "displace_prob")
        if not 0.0 <= self.displace_prob <= 1.0:
            raise ValueError(f"PerturbationConfig.displace_prob must be in [0, 1], got {self.displace_prob}")
        lo, hi = _pair(self.displace_distance, "displace_distance")
        lo, hi = _number(lo, "displace_distance"), _number(hi, "displace_distance")
        if not 0.0 <= lo <= hi:
            raise ValueError(
                f"PerturbationConfig.displace_distance must be (min, max) with 0 <= min <= max metres, "
                f"got {self.displace_distance}"
            )
        self.displace_distance = (lo, hi)
        first, last = _pair(self.displace_window, "displace_window")
        if not all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in (first, last)):
            raise ValueError(
                f"PerturbationConfig.displace_window must hold two integer steps, got {self.displace_window}"
            )
        if not 1 <= first <= last:
            raise ValueError(
                f"PerturbationConfig.displace_window must be (first, last) with 1 <= first <= last, "
                f"got {self.displace_window}"
            )
        self.displace_window = (int(first), int(last))
        if not isinstance(self.displace_only_if_free, bool | np.bool_):
            raise ValueError(
                f"PerturbationConfig.displace_only_if_free must be a bool, got {self.displace_only_if_free!r}"
            )
        self.displace_only_if_free = bool(self.displace_only_if_free)
        self.obs_noise_std = _number(self.obs_noise_std, "obs_noise_std")
        if self.obs_noise_std < 0:
            raise ValueError(f"PerturbationConfig.obs_noise_std must be >= 0, got {self.obs_noise_std}")
        shift = self.instruction_shift
        if isinstance(shift, bool) or not isinstance(shift, int | np.integer) or shift < 0:
            raise ValueError(f"PerturbationConfig.instruction_shift must be an integer >= 0, got {shift!r}")
        self.instruction_shift = int(shift)

    @property
    def active(self) -> bool:
        """Whether this config perturbs anything at all."""
        return self.physical or self.instruction_shift > 0

    @property
    def physical(self) -> bool:
        """Whether it perturbs the scene or the observations (what the env applies), not only the words."""
        return self.init_range_scale != 1.0 or self.displace_prob > 0 or self.obs_noise_std > 0


def _number(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"PerturbationConfig.{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"PerturbationConfig.{name} must be finite, got {value}")
    return float(value)


def _pair(value: Any, name: str) -> tuple:
    if isinstance(value, str) or not hasattr(value, "__len__") or len(value) != 2:
        raise ValueError(f"PerturbationConfig.{name} must be a pair (min, max), got {value!r}")
    return tuple(value)


class Perturber:
    """The perturbations of one episode, drawn at construction from (config, episode seed)."""

    def __init__(self, cfg: PerturbationConfig | None, seed: int) -> None:
        self.cfg = cfg if cfg is not None else PerturbationConfig()
        self.seed = int(seed)
        rng = np.random.default_rng(derive_seed(self.seed, "perturb"))
        # Always four uniforms in this order, whatever the config (see the module docstring).
        u_apply, u_distance, u_angle, u_step = rng.random(4)
        lo, hi = self.cfg.displace_distance
        distance = lo + u_distance * (hi - lo)
        angle = 2.0 * math.pi * u_angle
        first, last = self.cfg.displace_window
        self.displace = bool(u_apply < self.cfg.displace_prob)
        self.displace_step = min(first + int(u_step * (last - first + 1)), last)
        self.displace_offset = np.array([distance * math.cos(angle), distance * math.sin(angle)])
        self._start_episode()

    def _start_episode(self) -> None:
        self._noise_rng = np.random.default_rng(derive_seed(self.seed, "perturb", "obs_noise"))
        self._displaced = False
        self.events: list[dict] = []

    # reset ------------------------------------------------------------------------------------------
    def before_reset(self, env: PerturbedEnv) -> None:
        """Set the placement ranges for the coming `env.reset(seed)` (restores them when the scale is 1).

        It also (re)starts the episode: events cleared, displacement re-armed, noise stream rewound."""
        scale = self.cfg.init_range_scale
        if scale != 1.0 and getattr(env.env, "hard_reset", False):
            raise ValueError(
                "PerturbationConfig.init_range_scale needs an env made with hard_reset=False "
                "(a hard reset may rebuild the placement sampler and drop the scaling)"
            )
        self._start_episode()
        touched = set_init_range_scale(env.env, scale)
        if scale != 1.0:
            self.events.append(
                {"kind": "init_range", "step": 0, "offset": None, "applied": bool(touched), "scale": scale}
            )

    # steps ------------------------------------------------------------------------------------------
    def after_step(self, env: PerturbedEnv, step: int, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Displace the task object once, at the drawn step; returns the obs to use from here on.

        When it moves the object it returns fresh observations (`env.env._get_observations(force_update=True)`
        through the env's `observe`); otherwise it returns `obs` itself. Position z and orientation are
        kept; the object's velocity is zeroed.
        """
        if not self.displace or self._displaced or step != self.displace_step:
            return obs
        self._displaced = True
        event = {
            "kind": "displace",
            "step": int(step),
            "offset": [float(v) for v in self.displace_offset],
            "applied": False,
        }
        self.events.append(event)
        key = env.spec.object_key
        if key is None:
            event["reason"] = "no free object (hinged task)"
            return obs
        raw = env.env
        obj = find_task_object(raw, key)
        event["object"] = obj.name
        joint = obj.joints[0] if obj.joints else None
        if joint is None or raw.sim.model.jnt_type[raw.sim.model.joint_name2id(joint)] != _FREE_JOINT:
            event["reason"] = f"object {obj.name!r} has no free joint"
            return obs
        if self.cfg.displace_only_if_free and touches_gripper(raw, obj):
            event["reason"] = "object touches the gripper"
            return obs
        qpos = np.array(raw.sim.data.get_joint_qpos(joint), dtype=np.float64)
        qpos[:2] += self.displace_offset
        raw.sim.data.set_joint_qpos(joint, qpos)
        raw.sim.data.set_joint_qvel(joint, np.zeros(6))
        raw.sim.forward()
        event["applied"] = True
        return env.observe(raw._get_observations(force_update=True))

    def noisy(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """A copy of `obs` with N(0, obs_noise_std) added to low-dim float arrays; images pass unchanged."""
        std = self.cfg.obs_noise_std
        if std == 0:
            return dict(obs)
        out = {}
        for key, value in obs.items():
            arr = np.asarray(value)
            if is_low_dim_float(key, arr):
                out[key] = (arr + self._noise_rng.normal(0.0, std, arr.shape)).astype(arr.dtype)
            else:
                out[key] = value
        return out

    # convenience for drivers outside RobosuiteEnv -------------------------------------------------
    def summary(self) -> dict:
        """A JSON-ready record of the drawn plan and what happened, for evaluation records."""
        return {
            "seed": self.seed,
            "displace": self.displace,
            "displace_step": self.displace_step,
            "displace_offset": [float(v) for v in self.displace_offset],
            "events": [dict(e) for e in self.events],
        }


# helpers usable without a Perturber -----------------------------------------------------------------
def is_low_dim_float(key: str, value: np.ndarray) -> bool:
    """A per-env low-dim float observation (not an image, depth or segmentation map)."""
    return value.dtype.kind == "f" and value.ndim <= 1 and not key.endswith(_NON_LOW_DIM_SUFFIXES)


def _range_samplers(sampler) -> list:
    """The samplers with x/y ranges under `sampler` (recursing into SequentialCompositeSampler)."""
    if sampler is None:
        return []
    if hasattr(sampler, "samplers"):
        return [s for sub in sampler.samplers.values() for s in _range_samplers(sub)]
    if hasattr(sampler, "x_range") and hasattr(sampler, "y_range") and sampler.name != "HideSampler":
        return [sampler]
    return []


def set_init_range_scale(raw_env, scale: float) -> list[str]:
    """Scale the x/y ranges of `raw_env.placement_initializer` (a robosuite env) about their centres,
    relative to the ranges first seen (the task's nominal ones); scale 1 restores them. Returns the
    names of the samplers it set. Takes effect at the next reset."""
    if scale < 0:
        raise ValueError(f"init_range_scale must be >= 0, got {scale}")
    names = []
    for sampler in _range_samplers(getattr(raw_env, "placement_initializer", None)):
        if sampler not in _NOMINAL_RANGES:
            _NOMINAL_RANGES[sampler] = (tuple(sampler.x_range), tuple(sampler.y_range))
        (x0, x1), (y0, y1) = _NOMINAL_RANGES[sampler]
        sampler.x_range = _scaled(x0, x1, scale)
        sampler.y_range = _scaled(y0, y1, scale)
        names.append(sampler.name)
    return names


def _scaled(lo: float, hi: float, scale: float) -> list[float]:
    if scale == 1.0:
        return [lo, hi]
    centre, half = (lo + hi) / 2.0, (hi - lo) / 2.0
    return [centre - scale * half, centre + scale * half]


def find_task_object(raw_env, object_key: str):
    """The MujocoObject behind a pose key such as "cube_pos" (its name is the key without "_pos")."""
    name = object_key.removesuffix("_pos")
    for obj in raw_env.model.mujoco_objects:
        if obj.name == name:
            return obj
    raise ValueError(
        f"no object named {name!r} (from key {object_key!r}) in {type(raw_env).__name__}; "
        f"objects: {[o.name for o in raw_env.model.mujoco_objects]}"
    )


def touches_gripper(raw_env, obj) -> bool:
    """Whether any robot gripper is in contact with `obj` (holding or pushing it)."""
    for robot in raw_env.robots:
        grippers = robot.gripper.values() if isinstance(robot.gripper, dict) else [robot.gripper]
        if any(raw_env.check_contact(g, obj) for g in grippers):
            return True
    return False
