"""Every real config composes and builds; overrides work; typos fail with the key named."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra.errors import ConfigCompositionException

from tests.conftest import CONFIG_DIR, compose_train
from vla.train import build, validate

GROUPS = ["env", "data", "model", "strategy", "callbacks", "logger", "trainer", "experiment", "debug"]


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (Path(CONFIG_DIR) / group).glob("*.yaml"))


@pytest.mark.parametrize("group", GROUPS)
def test_every_option_composes(group: str, tmp_path: Path) -> None:
    assert options(group), f"configs/{group} is empty"
    for option in options(group):
        value = f"[{option}]" if group == "strategy" else option
        cfg = compose_train([f"{group}={value}"], tmp_path)
        validate(cfg)
        if group in ("model", "experiment"):  # the typed configs accept every key (and node) the yaml sets
            module = build(cfg.model, "model")
            assert module.policy_cfg.head.kind == cfg.model.policy.head.get("kind", "mlp")
            encoder = cfg.model.policy.get("encoder")
            assert (module.policy_cfg.encoder is None) == (encoder is None), option
            if encoder is not None:  # an encoder group file is a `_target_: EncoderConfig` node
                assert module.policy_cfg.encoder["kind"] == encoder.kind, option
        if group == "strategy":
            for name, node in cfg.strategies.items():
                build(node, f"strategies.{name}")


def test_default_objects_build(tmp_path: Path) -> None:
    cfg = compose_train([], tmp_path)
    datamodule = build(cfg.data, "data")
    assert datamodule.cfg.num_demos == 100 and datamodule.cfg.horizon == 16
    module = build(cfg.model, "model")
    assert module.policy_cfg.head.hidden_dim == cfg.model.policy.head.hidden_dim
    strategies = {k: build(v, f"strategies.{k}") for k, v in cfg.strategies.items()}
    assert {s.h for s in strategies.values() if hasattr(s, "h")} == {16, 4, 8}
    assert set(strategies) == {"fixed", "fixed_h4", "ema", "bid", "aac"}
    trainer = build(cfg.trainer, "trainer", logger=False, enable_progress_bar=False)
    assert trainer.max_epochs == cfg.trainer.max_epochs


def test_overrides_apply(tmp_path: Path) -> None:
    cfg = compose_train(["trainer.max_epochs=1", "data.num_demos=5"], tmp_path)
    assert cfg.trainer.max_epochs == 1
    assert build(cfg.data, "data").cfg.num_demos == 5


def test_misspelled_override_fails(tmp_path: Path) -> None:
    with pytest.raises(ConfigCompositionException, match="num_demo"):
        compose_train(["data.num_demo=5"], tmp_path)


def test_misspelled_key_in_a_config_names_it(tmp_path: Path) -> None:
    cfg = compose_train(["+model.policy.head.hiden_dim=3"], tmp_path)
    with pytest.raises(ValueError, match=r"model.policy.head.*hiden_dim"):
        build(cfg.model, "model")


def test_bad_value_fails_at_construction(tmp_path: Path) -> None:
    cfg = compose_train(["data.val_fraction=1.5"], tmp_path)
    with pytest.raises(ValueError, match="val_fraction"):
        build(cfg.data, "data")
    cfg = compose_train(["env.task=Lfit"], tmp_path)
    with pytest.raises(ValueError, match="Lfit"):
        build(cfg.env, "env")


def test_horizon_mismatch_is_caught(tmp_path: Path) -> None:
    cfg = compose_train(["data.horizon=8"], tmp_path)
    with pytest.raises(ValueError, match="horizon"):
        validate(cfg)
