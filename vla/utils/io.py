"""Atomic file writes: a reader never sees a half-written dataset, cache or checkpoint."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import socket
from collections.abc import Callable, Collection, Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary sibling of `path`; rename it onto `path` only if the block succeeds."""
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_name(f".{final.name}.tmp-{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, final)
    finally:
        if tmp.exists():
            tmp.unlink()


def sha256_of(path: str | os.PathLike) -> str:
    """Hex sha256 of a file, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def content_fingerprint(path: str | os.PathLike) -> str:
    """sha256 of a file, or of a directory's files (names and contents, sorted): equal for equal bytes
    wherever and whenever they were written, unlike a path and mtime."""
    path = Path(path)
    if path.is_file():
        return sha256_of(path)
    digest = hashlib.sha256()
    for f in sorted(p for p in path.rglob("*") if p.is_file()):
        digest.update(f"{f.relative_to(path).as_posix()}\0{sha256_of(f)}\0".encode())
    return digest.hexdigest()


# --- outputs that never destroy what they did not create ------------------------------------------
OUTPUT_MARKER = ".vla-output.json"


class OutputExistsError(FileExistsError):
    """A writer's target holds something it may not replace: another program's files, or (without
    overwrite=true) a previous output of the same kind."""


def _marker(path: str | os.PathLike) -> dict:
    """A directory's marker file as written by `write_output_marker` ({}: none, or not one we read)."""
    try:
        found = json.loads((Path(path) / OUTPUT_MARKER).read_text())
    except (OSError, ValueError):
        return {}
    return found if isinstance(found, dict) else {}


def output_kind(path: str | os.PathLike) -> str | None:
    """The kind of vla output a directory holds, from its marker file (None: not one we recognise)."""
    kind = _marker(path).get("kind")
    return kind if isinstance(kind, str) else None


def write_output_marker(
    directory: str | os.PathLike,
    kind: str,
    joined: tuple[str, ...] = (),
    owns: list[str] | None = None,
    in_progress: bool = False,
) -> None:
    """`joined`: the names the output owns in a folder of other files (`joined_output_dir`); `owns`: every
    file a whole-folder output wrote (the most a later overwrite may remove); `in_progress`: a temporary
    being filled, with the writer's pid and host, so a later run knows when its writer is gone."""
    marker: dict = {"kind": kind, "written_by": "vla"}
    if joined:
        marker["joined"] = list(joined)
    if owns is not None:
        marker["owns"] = owns
    if in_progress:
        marker |= {"pid": os.getpid(), "host": socket.gethostname()}
    (Path(directory) / OUTPUT_MARKER).write_text(json.dumps(marker) + "\n")


def joins_other_files(path: str | os.PathLike) -> bool:
    """Whether a vla output shares its folder with files it did not write (`joined_output_dir`)."""
    return bool(_marker(path).get("joined"))


def _a(kind: str) -> str:
    """`kind` with its article: "an evaluation", "a report"."""
    return f"{'an' if kind[:1] in 'aeiou' else 'a'} {kind}"


def _describe_entries(path: Path, limit: int = 5) -> str:
    names = sorted(p.name + ("/" if p.is_dir() else "") for p in path.iterdir())
    more = f" and {len(names) - limit} more" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


def check_output_target(
    path: str | os.PathLike,
    kind: str,
    overwrite: bool = False,
    recognise: Callable[[Path], bool] | None = None,
    ignore: Collection[str] = (),
) -> bool:
    """Whether `path` may become a `kind` directory: missing or empty (True), a previous `kind` output
    and `overwrite` (True); anything else raises OutputExistsError naming the path and what it holds.
    `recognise` identifies a previous output written before markers existed; `ignore`: entry names that
    do not count as contents (what a launcher wrote there moments ago, e.g. Hydra's .hydra/)."""
    p = Path(path)
    if not p.exists() and not p.is_symlink():
        return True
    if p.is_symlink() or not p.is_dir():
        raise OutputExistsError(
            f"{p} exists and is a {'link' if p.is_symlink() else 'file'}, not {_a(kind)} directory: refusing to "
            "replace it. Choose another path, or move it away yourself."
        )
    if all(name in ignore for name in os.listdir(p)):
        return True
    ours = output_kind(p) == kind or (output_kind(p) is None and recognise is not None and recognise(p))
    if not ours:
        raise OutputExistsError(
            f"{p} already exists and holds {_describe_entries(p)}, which is not {_a(kind)} written by vla (it "
            f"has no {OUTPUT_MARKER} of that kind): refusing to replace it. Choose another path, or move it "
            "away yourself."
        )
    if not overwrite:
        raise OutputExistsError(
            f"{p} holds a previous {kind} ({_describe_entries(p)}): pass overwrite=true (--overwrite) to "
            "replace it, or choose another path"
        )
    return True


def inside(folder: str | os.PathLike, name: str | os.PathLike, key: str) -> Path:
    """`folder / name`, refused (naming `key`) unless it stays inside `folder`: no absolute path, no `..`,
    no link on the way that leads out, so a config value cannot make a writer write elsewhere."""
    relative = Path(str(name))
    if not relative.parts or relative.is_absolute() or ".." in relative.parts:
        raise ValueError(
            f"{key}={name!s} must be a relative path inside the output folder {folder} (no absolute path, "
            "no '..')"
        )
    target = Path(folder) / relative
    base = Path(folder).resolve()
    if not target.resolve().is_relative_to(base):
        raise ValueError(
            f"{key}={name!s} must stay inside the output folder {folder}, but a link on the way leads to "
            f"{target.resolve()}"
        )
    return target


def _files(path: Path) -> list[str]:
    """Every entry under `path` that is not a directory (links included, never followed), as sorted
    relative POSIX paths, the output marker left out: what removing `path` would delete."""
    found = []
    for top, dirs, names in os.walk(path):
        here = Path(top)
        links = [d for d in dirs if (here / d).is_symlink()]  # a link to a folder: one name, not its contents
        found += [(here / n).relative_to(path).as_posix() for n in (*names, *links)]
    return sorted(f for f in found if f != OUTPUT_MARKER)


def _owned(path: Path) -> Callable[[str], bool]:
    """Which files of a previous output its marker says it wrote. A marker without that list (older than
    the list, or a legacy output that `recognise` vouched for) leaves the answer to what the new output
    writes; a list that is not a list of names grants nothing."""
    owns = _marker(path).get("owns")
    if owns is None:
        return lambda name: True
    listed = set(owns) if isinstance(owns, list) and all(isinstance(n, str) for n in owns) else set()
    return listed.__contains__


def _refuse_unowned(final: Path, kind: str, produces: Callable[[str], bool] | None) -> None:
    """An overwrite removes a file only when the old marker lists it and this writer produces it (a forged
    marker cannot widen that): anything else in the old output makes it refuse, naming those files."""
    if not final.is_dir() or final.is_symlink():
        return
    owned = _owned(final)
    foreign = [f for f in _files(final) if not (owned(f) and (produces is None or produces(f)))]
    if foreign:
        more = f" and {len(foreign) - 5} more" if len(foreign) > 5 else ""
        raise OutputExistsError(
            f"{final} holds {', '.join(foreign[:5])}{more}, files that vla's {kind} writer did not put there: "
            "refusing to replace the folder, which would delete them. Move them away yourself, or choose "
            "another path."
        )


def _pid_alive(pid: int) -> bool:
    """Whether a process with this pid runs on this machine (one of another user's counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # someone else's process, or a number no pid reaches: never ours to clean after
    return True


def clean_leftovers(final: Path, kind: str) -> list[Path]:
    """Remove what killed writers of `final` left beside it: `.<name>.tmp-<pid>` and `.<name>.old-<pid>`
    directories that carry a `kind` marker, whose pid runs no process here and whose marker (when it names
    one) names this host. Anything else with such a name is someone's, and stays. Returns what went."""
    pattern = re.compile(rf"\.{re.escape(final.name)}\.(?:tmp|old)-([0-9]+)")
    removed = []
    for sibling in final.parent.iterdir() if final.parent.is_dir() else ():
        match = pattern.fullmatch(sibling.name)
        if match is None or int(match[1]) in (0, os.getpid()) or sibling.is_symlink() or not sibling.is_dir():
            continue
        marker = _marker(sibling)
        if marker.get("kind") != kind or marker.get("host", socket.gethostname()) != socket.gethostname():
            continue
        if not _pid_alive(int(match[1])):
            shutil.rmtree(sibling, ignore_errors=True)
            removed.append(sibling)
    return removed


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux renameat2 RENAME_EXCHANGE); False where unsupported."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    return renameat2(at_fdcwd, bytes(a), at_fdcwd, bytes(b), rename_exchange) == 0


