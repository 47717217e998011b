# Parameters every node has: `executor` and `thread_priority` are declared by run_node
# (ros_common/node_main.py), the others by rclpy itself; they are listed here so that parameter
# files are checked for them too.
common:
  executor:
    type: string
    default_value: single
    read_only: true
    description: "rclpy executor: single (SingleThreadedExecutor) or events (rclpy's
      experimental EventsExecutor; the lockstep loop runs faster with it, docs/results.md)"
    validation:
      one_of<>: [[single, events]]
  thread_priority:
    type: int
    default_value: 50
    read_only: true
    description: "SCHED_FIFO priority [1-99] of all the node's threads while it runs in real time
      (the drivers; pybullet_sim with lockstep false; vdc_controller in timer mode; never
      trajectory_node, nor a lockstep loop, which does not depend on its timing); 0: normal
      scheduling. Where it is not permitted (no root, CAP_SYS_NICE or rtprio limit): a warning
      and normal scheduling (ros_common/scheduling.py)"
    validation:
      bounds<>: [0, 99]
  use_sim_time:
    type: bool
    default_value: false
    description: "take the time from /clock (declared by rclpy)"
  start_type_description_service:
    type: bool
    default_value: true
    read_only: true
    description: "offer the type description service (declared by rclpy)"
