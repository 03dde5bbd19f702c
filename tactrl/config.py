"""Dataclass configs registered in Hydra's ConfigStore (DESIGN §5).

Every YAML under ``conf/`` extends one of these schemas, so an override with a misspelt key or a
value of the wrong type fails when the app starts, with Hydra naming the key. Recipes call
:func:`register_configs` before ``@hydra.main``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from .envs import CableWorldParams, PageWorldParams
from .hardware import CableLimits, HardwareCableParams, HardwareError, HardwarePageParams, PageLimits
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
    flush_s: float = 0.2  # close the chunk after a write once this much wall time passed: kill -9 loses <= one 5 Hz step
    live: bool = False  # also serve the channels to the Foxglove app (WebSocket) while recording
    live_host: str = "127.0.0.1"  # localhost only by default; 0.0.0.0 serves the network
    live_port: int = 8765  # Foxglove's default; Foxglove app: Open connection -> ws://localhost:8765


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


# ---- models ----
@dataclass
class RSSMConfig:
    """``conf/world_model/rssm.yaml``: :class:`tactrl.models.RSSMWorldModel` and its training (§3.3.4.2, §3.4.4)."""

    kind: str = "rssm"
    obs_dim: int = 260  # §3.4.3: 130 markers x 2
    action_dim: int = 2  # planar gripper velocity
    latent_dim: int = 2  # §3.4.3: x_t in R^2
    belief_dim: int = 8  # §3.4.4: deterministic latent h of size 8
    hidden_dim: int = 64  # prior/posterior projection width (not given in the text)
    encoder_cells: list[int] = field(default_factory=lambda: [512, 256, 128])  # as table 3.1; last = embedding
    decoder_cells: list[int] = field(default_factory=lambda: [128, 256, 512])  # as table 3.2, on [x, h]
    scale_lb: float = 0.01  # std floor of prior and posterior (raw latent units)
    free_nats: float = 0.0  # eq. 3.29 has none
    kl_weight: float = 1.0  # eq. 3.29
    obs_std: str = "learned"  # "learned" (one std per dimension) or a fixed std, e.g. "1.0"
    obs_std_init: str = "noise"  # learned std's start: "noise" (estimated sensor noise) or a std, e.g. "1.0"
    latent_norm: str = "isotropic"  # §3.4.5 normalisation: isotropic | per_dim
    epochs: int = 26  # §3.4.4: the RSSM was trained for 26 epochs
    lr: float = 5e-4  # §3.4.4
    batch_size: int = 32  # 50-step sequences per batch (not given in the text)
    val_every: int = 2  # §3.4.3-3.4.4: validation every 2 epochs
    grad_clip: float | None = 100.0  # max gradient norm (Dreamer's value)
    batches_per_epoch: int | None = None  # None: one pass over the non-overlapping 50-step sequences (§3.4.2)


@dataclass
class StaticModelConfig:
    """``conf/world_model/static.yaml``: :class:`tactrl.models.StaticVAESVGP` and its training (§3.3.4.1, §3.4.3)."""

    kind: str = "static"
    obs_dim: int = 260  # §3.4.3
    action_dim: int = 2
    latent_dim: int = 2  # §3.4.3
    encoder_cells: list[int] = field(default_factory=lambda: [512, 256, 128])  # table 3.1 (typos read as 260->512->256->128)
    decoder_cells: list[int] = field(default_factory=lambda: [128, 256, 512])  # table 3.2 (2->128->256->512->260)
    num_inducing: int = 300  # §3.4.3: 300 inducing points
    noise_floor: float = 1e-6  # GP noise variance floor (raw latent units^2)
    obs_std: str = "learned"
    obs_std_init: str = "noise"
    latent_norm: str = "isotropic"
    epochs: int = 30  # §3.4.3
    lr: float = 5e-4  # §3.4.3: networks
    lr_gp: float = 1e-3  # §3.4.3: GP hyperparameters
    batch_size: int = 256  # transition pairs per batch (not given in the text)
    val_every: int = 2  # §3.4.3
    grad_clip: float | None = 100.0
    batches_per_epoch: int | None = None  # None: one pass over the training pairs


@dataclass
class LatentGPConfig:
    """``conf/latent_gp/svgp.yaml``: :class:`tactrl.models.LatentSVGP` on the world model's latents (§3.3.1.1, §3.4.4)."""

    num_inducing: int = 100  # §3.4.4: 100 inducing points
    lr: float = 5e-3  # §3.4.4
    epochs: int = 40  # §3.4.4
    val_every: int = 2  # §3.4.4
    batch_size: int = 512  # transitions per batch (not given in the text)
    predicts_increment: bool = True  # GP output x_{t+1} - x_t (else x_{t+1})
    noise_floor: float = 1e-6  # noise variance floor, normalised latent units^2
    stride: int | None = None  # frames between training windows (None: the window, non-overlapping)
    augmented: bool = True  # train on the world model's latents of the augmented training split
    batches_per_epoch: int | None = None


