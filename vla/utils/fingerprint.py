"""Fingerprints along the chain data -> policy -> evaluation, as hashes a rebuild on another clone can
recompute and compare: the content of arrays, the source of the code that made them, the commit of this
checkout, and paths written so that they mean the same on every machine (never an absolute path)."""

from __future__ import annotations

import ast
import hashlib
import importlib.metadata
import importlib.util
import inspect
import json
import os
import subprocess
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]  # the checkout that holds vla/ (when installed editable)
PACKAGE_DIR = Path(__file__).resolve().parents[1]
ROOT_MARK = "<root>"  # a path under a run's output root, written as <root>/<relative path>
NO_FINGERPRINT = "no fingerprint recorded: cannot be checked"


def canonical_json(value) -> str:
    """One text per value, whatever the key order: what a hash over a config reads."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)


def digest_json(value) -> str:
    return hashlib.sha256(canonical_json(value).encode()).hexdigest()


def array_digest(arrays: Mapping[str, np.ndarray]) -> str:
    """sha256 over named arrays in name order, each with its dtype (byte order included) and shape, so
    that equal values of another dtype or shape hash differently."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        value = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}\0{value.dtype.str}\0{value.shape}\0".encode())
        digest.update(value.tobytes())
    return digest.hexdigest()


def combine(hashes: Iterable[str]) -> str:
    """One hash over an ordered list of hashes (a dataset's episodes, in their order)."""
    return hashlib.sha256("\n".join(hashes).encode()).hexdigest()


def dataset_fingerprint(content: str, config: Mapping, code: Mapping) -> str:
    """A dataset's fingerprint: its episodes' content, the collection config and the code that made it."""
    return digest_json({"content": content, "config": config, "code": code})


Runner = Callable[..., subprocess.CompletedProcess]


def _git(args: Sequence[str], where: Path, runner: Runner) -> str | None:
    try:
        out = runner(["git", "-C", str(where), *args], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def installed_version(distribution: str) -> str | None:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None


def code_version(where: Path = PACKAGE_DIR, runner: Runner = subprocess.run) -> dict:
    """The code that runs here: the commit of the vla checkout and whether its tree differs from it
    (tracked changes or untracked, not ignored, files), or, outside a git checkout, the installed
    package's version only (commit and dirty None)."""
    version = installed_version("vla")
    top = _git(["rev-parse", "--show-toplevel"], where, runner)
    if top is None or not where.resolve().is_relative_to(Path(top).resolve()):
        return {"commit": None, "dirty": None, "version": version}
    commit = _git(["rev-parse", "HEAD"], where, runner)
    status = _git(["status", "--porcelain"], where, runner)
    return {"commit": commit, "dirty": None if status is None else bool(status), "version": version}


def _module_source(name: str) -> str:
    """A module's source text, read from its file (imported or not: nothing is run)."""
    module = sys.modules.get(name)
    if module is not None:
        return inspect.getsource(module)
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        raise ValueError(f"module {name!r} has no Python source file to fingerprint")
    return Path(spec.origin).read_text()


def _module_of(obj) -> str:
    if isinstance(obj, str):
        return obj
    return obj.__name__ if inspect.ismodule(obj) else obj.__module__


def source_version(objects: Iterable, distributions: Sequence[str] = ()) -> str:
    """sha256 over the source of the modules that define `objects` (module names, modules, classes or
    functions) and the objects' qualified names, plus the installed versions of `distributions`: a change
    to any of those files, or another class from the same file, gives another version."""
    modules, names = {}, []
    for obj in objects:
        module = _module_of(obj)
        modules[module] = _module_source(module)
        names.append(
            module if isinstance(obj, str) or inspect.ismodule(obj) else f"{module}.{obj.__qualname__}"
        )
    versions = {d: installed_version(d) for d in distributions}
    return digest_json({"sources": modules, "objects": sorted(names), "versions": versions})


def _imported_names(source: str) -> set[str]:
    """Every module an import statement names, at any depth of the code (function-level ones too), and
    `pkg.name` for each `from pkg import name` (a submodule, when it is one)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            found |= {node.module, *(f"{node.module}.{alias.name}" for alias in node.names)}
    return found


def _is_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):  # `pkg.name` where name is a class, or an unimportable parent
        return False


def module_closure(start: Iterable, prefix: str) -> list[str]:
    """The modules of `start` and, transitively, every module under `prefix` that their code imports
    (read from the source, function-level imports included): what their code can run, in that package."""
    seen: set[str] = set()
    todo = [_module_of(obj) for obj in start]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        wanted = {m for m in _imported_names(_module_source(name)) if m.startswith(prefix) and m not in seen}
        todo += [m for m in sorted(wanted) if _is_module(m)]
    return sorted(seen)


def _relative(path: Path, base: Path) -> str | None:
    try:
        return path.relative_to(base).as_posix()
    except ValueError:
        return None


def portable_path(path: str | os.PathLike, root: str | os.PathLike | None = None) -> str:
    """`path` as a record writes it: <root>/... under the run's output root, relative to the checkout
    under it (commands run from the checkout), else unchanged (a path the user chose outside both)."""
    text = str(path)
    if not os.path.isabs(text):
        return text
    p = Path(os.path.normpath(text))
    if root is not None and (rel := _relative(p, Path(os.path.normpath(os.path.abspath(root))))) is not None:
        return ROOT_MARK if rel == "." else f"{ROOT_MARK}/{rel}"
    rel = _relative(p, REPO)
    return text if rel is None else rel


def portable_argv(argv: Sequence[str], root: str | os.PathLike | None = None) -> list[str]:
    """A command line as a record writes it: the interpreter as `python`, every absolute path (a whole
    argument or a `key=value` value) through `portable_path`."""

    def one(arg: str) -> str:
        key, sep, value = arg.partition("=")
        if sep and os.path.isabs(value):
            return f"{key}={portable_path(value, root)}"
        return portable_path(arg, root) if os.path.isabs(arg) else arg

    return ["python", *(one(a) for a in argv[1:])] if argv else []


def portable_tree(value, root: str | os.PathLike | None = None):
    """A config as a record writes it: every string that is an absolute path through `portable_path`."""
    if isinstance(value, Mapping):
        return {k: portable_tree(v, root) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [portable_tree(v, root) for v in value]
    return portable_path(value, root) if isinstance(value, str) and os.path.isabs(value) else value


def resolve_portable(text: str, root: str | os.PathLike | None) -> Path:
    """The path a record's `portable_path` stands for on this machine: <root>/x under `root`, a relative
    path under the checkout."""
    if text == ROOT_MARK or text.startswith(ROOT_MARK + "/"):
        if root is None:
            raise ValueError(f"the record's path {text!r} is under an output root, and none was given")
        return Path(root) / text[len(ROOT_MARK) + 1 :]
    return Path(text) if os.path.isabs(text) else REPO / text