@contextlib.contextmanager
def atomic_dir(
    path: str | os.PathLike,
    kind: str,
    overwrite: bool = False,
    recognise: Callable[[Path], bool] | None = None,
    produces: Callable[[str], bool] | None = None,
) -> Iterator[Path]:
    """Yield a temporary sibling directory to fill; publish it onto `path` only if the block succeeds.

    The target is checked first (`check_output_target`), so a directory vla did not write is never
    touched, and a previous output is swapped out in one step and removed only after the new one is in
    place: a writer killed at any moment leaves the old output whole (and at worst a hidden
    `.<name>.tmp-<pid>` of its own, which the next run removes: `clean_leftovers`). The old output goes
    only if every file in it is one its marker lists and this writer produces (`produces`: a relative
    path test for writers whose file set varies between runs; default: the files this run wrote), so an
    overwrite never deletes a file put there since, nor the writer's own input kept in the old folder."""
    final = Path(path)
    check_output_target(final, kind, overwrite, recognise)
    if joins_other_files(final):
        raise OutputExistsError(f"{final} shares its folder with files vla did not write: not replaced whole")
    _refuse_unowned(final, kind, None)  # before any work: what the old marker does not list
    final.parent.mkdir(parents=True, exist_ok=True)
    clean_leftovers(final, kind)
    tmp = final.with_name(f".{final.name}.tmp-{os.getpid()}")
    if tmp.exists():  # a leftover of an earlier process with this pid: ours only if it carries the marker
        if output_kind(tmp) != kind:
            raise OutputExistsError(f"{tmp} exists and is not a temporary {kind} of vla's: move it away")
        shutil.rmtree(tmp)
    tmp.mkdir()
    write_output_marker(tmp, kind, in_progress=True)
    replaced: Path | None = None  # where the previous output went once the new one is in place
    try:
        yield tmp
        check_output_target(final, kind, overwrite, recognise)  # nothing else appeared meanwhile
        written = _files(tmp)
        _refuse_unowned(final, kind, produces or set(written).__contains__)
        write_output_marker(tmp, kind, owns=written)
        replaced = _publish(tmp, final)
    finally:
        if replaced is not None:
            shutil.rmtree(replaced, ignore_errors=True)
        elif tmp.exists() and output_kind(tmp) == kind:
            shutil.rmtree(tmp)


