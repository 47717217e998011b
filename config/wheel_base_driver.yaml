# wheel_base_driver: serial link to the base MCU (docs/wheel_base_protocol.md).
# Start the emulator instead of hardware with:
#   python -m vdc_mm_control.wheel_base.emulator --link /tmp/ttyBASE --baud 115200
wheel_base_driver:
  ros__parameters:
    port: /tmp/ttyBASE                 # e.g. /dev/ttyUSB0 (XBee adapter)
    baudrate: 115200
    joints: [wheel_right_joint, wheel_left_joint]   # MCU channel 0 (right), 1 (left)
    wheel_radius: 0.05                 # [m], urdf/vdc_mobile_manipulator.urdf
    wheel_separation: 0.25             # [m]
    encoder_counts_per_rev: 12000      # 100 CPR x4 x 30:1
    command_timeout: 0.5               # [s] no command -> motors disabled
    torque_constant: 0.41625           # N*eta*Kt [N m/A] = 30 * 0.75 * 0.0185 (hardware.md 5)
    current_limit: 2.5                 # [A] per motor, sent to the MCU
    effort_limits: [1.0, 1.0]          # [N m]
    directions: [1.0, 1.0]
    watchdog_timeout: 0.25             # [s] MCU watchdog
    telemetry_period: 0.01             # [s] 100 Hz
    telemetry_timeout: 0.05            # [s]
    command_rate: 50.0                 # [Hz] setpoint re-send rate
    reconnect_period: 0.5              # [s]
    current_gains: [0.05, 0.15]        # MCU current PI, per 1 ms tick
    odom_frame_id: odom
    base_frame_id: base_link
    axle_position: [0.0, 0.0]          # base_link origin is on the axle midpoint
    slip_variance: 1.0e-4              # [m^2 per m]
    velocity_variance: 1.0e-3          # [(rad/s)^2]
    max_wheel_speed: 60.0              # [rad/s] faster count changes are rejected
    planar_variance: 1.0e-6
