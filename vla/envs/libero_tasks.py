"""The LIBERO tasks this package runs, as plain data (no simulator import): each task's instruction (the
suite's `task.language`) and the suite's rollout cap. What a task asks (which object goes where) is in its
BDDL goal (`vla.envs.libero_bddl`), read by the scripted experts and never by the env's state.

Caps follow the authors' LIBERO client (Adaptive-Action-Chunking/libero): 220 control steps for
libero_spatial, 280 for libero_object, 300 for libero_goal and 520 for libero_10, the 10 settle steps
included. `tests/envs/test_libero.py` checks this table against the installed benchmark.
"""

from __future__ import annotations

from dataclasses import dataclass

CAMERAS = ("agentview", "robot0_eye_in_hand")  # what a LIBERO env renders: observation keys <camera>_image
SUITE_CAPS = {"libero_spatial": 220, "libero_object": 280, "libero_goal": 300, "libero_10": 520}
WAIT_STEPS = 10  # steps of the dummy action while objects settle, counted in the cap
DUMMY_ACTION = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0)  # no motion, gripper open
NUM_OFFICIAL_STATES = 50
OFFICIAL_STATES_SEED = -1  # an evaluation `seed` that means "the task's official init states, in order"


@dataclass(frozen=True)
class LiberoTask:
    suite: str
    index: int
    instruction: str

    @property
    def name(self) -> str:
        return f"{self.suite}-{self.index}"

    @property
    def cap(self) -> int:
        return SUITE_CAPS[self.suite]


_SPATIAL = [
    "between the plate and the ramekin",
    "next to the ramekin",
    "from table center",
    "on the cookie box",
    "in the top drawer of the wooden cabinet",
    "on the ramekin",
    "next to the cookie box",
    "on the stove",
    "next to the plate",
    "on the wooden cabinet",
]
_OBJECT = [
    "alphabet soup",
    "cream cheese",
    "salad dressing",
    "bbq sauce",
    "ketchup",
    "tomato sauce",
    "butter",
    "milk",
    "chocolate pudding",
    "orange juice",
]
_GOAL = [
    "open the middle drawer of the cabinet",
    "put the bowl on the stove",
    "put the wine bottle on top of the cabinet",
    "open the top drawer and put the bowl inside",
    "put the bowl on top of the cabinet",
    "push the plate to the front of the stove",
    "put the cream cheese in the bowl",
    "turn on the stove",
    "put the bowl on the plate",
    "put the wine bottle on the rack",
]
_LONG = [
    "put both the alphabet soup and the tomato sauce in the basket",
    "put both the cream cheese box and the butter in the basket",
    "turn on the stove and put the moka pot on it",
    "put the black bowl in the bottom drawer of the cabinet and close it",
    "put the white mug on the left plate and put the yellow and white mug on the right plate",
    "pick up the book and place it in the back compartment of the caddy",
    "put the white mug on the plate and put the chocolate pudding to the right of the plate",
    "put both the alphabet soup and the cream cheese box in the basket",
    "put both moka pots on the stove",
    "put the yellow and white mug in the microwave and close it",
]

LIBERO_TASKS: dict[str, LiberoTask] = {
    t.name: t
    for t in [
        *(
            LiberoTask("libero_spatial", i, f"pick up the black bowl {where} and place it on the plate")
            for i, where in enumerate(_SPATIAL)
        ),
        *(
            LiberoTask("libero_object", i, f"pick up the {what} and place it in the basket")
            for i, what in enumerate(_OBJECT)
        ),
        *(LiberoTask("libero_goal", i, text) for i, text in enumerate(_GOAL)),
        *(LiberoTask("libero_10", i, text) for i, text in enumerate(_LONG)),
    ]
}


def official_seed(index: int) -> int:
    """The episode seed that starts from official init state `index`: seeds below 0 are the official
    states, seeds from 0 up LIBERO's sampler (demonstrations, pilot), so the two never meet."""
    if not 0 <= index < NUM_OFFICIAL_STATES:
        raise ValueError(f"official init state index must be in 0..{NUM_OFFICIAL_STATES - 1}, got {index}")
    return -(index + 1)


def official_index(seed: int) -> int | None:
    return -seed - 1 if seed < 0 else None


def is_libero(task: str) -> bool:
    return task in LIBERO_TASKS


def suite_tasks(suite: str) -> list[str]:
    names = [n for n, t in LIBERO_TASKS.items() if t.suite == suite]
    if not names:
        raise ValueError(f"unknown LIBERO suite {suite!r}; expected one of {sorted(SUITE_CAPS)}")
    return names


def shifted_instruction(task: str, shift: int) -> str:
    """The instruction of the task `shift` places after `task` in its suite (cyclically): for `shift` not a
    multiple of the suite's size, a wrong one, naming another goal in the same kind of scene."""
    if task not in LIBERO_TASKS:
        raise ValueError(
            f"perturbation.instruction_shift: {task!r} is not a LIBERO task; only a suite of tasks has other "
            "instructions to give"
        )
    names = suite_tasks(LIBERO_TASKS[task].suite)
    return LIBERO_TASKS[names[(names.index(task) + shift) % len(names)]].instruction
