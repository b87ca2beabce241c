# The example robot of joule.yaml (a base with two wheels on one bus, a lift on an arm's bus) on
# simulated buses: no CAN needed. jouled runs one simulated joule-vdrive drive per axis, in process,
# with the same cycle, planner, energy log and control socket as on can0.
#
#   build/daemon/jouled --config config/sim.yaml &
#   build/daemon/joulectl --socket /tmp/joule-sim/jouled.sock move lift --to 1 --duration 2 --wait
#
# Every encoder here has 2^20 increments per motor turn. A simulated drive tunes itself for its
# encoder as a drive's auto-tuning does: on a coarse one (4096, as joule.yaml's lift) it filters the
# staircase of whole-increment targets (13 Hz at 4096 on a small motor) and lags it by 2/w, which a
# fast move sees as following error.
buses:
  - name: base
    interface: sim
    sync_period_ms: 5
  - name: arm
    interface: sim
    sync_period_ms: 5

axes:
  - name: left_wheel
    bus: base
    node: 2
    mode: csv
    encoder_increments: 1048576
    gear_ratio: 30
    motor: {inertia: 3.0e-4, resistance: 0.6, torque_constant: 0.2, rated_current: 5.0, viscous: 4.0e-5, standby_power: 2.0}
    limits: {velocity: 6.0, acceleration: 4.0, jerk: 40.0, current: 12.0}
    profile: s-curve
  - name: right_wheel
    bus: base
    node: 3
    mode: csv
    encoder_increments: 1048576
    gear_ratio: 30
    motor: {inertia: 3.0e-4, resistance: 0.6, torque_constant: 0.2, rated_current: 5.0, viscous: 4.0e-5, standby_power: 2.0}
    limits: {velocity: 6.0, acceleration: 4.0, jerk: 40.0, current: 12.0}
    profile: s-curve
  - name: lift
    bus: arm
    node: 2
    mode: csp
    encoder_increments: 1048576
    gear_ratio: 50
    motor: {inertia: 1.2e-4, resistance: 0.9, torque_constant: 0.11, rated_current: 3.0, viscous: 2.0e-5, standby_power: 2.0}
    limits: {position_min: -0.1, position_max: 3.2, velocity: 0.5, acceleration: 2.0, jerk: 20.0, current: 8.0}
    profile: optimal

control:
  socket: /tmp/joule-sim/jouled.sock
  mode: "0600"
  group: ""          # the socket stays with the user that runs jouled

log:
  directory: /tmp/joule-sim/log

realtime:
  priority: 50       # without CAP_SYS_NICE jouled runs its cycle at normal priority and says so
