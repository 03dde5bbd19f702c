# The page-flipping task (§2.4.3, §2.5.1) on a robot: the same keys and specs as env=page_flip, plus time/wall and
# time/jitter. Defaults talk to the loopback server (python tools/loopback_server.py --task page).
# Schema: tactrl.config.HardwarePageEnvConfig.
defaults:
  - hardware_page_schema
  - _self_

task: page
robot:
  _target_: tactrl.hardware.SocketDriver
  address: tcp://127.0.0.1:5555
  timeout_s: 0.05                    # a 100 Hz loop cannot wait longer
  task: page
tactile:
  biotac:
    _target_: tactrl.hardware.SocketTactileDriver
    address: ${...robot.address}
    timeout_s: 0.05
world:
  control_hz: 100.0                  # §2.4.3: BioTac channels at 100 Hz
  episode_steps: 600
  page: small                        # home pose of PageFlipEnv for this page, unless home_joints_rad is given
  home_joints_rad: null
  settle_s: 0.5
  move_s: 2.0
limits:
  max_joint_speed_rad_per_s: 3.0     # the sim's rate clip
  max_joint_accel_rad_per_s2: 100.0  # the §2.4.3 demonstrations need < 25 rad/s^2
  watchdog_s: 0.1
read_retries: 2
