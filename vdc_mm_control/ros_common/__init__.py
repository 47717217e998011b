"""Small helpers shared by the package's rclpy nodes (parameters, diagnostics, QoS, messages)."""

import signal

#: On this signal a node (``node_main.run_node``) writes every thread's Python stack to its
#: stderr and goes on: what a supervisor sends a node that did not stop, before it kills it
#: (``tools/stack.py``). Kept here, free of rclpy, for the supervisors.
DUMP_STACKS_SIGNAL = signal.SIGUSR1
