"""vla: VLA policies with a GR00T N1.5-style flow-matching head, and paired comparisons of
inference-time action-chunking strategies on robosuite."""

__version__ = "0.1.0"

from vla.envs.rendering import configure_gl as _configure_gl

# MuJoCo reads MUJOCO_GL when it is first imported (robosuite imports it): choose the offscreen backend
# before any submodule can import it.
_configure_gl()


def _register_gym_envs() -> None:
    """gymnasium.make("vla/<Task>-v0") after `import vla`; the env class loads only when one is made."""
    try:
        import gymnasium  # noqa: F401  (only whether it is installed)
    except ImportError:  # gymnasium is a dependency, but a trimmed install keeps working without it
        return
    from vla.envs.gym_ids import register_all

    register_all()


_register_gym_envs()
