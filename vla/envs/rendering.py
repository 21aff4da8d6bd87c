"""Offscreen GL set-up for MuJoCo. Must run before mujoco/robosuite are imported."""

from __future__ import annotations

import os

GL_BACKENDS = ("egl", "osmesa")
MESA_HINT = "apt-get install -y libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6"


def configure_gl(backend: str | None = None) -> str:
    """Pick MUJOCO_GL (explicit > env var > egl) and keep PyOpenGL on the same platform."""
    backend = backend or os.environ.get("MUJOCO_GL") or "egl"
    if backend not in (*GL_BACKENDS, "glfw"):
        raise ValueError(f"MUJOCO_GL={backend!r} is not supported; use one of {GL_BACKENDS}")
    os.environ["MUJOCO_GL"] = backend
    os.environ.setdefault("PYOPENGL_PLATFORM", backend if backend != "glfw" else "")
    return backend


def preload_llvm_users() -> None:
    """Import triton (torch's compiler, which torchvision pulls in) before Mesa's llvmpipe loads its own
    LLVM: the other order segfaults on import (measured here with torch 2.14 and Mesa's EGL), e.g. when
    a pretrained vision encoder is built after demos were rendered in the same process."""
    import importlib.util

    if importlib.util.find_spec("triton") is not None:
        import triton  # noqa: F401


def check_offscreen_gl() -> None:
    """Render one tiny frame; fail with the packages to install when no GL backend works."""
    preload_llvm_users()
    import mujoco

    try:
        model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
        with mujoco.Renderer(model, 8, 8) as renderer:
            renderer.update_scene(mujoco.MjData(model))
            renderer.render()
    except Exception as err:  # any GL failure: say what to install
        raise RuntimeError(
            f"offscreen rendering with MUJOCO_GL={os.environ.get('MUJOCO_GL')} failed ({err}). "
            f"Install Mesa ({MESA_HINT}) or try MUJOCO_GL=osmesa."
        ) from err
