# trajectory_node: waypoints -> end-effector trajectory -> mobile-manipulator IK -> joint trajectory
# (docs/trajectory_and_ik.md). Publishes /vdc_controller/joint_trajectory (latched).
trajectory_node:
  ros__parameters:
    robot_description_file: ''       # empty: the package URDF (urdf/vdc_mobile_manipulator.urdf)
    # x, y, z triples in the world (odom) frame [m]; the seed's P_ei -> P_ef
    waypoints: [0.14, -0.02, 0.4214, 7.8, -0.28, 0.4759]
    duration: 40.0                   # [s], minimum-jerk time scaling
    wheel_joints: [wheel_right_joint, wheel_left_joint]   # [] for a fixed base
    arm_joints: [arm_joint_1, arm_joint_2, arm_joint_3]   # chain order
    ee_frame: ee_link
    wheel_radius: 0.0                # [m]; 0: from the wheel collision cylinder
    sample_period: 0.02              # [s] spacing of the published points
    start_delay: 0.0                 # [s] added to every time_from_start
    start_mode: auto                 # arm | arm_yaw | auto (arm, then arm + base yaw)
    position_gain: 10.0              # [1/s] CLIK feedback
    posture_gain: 0.5                # [1/s] null-space pull towards the comfortable posture
    arm_weight: 30.0                 # cost of arm motion relative to the platform's
    base_weight: 1.0
    damping: 0.05                    # maximal DLS damping (dimensionless, J / arm reach)
    singular_threshold: 0.05         # damping starts below this singular value
    limit_margin: 0.15               # [rad] joint-limit repulsion zone
    limit_gain: 5.0                  # [1/s]
    plan_on_start: true              # plan from the first complete measured state
    odom_frame: odom
