"""TorchRL environments over tactrl's MuJoCo worlds; each task's specs and observation assembly are defined
once (``_cable_task``, ``_page_task``) and shared with :class:`tactrl.hardware.HardwareEnv`."""

from ._cable import CableEnv, CableWorldParams, default_cable_scene
from ._cable_task import CABLE_SAFETY_FLAGS, CABLE_STATE_KEYS, cable_observation, cable_specs
from ._page_flip import PageFlipEnv
from ._page_task import (
    PAGE_SAFETY_FLAGS, PAGE_STATE_KEYS, PAGE_TACTILE_KEYS, page_observation, page_specs,
)
from ._page_world import PAGE_WIDTHS_M, PageWorldParams, default_page_scene, page_flip_mjcf
from ._mujoco import InstabilityMonitor, OffscreenRenderer, load_model
from ._seeding import EpisodeSeeder, episode_seed
from ._validation import check_action, coerce_params
from ._workspace import PolarWorkspace

__all__ = [
    "CABLE_SAFETY_FLAGS",
    "CABLE_STATE_KEYS",
    "CableEnv",
    "CableWorldParams",
    "EpisodeSeeder",
    "InstabilityMonitor",
    "OffscreenRenderer",
    "PAGE_SAFETY_FLAGS",
    "PAGE_STATE_KEYS",
    "PAGE_TACTILE_KEYS",
    "PAGE_WIDTHS_M",
    "PageFlipEnv",
    "PageWorldParams",
    "PolarWorkspace",
    "cable_observation",
    "cable_specs",
    "check_action",
    "coerce_params",
    "default_cable_scene",
    "default_page_scene",
    "episode_seed",
    "load_model",
    "page_flip_mjcf",
    "page_observation",
    "page_specs",
]
