"""GelSightCameraDriver: frames from a video file (and a callable), tracked into the sim's tactile keys."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tactrl.hardware import FrameError, GelSightCameraDriver, HardwareEnv
from tactrl.sensors import GelSightModel, TrackerParams, grid_positions_px, render_markers

from .conftest import FakeRobot


def write_video(path, frames) -> None:
    import cv2

    h, w = frames[0].shape
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 30, (w, h), isColor=False)  # lossless
    assert out.isOpened()
    for f in frames:
        out.write(f)
    out.release()


def fields(n: int) -> np.ndarray:
    k = np.arange(1, n + 1)[:, None]
    return GelSightModel().field(np.hstack([0.04 * k, 0.02 * k]), 0.005 * k[:, 0], np.full(n, 0.75))


def test_when_the_video_file_ends_expect_a_missing_frame_error_after_its_frames_are_tracked(tmp_path):
    p = TrackerParams()
    rng = np.random.default_rng(3)
    truth = fields(6)
    frames = [render_markers(grid_positions_px(p), rng=rng)]
    frames += [render_markers(grid_positions_px(p, displacement_mm=f), rng=rng) for f in truth]
    video = tmp_path / "gel.avi"
    write_video(video, frames)
    with GelSightCameraDriver(str(video), tracker=p) as cam:
        cam.set_reference()
        for f in truth:
            frame = cam.read()
            assert frame.data["markers"].shape == (130, 2) and frame.data["markers"].dtype == np.float32
            assert not frame.data["lost"].any()
            assert np.abs(frame.data["markers"] - f).max() * p.px_per_mm < 0.2
        with pytest.raises(FrameError, match="no frame") as err:
            cam.read()
        assert err.value.context["reason"] == "missing"


def test_when_the_camera_gives_a_black_frame_expect_a_frame_error():
    p = TrackerParams()
    frames = iter([render_markers(grid_positions_px(p)), np.zeros((480, 640), np.uint8)])
    cam = GelSightCameraDriver(lambda: next(frames), tracker=p)
    cam.connect()
    cam.set_reference()
    with pytest.raises(FrameError, match="black"):
        cam.read()


def test_when_the_video_source_cannot_be_opened_expect_an_error_naming_it(tmp_path):
    from tactrl.hardware import DriverError

    with pytest.raises(DriverError, match="nope.avi"):
        GelSightCameraDriver(str(tmp_path / "nope.avi")).connect()


def test_hardware_env_with_a_camera_gelsight_has_the_sims_marker_keys_and_lost_flags():
    """A robot plus a camera GelSight: ("tactile","markers"), "observation" as in the sim, ("tactile","lost") added;
    a black frame mid-episode is retried and then deactivates the env."""
    p = TrackerParams()
    rng = np.random.default_rng(0)
    truth = fields(3)
    state = {"n": 0, "black": False}

    def camera():
        if state["black"]:
            return np.zeros((480, 640), np.uint8)
        k = state["n"]
        state["n"] += 1
        f = truth[min(k - 1, 2)] if k > 0 else np.zeros((130, 2))
        return render_markers(grid_positions_px(p, displacement_mm=f), rng=rng)

    env = HardwareEnv("cable", FakeRobot(), {"gelsight": GelSightCameraDriver(camera, tracker=p)},
                      world=dict(settle_s=0.0, move_s=0.01, episode_steps=5, control_hz=20.0), seed=0, read_retries=1)
    try:
        td = env.reset()
        assert td["observation"].shape == (260,) and td["tactile", "lost"].shape == (130,)
        td["action"] = torch.zeros(2)
        out = env.step(td)["next"]
        assert torch.allclose(out["observation"], out["tactile", "markers"].reshape(-1))
        assert not out["tactile", "lost"].any()
        state["black"] = True
        from tactrl.hardware import HardwareReadError

        with pytest.raises(HardwareReadError, match="black"):
            env.step(env.step_mdp(env.step(td)))
    finally:
        env.close()
