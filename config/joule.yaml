# jouled on a real robot: two CiA 402 drives on can0. Every key is in the README's reference.
bus:
  interface: can0
  bitrate: 500000
  sync_period_ms: 5
  boot_timeout_ms: 10000
  sdo_timeout_ms: 500

axes:
  - name: lift
    node: 2
    mode: csp
    # eds: /etc/joule/lift-drive.eds   # when given, the cycle's PDO mapping is checked against it
    encoder_increments: 4096           # per motor revolution
    gear_ratio: 50                     # motor revolutions per axis revolution
    motor:
      inertia: 1.2e-4                  # kg m^2 at the motor shaft, load included
      resistance: 0.9                  # ohm, copper loss = r i^2 of the reported current
      torque_constant: 0.11            # N m/A
      rated_current: 3.0               # A; omit to read 0x6075
      viscous: 2.0e-5                  # N m s/rad
      constant_torque: 0.01            # N m, Coulomb friction plus load
      standby_power: 2.0               # W
    limits:
      position_min: -0.1               # rad, axis side
      position_max: 3.2
      velocity: 0.5                    # rad/s
      acceleration: 2.0                # rad/s^2
      jerk: 20.0                       # rad/s^3
      current: 8.0                     # A
    heartbeat_timeout_ms: 300
    profile: optimal
    timing: optimal
    feedback:                          # how the drive reports its current (see its manual)
      # current_mean: "0x2010:00"      # a vendor object: the current's mean over the SYNC period
      #                                # (INTEGER32 mA); without it the energy bounds are wider
      current_delay_us: 0              # how long before the SYNC it samples 0x6078
    homing:                            # its incremental encoder: moves wait for `joulectl home lift`
      method: 1                        # 0x6098: negative limit switch, then the next index pulse
      speed_search: 0.2                # rad/s towards the switch (0x6099:1)
      speed_zero: 0.02                 # rad/s towards the index pulse (0x6099:2)
      acceleration: 1.0                # rad/s^2 (0x609A)
      offset: 0.05                     # rad: the zero lies this far above the home (0x607C)
      timeout_ms: 60000
      on_start: false                  # true: home as soon as jouled has enabled it

  - name: turn
    node: 3
    mode: csv
    encoder_increments: 16384
    gear_ratio: 30
    motor: {inertia: 3.0e-4, resistance: 0.6, torque_constant: 0.2, standby_power: 2.0}
    limits: {velocity: 1.0, acceleration: 4.0, jerk: 40.0}
    profile: s-curve

control:
  socket: /run/joule/jouled.sock
  mode: "0660"
  group: joule

log:
  directory: /var/log/joule
  trace_csv: false
  trace_candump: false

realtime:
  priority: 80
  cpu: 1

# Prometheus metrics for node-exporter's textfile collector (the directory must be writable by
# the joule user: install -d -g joule -m 2775 /var/lib/prometheus/node-exporter).
# metrics:
#   textfile: /var/lib/prometheus/node-exporter/joule.prom
#   period_ms: 10000
