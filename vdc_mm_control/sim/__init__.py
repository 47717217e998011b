"""
The pybullet simulation of the mobile manipulator (no ROS dependency).

``PybulletRobot`` (physics, torque control, contacts, payload) and ``sensors`` (encoder and
servo quantisation, encoder odometry). The rclpy node is ``vdc_mm_control.nodes.pybullet_sim``.
"""
