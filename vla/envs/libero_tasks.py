"""The LIBERO tasks this package runs, as plain data (no simulator import): each task's instruction (the
suite's `task.language`), the object it moves and where to, and the suite's rollout cap.

Caps follow the authors' LIBERO client (Adaptive-Action-Chunking/libero): 220 control steps for
libero_spatial and 280 for libero_object, the 10 settle steps included. `tests/envs/test_libero.py`
checks this table against the installed benchmark.
"""

from __future__ import annotations

from dataclasses import dataclass

SUITE_CAPS = {"libero_spatial": 220, "libero_object": 280}
WAIT_STEPS = 10  # steps of the dummy action while objects settle, counted in the cap
DUMMY_ACTION = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0)  # no motion, gripper open
NUM_OFFICIAL_STATES = 50
OFFICIAL_STATES_SEED = -1  # an evaluation `seed` that means "the task's official init states, in order"


@dataclass(frozen=True)
class LiberoTask:
    suite: str
    index: int
    instruction: str
    target: str  # the object the task moves (its bddl instance name: also its observation-key prefix)
    goal: str  # where it goes: the plate (spatial) or the basket (object)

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
    ("alphabet soup", "alphabet_soup_1"),
    ("cream cheese", "cream_cheese_1"),
    ("salad dressing", "salad_dressing_1"),
    ("bbq sauce", "bbq_sauce_1"),
    ("ketchup", "ketchup_1"),
    ("tomato sauce", "tomato_sauce_1"),
    ("butter", "butter_1"),
    ("milk", "milk_1"),
    ("chocolate pudding", "chocolate_pudding_1"),
    ("orange juice", "orange_juice_1"),
]

LIBERO_TASKS: dict[str, LiberoTask] = {
    t.name: t
    for t in [
        *(
            LiberoTask(
                "libero_spatial",
                i,
                f"pick up the black bowl {where} and place it on the plate",
                "akita_black_bowl_1",
                "plate_1",
            )
            for i, where in enumerate(_SPATIAL)
        ),
        *(
            LiberoTask("libero_object", i, f"pick up the {what} and place it in the basket", obj, "basket_1")
            for i, (what, obj) in enumerate(_OBJECT)
        ),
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
