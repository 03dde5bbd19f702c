"""The elastic-cable world of dissertation §3.4.1 as a TorchRL env, observed by a simulated GelSight.

Legend: d -> ``("state","cable_length")`` (m, grasp point to anchor point), alpha ->
``("state","cable_angle")`` (rad, counter-clockwise from +x), T -> ``("state","cable_tension")`` (N),
o_t -> ``"observation"`` (260-D marker field, mm), u_t -> ``"action"`` (planar gripper velocity, m/s).

What makes it as hard as the real rig (§3.4.6, §3.5; the assets README has the table):

- the command is not what the arm executes (tactrl.envs._motion: per-episode gain, heading and drift
  errors, a low-frequency tracking error and the tendon-driven arm's ringing when the command changes);
  the executed velocity is ``("safety","applied_action")``, always inside the speed bound and workspace;
- the gel is a standard linear solid (tactrl.sensors.gelsight): the rig's gel joints carry the
  instantaneous stiffness k_0 = (1 + r_1) k_inf with a spring reference that follows the Maxwell arm,
  q_spring = c_slip + r_1 / (1 + r_1) x_v, dx_v/dt = (q - c_slip - x_v) / tau, so the gel force is
  F = k_inf x + k_1 (x - x_v) and the field lags and creeps;
- the cable's pull F loads the pad: it tilts the rig in the grasp (the line of pull lies h below the
  grip's mid-plane, taken by the two pads as a pressure couple, P = h F / 2 on the sensing pad) and
  wedges it between the fingers, N = N0 + kappa_w |F|; the Hertz patch follows (radius, indentation,
  stiffness, friction limit mu N, centre of pressure and elongation; see the sensor's legend).

Legend (cont.): h -> ``rig_pull_height_mm``, kappa_w -> ``rig_wedge_load_ratio``, x_v -> ``_gel.viscous``,
c_slip -> ``_gel.ref[:2]`` (``_gel.ref[2]``: the twist's rest angle).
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
from ._cable_task import cable_frame, cable_specs
from ._task import observation_leaves, step_output
from ._seeding import EpisodeSeeder
from ._motion import ArmTracking, ArmTrackingParams
from .._mjcf import mjcf_attachments
from ._mujoco import InstabilityMonitor, MjEnvCommon, OffscreenRenderer, keep_failed_state, load_model, name2id
from ._validation import check_action, coerce_params
from ._workspace import PolarWorkspace

log = logging.getLogger(__name__)


def default_cable_scene() -> Path:
    return Path(__file__).resolve().parent.parent / "assets" / "cable" / "scene.xml"


# Keys the cable world gained with its realism model (executed motion, viscoelastic gel, load-dependent
# patch), each with the value that switches it off. A recording whose embedded config lacks such a key was
# made before the key existed, in a world that behaved as this value does: the old world is today's with
# these values (its recordings re-run to deviation 0: tests/data/test_replay_old_world.py).
PRE_REALISM_VALUES: dict[str, dict[str, Any]] = {
    "world": {"motion_gain_std_frac": 0.0, "motion_heading_std_deg": 0.0, "motion_drift_std_frac": 0.0,
              "motion_tracking_std_frac": 0.0, "motion_shake_frequency_hz": 0.0, "rig_pull_height_mm": 0.0,
              "rig_wedge_load_ratio": 0.0},
    "gelsight": {"load_dependent_patch": False, "elongation_per_shift": 0.0, "relaxation_ratio": 0.0},
}


def complete_recorded_cable_config(env_cfg: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """A recorded CableEnv config with the keys it predates set to :data:`PRE_REALISM_VALUES`.

    Returns ``(config, filled)``: a copy of ``env_cfg`` and the dotted names of the keys it was missing
    (``[]`` for a recording of today's world). Keys the recording has are never changed.
    """
    out = dict(env_cfg)
    filled = []
    for group, values in PRE_REALISM_VALUES.items():
        recorded = out.get(group)
        if recorded is not None and not isinstance(recorded, dict):
            continue  # a params object or a path: nothing to complete
        section = dict(recorded or {})
        for key, value in values.items():
            if key not in section:
                section[key] = value
                filled.append(f"{group}.{key}")
        out[group] = section
    return out, filled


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
    # Executed motion (tactrl.envs._motion). §3.4.6/§3.5 report noise in the robot's movements and shaking
    # of the tendon-driven arm when its low-level controller engages, with no figures; these are chosen so
    # that over one 2 s, 6 cm segment of the §3.4.2 protocol the executed path departs from the command by
    # ~5-8 mm (gain 3 mm, heading 3 mm, drift 3 mm, tracking ~4.5 mm, 1 sigma) and a start or turn rings
    # with ~1.6 mm amplitude per 3 cm/s of change for ~2 frames. All zero (and shake 0 Hz): exact execution.
    motion_gain_std_frac: float = 0.05  # per-episode per-axis gain error (WAM Cartesian calibration)
    motion_heading_std_deg: float = 3.0  # per-episode heading error of the executed velocity
    motion_drift_std_frac: float = 0.05  # per-episode drift while moving, fraction of the commanded speed
    motion_tracking_std_frac: float = 0.10  # low-frequency tracking error (OU), fraction of the speed
    motion_tracking_time_s: float = 1.0  # its correlation time: slower than a step, within a segment
    motion_shake_frequency_hz: float = 3.0  # tracking-loop ringing (tendon compliance); aliased at 5 Hz
    motion_shake_damping_ratio: float = 0.15  # decays to 1/e in 1 / (zeta 2 pi f) = 0.35 s
    # How the cable's pull loads the sensing pad (module legend). The rig hangs below the fingers: its
    # line of pull 12 mm below the grip's mid-plane shifts the pad's pressure centre by 0.4 mm per N of
    # pull at the grip force (e = h F / 2N), and the tilted rig wedges between the fingers, adding
    # 1 N of squeeze per N of pull (+40 % normal load at the 6 N top of the workspace). Chosen, not
    # measured (the dissertation describes the rig only as "easily grasped"); 0 turns either off.
    rig_pull_height_mm: float = 12.0
    rig_wedge_load_ratio: float = 1.0

    def __post_init__(self) -> None:
        for name in ("cable_stiffness_n_per_m", "cable_rest_length_m", "rig_mass_kg", "timestep_s",
                     "control_hz", "max_speed_m_per_s", "d_min_m", "start_length_m", "baseline_length_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"CableWorldParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("episode_steps", "interp_chunks", "render_width", "render_height"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"CableWorldParams.{name} must be >= 1, got {getattr(self, name)!r}")
        for name in ("cable_damping_ns_per_m", "settle_s", "move_s", "motion_gain_std_frac",
                     "motion_heading_std_deg", "motion_drift_std_frac", "motion_tracking_std_frac",
                     "motion_shake_frequency_hz", "rig_pull_height_mm", "rig_wedge_load_ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"CableWorldParams.{name} must be >= 0 and finite, got {value!r}")
        if not (math.isfinite(self.motion_tracking_time_s) and self.motion_tracking_time_s > 0):
            raise ValueError(f"CableWorldParams.motion_tracking_time_s must be > 0, got {self.motion_tracking_time_s!r}")
        if not 0 < self.motion_shake_damping_ratio < 1:
            raise ValueError("CableWorldParams.motion_shake_damping_ratio must lie in (0, 1) (an under-damped "
                             f"tracking loop), got {self.motion_shake_damping_ratio!r}")
        chunk_s = 1.0 / (self.control_hz * self.interp_chunks)
        if self.motion_shake_frequency_hz > 0.25 / chunk_s:
            raise ValueError(f"CableWorldParams.motion_shake_frequency_hz must be <= {0.25 / chunk_s:g} Hz (a quarter "
                             f"of the {1 / chunk_s:g} Hz mocap update rate), got {self.motion_shake_frequency_hz!r}")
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
    def arm_tracking(self) -> ArmTrackingParams:
        return ArmTrackingParams(
            gain_std_frac=self.motion_gain_std_frac, heading_std_deg=self.motion_heading_std_deg,
            drift_std_frac=self.motion_drift_std_frac, tracking_error_std_frac=self.motion_tracking_std_frac,
            tracking_error_time_s=self.motion_tracking_time_s, shake_frequency_hz=self.motion_shake_frequency_hz,
            shake_damping_ratio=self.motion_shake_damping_ratio)

    @property
    def workspace(self) -> PolarWorkspace:
        return PolarWorkspace(self.d_min_m, self.d_max_m, math.radians(self.alpha_min_deg),
                              math.radians(self.alpha_max_deg))


@dataclass
class _GelState:
    shear_mm: np.ndarray = field(default_factory=lambda: np.zeros(2))  # x = q - c_slip, the gel's deflection
    twist_rad: float = 0.0
    centre_mm: np.ndarray = field(default_factory=lambda: np.zeros(2))  # c_slip: where the rig sits on the gel
    force_n: np.ndarray = field(default_factory=lambda: np.zeros(2))  # F: the gel's force on the rig


@dataclass(slots=True)
class _GelDynamics:
    """The gel's evolving state, held outside the env (an nn.Module, whose attribute writes are slow)."""

    ref: np.ndarray = field(default_factory=lambda: np.zeros(3))  # (c_slip x, c_slip y, twist rest) (m, rad)
    viscous: np.ndarray = field(default_factory=lambda: np.zeros(3))  # x_v of the Maxwell arms (m, rad)
    load_fast: np.ndarray = field(default_factory=lambda: np.zeros(3))  # pad load (N, P_x, P_y): Kelvin-Voigt part
    load_slow: np.ndarray = field(default_factory=lambda: np.zeros(3))  # ... and the creeping part
    chunks: int = 0  # mocap updates since reset (the Maxwell arms update every few)
    contact_scale: float = 1.0  # a / a0 the joint stiffnesses are set for
    k0_shear: float = 0.0  # instantaneous tangential stiffness now (N/m)


class CableEnv(MjEnvCommon, EnvBase):
    """Planar elastic-cable manipulation from GelSight touch (dissertation §3.4.1–3.4.2).

    One env step is ``1/control_hz`` s of physics (0.2 s by default). Keys (unbatched shapes):

    - ``"action"`` ``[2]``: gripper velocity (vx, vy), m/s, bounded by ``max_speed_m_per_s``.
    - ``"observation"`` ``[260]``, ``("tactile","markers")`` ``[130, 2]``: marker displacement from the
      baseline frame taken at reset (mm).
    - ``("state", k)`` ``[1]`` for k in cable_length (m), cable_angle (rad), cable_tension (N),
      gripper_xy ``[2]`` (m): privileged ground truth, never a learning input.
    - ``("safety","applied_action")`` ``[2]``: the velocity the gripper actually executed over the step (m/s):
      the command after speed clipping, the arm's tracking errors and ringing, and workspace projection
      (every 1/interp_chunks of a step: the executed motion never leaves the workspace or the speed bound);
      ``("safety","projected")`` (the workspace bound acted), ``("safety","clipped")`` (the speed bound cut
      the command or the executed motion), ``("safety","slipped")``, ``("safety","unstable")`` ``[1]`` bools.
    - ``("time","sim")`` ``[1]`` float64: seconds since the episode started.
    - ``("meta","episode_seed")`` ``[1]`` int64: the seed of this episode; pass it back as
      ``("meta","reset_seed")`` to ``reset`` to replay the episode.

    Args:
        world: :class:`CableWorldParams` (or a mapping of its fields).
        gelsight: :class:`~tactrl.sensors.GelSightParams` (or a mapping).
        seed: seeds start angles, sensor noise and executed-motion errors, episode by episode (see
            ``tactrl.envs._seeding``).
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
        self._gel = _GelDynamics()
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
        w = self.world
        self._arm = ArmTracking(w.arm_tracking, w.step_s / int(w.interp_chunks), int(w.interp_chunks))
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
        self._joints = joints
        self._base_stiffness = np.array([g.shear_stiffness_n_per_m, g.shear_stiffness_n_per_m,
                                         g.twist_stiffness_nm_per_rad]) * (1.0 + g.relaxation_ratio)
        self._reset_contact()
        m.dof_damping[self._dadr[:2]] = g.shear_damping_ns_per_m
        m.dof_damping[self._dadr[2]] = g.twist_damping_nms_per_rad
        self._rig_site = name2id(m, mujoco.mjtObj.mjOBJ_SITE, "rig_cable")
        # grasp point = where the rig's cable attachment sits with an undeflected gel
        self._grasp_offset = np.array(m.site_pos[self._rig_site][:2], dtype=np.float64)
        self._spring0 = m.qpos_spring.copy()
        self._spring0_twist = float(self._spring0[self._qadr[2]])
        # standard linear solid: the spring reference follows the Maxwell arm every few mocap updates
        # (every <= tau / 10: an exact exponential update per interval, the deflection held over it)
        chunk_s = w.step_s / int(w.interp_chunks)
        self._relax_every = max(1, int(g.relaxation_time_s / (10.0 * chunk_s) + 1e-9))
        self._viscous_gain = -math.expm1(-self._relax_every * chunk_s / g.relaxation_time_s)  # 1 - exp(-dt / tau)
        self._viscous_share = g.relaxation_ratio / (1.0 + g.relaxation_ratio)  # k_1 / k_0
        q0 = int(self._qadr[0])
        contiguous = list(self._qadr) == [q0, q0 + 1, q0 + 2]
        self._gel_slice = slice(q0, q0 + 3) if contiguous else None
        self._shear_index = slice(q0, q0 + 2) if contiguous else self._qadr[:2]

    def _reset_contact(self) -> None:
        """Joint stiffnesses of the unloaded patch (radius a0): k_0 = (1 + r_1) k_inf for shear and twist."""
        self._model.jnt_stiffness[self._joints] = self._base_stiffness
        self._gel.contact_scale = 1.0
        self._gel.k0_shear = float(self._base_stiffness[0])

    def _set_contact_scale(self, scale: float) -> None:
        """Rescale the joint stiffnesses to a patch of radius ``scale * a0``: shear ~ a (Mindlin), twist ~ a^3 (Lubkin).

        Relative to the present values, so a stiffness set on the model from outside keeps its ratio.
        """
        m, joints = self._model, self._joints
        gel = self._gel
        ratio = float(scale) / gel.contact_scale
        m.jnt_stiffness[joints[:2]] *= ratio
        m.jnt_stiffness[joints[2]] *= ratio**3
        gel.contact_scale = float(scale)
        gel.k0_shear = float(m.jnt_stiffness[joints[0]])

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        pixels = (self.world.render_height, self.world.render_width) if self.from_pixels else None
        specs = cable_specs(self.sensor.num_markers, self.world.max_speed_m_per_s, pixels_hw=pixels)
        self.observation_spec = specs["observation"]
        self.action_spec = specs["action"]
        self.reward_spec = specs["reward"]
        self.full_done_spec = specs["done"]
        self._leaves = observation_leaves(self.observation_spec)

    # ------------------------------------------------------------------ physics helpers
    def _set_grasp(self, xy: np.ndarray) -> None:
        self._data.mocap_pos[self._mocap, :2] = xy - self._grasp_offset

    def _advance(self, path: np.ndarray | None, seconds: float) -> None:
        """Step physics for ``seconds``; with ``path`` ``[n, 2]`` move the grasp point along it meanwhile.

        The gel's contact stiffness is set for the load at the start; its Maxwell arms are updated
        after every mocap update (``interp_chunks`` per control step).
        """
        w = self.world
        start_load = self._pad_load()
        n_steps = round(seconds / w.timestep_s)
        per_chunk = round(w.step_s / w.timestep_s) // int(w.interp_chunks)
        self._update_contact()
        m, d, every, gel = self._model, self._data, self._relax_every, self._gel
        if path is None:
            chunks, rest = divmod(n_steps, per_chunk)
            for _ in range(chunks):
                mujoco.mj_step(m, d, nstep=per_chunk)
                gel.chunks += 1
                if gel.chunks % every == 0:
                    self._relax_gel()
            if rest:
                mujoco.mj_step(m, d, nstep=rest)
        else:
            per = max(n_steps // len(path), 1)
            for xy in path:
                self._set_grasp(xy)
                mujoco.mj_step(m, d, nstep=per)
                gel.chunks += 1
                if gel.chunks % every == 0:
                    self._relax_gel()
        self._creep_load(start_load, self._pad_load(), seconds)

    def _relax_gel(self) -> None:
        """One update of the standard linear solid: x_v += (x - x_v)(1 - exp(-dt/tau)); move the spring reference."""
        if self._viscous_share == 0.0:
            return
        sl = self._gel_slice if self._gel_slice is not None else self._qadr
        gel = self._gel
        v = gel.viscous
        v += (self._data.qpos[sl] - gel.ref - v) * self._viscous_gain
        self._model.qpos_spring[sl] = gel.ref + self._viscous_share * v

    def _update_contact(self) -> None:
        """Contact stiffness for the patch the gel has now (radius from the crept normal load)."""
        if not self.gel_params.load_dependent_patch:
            return
        scale = float(self.gel_params.load_scale(self._felt_load()[0]))
        if scale != self._gel.contact_scale:
            self._set_contact_scale(scale)

    def _pad_load(self) -> np.ndarray:
        """The sensing pad's load now ``[3]``: N = N0 + kappa_w |F| (N) and the pressure moment P = h (-F) / 2 (N mm)."""
        force = self._gel_force()
        moment = -0.5 * self.world.rig_pull_height_mm * force
        return np.array([self._normal_force(force), moment[0], moment[1]])

    def _felt_load(self) -> np.ndarray:
        """The load the gel's deformation follows ``[3]``: r * Kelvin-Voigt part + (1 - r) * creeping part."""
        r = self.gel_params.instant_fraction
        return r * self._gel.load_fast + (1.0 - r) * self._gel.load_slow

    def _settle_load(self) -> None:
        """The gel fully relaxed under the present load (the rig stays gripped between rollouts)."""
        self._gel.load_fast = self._pad_load()
        self._gel.load_slow = self._gel.load_fast.copy()

    def _creep_load(self, start: np.ndarray, end: np.ndarray, seconds: float) -> None:
        """Advance both parts over ``seconds`` with the load ramping from ``start`` to ``end`` (exact for a ramp)."""
        if seconds <= 0:
            return
        g = self.gel_params
        ramp = end - start
        decay = math.exp(-seconds / g.normal_time_constant_s)
        gel = self._gel
        gel.load_fast = end + (gel.load_fast - start) * decay - ramp * ((1.0 - decay) * g.normal_time_constant_s / seconds)
        decay = math.exp(-seconds / g.creep_time_s)
        gel.load_slow = end + (gel.load_slow - start) * decay - ramp * ((1.0 - decay) * g.creep_time_s / seconds)

    def _gel_force(self) -> np.ndarray:
        """F = -k_0 (q - q_spring) = -(k_inf x + k_1 (x - x_v)): the gel's tangential force on the rig ``[2]`` (N)."""
        sl = self._shear_index
        return -self._gel.k0_shear * (self._data.qpos[sl] - self._model.qpos_spring[sl])

    def _normal_force(self, force: np.ndarray) -> float:
        """N = N0 + kappa_w |F| on the sensing pad (N)."""
        return self.gel_params.grip_force_n + self.world.rig_wedge_load_ratio * math.hypot(force[0], force[1])

    def _apply_slip(self) -> bool:
        """Coulomb slip of the rig on the gel: move the contact (and the spring reference) so |F| <= mu N."""
        m, d = self._model, self._data
        qx, qy = self._qadr[:2]
        total = d.qpos[[qx, qy]]
        ref = m.qpos_spring[[qx, qy]]
        # the limit L = mu N with N = N0 + kappa_w L: L = mu N0 / (1 - mu kappa_w); the rig self-locks if mu kappa_w >= 1
        mu, wedge = self.gel_params.friction_coefficient, self.world.rig_wedge_load_ratio
        if mu * wedge >= 1.0:
            return False
        normal = self.gel_params.grip_force_n / (1.0 - mu * wedge)
        # slipping by s lowers the deflection x (not the gel's internal x_v): F drops by k_0 s
        elastic, slip = coulomb_slip(total - ref, self._gel.k0_shear, normal, mu)
        if not np.any(slip):
            return False
        m.qpos_spring[[qx, qy]] = ref + slip
        self._gel.ref[:2] += slip
        return True

    def _gel_state(self) -> _GelState:
        d = self._data
        ref = self._gel.ref[:2]
        shear = (d.qpos[self._shear_index] - ref) * 1e3
        return _GelState(shear_mm=shear, twist_rad=float(d.qpos[self._qadr[2]]) - self._spring0_twist,
                         centre_mm=ref * 1e3, force_n=self._gel_force())

    def _read_markers(self) -> np.ndarray:
        gel = self._gel_state()
        # the patch and the indentation follow the load as the viscoelastic gel feels it (it creeps)
        felt = self._felt_load()
        patch = self.sensor.contact_patch(felt[:1], felt[None, 1:], gel.centre_mm[None])
        depth = self.gel_params.indentation_at(felt[:1])
        return self.sensor.observe(gel.shear_mm[None], np.array([gel.twist_rad]), depth, None, self._data.time,
                                   patch=patch)[0]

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
        """Tangential force the gel exerts on the rig ``[2]`` (N): ``-(k_inf x + k_1 (x - x_v))``, ``-k_inf x`` at rest."""
        return self._gel_force()

    def normal_force_n(self) -> float:
        """Normal load on the sensing pad (N): the grip force plus the rig's wedging under the pull."""
        return self._normal_force(self._gel_force())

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
        self._gel = _GelDynamics(ref=self._spring0[self._qadr].copy())
        self._reset_contact()
        ws = self.workspace
        alpha0 = (math.radians(w.start_angle_deg) if w.start_angle_deg is not None
                  else float(self._rng.uniform(ws.alpha_min, ws.alpha_max)))
        base_xy = ws.to_xy(w.baseline_length_m, alpha0)
        self._set_grasp(base_xy)
        mujoco.mj_forward(m, d)
        self._arm.reset(np.random.default_rng(int(self._rng.integers(2**63 - 1))))
        self.sensor.reset(1)
        # the rig stays gripped between rollouts: the gel is relaxed under the grip load at the slack
        # baseline pose; baseline frames are then averaged (§3.4.2)
        self._settle_load()
        self._advance(None, w.settle_s)
        frames = []
        for _ in range(int(self.gel_params.baseline_frames)):
            self._advance(None, w.step_s)
            frames.append(self._read_markers())
        self._baseline = np.mean(frames, axis=0)
        # move to the start pose (cable minimally stretched) and let it settle
        start_xy = ws.to_xy(w.start_length_m, alpha0)
        n_move = max(int(round(w.move_s * w.control_hz * w.interp_chunks)), 1)
        self._advance(ws.path(base_xy, start_xy, n_move), w.move_s)
        self._advance(None, w.settle_s / 2)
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
        frame = cable_frame(
            markers, applied, {"projected": projected, "clipped": clipped, "slipped": slipped, "unstable": unstable},
            self._data.time - self._t0, self._episode_seed,
            {"cable_length": length, "cable_angle": angle, "cable_tension": tension, "gripper_xy": self._grasp},
            pixels=self.render() if self.from_pixels else None)
        return step_output(frame, self._leaves, reset=reset,
                           truncated=bool(unstable[0]) or self._steps >= int(self.world.episode_steps),
                           device=self.device)

    def _executed_path(self, command: np.ndarray) -> tuple[np.ndarray, bool, bool]:
        """Where the gripper goes this step ``[interp_chunks, 2]`` (m), and whether the workspace / speed bound cut it.

        Exact execution keeps the straight (d, alpha) path to the projected target. Otherwise each
        chunk's executed displacement is speed-clipped and its end projected onto the workspace (an
        arm stopped at a bound does not store the lost motion: later chunks move from where it is).
        """
        w, ws = self.world, self.workspace
        chunks = int(w.interp_chunks)
        if self._arm.exact:
            target, projected = ws.project(self._grasp + command * w.step_s)
            return ws.path(self._grasp, target, chunks), projected, False
        disp = self._arm.displacements(command)
        limit = w.max_speed_m_per_s * w.step_s / chunks
        norm2 = disp[:, 0] ** 2 + disp[:, 1] ** 2
        cut = bool(norm2.max() > limit * limit)
        if cut:
            over = norm2 > limit * limit
            disp[over] *= (limit / np.sqrt(norm2[over]))[:, None]
        path = np.cumsum(disp, axis=0)
        path += self._grasp
        d2 = path[:, 0] ** 2 + path[:, 1] ** 2
        a = np.arctan2(path[:, 1], path[:, 0])
        if (d2.min() >= ws.d_min**2 and d2.max() <= ws.d_max**2 and a.min() >= ws.alpha_min
                and a.max() <= ws.alpha_max):
            return path, False, cut
        # a bound acts: chunk by chunk, project onto the sector in (d, alpha); a projection can lengthen
        # a chord at the inner arc, so the chunk is then pulled back along the (d, alpha) line
        x, y = float(self._grasp[0]), float(self._grasp[1])
        projected = False
        for k in range(chunks):
            nx, ny = x + float(disp[k, 0]), y + float(disp[k, 1])
            dk, ak = math.hypot(nx, ny), math.atan2(ny, nx)
            dc, ac = min(max(dk, ws.d_min), ws.d_max), min(max(ak, ws.alpha_min), ws.alpha_max)
            if dc != dk or ac != ak:
                projected = True
                nx, ny = dc * math.cos(ac), dc * math.sin(ac)
                if math.hypot(nx - x, ny - y) > limit:
                    nx, ny = ws.limit_step(np.array([x, y]), np.array([nx, ny]), limit)
            path[k, 0], path[k, 1] = x, y = nx, ny
        return path, projected, cut

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = check_action(tensordict.get("action", None), (2,), "action")
        w = self.world
        speed = float(np.hypot(action[0], action[1]))
        clipped = speed > w.max_speed_m_per_s
        if clipped:
            action = action * (w.max_speed_m_per_s / speed)
        path, projected, cut = self._executed_path(action)
        clipped |= cut
        self._advance(path, w.step_s)
        target = path[-1]
        applied = (target - self._grasp) / w.step_s
        self._grasp = target
        self._steps += 1
        reason = self._monitor.check()
        slipped = False
        if reason is None:
            slipped = self._apply_slip()
        else:
            log.warning("CableEnv: truncating episode at step %d: MuJoCo instability (%s)", self._steps, reason)
        flag = lambda b: np.array([bool(b)])  # noqa: E731
        return self._observation(applied, flag(projected), flag(clipped), flag(slipped), flag(reason is not None))

    def mjcf_attachments(self) -> list[tuple[str, bytes, str]]:
        """The MJCF scene this env runs and every file it includes, as ``(name, bytes, media type)``
        triples, for recordings."""
        return mjcf_attachments(self.model_path)

    def params_dict(self) -> dict[str, Any]:
        """World and sensor parameters, for recordings and summaries."""
        return {"world": asdict(self.world), "gelsight": asdict(self.gel_params)}
