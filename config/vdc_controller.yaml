# vdc_controller defaults (see docs/vdc_controller.md). Floats need a decimal point.
vdc_controller:
  ros__parameters:
    robot_description_file: ''        # empty: the package's urdf/vdc_mobile_manipulator.urdf
    base: differential_drive
    wheel_joints: [wheel_right_joint, wheel_left_joint]
    arm_joints: [arm_joint_1, arm_joint_2, arm_joint_3]
    ee_frame: ee_link
    controller_type: vdc              # vdc | pd | computed_torque
    control_mode: timer               # timer (hardware) | on_state (lockstep simulation)
    control_rate: 66.6667             # Hz; the seed's 15 ms period
    gain_set: default                 # default (stable at 15 ms) | seed (the paper's gains)
    lambda: []                        # [] = from gain_set; else one per joint [1/s]
    body_gain: []                     # K of each arm/wheel body: 1 or 6 values
    platform_gain: []                 # K of the platform: 1 or 6 values
    actuator_gain: []                 # k_a: 1 or one per joint
    adaptation_rate: [0.03]           # rho of the 13 inertial parameters: 1 or 13 values;
                                      # 0.03 with max_payload 1.0 (wider bounds need a slower
                                      # rate at 15 ms, docs/vdc_core.md), [] = gain_set (0.1)
    actuator_adaptation_rate: []      # rho of [J_m, f_v, f_c, f_0]: 1 or 4 values
    adaptation_enabled: true
    parameter_bounds: 0.5             # estimates stay within nominal x [0.5, 1.5]
    max_payload: 1.0                  # kg at ee_link the bounds allow (the arm's rated payload)
    pd_kp: []                         # [] = w^2 M_ii (w = 20 rad/s, nominal inertia)
    pd_kd: []                         # [] = 2 w M_ii
    pd_gravity_compensation: true
    pd_friction_compensation: false
    ct_kp: []                         # [] = 100 (w^2)
    ct_kd: []                         # [] = 20 (2 w)
    effort_limits: []                 # [] = the URDF's <limit effort>
    input_timeout: 0.1                # s
    model_error_scale: 0.0
    model_error_seed: 0
    monitor_decimation: 1
