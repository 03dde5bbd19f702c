# The elastic-cable task (§3.4.1–3.4.2) on a robot: the same keys and specs as env=cable, plus time/wall and
# time/jitter. Defaults talk to the loopback server (python tools/loopback_server.py --task cable); for your
# own arm and sensor, replace robot / tactile with your driver classes (README "Real robot").
# Schema: tactrl.config.HardwareCableEnvConfig.
defaults:
  - hardware_cable_schema
  - _self_

task: cable
robot:
  _target_: tactrl.hardware.SocketDriver
  address: tcp://127.0.0.1:5555      # the robot server
  timeout_s: 0.1                     # per request; failed reads are retried read_retries times
  task: cable                        # refuse a server that serves another task
tactile:
  gelsight:
    _target_: tactrl.hardware.SocketTactileDriver
    address: ${...robot.address}
    timeout_s: 0.1
    reference_frames: 10             # §3.4.2: reference (baseline) = mean of 10 frames at the baseline pose
world:
  control_hz: 5.0                    # §3.4.2: actions and touch at 5 Hz
  episode_steps: 450                 # §3.4.2: 90 s rollouts
  start_length_m: 0.20               # §3.4.2: start with the cable minimally stretched
  baseline_length_m: 0.15            # §3.4.2: reference frame with the cable not quite taut
  settle_s: 1.0
  move_s: 1.0
limits:
  max_speed_m_per_s: 0.05            # the sim's speed bound (conf/env/cable.yaml)
  max_accel_m_per_s2: 0.5
  d_min_m: 0.20                      # the sim's workspace in (d, alpha)
  d_max_m: 0.32
  alpha_min_deg: -60.0
  alpha_max_deg: 60.0
  watchdog_s: 0.1                    # stop the robot after 0.1 s without a fresh command (MoveIt Servo's default)
read_retries: 2
