"""A LIBERO task as one of our envs: the same seeded interface as `RobosuiteEnv`, under the evaluation
protocol of the AAC authors' LIBERO client (Adaptive-Action-Chunking/libero).

- Initial states. A negative seed `-(i + 1)` starts from the task's official init state i (the suite's
  `.pruned_init` file, 50 per task), read as an array with `torch.load(weights_only=True)` and numpy's
  array types allowed, never a free unpickle. Any other seed draws a fresh placement from LIBERO's own
  sampler (`np.random.seed(seed)` then a reset), which is how pilot and demonstration states are made;
  `vla.envs.libero_states` checks that none equals an official state.
- The fixtures LIBERO places through the model (the spatial scenes' cabinet and stove) follow the global
  numpy RNG of the reset before `set_init_state`; it is seeded from the episode seed, so a state is the
  same on every run and for every strategy.
- A start is a function of the seed alone, whatever the env ran before: LIBERO's samplers are cut back
  to those of a fresh env (each reset used to add more, issue #44), the simulator data is cleared
  before the state is set, and `tests/envs/test_reset_determinism.py` resets seeds in two orders.
- Each episode starts with 10 steps of the dummy action `[0]*6 + [-1]` while objects settle; they count
  in the suite's cap (220 spatial, 280 object, 300 goal, 520 libero_10). Success is LIBERO's `done`.
- `reset(seed, options={"sim_state": s})` starts from a simulator state `get_state()` returned (no wait
  steps: it is a moment of an episode), in the scene (fixtures) of `seed`.
- Observations: robosuite's proprioception, `robot0_eef_axisangle` (the authors' rotation state), and
  `object-state`: every object and fixture of the suite's scenes in one fixed layout per suite, with the
  drawers', the stove knob's and the microwave door's joints (`vla.envs.libero_scene`). Nothing in it is
  chosen by the task: the instruction alone says what to do. Cameras `agentview` and
  `robot0_eye_in_hand`, flipped on both axes as the authors do (LIBERO renders bottom-up), so row 0 is
  the top as everywhere in this package.
"""

from __future__ import annotations

import logging
from functools import cache
from pathlib import Path

import numpy as np

from vla.envs import sim_reuse
from vla.envs.base import checked_action, make_gl_current, render_video_frame
from vla.envs.libero_bddl import Instance, Predicate, read_bddl
from vla.envs.libero_scene import SceneLayout, check_articulation, scene_layout
from vla.envs.libero_tasks import DUMMY_ACTION, LIBERO_TASKS, WAIT_STEPS, official_index, suite_tasks
from vla.envs.perturb import PerturbationConfig
from vla.envs.rendering import check_offscreen_gl, configure_gl
from vla.utils.seeding import derive_seed


def quat2axisangle(quat: np.ndarray) -> np.ndarray:
    """Axis-angle of an xyzw quaternion, as robosuite's transform_utils (without modifying the input)."""
    x, y, z, w = (float(v) for v in quat)
    w = min(max(w, -1.0), 1.0)
    den = np.sqrt(1.0 - w * w)
    if np.isclose(den, 0.0):
        return np.zeros(3)
    return np.array([x, y, z]) * 2.0 * np.arccos(w) / den


@cache
def _task_files(name: str) -> tuple[str, str, str]:
    """(bddl file, init-states file, the benchmark's own language) of a task, from the installed suite."""
    from vla.envs.libero_setup import setup_libero

    setup_libero()
    from libero.libero import benchmark, get_libero_path

    task = LIBERO_TASKS[name]
    suite = benchmark.get_benchmark_dict()[task.suite]()
    entry = suite.get_task(task.index)
    init = Path(get_libero_path("init_states")) / entry.problem_folder / entry.init_states_file
    return suite.get_task_bddl_file_path(task.index), str(init), entry.language


def read_init_states(path: str | Path) -> np.ndarray:
    """A LIBERO init-state file (`torch.save` of one float64 array [n, 1 + nq + nv]) as that array.
    torch's restricted unpickler with numpy's array types allowed: any other object in the file is refused."""
    import torch

    allowed = [np.ndarray, np.dtype, type(np.dtype("float64"))]
    try:
        from numpy.core.multiarray import _reconstruct
    except ImportError:  # numpy >= 2
        from numpy._core.multiarray import _reconstruct
    allowed.append(_reconstruct)
    try:
        with torch.serialization.safe_globals(allowed):
            states = torch.load(path, weights_only=True)
    except Exception as err:
        raise ValueError(f"{path}: not a LIBERO init-state file that holds only an array ({err})") from None
    if not isinstance(states, np.ndarray) or states.ndim != 2 or states.dtype != np.float64:
        raise ValueError(f"{path}: expected a float64 array [n, state size], got {type(states).__name__}")
    return states


