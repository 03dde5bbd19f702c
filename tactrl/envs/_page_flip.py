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
from .._mjcf import mjcf_attachments
from ._mujoco import InstabilityMonitor, MjEnvCommon, OffscreenRenderer, keep_failed_state, load_model, name2id
from ._page_task import FINGERS, JOINTS, page_frame, page_specs
from ._page_world import PageWorldParams, page_flip_mjcf, page_flip_scene
from ._seeding import RESET_SEED_KEY, EpisodeSeeder
from ._task import Frame, frame_buffers, nest, observation_leaves, step_output, write_frame
from ._validation import check_action, coerce_params, floating_array

log = logging.getLogger(__name__)

_EFC_OFFSETS = np.arange(3)


class _Episode:
    """The env's per-episode state, in a plain object: EnvBase is an nn.Module, whose attribute assignment costs
    microseconds that add up at 100 Hz."""

    __slots__ = ("seed", "target", "marker0_yz", "t0", "steps", "last_reading")

    def __init__(self, target: np.ndarray) -> None:
        self.seed = 0
        self.target = target
        self.marker0_yz = np.zeros((3, 2))
        self.t0 = 0.0
        self.steps = 0
        self.last_reading = None


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    idx = np.asarray(idx)
    if idx.size and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def check_joint_targets(targets: np.ndarray, limits: np.ndarray, key: str = "action") -> None:
    """``ValueError`` naming ``key``, the row (for a trajectory) and the joint of the first target ``[T, 3]`` (rad)
    outside ``limits`` ``[3, 2]``."""
    bad = (targets < limits[:, 0]) | (targets > limits[:, 1])
    if bad.any():
        row, j = (int(v) for v in np.argwhere(bad)[0])
        where = f"row {row}: " if targets.shape[0] > 1 or key != "action" else ""
        raise ValueError(
            f"{key!r} must be joint position targets (rad) inside the arm's limits, shape "
            f"{'[T, 3]' if key != 'action' else '[3]'}; {where}{JOINTS[j]} target {targets[row, j]:.4f} is outside "
            f"[{limits[j, 0]:.4f}, {limits[j, 1]:.4f}]")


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
    - ``("state","binder_markers")`` ``[3]``: y–z displacement of each binder marker since reset (m), the norms of
      ``("state","binder_marker_yz")`` ``[3, 2]`` (the displacement vectors, m: what
      :func:`tactrl.sensors.binder_displacement_mm` integrates into D of eq. 2.20);
      ``("state","page_angle")`` ``[1]``: angle of the spine -> free-edge line in the binder frame (rad, 0 flat,
      pi flipped); ``("state","pinch_pos")`` ``[3]``: pinch pose (y, z m, phi rad). Privileged, never learning inputs.
    - ``("safety","applied_action")`` ``[3]``: the targets actually sent (after rate clipping);
      ``("safety","clipped")``, ``("safety","unstable")`` ``[1]`` bool.
    - ``("time","sim")`` ``[1]`` float64: seconds since the episode started.
    - ``("meta","episode_seed")`` ``[1]`` int64: this episode's seed (``("meta","reset_seed")`` replays it).

    Open-loop trajectories (a DMP rollout, a demonstration) run fastest through :meth:`rollout_targets`, which
    gives the same TensorDict as ``env.rollout`` bit for bit; :class:`PageFlipRolloutPool` runs them in
    worker processes.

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
        self._substeps = world.substeps
        self._max_delta = self.max_joint_speed * world.step_s
        self._episode_steps = int(world.episode_steps)
        self._ep = _Episode(self.home_joints.copy())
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
        # finger frame (x, y, z) -> sensor frame (u, v, w) = (y, -c x, c z) per finger (c: the closing sign)
        self._sensor_axes = np.stack([np.array([[0.0, -c, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, c]])
                                      for c in self._closing_sign])
        tips = np.flatnonzero(geoms >= 0)
        pair_tip = np.isin(m.pair_geom1, tips) | np.isin(m.pair_geom2, tips)
        self._fingertip_condim1 = bool((m.pair_dim[pair_tip] == 1).any() or (
            ((m.geom_contype[tips] != 0) | (m.geom_conaffinity[tips] != 0)) & (m.geom_condim[tips] == 1)).any())
        self._touch_adr = np.array([m.sensor_adr[name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, f"touch_{f}")] for f in FINGERS])
        # contiguous ids (the generated model's order) let the substep loop use cheap slices
        self._touch_slice = _as_slice(self._touch_adr)
        self._act_pos_slice = _as_slice(self._act_pos)
        self._act_vel_slice = _as_slice(self._act_vel)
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
        specs = page_specs(self.joint_limits, pixels_hw=(self.world.render_height, self.world.render_width)
                           if self.from_pixels else None)
        self.observation_spec = specs["observation"]
        self.action_spec = specs["action"]
        self.reward_spec = specs["reward"]
        self.full_done_spec = specs["done"]
        self._leaves = observation_leaves(self.observation_spec)

    # ------------------------------------------------------------------ sensing
    def _contacts(self) -> FingertipContacts:
        """Contacts on the fingertips, in each BioTac's frame (mm, N)."""
        d = self._data
        if d.ncon == 0:
            return FingertipContacts()
        con = d.contact
        fg = self._geom_finger[con.geom]  # [n, 2] finger of geom1, geom2 (-1: not a fingertip)
        on2 = fg[:, 1] >= 0  # the force on geom2's fingertip is +f, on geom1's -f
        finger = np.where(on2, fg[:, 1], fg[:, 0])
        adr = con.efc_address
        idx = ((finger >= 0) & (adr >= 0)).nonzero()[0]
        k = idx.size
        if k == 0:
            return FingertipContacts()
        finger = finger[idx]
        rows = adr[idx, None] + _EFC_OFFSETS  # normal, tangential 1, tangential 2 (elliptic cones)
        if self._fingertip_condim1:  # frictionless contacts have one row: no tangential force
            np.minimum(rows, d.nefc - 1, out=rows)
            f_c = d.efc_force[rows]
            f_c[con.dim[idx] == 1, 1:] = 0.0
        else:
            f_c = d.efc_force[rows]  # [K, 3] in the contact frame
        # the contact normal points from geom1 to geom2: the force on the fingertip is +f for geom2, -f for geom1
        v = np.empty((k, 2, 3))
        np.subtract(con.pos[idx], d.xpos[self._finger_body][finger], out=v[:, 0])
        np.matmul((f_c * (on2[idx] * 2.0 - 1.0)[:, None])[:, None, :], con.frame[idx].reshape(-1, 3, 3),
                  out=v[:, 1:2])
        # world -> sensor (u, v, w): v @ R_f @ P_f, R_f = xmat (columns: finger x, y, z), P_f: (y, -c x, c z)
        to_sensor = d.xmat[self._finger_body].reshape(-1, 3, 3) @ self._sensor_axes  # [2, 3, 3]
        local = v @ to_sensor[finger]  # [K, 2, 3]: contact point, force
        pos_mm = local[:, 0]
        pos_mm[:, 2] -= self._pad_half
        pos_mm *= 1e3
        return FingertipContacts(sensor=finger, position_mm=pos_mm, normal_n=np.maximum(f_c[:, 0], 0.0),
                                 tangential_n=local[:, 1, :2])

    def page_angle(self) -> float:
        """Angle of the spine -> free-edge line in the binder's frame (rad; 0 flat toward +y, pi flipped)."""
        d = self._data
        v = d.site_xpos[self._edge_site] - d.site_xpos[self._spine_site]
        local = d.xmat[self._binder].reshape(3, 3).T @ v
        a = math.atan2(local[2], local[1])
        return a + 2 * math.pi if a < -math.pi / 2 else a

    def binder_marker_yz(self) -> np.ndarray:
        """y–z displacement vector of each binder marker since reset ``[3, 2]`` (m)."""
        return self._data.site_xpos[self._markers, 1:] - self._ep.marker0_yz

    def binder_markers(self) -> np.ndarray:
        """y–z displacement of each binder marker since reset ``[3]`` (m)."""
        return np.linalg.norm(self.binder_marker_yz(), axis=-1)

    def pinch_pose(self) -> np.ndarray:
        d = self._data
        q = d.qpos[self._qadr]
        return np.array([d.site_xpos[self._pinch_site][1], d.site_xpos[self._pinch_site][2], float(np.sum(q))])

    # ------------------------------------------------------------------ one control period (both paths)
    def _advance(self, action: np.ndarray) -> tuple[np.ndarray, bool, np.ndarray]:
        """Rate-clip ``action`` (checked targets ``[3]``, rad), ramp the joint targets to it over the substeps.
        Returns the targets sent ``[3]``, whether they were clipped, the touch force per substep ``[2, n_sub]`` (N)."""
        m, d, ep = self._model, self._data, self._ep
        step_s = self.world.step_s
        start = ep.target
        delta = action - start
        max_delta = self._max_delta
        clipped = bool((np.abs(delta) > max_delta + 1e-12).any())
        if clipped:
            delta = np.minimum(np.maximum(delta, -max_delta), max_delta)
        target = start + delta
        n = self._substeps
        ctrl = d.ctrl
        ctrl[self._act_vel_slice] = delta / step_s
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
        ctrl[self._act_vel_slice] = 0.0
        ep.target = target
        ep.steps += 1
        return target, clipped, forces.T

    def _frame(self, forces: np.ndarray | None, applied: np.ndarray, clipped: bool, unstable: bool) -> Frame:
        """One observation frame (:func:`~tactrl.envs._page_task.page_frame`; ``forces`` ``[2, n_sub]``: the touch
        force per substep, N)."""
        d, ep = self._data, self._ep
        if unstable:  # never hand out garbage: repeat the last valid reading, NaN the ground truth
            reading = ep.last_reading
            nan3 = np.full(3, math.nan)
            angle, yz, markers, pinch, qpos, qvel = math.nan, np.full((3, 2), math.nan), nan3, nan3, nan3, nan3
        else:
            reading = self.sensor.step(self._contacts(), forces)
            ep.last_reading = reading
            angle, yz, pinch = self.page_angle(), self.binder_marker_yz(), self.pinch_pose()
            markers = np.sqrt((yz * yz).sum(axis=1))
            qpos, qvel = d.qpos[self._qadr], d.qvel[self._dadr]
        return page_frame(
            {"pdc": reading.pdc, "pac": reading.pac, "electrodes": reading.electrodes, "tdc": reading.tdc,
             "tac": reading.tac},
            qpos, qvel, applied, {"clipped": clipped, "unstable": unstable}, d.time - ep.t0, ep.seed,
            {"binder_markers": markers, "binder_marker_yz": yz, "page_angle": angle, "pinch_pos": pinch},
            pixels=self.render() if self.from_pixels else None)

    def _physics_check(self) -> str | None:
        """A step's physics gone wrong: MuJoCo's own warnings or non-finite state, or the binder off its support
        (its centre below the support's top: it slid off the platform and falls, and D_markers would count the
        fall as binder travel). ``None`` when all is well, else a one-line reason."""
        reason = self._monitor.check()
        if reason is None:
            z, top = float(self._data.xpos[self._binder, 2]), float(self.world.support_height_m)
            if z < top:
                reason = f"the binder fell off the support (centre at z = {z:.3f} m, support top {top} m)"
        return reason

    def _truncates(self, unstable: bool) -> bool:
        return unstable or self._ep.steps >= self._episode_steps

    # ------------------------------------------------------------------ EnvBase
    def _set_seed(self, seed: int | None) -> None:
        self._seeder.set_base(seed)
        if seed is not None:
            self.sensor.seed(int(np.random.default_rng(seed).integers(2**63 - 1)))  # the units themselves

    def _reset_world(self, tensordict: TensorDictBase | None = None) -> Frame:
        """Home pose, page gripped and settled, sensors at their loaded rest; the first frame (numpy)."""
        m, d, w = self._model, self._data, self.world
        ep = self._ep
        ep.seed = self._seeder.next(tensordict)
        self.sensor.reseed_noise(ep.seed)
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
        ep.marker0_yz = d.site_xpos[self._markers, 1:].copy()
        ep.target = self.home_joints.copy()
        force = d.sensordata[self._touch_adr].copy()
        self.sensor.reset(loaded_force_n=force)  # the grip has settled: the fluid is at its loaded pressure
        ep.t0 = d.time
        ep.steps = 0
        ep.last_reading = None
        return self._frame(np.repeat(force[:, None], self._substeps, 1), ep.target, False, False)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        return step_output(self._reset_world(tensordict), self._leaves, reset=True, truncated=False,
                           device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = check_action(tensordict.get("action", None), (3,), "action")
        check_joint_targets(action[None], self.joint_limits, "action")
        target, clipped, forces = self._advance(action)
        reason = self._physics_check()
        unstable = reason is not None
        if unstable:
            log.warning("PageFlipEnv: truncating episode at step %d: MuJoCo instability (%s)", self._ep.steps, reason)
        return step_output(self._frame(forces, target, clipped, unstable), self._leaves, reset=False,
                           truncated=self._truncates(unstable), device=self.device)

    # ------------------------------------------------------------------ fast open-loop path
    def rollout_targets(self, targets: np.ndarray | torch.Tensor, reset_seed: int | None = None) -> TensorDict:
        """Reset, then play a whole joint-target trajectory open loop, without TorchRL in the loop.

        Gives exactly (bit for bit) what ``env.rollout(T, policy, break_when_any_done=True)`` gives for a policy
        that emits ``targets[t]`` at step ``t``, from the same env state and seed: the same keys (root and
        ``"next"``), shapes and dtypes, the same physics and BioTac draws. Both paths run the same per-step code
        (:meth:`_advance`, then the sensors); this one fills numpy buffers in place and builds one TensorDict at the
        end. Stops, like ``env.rollout``, after the step that ends the episode (``episode_steps`` or instability).

        Args:
            targets: ``[T, 3]`` joint position targets (rad) for J2, J4, J6, one per 10 ms step; rounded to float32
                (the action spec's dtype) as a policy's actions are. Every row is checked (finite, inside the
                joint limits) before any physics; a bad row is a ``ValueError`` naming the row and joint.
            reset_seed: replay the episode of this seed (as ``reset(TensorDict({("meta","reset_seed"): s}))``);
                None: the env's next episode.

        Returns: a TensorDict ``[T']`` (T' <= T) with the keys of a step-by-step rollout.
        """
        raw = floating_array(targets, "targets")  # as step refuses a bool or integer action
        if raw.ndim != 2 or raw.shape[1] != 3 or raw.shape[0] < 1:
            raise ValueError(f"'targets' must have shape [T, 3] with T >= 1, got {list(raw.shape)}")
        actions = raw.astype(np.float32)
        commands = actions.astype(np.float64)
        if not np.isfinite(commands).all():
            row = int(np.argmax(~np.isfinite(commands).all(axis=1)))
            raise ValueError(f"'targets' must be finite; row {row} is {commands[row].tolist()}")
        check_joint_targets(commands, self.joint_limits, "targets")
        seed_td = None
        if reset_seed is not None:
            seed_td = TensorDict({RESET_SEED_KEY: torch.tensor([int(reset_seed)], dtype=torch.int64)}, [])
        n = commands.shape[0]
        buffers = frame_buffers(self._leaves, n + 1)
        write_frame(buffers, 0, self._reset_world(seed_td))
        steps = n
        truncated = False
        for t in range(n):
            target, clipped, forces = self._advance(commands[t])
            reason = self._physics_check()
            unstable = reason is not None
            if unstable:
                log.warning("PageFlipEnv: truncating episode at step %d: MuJoCo instability (%s)", self._ep.steps, reason)
            write_frame(buffers, t + 1, self._frame(forces, target, clipped, unstable))
            if self._truncates(unstable):
                steps, truncated = t + 1, True
                break
        obs = {key: torch.from_numpy(buf[:steps + 1]) for key, buf in buffers.items()}
        false = torch.zeros(steps, 1, dtype=torch.bool)
        done = false.clone()
        done[-1] = truncated
        root = {key: v[:-1] for key, v in obs.items()}
        root.update({("action",): torch.from_numpy(actions[:steps]), ("done",): false, ("terminated",): false.clone(),
                     ("truncated",): false.clone()})
        if reset_seed is not None:
            root[RESET_SEED_KEY] = seed_td[RESET_SEED_KEY].expand(steps, 1).clone()
        nxt = {key: v[1:] for key, v in obs.items()}
        nxt.update({("reward",): torch.zeros(steps, 1, dtype=torch.float32), ("done",): done,
                    ("terminated",): false.clone(), ("truncated",): done.clone()})
        out = TensorDict(nest(root), batch_size=[steps], device=self.device)
        out["next"] = TensorDict(nest(nxt), batch_size=[steps], device=self.device)
        return out

    def mjcf_attachments(self) -> list[tuple[str, bytes, str]]:
        """The MJCF this env runs (generated from its parameters, or its ``model_path`` scene) as
        ``(name, bytes, media type)`` triples, for recordings."""
        w = self.world
        if w.model_path:
            return mjcf_attachments(w.model_path)
        return [("mjcf/scene.xml", page_flip_scene("page_flip.xml").encode(), "application/xml"),
                ("mjcf/page_flip.xml", page_flip_mjcf(w).encode(), "application/xml")]

    def params_dict(self) -> dict[str, Any]:
        """World and sensor parameters, for recordings and summaries."""
        return {"world": asdict(self.world), "biotac": asdict(self.biotac_params),
                "max_joint_speed_rad_per_s": self.max_joint_speed}
