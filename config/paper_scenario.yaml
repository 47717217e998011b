# The seed paper's scenario (Brahmi et al., ICINCO 2016, section 5) in simulation: the desired
# end-effector path from P_ei = (0.14, -0.02, 0.4214) to P_ef = (7.8, -0.28, 0.4759) m in 40 s,
# the robot starting with its end effector at (0.18, -0.045, 0.3565) m, control period 15 ms.
# Headless, lockstep: every run gives the same result.
/**:
  ros__parameters:
    use_sim_time: true
    executor: events                  # rclpy EventsExecutor: ~3x the lockstep loop rate

pybullet_sim:
  ros__parameters:
    lockstep: true
    gui: false
    control_period: 0.015
    physics_rate: 1000.0
    # wheels (right, left), then the arm: the EE starts at (0.18, -0.045, 0.3565)
    initial_joint_positions: [0.0, 0.0, -0.2450, 0.4074, 1.7356]
    payload_mass: 0.0

trajectory_node:
  ros__parameters:
    waypoints: [0.14, -0.02, 0.4214, 7.8, -0.28, 0.4759]
    duration: 40.0

vdc_controller:
  ros__parameters:
    controller_type: vdc
    control_mode: on_state
    control_rate: 66.6667
