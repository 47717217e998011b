"""Small helpers shared by the package's rclpy nodes (parameters, diagnostics, QoS, messages)."""
