"""The rclpy nodes of the package (one module per executable)."""
