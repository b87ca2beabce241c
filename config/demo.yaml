# The demo: one joule-vdrive servo (node 2) on vcan0.
bus:
  interface: vcan0
  bitrate: 1000000
  sync_period_ms: 2
  boot_timeout_ms: 5000
  sdo_timeout_ms: 500

axes:
  - name: demo
    node: 2
    mode: csp
    eds: ../drives/joule-vdrive.eds
    encoder_increments: 4096
    gear_ratio: 1
    motor: {inertia: 1.0e-4, resistance: 1.0, torque_constant: 0.1, rated_current: 3.0, standby_power: 0.5}
    limits: {velocity: 40, acceleration: 400, jerk: 20000, current: 9}
    heartbeat_timeout_ms: 300

control:
  socket: /tmp/joule-demo/jouled.sock
  mode: "0660"
  group: root

log:
  directory: /tmp/joule-demo/log

realtime:
  priority: 50
