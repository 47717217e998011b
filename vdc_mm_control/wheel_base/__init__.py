"""
Base microcontroller link: protocol, framing, odometry, serial link and an MCU emulator.

See docs/wheel_base_protocol.md. Nothing here needs ROS.
"""
