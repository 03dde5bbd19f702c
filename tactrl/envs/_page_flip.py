"""The page-flipping world of dissertation §2.4.3 / §2.5.1 as a TorchRL env, felt by two simulated BioTacs.

Legend: q -> ``("joints","pos")`` (J2, J4, J6, rad), u_t -> ``"action"`` (joint position targets, rad),
P_dc, P_ac, E, T_dc, T_ac -> ``("tactile", ...)`` (12-bit counts, :mod:`tactrl.sensors.biotac`),
D_markers -> ``("state","binder_markers")`` (m, per marker), page angle -> ``("state","page_angle")`` (rad).
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from ..primitives import FlipGeometry, PlanarArm
from ..sensors import BioTacModel, BioTacParams, FingertipContacts
from ._mujoco import InstabilityMonitor, MjEnvCommon, OffscreenRenderer, keep_failed_state, load_model, name2id
from ._page_task import FINGERS, JOINTS, page_observation, page_specs
from ._seeding import EpisodeSeeder
from ._page_world import PageWorldParams, page_flip_mjcf, page_flip_scene
from ._validation import check_action, coerce_params

log = logging.getLogger(__name__)



def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    idx = np.asarray(idx)
    if idx.size and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


class PageFlipEnv(MjEnvCommon, EnvBase):
    """Flip a notebook page with a 3-joint planar arm and a BioTac pinch (dissertation §2.4.3, §2.5.1).

    One env step is ``1/control_hz`` s (10 ms, the BioTac rate) of physics at ``timestep_s``; within it the joint
    targets move linearly from the previous to the new action, with the matching velocity feed-forward.
    Keys (unbatched shapes):

    - ``"action"`` ``[3]``: joint position targets (rad) for J2, J4, J6, inside the arm's joint limits; a
      non-finite or out-of-range target is a ``ValueError`` naming ``"action"`` before any physics.
    - ``("tactile","pdc")`` ``[2]``, ``("tactile","pac")`` ``[2, 22]``, ``("tactile","electrodes")`` ``[2, 19]``,
      ``("tactile","tdc")``, ``("tactile","tac")`` ``[2]``: BioTac counts, fingers (top, bottom).
    - ``("joints","pos")`` ``[3]`` (rad), ``("joints","vel")`` ``[3]`` (rad/s).
    - ``("state","binder_markers")`` ``[3]``: y–z displacement of each binder marker since reset (m);
      ``("state","page_angle")`` ``[1]``: angle of the spine -> free-edge line in the binder frame (rad, 0 flat,
      pi flipped); ``("state","pinch_pos")`` ``[3]``: pinch pose (y, z m, phi rad). Privileged, never learning inputs.
    - ``("safety","applied_action")`` ``[3]``: the targets actually sent (after rate clipping);
      ``("safety","clipped")``, ``("safety","unstable")`` ``[1]`` bool.
    - ``("time","sim")`` ``[1]`` float64: seconds since the episode started.
    - ``("meta","episode_seed")`` ``[1]`` int64: this episode's seed (``("meta","reset_seed")`` replays it).

    Args:
        world: :class:`PageWorldParams` (or a mapping of its fields).
        biotac: :class:`~tactrl.sensors.BioTacParams` (or a mapping).
        page: ``"small"`` (8.5 in) or ``"large"`` (11 in); overrides ``world.page``.
        seed: seeds the BioTac units' baselines and, episode by episode, their noise (``tactrl.envs._seeding``).
        first_episode: index of the first episode after seeding (a resumed collection skips ahead).
        from_pixels: add ``"pixels"`` ``[H, W, 3]`` uint8 (needs an OpenGL backend).
        max_joint_speed_rad_per_s: targets move at most this fast (a safety clip, flagged).
    """

    batch_locked = True

    def __init__(
        self,
        world: PageWorldParams | dict[str, Any] | None = None,
        biotac: BioTacParams | dict[str, Any] | None = None,
        page: str | None = None,
        seed: int | None = None,
        first_episode: int = 0,
        from_pixels: bool = False,
        max_joint_speed_rad_per_s: float = 3.0,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size([]))
        world = coerce_params(world, PageWorldParams, "world")
        if page is not None:
            world = PageWorldParams(**{**asdict(world), "page": page})
        self.world = world
        self.biotac_params = coerce_params(biotac, BioTacParams, "biotac")
        if abs(self.biotac_params.step_s - world.step_s) > 1e-12:
            self.biotac_params = BioTacParams(**{**asdict(self.biotac_params), "step_s": world.step_s})
        if not max_joint_speed_rad_per_s > 0:
            raise ValueError(f"max_joint_speed_rad_per_s must be > 0, got {max_joint_speed_rad_per_s}")
        self.max_joint_speed = float(max_joint_speed_rad_per_s)
        self.from_pixels = bool(from_pixels)
        self.arm: PlanarArm = world.arm
        self.geometry = FlipGeometry(world.spine_yz_m, world.page_width_m, world.grasp_inset_m)
        self.home_joints = self.arm.ik(self.geometry.home_pose)
        self._model = self._load()
        self._model.opt.timestep = world.timestep_s
        keep_failed_state(self._model)
        if self._model.opt.cone != mujoco.mjtCone.mjCONE_ELLIPTIC:
            # _contacts reads efc_force rows as (normal, tangential, tangential): elliptic cones only
            raise ValueError(f"PageFlipEnv: {world.model_path or 'the page-world MJCF'} must use "
                             '<option cone="elliptic"/>; the BioTac contact model reads elliptic-cone forces')
        self._data = mujoco.MjData(self._model)
        self._ids()
        self._monitor = InstabilityMonitor(self._data)
        self._renderer = OffscreenRenderer(self._model, world.render_width, world.render_height, world.camera)
        self.sensor = BioTacModel(self.biotac_params, n_sensors=len(FINGERS))
        self._seeder = EpisodeSeeder(first_episode)
        self._episode_seed = 0
        self._substeps = world.substeps
        self._target = self.home_joints.copy()
        self._marker0 = np.zeros((3, 3))
        self._t0 = 0.0
        self._steps = 0
        self._last_tactile: dict[str, np.ndarray] | None = None
        self._make_specs()
        if seed is not None:
            self.set_seed(seed)

    # ------------------------------------------------------------------ model
    def _load(self) -> mujoco.MjModel:
        w = self.world
        if w.model_path:
            return load_model(Path(w.model_path))
        model = page_flip_mjcf(w)
        try:
            return mujoco.MjModel.from_xml_string(page_flip_scene("page_flip.xml"),
                                                   assets={"page_flip.xml": model.encode()})
        except ValueError as err:
            raise ValueError(f"PageFlipEnv: the generated page-world MJCF did not compile: {err}") from err

    def _ids(self) -> None:
        m = self._model
        J, B, G, S = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtObj.mjOBJ_SITE
        A = mujoco.mjtObj.mjOBJ_ACTUATOR
        joints = [name2id(m, J, n) for n in JOINTS]
        self._qadr = np.array([m.jnt_qposadr[j] for j in joints])
        self._dadr = np.array([m.jnt_dofadr[j] for j in joints])
        self._act_pos = np.array([name2id(m, A, n) for n in JOINTS])
        self._act_vel = np.array([name2id(m, A, f"{n}_vel") for n in JOINTS])
        self._act_finger = np.array([name2id(m, A, f"finger_{f}") for f in FINGERS])
        self._finger_qadr = np.array([m.jnt_qposadr[name2id(m, J, f"finger_{f}")] for f in FINGERS])
        self._finger_body = np.array([name2id(m, B, f"finger_{f}") for f in FINGERS])
        geoms = np.full(m.ngeom, -1, dtype=np.int64)
        for i, f in enumerate(FINGERS):
            for g in ("pad", "skin"):
                geoms[name2id(m, G, f"{g}_{f}")] = i
        self._geom_finger = geoms
        self._pad_half = float(m.geom_size[name2id(m, G, "pad_top")][2])
        self._closing_sign = np.array([1.0, -1.0])  # finger frame z -> outward pad normal w
        self._touch_adr = np.array([m.sensor_adr[name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, f"touch_{f}")] for f in FINGERS])
        # contiguous ids (the generated model's order) let the substep loop use cheap slices
        self._touch_slice = _as_slice(self._touch_adr)
        self._act_pos_slice = _as_slice(self._act_pos)
        n = self.world.substeps
        self._ramp = (np.arange(1, n + 1) / n)[:, None]
        self._markers = np.array([name2id(m, S, f"marker_{i}") for i in range(3)])
        self._spine_site = name2id(m, S, "page_spine")
        self._edge_site = name2id(m, S, "page_edge")
        self._pinch_site = name2id(m, S, "pinch")
        self._binder = name2id(m, B, "binder")
        self._binder_qadr = int(m.jnt_qposadr[name2id(m, J, "binder")])
        w = self.world
        self._finger_close = w.finger_clearance_m - w.strip_collision_thickness_m / 2 + w.pinch_depth_m

    @property
    def joint_limits(self) -> np.ndarray:
        """``[3, 2]`` (rad)."""
        return self.arm.limits

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        pixels = (self.world.render_height, self.world.render_width) if self.from_pixels else None
        specs = page_specs(self.joint_limits, pixels_hw=pixels)
        self.observation_spec = specs["observation"]
        self.action_spec = specs["action"]
        self.reward_spec = specs["reward"]
        self.full_done_spec = specs["done"]

    # ------------------------------------------------------------------ sensing
    def _contacts(self) -> FingertipContacts:
        """Contacts on the fingertips, in each BioTac's frame (mm, N)."""
        m, d = self._model, self._data
        n = d.ncon
        if n == 0:
            return FingertipContacts()
        con = d.contact
        geom = con.geom[:n]
        f1, f2 = self._geom_finger[geom[:, 0]], self._geom_finger[geom[:, 1]]
        adr = con.efc_address[:n]
        keep = ((f1 >= 0) | (f2 >= 0)) & (adr >= 0)
        if not keep.any():
            return FingertipContacts()
        idx = np.nonzero(keep)[0]
        finger = np.where(f2[idx] >= 0, f2[idx], f1[idx])
        sign = np.where(f2[idx] >= 0, 1.0, -1.0)  # contact normal points from geom1 to geom2
        adr = adr[idx]
        dim = con.dim[idx]
        fn = d.efc_force[adr]
        ft1 = np.where(dim > 1, d.efc_force[np.minimum(adr + 1, d.nefc - 1)], 0.0)
        ft2 = np.where(dim > 1, d.efc_force[np.minimum(adr + 2, d.nefc - 1)], 0.0)
        frame = con.frame[idx].reshape(-1, 3, 3)
        force_w = sign[:, None] * (fn[:, None] * frame[:, 0] + ft1[:, None] * frame[:, 1] + ft2[:, None] * frame[:, 2])
        body = self._finger_body[finger]
        rot = d.xmat[body].reshape(-1, 3, 3)  # columns: finger x, y, z in world
        u_ax = rot[:, :, 1]
        w_ax = rot[:, :, 2] * self._closing_sign[finger][:, None]
        v_ax = np.cross(w_ax, u_ax)
        origin = d.xpos[body] + w_ax * self._pad_half
        rel = con.pos[idx] - origin
        pos_mm = 1e3 * np.stack([np.einsum("ki,ki->k", rel, ax) for ax in (u_ax, v_ax, w_ax)], axis=-1)
        tang = np.stack([np.einsum("ki,ki->k", force_w, ax) for ax in (u_ax, v_ax)], axis=-1)
        return FingertipContacts(sensor=finger.astype(np.int64), position_mm=pos_mm, normal_n=np.maximum(fn, 0.0),
                                 tangential_n=tang)

    def page_angle(self) -> float:
        """Angle of the spine -> free-edge line in the binder's frame (rad; 0 flat toward +y, pi flipped)."""
        d = self._data
        v = d.site_xpos[self._edge_site] - d.site_xpos[self._spine_site]
        local = d.xmat[self._binder].reshape(3, 3).T @ v
        a = math.atan2(local[2], local[1])
        return a + 2 * math.pi if a < -math.pi / 2 else a

    def binder_markers(self) -> np.ndarray:
        """y–z displacement of each binder marker since reset ``[3]`` (m)."""
        delta = self._data.site_xpos[self._markers] - self._marker0
        return np.linalg.norm(delta[:, 1:], axis=-1)

    def pinch_pose(self) -> np.ndarray:
        d = self._data
        q = d.qpos[self._qadr]
        return np.array([d.site_xpos[self._pinch_site][1], d.site_xpos[self._pinch_site][2], float(np.sum(q))])

    # ------------------------------------------------------------------ EnvBase
    def _set_seed(self, seed: int | None) -> None:
        self._seeder.set_base(seed)
        if seed is not None:
            self.sensor.seed(int(np.random.default_rng(seed).integers(2**63 - 1)))  # the units themselves

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        m, d, w = self._model, self._data, self.world
        self._episode_seed = self._seeder.next(tensordict)
        self.sensor.reseed_noise(self._episode_seed)
        mujoco.mj_resetData(m, d)
        d.qpos[self._qadr] = self.home_joints
        d.ctrl[self._act_pos] = self.home_joints
        d.ctrl[self._act_vel] = 0.0
        d.ctrl[self._act_finger] = self._finger_close
        mujoco.mj_forward(m, d)
        self._monitor.reset()
        n_settle = int(round(w.settle_s / w.timestep_s))
        if n_settle:
            mujoco.mj_step(m, d, nstep=n_settle)
        reason = self._monitor.check()
        if reason is not None:
            raise RuntimeError(f"PageFlipEnv: physics unstable while gripping the page at reset ({reason})")
        self._marker0 = d.site_xpos[self._markers].copy()
        self._target = self.home_joints.copy()
        self.sensor.reset()
        force = d.sensordata[self._touch_adr].copy()
        self.sensor._f_lp[:] = force  # the grip has settled: the fluid is at its loaded pressure
        self.sensor._f_prev[:] = force
        self._t0 = d.time
        self._steps = 0
        self._last_tactile = None
        reading = self.sensor.step(self._contacts(), np.repeat(force[:, None], self._substeps, 1))
        false = np.zeros(1, dtype=bool)
        return self._observation(reading, self._target, false, false, reset=True)

    def _check_targets(self, action: np.ndarray) -> None:
        lim = self.joint_limits
        bad = (action < lim[:, 0]) | (action > lim[:, 1])
        if bad.any():
            j = int(np.argmax(bad))
            raise ValueError(
                f"'action' must be joint position targets (rad) inside the arm's limits, shape [3]; "
                f"{JOINTS[j]} target {action[j]:.4f} is outside [{lim[j, 0]:.4f}, {lim[j, 1]:.4f}]")

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = check_action(tensordict.get("action", None), (3,), "action")
        self._check_targets(action)
        m, d = self._model, self._data
        step_s = self.world.step_s
        delta = action - self._target
        max_delta = self.max_joint_speed * step_s
        clipped = bool(np.any(np.abs(delta) > max_delta + 1e-12))
        if clipped:
            delta = np.clip(delta, -max_delta, max_delta)
        start = self._target
        target = start + delta
        n = self._substeps
        ctrl = d.ctrl
        ctrl[self._act_vel] = delta / step_s
        pos = self._act_pos_slice
        ramp = start + delta * self._ramp  # [n, 3] targets along the step
        sensordata = d.sensordata
        touch = self._touch_slice
        forces = np.empty((n, len(FINGERS)))
        step = mujoco.mj_step
        for k in range(n):
            ctrl[pos] = ramp[k]
            step(m, d)
            forces[k] = sensordata[touch]
        forces = forces.T
        ctrl[self._act_vel] = 0.0
        self._target = target
        self._steps += 1
        reason = self._monitor.check()
        unstable = reason is not None
        if unstable:
            log.warning("PageFlipEnv: truncating episode at step %d: MuJoCo instability (%s)", self._steps, reason)
            reading = None
        else:
            reading = self.sensor.step(self._contacts(), forces)
        flag = lambda b: np.array([bool(b)])  # noqa: E731
        return self._observation(reading, target, flag(clipped), flag(unstable))

    def _observation(self, reading, applied: np.ndarray, clipped, unstable, reset: bool = False) -> TensorDict:
        d = self._data
        if reading is None:  # unstable: never hand out garbage, repeat the last valid reading
            tactile = self._last_tactile
            angle, markers, pinch = math.nan, np.full(3, math.nan), np.full(3, math.nan)
            qpos, qvel = np.full(3, math.nan), np.full(3, math.nan)
        else:
            tactile = {"pdc": reading.pdc, "pac": reading.pac, "electrodes": reading.electrodes, "tdc": reading.tdc,
                       "tac": reading.tac}
            self._last_tactile = tactile
            angle, markers, pinch = self.page_angle(), self.binder_markers(), self.pinch_pose()
            qpos, qvel = d.qpos[self._qadr], d.qvel[self._dadr]
        out = page_observation(
            tactile, qpos, qvel, applied, {"clipped": clipped, "unstable": unstable}, d.time - self._t0,
            self._episode_seed, {"binder_markers": markers, "page_angle": angle, "pinch_pos": pinch},
            reset=reset, truncated=bool(unstable[0]) or self._steps >= int(self.world.episode_steps),
            pixels=self.render() if self.from_pixels else None)
        return TensorDict(out, batch_size=[], device=self.device)

    def mjcf_attachments(self) -> list[tuple[str, bytes, str]]:
        """The MJCF this env runs (generated from its parameters, or its ``model_path`` scene) as
        ``(name, bytes, media type)`` triples, for recordings."""
        w = self.world
        if w.model_path:
            path = Path(w.model_path)
            return [(f"mjcf/{path.name}", path.read_bytes(), "application/xml")]
        return [("mjcf/scene.xml", page_flip_scene("page_flip.xml").encode(), "application/xml"),
                ("mjcf/page_flip.xml", page_flip_mjcf(w).encode(), "application/xml")]

    def params_dict(self) -> dict[str, Any]:
        """World and sensor parameters, for recordings and summaries."""
        return {"world": asdict(self.world), "biotac": asdict(self.biotac_params),
                "max_joint_speed_rad_per_s": self.max_joint_speed}
