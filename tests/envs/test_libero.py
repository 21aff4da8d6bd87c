"""LIBERO on this machine: the import-time set-up (each patch needed), the official init states read as
arrays, our task table equal to the installed suites, the authors' protocol (wait steps, caps, success),
sampled states apart from the official ones, and the gymnasium ids."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import RunIf
from vla.envs import EnvConfig
from vla.envs.libero import LiberoEnv, matches_official, official_states, read_init_states
from vla.envs.libero_tasks import LIBERO_TASKS, SUITE_CAPS, WAIT_STEPS, official_seed

pytestmark = RunIf(libero=True)

ROOT = Path(__file__).resolve().parents[2]


def test_our_table_is_the_installed_suites() -> None:
    from vla.envs.libero import _task_files

    assert {t.suite for t in LIBERO_TASKS.values()} == set(SUITE_CAPS)
    for name, task in LIBERO_TASKS.items():
        _, init, language = _task_files(name)
        assert language == task.instruction, name
        assert official_states(name).shape[0] == 50, init
    assert len(LIBERO_TASKS) == 40 and SUITE_CAPS["libero_goal"] == 300 and SUITE_CAPS["libero_10"] == 520


@pytest.mark.parametrize(
    "task",
    [
        pytest.param("libero_spatial-0", marks=pytest.mark.slow),  # make test: the two newest suites
        pytest.param("libero_object-0", marks=pytest.mark.slow),
        "libero_goal-0",
        "libero_10-0",
    ],
)
def test_official_state_zero_after_the_wait_steps_is_not_a_success(task: str) -> None:
    env = LiberoEnv(EnvConfig(task=task))
    obs = env.reset(official_seed(0))
    assert env.steps == WAIT_STEPS and not env.is_success()
    state = env.get_state()
    assert matches_official(task, official_states(task)[0])
    assert obs["object-state"].shape == (env.layout.dim,) and obs["robot0_eef_axisangle"].shape == (3,)
    again = env.reset(official_seed(0))  # the same state again: fixtures' jitter seeded too
    np.testing.assert_allclose(env.get_state(), state, atol=1e-9)
    np.testing.assert_allclose(again["object-state"], obs["object-state"], atol=1e-9)
    suite = LIBERO_TASKS[task].suite
    assert env.cfg.cap == SUITE_CAPS[suite]
    steps = 0
    done = False
    while not done:
        _, _, done, info = env.step(np.zeros(7))
        steps += 1
    assert info["truncated"] and not info["success"] and steps == SUITE_CAPS[suite] - WAIT_STEPS
    env.close()


@pytest.mark.slow  # an integration run (make test-slow / test-all); its contract has a fast test in make test
def test_sampled_states_are_repeatable_and_never_official() -> None:
    task = "libero_object-3"
    env = LiberoEnv(EnvConfig(task=task))
    first = [env.reset(seed) and env.get_state() for seed in (0, 1, 7)]
    second = [env.reset(seed) and env.get_state() for seed in (0, 1, 7)]
    for a, b in zip(first, second, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)
    assert not np.allclose(first[0], first[1])
    env.reset(0)
    np.random.seed(0)
    env.control.reset()  # the state before the wait steps: still no official one
    assert not any(matches_official(task, s) for s in [*first, env.get_state()])
    env.close()


def test_init_states_are_read_as_arrays_and_nothing_else(tmp_path: Path) -> None:
    from vla.envs.libero import _task_files

    states = read_init_states(_task_files("libero_spatial-0")[1])
    assert states.dtype == np.float64 and states.shape == (50, 92)
    marker = tmp_path / "RAN"

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    crafted = tmp_path / "evil.pruned_init"
    with zipfile.ZipFile(crafted, "w") as z:
        z.writestr("archive/data.pkl", pickle.dumps(Payload(), protocol=2))
        z.writestr("archive/version", "3\n")
    with pytest.raises(ValueError, match=r"evil\.pruned_init: not a LIBERO init-state file"):
        read_init_states(crafted)
    assert not marker.exists()


@pytest.mark.slow  # four fresh interpreters that import LIBERO and build a scene
@pytest.mark.parametrize(
    ("patch", "task"), [("patch_assets", "libero_spatial-0"), ("patch_mount", "libero_object-0")]
)
def test_each_import_time_patch_is_needed(patch: str, task: str, tmp_path: Path) -> None:
    script = textwrap.dedent(
        f"""
        import vla.envs.libero_setup as setup
        setup.setup_libero({patch}=False)
        setup.setup_libero = lambda *args, **kwargs: None  # the env's own call must not patch it back
        from vla.envs.libero import LiberoEnv
        from vla.envs import EnvConfig
        LiberoEnv(EnvConfig(task={task!r})).reset(-1)
        print("BUILT")
        """
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT), "VLA_LIBERO_CONFIG_DIR": str(tmp_path / "cfg")}
    out = subprocess.run(
        [sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600
    )
    assert out.returncode != 0 and "BUILT" not in out.stdout, out.stdout[-1000:]
    control = subprocess.run(  # the same script with both patches builds: the one left out is what failed
        [sys.executable, "-c", script.replace(f"{patch}=False", "")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert control.returncode == 0 and "BUILT" in control.stdout, control.stderr[-2000:]
    assert not (Path.home() / ".libero").exists() or (tmp_path / "cfg" / "config.yaml").exists()


def test_nothing_is_written_under_site_packages_or_home() -> None:
    from vla.envs.libero_setup import config_dir, libero_package_dir, setup_libero

    setup_libero()
    assert not (libero_package_dir() / "assets").exists()
    assert (config_dir() / "config.yaml").is_file()


@pytest.mark.slow  # an integration run (make test-slow / test-all); its contract has a fast test in make test
def test_a_gymnasium_id_passes_the_env_checker() -> None:
    import gymnasium
    from gymnasium.utils.env_checker import check_env

    import vla  # noqa: F401  (registers the ids)

    for task in ("libero_spatial-0", "libero_goal-5", "libero_10-8"):
        env = gymnasium.make(f"vla/{task}-v0")
        check_env(env.unwrapped, skip_render_check=True)
        first, info = env.reset(options={"episode_seed": official_seed(3)})
        assert info["seed"] == official_seed(3) and info["instruction"] == LIBERO_TASKS[task].instruction
        state = env.unwrapped.get_state()  # a start taken again, in the same scene (its fixtures)
        options = {"episode_seed": official_seed(3), "sim_state": state}
        again, twice = env.reset(options=options)[0], env.reset(options=options)[0]
        np.testing.assert_array_equal(again["object_state"], twice["object_state"])
        np.testing.assert_array_equal(env.unwrapped.get_state(), state)
        # after a step MuJoCo's body poses are those before the step's integration; after a set, those of
        # the state: the same state's observation differs by one step of motion at most
        np.testing.assert_allclose(again["object_state"], first["object_state"], atol=1e-5)
        env.close()


@pytest.mark.slow
@pytest.mark.parametrize("task", ["libero_spatial-4", "libero_object-7"])
def test_the_scripted_expert_puts_the_object_in_place(task: str) -> None:
    """The drawer bowl and the milk carton: the suites' hardest cases for the expert (89% and 80% of
    attempts in the check); seed 0 succeeds within the cap."""
    from vla.data.collect import run_expert_episode

    env = LiberoEnv(EnvConfig(task=task))
    success, episode = run_expert_episode(env, task, seed=0)
    assert success and len(episode) < env.cfg.cap - WAIT_STEPS
    assert episode.attrs["instruction"] == LIBERO_TASKS[task].instruction
    env.close()


def test_both_env_families_implement_the_env_interface() -> None:
    from vla.envs.base import Env
    from vla.envs.make import make_env

    for task in ("Lift", "libero_object-0"):
        env = make_env(EnvConfig(task=task))
        assert isinstance(env, Env), type(env).__name__
        with pytest.raises(ValueError, match="action is not finite"):
            env.step(np.full(7, np.nan))
        env.close()


def test_one_state_of_the_goal_scene_gives_every_task_the_same_observation() -> None:
    """LIBERO-Goal's ten tasks share one scene: from one simulator state, two of them observe the same
    state, so the instruction alone says which goal to reach (nothing in the state is the task's)."""
    first, second = (LiberoEnv(EnvConfig(task=t)) for t in ("libero_goal-1", "libero_goal-7"))
    first.reset(3)
    for _ in range(5):
        first.step(np.r_[0.3, -0.2, 0.1, 0.0, 0.0, 0.0, -1.0])  # a moment of an episode, not a start
    state = first.get_state()
    a = first.reset(3, options={"sim_state": state})
    b = second.reset(3, options={"sim_state": state})
    assert a.keys() == b.keys() and first.instruction != second.instruction
    for key in ("object-state", "robot0_eef_pos", "robot0_eef_axisangle", "robot0_gripper_qpos"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    np.testing.assert_array_equal(second.get_state(), state)
    with pytest.raises(ValueError, match=r"options\['sim_state'\] has shape \[3\]"):
        first.reset(3, options={"sim_state": np.zeros(3)})
    for env in (first, second):
        env.close()


@pytest.mark.slow  # six official states; make test keeps the one-scene observation test
def test_identical_bowls_fill_their_slots_by_position_not_by_name() -> None:
    """The spatial target is always `akita_black_bowl_1`: the two bowls' slots follow where they stand
    (y, then x), so the state never says which of them the instruction means."""
    from vla.envs.libero_scene import Slot

    env = LiberoEnv(EnvConfig(task="libero_spatial-0"))
    for index in range(6):
        env.reset(official_seed(index))
        bowls = [env._filled[Slot("akita_black_bowl", r, ())] for r in (0, 1)]
        y = [env.env.sim.data.body_xpos[env._bodies[b]][1] for b in bowls]
        assert y[0] <= y[1]
        names = env.layout.feature_names()
        assert names[:2] == ["akita_black_bowl#0.present", "akita_black_bowl#0.x"]
    env.close()
    assert len(names) == env.layout.dim
