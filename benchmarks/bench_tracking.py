"""
Tracking on the seed's scenario with a wrong model: VDC (adaptive or not), PD, computed torque.

The controller's nominal model is perturbed by up to +-30 % (``model_error_scale``: every mass,
COM coordinate, principal inertia, damping and friction by its own random factor) and the
simulated robot carries a 0.5 kg payload at the tool that no controller knows about. Prints one
table of end-effector errors (after the first 5 s) and writes the run folders under
results/benchmarks/. Run: ``.venv/bin/python benchmarks/bench_tracking.py [--quick]``.
"""

import argparse

from scenario_runs import results_dir, run

CASES = (
    ('vdc, adaptation on', ['vdc_controller.controller_type=vdc']),
    ('vdc, adaptation off', ['vdc_controller.controller_type=vdc',
                             'vdc_controller.adaptation_enabled=false']),
    ('pd + gravity (nominal)', ['vdc_controller.controller_type=pd']),
    ('computed torque (nominal)', ['vdc_controller.controller_type=computed_torque']),
    ('vdc, seed gain set', ['vdc_controller.controller_type=vdc',
                            'vdc_controller.gain_set=seed']),
)


def main() -> None:
    """Run the cases and print the table."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--model-error', type=float, default=0.3)
    parser.add_argument('--payload', type=float, default=0.5)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--quick', action='store_true', help='10 s trajectory instead of 40 s')
    args = parser.parse_args()
    common = [f'vdc_controller.model_error_scale={args.model_error}',
              f'vdc_controller.model_error_seed={args.seed}',
              f'pybullet_sim.payload_mass={args.payload}']
    if args.quick:
        common.append('trajectory_node.duration=10.0')
    out = results_dir('tracking')
    rows = []
    for i, (label, overrides) in enumerate(CASES):
        m = run(out, f'case{i}', overrides + common)
        rows.append((label, m))
        print(f'.. {label}: RMS {m["ee_rms_error_m"] * 1e3:.2f} mm', flush=True)
    print(f'\nSeed scenario, model error +-{args.model_error:.0%} (seed {args.seed}), '
          f'unknown payload {args.payload} kg, 15 ms lockstep; EE errors after 5 s [mm]')
    print('| controller | RMS | max | final | RMS x/y/z | peak |tau| arm [N m] | steps/s |')
    print('|---|---|---|---|---|---|---|')
    for label, m in rows:
        xyz = '/'.join(f'{v * 1e3:.1f}' for v in m['ee_rms_error_xyz_m'])
        peaks = m['effort_peak_nm']
        arm = max(v for k, v in peaks.items() if 'arm' in k)
        print(f'| {label} | {m["ee_rms_error_m"] * 1e3:.2f} | {m["ee_max_error_m"] * 1e3:.2f} '
              f'| {m["ee_final_error_m"] * 1e3:.2f} | {xyz} | {arm:.2f} | '
              f'{m["control_steps_per_second"]:.0f} |')
    print(f'\nrun folders: {out}')


if __name__ == '__main__':
    main()
