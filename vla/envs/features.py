"""What each env kind lets a policy read: its features, under canonical names, and the simulator's raw key
each one comes from (lerobot's `features_map`: its LIBERO env maps `agent_pos` to `observation.state`).

Policies, configs and new checkpoints name canonical features (`eef_pos`, `object_state`); the simulator
and robomimic HDF5 files keep their raw keys (`robot0_eef_pos`, `object-state`), and the boundaries
translate: the rollout (what a policy sees of an env, `observe`) and the data module (what a policy trains
on from a file, `raw_key`). A policy saved before features existed names raw keys: its payload is mapped at
load (`canonical_names`, in vla.persist.checks). Evaluation keys and run identities hash names in their
recorded form (`recorded_names`: the raw key), so a key made before features is the key of the same
evaluation now.

    canonical       raw (both kinds)        shape        kinds
    eef_pos         robot0_eef_pos          [3]          robosuite, libero
    eef_quat        robot0_eef_quat         [4]          robosuite, libero
    eef_axisangle   robot0_eef_axisangle    [3]          libero (the AAC authors' rotation state)
    gripper_qpos    robot0_gripper_qpos     [2]          robosuite, libero
    gripper_qvel    robot0_gripper_qvel     [2]          robosuite, libero
    joint_pos       robot0_joint_pos        [7]          robosuite, libero
    joint_vel       robot0_joint_vel        [7]          robosuite, libero
    object_state    object-state            [task's]     robosuite (its task's objects), libero (the suite's)
    image.agentview agentview_image         [H, W, 3]    robosuite, libero (type image: uint8, row 0 = top)
    image.wrist     robot0_eye_in_hand_image [H, W, 3]   robosuite, libero (type image)

Canonical names are lower-case words joined by `_`, the robot's index dropped (single-arm kinds). One raw
key means one feature in every kind (checked here), so a name maps without knowing its kind. Cameras are
features of type "image", `image.<view>`: encoders read them (`camera_keys`); an env renders a camera only
when its config names it (`cameras: [agentview]`, the simulator's camera names), so a kind declares both
and gives what it renders. The feature cache and the encoder spec it hashes keep the raw keys. Keys a kind
does not declare (a task's own `cube_pos`, which scripted controllers read) pass through `observe`
unchanged.

Plain data: no vla imports, no simulator."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Feature:
    """One observation a policy may read: its canonical `name`, the simulator's `raw` key, its width
    (None: the task's own, e.g. its objects' state) and its type."""

    name: str
    raw: str
    dim: int | None = None
    type: str = "state"


_ROBOT = (
    Feature("eef_pos", "robot0_eef_pos", 3),
    Feature("eef_quat", "robot0_eef_quat", 4),
    Feature("gripper_qpos", "robot0_gripper_qpos", 2),
    Feature("gripper_qvel", "robot0_gripper_qvel", 2),
    Feature("joint_pos", "robot0_joint_pos", 7),
    Feature("joint_vel", "robot0_joint_vel", 7),
)
OBJECT_STATE = Feature("object_state", "object-state")
# the cameras both kinds render (vla.envs.libero_tasks.CAMERAS; robosuite's names), as `<camera>_image`
CAMERAS = (
    Feature("image.agentview", "agentview_image", type="image"),
    Feature("image.wrist", "robot0_eye_in_hand_image", type="image"),
)

# each kind's features, by kind name (vla.envs.config's kinds read theirs from here)
KIND_FEATURES: dict[str, tuple[Feature, ...]] = {
    "robosuite": (*_ROBOT, OBJECT_STATE, *CAMERAS),
    "libero": (
        *_ROBOT[:2],
        Feature("eef_axisangle", "robot0_eef_axisangle", 3),
        *_ROBOT[2:],
        OBJECT_STATE,
        *CAMERAS,
    ),
}


def _aliases() -> dict[str, str]:
    """{raw key: canonical name} over every kind, refusing a raw key that means two features."""
    out: dict[str, str] = {}
    for kind, features in KIND_FEATURES.items():
        for f in features:
            if out.setdefault(f.raw, f.name) != f.name:
                raise ValueError(
                    f"raw key {f.raw!r} is feature {out[f.raw]!r} and, in kind {kind!r}, {f.name!r}"
                )
    return out


CANONICAL = _aliases()  # raw key -> canonical name
RAW = {name: raw for raw, name in CANONICAL.items()}  # canonical name -> raw key


def features(kind: str) -> dict[str, Feature]:
    """{canonical name: Feature} of env kind `kind`."""
    if kind not in KIND_FEATURES:
        raise ValueError(f"env kind {kind!r} declares no features; kinds: {sorted(KIND_FEATURES)}")
    return {f.name: f for f in KIND_FEATURES[kind]}


def canonical_name(key: str) -> str:
    """The canonical name of a raw key (`robot0_eef_pos` -> `eef_pos`); any other name unchanged."""
    return CANONICAL.get(key, key)


def raw_key(name: str) -> str:
    """The simulator's (and robomimic HDF5's) key of a canonical name; any other name unchanged."""
    return RAW.get(name, name)


def camera_of(name: str) -> str:
    """The simulator camera an image feature is rendered from (`image.wrist` -> `robot0_eye_in_hand`): what
    an env config's `cameras` names."""
    return raw_key(name).removesuffix("_image")


