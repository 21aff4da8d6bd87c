"""Env kinds, registered by name as `vla.models.heads.HEADS` registers heads (lerobot:
`@EnvConfig.register_subclass("libero")`): one config class per kind, `robosuite` and `libero`. A kind
knows its tasks, looks its task's facts up once (`facts`: the instruction, the cap, ...), declares its
features (`features()`: the canonical observation names policies read and the raw keys they come from,
vla.envs.features) and builds its env (`make()`), so `make_env` and the vector workers never name a simulator.

`env_config` is the one way from a Hydra node, a dict or `EnvConfig(...)` to a kind's class. The files in
configs/env/ declare their kind (`kind: libero`); a config whose task is not one of its kind's is refused.
A dict written before kinds existed (records, checkpoints, a run's saved config) has no `kind`: the kind
that has its task is taken, so it loads as before; records keep writing the fields alone
(`dataclasses.asdict`: a collection's manifest, a checkpoint's data config). Configs travel to worker
processes as plain dicts (`to_dict()`: the kind and the fields). Evaluation keys and run identities hash
an env node without its kind (`identity`), which its task implies: a key made before kinds existed is the
key of the same evaluation now.

The rollout cap is `max_steps` (None: the task's own, `task_cap`; `cap` is the one in force); `horizon` is
the chunk length only. The cap was `horizon` before: records and hashes keep that name (`recorded`: a
collection's manifest, evaluation keys, run identities), so a manifest or key made then is the same now;
a saved node that says `horizon` reads as `max_steps` (`from_record`), and user input that says it is
refused naming `max_steps`.

Plain data: importing this loads no simulator; a kind's env module loads in its `make()`."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from vla.envs.base import Env
from vla.envs.features import Feature, features, observe
from vla.envs.libero_tasks import CAMERAS, LIBERO_TASKS
from vla.envs.tasks import ROBOSUITE_TASKS
from vla.utils.config import CAP_MEANING, build_dataclass, refuse_renamed, to_plain

KINDS: dict[str, type[EnvConfig]] = {}
RECORDED_NAMES = {"max_steps": "horizon"}  # a field's name in records and hashes, where it had another
RENAMED = {"horizon": ("max_steps", CAP_MEANING)}


def register_kind(name: str):
    """Class decorator: the config class of env kind `name` (its `kind`), found by `env_config`."""

    def register(cls: type[EnvConfig]) -> type[EnvConfig]:
        if name in KINDS:
            raise ValueError(
                f"env kind {name!r} is registered twice ({KINDS[name].__name__}, {cls.__name__})"
            )
        cls.kind = name
        KINDS[name] = cls
        return cls

    return register


class _ByKind(type):
    """`EnvConfig(**fields)`, which `_target_: vla.envs.EnvConfig` in configs/env/*.yaml calls with the
    file's `kind`, is an instance of that kind's class (`env_config`); a kind's own class is called as any
    dataclass (`dataclasses.replace` included)."""

    def __call__(cls, *args, **kwargs):
        if cls is EnvConfig:
            if args:
                raise TypeError("EnvConfig(...) takes its fields by name")
            return env_config(kwargs)
        return super().__call__(*args, **kwargs)


@dataclass
class EnvConfig(metaclass=_ByKind):
    """What the policy sees and how the simulator renders. Camera images are [H, W, 3] uint8, top row up.
    The fields every kind takes (a LIBERO env ignores the robosuite ones, and refuses them set otherwise)."""

    kind: ClassVar[str] = ""  # set by register_kind
    simulators: ClassVar[tuple[str, ...]] = ()  # the packages whose installed versions its episodes depend on

    task: str = "Lift"
    robot: str = "Panda"
    controller: str = "BASIC"
    max_steps: int | None = None  # rollout cap in control steps; None = the task's own (`task_cap`)
    control_freq: int = 20
    cameras: list[str] = field(default_factory=list)
    image_size: int = 84
    video_camera: str | None = None  # a camera to film rollouts from (rendered only when asked)
    video_size: int = 128
    use_object_obs: bool = True
    gl_backend: str | None = None
    shadows: bool = False  # off: ~1.5x faster software rendering
    reflections: bool = False
    multisamples: int = 0

    def __post_init__(self) -> None:
        self.facts = self.task_facts(self.task)  # the env reads its task's facts from here, not the table
        self.cameras = list(self.cameras)
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError(f"EnvConfig.max_steps must be >= 1 or null, got {self.max_steps}")
        if self.image_size < 8:
            raise ValueError(f"EnvConfig.image_size must be >= 8, got {self.image_size}")
        if self.control_freq < 1:
            raise ValueError(f"EnvConfig.control_freq must be >= 1, got {self.control_freq}")

    @staticmethod
    def from_config(value: Any, where: str = "env") -> EnvConfig:
        """`env_config`: what `build_dataclass(EnvConfig, value, where)` calls."""
        return env_config(value, where)

    @classmethod
    def tasks(cls) -> Mapping[str, Any]:
        """{task name: its facts} of this kind."""
        raise NotImplementedError

    @classmethod
    def task_facts(cls, task: str) -> Any:
        facts = cls.tasks().get(task)
        if facts is None:
            raise ValueError(not_of_kind(cls.kind, task))
        return facts

    @classmethod
    def env_class(cls) -> type:
        """The class of this kind's env (its module loads here)."""
        raise NotImplementedError

    @property
    def task_cap(self) -> int:
        """The task's own rollout cap in control steps."""
        raise NotImplementedError

    @property
    def cap(self) -> int:
        """The rollout cap in force, in control steps: `max_steps`, else the task's own."""
        return self.max_steps or self.task_cap

    @property
    def instruction(self) -> str:
        return self.facts.instruction

    @classmethod
    def features(cls) -> dict[str, Feature]:
        """What a policy may read of this kind's envs: {canonical name: Feature} (vla.envs.features)."""
        return features(cls.kind)

    @classmethod
    def observe(cls, obs: Mapping[str, Any]) -> dict[str, Any]:
        """An env's raw observation under this kind's canonical feature names."""
        return observe(obs, cls.kind)

    def make(self) -> Env:
        return self.env_class()(self)

    def to_dict(self) -> dict[str, Any]:
        """The config as plain data, as it travels to worker processes: its kind and its fields."""
        return {"kind": self.kind, **dataclasses.asdict(self)}


@register_kind("robosuite")
@dataclass
class RobosuiteConfig(EnvConfig):
    """A robosuite 1.5 task (`vla.envs.robosuite_env`): Lift, Stack, PickPlaceCan, Door, ..."""

    simulators: ClassVar[tuple[str, ...]] = ("robosuite", "mujoco")

    @classmethod
    def tasks(cls) -> Mapping[str, Any]:
        return ROBOSUITE_TASKS

    @classmethod
    def env_class(cls) -> type:
        from vla.envs.robosuite_env import RobosuiteEnv

        return RobosuiteEnv

    @property
    def task_cap(self) -> int:
        return self.facts.max_steps


# What a LIBERO env does not read: it builds its own Panda with LIBERO's OSC_POSE controller, always
# observes its object-state, and keeps LIBERO's render settings.
LIBERO_UNUSED = ("robot", "controller", "use_object_obs", "shadows", "reflections", "multisamples")


@register_kind("libero")
@dataclass
class LiberoConfig(EnvConfig):
    """A LIBERO task `<suite>-<index>` (`vla.envs.libero`) under the AAC authors' protocol."""

    simulators: ClassVar[tuple[str, ...]] = ("robosuite", "mujoco", "libero")

    task: str = "libero_spatial-0"

    def __post_init__(self) -> None:
        super().__post_init__()
        unknown = sorted(set(self.cameras) - set(CAMERAS))
        if unknown:
            raise ValueError(f"EnvConfig.cameras {unknown}: a LIBERO env renders {sorted(CAMERAS)}")
        defaults = {f.name: f.default for f in dataclasses.fields(EnvConfig)}
        for name in LIBERO_UNUSED:
            if getattr(self, name) != defaults[name]:
                raise ValueError(
                    f"env.{name}={getattr(self, name)!r}: a LIBERO env does not use it (LIBERO builds its "
                    f"Panda, its OSC_POSE controller, its object-state and render settings); leave it at "
                    f"{defaults[name]!r}"
                )

    @classmethod
    def tasks(cls) -> Mapping[str, Any]:
        return LIBERO_TASKS

    @classmethod
    def env_class(cls) -> type:
        from vla.envs.libero import LiberoEnv

        return LiberoEnv

    @property
    def task_cap(self) -> int:
        return self.facts.cap


def kind_of(task: str, where: str = "env") -> str:
    """The kind that has `task`: how a config written before kinds, or a `tasks` entry, finds its kind."""
    owners = [name for name, cls in KINDS.items() if task in cls.tasks()]
    if not owners:
        known = sorted(t for cls in KINDS.values() for t in cls.tasks())
        raise ValueError(f"config '{where}': unknown task {task!r}; expected one of {known}")
    return owners[0]


def not_of_kind(kind: str, task: str, where: str = "env") -> str:
    """Why `task` is refused in a config of `kind`, and what would take it."""
    tasks = sorted(KINDS[kind].tasks()) if kind in KINDS else []
    try:
        owner = kind_of(task, where)
    except ValueError:
        return f"config '{where}.task': unknown task {task!r}; '{where}.kind' {kind!r} has the tasks {tasks}"
    return (
        f"config '{where}.task' is {task!r}, a task of kind {owner!r}, but '{where}.kind' is {kind!r} (whose "
        f"tasks are {tasks}): choose an env config of kind {owner!r} (configs/env/*.yaml with kind: {owner})"
    )


def env_config(value: Any = None, where: str = "env") -> EnvConfig:
    """A kind's config from a Hydra node or a dict (its `kind` picks the class; `_target_` is ignored), or
    a kind's config unchanged. No `kind` (written before kinds): the kind that has its task."""
    value = to_plain(value)
    if isinstance(value, EnvConfig):
        return value
    if value is None:
        value = {}
    if not isinstance(value, Mapping):
        raise ValueError(
            f"config '{where}' must be a mapping of env settings with a 'kind' in {sorted(KINDS)}, "
            f"got {type(value).__name__}"
        )
    fields = {k: v for k, v in value.items() if k not in ("_target_", "kind")}
    refuse_renamed(fields, RENAMED, where)
    kind = value.get("kind")
    if kind is None:
        kind = kind_of(fields.get("task", EnvConfig.task), where)
    elif kind not in KINDS:
        raise ValueError(f"config '{where}.kind' is {kind!r}; expected one of {sorted(KINDS)}")
    task = fields.get("task", KINDS[kind].task)
    if isinstance(task, str) and task not in KINDS[kind].tasks():
        raise ValueError(not_of_kind(kind, task, where))
    return build_dataclass(KINDS[kind], fields, where)


def for_task(cfg: EnvConfig, task: str, where: str = "tasks") -> EnvConfig:
    """`cfg` for another task, with every other setting kept, in the kind that has the task: a `tasks`
    list may name another kind's tasks (the LIBERO grid evaluates `tasks=[libero_spatial-0, ...]` on the
    default env, and its evaluation keys stand on that)."""
    if task in type(cfg).tasks():
        return dataclasses.replace(cfg, task=task)
    return env_config({**dataclasses.asdict(cfg), "task": task}, where)


def recorded(fields: Mapping) -> dict:
    """An env node's fields under the names records and hashes give them (`max_steps` as `horizon`)."""
    return {RECORDED_NAMES.get(k, k): v for k, v in fields.items()}


def from_record(node: Mapping) -> dict:
    """A saved env node (a run's config, a collection's manifest, written before `max_steps`) under the
    names its fields have now: `horizon` was the cap."""
    back = {old: new for new, old in RECORDED_NAMES.items()}
    return {back.get(k, k): v for k, v in node.items()}


def identity(node: Mapping) -> dict:
    """An env node as evaluation keys and run identities hash it: without its `kind`, which its task
    implies, and the cap under its old name (`recorded`), so that the key of an evaluation made before
    kinds existed, or before `max_steps`, is its key now; a node saved then hashes as it did."""
    return recorded({k: v for k, v in node.items() if k != "kind"})
