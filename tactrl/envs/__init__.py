"""TorchRL environments over tactrl's MuJoCo worlds (and, later, hardware)."""

from ._cable import CableEnv, CableWorldParams, default_cable_scene
from ._page_flip import PageFlipEnv
from ._page_pool import PageFlipRolloutPool
from ._page_world import PAGE_WIDTHS_M, PageWorldParams, default_page_scene, page_flip_mjcf
from ._mujoco import InstabilityMonitor, OffscreenRenderer, load_model
from ._validation import check_action, coerce_params
from ._workspace import PolarWorkspace

__all__ = [
    "CableEnv",
    "CableWorldParams",
    "InstabilityMonitor",
    "OffscreenRenderer",
    "PAGE_WIDTHS_M",
    "PageFlipEnv",
    "PageFlipRolloutPool",
    "PageWorldParams",
    "PolarWorkspace",
    "check_action",
    "coerce_params",
    "default_cable_scene",
    "default_page_scene",
    "load_model",
    "page_flip_mjcf",
]