def _publish(tmp: Path, final: Path) -> Path | None:
    """Put `tmp` in place of `final`; returns where a previous non-empty `final` went (to be removed)."""
    if not (final.is_dir() and any(final.iterdir())):
        os.replace(tmp, final)  # onto a missing or empty directory
        return None
    if _exchange(tmp, final):
        return tmp
    old = final.with_name(f".{final.name}.old-{os.getpid()}")
    os.replace(final, old)
    os.replace(tmp, final)
    return old


def claim_output_dir(
    path: str | os.PathLike,
    kind: str,
    overwrite: bool = False,
    recognise: Callable[[Path], bool] | None = None,
    ignore: Collection[str] = (),
) -> Path:
    """For writers that fill a directory file by file (each file atomic): refuse a directory that is
    not theirs, as `atomic_dir` does, then mark it as a `kind` output. Returns the directory."""
    p = Path(path)
    check_output_target(p, kind, overwrite, recognise, ignore)
    p.mkdir(parents=True, exist_ok=True)
    if output_kind(p) != kind:
        write_output_marker(p, kind)
    return p


@contextlib.contextmanager
def joined_output_dir(
    path: str | os.PathLike,
    kind: str,
    own_names: tuple[str, ...],
    overwrite: bool = False,
    recognise: Callable[[Path], bool] | None = None,
) -> Iterator[Path]:
    """`claim_output_dir` for the block (all it is without `own_names`), except that an existing folder
    of someone's files (docs/libero: a README, a registration) is joined rather than refused, its files
    left as they are. Refused where
    one of the writer's `own_names` or a marker is there already; if the block fails, what it wrote of
    `own_names` is removed; the folder is marked a joined `kind` only once it succeeds, so `atomic_dir`
    never replaces it whole, and a rebuild is an overwrite."""
    p = Path(path)
    foreign = p.is_dir() and not p.is_symlink() and any(p.iterdir()) and output_kind(p) is None
    if not own_names or not foreign or (recognise is not None and recognise(p)):
        yield claim_output_dir(p, kind, overwrite, recognise)
        return
    taken = sorted(n for n in (*own_names, OUTPUT_MARKER) if (p / n).exists() or (p / n).is_symlink())
    if taken:
        raise OutputExistsError(
            f"{p} already holds {', '.join(taken)}, which a {kind} writes and did not write there: "
            "refusing to replace it. Move it away yourself, or choose another folder."
        )
    try:
        yield p
    except BaseException:
        for name in own_names:  # all free before the block: what is there now, the block wrote
            target = p / name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            else:
                target.unlink(missing_ok=True)
        raise
    write_output_marker(p, kind, joined=own_names)
