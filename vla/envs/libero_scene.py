"""What a LIBERO policy's low-dim state holds of its scene: every object and fixture that any task of the
suite declares, in one fixed layout per suite, with the joint state of the articulated fixtures.

The layout is the instruction's to read, not the simulator's to give away. No slot is chosen by the task:
slots follow the suite's categories in alphabetical order, and where a scene holds several instances of one
category (LIBERO-Spatial's two identical black bowls, LIBERO-10's two plates and two moka pots), they fill
that category's slots in the order of their position at the start of the episode (y, then x), never by
their names, which would say which one the task moves (the target bowl is always `akita_black_bowl_1`).
A slot whose object this scene lacks is all zeros, its `present` flag included.

Each slot: present (1), position (3), quaternion xyzw (4), position minus the gripper's (3), then the
fixture's joints (`ARTICULATED`: drawers, the stove's knob, the microwave's door), in radians or metres.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vla.envs.libero_bddl import Instance, read_bddl

# the joints of the fixtures that move, by category (the model names them `<instance>_<joint>`)
ARTICULATED: dict[str, tuple[str, ...]] = {
    "wooden_cabinet": ("top_level", "middle_level", "bottom_level"),
    "white_cabinet": ("top_level", "middle_level", "bottom_level"),
    "flat_stove": ("button",),
    "microwave": ("microjoint",),
}
POSE_FIELDS = ("present", "x", "y", "z", "qx", "qy", "qz", "qw", "dx", "dy", "dz")


@dataclass(frozen=True)
class Slot:
    category: str
    rank: int  # which of the category's instances, in start-position order
    joints: tuple[str, ...]

    @property
    def name(self) -> str:
        return f"{self.category}#{self.rank}"

    @property
    def width(self) -> int:
        return len(POSE_FIELDS) + len(self.joints)


@dataclass(frozen=True)
class SceneLayout:
    suite: str
    slots: tuple[Slot, ...]

    @property
    def dim(self) -> int:
        return sum(s.width for s in self.slots)

    def feature_names(self) -> list[str]:
        """A name for every entry of the state, e.g. `plate#1.x`, `wooden_cabinet#0.top_level`."""
        return [f"{s.name}.{f}" for s in self.slots for f in (*POSE_FIELDS, *s.joints)]

    def assign(self, instances: Sequence[Instance], positions: dict[str, np.ndarray]) -> dict[Slot, str]:
        """Which instance fills which slot: a category's instances by start position, from the robot's right
        to its left (y), then from near to far (x)."""
        by_category: dict[str, list[str]] = {}
        for inst in instances:
            by_category.setdefault(inst.category, []).append(inst.name)
        filled = {}
        for category, names in by_category.items():
            slots = [s for s in self.slots if s.category == category]
            if len(names) > len(slots):
                raise ValueError(
                    f"{self.suite}: {len(names)} {category} in a scene, the layout has {len(slots)}"
                )
            ordered = sorted(names, key=lambda n: (round(float(positions[n][1]), 4), float(positions[n][0])))
            filled.update(zip(slots, ordered, strict=False))
        return filled

    def state(self, sim, filled: dict[Slot, str], bodies: dict[str, int], eef: np.ndarray) -> np.ndarray:
        """The state vector of the scene now; `bodies` maps an instance to its root body id."""
        parts = []
        for slot in self.slots:
            name = filled.get(slot)
            if name is None:
                parts.append(np.zeros(slot.width))
                continue
            body = bodies[name]
            pos = np.asarray(sim.data.body_xpos[body], dtype=np.float64)
            w, x, y, z = (float(v) for v in sim.data.body_xquat[body])
            joints = [float(sim.data.get_joint_qpos(f"{name}_{j}")) for j in slot.joints]
            parts.append(np.array([1.0, *pos, x, y, z, w, *(pos - eef), *joints]))
        return np.concatenate(parts)


def scene_layout(suite: str, bddl_files: Sequence[str]) -> SceneLayout:
    """The suite's layout from its tasks' BDDL files: for each category (alphabetical), as many slots as
    the scene that holds the most of them."""
    counts: dict[str, int] = {}
    for path in bddl_files:
        instances, _ = read_bddl(path)
        here: dict[str, int] = {}
        for inst in instances:
            here[inst.category] = here.get(inst.category, 0) + 1
        for category, n in here.items():
            counts[category] = max(counts.get(category, 0), n)
    slots = tuple(
        Slot(category, rank, ARTICULATED.get(category, ()))
        for category in sorted(counts)
        for rank in range(counts[category])
    )
    return SceneLayout(suite, slots)


def check_articulation(sim, instances: Sequence[Instance]) -> None:
    """Every joint of the scene's instances is their free joint or one `ARTICULATED` lists: a fixture
    that moves and is missing from the table would leave its state out of the observation unseen."""
    model = sim.model
    for inst in instances:
        known = {f"{inst.name}_{j}" for j in ARTICULATED.get(inst.category, ())}
        for j in range(model.njnt):
            name = model.joint_id2name(j) or ""
            if not name.startswith(f"{inst.name}_") or int(model.jnt_type[j]) == 0:  # 0: a free joint
                continue
            if name not in known:
                raise ValueError(
                    f"{inst.name} ({inst.category}) has a joint {name!r} that vla.envs.libero_scene.ARTICULATED "
                    "does not list: add it, so its state is observed"
                )