@cache
def official_states(name: str) -> np.ndarray:
    return read_init_states(_task_files(name)[1])


@cache
def suite_layout(suite: str) -> SceneLayout:
    """The fixed layout of `object-state` for every task of `suite` (`vla.envs.libero_scene`)."""
    return scene_layout(suite, [_task_files(name)[0] for name in suite_tasks(suite)])


def task_goal(name: str) -> tuple[Predicate, ...]:
    """The task's BDDL goal: what its scripted expert plans from (never part of the state)."""
    return read_bddl(_task_files(name)[0])[1]


class LiberoEnv:
    """A LIBERO task behind RobosuiteEnv's interface (reset(seed), step, success, frames, state)."""

    def __init__(self, cfg) -> None:
        """`cfg`: a LiberoConfig (`vla.envs.config`), which checked the task and cameras and looked up the
        task's facts (`task`: suite, index, instruction, cap)."""
        if cfg.kind != "libero":
            raise ValueError(f"a LiberoEnv takes a config of kind 'libero', got {cfg.kind!r} ({cfg.task})")
        self.cfg, self.task = cfg, cfg.facts
        if cfg.cameras or cfg.video_camera:
            configure_gl(cfg.gl_backend)
            check_offscreen_gl()
        bddl, _, language = _task_files(cfg.task)
        if language != self.task.instruction:
            raise ValueError(f"{cfg.task}: the suite says {language!r}, our table {self.task.instruction!r}")
        from libero.libero.envs.env_wrapper import ControlEnv

        sim_reuse.install()  # every reset rebuilds the simulator: from one compiled model, not the XML
        logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
        rendering = bool(cfg.cameras or cfg.video_camera)
        self.control = ControlEnv(
            bddl_file_name=bddl,
            use_camera_obs=bool(cfg.cameras),
            has_offscreen_renderer=rendering,
            camera_names=list(cfg.cameras) or ["agentview"],
            camera_heights=cfg.image_size,
            camera_widths=cfg.image_size,
            control_freq=cfg.control_freq,
            horizon=cfg.cap + WAIT_STEPS + 1,  # LIBERO's own cap, past ours
            ignore_done=True,  # capped here
        )
        self.env = self.control.env  # the robosuite env underneath, which the experts read poses from
        self._property_samplers = len(self.env.object_property_initializers)  # see _forget_history
        self.instances: tuple[Instance, ...] = read_bddl(bddl)[0]
        self.layout = suite_layout(self.task.suite)
        check_articulation(self.env.sim, self.instances)
        models = {**self.env.fixtures_dict, **self.env.objects_dict}
        self._bodies = {
            i.name: self.env.sim.model.body_name2id(models[i.name].root_body) for i in self.instances
        }
        self._filled = self.layout.assign(self.instances, self._positions())
        self.steps = 0
        self.perturber = None

    # --- the RobosuiteEnv interface ----------------------------------------------------------------
    @property
    def action_dim(self) -> int:
        return 7

    @property
    def instruction(self) -> str:
        return self.task.instruction

    def set_perturbation(self, cfg) -> None:
        """Only the words may be perturbed here (`instruction_shift`, which the rollout runner applies)."""
        from vla.utils.config import build_dataclass

        if cfg is not None and build_dataclass(PerturbationConfig, cfg, "perturbation").physical:
            raise ValueError(
                f"{self.cfg.task}: only perturbation.instruction_shift is implemented for LIBERO envs, "
                f"got {cfg}"
            )

    def reset(self, seed: int, options: dict | None = None) -> dict[str, np.ndarray]:
        make_gl_current(self.env.sim)
        start = self._initial_state(seed)
        given = (options or {}).get("sim_state")
        if given is not None:
            given = np.asarray(given, dtype=np.float64)
            if given.shape != start.shape:
                raise ValueError(
                    f"{self.cfg.task}: options['sim_state'] has shape {list(given.shape)}, expected "
                    f"{list(start.shape)} (what get_state() returns)"
                )
        if given is not None or official_index(seed) is not None:  # a sampled start is the scene just built
            self._restart_from(start if given is None else given)
        self.steps = 0
        if given is not None:  # a moment of an episode: no settling, the slots as the state places them
            self._filled = self.layout.assign(self.instances, self._positions())
            return self._obs(self.env._get_observations(force_update=True))
        obs = None
        for _ in range(WAIT_STEPS):
            obs, _, _, _ = self.control.step(np.asarray(DUMMY_ACTION))
            self.steps += 1
        self._filled = self.layout.assign(self.instances, self._positions())  # fixed for the episode
        return self._obs(obs)

    def _positions(self) -> dict[str, np.ndarray]:
        return {name: np.array(self.env.sim.data.body_xpos[body]) for name, body in self._bodies.items()}

    def _initial_state(self, seed: int) -> np.ndarray:
        """The (time, qpos, qvel) an episode starts from, after a fresh scene (fixtures placed) for `seed`."""
        self._forget_history(seed)
        index = official_index(seed)
        if index is None:  # a fresh placement from LIBERO's sampler, a function of the seed
            np.random.seed(seed % 2**32)
            self.control.reset()
            state = self.get_state()
            if matches_official(self.cfg.task, state):  # pilot and demo states stay apart
                raise RuntimeError(f"{self.cfg.task}: seed {seed} drew one of the official init states")
            return state
        states = official_states(self.cfg.task)  # the fixtures' jitter (not in the state) from the episode
        if index >= len(states):
            raise ValueError(f"{self.cfg.task} has {len(states)} official init states, asked for #{index}")
        np.random.seed(derive_seed("libero-fixtures", self.cfg.task, index))
        self.control.reset()
        return states[index]

    def _forget_history(self, seed: int) -> None:
        """Undo what earlier resets left behind. Each LIBERO hard reset appends the scene's open/close and
        on/off samplers to `object_property_initializers` once more and every one of them draws, so the
        k-th reset of an env drew k numbers more than its first: the rest of the placement came from a
        shifted stream, the fixtures (not in a state) landed elsewhere and a sampled state was another
        (issue #44). Cut back to the length a fresh env's first reset sees, so its starts stay those.
        robosuite's own rng (the robot's init noise, zero here) is seeded from the episode too."""
        del self.env.object_property_initializers[self._property_samplers :]
        self.env.rng.bit_generator.state = np.random.default_rng(
            derive_seed("libero-rng", seed)
        ).bit_generator.state

    def _restart_from(self, state: np.ndarray) -> None:
        """All simulator data cleared (`mj_resetData`: warm start, ctrl, act, applied forces, mocap,
        userdata), then `state` set and forwarded once, with LIBERO's object-state bookkeeping.

        Not for a sampled start: LIBERO's hard reset has just built a new MjSim, robots and controllers,
        so nothing of an earlier episode is left, and the forced observable update in `set_init_state`
        would shift robosuite's sampling clocks a substep, making every observation one substep old."""
        self.env.sim.reset()
        self.control.set_init_state(state)

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, dict]:
        make_gl_current(self.env.sim)
        obs, reward, done, _ = self.control.step(checked_action(action, self.action_dim))
        self.steps += 1
        success = bool(done)
        truncated = self.steps >= self.cfg.cap
        return (
            self._obs(obs),
            float(reward),
            success or truncated,
            {"success": success, "truncated": truncated},
        )

    def is_success(self) -> bool:
        return bool(self.control.check_success())

    def get_state(self) -> np.ndarray:
        return np.asarray(self.control.get_sim_state())

    def render_frame(self) -> np.ndarray:
        return np.ascontiguousarray(render_video_frame(self.env.sim, self.cfg)[::-1, ::-1])  # as the cameras

    def close(self) -> None:
        self.control.close()

    # --- observations ------------------------------------------------------------------------------
    def _obs(self, raw: dict) -> dict[str, np.ndarray]:
        out = {k: np.asarray(v) for k, v in raw.items() if not k.endswith("_image")}
        out["robot0_eef_axisangle"] = quat2axisangle(out["robot0_eef_quat"])
        out["object-state"] = self.layout.state(
            self.env.sim, self._filled, self._bodies, out["robot0_eef_pos"]
        )
        for camera in self.cfg.cameras:
            key = f"{camera}_image"
            out[key] = np.ascontiguousarray(np.asarray(raw[key])[::-1, ::-1])
        return out


def matches_official(task: str, state: np.ndarray, atol: float = 1e-4) -> bool:
    """Whether a sim state (time, qpos, qvel) puts every joint where one of the task's official init
    states does: the check that pilot and demonstration states never reuse a test state."""
    official = official_states(task)
    if official.shape[1] != len(state):
        raise ValueError(f"{task}: a state of size {len(state)}, the official ones have {official.shape[1]}")
    return bool(np.any(np.all(np.abs(official[:, 1:] - np.asarray(state)[1:]) < atol, axis=1)))
