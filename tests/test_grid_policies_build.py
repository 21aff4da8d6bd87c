"""Every LIBERO grid's policies build at their suite's real state width (a DiT head pads the state to
max_state_dim, and groot_small's 64 is narrower than any LIBERO suite's state)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from tests.conftest import CONFIG_DIR, compose_train
from tests.helpers import RunIf
from vla.eval.train_bench import CachedTokensOnly
from vla.policy import FlowPolicy, PolicyConfig
from vla.types import DataSpec
from vla.utils.config import build_dataclass, to_plain

pytestmark = RunIf(libero=True)
PROPRIOCEPTION = {
    "eef_pos": 3,
    "eef_axisangle": 3,
    "eef_quat": 4,
    "gripper_qpos": 2,
}


def libero_policies() -> list:
    params = []
    for path in sorted((Path(CONFIG_DIR) / "grid").glob("*.yaml")):
        grid = yaml.safe_load(path.read_text())
        for name, overrides in (grid.get("policies") or {}).items():
            if any(o.startswith("experiment=libero") for o in overrides):
                params.append(pytest.param(overrides, id=f"{path.stem}:{name}"))
    return params


@pytest.mark.parametrize("overrides", libero_policies())
def test_each_libero_grid_policy_builds_at_its_suites_state_width(overrides: list[str], tmp_path: Path):
    from vla.envs.libero import suite_layout

    cfg = compose_train(list(overrides), tmp_path)
    policy_cfg = build_dataclass(PolicyConfig, to_plain(cfg.model.policy), "model.policy")
    suite = cfg.env.task.rsplit("-", 1)[0]
    dims = {**PROPRIOCEPTION, "object_state": suite_layout(suite).dim}
    spec = DataSpec({k: dims[k] for k in policy_cfg.state_keys}, 7)
    encoder = CachedTokensOnly(384) if policy_cfg.encoder is not None else None
    FlowPolicy(policy_cfg, spec, encoder=encoder)
