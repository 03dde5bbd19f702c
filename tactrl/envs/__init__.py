"""TorchRL environments over tactrl's MuJoCo worlds. Each task's specs and observation frame are defined once
(``cable_specs`` / ``cable_frame``, ``page_specs`` / ``page_frame``) and turned into outputs by one mechanism
(``observation_leaves``, ``step_output``), shared with :class:`tactrl.hardware.HardwareEnv`."""

from ._cable import (
    PRE_REALISM_VALUES,
    CableEnv,
    CableWorldParams,
    complete_recorded_cable_config,
    default_cable_scene,
)
from ._cable_task import CABLE_SAFETY_FLAGS, CABLE_STATE_KEYS, cable_frame, cable_specs
from ._page_flip import PageFlipEnv
from ._page_pool import PageFlipRolloutPool
from ._page_task import (
    PAGE_SAFETY_FLAGS, PAGE_STATE_KEYS, PAGE_TACTILE_KEYS, page_frame, page_specs,
)
from ._page_world import PAGE_WIDTHS_M, PageWorldParams, default_page_scene, page_flip_mjcf
from ._mujoco import InstabilityMonitor, OffscreenRenderer, load_model
from ._seeding import EpisodeSeeder, episode_seed
from ._task import observation_leaves, step_output
from ._validation import check_action, coerce_params, floating_array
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
    "PRE_REALISM_VALUES",
    "PageFlipEnv",
    "PageFlipRolloutPool",
    "PageWorldParams",
    "PolarWorkspace",
    "cable_frame",
    "cable_specs",
    "check_action",
    "coerce_params",
    "complete_recorded_cable_config",
    "default_cable_scene",
    "default_page_scene",
    "episode_seed",
    "floating_array",
    "load_model",
    "observation_leaves",
    "page_flip_mjcf",
    "page_frame",
    "page_specs",
    "step_output",
]
