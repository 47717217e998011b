# vdc_controller: the adaptive VDC controller and its baselines pd and computed_torque
# (docs/vdc_controller.md). The defaults are the seed's hardware: timer mode at the seed's 15 ms,
# adaptation bounds that allow the arm's rated 1 kg payload. The lockstep simulation
# (config/paper_scenario.yaml) sets control_mode: on_state.
#
# Generated from vdc_mm_control/params/vdc_controller.yaml by
#   python -m vdc_mm_control.tools.params --write
# Edit the spec file, not this one. Types, ranges and the merge rule of several
# files: docs/parameters.md.
vdc_controller:
  ros__parameters:
    # URDF path; '' = the package's urdf/vdc_mobile_manipulator.urdf
    robot_description_file: ''
    # URDF text (what robot_state_publisher publishes on /robot_description); when set it is
    # loaded instead of robot_description_file
    robot_description: ''
    # movable URDF joints that are neither wheels nor arm joints (gripper fingers, camera
    # tilts) to hold at locked_joint_positions; every other unlisted movable joint is held at
    # 0 or its nearest limit (docs/robot_model.md, Vendor URDFs)
    locked_joints: []
    # positions of locked_joints [rad or m], one per name; [] = 0 (or the nearest limit) for
    # each
    locked_joint_positions: []
    # wheel radius [m]; 0 = the wheel links' collision cylinders (set it for wheels whose
    # collision is a mesh)
    wheel_radius: 0.0
    # actuator models (docs/actuators.md); '' = <urdf stem>.actuators.yaml next to the URDF
    # if it exists
    actuator_file: ''
    # ignore the actuator models: the controller's nominal model has no rotor inertia and
    # only the URDF <dynamics> friction
    ideal_actuators: false
    # platform model: differential_drive, or fixed (a serial arm on a fixed base)
    base: differential_drive
    # wheel joints (right, left); [] with base: fixed
    wheel_joints: [wheel_right_joint, wheel_left_joint]
    # arm joints in chain order (base to tip)
    arm_joints: [arm_joint_1, arm_joint_2, arm_joint_3]
    # URDF frame of the tool point (end-effector monitor, world correction)
    ee_frame: ee_link
    # control law: vdc (adaptive VDC), pd or computed_torque (the baselines)
    controller_type: vdc
    # timer (hardware): a step every 1/control_rate s from the latest states; on_state
    # (lockstep simulation): one step per new /joint_states stamp
    control_mode: timer
    # control rate [Hz], the seed's 15 ms period; in on_state mode the nominal rate
    control_rate: 66.6667
    # base gains: default (stable at 15 ms) or seed (the paper's gains)
    gain_set: default
    # beta [1/s] of the model-scaled gains: K = beta diag(m, m, m, I_O) per body, k_a = beta
    # (M_jj + J_m) per joint (docs/vdc_core.md); used for the body, platform and actuator
    # gains the gain set and the parameters below leave unset (all of them with gain_set
    # default, none with seed)
    bandwidth: 10.0
    # width eps [rad/s] of VDC's smoothed Coulomb column tanh(qd_r / eps), and of the wheel
    # velocity observer's friction; wider buys the arm delay margin (its slope f_c lambda /
    # eps is a position gain at rest) at the cost of friction compensation below ~eps: with
    # f_c at its bound 0.3 is at the edge with a 12 ms arm command latency, 0.45 to 17 ms,
    # 0.6 to 20 ms, with 3.05 / 3.30 mm instead of 2.77 mm on the bench_tracking case
    # (docs/results.md, the arm delay-margin table)
    friction_eps: 0.3
    # Lambda per joint [1/s] (the seed's K_p), one per joint; [] = from gain_set
    lambda: []
    # K of every arm/wheel body: 1 or 6 values; [] = from gain_set
    body_gain: []
    # K of the platform: 1 or 6 values; [] = from gain_set
    platform_gain: []
    # k_a: 1 value or one per joint; [] = from gain_set
    actuator_gain: []
    # rho of the 13 inertial parameters: 1 or 13 values; [] = from gain_set (0.1; chosen on
    # the faithful plant with max_payload 1.0, docs/vdc_core.md)
    adaptation_rate: [0.1]
    # rho of the actuator parameters [J_m, f_v, f_c, f_0]: 1 or 4 values; [] = from gain_set
    actuator_adaptation_rate: []
    # dead zone of the bodies' adaptation [linear m/s, angular rad/s], both > 0, or [] for
    # none: a body's update is scaled by max(0, 1 - 1 / |(e / d_v, u / d_w)|), e/u the
    # linear/angular part of its velocity error V_r - V, so the sensor noise alone does not
    # move its estimates; set it just above that noise (the seed: one MX-64 velocity step,
    # 0.024 rad/s; docs/vdc_core.md, "Adaptation dead zone")
    adaptation_dead_zone: [0.01, 0.03]
    # dead zone of the wheel actuators' adaptation [rad/s]: the update acts on qd_r - qd less
    # this much, and not at all below it; 0 = none (the seed: 2.5 standard deviations of the
    # wheel velocity error at speed, 0.004 rad/s)
    wheel_adaptation_dead_zone: 0.01
    # dead zone of the arm actuators' adaptation [rad/s or m/s], as
    # wheel_adaptation_dead_zone; 0 = none (the seed's arm actuators adapt on every error:
    # their integral action holds the tool against the MX-64's friction)
    arm_adaptation_dead_zone: 0.0
    # adapt the parameter estimates
    adaptation_enabled: true
    # relative half-width of the estimate bounds: the estimates stay within nominal x [0.5,
    # 1.5] at 0.5
    parameter_bounds: 0.5
    # unknown payload at ee_frame that the adaptation allows [kg]: the tool body's estimates
    # stay in the set of bodies a point mass up to this makes (its inertia grows only with
    # its mass, docs/vdc_core.md, "Unknown payload"); 1.0 = the arm's rated payload
    max_payload: 1.0
    # pd: stiffness [N m/rad], 1 value or one per joint; [] = w^2 M_ii (w = 20 rad/s, nominal
    # inertia)
    pd_kp: []
    # pd: damping [N m s/rad], 1 value or one per joint; [] = 2 w M_ii
    pd_kd: []
    # pd: add the nominal gravity torque
    pd_gravity_compensation: true
    # pd: add the nominal joint friction torque
    pd_friction_compensation: false
    # computed_torque: Kp [1/s^2], 1 value or one per joint; [] = 100 (w^2)
    ct_kp: []
    # computed_torque: Kd [1/s], 1 value or one per joint; [] = 20 (2 w)
    ct_kd: []
    # saturation per joint [N m]; [] = the URDF's <limit effort>
    effort_limits: []
    # states older than this [s] are stale: zero wheel effort and the arm held at its static
    # torque (gravity) of its last pose, without feedback (if only the wheels are stale: zero
    # wheel effort and the arm held with feedback); by their stamps, and in timer mode by the
    # wall clock too (in on_state mode the plant waits for each answer: stamps only)
    input_timeout: 0.1
    # a state stamped further ahead of the clock than this [s] is stale
    future_tolerance: 0.02
    # shortest blend from the tracked reference into a new trajectory [s]
    blend_time: 1.0
    # largest joint speed the blend itself may ask for [rad/s]
    blend_velocity: 0.5
    # adaptation freezes while a joint is this close to a position limit [rad or m]
    limit_margin: 0.02
    # carry each joint's sample to the control instant with its sampled velocity, q + qd age,
    # the age clipped to [0, one control period] (the drivers sample at their own rates);
    # with the wheel velocity observer the wheels' rates too, by its model with the torques
    # in force
    predict_states: true
    # the wheel velocities the controller uses: 0 = the drivers' (differentiated encoder
    # counts); > 0 = a model-based observer on the wheel angles and the commanded torques
    # whose error decays at this rate [rad/s] (docs/vdc_controller.md, "Wheel velocity")
    wheel_velocity_bandwidth: 10.0
    # correct the references with the world pose on /localization/odom when it comes
    # (docs/vdc_controller.md)
    world_correction: true
    # no world pose for this long [s]: odometry only
    world_pose_timeout: 0.5
    # time constant of the world <- odom estimate [s] (1 s: the localization noise through
    # the correction gains was a third of the wheel torque ripple at 0.3 s; the drift it
    # estimates is far slower)
    world_filter_time: 1.0
    # platform correction gains k_x [1/s], k_y [1/m^2], k_theta [1/s]
    world_gains: [2.0, 40.0, 3.0]
    # largest tool-point correction the arm makes [m]
    max_arm_correction: 0.05
    # frame of the end-effector monitor topics
    odom_frame: odom
    # perturb the controller's nominal model by up to this relative amount (studies)
    model_error_scale: 0.0
    # seed of the model perturbation
    model_error_seed: 0
    # publish the monitoring topics every N control steps
    monitor_decimation: 1
