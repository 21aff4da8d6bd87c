"""Env kinds registered by name (issue #40, item 1): a config's `kind` picks its class, the class holds its
task's facts and builds its env, and `make_env` and the vector workers know no simulator. Configs written
before kinds (records, checkpoints, saved runs) still load, and evaluation keys are unchanged."""

from __future__ import annotations

import ast
import dataclasses
import subprocess
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf, open_dict

from tests.conftest import CONFIG_DIR, compose_train
from tests.helpers import RunIf
from vla.envs import EnvConfig, LiberoConfig, RobosuiteConfig, TaskSpec, env_config
from vla.envs.config import KINDS, for_task, from_record, recorded, register_kind
from vla.envs.make import make_env
from vla.envs.vector import InProcessEnvs
from vla.utils.build import build
from vla.utils.config import build_dataclass

ROOT = Path(__file__).resolve().parents[2]

# What `dataclasses.asdict(EnvConfig(...))` wrote before kinds existed (CollectConfig.manifest, a
# checkpoint's training.data.collect.env): no `kind`, and the cap as `horizon` (now `max_steps`).
OLD_LIBERO = {
    "task": "libero_spatial-0",
    "robot": "Panda",
    "controller": "BASIC",
    "horizon": 220,
    "control_freq": 20,
    "cameras": [],
    "image_size": 84,
    "video_camera": None,
    "video_size": 128,
    "use_object_obs": True,
    "gl_backend": None,
    "shadows": False,
    "reflections": False,
    "multisamples": 0,
}


def compose_config(name: str, overrides: list[str]):
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        return compose(name, overrides=overrides)


def test_each_kind_is_registered_by_name() -> None:
    assert {"robosuite": RobosuiteConfig, "libero": LiberoConfig} == KINDS
    assert {name: cls.kind for name, cls in KINDS.items()} == {"robosuite": "robosuite", "libero": "libero"}
    assert type(EnvConfig(kind="libero", task="libero_goal-2")) is LiberoConfig
    with pytest.raises(ValueError, match=r"env kind 'libero' is registered twice"):
        register_kind("libero")(RobosuiteConfig)


@pytest.mark.parametrize(
    ("option", "kind", "task"),
    [
        ("lift_lowdim", "robosuite", "Stack"),
        ("robosuite_vision", "robosuite", "Door"),
        ("libero", "libero", "libero_object-3"),
    ],
)
def test_every_env_file_declares_its_kind_and_its_overrides_still_work(option, kind, task) -> None:
    cfg = compose_config("evaluate", [f"env={option}"])
    assert cfg.env.kind == kind
    built = env_config(cfg.env, "env")
    assert type(built) is KINDS[kind]
    instantiated = build(cfg.env, "env")  # as the callback and the data module get it: `_target_` called
    assert type(instantiated) is KINDS[kind] and instantiated == built
    assert build_dataclass(EnvConfig, cfg.env, "env") == built  # the idiom of code written before kinds
    cfg = compose_config("evaluate", [f"env={option}", f"env.task={task}", "env.cameras=[agentview]"])
    built = env_config(cfg.env, "env")
    assert (type(built), built.task, built.cameras) == (KINDS[kind], task, ["agentview"])


def test_a_task_of_another_kind_or_an_unknown_kind_is_refused_naming_env_kind() -> None:
    cfg = compose_config("evaluate", ["env=lift_lowdim", "env.task=libero_spatial-0"])
    with pytest.raises(
        ValueError,
        match=r"'env\.task' is 'libero_spatial-0', a task of kind 'libero', but 'env\.kind' is 'robosuite'",
    ):
        env_config(cfg.env, "env")
    with pytest.raises(ValueError, match=r"config 'env' could not be built: .*'env\.kind' is 'robosuite'"):
        build(cfg.env, "env")
    with pytest.raises(
        ValueError, match=r"config 'env\.kind' is 'isaac'; expected one of \['libero', 'robosuite'\]"
    ):
        env_config({"kind": "isaac", "task": "Lift"})
    with pytest.raises(
        ValueError, match=r"'env\.task' is 'Lift', a task of kind 'robosuite', but 'env\.kind' is 'libero'"
    ):
        LiberoConfig(task="Lift")
    with pytest.raises(ValueError, match=r"config 'collect\.env': unknown task 'Lfit'"):
        env_config({"task": "Lfit"}, "collect.env")


def test_a_libero_config_refuses_what_a_libero_env_would_ignore() -> None:
    with pytest.raises(ValueError, match=r"env\.shadows=True: a LIBERO env does not use it"):
        LiberoConfig(shadows=True)
    with pytest.raises(ValueError, match=r"cameras \['frontview'\]: a LIBERO env renders"):
        env_config({"kind": "libero", "cameras": ["frontview"]})


def test_configs_written_before_kinds_load_as_their_tasks_kind() -> None:
    old = env_config(from_record(OLD_LIBERO), "collect.env")
    assert type(old) is LiberoConfig and recorded(dataclasses.asdict(old)) == OLD_LIBERO
    saved = {"_target_": "vla.envs.EnvConfig", "task": "Stack", "horizon": 50}  # a run's
    rebuilt = build(OmegaConf.create(from_record(saved)), "env")
    assert type(rebuilt) is RobosuiteConfig and rebuilt.max_steps == rebuilt.cap == 50
    for cfg in (old, RobosuiteConfig(task="Door", cameras=["agentview"])):
        plain = cfg.to_dict()  # what a worker is sent
        assert plain == {"kind": cfg.kind, **dataclasses.asdict(cfg)}
        assert type(env_config(plain)) is type(cfg) and env_config(plain) == cfg


