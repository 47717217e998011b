"""A node whose shutdown never ends (for test_stack): run with ``python -m stuck_node``."""

import time

from rclpy.node import Node

from vdc_mm_control.ros_common.node_main import main_for


class StuckNode(Node):
    """Spins normally; its ``shutdown_safely`` blocks for ten minutes."""

    def __init__(self) -> None:
        super().__init__('stuck_node')
        self.get_logger().info('stuck_node ready')

    def shutdown_safely(self) -> None:
        time.sleep(600.0)


main = main_for(StuckNode)

if __name__ == '__main__':
    main()
