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

from .envs import CableWorldParams, PageWorldParams
from .hardware import CableLimits, HardwareCableParams, HardwarePageParams, PageLimits
from .primitives import FAMILIES, DemoParams
from .sensors import BioTacParams, GelSightParams


@dataclass
class CableEnvConfig:
    """``conf/env/cable.yaml``: :class:`tactrl.envs.CableEnv`."""

    _target_: str = "tactrl.envs.CableEnv"
    world: CableWorldParams = field(default_factory=CableWorldParams)
    gelsight: GelSightParams = field(default_factory=GelSightParams)
    seed: int | None = None
    first_episode: int = 0  # set by a resumed collection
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
    """``conf/recorder/*.yaml``: ``kind`` is ``off`` or ``mcap`` (:class:`tactrl.record.Recorder` options)."""

    kind: str = "off"
    file: str = "collect.mcap"  # under the run folder's recordings/; a resumed run adds collect.1.mcap, ...
    chunk_kib: int = 64  # a SIGKILL loses at most the open chunk
    compression: str = "zstd"  # zstd | lz4 | none
    crc: bool = True
    fsync: bool = False  # fsync each chunk (power-loss safety, slower)
    time_key: str = "time/sim"
    exclude: list[str] = field(default_factory=list)  # keys (a/b) not to record
    multirate: dict[str, Any] = field(default_factory=dict)  # key -> {axis, rate_hz}: sub-step samples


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
    backend: str = "local"  # local (torchrl Collector in this process) | ray (RayCollector workers; see RayCollectConfig)
    ray: RayCollectConfig = field(default_factory=lambda: RayCollectConfig())


