# vdc_controller: the adaptive VDC controller and its baselines pd and computed_torque
# (docs/vdc_controller.md). The defaults are the seed's hardware: timer mode at the seed's 15 ms,
# adaptation bounds that allow the arm's rated 1 kg payload. The lockstep simulation
# (config/paper_scenario.yaml) sets control_mode: on_state.
vdc_controller:
  robot_description_file:
    type: string
    default_value: ''
    read_only: true
    description: "URDF path; '' = the package's urdf/vdc_mobile_manipulator.urdf"
  robot_description:
    type: string
    default_value: ''
    read_only: true
    description: "URDF text (what robot_state_publisher publishes on /robot_description); when
      set it is loaded instead of robot_description_file"
  locked_joints:
    type: string_array
    default_value: []
    read_only: true
    description: "movable URDF joints that are neither wheels nor arm joints (gripper fingers,
      camera tilts) to hold at locked_joint_positions; every other unlisted movable joint is
      held at 0 or its nearest limit (docs/robot_model.md, Vendor URDFs)"
    validation:
      unique<>: []
  locked_joint_positions:
    type: double_array
    default_value: []
    read_only: true
    description: "positions of locked_joints [rad or m], one per name; [] = 0 (or the nearest
      limit) for each"
  wheel_radius:
    type: double
    default_value: 0.0
    read_only: true
    description: "wheel radius [m]; 0 = the wheel links' collision cylinders (set it for wheels
      whose collision is a mesh)"
    validation:
      bounds<>: [0.0, 10.0]
  actuator_file:
    type: string
    default_value: ''
    read_only: true
    description: "actuator models (docs/actuators.md); '' = <urdf stem>.actuators.yaml next to the
      URDF if it exists"
  ideal_actuators:
    type: bool
    default_value: false
    read_only: true
    description: "ignore the actuator models: the controller's nominal model has no rotor inertia
      and only the URDF <dynamics> friction"
  base:
    type: string
    default_value: differential_drive
    read_only: true
    description: "platform model: differential_drive, or fixed (a serial arm on a fixed base)"
    validation:
      one_of<>: [[differential_drive, fixed]]
  wheel_joints:
    type: string_array
    default_value: [wheel_right_joint, wheel_left_joint]
    read_only: true
    description: "wheel joints (right, left); [] with base: fixed"
  arm_joints:
    type: string_array
    default_value: [arm_joint_1, arm_joint_2, arm_joint_3]
    read_only: true
    description: "arm joints in chain order (base to tip)"
    validation:
      not_empty<>: []
  ee_frame:
    type: string
    default_value: ee_link
    read_only: true
    description: "URDF frame of the tool point (end-effector monitor, world correction)"
  controller_type:
    type: string
    default_value: vdc
    description: "control law: vdc (adaptive VDC), pd or computed_torque (the baselines)"
    validation:
      one_of<>: [[vdc, pd, computed_torque]]
  control_mode:
    type: string
    default_value: timer
    read_only: true
    description: "timer (hardware): a step every 1/control_rate s from the latest states;
      on_state (lockstep simulation): one step per new /joint_states stamp"
    validation:
      one_of<>: [[on_state, timer]]
  control_rate:
    type: double
    default_value: 66.6667
    description: "control rate [Hz], the seed's 15 ms period; in on_state mode the nominal rate"
    validation:
      bounds<>: [1.0, 5000.0]
  gain_set:
    type: string
    default_value: default
    description: "base gains: default (stable at 15 ms) or seed (the paper's gains)"
    validation:
      one_of<>: [[default, seed]]
  bandwidth:
    type: double
    default_value: 10.0
    description: "beta [1/s] of the model-scaled gains: K = beta diag(m, m, m, I_O) per body,
      k_a = beta (M_jj + J_m) per joint (docs/vdc_core.md); used for the body, platform and
      actuator gains the gain set and the parameters below leave unset (all of them with
      gain_set default, none with seed)"
    validation:
      bounds<>: [0.1, 200.0]
  friction_eps:
    type: double
    default_value: 0.3
    read_only: true
    description: "width eps [rad/s] of VDC's smoothed Coulomb column tanh(qd_r / eps), and of
      the wheel velocity observer's friction; wider buys the arm delay margin (its slope
      f_c lambda / eps is a position gain at rest) at the cost of friction compensation below
      ~eps: with f_c at its bound 0.3 is at the edge with a 12 ms arm command latency, 0.45 to
      17 ms, 0.6 to 20 ms, with 3.05 / 3.30 mm instead of 2.77 mm on the bench_tracking case
      (docs/results.md, the arm delay-margin table)"
    validation:
      bounds<>: [0.001, 10.0]
  lambda:
    type: double_array
    default_value: []
    description: "Lambda per joint [1/s] (the seed's K_p), one per joint; [] = from gain_set"
    validation:
      lower_element_bounds<>: [1.0e-06]
  body_gain:
    type: double_array
    default_value: []
    description: "K of every arm/wheel body: 1 or 6 values; [] = from gain_set"
    validation:
      lower_element_bounds<>: [0.0]
  platform_gain:
    type: double_array
    default_value: []
    description: "K of the platform: 1 or 6 values; [] = from gain_set"
    validation:
      lower_element_bounds<>: [0.0]
  actuator_gain:
    type: double_array
    default_value: []
    description: "k_a: 1 value or one per joint; [] = from gain_set"
    validation:
      lower_element_bounds<>: [0.0]
  adaptation_rate:
    type: double_array
    default_value: [0.1]
    description: "rho of the 13 inertial parameters: 1 or 13 values; [] = from gain_set (0.1;
      chosen on the faithful plant with max_payload 1.0, docs/vdc_core.md)"
    validation:
      lower_element_bounds<>: [0.0]
  actuator_adaptation_rate:
    type: double_array
    default_value: []
    description: "rho of the actuator parameters [J_m, f_v, f_c, f_0]: 1 or 4 values; [] = from
      gain_set"
    validation:
      lower_element_bounds<>: [0.0]
  adaptation_dead_zone:
    type: double_array
    default_value: [0.01, 0.03]
    description: "dead zone of the bodies' adaptation [linear m/s, angular rad/s], both > 0, or []
      for none: a body's update is scaled by max(0, 1 - 1 / |(e / d_v, u / d_w)|), e/u the
      linear/angular part of its velocity error V_r - V, so the sensor noise alone does not move
      its estimates; set it just above that noise (the seed: one MX-64 velocity step, 0.024
      rad/s; docs/vdc_core.md, \"Adaptation dead zone\")"
    validation:
      lower_element_bounds<>: [0.0]
  wheel_adaptation_dead_zone:
    type: double
    default_value: 0.01
    description: "dead zone of the wheel actuators' adaptation [rad/s]: the update acts on
      qd_r - qd less this much, and not at all below it; 0 = none (the seed: 2.5 standard
      deviations of the wheel velocity error at speed, 0.004 rad/s)"
    validation:
      bounds<>: [0.0, 10.0]
  arm_adaptation_dead_zone:
    type: double
    default_value: 0.0
    description: "dead zone of the arm actuators' adaptation [rad/s or m/s], as
      wheel_adaptation_dead_zone; 0 = none (the seed's arm actuators adapt on every error: their
      integral action holds the tool against the MX-64's friction)"
    validation:
      bounds<>: [0.0, 10.0]
  adaptation_enabled:
    type: bool
    default_value: true
    description: "adapt the parameter estimates"
  parameter_bounds:
    type: double
    default_value: 0.5
    read_only: true
    description: "relative half-width of the estimate bounds: the estimates stay within nominal x
      [0.5, 1.5] at 0.5"
    validation:
      bounds<>: [0.01, 0.99]
  max_payload:
    type: double
    default_value: 1.0
    read_only: true
    description: "unknown payload at ee_frame that the adaptation allows [kg]: the tool body's
      estimates stay in the set of bodies a point mass up to this makes (its inertia grows only
      with its mass, docs/vdc_core.md, \"Unknown payload\"); 1.0 = the arm's rated payload"
    validation:
      bounds<>: [0.0, 100.0]
  pd_kp:
    type: double_array
    default_value: []
    description: "pd: stiffness [N m/rad], 1 value or one per joint; [] = w^2 M_ii (w = 20 rad/s,
      nominal inertia)"
    validation:
      lower_element_bounds<>: [0.0]
  pd_kd:
    type: double_array
    default_value: []
    description: "pd: damping [N m s/rad], 1 value or one per joint; [] = 2 w M_ii"
    validation:
      lower_element_bounds<>: [0.0]
  pd_gravity_compensation:
    type: bool
    default_value: true
    description: "pd: add the nominal gravity torque"
  pd_friction_compensation:
    type: bool
    default_value: false
    description: "pd: add the nominal joint friction torque"
  ct_kp:
    type: double_array
    default_value: []
    description: "computed_torque: Kp [1/s^2], 1 value or one per joint; [] = 100 (w^2)"
    validation:
      lower_element_bounds<>: [0.0]
  ct_kd:
    type: double_array
    default_value: []
    description: "computed_torque: Kd [1/s], 1 value or one per joint; [] = 20 (2 w)"
    validation:
      lower_element_bounds<>: [0.0]
  effort_limits:
    type: double_array
    default_value: []
    description: "saturation per joint [N m]; [] = the URDF's <limit effort>"
    validation:
      lower_element_bounds<>: [0.0]
  input_timeout:
    type: double
    default_value: 0.1
    description: "states older than this [s] are stale: zero wheel effort and the arm held at its
      static torque (gravity) of its last pose, without feedback (if only the wheels are stale:
      zero wheel effort and the arm held with feedback); by their stamps, and in timer mode by
      the wall clock too (in on_state mode the plant waits for each answer: stamps only)"
    validation:
      bounds<>: [0.001, 10.0]
  future_tolerance:
    type: double
    default_value: 0.02
    description: "a state stamped further ahead of the clock than this [s] is stale"
    validation:
      bounds<>: [0.0, 10.0]
  blend_time:
    type: double
    default_value: 1.0
    description: "shortest blend from the tracked reference into a new trajectory [s]"
    validation:
      bounds<>: [0.0, 60.0]
  blend_velocity:
    type: double
    default_value: 0.5
    description: "largest joint speed the blend itself may ask for [rad/s]"
    validation:
      bounds<>: [0.001, 100.0]
  limit_margin:
    type: double
    default_value: 0.02
    description: "adaptation freezes while a joint is this close to a position limit [rad or m]"
    validation:
      bounds<>: [0.0, 1.0]
  predict_states:
    type: bool
    default_value: true
    description: "carry each joint's sample to the control instant with its sampled velocity, q +
      qd age, the age clipped to [0, one control period] (the drivers sample at their own
      rates); with the wheel velocity observer the wheels' rates too, by its model with the
      torques in force"
  wheel_velocity_bandwidth:
    type: double
    default_value: 10.0
    read_only: true
    description: "the wheel velocities the controller uses: 0 = the drivers' (differentiated
      encoder counts); > 0 = a model-based observer on the wheel angles and the commanded
      torques whose error decays at this rate [rad/s] (docs/vdc_controller.md, \"Wheel
      velocity\")"
    validation:
      bounds<>: [0.0, 200.0]
  world_correction:
    type: bool
    default_value: true
    description: "correct the references with the world pose on /localization/odom when it comes
      (docs/vdc_controller.md)"
  world_pose_timeout:
    type: double
    default_value: 0.5
    description: "no world pose for this long [s]: odometry only"
    validation:
      bounds<>: [0.01, 60.0]
  world_filter_time:
    type: double
    default_value: 1.0
    description: "time constant of the world <- odom estimate [s] (1 s: the localization noise
      through the correction gains was a third of the wheel torque ripple at 0.3 s; the drift
      it estimates is far slower)"
    validation:
      bounds<>: [0.0, 60.0]
  world_gains:
    type: double_array
    default_value: [2.0, 40.0, 3.0]
    description: "platform correction gains k_x [1/s], k_y [1/m^2], k_theta [1/s]"
    validation:
      element_bounds<>: [0.0, 1000.0]
      fixed_size<>: [3]
  max_arm_correction:
    type: double
    default_value: 0.05
    description: "largest tool-point correction the arm makes [m]"
    validation:
      bounds<>: [0.0, 1.0]
  odom_frame:
    type: string
    default_value: odom
    read_only: true
    description: "frame of the end-effector monitor topics"
  model_error_scale:
    type: double
    default_value: 0.0
    read_only: true
    description: "perturb the controller's nominal model by up to this relative amount
      (studies)"
    validation:
      bounds<>: [0.0, 0.9]
  model_error_seed:
    type: int
    default_value: 0
    read_only: true
    description: "seed of the model perturbation"
    validation:
      gt_eq<>: [0]
  monitor_decimation:
    type: int
    default_value: 1
    description: "publish the monitoring topics every N control steps"
    validation:
      bounds<>: [1, 100000]
