# The demo: one joule-vdrive servo (node 2) on vcan0, run by scripts/demo. A small servo: rotor
# and load 1e-4 kg m^2, 1 ohm, 0.1 N m/A, rated 3 A; a 20-bit encoder. No jerk limit, so that
# every profile of the paper (the parabola and the trapezoid step their acceleration) can run.
bus:
  interface: vcan0
  bitrate: 1000000
  sync_period_ms: 2
  # The demo runs in user-mode-linux, whose user space often wakes more than a period late: with
  # the kernel's SYNC the drive would then miss setpoints. jouled's own SYNC waits for them, and
  # joule-vdrive steps its physics per SYNC, so every move is exact. On a real can0: auto.
  sync: user
  boot_timeout_ms: 3000
  sdo_timeout_ms: 500

axes:
  - name: demo
    node: 2
    mode: csp
    eds: ../drives/joule-vdrive.eds
    encoder_increments: 1048576
    gear_ratio: 1
    motor: {inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1, rated_current: 3.0, standby_power: 0.5}
    limits: {velocity: 150, acceleration: 3000, current: 9, following_error: 0.5}
    position_tolerance: 0.002
    heartbeat_timeout_ms: 300
    # joule-vdrive streams its period-mean current (0x2010, mA) and samples 0x6078 at its last
    # 16 kHz servo step, half a step before the SYNC.
    feedback: {current_mean: "0x2010:00", current_delay_us: 31.25}

control:
  socket: /tmp/joule-demo/jouled.sock
  mode: "0660"
  group: root

log:
  directory: /tmp/joule-demo/log

realtime:
  priority: 50
