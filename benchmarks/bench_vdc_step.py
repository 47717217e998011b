"""
Time per control step of the VDC core against pin.rnea and the computed-torque baseline.

Prints a table: median and p99 per call [us] of VdcController.update (adaptation on) for the
default robot and generated fixed-base chains of 3..48 joints (mixed axes, non-DH origins, a
zero-mass link, a fixed payload), beside pin.rnea and ComputedTorqueController.update on the
same models, plus us per joint. Run: .venv/bin/python benchmarks/bench_vdc_step.py [--calls N]

With ``--cpu`` it prints instead, per model, the CPU time per call of `update` and
`inverse_dynamics` and the construction time, each the best of ``--repeats`` batches (the
minimum over batches is the least disturbed by other jobs on the machine).
"""

import argparse
import os
import sys
import time

import numpy as np
import pinocchio as pin

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
sys.path.insert(0, os.path.join(HERE, '..', 'test'))

from scenario_runs import machine  # noqa: E402
from urdf_factory import serial_arm_urdf, write_urdf  # noqa: E402
from vdc_mm_control.core.baselines import ComputedTorqueController  # noqa: E402
from vdc_mm_control.core.model import RobotModel  # noqa: E402
from vdc_mm_control.core.vdc import VdcController  # noqa: E402

URDF = os.path.join(HERE, '..', 'urdf', 'vdc_mobile_manipulator.urdf')


def timeit(fn, calls: int) -> np.ndarray:
    """Return per-call times [us] of fn() over `calls` calls (after a warm-up)."""
    for _ in range(min(200, calls)):
        fn()
    out = np.empty(calls)
    clock = time.perf_counter_ns
    for i in range(calls):
        t0 = clock()
        fn()
        out[i] = clock() - t0
    return out / 1e3


def cpu_per_call(fn, calls: int, repeats: int) -> float:
    """Return the best-of-`repeats` CPU time per call [us] of fn() over batches of `calls`."""
    for _ in range(min(200, calls)):
        fn()
    best = np.inf
    for _ in range(repeats):
        t0 = time.process_time_ns()
        for _ in range(calls):
            fn()
        best = min(best, (time.process_time_ns() - t0) / calls / 1e3)
    return best


def models():
    """Yield (name, RobotModel)."""
    yield 'default (2 wheels + 3 arm)', RobotModel.from_urdf(URDF)
    for n in (3, 6, 12, 24, 48):
        path = write_urdf(serial_arm_urdf(n, seed=n, zero_mass=(1,)))
        yield f'fixed chain {n}', RobotModel.from_urdf(
            path, base='fixed', wheel_joints=[], arm_joints=[f'arm_joint_{i}' for i in
                                                             range(1, n + 1)],
            ee_frame='arm_ee_link')


def _inputs(rng, n):
    q = rng.uniform(-1, 1, n)
    qd = rng.uniform(-1, 1, n)
    return q, qd, q + 0.01, qd + 0.02, rng.uniform(-1, 1, n)


def cpu_table(calls: int, repeats: int) -> None:
    """Print the best-of-batches CPU time per call of update and inverse_dynamics."""
    rng = np.random.default_rng(0)
    header = f"{'model':28s} {'n':>3s} {'update':>8s} {'ID':>8s} {'new':>8s}"
    print(header)
    print('-' * len(header))
    for name, m in models():
        q, qd, q_d, qd_d, qdd_d = _inputs(rng, m.n_joints)
        t0 = time.process_time()
        vdc = VdcController(m)
        t_new = (time.process_time() - t0) * 1e3
        batch = calls // max(1, m.n_joints // 6)
        t_upd = cpu_per_call(lambda: vdc.update(q, qd, q_d, qd_d, qdd_d, 0.015), batch, repeats)
        t_id = cpu_per_call(lambda: vdc.inverse_dynamics(q, qd, qdd_d), batch, repeats)
        print(f'{name:28s} {m.n_joints:3d} {t_upd:8.1f} {t_id:8.1f} {t_new:8.1f}')
    print('\nupdate (adaptation on) / ID = inverse_dynamics: CPU time per call [us], best of '
          'the batches; new = construction CPU time [ms]')


def main() -> None:
    """Run the benchmark and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--calls', type=int, default=3000)
    ap.add_argument('--cpu', action='store_true',
                    help='best-of-batches CPU time per call instead of the wall-clock table')
    ap.add_argument('--repeats', type=int, default=5)
    args = ap.parse_args()
    print(f'this machine: {machine()}')
    if args.cpu:
        cpu_table(args.calls, args.repeats)
        return
    rng = np.random.default_rng(0)
    header = (f"{'model':28s} {'n':>3s} {'VDC med':>8s} {'VDC p99':>8s} {'VDC min':>8s} "
              f"{'us/jnt':>7s} "
              f"{'ID med':>7s} {'rnea med':>8s} {'CT med':>8s} {'CT p99':>8s}")
    print(header)
    print('-' * len(header))
    for name, m in models():
        n = m.n_joints
        vdc = VdcController(m)
        q, qd, q_d, qd_d, qdd_d = _inputs(rng, n)
        t_vdc = timeit(lambda: vdc.update(q, qd, q_d, qd_d, qdd_d, 0.015), args.calls)
        t_id = timeit(lambda: vdc.inverse_dynamics(q, qd, qdd_d), args.calls)
        data = m.pin_model.createData()
        pq = m.pin_configuration(q)
        v = m.pin_velocity(qd)
        a = m.selection @ qdd_d
        t_rnea = timeit(lambda: pin.rnea(m.pin_model, data, pq, v, a), args.calls)
        ct = ComputedTorqueController(m)
        t_ct = timeit(lambda: ct.update(q, qd, q_d, qd_d, qdd_d, 0.015), args.calls)
        med = np.median(t_vdc)
        print(f'{name:28s} {n:3d} {med:8.1f} {np.percentile(t_vdc, 99):8.1f} '
              f'{t_vdc.min():8.1f} {med / n:7.1f} '
              f'{np.median(t_id):7.1f} {np.median(t_rnea):8.2f} {np.median(t_ct):8.1f} '
              f'{np.percentile(t_ct, 99):8.1f}')
    print('\ntimes in microseconds per call; VDC = VdcController.update (adaptation on), '
          'ID = inverse_dynamics, CT = ComputedTorqueController.update; us/jnt = VDC med / n')


if __name__ == '__main__':
    main()
