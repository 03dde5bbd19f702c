"""The loopback robot server in real time, in its own process: HardwareEnv over ZeroMQ through faults.

One cable server serves the module (a free port); the crash test runs last and takes it down.
"""

from __future__ import annotations

import math
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from tactrl.envs import CableEnv, CableWorldParams
from tactrl.hardware import (
    DriverError, DriverTimeoutError, EStopError, HardwareEnv, HardwareReadError, SocketDriver, SocketTactileDriver,
    loopback_request, start_loopback,
)
from tactrl.record import inspect_recording, iter_episodes

CHILD = Path(__file__).with_name("_signal_child.py")


def stats(server) -> dict:
    return loopback_request(server.address, {"op": "stats"}, timeout_s=2.0)


def free_address() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"


def test_cable_loopback_has_the_sims_keys_and_passes_spec_checks_at_5_hz(cable_loopback_env):
    env = cable_loopback_env(control_hz=5.0)  # 0.2 s period: heartbeats keep the server's 0.1 s watchdog fed
    sim = CableEnv(world=CableWorldParams(episode_steps=5))
    sim_keys = set(sim.observation_spec.keys(True, True))
    assert sim_keys <= set(env.observation_spec.keys(True, True))  # the served world provides the ground truth
    check_env_specs(env)
    roll = env.rollout(3)
    assert not roll["next", "safety", "stale"].any()
    assert (roll["next", "time", "jitter"] < 0.1).all()
    assert torch.isfinite(roll["next", "observation"]).all() and roll["next", "observation"].abs().max() > 0
    sim.close()


def test_when_latency_is_added_expect_the_episode_to_go_on_with_the_delay_measured(cable_loopback_env, cable_server):
    env = cable_loopback_env(control_hz=20.0)
    env.reset()
    loopback_request(cable_server.address, {"op": "fault", "latency_s": 0.02})
    t0 = time.perf_counter()
    env.robot.read_state()
    assert time.perf_counter() - t0 >= 0.02
    td = env.rollout(4, break_when_any_done=False)
    assert td.shape == (4,) and torch.isfinite(td["next", "observation"]).all()


def test_when_replies_are_slow_expect_retries_then_deactivation_and_the_robot_stopped(cable_loopback_env, cable_server):
    env = cable_loopback_env(control_hz=20.0, timeout_s=0.05, read_retries=1)
    td = env.reset()
    loopback_request(cable_server.address, {"op": "fault", "latency_s": 0.3})
    td["action"] = torch.tensor([0.02, 0.0])
    with pytest.raises(HardwareReadError, match="2 times"):
        env.step(td)
    assert not env.active
    loopback_request(cable_server.address, {"op": "fault", "latency_s": 0.0})
    time.sleep(0.2)
    assert not stats(cable_server)["moving"]  # stopped (by the env's stop, or else by the server's watchdog)


@pytest.mark.parametrize("fault", ["nan_state", "nan_tactile"])
def test_when_a_reply_has_nan_expect_it_rejected_then_deactivation(cable_loopback_env, cable_server, fault):
    env = cable_loopback_env(control_hz=20.0)
    td = env.reset()
    loopback_request(cable_server.address, {"op": "fault", fault: True})
    td["action"] = torch.zeros(2)
    with pytest.raises(HardwareReadError, match="non-finite|not finite"):
        env.step(td)


def test_when_the_connection_drops_expect_reads_retried_and_the_episode_to_go_on(cable_loopback_env, cable_server,
                                                                                 caplog):
    env = cable_loopback_env(control_hz=20.0, timeout_s=0.1, read_retries=8)
    td = env.reset()
    loopback_request(cable_server.address, {"op": "fault", "drop_s": 0.15})  # the server closes its socket
    for _ in range(4):
        td["action"] = torch.tensor([0.01, 0.0])
        td = env.step_mdp(env.step(td))
    assert env.active and torch.isfinite(td["observation"]).all()
    assert any("failed (attempt" in r.getMessage() for r in caplog.records)  # the drop was felt, and ridden out


def test_when_a_command_has_nan_expect_the_server_to_reject_it_and_hold_the_robot(cable_server):
    with SocketDriver(cable_server.address, task="cable") as robot:
        robot.send(np.array([0.02, 0.0]))
        before = stats(cable_server)["rejected"]
        with pytest.raises(DriverError, match="finite"):
            robot.send_raw([math.nan, 0.0])  # past the client's own checks: the server is the last line
        s = stats(cable_server)
        assert s["rejected"] == before + 1 and not s["moving"]


def test_when_the_client_stops_sending_expect_the_servers_watchdog_to_stop_its_robot(cable_server):
    with SocketDriver(cable_server.address, task="cable") as robot:  # no HardwareEnv: no client-side watchdog
        before = stats(cable_server)["watchdog_stops"]
        robot.send(np.array([0.03, 0.0]))
        assert stats(cable_server)["moving"]
        time.sleep(0.35)  # > 0.1 s watchdog + ticks
        s = stats(cable_server)
        assert s["watchdog_stops"] == before + 1 and not s["moving"] and s["command"] == []
        # the arm comes to rest (the cable world's executed motion rings a little): a 3 cm/s motion would
        # cover 12 mm in 0.4 s
        p0 = robot.read_state().position
        time.sleep(0.4)
        assert np.linalg.norm(robot.read_state().position - p0) < 0.003