@dataclass
class CollectRecipeConfig:
    """``conf/collect.yaml``."""

    seed: int = 0
    resume: bool = False  # continue the run in this folder (hydra.run.dir=...) where it stopped
    env: Any = MISSING
    policy: Any = MISSING
    recorder: RecorderConfig = field(default_factory=RecorderConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    collect: CollectConfig = field(default_factory=CollectConfig)


@dataclass
class ReplayRecipeConfig:
    """``conf/replay.yaml``: recordings -> replay buffer, determinism check, per-channel statistics."""

    recordings: str = MISSING  # an .mcap file or a folder of them (e.g. <collect run>/recordings)
    topics: list[str] | None = None  # keep only these channels (/tactile/markers, ...)
    start_s: float | None = None  # log-time window (s, as a viewer shows it)
    end_s: float | None = None
    strict: bool = False  # raise on damage instead of warning and keeping the intact part
    buffer: bool = True  # (a) rebuild a replay buffer under <run>/buffer
    slice_len: int = 50  # §3.4.2: sequences of 50 datapoints
    rerun_episodes: int = 2  # (b) re-run this many episodes' actions in the env (-1: all, 0: skip)
    stats: bool = True  # (c) per-channel statistics


@dataclass
class PageFlipEnvConfig:
    """``conf/env/page_flip.yaml``: :class:`tactrl.envs.PageFlipEnv`."""

    _target_: str = "tactrl.envs.PageFlipEnv"
    world: PageWorldParams = field(default_factory=PageWorldParams)
    biotac: BioTacParams = field(default_factory=BioTacParams)
    page: str | None = None  # "small" | "large"; overrides world.page
    seed: int | None = None
    first_episode: int = 0  # set by a resumed collection
    from_pixels: bool = False
    max_joint_speed_rad_per_s: float = 3.0


@dataclass
class FlipDemosConfig:
    """What ``recipes/flip_demos.py`` rolls out (§2.4.3: 15 rollouts per family, fig. 2.3)."""

    pages: list[str] = field(default_factory=lambda: ["small", "large"])
    families: list[str] = field(default_factory=lambda: list(FAMILIES))
    rollouts: int = 15  # §2.4.3 / fig. 2.3: 15 rollouts of each family
    demos: DemoParams = field(default_factory=DemoParams)
    progress: bool = True


@dataclass
class FlipDemosRecipeConfig:
    """``conf/flip_demos.yaml``."""

    seed: int = 0
    env: Any = MISSING
    recorder: RecorderConfig = field(default_factory=RecorderConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    flip: FlipDemosConfig = field(default_factory=FlipDemosConfig)


# ---- hardware ----
@dataclass
class SocketDriverConfig:
    """A robot behind a ZeroMQ server (the loopback): :class:`tactrl.hardware.SocketDriver`."""

    _target_: str = "tactrl.hardware.SocketDriver"
    address: str = "tcp://127.0.0.1:5555"  # tools/loopback_server.py's default
    timeout_s: float = 0.1
    connect_timeout_s: float = 10.0
    task: str | None = None
    reset_timeout_s: float = 30.0


@dataclass
class SocketTactileConfig:
    """The tactile stream of a ZeroMQ robot server: :class:`tactrl.hardware.SocketTactileDriver`."""

    _target_: str = "tactrl.hardware.SocketTactileDriver"
    address: str = "tcp://127.0.0.1:5555"
    timeout_s: float = 0.1
    max_age_s: float = 0.5
    reference_frames: int = 10  # §3.4.2: the baseline is the mean of 10 frames
    connect_timeout_s: float = 10.0


@dataclass
class HardwareEnvConfig:
    """Fields of :class:`tactrl.hardware.HardwareEnv` shared by both tasks. ``robot`` and ``tactile`` hold any
    driver configs (``_target_`` + its arguments), so a new arm or sensor plugs in by config."""

    _target_: str = "tactrl.hardware.HardwareEnv"
    task: str = MISSING
    robot: Any = MISSING  # a RobotDriver config: {_target_: ..., ...}
    tactile: Any = field(default_factory=dict)  # name -> TactileDriver config
    read_retries: int = 2
    retry_backoff_s: float = 0.005
    seed: int | None = None
    first_episode: int = 0  # set by a resumed collection
    handle_signals: bool = True


@dataclass
class HardwareCableEnvConfig(HardwareEnvConfig):
    """``conf/env/hardware_cable.yaml``: the cable task on a robot (the loopback by default)."""

    task: str = "cable"
    world: HardwareCableParams = field(default_factory=HardwareCableParams)
    limits: CableLimits = field(default_factory=CableLimits)


@dataclass
class HardwarePageEnvConfig(HardwareEnvConfig):
    """``conf/env/hardware_page.yaml``: the page task on a robot (the loopback by default)."""

    task: str = "page"
    world: HardwarePageParams = field(default_factory=HardwarePageParams)
    limits: PageLimits = field(default_factory=PageLimits)


@dataclass
class RayCollectConfig:
    """``collect.ray``: with ``collect.backend=ray`` the ``collect.num_envs`` envs run as Ray workers
    (torchrl's RayCollector), one env each; ``address`` null starts a local Ray instance."""

    address: str | None = None  # a running cluster (ray://... or auto); null: a local instance
    num_cpus_per_worker: float = 1.0  # Ray CPUs reserved per worker (its env and policy)


# ---- search ----
@dataclass
class MORESearchConfig:
    """``conf/search/more.yaml``: :class:`tactrl.search.MORE` (the recipe passes ``mean`` and ``cov``).

    Checked at start by :func:`tactrl.search.check_search_config` (ranges, agreement), naming the key.
    """

    _target_: str = "tactrl.search.MORE"
    epsilon: float = 0.1  # §2.5.2: KL bound per update (nats)
    beta: float = 0.075  # §2.5.2: entropy loss per update (nats): H(π) >= H(q) - β (tactrl/search/_more.py)
    initial_pool: int = 40  # §2.5.2: 40 rollouts from the initial distribution fill the sample buffer
    samples_per_update: int = 5  # §2.5.2: then an update every five rollouts
    pool_size: int = 40  # §2.5.2: the buffer of 40 (most recent samples; oldest dropped first)
    surrogate: str = "auto"  # auto | full | diagonal | isotropic curvature (auto: leave-one-out choice)
    ridge: float | None = None  # null: penalty chosen by leave-one-out error
    reward_transform: str = "standardize"  # standardize | rank
    curvature: str = "project"  # project (clip convex directions) | constrain (eta > 2 lambda_max)
    seed: int | None = None  # null: the recipe's seed or OS entropy


@dataclass
class CMAESSearchConfig:
    """``conf/search/cmaes.yaml``: :class:`tactrl.search.CMAES`, the baseline on the same budget."""

    _target_: str = "tactrl.search.CMAES"
    popsize: int | None = None  # null: pycma's 4 + floor(3 ln D) (13 for the 30-D DMP weights)
    seed: int | None = None


def register_search_configs(cs: ConfigStore) -> None:
    cs.store(group="search", name="more_schema", node=MORESearchConfig)
    cs.store(group="search", name="cmaes_schema", node=CMAESSearchConfig)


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
        cs.store(group="env", name="page_flip_schema", node=PageFlipEnvConfig)
        cs.store(name="flip_demos_schema", node=FlipDemosRecipeConfig)
        cs.store(name="replay_schema", node=ReplayRecipeConfig)
        # ---- hardware ----
        cs.store(group="env", name="hardware_cable_schema", node=HardwareCableEnvConfig)
        cs.store(group="env", name="hardware_page_schema", node=HardwarePageEnvConfig)
        register_search_configs(cs)  # search
        _REGISTERED = True
    return cs


__all__ = [
    "CMAESSearchConfig",
    "MORESearchConfig",
    "FlipDemosConfig",
    "HardwareCableEnvConfig",
    "HardwareEnvConfig",
    "HardwarePageEnvConfig",
    "RayCollectConfig",
    "SocketDriverConfig",
    "SocketTactileConfig",
    "FlipDemosRecipeConfig",
    "PageFlipEnvConfig",
    "CableEnvConfig",
    "CollectConfig",
    "CollectRecipeConfig",
    "LoggerConfig",
    "RandomSectorsConfig",
    "RecorderConfig",
    "ReplayRecipeConfig",
    "register_configs",
]
