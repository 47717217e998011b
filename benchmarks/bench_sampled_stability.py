"""
Sampled-data stability of the gain sets on this robot: the discrete-time analysis, per timing.

For every gain set (the shipped VDC gains, the seed paper's, the PD and computed-torque
baselines) and every loop timing (none; this robot's bus and link latencies; those plus the
radio time docs/loop_timing.md estimates for the Zigbee link), the loop is linearised about a
slow slide at several arm postures and the spectral radius of its monodromy matrix is computed
(:mod:`vdc_mm_control.core.sampled_stability`). Plant: the package URDF with its actuator models
(rotor armature, viscous friction; Coulomb friction has a constant sign on the slide and drops
out; at rest the plant's stiction, which would only help, is left out), the exact model in the
controller, adaptation off, no torque limits, no quantisation. The wheel velocities are those of
the shipped wheel velocity observer (``wheel_velocity_bandwidth`` 10 rad/s, the nominal = exact
model, its rate carried to the control step), except in the row that uses the drivers'
velocities.
Prints the worst posture per row and, for the seed gains, the per-joint numbers behind it; then
the arm's delay margin: the shipped VDC gains with this robot's timing but a longer arm command
latency (what a command that waits for a later bus cycle or tick sees), the Coulomb estimates
at nominal and at their adaptation bound (1.5 times), for three ``friction_eps``.
Run: ``.venv/bin/python benchmarks/bench_sampled_stability.py``.
"""

import numpy as np

from vdc_mm_control.control.factory import wheel_observer
from vdc_mm_control.core.controllers import build_controller, ControllerConfig
from vdc_mm_control.core.model import RobotModel
from vdc_mm_control.core.sampled_stability import analyse, LoopDelays, SLIDE_VELOCITY
from vdc_mm_control.params import resolve
from vdc_mm_control.resources import default_urdf
from vdc_mm_control.sim.loop_timing import GroupTiming, LoopTiming

PHYSICS_STEP = 0.001
PERIOD_STEPS = 15
#: Arm postures [rad] (wheel angles do not matter): home, the seed path's start, stretched, folded.
POSTURES = ((0.0, 0.0, 0.0), (0.0, 0.6, -1.2), (0.8, 0.2, -0.3), (-0.5, 1.2, -2.2))
#: Joint speeds linearised about [rad/s]: a slow slide (Coulomb friction's sign constant) and
#: rest (VDC's Coulomb column tanh(qd_r / eps) at its steepest: f_c lambda / eps acts as a
#: position gain). Rest is analysed for VDC only: the baselines compensate friction with the
#: measured rate, which at rest cancels the plant's own Coulomb friction, and the linearised
#: plant leaves that stiction out, so it cannot judge them there.
SLIDES = (SLIDE_VELOCITY, 0.0)
#: The row without the wheel velocity observer.
DRIVERS_VELOCITY = "vdc, shipped gains, the drivers' wheel velocity (wheel_velocity_bandwidth 0)"
GAIN_SETS = (
    ('vdc, shipped gains', ControllerConfig(adaptation_enabled=False)),
    (DRIVERS_VELOCITY, ControllerConfig(adaptation_enabled=False)),
    ('vdc, seed gains', ControllerConfig(gain_set='seed', adaptation_enabled=False)),
    ('pd + gravity', ControllerConfig(controller_type='pd')),
    ('computed torque', ControllerConfig(controller_type='computed_torque')),
    ('vdc, shipped gains with friction_eps 0.05 (the first version)',
     ControllerConfig(adaptation_enabled=False)),
)
#: friction_eps of the rows that differ from their gain set's [rad/s]
EPS = {'vdc, shipped gains with friction_eps 0.05 (the first version)': 0.05}


def controller(label: str, config: ControllerConfig, model: RobotModel):
    """Return the row's controller."""
    ctrl = build_controller(config, model)
    if label in EPS:
        from dataclasses import replace
        from vdc_mm_control.core.vdc import VdcController
        ctrl = VdcController(model, gains=replace(config.vdc_gains(), friction_eps=EPS[label]),
                             adaptation_enabled=False)
    return ctrl


def timings() -> dict:
    """Return the loop timings compared: label -> LoopTiming (None = the ideal loop)."""
    robot = LoopTiming.robot()
    radio = LoopTiming(wheel=GroupTiming(robot.wheel.sample_period, 0.009, 0.004), arm=robot.arm)
    return {'none (ideal)': None,
            'robot (wheels 10 ms, 4 + 2 ms; arm 5 ms, 2 + 2 ms)': robot,
            'robot + radio (wheels 9 + 4 ms)': radio}


def delays_of(model: RobotModel, timing) -> LoopDelays:
    """Return the analysis' delays for a LoopTiming (None: ideal)."""
    if timing is None:
        return LoopDelays.ideal(PHYSICS_STEP, PERIOD_STEPS, model.n_joints)
    steps = timing.steps(PHYSICS_STEP)
    return LoopDelays.of_groups(PHYSICS_STEP, PERIOD_STEPS, model.n_wheels, model.n_joints,
                                steps['wheel'], steps['arm'])