def test_when_no_server_answers_expect_an_error_naming_the_address():
    addr = free_address()
    with pytest.raises(DriverTimeoutError, match=addr.replace(".", r"\.")):
        SocketDriver(addr, connect_timeout_s=0.3).connect()


def test_when_the_server_serves_another_task_expect_the_connection_refused(cable_server):
    with pytest.raises(DriverError, match="serves task 'cable'"):
        SocketDriver(cable_server.address, task="page").connect()


def test_when_the_estop_is_pressed_expect_a_typed_error_and_deactivation(cable_loopback_env, cable_server):
    env = cable_loopback_env(control_hz=20.0)
    td = env.reset()
    env.robot.estop(True)
    try:
        td["action"] = torch.tensor([0.01, 0.0])
        with pytest.raises((EStopError, HardwareReadError)):
            env.step(td)
        assert not env.active and not stats(cable_server)["moving"]
    finally:
        loopback_request(cable_server.address, {"op": "estop", "on": False})


@pytest.mark.parametrize("sig", [signal.SIGTERM, pytest.param(signal.SIGINT, marks=pytest.mark.slow)])
def test_when_signalled_mid_episode_expect_robot_stopped_then_recorder_closed(tmp_path, sig, cable_server):
    """SIGTERM / SIGINT mid-episode: the robot is stopped first, then the recording is closed whole."""
    server = cable_server
    rec = tmp_path / "run.mcap"
    proc = subprocess.Popen([sys.executable, str(CHILD), server.address, str(rec)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while proc.stdout.readline().strip() != "STEPPING":
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()[-3000:]
        assert loopback_request(server.address, {"op": "stats"})["moving"], proc.stderr
        stops = loopback_request(server.address, {"op": "stats"})["stops"]
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode != 0, err[-3000:]
    s = loopback_request(server.address, {"op": "stats"})
    assert s["stops"] > stops and not s["moving"]  # the stop came from the client, not only from the watchdog
    # the order: the env's stop is logged before the recorder's close
    stopped = err.find(f"robot stopped: {sig.name} received")
    closed = err.find(f"closing the recording on {sig.name}")
    assert 0 <= stopped < closed, err[-3000:]
    info = inspect_recording(rec)
    assert info["status"] == "complete", info
    steps = sum(len(e.td) for e in iter_episodes(rec))
    assert steps >= 5


def test_when_the_server_crashes_expect_a_typed_error_and_deactivation(cable_loopback_env, cable_server):
    """Last in the module: it takes the module's server down."""
    env = cable_loopback_env(control_hz=20.0, timeout_s=0.05, read_retries=2)
    td = env.reset()
    td["action"] = torch.tensor([0.01, 0.0])
    td = env.step_mdp(env.step(td))
    with pytest.raises(DriverError):
        loopback_request(cable_server.address, {"op": "fault", "crash": True}, timeout_s=0.3)
    cable_server.process.wait(timeout=10)
    assert not cable_server.alive()
    td["action"] = torch.tensor([0.01, 0.0])
    with pytest.raises(HardwareReadError):
        env.step(td)
    assert not env.active
    env.close()  # closing after the fault still works


@pytest.mark.slow
def test_page_loopback_runs_at_100_hz_with_the_sims_keys():
    from tactrl.envs import PageFlipEnv, PageWorldParams

    with start_loopback("page") as server:
        env = HardwareEnv("page", SocketDriver(server.address, timeout_s=0.05, task="page"),
                          [SocketTactileDriver(server.address, timeout_s=0.05)],
                          world=dict(settle_s=0.1, move_s=0.2, episode_steps=100), seed=0)
        sim = PageFlipEnv(world=PageWorldParams(episode_steps=3))
        try:
            assert set(sim.observation_spec.keys(True, True)) <= set(env.observation_spec.keys(True, True))
            check_env_specs(env)
            td = env.reset()
            t0 = time.perf_counter()
            steps = []
            for _ in range(100):  # hold the home targets
                td["action"] = td["safety", "applied_action"].clone()
                out = env.step(td)
                steps.append(out["next"].clone())
                td = env.step_mdp(out)
            elapsed = time.perf_counter() - t0
            roll = torch.stack(steps)
            # fixed rate: never faster than 100 ticks of 10 ms; slower only by what the (shared, loaded) machine
            # costs, which the jitter reports
            assert 0.99 <= elapsed < 10.0
            assert torch.allclose(roll["time", "sim"].squeeze(-1), torch.arange(1, 101, dtype=torch.float64) / 100)
            jitter = roll["time", "jitter"]
            assert (jitter >= 0).all() and torch.isfinite(jitter).all()
            assert (roll["tactile", "pdc"] > 0).all()
            assert roll["truncated"][-1].item()
            # the served sim's motion-capture markers, in the sim's shape: norms of the y-z displacements
            yz = roll["state", "binder_marker_yz"]
            assert yz.shape == (100, 3, 2) and torch.isfinite(yz).all()
            assert torch.allclose(yz.norm(dim=-1), roll["state", "binder_markers"], atol=1e-6)
        finally:
            env.close()
            sim.close()
