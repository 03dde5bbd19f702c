"""Dataclass configs registered in Hydra's ConfigStore (DESIGN §5).

Every YAML under ``conf/`` extends one of these schemas, so an override with a misspelt key or a
value of the wrong type fails when the app starts, with Hydra naming the key. Recipes call
:func:`register_configs` before ``@hydra.main``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from .envs import CableWorldParams
from .sensors import GelSightParams


@dataclass
class CableEnvConfig:
    """``conf/env/cable.yaml``: :class:`tactrl.envs.CableEnv`."""

    _target_: str = "tactrl.envs.CableEnv"
    world: CableWorldParams = field(default_factory=CableWorldParams)
    gelsight: GelSightParams = field(default_factory=GelSightParams)
    seed: int | None = None
    from_pixels: bool = False


@dataclass
class RandomSectorsConfig:
    """``conf/policy/random_sectors.yaml``: the §3.4.2 command protocol."""

    _target_: str = "tactrl.policies.RandomSectorPolicy"
    speed_m_per_s: float = 0.03  # §3.4.2: 3 cm/s
    sectors: int = 6  # §3.4.2: six 60-degree sectors
    resolution_deg: float = 5.0  # §3.4.2: 5-degree resolution
    segment_s: float = 2.0  # not given in §3.4.2; see tactrl/policies/_sectors.py
    cycles: int = 64
    seed: int | None = None


@dataclass
class RecorderConfig:
    """``conf/recorder/*.yaml``: ``kind`` is ``off`` or ``mcap`` (options for mcap in ``options``)."""

    kind: str = "off"
    options: dict[str, Any] = field(default_factory=dict)


@dataclass
class LoggerConfig:
    """``conf/logger/*.yaml``: a TorchRL logger under the run folder's ``metrics/``."""

    kind: str = "csv"


@dataclass
class CollectConfig:
    """Collection size and buffer (§3.4.2: 260 rollouts of 90 s at 5 Hz, 50-step sequences)."""

    rollouts: int = 4  # small default; the paper's scale: collect.rollouts=260
    num_envs: int = 1  # >1: ParallelEnv workers
    parallel: bool = True  # with num_envs > 1: ParallelEnv (True) or SerialEnv (False)
    slice_len: int = 50  # §3.4.2: sequences of 50 datapoints
    progress: bool = True
    plot_fields: int = 4  # marker fields drawn as arrows in plots/marker_fields.png


@dataclass
class CollectRecipeConfig:
    """``conf/collect.yaml``."""

    seed: int = 0
    env: Any = MISSING
    policy: Any = MISSING
    recorder: RecorderConfig = field(default_factory=RecorderConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    collect: CollectConfig = field(default_factory=CollectConfig)


_REGISTERED = False


def register_configs() -> ConfigStore:
    """Store every schema (idempotent); YAMLs name them in their defaults lists."""
    global _REGISTERED
    cs = ConfigStore.instance()
    if not _REGISTERED:
        cs.store(group="env", name="cable_schema", node=CableEnvConfig)
        cs.store(group="policy", name="random_sectors_schema", node=RandomSectorsConfig)
        cs.store(group="recorder", name="recorder_schema", node=RecorderConfig)
        cs.store(group="logger", name="logger_schema", node=LoggerConfig)
        cs.store(name="collect_schema", node=CollectRecipeConfig)
        _REGISTERED = True
    return cs


__all__ = [
    "CableEnvConfig",
    "CollectConfig",
    "CollectRecipeConfig",
    "LoggerConfig",
    "RandomSectorsConfig",
    "RecorderConfig",
    "register_configs",
]
