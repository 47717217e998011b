"""
Tracking on the seed's scenario with a wrong model: VDC (adaptive or not), PD, computed torque.

The plant is the faithful one (docs/actuators.md, docs/loop_timing.md): the MX-64 and wheel
gear motor models (rotor armature, load-dependent Stribeck friction, torque-speed envelope, the
wheel MCU's current loop), quantised sensors (encoders, servo position and velocity, the MCU's
velocity filter), and, per table, either no latency (``loop_timing: ideal``) or this robot's
bus and link timing (``loop_timing: robot``). The controller's nominal model is perturbed by up
to +-30 % (``model_error_scale``: every mass, COM coordinate, principal inertia, and every
actuator's armature, viscous and Coulomb friction, each by its own random factor) and the robot
carries a 0.5 kg payload at the tool that no controller knows about; the world pose source is
the default degraded ground truth (30 Hz, 1 mm, 1 mrad, 30 ms). Prints one table of
end-effector errors (after the first 5 s, against the simulator's ground truth) per timing and
writes the run folders under results/benchmarks/.
Run: ``.venv/bin/python benchmarks/bench_tracking.py [--quick] [--timings ideal robot]``.
"""

import argparse

from scenario_runs import machine, results_dir, run

CASES = (
    ('vdc, adaptation on', ['vdc_controller.controller_type=vdc']),
    ('vdc, adaptation off', ['vdc_controller.controller_type=vdc',
                             'vdc_controller.adaptation_enabled=false']),
    ('pd + gravity (nominal)', ['vdc_controller.controller_type=pd']),
    ('computed torque (nominal)', ['vdc_controller.controller_type=computed_torque']),
    ('vdc, seed gain set', ['vdc_controller.controller_type=vdc',
                            'vdc_controller.gain_set=seed']),
)


TIMINGS = {'ideal': 'no latency (loop_timing ideal)',
           'robot': "this robot's latencies (loop_timing robot: wheels 10 ms telemetry, "
                    '4 + 2 ms; arm 5 ms bus cycle, 2 + 2 ms)'}


def main() -> None:
    """Run the cases and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--model-error', type=float, default=0.3)
    parser.add_argument('--payload', type=float, default=0.5)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--timings', nargs='+', default=['ideal', 'robot'],
                        choices=sorted(TIMINGS))
    parser.add_argument('--cases', nargs='+', type=int, default=list(range(len(CASES))),
                        help='indices into the case list')
    parser.add_argument('--quick', action='store_true', help='10 s trajectory instead of 40 s')
    args = parser.parse_args()
    common = [f'vdc_controller.model_error_scale={args.model_error}',
              f'vdc_controller.model_error_seed={args.seed}',
              f'pybullet_sim.payload_mass={args.payload}']
    if args.quick:
        common.append('trajectory_node.duration=10.0')
    out = results_dir('tracking')
    tables = []
    for timing in args.timings:
        rows = []
        for i in args.cases:
            label, overrides = CASES[i]
            try:
                m = run(out, f'{timing}_case{i}', overrides + common
                        + [f'pybullet_sim.loop_timing={timing}'])
            except RuntimeError as exc:
                print(f'.. {timing} {label}: FAILED {str(exc).splitlines()[-1]}', flush=True)
                rows.append((label, None))
                continue
            rows.append((label, m))
            print(f'.. {timing} {label}: RMS {m["ee_rms_error_m"] * 1e3:.2f} mm', flush=True)
        tables.append((timing, rows))
    for timing, rows in tables:
        print(f'\nSeed scenario, faithful plant, {TIMINGS[timing]}; model error '
              f'+-{args.model_error:.0%} on links and actuators (seed {args.seed}), unknown '
              f'payload {args.payload} kg, 15 ms lockstep; EE errors after 5 s [mm]')
        print('| controller | RMS | max | final | RMS x/y/z | peak |tau| arm [N m] | steps/s |')
        print('|---|---|---|---|---|---|---|')
        for label, m in rows:
            if m is None:
                print(f'| {label} | failed | | | | | |')
                continue
            xyz = '/'.join(f'{v * 1e3:.1f}' for v in m['ee_rms_error_xyz_m'])
            peaks = m['effort_peak_nm']
            arm = max(v for k, v in peaks.items() if 'arm' in k)
            print(f'| {label} | {m["ee_rms_error_m"] * 1e3:.2f} | '
                  f'{m["ee_max_error_m"] * 1e3:.2f} | {m["ee_final_error_m"] * 1e3:.2f} | {xyz} '
                  f'| {arm:.2f} | {m["timing"]["control_steps_per_second"]:.0f} |')
    print(f'\nrun folders: {out}; {machine()} at the end'
          ' (the lockstep figures do not depend on it; the rates do)')


if __name__ == '__main__':
    main()
