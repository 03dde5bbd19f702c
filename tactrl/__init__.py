"""tactrl: tactile-driven manipulation of deformable objects."""

from ._gl import choose_mujoco_gl

choose_mujoco_gl()

__version__ = "0.1.0"
__all__ = ["__version__"]
