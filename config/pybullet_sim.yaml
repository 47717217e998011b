# pybullet_sim defaults (see docs/simulation.md). Floats need a decimal point.
pybullet_sim:
  ros__parameters:
    robot_description_file: ''        # empty: the package's urdf/vdc_mobile_manipulator.urdf
    wheel_joints: [wheel_right_joint, wheel_left_joint]
    arm_joints: [arm_joint_1, arm_joint_2, arm_joint_3]
    physics_rate: 1000.0              # Hz
    control_period: 0.015             # s, commands held this long; a whole number of physics steps
    lockstep: true                    # advance only when the commands for the current state arrived
    lockstep_loop: waitset            # waitset (fastest) | executor (step in the command callback)
    lockstep_timeout: 0.25            # s (wall): republish the same state if no command pair came
    command_timeout: 0.5              # s (wall), lockstep: false only: older commands -> zero effort
    publish_clock: true
    gui: false
    fixed_base: false
    payload_mass: 0.0                 # kg, unmodelled, fixed at payload_link
    payload_link: ee_link
    initial_joint_positions: []       # rad, wheels first; [] = zeros
    initial_base_pose: [0.0, 0.0, 0.0]  # x [m], y [m], yaw [rad] of base_link in the world
    # contact and joint physics
    wheel_friction: 1.0
    caster_friction: 0.01
    caster_links: [caster_link]
    wheel_contact: sphere             # sphere (default, see docs) | cylinder (the URDF's shape)
    joint_friction: true              # URDF <dynamics friction>, Coulomb
    joint_damping: true               # URDF <dynamics damping>
    # sensors
    sensor_quantization: true
    wheel_encoder_cpr: 12000          # 100 CPR x4 x 30:1
    arm_position_cpr: 4096            # MX-64
    arm_velocity_unit_rpm: 0.229      # MX-64
    encoder_velocity_window: 0.01     # s, wheel rate = counts over this window (base MCU)
    sensor_noise: false
    position_noise_std: 0.0           # rad
    velocity_noise_std: 0.0           # rad/s
    noise_seed: 0
    publish_ground_truth_ee: true     # /ground_truth/end_effector (true ee_link position)
    ee_link: ee_link
    serialized_publish: true          # pre-serialised state messages (same bytes, less CPU)
    odom_frame: odom
    world_frame: world
    base_frame: base_link
