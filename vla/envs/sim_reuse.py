"""Resets that do not recompile the scene: robosuite's hard reset, made cheaper and left exact.

robosuite (and LIBERO on top of it) rebuilds the whole simulator on every reset: it writes the scene's
MJCF, compiles it with `mujoco.MjModel.from_xml_string` (0.5-0.6 s for a LIBERO kitchen here), and frees
the old simulator with a full `gc.collect()` (0.15-0.3 s in a process that holds torch). The XML of one
task's scene is the same from reset to reset: objects are placed afterwards, through joint positions, so a
LIBERO task's 50 official starts all compile the same model. `install()` makes robosuite take a copy of
the model compiled the first time from the same XML, so whatever an episode changes in its model stays in
its copy; and it skips the full collection when the old simulator has no render context, whose GL
resources are the reason robosuite collects. Episodes are bit-identical with and without it
(`tests/envs/test_sim_reuse.py`). A LIBERO scene's model is 269 MB (189 MB of it textures) and its copy
takes 0.3 s, so a reset costs about 0.55 s instead of 1.05 s here (`scripts/bench_rollouts.py`), and a
process holds at most `MAX_MODELS` such models more than before.
"""

from __future__ import annotations

import contextlib
import copy
import gc
import hashlib
import threading
from collections import OrderedDict
from collections.abc import Iterator

MAX_MODELS = 2  # distinct scenes kept per process: an evaluation moves from task to task

_models: OrderedDict[str, object] = OrderedDict()
_lock = threading.Lock()
_originals: dict[str, object] = {}
_enabled = True
compiles = 0  # models compiled through the cache (for tests and benchmarks)


def compiled_model(xml: str):
    """A private copy of the model `xml` compiles to, compiled at most once per distinct XML."""
    import mujoco

    global compiles
    key = hashlib.sha256(xml.encode()).hexdigest()
    with _lock:
        model = _models.get(key)
        if model is not None:
            _models.move_to_end(key)
    if model is None:
        model = mujoco.MjModel.from_xml_string(xml)
        with _lock:
            compiles += 1
            _models[key] = model
            while len(_models) > MAX_MODELS:
                _models.popitem(last=False)
    return copy.copy(model)


def _from_xml_string(cls, xml: str):
    return cls(compiled_model(xml))


def _free(self) -> None:
    """robosuite's `MjSim.free`, with its full collection only where a render context is let go."""
    rendering = getattr(self, "_render_context_offscreen", None) is not None
    del self._render_context_offscreen
    del self.data
    del self.model
    if rendering:
        gc.collect()


def install() -> None:
    """Route robosuite's simulator construction and teardown through the cache (idempotent)."""
    from robosuite.utils.binding_utils import MjSim

    if _originals or not _enabled:
        return
    _originals.update(from_xml_string=MjSim.__dict__["from_xml_string"], free=MjSim.__dict__["free"])
    MjSim.from_xml_string = classmethod(_from_xml_string)
    MjSim.free = _free


def uninstall() -> None:
    """robosuite as it ships (tests compare the two)."""
    from robosuite.utils.binding_utils import MjSim

    for name, original in _originals.items():
        setattr(MjSim, name, original)
    _originals.clear()


@contextlib.contextmanager
def disabled() -> Iterator[None]:
    """robosuite's own resets inside the block, even for envs built there (tests compare the two)."""
    global _enabled
    uninstall()
    _enabled = False
    try:
        yield
    finally:
        _enabled = True
        install()


def clear() -> None:
    """Forget every compiled model (tests; a process that moves on to other scenes frees them by LRU)."""
    with _lock:
        _models.clear()
