"""tactrl: tactile-driven manipulation of deformable objects."""

__version__ = "0.1.0"
__all__ = ["__version__"]
