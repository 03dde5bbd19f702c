"""The elastic-cable world of dissertation §3.4.1 as a TorchRL env, observed by a simulated GelSight.

Legend: d -> ``("state","cable_length")`` (m, grasp point to anchor point), alpha ->
``("state","cable_angle")`` (rad, counter-clockwise from +x), T -> ``("state","cable_tension")`` (N),
o_t -> ``"observation"`` (260-D marker field, mm), u_t -> ``"action"`` (planar gripper velocity, m/s).
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from ..sensors import GelSightModel, GelSightParams, coulomb_slip
from ._cable_task import cable_observation, cable_specs
from ._seeding import EpisodeSeeder
from ._mujoco import InstabilityMonitor, MjEnvCommon, OffscreenRenderer, keep_failed_state, load_model, name2id
from ._validation import check_action, coerce_params
from ._workspace import PolarWorkspace

log = logging.getLogger(__name__)


def default_cable_scene() -> Path:
    return Path(__file__).resolve().parent.parent / "assets" / "cable" / "scene.xml"


@dataclass
class CableWorldParams:
    """Physics, workspace and protocol of the cable world (units in the names)."""

    model_path: str = ""  # MJCF scene; empty: the packaged tactrl/assets/cable/scene.xml
    cable_stiffness_n_per_m: float = 40.0
    cable_rest_length_m: float = 0.55  # L0: slack for tendon length L <= L0
    cable_damping_ns_per_m: float = 0.5
    rig_mass_kg: float = 0.05
    timestep_s: float = 0.002
    control_hz: float = 5.0  # §3.4.2: data recorded at 5 Hz
    episode_steps: int = 450  # §3.4.2: 90 s rollouts
    interp_chunks: int = 20  # mocap updates per control step (smooth gripper motion)
    max_speed_m_per_s: float = 0.05
    d_min_m: float = 0.20
    d_max_m: float = 0.32
    alpha_min_deg: float = -60.0
    alpha_max_deg: float = 60.0
    start_length_m: float = 0.20  # §3.4.2: rollouts start with the cable minimally stretched
    start_angle_deg: float | None = None  # None: drawn uniformly in [alpha_min, alpha_max] at reset
    baseline_length_m: float = 0.15  # §3.4.2: baseline taken close to the anchor, cable not taut
    settle_s: float = 1.0
    move_s: float = 1.0
    render_width: int = 320
    render_height: int = 240
    camera: str = "top"

    def __post_init__(self) -> None:
        for name in ("cable_stiffness_n_per_m", "cable_rest_length_m", "rig_mass_kg", "timestep_s",
                     "control_hz", "max_speed_m_per_s", "d_min_m", "start_length_m", "baseline_length_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"CableWorldParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("episode_steps", "interp_chunks", "render_width", "render_height"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"CableWorldParams.{name} must be >= 1, got {getattr(self, name)!r}")
        for name in ("cable_damping_ns_per_m", "settle_s", "move_s"):
            if getattr(self, name) < 0:
                raise ValueError(f"CableWorldParams.{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.d_min_m < self.d_max_m:
            raise ValueError(f"CableWorldParams.d_max_m must exceed d_min_m ({self.d_min_m}), got {self.d_max_m}")
        if not -180 < self.alpha_min_deg < self.alpha_max_deg < 180:
            raise ValueError("CableWorldParams.alpha_min_deg < alpha_max_deg must lie in (-180, 180), got "
                             f"{self.alpha_min_deg}, {self.alpha_max_deg}")
        if not self.d_min_m <= self.start_length_m <= self.d_max_m:
            raise ValueError(f"CableWorldParams.start_length_m must lie in [d_min_m, d_max_m], got {self.start_length_m}")
        if self.start_angle_deg is not None and not self.alpha_min_deg <= self.start_angle_deg <= self.alpha_max_deg:
            raise ValueError(f"CableWorldParams.start_angle_deg must lie in [alpha_min_deg, alpha_max_deg], "
                             f"got {self.start_angle_deg}")
        steps = 1.0 / (self.control_hz * self.timestep_s)
        if abs(steps - round(steps)) > 1e-6 or round(steps) % int(self.interp_chunks):
            raise ValueError(
                f"CableWorldParams: 1/(control_hz*timestep_s) = {steps:g} physics steps per control step must be "
                f"an integer multiple of interp_chunks={self.interp_chunks}")

    @property
    def step_s(self) -> float:
        return 1.0 / self.control_hz

    @property
    def workspace(self) -> PolarWorkspace:
        return PolarWorkspace(self.d_min_m, self.d_max_m, math.radians(self.alpha_min_deg),
                              math.radians(self.alpha_max_deg))


@dataclass
class _GelState:
    shear_mm: np.ndarray = field(default_factory=lambda: np.zeros(2))
    twist_rad: float = 0.0
    centre_mm: np.ndarray = field(default_factory=lambda: np.zeros(2))


class CableEnv(MjEnvCommon, EnvBase):
    """Planar elastic-cable manipulation from GelSight touch (dissertation §3.4.1–3.4.2).

    One env step is ``1/control_hz`` s of physics (0.2 s by default). Keys (unbatched shapes):

    - ``"action"`` ``[2]``: gripper velocity (vx, vy), m/s, bounded by ``max_speed_m_per_s``.
    - ``"observation"`` ``[260]``, ``("tactile","markers")`` ``[130, 2]``: marker displacement from the
      baseline frame taken at reset (mm).
    - ``("state", k)`` ``[1]`` for k in cable_length (m), cable_angle (rad), cable_tension (N),
      gripper_xy ``[2]`` (m): privileged ground truth, never a learning input.
    - ``("safety","applied_action")`` ``[2]``: velocity actually executed after speed clipping and workspace
      projection; ``("safety","projected")``, ``("safety","clipped")``, ``("safety","slipped")``,
      ``("safety","unstable")`` ``[1]`` bool flags.
    - ``("time","sim")`` ``[1]`` float64: seconds since the episode started.
    - ``("meta","episode_seed")`` ``[1]`` int64: the seed of this episode; pass it back as
      ``("meta","reset_seed")`` to ``reset`` to replay the episode.

    Args:
        world: :class:`CableWorldParams` (or a mapping of its fields).
        gelsight: :class:`~tactrl.sensors.GelSightParams` (or a mapping).
        seed: seeds start angles and sensor noise, episode by episode (see ``tactrl.envs._seeding``).
        first_episode: index of the first episode after seeding (a resumed collection skips ahead).
        from_pixels: add ``"pixels"`` ``[H, W, 3]`` uint8 frames (needs an OpenGL backend).
    """

    batch_locked = True

    def __init__(
        self,
        world: CableWorldParams | dict[str, Any] | None = None,
        gelsight: GelSightParams | dict[str, Any] | None = None,
        seed: int | None = None,
        first_episode: int = 0,
        from_pixels: bool = False,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size([]))
        self.world = coerce_params(world, CableWorldParams, "world")
        self.gel_params = coerce_params(gelsight, GelSightParams, "gelsight")
        self.workspace = self.world.workspace
        self.from_pixels = bool(from_pixels)
        self.model_path = Path(self.world.model_path) if self.world.model_path else default_cable_scene()
        self._model = load_model(self.model_path)
        self._configure_model()
        self._data = mujoco.MjData(self._model)
        self._monitor = InstabilityMonitor(self._data)
        self._renderer = OffscreenRenderer(self._model, self.world.render_width, self.world.render_height,
                                           self.world.camera)
        self.sensor = GelSightModel(self.gel_params)
        self._seeder = EpisodeSeeder(first_episode)
        self._episode_seed = 0
        self._rng = np.random.default_rng(0)
        self._grasp = np.zeros(2)
        self._indentation = 0.0
        self._baseline = np.zeros((self.sensor.num_markers, 2))
        self._t0 = 0.0
        self._steps = 0
        self._last_markers = np.zeros((self.sensor.num_markers, 2))
        self._make_specs()
        if seed is not None:
            self.set_seed(seed)

    # ------------------------------------------------------------------ model
    def _configure_model(self) -> None:
        m, w, g = self._model, self.world, self.gel_params
        m.opt.timestep = w.timestep_s
        keep_failed_state(m)
        self._mocap = int(m.body_mocapid[name2id(m, mujoco.mjtObj.mjOBJ_BODY, "gripper")])
        rig = name2id(m, mujoco.mjtObj.mjOBJ_BODY, "rig")
        scale = w.rig_mass_kg / m.body_mass[rig]
        m.body_mass[rig] *= scale
        m.body_inertia[rig] *= scale
        self._tendon = name2id(m, mujoco.mjtObj.mjOBJ_TENDON, "cable")
        m.tendon_stiffness[self._tendon] = w.cable_stiffness_n_per_m
        m.tendon_lengthspring[self._tendon] = [0.0, w.cable_rest_length_m]
        m.tendon_damping[self._tendon] = w.cable_damping_ns_per_m
        joints = [name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ("gel_x", "gel_y", "gel_twist")]
        self._qadr = np.array([m.jnt_qposadr[j] for j in joints])
        self._dadr = np.array([m.jnt_dofadr[j] for j in joints])
        m.jnt_stiffness[joints[0]] = m.jnt_stiffness[joints[1]] = g.shear_stiffness_n_per_m
        m.jnt_stiffness[joints[2]] = g.twist_stiffness_nm_per_rad
        m.dof_damping[self._dadr[:2]] = g.shear_damping_ns_per_m
        m.dof_damping[self._dadr[2]] = g.twist_damping_nms_per_rad
        self._rig_site = name2id(m, mujoco.mjtObj.mjOBJ_SITE, "rig_cable")
        # grasp point = where the rig's cable attachment sits with an undeflected gel
        self._grasp_offset = np.array(m.site_pos[self._rig_site][:2], dtype=np.float64)
        self._spring0 = m.qpos_spring.copy()

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        pixels = (self.world.render_height, self.world.render_width) if self.from_pixels else None
        specs = cable_specs(self.sensor.num_markers, self.world.max_speed_m_per_s, pixels_hw=pixels)
        self.observation_spec = specs["observation"]
        self.action_spec = specs["action"]
        self.reward_spec = specs["reward"]
        self.full_done_spec = specs["done"]

    # ------------------------------------------------------------------ physics helpers
    def _set_grasp(self, xy: np.ndarray) -> None:
        self._data.mocap_pos[self._mocap, :2] = xy - self._grasp_offset

    def _advance(self, path: np.ndarray | None, seconds: float) -> None:
        """Step physics for ``seconds``; with ``path`` ``[n, 2]`` move the grasp point along it meanwhile."""
        n_steps = round(seconds / self.world.timestep_s)
        if path is None:
            if n_steps:
                mujoco.mj_step(self._model, self._data, nstep=n_steps)
            return
        per = max(n_steps // len(path), 1)
        for xy in path:
            self._set_grasp(xy)
            mujoco.mj_step(self._model, self._data, nstep=per)

    def _apply_slip(self) -> bool:
        """Coulomb slip of the rig in the gel: move the spring reference so |k delta| <= mu N."""
        m, d = self._model, self._data
        qx, qy = self._qadr[:2]
        total = d.qpos[[qx, qy]]
        ref = m.qpos_spring[[qx, qy]]
        elastic, slip = coulomb_slip(total - ref, self.gel_params.shear_stiffness_n_per_m,
                                     self.gel_params.grip_force_n, self.gel_params.friction_coefficient)
        if not np.any(slip):
            return False
        m.qpos_spring[[qx, qy]] = ref + slip
        return True

    def _gel_state(self) -> _GelState:
        m, d = self._model, self._data
        qx, qy, qt = self._qadr
        ref = m.qpos_spring[[qx, qy]]
        shear = (d.qpos[[qx, qy]] - ref) * 1e3
        return _GelState(shear_mm=shear, twist_rad=float(d.qpos[qt]), centre_mm=ref * 1e3)

    def _read_markers(self) -> np.ndarray:
        gel = self._gel_state()
        return self.sensor.observe(gel.shear_mm[None], np.array([gel.twist_rad]), np.array([self._indentation]),
                                   gel.centre_mm[None], self._data.time)[0]

    def _relax_indentation(self, seconds: float) -> None:
        z_eq = self.gel_params.indentation_mm
        self._indentation = z_eq + (self._indentation - z_eq) * math.exp(-seconds / self.gel_params.normal_time_constant_s)

    def place_grasp(self, d_m: float, alpha_rad: float, seconds: float = 2.0) -> None:
        """Reposition the grasp point to ``(d, alpha)`` along a polar path, then hold until ``seconds`` pass.

        Kinematic repositioning outside the control loop, for calibration and tests; it ignores the
        workspace (so slack poses can be reached) and is not a control command.
        """
        w = self.world
        target = PolarWorkspace.to_xy(float(d_m), float(alpha_rad))
        n = max(int(round(0.5 * seconds * w.control_hz * w.interp_chunks)), 1)
        self._advance(self.workspace.path(self._grasp, target, n), seconds / 2)
        self._advance(None, seconds / 2)
        self._grasp = target

    def tactile_frame(self) -> np.ndarray:
        """A fresh marker frame relative to the episode's baseline ``[M, 2]`` (mm), as a step would report."""
        return self._read_markers() - self._baseline

    def gel_force_n(self) -> np.ndarray:
        """Tangential force the gel exerts on the rig ``[2]`` (N): ``-k_gel * elastic deflection``."""
        return -self.gel_params.shear_stiffness_n_per_m * self._gel_state().shear_mm * 1e-3

    def cable_state(self) -> tuple[float, float, float]:
        """Ground truth ``(d [m], alpha [rad], tension [N])`` from the rig's cable attachment."""
        d = self._data
        xy = d.site_xpos[self._rig_site][:2]
        length = float(d.ten_length[self._tendon])
        stretch = length - self.world.cable_rest_length_m
        tension = 0.0
        if stretch > 0:
            tension = self.world.cable_stiffness_n_per_m * stretch + self.world.cable_damping_ns_per_m * float(
                d.ten_velocity[self._tendon])
        return float(math.hypot(xy[0], xy[1])), float(math.atan2(xy[1], xy[0])), max(tension, 0.0)

    # ------------------------------------------------------------------ EnvBase
    def _set_seed(self, seed: int | None) -> None:
        self._seeder.set_base(seed)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        m, d, w = self._model, self._data, self.world
        self._episode_seed = self._seeder.next(tensordict)
        self._rng = np.random.default_rng(self._episode_seed)
        self.sensor.seed(int(self._rng.integers(2**63 - 1)))
        mujoco.mj_resetData(m, d)
        m.qpos_spring[:] = self._spring0
        ws = self.workspace
        alpha0 = (math.radians(w.start_angle_deg) if w.start_angle_deg is not None
                  else float(self._rng.uniform(ws.alpha_min, ws.alpha_max)))
        base_xy = ws.to_xy(w.baseline_length_m, alpha0)
        self._set_grasp(base_xy)
        mujoco.mj_forward(m, d)
        self.sensor.reset(1)
        # grip closes on the rig and the gel settles; baseline frames are then averaged (§3.4.2)
        self._indentation = 0.0
        self._advance(None, w.settle_s)
        self._relax_indentation(w.settle_s)
        frames = []
        for _ in range(int(self.gel_params.baseline_frames)):
            self._advance(None, w.step_s)
            self._relax_indentation(w.step_s)
            frames.append(self._read_markers())
        self._baseline = np.mean(frames, axis=0)
        # move to the start pose (cable minimally stretched) and let it settle
        start_xy = ws.to_xy(w.start_length_m, alpha0)
        n_move = max(int(round(w.move_s * w.control_hz * w.interp_chunks)), 1)
        self._advance(ws.path(base_xy, start_xy, n_move), w.move_s)
        self._advance(None, w.settle_s / 2)
        self._relax_indentation(w.move_s + w.settle_s / 2)
        self._grasp = start_xy
        self._monitor.reset()
        reason = self._monitor.check()
        if reason is not None:
            raise RuntimeError(f"CableEnv: physics unstable during reset ({reason}); check {self.model_path}")
        self._t0 = d.time
        self._steps = 0
        false = np.zeros(1, dtype=bool)
        return self._observation(np.zeros(2), false, false, false, false, reset=True)

    def _observation(self, applied: np.ndarray, projected, clipped, slipped, unstable, reset=False) -> TensorDict:
        if unstable[0]:
            markers = self._last_markers  # never hand out garbage: repeat the last valid frame
        else:
            markers = self.tactile_frame()
            self._last_markers = markers
        length, angle, tension = self.cable_state() if not unstable[0] else (math.nan,) * 3
        out = cable_observation(
            markers, applied, {"projected": projected, "clipped": clipped, "slipped": slipped, "unstable": unstable},
            self._data.time - self._t0, self._episode_seed,
            {"cable_length": length, "cable_angle": angle, "cable_tension": tension, "gripper_xy": self._grasp},
            reset=reset, truncated=bool(unstable[0]) or self._steps >= int(self.world.episode_steps),
            pixels=self.render() if self.from_pixels else None)
        return TensorDict(out, batch_size=[], device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = check_action(tensordict.get("action", None), (2,), "action")
        w, ws = self.world, self.workspace
        speed = float(np.hypot(action[0], action[1]))
        clipped = speed > w.max_speed_m_per_s
        if clipped:
            action = action * (w.max_speed_m_per_s / speed)
        target, projected = ws.project(self._grasp + action * w.step_s)
        path = ws.path(self._grasp, target, int(w.interp_chunks))
        self._advance(path, w.step_s)
        applied = (target - self._grasp) / w.step_s
        self._grasp = target
        self._steps += 1
        reason = self._monitor.check()
        slipped = False
        if reason is None:
            slipped = self._apply_slip()
            self._relax_indentation(w.step_s)
        else:
            log.warning("CableEnv: truncating episode at step %d: MuJoCo instability (%s)", self._steps, reason)
        flag = lambda b: np.array([bool(b)])  # noqa: E731
        return self._observation(applied, flag(projected), flag(clipped), flag(slipped), flag(reason is not None))

    def params_dict(self) -> dict[str, Any]:
        """World and sensor parameters, for recordings and summaries."""
        return {"world": asdict(self.world), "gelsight": asdict(self.gel_params)}
