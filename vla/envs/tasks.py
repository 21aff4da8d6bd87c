"""Per-task facts that the env, the experts and the evaluation share: the robosuite tasks' own, and every
task by name (LIBERO's from `vla.envs.libero_tasks`). An env reads its task's facts from its config
(`vla.envs.config`), which looks them up once."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TaskSpec:
    name: str
    instruction: str
    max_steps: int  # the task's rollout cap in control steps (20 Hz)
    object_key: str | None  # pose key of the task object, when there is a free one


ROBOSUITE_TASKS: dict[str, TaskSpec] = {
    spec.name: spec
    for spec in (
        TaskSpec("Lift", "lift the red cube", 200, "cube_pos"),
        TaskSpec("Stack", "stack the red cube on the green cube", 400, "cubeA_pos"),
        TaskSpec("PickPlaceCan", "pick up the can and place it in its bin", 500, "Can_pos"),
        TaskSpec("Door", "open the door", 400, None),
        TaskSpec("NutAssemblyRound", "put the round nut on the round peg", 500, "RoundNut_pos"),
        TaskSpec("PickPlaceBread", "pick up the bread and place it in its bin", 500, "Bread_pos"),
    )
}
TASKS: dict[str, TaskSpec] = dict(ROBOSUITE_TASKS)


def _libero_specs() -> dict[str, TaskSpec]:
    from vla.envs.libero_tasks import LIBERO_TASKS

    return {n: TaskSpec(n, t.instruction, t.cap, None) for n, t in LIBERO_TASKS.items()}  # no perturbations


TASKS.update(_libero_specs())  # LIBERO tasks are named <suite>-<index>, e.g. libero_spatial-0


def get_task(name: str) -> TaskSpec:
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; expected one of {sorted(TASKS)}")
    return TASKS[name]
