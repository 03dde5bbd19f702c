"""TorchRL environments over tactrl's MuJoCo worlds (and, later, hardware)."""

from ._cable import CableEnv, CableWorldParams, default_cable_scene
from ._mujoco import InstabilityMonitor, OffscreenRenderer, load_model
from ._validation import check_action, coerce_params
from ._workspace import PolarWorkspace

__all__ = [
    "CableEnv",
    "CableWorldParams",
    "InstabilityMonitor",
    "OffscreenRenderer",
    "PolarWorkspace",
    "check_action",
    "coerce_params",
    "default_cable_scene",
    "load_model",
]
