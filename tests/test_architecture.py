"""The import rules of ../shared/docs/architecture.md, checked on the source: arrows point down, kernels
import only torch, the report never touches models, and there are no import circles."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "vla"
STDLIB = set(sys.stdlib_module_names)


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in PACKAGE.rglob("*.py")}


def _runtime_nodes(tree: ast.AST):
    """Every node, except those under `if TYPE_CHECKING:` (annotations only: no runtime arrow)."""
    for child in ast.iter_child_nodes(tree):
        if isinstance(child, ast.If) and getattr(child.test, "id", None) == "TYPE_CHECKING":
            continue
        yield child
        yield from _runtime_nodes(child)


def imports(name: str) -> set[str]:
    """Every module `name` imports at run time, at any depth in its code (function-level imports count)."""
    found: set[str] = set()
    for node in _runtime_nodes(ast.parse(MODULES[name].read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert not node.level, f"{name}: relative import (vla imports absolutely)"
            found.add(node.module)
            found |= {f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in MODULES}
    return found


def internal(name: str) -> set[str]:
    return {m for m in imports(name) if m in MODULES and m != name}


def test_kernels_import_only_torch_the_standard_library_and_the_validators() -> None:
    for kernel in (
        "vla.inference.aac",
        "vla.inference.bid",
        "vla.inference.ensemble",
        "vla.inference.relative",
    ):
        top = {m.split(".")[0] for m in imports(kernel)}
        outside = sorted(m for m in top - STDLIB - {"torch", "__future__", "vla"})
        assert not outside, f"{kernel} imports {outside}"
        vla_modules = sorted(m for m in imports(kernel) if m.startswith("vla"))
        assert set(vla_modules) <= {"vla.inference._validate"}, f"{kernel} imports {vla_modules}"


def test_nothing_in_vla_imports_the_top_level_callbacks_or_scripts() -> None:
    for name in MODULES:
        bad = sorted(m for m in imports(name) if m.split(".")[0] in ("callbacks", "scripts", "tests"))
        assert not bad, f"{name} imports {bad}"


def closure(start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for m in internal(todo.pop()):
            if m not in seen:
                seen.add(m)
                todo.append(m)
    return seen


@pytest.mark.parametrize("start", sorted(m for m in MODULES if m.startswith("vla.report")))
def test_the_report_reaches_no_model_env_or_strategy_code(start: str) -> None:
    forbidden = (
        "vla.models",
        "vla.policy",
        "vla.persist",
        "vla.checkpoint",
        "vla.lit_module",
        "vla.inference",
        "vla.data",
    )
    reached = sorted(m for m in closure(start) if m.startswith(forbidden) or m == "vla.envs.robosuite_env")
    assert not reached, f"{start} reaches {reached}"
    third_party = sorted(
        {m.split(".")[0] for m in imports(start)} & {"torch", "lightning", "robosuite", "mujoco"}
    )
    assert not third_party, f"{start} imports {third_party}"


def test_importing_the_report_loads_no_torch_or_simulator() -> None:
    code = (
        "import sys, vla.report.benchmark, vla.report.artifacts; "
        "print(sorted(m for m in ('torch', 'lightning', 'robosuite', 'mujoco') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(
    "modules",
    [
        "vla.evaluate",
        "vla.deploy.server, vla.deploy.session, vla.persist, vla.pretrained, vla.checkpoint, vla.utils.build",
        "vla.report.benchmark, vla.report.compare",
    ],
)
def test_evaluating_serving_and_converting_load_no_lightning(modules: str) -> None:
    """These paths need torch at most: Lightning's import (seconds) is the training job's alone."""
    code = f"import sys, {modules}; print([m for m in sys.modules if m.split('.')[0] in ('lightning', 'pytorch_lightning')])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_envs_import_no_models() -> None:
    for name in (m for m in MODULES if m.startswith("vla.envs")):
        bad = sorted(m for m in closure(name) if m.startswith(("vla.models", "vla.policy")))
        assert not bad, f"{name} reaches {bad}"


def test_the_model_knows_no_strategy() -> None:
    for name in ("vla.policy", *(m for m in MODULES if m.startswith("vla.models"))):
        assert not any(m.startswith("vla.inference") for m in internal(name)), name


def test_no_import_circles() -> None:
    """Tarjan's strongly connected components over every import edge between vla's modules (a package
    and the modules it re-exports count as one, since `pkg/__init__` importing `pkg.mod` is no circle)."""

    def node(m: str) -> str:
        return m

    graph = {
        m: {node(d) for d in internal(m) if not m.startswith(d + ".") and not d.startswith(m + ".")}
        for m in MODULES
    }
    index, low, stack, on_stack, circles = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    assert not circles, f"import circles: {circles}"


def test_no_module_over_about_400_lines() -> None:
    long = {name: n for name, p in MODULES.items() if (n := len(p.read_text().splitlines())) > 420}
    assert not long, long


# The floors of the house, lowest first: a module may import its own floor and those below, never above.
# (Within a floor any direction, as long as there is no circle: test_no_import_circles.)
FLOORS = [
    ["vla.types", "vla.utils"],  # data types and helpers that know no robot
    ["vla.envs", "vla.models"],  # simulators and networks, each on its own
    # the policy, saving and loading it (vla.persist; checkpoint, pretrained and load_checks are its old
    # names, re-exported), the data
    ["vla.policy", "vla.persist", "vla.load_checks", "vla.checkpoint", "vla.pretrained", "vla.data"],
    [
        "vla.inference",
        "vla.deploy",
        "vla.scheduler",
    ],  # strategies (kernels import torch alone), serving, jobs
    ["vla.eval"],  # rollouts, statistics, records on disk
    ["vla.protocol", "vla.registration", "vla.report"],  # choices from records, registration, reports
    [
        "vla.callbacks",
        "vla.evaluate",
        "vla.lit_module",
        "vla.grid",
        "vla.benchmark",
        "vla.perf",
        "vla.provenance",
    ],  # orchestration
    ["vla.train"],
]


def floor_of(module: str) -> int:
    matches = [
        (len(prefix), i)
        for i, prefixes in enumerate(FLOORS)
        for prefix in prefixes
        if module == prefix or module.startswith(prefix + ".")
    ]
    assert matches, f"{module} is on no floor: add it to FLOORS"
    return max(matches)[1]


def test_every_arrow_points_down_or_along_a_floor() -> None:
    """No lower floor imports a higher one, not even inside a function (the protocol once read the pilot's
    records through the report layer; the seeding helper once knew LIBERO's tasks)."""
    up = sorted(
        f"{m} (floor {floor_of(m)}) -> {d} (floor {floor_of(d)})"
        for m in MODULES
        if m != "vla"  # the package root only configures rendering
        for d in internal(m)
        if d != "vla" and floor_of(d) > floor_of(m)
    )
    assert not up, "imports that point up:\n" + "\n".join(up)