def canonical_names(names: Iterable[str]) -> list[str]:
    return [canonical_name(k) for k in names]


def recorded_names(names: Iterable[str]) -> list[str]:
    """Names as records and hashes hold them: raw keys, as they were before features existed."""
    return [raw_key(k) for k in names]


# config fields that list features (model.policy, data, model.policy.encoder)
FEATURE_FIELDS = ("state_keys", "obs_keys", "camera_keys")


def renamed_features(node: Any, name: Callable[[str], str]) -> Any:
    """A config node (or a payload's policy fields) with every list of features (`FEATURE_FIELDS`, at any
    depth) renamed by `name`: `raw_key` for what records and hashes hold, `canonical_name` for what a
    payload saved before features is read as."""
    if isinstance(node, Mapping):
        return {
            k: [name(x) for x in v]
            if k in FEATURE_FIELDS and isinstance(v, list | tuple) and all(isinstance(x, str) for x in v)
            else renamed_features(v, name)
            for k, v in node.items()
        }
    if isinstance(node, list | tuple):
        return [renamed_features(v, name) for v in node]
    return node


def recorded_config(node: Any) -> Any:
    """A config node with its features under their recorded names: what run identities hash, so a run
    saved before features matches the same config now."""
    return renamed_features(node, raw_key)


def observe(obs: Mapping[str, Any], kind: str) -> dict[str, Any]:
    """An env's raw observation under its kind's canonical names; keys it does not declare unchanged."""
    names = {f.raw: f.name for f in KIND_FEATURES.get(kind, ())}
    return {names.get(k, k): v for k, v in obs.items()}


def canonical_obs(obs: Mapping[str, Any]) -> dict[str, Any]:
    """An observation under canonical names without knowing its kind (one raw key is one feature in every
    kind): what a robot-side client whose env has no kind config sends."""
    return {canonical_name(k): v for k, v in obs.items()}


def refuse_raw(names: Iterable[str], where: str) -> None:
    """Refuse a raw key where a canonical name belongs (a config), naming the feature it is now."""
    raw = [k for k in names if k in CANONICAL]
    if raw:
        now = [CANONICAL[k] for k in raw]
        raise ValueError(
            f"config '{where}' names the simulator's key(s) {raw}: policies and configs name canonical "
            f"features, here {now} (vla.envs.features; known: {sorted(RAW)}). Checkpoints saved before "
            "are mapped when they load"
        )


def unknown_feature(name: str, kind: str) -> str:
    """Why an env of `kind` cannot give a policy `name`: the key, the kind and the names it knows."""
    known = sorted(features(kind))
    hint = f" ('{name}' is the raw key of feature '{CANONICAL[name]}')" if name in CANONICAL else ""
    others = sorted(k for k, fs in KIND_FEATURES.items() if k != kind and name in {f.name for f in fs})
    elsewhere = f"; kind(s) {others} have it" if others else ""
    return (
        f"the policy reads feature {name!r}, which env kind {kind!r} does not give{hint}{elsewhere}: its "
        f"features are {known}"
    )


def check_reads(reads: Iterable[str], obs: Mapping[str, Any], kind: str) -> None:
    """Refuse, before a first step, a policy that reads a key the env's (translated) observation lacks."""
    missing = [k for k in reads if k not in obs and k != "instruction"]
    if missing:
        raise ValueError(unknown_feature(missing[0], kind))