#: Arm command latencies of the delay-margin table [s] (the robot's sample-to-actuation
#: latency is 5-15 ms, docs/loop_timing.md).
ARM_LATENCIES = (0.002, 0.007, 0.012, 0.017, 0.022)
#: friction_eps [rad/s] and f_c scale of the delay-margin table.
MARGIN_EPS = (0.3, 0.45, 0.6)
COULOMB_SCALES = (1.0, 1.5)


def delay_margin(model: RobotModel, observer) -> None:
    """Print the arm delay-margin table (radius per period, worst posture and slide)."""
    from dataclasses import replace
    from vdc_mm_control.core.vdc import VdcController
    base = ControllerConfig(adaptation_enabled=False).vdc_gains()
    robot = LoopTiming.robot()
    print('\nArm delay margin: shipped VDC gains, adaptation off, the robot timing with the arm '
          'command latency below, radius per period (worst of the postures, sliding and at '
          'rest; > 1 unstable)')
    print('| friction_eps [rad/s] | f_c | ' + ' | '.join(
        f'{lat * 1e3:.0f} ms' for lat in ARM_LATENCIES) + ' |')
    print('|---|---|' + '---|' * len(ARM_LATENCIES))
    for eps in MARGIN_EPS:
        for scale in COULOMB_SCALES:
            ctrl = VdcController(model, gains=replace(base, friction_eps=eps),
                                 adaptation_enabled=False)
            ctrl.scale_estimates('/f_c', scale)
            cells = []
            for lat in ARM_LATENCIES:
                timing = LoopTiming(wheel=robot.wheel, arm=GroupTiming(
                    robot.arm.sample_period, robot.arm.state_latency, lat))
                worst = max((analyse(model, ctrl.update, delays_of(model, timing),
                                     [0.0] * model.n_wheels + list(p), slide=v,
                                     observer=observer)
                             for p in POSTURES for v in SLIDES), key=lambda r: r.radius)
                cells.append(f'{worst.radius:.3f}' + ('' if worst.stable else
                                                      f' ({worst.frequency:.1f} Hz)'))
            print(f'| {eps:g} | x{scale:g} | ' + ' | '.join(cells) + ' |')


def main() -> None:
    """Print the tables."""
    model = RobotModel.from_urdf(default_urdf(), actuators='auto')
    names = model.joint_names
    t = PHYSICS_STEP * PERIOD_STEPS
    print(f'Sampled-data stability, package robot with its actuator models, exact model, '
          f'adaptation off, T = {t * 1e3:.0f} ms, worst of {len(POSTURES)} arm postures, each '
          'sliding and (VDC) at rest')
    print('| gain set | loop timing | radius per period | slowest mode [1/s] | its frequency '
          '[Hz] | its joint | where | verdict |')
    print('|---|---|---|---|---|---|---|---|')
    shipped = wheel_observer(resolve('vdc_controller', []), model)
    for label, config in GAIN_SETS:
        ctrl = controller(label, config, model)
        obs = None if label == DRIVERS_VELOCITY else shipped
        for tlabel, timing in timings().items():
            results = [(analyse(model, ctrl.update, delays_of(model, timing),
                                [0.0] * model.n_wheels + list(p), slide=v, observer=obs), v)
                       for p in POSTURES for v in (SLIDES if config.controller_type == 'vdc'
                                                   else SLIDES[:1])]
            worst, v = max(results, key=lambda r: r[0].radius)
            print(f'| {label} | {tlabel} | {worst.radius:.3f} | {worst.rate:+.1f} | '
                  f'{worst.frequency:.1f} | {names[worst.joint]} | '
                  f'{"at rest" if v == 0.0 else f"sliding {v} rad/s"} | '
                  f'{"stable" if worst.stable else "UNSTABLE"} |')
    print("\nPer joint at the seed path's start posture (m_eff = 1 / (M^-1)_jj incl. armature, "
          'k_eff = -d tau_j / d qd_j = k_a + body gains + M_jj lambda_j; the sampled velocity '
          'loop alone, without delay, is stable for k_eff T / m_eff < 2)')
    print('| gain set | joint | m_eff [kg m^2] | k_eff [N m s/rad] | k_eff T / m_eff | '
          'lambda T |')
    print('|---|---|---|---|---|---|')
    q0 = [0.0] * model.n_wheels + list(POSTURES[1])
    for label, config in GAIN_SETS[:2]:
        ctrl = build_controller(config, model)
        res = analyse(model, ctrl.update, delays_of(model, None), q0)
        m_eff = 1.0 / np.diag(np.linalg.inv(res.mass))
        k_eff = -np.diag(res.kv)
        lam = ctrl.gains.resolve(model).lam
        for j, name in enumerate(names):
            print(f'| {label} | {name} | {m_eff[j]:.4f} | {k_eff[j]:.3f} | '
                  f'{k_eff[j] * t / m_eff[j]:.2f} | {lam[j] * t:.3f} |')
    delay_margin(model, shipped)


if __name__ == '__main__':
    main()