@dataclass
class AugmentConfig:
    """§3.4.2 augmentation of the training split."""

    reverse: bool = True  # add time-reversed copies (actions negated, see tactrl/models/_data.py)
    noise: bool = True  # add noise-injected copies
    noise_std_mm: float | None = None  # per-marker noise std; None: estimated from the data


@dataclass
class ModelDataConfig:
    """Where a world model's data come from, and how they are split and windowed."""

    buffer: str | None = None  # <collect run>/buffer (tactrl.data.load_sequence_buffer)
    recordings: str | None = None  # <collect run>/recordings (tactrl.record.McapDataset)
    window: int = 50  # §3.4.2: sequences of 50 datapoints
    val_fraction: float = 0.2  # §3.4.2: ~40k of ~220k pairs for validation; split by episode
    split_seed: int = 0  # the split is shared by every seed and model, so comparisons see the same data
    action_key: str = "action"  # the commanded velocity (safety/applied_action: what was executed)
    max_episodes: int | None = None  # use only the first N episodes (sized-down runs)
    val_sequences: int = 1000  # validation windows evaluated every val_every epochs
    augment: AugmentConfig = field(default_factory=AugmentConfig)


@dataclass
class EvalConfig:
    """§3.4.5 comparison metric on the validation split."""

    windows: list[int] = field(default_factory=lambda: [30, 40, 50])  # §3.4.5: prediction windows
    sequences: int = 50_000  # §3.4.5: 50k sequences (all distinct windows if fewer exist)
    seed: int = 0  # which validation windows; shared by seeds and models


@dataclass
class ModelPlotsConfig:
    """Plots of a world-model run (figs. 3.5-3.10)."""

    enabled: bool = True
    fields: int = 9  # marker fields drawn per sequence (fig. 3.6: 1.25 s apart over 10 s)
    gp_samples: int = 20  # §3.4.3: 20 samples from the GP predictive distribution, shaded
    trajectories: int = 40  # latent trajectories drawn in the latent-space plot


