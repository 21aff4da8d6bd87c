"""A start is a function of its seed alone (issue #44): two envs reset to the same seeds in opposite orders
meet bit-identical starts (MuJoCo's full integration state, the model's body poses, the observation), for
LIBERO's official states and sampled seeds and for robosuite tasks; and the comparison itself."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.helpers import RunIf
from vla.envs import EnvConfig
from vla.envs.determinism import (
    Row,
    Start,
    difference,
    difference_rows,
    load_starts,
    order_differences,
    save_starts,
)
from vla.envs.libero_tasks import LIBERO_TASKS, is_libero
from vla.envs.make import make_env
from vla.envs.tasks import TASKS

ROBOSUITE_TASKS = [name for name in TASKS if not is_libero(name)]
# official states 8, 5, 3 (seeds -9, -6, -4) and sampled seeds 3, 7: the starts issue #44 saw move. An even
# count: reversed, every seed is reset at another position and after another seed.
SEEDS = [-9, -6, 3, 7]
ROBOSUITE_SEEDS = [3, 7, 11, 20]  # robosuite tasks have no official states (no negative seeds)


def tasks(names: list[str]) -> list:
    """The tasks as parameters, LIBERO's run only where LIBERO is installed."""
    return [pytest.param(name, marks=RunIf(libero=True)) if is_libero(name) else name for name in names]


def assert_order_free(task: str, seeds: list[int]) -> None:
    gaps = order_differences(lambda: make_env(EnvConfig(task=task)), seeds)
    assert gaps == dict.fromkeys(seeds, 0.0), f"{task}: starts that depend on the order: {gaps}"


@pytest.mark.parametrize("task", tasks(["libero_spatial-4", "Lift"]))
def test_a_start_does_not_depend_on_the_resets_before(task: str) -> None:
    assert_order_free(task, SEEDS if is_libero(task) else ROBOSUITE_SEEDS)


@pytest.mark.slow  # every task: 40 LIBERO tasks x 2 env builds and 8 resets (~12 min of one core)
@pytest.mark.parametrize("task", tasks([*LIBERO_TASKS, *ROBOSUITE_TASKS]))
def test_every_task_starts_from_its_seed_alone(task: str) -> None:
    assert_order_free(task, [-1, -2, -50, 11] if is_libero(task) else ROBOSUITE_SEEDS)


def start(state: list[float], **obs: list[float]) -> Start:
    return Start(np.array(state), {key: np.array(value) for key, value in obs.items()})


def test_difference_is_zero_only_for_identical_bits() -> None:
    a = start([1.0, 0.0], eef=[0.5])
    assert difference(a, start([1.0, 0.0], eef=[0.5])) == 0.0
    assert difference(a, start([1.0, 0.0], eef=[0.5 + 1e-12])) == pytest.approx(1e-12, rel=1e-3)
    assert difference(a, start([1.0, -0.0], eef=[0.5])) > 0.0  # equal as numbers, other bits
    assert difference(a, start([1.0, 0.0, 0.0], eef=[0.5])) == float("inf")
    assert difference(a, start([1.0, 0.0], cube=[0.5])) == float("inf")
    assert difference(start([np.nan]), start([np.nan])) == 0.0
    assert difference(start([np.nan]), start([1.0])) == float("inf")


def test_starts_survive_a_file_and_the_rows_name_the_moved_states(tmp_path: Path) -> None:
    old = {"libero_spatial-4": {-1: start([1.0], eef=[2.0]), -2: start([3.0], eef=[4.0])}}
    path = tmp_path / "starts.npz"
    save_starts(path, old)
    again = load_starts(path)
    assert difference_rows(old, again) == [Row("libero_spatial-4", [], 0.0, None)]
    new = {"libero_spatial-4": {-1: start([1.0, 5.0], eef=[2.0]), -2: start([3.0, 6.0], eef=[4.5])}}
    wider = {"libero_spatial-4": {-1: start([1.0, 5.0], eef=[2.0]), -2: start([3.0, 6.25], eef=[4.0])}}
    assert difference_rows(new, wider, {"libero_spatial-4": 1}) == [Row("libero_spatial-4", [1], 0.5, 0.0)]
    with pytest.raises(ValueError, match=r"no task \['libero_spatial-4'\]"):
        difference_rows(old, {})


def test_a_starts_file_with_other_entries_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "other.npz"
    np.savez(path, weights=np.zeros(3))
    with pytest.raises(ValueError, match=r"other\.npz: entry 'weights' is not task\|seed\|state"):
        load_starts(path)
