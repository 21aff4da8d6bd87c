from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vla.data.collect import CollectConfig, collect_demos
from vla.data.hdf5 import read_dataset, read_env_args
from vla.envs import EnvConfig


def test_demos_are_successes_in_robomimic_layout(lift_demos: Path) -> None:
    eps = read_dataset(lift_demos)
    assert len(eps) == 4
    for ep in eps:
        assert ep.actions.shape[1] == 7 and np.abs(ep.actions).max() <= 1
        assert ep.dones[-1] == 1 and len(ep) < 200
        assert ep.rewards[-1] == 1.0 and not ep.rewards[:-1].any()  # sparse reward: success on the last step
        assert ep.obs["cube_pos"][-1, 2] > ep.obs["cube_pos"][0, 2]  # the cube was rising
    assert len({len(ep) for ep in eps}) > 1, "expert randomness should vary episode lengths"
    args = read_env_args(lift_demos)
    assert args["env_name"] == "Lift" and args["env_kwargs"]["control_freq"] == 20


def test_collection_resumes_and_extends(tmp_path: Path) -> None:
    out = tmp_path / "lift.hdf5"
    cfg = CollectConfig(env=EnvConfig(task="Lift"), num_demos=1, out_path=str(out))
    collect_demos(cfg, progress=False)
    first = read_dataset(out)[0]
    shards = sorted((tmp_path / "lift.hdf5.parts").glob("ep_*"))
    mtimes = [p.stat().st_mtime_ns for p in shards]
    result = collect_demos(
        CollectConfig(env=EnvConfig(task="Lift"), num_demos=2, out_path=str(out)), progress=False
    )
    assert result.num_demos == 2
    assert [p.stat().st_mtime_ns for p in shards] == mtimes, "existing shards must be reused, not redone"
    np.testing.assert_array_equal(read_dataset(out)[0].actions, first.actions)


def test_changed_settings_refuse_old_shards(tmp_path: Path) -> None:
    out = tmp_path / "lift.hdf5"
    collect_demos(CollectConfig(num_demos=1, out_path=str(out)), progress=False)
    with pytest.raises(ValueError, match="other settings"):
        collect_demos(CollectConfig(num_demos=1, out_path=str(out), seed=5), progress=False)