@dataclass
class TrainWorldModelRecipeConfig:
    """``conf/train_world_model.yaml`` (and ``conf/compare_world_models.yaml``)."""

    seed: int = 0
    resume: bool = False  # continue the run in this folder (hydra.run.dir=...) where it stopped
    threads: int | None = 1  # torch intra-op threads (1: best on a shared 2-core machine; None: torch's default)
    progress: bool = True
    data: ModelDataConfig = field(default_factory=ModelDataConfig)
    world_model: Any = MISSING
    latent_gp: LatentGPConfig = field(default_factory=LatentGPConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    plots: ModelPlotsConfig = field(default_factory=ModelPlotsConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)


@dataclass
class TrainLatentGPRecipeConfig:
    """``conf/train_latent_gp.yaml``: a latent SVGP on a trained world model's latents."""

    checkpoint: str = MISSING  # a train_world_model run folder
    seed: int = 0
    resume: bool = False
    threads: int | None = 1
    progress: bool = True
    buffer: str | None = None  # data moved? the world model run's data.buffer otherwise
    recordings: str | None = None  # or its data.recordings
    latent_gp: LatentGPConfig = field(default_factory=LatentGPConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    plots: ModelPlotsConfig = field(default_factory=ModelPlotsConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)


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
# ---- planning ----
from .planning import ClosedLoopParams, MPCParams  # noqa: E402  (checked again by their __post_init__)


@dataclass
class MPCPlotsConfig:
    """Plots of a run_mpc run (figs. 3.12, 3.13)."""

    enabled: bool = True
    episodes: int = 4  # episodes whose plans fig. 3.12 draws over the latent map


@dataclass
class RunMPCRecipeConfig:
    """``conf/run_mpc.yaml``: the §3.4.6 closed loop on a trained world model and latent SVGP."""

    checkpoint: str = MISSING  # a train_world_model run folder (its world model, and its latent GP by default)
    latent_gp_run: str | None = None  # a train_latent_gp run on that world model instead
    seed: int = 0  # start/goal pairs and env episodes
    resume: bool = False  # continue after the last finished episode (hydra.run.dir=<run>)
    threads: int | None = 1  # torch intra-op threads (1: best on a shared 2-core machine)
    progress: bool = True
    modes: list[str] | None = None  # planner modes run on the same pairs, e.g. [fast, exact]; None: planner.mode
    env: Any = MISSING
    planner: MPCParams = field(default_factory=MPCParams)
    loop: ClosedLoopParams = field(default_factory=ClosedLoopParams)
    plots: MPCPlotsConfig = field(default_factory=MPCPlotsConfig)
    recorder: RecorderConfig = field(default_factory=RecorderConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)


@dataclass
class PipelineStagesConfig:
    """Per-stage overrides of ``recipes/cable_pipeline.py``, each a list of the stage recipe's own overrides
    (``conf/collect.yaml``, ``train_world_model.yaml``, ``train_latent_gp.yaml``, ``run_mpc.yaml``)."""

    collect: list[str] = field(default_factory=list)
    world_model: list[str] = field(default_factory=list)
    latent_gp: list[str] = field(default_factory=list)
    mpc: list[str] = field(default_factory=list)


@dataclass
class CablePipelineRecipeConfig:
    """``conf/cable_pipeline.yaml``: collect -> RSSM -> latent SVGP -> closed-loop MPC, stage by stage."""

    seed: int = 0  # every stage's seed
    resume: bool = False  # skip finished stages, resume the unfinished one from its checkpoints
    stages: PipelineStagesConfig = field(default_factory=PipelineStagesConfig)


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
        # ---- models ----
        cs.store(group="world_model", name="rssm_schema", node=RSSMConfig)
        cs.store(group="world_model", name="static_schema", node=StaticModelConfig)
        cs.store(group="latent_gp", name="svgp_schema", node=LatentGPConfig)
        cs.store(name="train_world_model_schema", node=TrainWorldModelRecipeConfig)
        cs.store(name="train_latent_gp_schema", node=TrainLatentGPRecipeConfig)
        register_search_configs(cs)  # search
        # ---- planning ----
        cs.store(group="planner", name="mpc_schema", node=MPCParams)
        cs.store(name="run_mpc_schema", node=RunMPCRecipeConfig)
        cs.store(name="cable_pipeline_schema", node=CablePipelineRecipeConfig)
        _register_page_learning(cs)  # page learning (issue 9)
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
    "MPCParams",
    "ClosedLoopParams",
    "MPCPlotsConfig",
    "RunMPCRecipeConfig",
    "CablePipelineRecipeConfig",
    "PipelineStagesConfig",
    "RandomSectorsConfig",
    "RecorderConfig",
    "ReplayRecipeConfig",
    "register_configs",
    "ConfigError",
    "validate_collect",
    "validate_recorder",
    "validate_seed",
    # ---- models ----
    "AugmentConfig",
    "EvalConfig",
    "LatentGPConfig",
    "ModelDataConfig",
    "ModelPlotsConfig",
    "RSSMConfig",
    "StaticModelConfig",
    "TrainLatentGPRecipeConfig",
    "TrainWorldModelRecipeConfig",
]


# ---- record ----
class ConfigError(ValueError):
    """A config value out of range or in disagreement with another, named by its key (one line)."""


def _need(ok: bool, key: str, expected: str, got: Any) -> None:
    if not ok:
        raise ConfigError(f"{key}: expected {expected}, got {got!r}")


def instantiate_env(env_cfg: Any, key: str = "env", **kwargs: Any) -> Any:
    """``hydra.utils.instantiate(env_cfg, **kwargs)``; a value the env's parameter classes refuse (their
    ``__post_init__``, run as Hydra builds the config) becomes a :class:`ConfigError` naming the config key
    (``env.world.episode_steps``) rather than the class field (``CableWorldParams.episode_steps``)."""
    import re

    from hydra.utils import instantiate

    try:
        return instantiate(env_cfg, _convert_="object", **kwargs)
    except Exception as err:
        cause = err
        while cause.__cause__ is not None and not isinstance(cause, (ValueError, TypeError)):
            cause = cause.__cause__
        if isinstance(cause, HardwareError) and not isinstance(cause, ValueError):  # e.g. no robot answers
            raise cause from None
        if not isinstance(cause, ValueError):
            raise
        message = str(cause)
        for cls, fld in re.findall(r"\b([A-Z]\w*Params)\.(\w+)", message):
            node = next((f"{key}.{k}" for k, v in env_cfg.items() if hasattr(v, "keys") and fld in v), key)
            message = message.replace(f"{cls}.{fld}", f"{node}.{fld}")
        raise ConfigError(message if message.startswith(key) else f"{key}: {message}") from err


def _port_free(host: str, port: int) -> bool:
    """Whether a TCP server could listen on ``host:port`` now (checked at start; bound and released at once)."""
    import socket

    try:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as sock:
            if os.name == "posix":  # as the live view's server binds: a port in TIME_WAIT is free to it
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((host, port))
            sock.listen()
    except OSError:
        return False
    return True


def validate_recorder(rc: Any, key_shapes: dict[str, tuple[int, ...]] | None = None, prefix: str = "recorder") -> None:
    """Check a :class:`RecorderConfig` at start; ``key_shapes`` (``"a/b"`` -> per-step shape) lets multirate axes
    be checked against the recorded keys' ranks."""
    _need(rc.kind in ("off", "mcap"), f"{prefix}.kind", "'off' or 'mcap'", rc.kind)
    if rc.kind == "off":
        return
    _need(int(rc.chunk_kib) >= 1, f"{prefix}.chunk_kib", "a chunk size >= 1 (KiB)", rc.chunk_kib)
    _need(rc.compression in ("zstd", "lz4", "none"), f"{prefix}.compression", "zstd, lz4 or none", rc.compression)
    _need(float(rc.flush_s) >= 0, f"{prefix}.flush_s", "seconds >= 0", rc.flush_s)
    _need(0 <= int(rc.live_port) <= 65535, f"{prefix}.live_port", "a TCP port in 0..65535", rc.live_port)
    if rc.get("live") and int(rc.live_port):
        _need(_port_free(str(rc.live_host), int(rc.live_port)), f"{prefix}.live_port",
              f"a port free on {rc.live_host} for the live view (another program serves on it; 0 picks a free one)",
              rc.live_port)
    for k, v in dict(rc.multirate or {}).items():
        where = f"{prefix}.multirate.{k}"
        _need(hasattr(v, "get") and "axis" in v and "rate_hz" in v and set(v) <= {"axis", "rate_hz", "align"}, where,
              "{axis: int, rate_hz: float[, align: end|start]}", v)
        _need(isinstance(v["axis"], int) and not isinstance(v["axis"], bool), f"{where}.axis", "an integer axis",
              v["axis"])
        rate = v["rate_hz"]
        _need(isinstance(rate, (int, float)) and not isinstance(rate, bool) and rate > 0 and math.isfinite(rate),
              f"{where}.rate_hz", "a rate > 0 (Hz)", rate)
        _need(v.get("align", "end") in ("end", "start"), f"{where}.align", "'end' or 'start'", v.get("align"))
        shape = (key_shapes or {}).get(str(k).strip("/"))
        if key_shapes is not None:
            _need(shape is not None, where, f"a recorded key (one of {sorted(key_shapes)})", k)
            _need(-len(shape) <= int(v["axis"]) < len(shape), f"{where}.axis",
                  f"an axis of the key's per-step shape {list(shape)} (-{len(shape)}..{len(shape) - 1})", v["axis"])


def validate_threads(value: Any, key: str = "threads") -> int | None:
    """``threads`` (torch's intra-op threads): null (torch's default) or an integer >= 1."""
    ok = value is None or (isinstance(value, int) and not isinstance(value, bool) and value >= 1)
    _need(ok, key, "null or a number of threads >= 1", value)
    return value


def validate_logger(kind: Any, key: str = "logger.kind") -> None:
    _need(kind in ("csv", "tensorboard"), key, "'csv' or 'tensorboard'", kind)


def validate_seed(cfg: Any, key: str = "seed") -> None:
    """The run's top-level ``seed``: an integer >= 0 (numpy's SeedSequence and torch take no negative seed)."""
    value = cfg.get(key) if hasattr(cfg, "get") else getattr(cfg, key)
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= 0
    _need(ok, key, "an integer seed >= 0", value)


def validate_collect(cfg: Any, episode_steps: int | None = None, action_shape: tuple[int, ...] | None = None,
                     key_shapes: dict[str, tuple[int, ...]] | None = None) -> None:
    """Check the collect recipe's config at start (before any run-folder content is made); the env's
    ``episode_steps``, ``action_shape`` and recorded ``key_shapes`` (from a probe env) check agreement."""
    c = cfg.collect
    validate_seed(cfg)
    _need(int(c.rollouts) >= 1, "collect.rollouts", "a number of episodes >= 1", c.rollouts)
    _need(int(c.num_envs) >= 1, "collect.num_envs", "a number of envs >= 1", c.num_envs)
    _need(int(c.slice_len) >= 1, "collect.slice_len", "a sequence length >= 1", c.slice_len)
    if episode_steps is not None:
        _need(int(c.slice_len) <= episode_steps, "collect.slice_len",
              f"at most env.world.episode_steps={episode_steps} (a slice never crosses an episode)", c.slice_len)
    target = str(cfg.policy.get("_target_", ""))
    if action_shape is not None and target.endswith("RandomSectorPolicy"):
        _need(tuple(action_shape) == (2,), "env", f"an env with a [2] velocity action for policy {target} "
              f"(the cable world: env=cable), not {cfg.env.get('_target_')} with action {list(action_shape)}",
              cfg.env.get("_target_"))
    validate_recorder(cfg.recorder, key_shapes)
# ---- page learning (issue 9: DMPs, tactile rewards, perceptual coupling, flip_nominal / flip_adapt) ----
from .primitives import CouplingParams, DMPParams  # noqa: E402
@dataclass
class NominalRewardWeightsConfig:
    """alpha, sigma, lambda of eq. 2.16 / 2.18 / 2.20 for one page size (positive magnitudes; lambda per mm)."""
    alpha: float = MISSING
    sigma: float = MISSING
    lam: float = MISSING
@dataclass
class NominalRewardConfig:
    """``conf/reward/nominal.yaml``: eq. 2.15–2.20's weights per page size (calibrated, see the YAML)."""
    phi_hz: float = 100.0  # §2.4.3: BioTac at 100 Hz
    small: NominalRewardWeightsConfig = field(default_factory=NominalRewardWeightsConfig)
    large: NominalRewardWeightsConfig = field(default_factory=NominalRewardWeightsConfig)
@dataclass
class FlipDemoConfig:
    """The one demonstration a learning run starts from (§2.5.2: one warping demonstration per page size)."""
    family: str = "warping"  # §2.4.4: learning starts from a warping demonstration
    seed: int = 0  # which demonstration (fixed across trials: one human demonstration per page size)
    params: DemoParams = field(default_factory=DemoParams)
@dataclass
class FlipLearningConfig:
    """The search schedule and budget (§2.5.2) and the evaluation of the first and last policy."""
    rollouts: int | None = None  # the search's rollout budget; None: the dissertation's for the experiment (YAML)
    batch: int = 10  # fig. 2.5: mean and variance per batch of 10 rollouts
    eval_rollouts: int = 15  # table 2.1, figs. 2.7-2.8: 15 rollouts of the first and the last policy
    exploration_rad: list[float] = field(default_factory=lambda: [0.01, 0.01, 0.01])
    workers: int = 1  # open-loop rollouts in parallel worker processes (1: in this process; flip_adapt: 1 only)
    progress: bool = True
@dataclass
class FlipNominalRecipeConfig:
    """``conf/flip_nominal.yaml``: §2.5.2, a nominal flip learned from a warping demonstration by policy search."""
    seed: int = 0
    resume: bool = False
    page: str = "large"  # "large" | "small"; one page size per run (-m page=small,large for both)
    sensor_seed: int = 0  # the BioTac units (the same pair of sensors in every run of a study)
    env: Any = MISSING
    search: Any = MISSING
    reward: NominalRewardConfig = field(default_factory=NominalRewardConfig)
    recorder: RecorderConfig = field(default_factory=RecorderConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    demo: FlipDemoConfig = field(default_factory=FlipDemoConfig)
    dmp: DMPParams = field(default_factory=DMPParams)
    learning: FlipLearningConfig = field(default_factory=FlipLearningConfig)
@dataclass
class FlipAdaptConfig:
    """The adaptation problem of §2.5.3 / §2.5.4 (its choices ``representation``, ``goal``, ``page`` are top-level
    keys of :class:`FlipAdaptRecipeConfig`, named as issue 9 names them)."""
    coupling: CouplingParams = field(default_factory=CouplingParams)
    coupling_exploration_rad: float = 0.03  # 1-sd coupling weight x 1-sd channel deviation -> ~this joint offset
    goal_std_m: float = 0.03  # initial sd of the goal y (m); the world's small/large goals lie ~60 mm apart
    study: bool = True  # fig. 2.9: reward distributions of six trajectories under both representations
    study_rollouts: int = 15  # §2.5.3: 15 rollouts of each of six trajectories
@dataclass
class FlipAdaptRecipeConfig:
    """``conf/flip_adapt.yaml``: §2.5.3–2.5.4, a large-page nominal adapted to small pages by perceptual coupling."""
    seed: int = 0
    resume: bool = False
    nominal: str = MISSING  # a flip_nominal run folder (its large-page nominal)
    reference: str | None = None  # optional: a flip_nominal run on the novel page (the "ideal" of figs. 2.13-2.14)
    representation: str = "pca"  # "apical" (4-D) | "pca" (3-D); §2.5.4 uses pca
    goal: str = "known"  # "known" (§2.5.3: the small-page demonstration's goal) | "learned" (§2.5.4: + goal y)
    page: str = "small"  # the novel context (§2.5.3-2.5.4: small pages)
    env: Any = MISSING
    search: Any = MISSING
    recorder: RecorderConfig = field(default_factory=RecorderConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    adapt: FlipAdaptConfig = field(default_factory=FlipAdaptConfig)
    learning: FlipLearningConfig = field(default_factory=FlipLearningConfig)
def _register_page_learning(cs: ConfigStore) -> None:
    cs.store(group="reward", name="nominal_reward_schema", node=NominalRewardConfig)
    cs.store(name="flip_nominal_schema", node=FlipNominalRecipeConfig)
    cs.store(name="flip_adapt_schema", node=FlipAdaptRecipeConfig)
__all__ += ["FlipAdaptConfig", "FlipAdaptRecipeConfig", "FlipDemoConfig", "FlipLearningConfig", "FlipNominalRecipeConfig",
            "NominalRewardConfig", "NominalRewardWeightsConfig"]
