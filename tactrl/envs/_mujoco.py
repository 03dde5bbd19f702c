"""Shared MuJoCo plumbing for tactrl's worlds: model loading, instability checks, offscreen frames."""

from __future__ import annotations

import math
import os
from pathlib import Path

import mujoco
import numpy as np

# Warnings that mean the integration went wrong (MuJoCo's mjtWarning).
_FATAL_WARNINGS = {
    mujoco.mjtWarning.mjWARN_BADQACC: "bad qacc (non-finite accelerations)",
    mujoco.mjtWarning.mjWARN_BADQVEL: "bad qvel (non-finite velocities)",
    mujoco.mjtWarning.mjWARN_BADQPOS: "bad qpos (non-finite positions)",
    mujoco.mjtWarning.mjWARN_BADCTRL: "bad ctrl (non-finite controls)",
    mujoco.mjtWarning.mjWARN_CONTACTFULL: "contact buffer full",
    mujoco.mjtWarning.mjWARN_CNSTRFULL: "constraint buffer full",
    mujoco.mjtWarning.mjWARN_INERTIA: "non-positive-definite inertia",
}


def keep_failed_state(model: mujoco.MjModel) -> mujoco.MjModel:
    """Disable MuJoCo's auto-reset on bad accelerations, so a blow-up is seen (and flagged) by the env
    rather than silently replaced by ``qpos0`` with the clock set back to 0."""
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    return model


def load_model(path: str | Path) -> mujoco.MjModel:
    """Compile an MJCF file; a missing file or bad XML names the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"MJCF model not found: {path}")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as err:  # mujoco raises ValueError on compile errors
        raise ValueError(f"{path}: MuJoCo could not compile the model: {err}") from err


class InstabilityMonitor:
    """Detects a physics step that went wrong: new fatal-warning counts or non-finite state.

    Call :meth:`reset` after a reset and :meth:`check` after stepping; ``check`` returns
    ``None`` when all is well, else a one-line reason.
    """

    def __init__(self, data: mujoco.MjData) -> None:
        self._data = data
        self._counts = self._read()

    _IDS = np.array([int(w) for w in _FATAL_WARNINGS])

    def _read(self) -> np.ndarray:
        return self._data.warning.number[self._IDS].astype(np.int64)

    def reset(self) -> None:
        self._counts = self._read()

    def check(self) -> str | None:
        counts = self._read()
        d = self._data
        new = counts > self._counts
        finite = math.isfinite(float(d.qpos.sum() + d.qvel.sum()))  # a NaN or inf anywhere makes the sum so
        if not new.any() and finite and math.isfinite(d.time):
            return None
        self._counts = counts
        reasons = [msg for flag, msg in zip(new, _FATAL_WARNINGS.values()) if flag]
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            reasons.append("non-finite qpos/qvel")
        if not math.isfinite(d.time):
            reasons.append("non-finite time")
        return "; ".join(reasons) if reasons else None


class OffscreenRenderer:
    """Lazily created ``mujoco.Renderer``; a missing GL backend gives an actionable error."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int, camera: str | int) -> None:
        self._model = model
        self._size = (int(height), int(width))
        self._camera = camera
        self._renderer: mujoco.Renderer | None = None

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """One RGB frame ``[H, W, 3]`` uint8."""
        if self._renderer is None:
            try:
                self._renderer = mujoco.Renderer(self._model, height=self._size[0], width=self._size[1])
            except Exception as err:  # GL context creation fails in many ways
                backend = os.environ.get("MUJOCO_GL", "<unset>")
                raise RuntimeError(
                    f"offscreen rendering needs an OpenGL backend (MUJOCO_GL={backend}): {err}. "
                    "Set MUJOCO_GL=egl (GPU or Mesa EGL) or MUJOCO_GL=osmesa "
                    "(apt-get install libosmesa6) before importing mujoco."
                ) from err
        self._renderer.update_scene(data, camera=self._camera)
        return self._renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def name2id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    """Id of a named MuJoCo object; a missing name is a ``KeyError`` naming it."""
    idx = mujoco.mj_name2id(model, kind, name)
    if idx < 0:
        raise KeyError(f"MuJoCo model has no {kind.name.removeprefix('mjOBJ_').lower()} named {name!r}")
    return int(idx)


class MjEnvCommon:
    """What tactrl's MuJoCo envs share: model/data access, offscreen frames, closing, episode flags.

    Expects ``self._model``, ``self._data`` and ``self._renderer`` (an :class:`OffscreenRenderer`); mix in
    before ``EnvBase``.
    """

    _model: mujoco.MjModel
    _data: mujoco.MjData
    _renderer: OffscreenRenderer

    @property
    def mj_model(self) -> mujoco.MjModel:
        return self._model

    @property
    def mj_data(self) -> mujoco.MjData:
        return self._data

    def render(self) -> np.ndarray:
        """RGB frame ``[H, W, 3]`` uint8 from the scene's configured camera (offscreen)."""
        return self._renderer.render(self._data)

    def close(self, *, raise_if_closed: bool = True) -> None:
        self._renderer.close()
        super().close(raise_if_closed=raise_if_closed)  # type: ignore[misc]