def test_a_tasks_list_may_name_another_kinds_tasks() -> None:
    """The LIBERO grid evaluates `tasks=[libero_spatial-...]` on the default env (its records say so)."""
    base = env_config(compose_config("evaluate", []).env, "env")
    assert type(base) is RobosuiteConfig
    spatial = for_task(base, "libero_spatial-1")
    assert type(spatial) is LiberoConfig and spatial.cap == 220 and spatial.max_steps is None
    assert dataclasses.asdict(spatial) == {**dataclasses.asdict(base), "task": "libero_spatial-1"}
    assert for_task(base, "Stack") == dataclasses.replace(base, task="Stack")


def test_the_env_takes_its_tasks_facts_and_instruction_from_its_config() -> None:
    cfg = RobosuiteConfig(task="Lift")
    cfg.facts = dataclasses.replace(cfg.facts, instruction="lift it, says the config", max_steps=3)
    assert cfg.cap == 3
    envs = InProcessEnvs(cfg, 1)
    try:
        env = envs.envs[0]
        assert env.spec is cfg.facts and envs.instruction == env.instruction == "lift it, says the config"
        env.reset(0)
        dones = [env.step(np.zeros(7))[2] for _ in range(3)]
        assert dones == [False, False, True]  # the cap of the config's facts, not the table's 200
    finally:
        envs.close()


@RunIf(libero=True)
def test_a_libero_env_checks_the_instruction_of_its_configs_facts() -> None:
    cfg = LiberoConfig(task="libero_spatial-0")
    cfg.facts = dataclasses.replace(cfg.facts, instruction="a task the suite does not have")
    with pytest.raises(
        ValueError, match=r"libero_spatial-0: the suite says .*'a task the suite does not have'"
    ):
        cfg.make()


class ToyEnv:
    def __init__(self, cfg) -> None:
        self.cfg, self.steps = cfg, 0

    @property
    def instruction(self) -> str:
        return self.cfg.instruction

    def close(self) -> None:
        pass


@dataclass
class ToyConfig(EnvConfig):
    task: str = "toy-0"

    @classmethod
    def tasks(cls) -> Mapping[str, Any]:
        return {"toy-0": TaskSpec("toy-0", "push the toy", 5, None)}

    @classmethod
    def env_class(cls) -> type:
        return ToyEnv

    @property
    def task_cap(self) -> int:
        return self.facts.max_steps


@pytest.fixture
def toy_kind():
    register_kind("toy")(ToyConfig)
    yield ToyConfig
    del KINDS["toy"]


def test_make_env_and_the_vector_build_whatever_kind_is_registered(toy_kind) -> None:
    env = make_env({"kind": "toy", "task": "toy-0"})
    assert type(env) is ToyEnv and type(env.cfg) is ToyConfig and env.cfg.cap == 5
    assert InProcessEnvs({"kind": "toy"}, 2).instruction == "push the toy"


@pytest.mark.parametrize("module", ["make.py", "vector.py"])
def test_make_env_and_the_workers_import_no_simulator(module: str) -> None:
    tree = ast.parse((ROOT / "vla" / "envs" / module).read_text())
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    named = sorted(m for m in imported if any(s in m for s in ("robosuite", "libero", "mujoco", "tasks")))
    assert not named, f"vla/envs/{module} imports {named}"


def test_building_configs_loads_no_simulator() -> None:
    code = (
        "import sys; from vla.envs import env_config; env_config({'kind': 'libero', 'task': 'libero_10-1'}); "
        "env_config({'task': 'Lift'}).to_dict(); "
        "print(sorted(m for m in ('robosuite', 'mujoco', 'libero', 'torch') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "[]"


REMOTE = {"url": "ws://127.0.0.1:8000", "policy": {"name": "pinned", "horizon": 16}}


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        (["strategy=[fixed,aac]", "num_episodes=5"], "0658dba66a88"),
        (["env=libero", "strategy=[fixed]", "num_episodes=50", "seed=-1"], "baafce115924"),
        (
            [
                "strategy=[fixed_h16,aac_pilot]",
                "tasks=[libero_spatial-0,libero_spatial-1]",
                "caps={libero_spatial-0:220,libero_spatial-1:220}",
                "seed=-1",
                "num_episodes=50",
            ],
            "22fbfd4f96f5",
        ),
        (
            [
                "env=robosuite_vision",
                "env.task=Stack",
                "strategy=[fixed]",
                "perturbation={displace_prob: 1.0}",
            ],
            "e38c572fbea1",
        ),
    ],
)
def test_the_evaluation_key_of_an_unchanged_evaluation_is_pinned(overrides: list[str], key: str) -> None:
    """The keys these evaluations had before env kinds (computed at 2888ce8): a resumed evaluation still
    finds its partial results."""
    from vla.evaluate import evaluation_key

    assert evaluation_key(compose_config("evaluate", overrides), remote=REMOTE) == key


def test_a_run_saved_before_kinds_is_resumed_by_the_same_config(tmp_path: Path) -> None:
    from vla.train import _run_identity

    cfg = compose_train(["env=libero"], tmp_path)
    saved = OmegaConf.create(OmegaConf.to_container(cfg, resolve=False))  # its .hydra/config.yaml then
    with open_dict(saved):
        del saved.env["kind"]
    assert cfg.env.kind == "libero" and _run_identity(saved) == _run_identity(cfg)
