"""
Benchmark the simulator: pybullet step cost, control steps/s alone and in lockstep over DDS.

Usage::

    .venv/bin/python benchmarks/bench_sim_step.py            # everything, prints tables
    .venv/bin/python benchmarks/bench_sim_step.py --seconds 5 --periods 0.015 0.001

The physics part runs the robot with the actuator models (default: rotor flywheels, friction
capacities and the wheel current loop every physics step, solver 200 iterations / residual
1e-12) and with ``ideal_actuators`` (pybullet's 50 iterations / 1e-7), each under the same load
(wheels 0.1 N·m, a PD on the arm towards a slowly moving posture), and reports the bare
``stepSimulation`` cost of both configurations and the per-step cost of the actuator models.

The lockstep part starts ``pybullet_sim`` (lockstep: true) as a process and a minimal echo
controller in another process: for every new ``/joint_states`` stamp it publishes one command
pair (a light PD on the arm, zero on the wheels), like the real controller's ``on_state`` mode.
The echo process counts the states it answered in a wall-clock window after a warm-up. Add
``--sim-arg ideal_actuators:=true`` for the idealised plant.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if REPO not in sys.path:
    sys.path.insert(0, REPO)

from scenario_runs import machine  # noqa: E402


def _load(state, k: int):
    """Return the benchmark's efforts: wheels 0.1 N m, arm PD to a slowly moving posture."""
    import math
    q, qd = state.true_position, state.true_velocity
    target = [0.3 * math.sin(0.002 * k), 0.4 + 0.3 * math.sin(0.003 * k), 0.8]
    return [0.1, 0.1] + [max(-6.0, min(6.0, 20.0 * (t - q[i]) - 0.5 * qd[i]))
                         for i, t in zip((2, 3, 4), target)]


def bench_physics(periods, seconds: float):
    """Return rows (what, control period, us per control step, control steps/s) without ROS."""
    import pybullet as pb

    from vdc_mm_control.resources import default_urdf
    from vdc_mm_control.sim.pybullet_robot import PybulletRobot, SimConfig
    rows = []
    for ideal in (False, True):
        plant = 'ideal actuators' if ideal else 'actuator models'
        with PybulletRobot(SimConfig(default_urdf(), control_period=0.001,
                                     ideal_actuators=ideal)) as r:
            s = r.state()
            for k in range(300):                      # settle into the load first
                s = r.step(_load(s, k))
            # bare pybullet step in this configuration (constraints, contacts, solver settings)
            n = 0
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < seconds:
                for _ in range(100):
                    pb.setJointMotorControlArray(r.body, r.idx, pb.TORQUE_CONTROL,
                                                 forces=_load(s, n), physicsClientId=r.cid)
                    pb.stepSimulation(physicsClientId=r.cid)
                    n += 1
            dt = (time.perf_counter() - t0) / n
            rows.append((f'pybullet stepSimulation + TORQUE_CONTROL, {plant} (solver '
                         f'{r.solver_iterations} it.)', 0.001, dt * 1e6, 1.0 / dt))
            if not ideal:
                act = r.actuation
                n = 0
                t0 = time.perf_counter()
                while time.perf_counter() - t0 < seconds:
                    for _ in range(100):
                        qd = [x[1] for x in pb.getJointStates(r.body, r.idx,
                                                              physicsClientId=r.cid)]
                        act.step_torques(_load(s, n), qd, r.dt)
                        n += 1
                dt = (time.perf_counter() - t0) / n
                rows.append(('actuator models alone per physics step (read rates, 5 runtime '
                             'models, 2 setJointMotorControlArray)', 0.001, dt * 1e6, 1.0 / dt))
        for period in periods:
            with PybulletRobot(SimConfig(default_urdf(), control_period=period,
                                         ideal_actuators=ideal)) as r:
                s = r.state()
                for k in range(int(0.3 / period)):
                    s = r.step(_load(s, k))
                n = 0
                t0 = time.perf_counter()
                while time.perf_counter() - t0 < seconds:
                    s = r.step(_load(s, n))
                    n += 1
                dt = (time.perf_counter() - t0) / n
                rows.append((f'PybulletRobot.step (physics + sensors), {plant}', period,
                             dt * 1e6, 1.0 / dt))
    return rows


