# jouled on a real robot: a mobile manipulator. Its base (two wheel drives, velocity mode) is on
# can0, its arm's vertical lift (a brake, a gravity load, an incremental encoder that must home)
# is on can1. One jouled keeps both buses' cycles. Every key is in the README's reference.
buses:
  - name: base
    interface: can0
    bitrate: 500000
    sync_period_ms: 5
    boot_timeout_ms: 10000
    sdo_timeout_ms: 500
  - name: arm
    interface: can1
    bitrate: 1000000
    sync_period_ms: 5                  # the same period: a move over both buses starts in the same cycle
    boot_timeout_ms: 10000
    sdo_timeout_ms: 500

# A fault on one bus (a drive fault, a lost node, bus-off) ramps the other bus's axes down too.
stop_all_on_fault: true

# What each move's plan minimises: the copper loss (the paper's), or, on a battery, the energy the
# supply gives, where braking energy comes back at regen_efficiency (0 through a brake resistor).
energy: {objective: copper}
# energy: {objective: battery, regen_efficiency: 0.6, motoring_efficiency: 0.9}

axes:
  - name: left_wheel
    bus: base
    node: 2
    mode: csv
    encoder_increments: 16384          # per motor revolution
    gear_ratio: 30                     # motor revolutions per wheel revolution
    motor: {inertia: 3.0e-4, resistance: 0.6, torque_constant: 0.2, rated_current: 5.0, viscous: 4.0e-5, standby_power: 2.0}
    limits: {velocity: 6.0, acceleration: 4.0, jerk: 40.0, current: 12.0}
    profile: s-curve

  - name: right_wheel
    bus: base
    node: 3
    mode: csv
    encoder_increments: 16384
    gear_ratio: 30
    motor: {inertia: 3.0e-4, resistance: 0.6, torque_constant: 0.2, rated_current: 5.0, viscous: 4.0e-5, standby_power: 2.0}
    limits: {velocity: 6.0, acceleration: 4.0, jerk: 40.0, current: 12.0}
    profile: s-curve

  - name: lift
    bus: arm
    node: 2                            # node ids are per bus: node 2 on can1 is not can0's node 2
    mode: csp
    # eds: /etc/joule/lift-drive.eds   # when given, the PDO mapping and identity are checked against it
    # identity: {vendor_id: 0x0000009A, product_code: 0x00030924}   # refuse a drive swapped for another
    encoder_increments: 4096
    gear_ratio: 50
    motor:
      inertia: 1.2e-4                  # kg m^2 at the motor shaft, load included
      resistance: 0.9                  # ohm, copper loss = r i^2 of the reported current
      torque_constant: 0.11            # N m/A
      rated_current: 3.0               # A; omit to read 0x6075
      viscous: 2.0e-5                  # N m s/rad
      constant_torque: 0.05            # N m at the motor: the arm's weight through the gear, and friction
      standby_power: 2.0               # W
    limits:
      position_min: -0.1               # rad, axis side (trusted once homed)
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
    brake:                             # it falls when disabled: the drive switches its holding brake
      control: drive
      release_delay_ms: 150            # moves wait this long after Operation Enabled
      engage_delay_ms: 200             # held this long at rest before a disable
    quick_stop:
      deceleration: 4.0                # rad/s^2 (0x6085)
      option_code: 6                   # 0x605A: stop, then stay in Quick Stop Active holding the load
    on_master_lost: quick_stop         # jouled dies: the drive stops and holds (0x6007)
    homing:                            # its incremental encoder: moves wait for `joulectl home lift`
      method: 1                        # 0x6098: negative limit switch, then the next index pulse
      speed_search: 0.2                # rad/s towards the switch (0x6099:1)
      speed_zero: 0.02                 # rad/s towards the index pulse (0x6099:2)
      acceleration: 1.0                # rad/s^2 (0x609A)
      offset: 0.05                     # rad: the zero lies this far above the home (0x607C)
      timeout_ms: 60000
      on_start: true                   # home as soon as jouled has enabled it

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
