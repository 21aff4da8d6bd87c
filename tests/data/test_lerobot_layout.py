"""The LeRobot export and import stay readable (issue #40, item 5): each of their modules under about
400 lines, and `export_lerobot` / `import_lerobot` short functions that call named steps, so a change to
one step (the stats, a video span, the episodes index) is made and reviewed in one place."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MODULES = sorted((ROOT / "vla" / "data").glob("lerobot*.py"))
MAX_MODULE_LINES = 400
MAX_ENTRY_LINES = 40  # signature, docstring and the calls to the steps
MAX_FUNCTION_LINES = 60


def function_lengths() -> dict[str, int]:
    """Every function of the LeRobot modules, `module:name` -> its lines (signature to last line)."""
    lengths = {}
    for path in MODULES:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lengths[f"{path.stem}:{node.name}"] = node.end_lineno - node.lineno + 1
    return lengths


def test_every_lerobot_module_is_under_400_lines() -> None:
    assert MODULES, f"no vla/data/lerobot*.py under {ROOT}"
    long = {p.name: n for p in MODULES if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES}
    assert not long, long


def test_export_and_import_are_short_functions_of_named_steps() -> None:
    lengths = function_lengths()
    for entry in ("export_lerobot", "import_lerobot"):
        found = {k: n for k, n in lengths.items() if k.endswith(f":{entry}")}
        assert len(found) == 1, f"{entry}: defined in {sorted(found)}, expected exactly one module"
        assert all(n <= MAX_ENTRY_LINES for n in found.values()), found
    long = {k: n for k, n in lengths.items() if n > MAX_FUNCTION_LINES}
    assert not long, long