def _cpu_seconds(pid: int) -> float:
    """Return user+system CPU seconds of process ``pid`` (Linux /proc)."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def echo_main(seconds: float, warmup: float, events: bool = False, sim_pid: int = 0) -> None:
    """
    Run the echo controller; print 'RESULT steps/s states sim_s sim_cpu echo_cpu' at the end.

    CPU times are seconds of the sim process and of this process within the window.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from vdc_mm_control.ros_common import qos
    from vdc_mm_control.ros_common.messages import stamp_to_sec

    rclpy.init()
    node = Node('bench_echo_controller')
    wheel = node.create_publisher(Float64MultiArray, '/wheel_base_controller/commands',
                                  qos.COMMAND)
    arm = node.create_publisher(Float64MultiArray, '/arm_controller/commands', qos.COMMAND)
    last = [-1.0]
    count = [0]

    def on_state(msg: JointState) -> None:
        t = stamp_to_sec(msg.header.stamp)
        if t <= last[0]:
            return
        if not (wheel.get_subscription_count() and arm.get_subscription_count()):
            return   # the sim's command readers are not matched yet: the answer would be lost
        last[0] = t
        count[0] += 1
        q, qd = msg.position, msg.velocity
        wheel.publish(Float64MultiArray(data=[0.0, 0.0]))
        arm.publish(Float64MultiArray(data=[-2.0 * q[i] - 0.1 * qd[i] for i in (2, 3, 4)]))

    node.create_subscription(JointState, '/joint_states', on_state, qos.STATE_PUB)
    if events:
        from rclpy.experimental import EventsExecutor
        ex = EventsExecutor()
    else:
        ex = SingleThreadedExecutor()
    ex.add_node(node)
    deadline = time.monotonic() + 60.0
    while count[0] == 0 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    end_warm = time.monotonic() + warmup
    while time.monotonic() < end_warm:
        ex.spin_once(timeout_sec=0.05)
    c0, t0, s0 = count[0], time.monotonic(), last[0]
    cpu0, sim0 = time.process_time(), _cpu_seconds(sim_pid) if sim_pid else 0.0
    end = t0 + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    wall = time.monotonic() - t0
    cpu = time.process_time() - cpu0
    sim_cpu = _cpu_seconds(sim_pid) - sim0 if sim_pid else float('nan')
    print(f'RESULT {(count[0] - c0) / wall:.1f} {count[0] - c0} {last[0] - s0:.3f} '
          f'{sim_cpu:.4f} {cpu:.4f}', flush=True)
    node.destroy_node()
    rclpy.shutdown()


def bench_lockstep(period: float, seconds: float, warmup: float, extra=(), events=False):
    """Return (steps/s, sim seconds per wall second) of sim + echo controller processes."""
    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', '88')
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = REPO + os.pathsep + env.get('PYTHONPATH', '')
    sim_cmd = [sys.executable, '-m', 'vdc_mm_control.nodes.pybullet_sim', '--ros-args',
               '-p', 'lockstep:=true', '-p', f'control_period:={period}',
               '-p', 'lockstep_timeout:=0.1', *extra]
    import tempfile
    log = tempfile.TemporaryFile(mode='w+')
    sim = subprocess.Popen(sim_cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                           start_new_session=True)
    try:
        echo = subprocess.run([sys.executable, os.path.abspath(__file__), '--echo',
                               '--seconds', str(seconds), '--warmup', str(warmup),
                               '--sim-pid', str(sim.pid)]
                              + (['--echo-events'] if events else []),
                              env=env, capture_output=True, text=True, timeout=120)
    finally:
        sim.send_signal(signal.SIGINT)
        try:
            sim.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(sim.pid, signal.SIGKILL)
            sim.wait()
    log.seek(0)
    sim_out = log.read()
    log.close()
    line = [ln for ln in echo.stdout.splitlines() if ln.startswith('RESULT')]
    if not line or float(line[0].split()[2]) == 0:
        raise RuntimeError(f'echo controller failed:\n{echo.stdout}\n{echo.stderr}\n'
                           f'sim:\n{sim_out}')
    rate, states, sim_s, sim_cpu, echo_cpu = (float(x) for x in line[0].split()[1:])
    n = max(states, 1.0)
    return rate, sim_s / seconds, 1e6 * sim_cpu / n, 1e6 * echo_cpu / n


def main() -> None:
    """Run the benchmarks and print the tables."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument('--seconds', type=float, default=4.0)
    ap.add_argument('--warmup', type=float, default=1.0)
    ap.add_argument('--periods', type=float, nargs='+', default=[0.015, 0.001])
    ap.add_argument('--echo', action='store_true', help=argparse.SUPPRESS)
    ap.add_argument('--sim-pid', type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument('--repeat', type=int, default=1, help='lockstep runs per period')
    ap.add_argument('--no-physics', action='store_true')
    ap.add_argument('--echo-events', action='store_true',
                    help='the echo controller uses the EventsExecutor')
    ap.add_argument('--sim-arg', action='append', default=[],
                    help='extra -p name:=value for the sim (lockstep part)')
    args = ap.parse_args()
    if args.echo:
        echo_main(args.seconds, args.warmup, args.echo_events, args.sim_pid)
        return
    print(f'this machine: {machine()}')
    if not args.no_physics:
        print('\n| what | control period [s] | us per control step | control steps/s |')
        print('|---|---|---|---|')
        for what, period, us, rate in bench_physics(args.periods, min(args.seconds, 2.0)):
            print(f'| {what} | {period:g} | {us:.1f} | {rate:.0f} |')
    extra = []
    for a in args.sim_arg:
        extra += ['-p', a]
    print('\n| lockstep, sim + echo controller (2 processes, DDS) | control period [s] | '
          'control steps/s | real-time factor | sim CPU us/step | echo CPU us/step | '
          '1e6 / (sum of CPU) |')
    print('|---|---|---|---|---|---|---|')
    what = ' '.join(args.sim_arg) + (' echo:events' if args.echo_events else '')
    for period in args.periods:
        for _ in range(args.repeat):
            rate, rtf, sim_us, echo_us = bench_lockstep(period, args.seconds, args.warmup, extra,
                                                        args.echo_events)
            print(f'| pybullet_sim {what} | {period:g} | {rate:.0f} | {rtf:.2f} | {sim_us:.0f} '
                  f'| {echo_us:.0f} | {1e6 / (sim_us + echo_us):.0f} |', flush=True)


if __name__ == '__main__':
    main()
