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

pytest.importorskip("libero", reason="LIBERO is installed by `make install` (the libero extra)")

from vla.envs.libero import LiberoEnv, matches_official, official_states, read_init_states
from vla.envs.libero_tasks import LIBERO_TASKS, SUITE_CAPS, WAIT_STEPS, official_seed
from vla.envs.robosuite_env import EnvConfig

ROOT = Path(__file__).resolve().parents[2]


def test_our_table_is_the_installed_suites() -> None:
    from vla.envs.libero import _task_files

    for name, task in LIBERO_TASKS.items():
        bddl, init, language = _task_files(name)
        assert language == task.instruction, name
        text = Path(bddl).read_text()
        assert task.target in text and task.goal in text, name
        assert official_states(name).shape[0] == 50, init


@pytest.mark.parametrize("task", ["libero_spatial-0", "libero_object-0"])
def test_official_state_zero_after_the_wait_steps_is_not_a_success(task: str) -> None:
    env = LiberoEnv(EnvConfig(task=task))
    obs = env.reset(official_seed(0))
    assert env.steps == WAIT_STEPS and not env.is_success()
    state = env.get_state()
    assert matches_official(task, official_states(task)[0])
    assert obs["object-state"].shape == (20,) and obs["robot0_eef_axisangle"].shape == (3,)
    again = env.reset(official_seed(0))  # the same state again: fixtures' jitter seeded too
    np.testing.assert_allclose(env.get_state(), state, atol=1e-9)
    np.testing.assert_allclose(again["object-state"], obs["object-state"], atol=1e-9)
    suite = LIBERO_TASKS[task].suite
    assert env.cfg.max_steps == SUITE_CAPS[suite]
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
        from vla.envs.robosuite_env import EnvConfig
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

    env = gymnasium.make("vla/libero_spatial-0-v0")
    check_env(env.unwrapped, skip_render_check=True)
    _, info = env.reset(options={"episode_seed": official_seed(3)})
    assert (
        info["seed"] == official_seed(3)
        and info["instruction"] == LIBERO_TASKS["libero_spatial-0"].instruction
    )
    env.close()


@pytest.mark.slow
@pytest.mark.parametrize("task", ["libero_spatial-4", "libero_object-7"])
def test_the_scripted_expert_puts_the_object_in_place(task: str) -> None:
    """The drawer bowl and the milk carton: the suites' hardest cases for the expert (89% and 80% of
    attempts in the check); seed 0 succeeds within the cap."""
    from vla.data.collect import run_expert_episode

    env = LiberoEnv(EnvConfig(task=task))
    success, episode = run_expert_episode(env, task, seed=0)
    assert success and len(episode) < env.cfg.max_steps - WAIT_STEPS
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
