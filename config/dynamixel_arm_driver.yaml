# dynamixel_arm_driver: three MX-64 on a U2D2 (see docs/dynamixel_arm_driver.md).
# Floats are written with a decimal point. Against the emulator:
#   python -m vdc_mm_control.dynamixel.emulator --protocol 2.0 --ids 1 2 3 --link /tmp/ttyDXL
#   python -m vdc_mm_control.nodes.dynamixel_arm_driver --ros-args \
#     --params-file config/dynamixel_arm_driver.yaml -p port:=/tmp/ttyDXL
dynamixel_arm_driver:
  ros__parameters:
    port: /dev/ttyUSB0            # better: /dev/serial/by-id/usb-FTDI_USB__-__Serial_Converter_...-if00-port0
    baudrate: 1000000             # the servos' Baud Rate must already match (P2: value 3, P1: value 1)
    protocol_version: 2.0         # 2.0: MX-64(2.0) current mode; 1.0: MX-64T/AT torque mode
    joints: [arm_joint_1, arm_joint_2, arm_joint_3]
    ids: [1, 2, 3]
    torque_constants: [1.463, 1.463, 1.463]   # N m/A at the output; datasheet starting value, calibrate
    zero_offsets: [0.0, 0.0, 0.0]             # servo angle [rad] where the joint angle is 0
    directions: [1, 1, 1]                     # joint = direction x servo (servo CCW positive)
    effort_limits: [6.0, 6.0, 6.0]            # N m (URDF limit)
    current_limit: 4.0                        # A per servo (stall current at 12 V is 4.1 A)
    command_timeout: 0.1                      # s without a valid command -> zero current
    on_shutdown: torque_off                   # or hold
    rate: 200.0                               # Hz, one sync read + one sync write per cycle
    watchdog: 0.1                             # s, P2 Bus Watchdog (0.0 = off)
    return_delay_time: 0                      # 2 us units, written at start-up
    reconnect_period: 0.5                     # s
    connect_timeout: 5.0                      # s
    error_budget: 10                          # cycles without any reply -> bus lost, re-init
    packet_timeout_margin: 5.0                # ms
    latency_timer: 1.0                        # ms, assumed when sysfs does not show it
