"""
Wheel-base link: command-to-telemetry latency and throughput at 57600 and 115200 baud.

The MCU emulator runs as a separate process (``python -m vdc_mm_control.wheel_base.emulator``)
and paces every byte at the baud rate (10 bit times per byte), so the numbers include the real
serialisation time; the host side is :class:`~vdc_mm_control.wheel_base.link.SerialLink` on real
pyserial. No radio latency is modelled. Measured:

* latency: SET_CURRENT written (50 Hz) until the first TELEMETRY whose ``last_seq`` is that
  command's seq arrives; bounds from the frame sizes: min = command frame + telemetry frame
  (+ up to one 1 ms tick), mean = min + period / 2 + 0.5 ms, max = min + period + 1 ms;
* telemetry throughput at the default 10 ms period and at 2 ms (faster than the line can carry
  at either rate), against the line capacity ``baud / 10 / 37`` frames/s;
* command throughput: SET_CURRENT written as fast as possible, accepted commands per second
  (from ``last_seq``) against ``baud / 10 / 10``;
* through the session without ROS: ``WheelBaseSession`` in this process (real pyserial, no
  DDS); a torque step given to ``command()`` until a sample whose effort (from the measured motor
  current) shows it;
* end to end through ROS: the real ``wheel_base_driver`` node (subprocess); a torque step
  published on ``/wheel_base_controller/commands`` until a ``/joint_states`` message whose effort
  (from the measured motor current) shows it arrives back in this process;
* framing cost per TELEMETRY frame: COBS encode/decode with the ``cobs`` package (its C extension
  and its pure-Python fallback), a whole frame encoded (CRC, COBS) and parsed (``FrameParser``).

Run: ``.venv/bin/python benchmarks/bench_wheel_base_link.py``.
"""

import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import timeit

import cobs.cobs
from cobs.cobs import _cobs_py
from scenario_runs import machine
from vdc_mm_control.wheel_base import protocol as p
from vdc_mm_control.wheel_base.link import SerialLink
from vdc_mm_control.wheel_base.session import SessionSettings, WheelBaseSession
import yaml

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class Probe:
    """Host side: records every frame with its receive time."""

    def __init__(self, port: str, baud: int) -> None:
        self.frames = []
        self.link = SerialLink(port, baud, on_frame=self._on, reconnect_period=0.05)
        self.link.start()
        self.wait(lambda: self.link.connected, 5.0)

    def _on(self, frame, rx, _stamp) -> None:
        self.frames.append((rx, frame))

    def wait(self, pred, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if pred():
                return True
            time.sleep(0.001)
        return pred()

    def request(self, msg) -> None:
        for _ in range(20):
            n = len(self.frames)
            seq = self.link.send(msg)
            if self.wait(lambda: any(
                    isinstance(f.msg, (p.Ack, p.HelloReply)) and
                    (isinstance(f.msg, p.HelloReply) or f.msg.acked_seq == seq)
                    for _, f in self.frames[n:]), 0.2):
                return
        raise RuntimeError(f'no answer to {msg}')

    def telemetry(self, since: int = 0):
        return [(t, f.msg) for t, f in self.frames[since:] if isinstance(f.msg, p.Telemetry)]


def percentile(values, q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


def run_case(baud: int, n_latency: int = 200) -> dict:
    link = os.path.join(tempfile.mkdtemp(prefix='wb_bench_'), 'ttyBASE')
    emu = subprocess.Popen([sys.executable, '-m', 'vdc_mm_control.wheel_base.emulator',
                            '--link', link, '--baud', str(baud)], cwd=REPO,
                           stdout=subprocess.PIPE, text=True,
                           env={**os.environ, 'PYTHONPATH': REPO})
    try:
        emu.stdout.readline()
        host = Probe(link, baud)
        try:
            return measure(host, baud, n_latency)
        finally:
            host.link.stop()
    finally:
        emu.terminate()
        emu.wait(5.0)


def measure(host: Probe, baud: int, n_latency: int) -> dict:
    byte = 10.0 / baud
    t_cmd = p.wire_size(p.SetCurrent) * byte
    t_tel = p.wire_size(p.Telemetry) * byte
    period = 0.010
    host.request(p.Hello())
    host.request(p.SetMode(p.Mode.CURRENT))
    time.sleep(0.1)
    # Latency
    lat = []
    for k in range(n_latency):
        n = len(host.frames)
        t0 = time.monotonic()
        seq = host.link.send(p.SetCurrent(50 + k % 50, 50))
        host.wait(lambda: any(m.last_seq == seq for _, m in host.telemetry(n)), 0.2)
        hit = [t for t, m in host.telemetry(n) if m.last_seq == seq]
        if hit:
            lat.append(hit[0] - t0)
        time.sleep(max(0.0, 0.02 - (time.monotonic() - t0)))
    # Telemetry throughput, default period
    n0 = len(host.frames)
    time.sleep(2.0)
    tel = host.telemetry(n0)
    rate_default = (len(tel) - 1) / (tel[-1][0] - tel[0][0])
    # Telemetry throughput, 2 ms period (line-limited)
    host.request(p.SetConfig(250, 3000, 2))
    time.sleep(0.2)
    n0 = len(host.frames)
    time.sleep(2.0)
    tel = host.telemetry(n0)
    rate_fast = (len(tel) - 1) / (tel[-1][0] - tel[0][0])
    host.request(p.SetConfig(250, 3000, 10))
    # Command throughput: write back-to-back for 1 s at twice the line rate (the watchdog
    # tripped while no commands came: enable again first).
    host.request(p.SetMode(p.Mode.CURRENT))
    time.sleep(0.02)
    n0 = len(host.frames)
    cmd_bound = baud / 10.0 / p.wire_size(p.SetCurrent)
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:
        for _ in range(4):
            host.link.send(p.SetCurrent(60, 60))
        time.sleep(4.0 / (2 * cmd_bound))
    time.sleep(1.5)  # the emulator drains its paced RX backlog
    tel = host.telemetry(n0)
    accepted = 0
    first_t = last_t = None
    for (t_a, a), (t_b, b) in zip(tel, tel[1:]):
        d = (b.last_seq - a.last_seq) & 0xFF
        if d:
            accepted += d
            first_t = t_a if first_t is None else first_t
            last_t = t_b
    cmd_rate = accepted / (last_t - first_t) if accepted else 0.0
    host.request(p.SetMode(p.Mode.DISABLED))
    return {
        'baud': baud, 'n': len(lat), 'lost': n_latency - len(lat),
        'lat_min': min(lat), 'lat_p50': statistics.median(lat),
        'lat_mean': statistics.mean(lat), 'lat_p99': percentile(lat, 0.99),
        'lat_max': max(lat),
        'bound_min': t_cmd + t_tel, 'bound_mean': t_cmd + t_tel + period / 2 + 0.0005,
        'bound_max': t_cmd + t_tel + period + 0.001,
        'rate_default': rate_default, 'rate_fast': rate_fast,
        'tel_bound': baud / 10.0 / p.wire_size(p.Telemetry),
        'cmd_rate': cmd_rate, 'cmd_bound': cmd_bound,
        'load_100hz': 100 * p.wire_size(p.Telemetry) / (baud / 10.0),
    }


def _start_emulator(baud: int):
    link = os.path.join(tempfile.mkdtemp(prefix='wb_bench_'), 'ttyBASE')
    emu = subprocess.Popen([sys.executable, '-m', 'vdc_mm_control.wheel_base.emulator',
                            '--link', link, '--baud', str(baud)], cwd=REPO,
                           stdout=subprocess.PIPE, text=True,
                           env={**os.environ, 'PYTHONPATH': REPO})
    emu.stdout.readline()
    return emu, link


def _latencies(lat) -> dict:
    return {'n': len(lat), 'min': min(lat), 'p50': statistics.median(lat),
            'mean': statistics.mean(lat), 'p99': percentile(lat, 0.99), 'max': max(lat)}


def run_session_case(baud: int, steps: int = 40) -> dict:
    """Torque-step latency through WheelBaseSession in this process (no ROS)."""
    emu, link = _start_emulator(baud)
    cfg = os.path.join(REPO, 'config', 'wheel_base_driver.yaml')
    with open(cfg) as fh:
        prm = yaml.safe_load(fh)['wheel_base_driver']['ros__parameters']
    got = []
    woken = threading.Event()
    serial_link = SerialLink(link, baud, telemetry_timeout=prm['telemetry_timeout'],
                             reconnect_period=0.05)
    session = WheelBaseSession(SessionSettings.from_mapping(prm), serial_link,
                               on_sample=lambda s: got.append((time.monotonic(), s.effort[0])),
                               wake=woken.set)

    def spin(seconds: float) -> None:
        woken.wait(seconds)
        woken.clear()
        session.process()
    try:
        session.start()
        end = time.monotonic() + 10.0
        while not got and time.monotonic() < end:
            spin(0.02)
            session.service()
        lat = []
        tau = 0.05
        for k in range(steps + 5):
            sign = 1.0 if k % 2 == 0 else -1.0
            t0 = time.monotonic()
            n = len(got)
            hit = None
            next_cmd = t0
            while time.monotonic() - t0 < 0.1:
                if time.monotonic() >= next_cmd:
                    session.command([sign * tau, sign * tau])
                    next_cmd += 0.02
                spin(max(0.0, min(0.002, next_cmd - time.monotonic())))
                if hit is None:
                    for t, e in got[n:]:
                        if e * sign > 0.5 * tau:
                            hit = t - t0
                            break
            if k >= 5 and hit is not None:  # the first steps enable the motors
                lat.append(hit)
        return {'baud': baud, **_latencies(lat)}
    finally:
        session.shutdown()
        emu.terminate()
        emu.wait(5.0)


def framing_cost(n: int = 100000) -> dict:
    """Microseconds per TELEMETRY frame: COBS (C extension, pure Python), encode, parse."""
    msg = p.Telemetry(1000000, 12000, -12000, 4900, -4900, 600, -600, 443, -443, 11950, 2, 0, 0,
                      2)
    wire = p.encode(msg, 2)
    body = p.cobs_decode(wire[:-1])
    block = wire[:-1]
    parser = p.FrameParser()

    def per_call(fn) -> float:
        return timeit.timeit(fn, number=n) / n * 1e6
    return {
        'extension': cobs.cobs._using_extension,
        'c_encode': per_call(lambda: cobs.cobs.encode(body)),
        'c_decode': per_call(lambda: cobs.cobs.decode(block)),
        'py_encode': per_call(lambda: _cobs_py.encode(body)),
        'py_decode': per_call(lambda: _cobs_py.decode(block)),
        'frame_encode': per_call(lambda: p.encode(msg, 2)),
        'frame_parse': per_call(lambda: parser.feed(wire)),
    }


def run_ros_case(baud: int, steps: int = 40) -> dict:
    """Torque-step latency through the driver node (emulator and node as subprocesses)."""
    os.environ.setdefault('ROS_DOMAIN_ID', '61')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from vdc_mm_control.ros_common import qos

    link = os.path.join(tempfile.mkdtemp(prefix='wb_bench_'), 'ttyBASE')
    env = {**os.environ, 'PYTHONPATH': REPO}
    emu = subprocess.Popen([sys.executable, '-m', 'vdc_mm_control.wheel_base.emulator',
                            '--link', link, '--baud', str(baud)], cwd=REPO,
                           stdout=subprocess.PIPE, text=True, env=env)
    emu.stdout.readline()
    drv = subprocess.Popen([sys.executable, '-m', 'vdc_mm_control.nodes.wheel_base_driver',
                            '--ros-args', '--params-file',
                            os.path.join(REPO, 'config', 'wheel_base_driver.yaml'),
                            '-p', f'port:={link}', '-p', f'baudrate:={baud}'],
                           cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    rclpy.init()
    node = Node('bench_wheel_base')
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    got = []
    node.create_subscription(JointState, '/joint_states',
                             lambda m: got.append((time.monotonic(), m.effort[0])),
                             qos.STATE_PUB)
    pub = node.create_publisher(Float64MultiArray, '/wheel_base_controller/commands',
                                qos.COMMAND)
    try:
        end = time.monotonic() + 20.0
        while (not got or pub.get_subscription_count() == 0) and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        lat = []
        tau = 0.05
        for k in range(steps + 5):
            sign = 1.0 if k % 2 == 0 else -1.0
            t0 = time.monotonic()
            n = len(got)
            hit = None
            while time.monotonic() - t0 < 0.1:
                if (time.monotonic() - t0) % 0.02 < 0.005:
                    pub.publish(Float64MultiArray(data=[sign * tau, sign * tau]))
                ex.spin_once(timeout_sec=0.002)
                if hit is None:
                    for t, e in got[n:]:
                        if e * sign > 0.5 * tau:
                            hit = t - t0
                            break
            if k >= 5 and hit is not None:  # the first steps enable the motors
                lat.append(hit)
        return {'baud': baud, 'n': len(lat), 'min': min(lat), 'p50': statistics.median(lat),
                'mean': statistics.mean(lat), 'p99': percentile(lat, 0.99), 'max': max(lat)}
    finally:
        pub.publish(Float64MultiArray(data=[0.0, 0.0]))
        node.destroy_node()
        ex.shutdown()
        rclpy.try_shutdown()
        drv.send_signal(2)
        drv.wait(10.0)
        emu.terminate()
        emu.wait(5.0)


def main() -> None:
    """Run both baud rates and print the tables."""
    cost = framing_cost()
    rows = [run_case(b) for b in (57600, 115200)]
    session_rows = [run_session_case(b) for b in (57600, 115200)]
    ros_rows = [run_ros_case(b) for b in (57600, 115200)]
    print(f'\nthis machine: {machine()}')
    print('\nFraming cost per TELEMETRY frame (37 bytes on the wire) [us], this host')
    print('| COBS encode (C) | COBS decode (C) | COBS encode (pure Python) | '
          'COBS decode (pure Python) | frame encode (CRC + COBS) | frame parse (FrameParser) |')
    print('|---|---|---|---|---|---|')
    print(f"| {cost['c_encode']:.3f} | {cost['c_decode']:.3f} | {cost['py_encode']:.3f} | "
          f"{cost['py_decode']:.3f} | {cost['frame_encode']:.2f} | {cost['frame_parse']:.2f} |")
    print(f"(cobs C extension in use by the package: {cost['extension']})")
    print('\nCommand-to-telemetry latency (SET_CURRENT -> TELEMETRY with its last_seq), '
          '10 ms telemetry period [ms]')
    print('| baud | samples | min | p50 | mean | p99 | max | bound min | bound mean | bound max |')
    print('|---|---|---|---|---|---|---|---|---|---|')
    for r in rows:
        ms = {k: v * 1e3 for k, v in r.items() if k.startswith(('lat_', 'bound_'))}
        print(f"| {r['baud']} | {r['n']} (+{r['lost']} lost) | {ms['lat_min']:.2f} | "
              f"{ms['lat_p50']:.2f} | {ms['lat_mean']:.2f} | {ms['lat_p99']:.2f} | "
              f"{ms['lat_max']:.2f} | {ms['bound_min']:.2f} | {ms['bound_mean']:.2f} | "
              f"{ms['bound_max']:.2f} |")
    print('\nThroughput')
    print('| baud | telemetry @10 ms [Hz] | line load @100 Hz | telemetry @2 ms [Hz] | '
          'line bound [Hz] | commands accepted [1/s] | command bound [1/s] |')
    print('|---|---|---|---|---|---|---|')
    for r in rows:
        print(f"| {r['baud']} | {r['rate_default']:.1f} | {r['load_100hz']:.0%} | "
              f"{r['rate_fast']:.1f} | {r['tel_bound']:.1f} | {r['cmd_rate']:.0f} | "
              f"{r['cmd_bound']:.0f} |")
    print('\nThrough the session, no ROS: torque step given to WheelBaseSession.command() -> '
          'sample effort [ms]')
    print('| baud | steps | min | p50 | mean | p99 | max | link bound mean |')
    print('|---|---|---|---|---|---|---|---|')
    for r, link in zip(session_rows, rows):
        print(f"| {r['baud']} | {r['n']} | {r['min'] * 1e3:.2f} | {r['p50'] * 1e3:.2f} | "
              f"{r['mean'] * 1e3:.2f} | {r['p99'] * 1e3:.2f} | {r['max'] * 1e3:.2f} | "
              f"{link['bound_mean'] * 1e3:.2f} |")
    print('\nEnd to end through ROS: torque step on /wheel_base_controller/commands -> '
          '/joint_states effort [ms]')
    print('| baud | steps | min | p50 | mean | p99 | max | link bound mean |')
    print('|---|---|---|---|---|---|---|---|')
    for r, link in zip(ros_rows, rows):
        print(f"| {r['baud']} | {r['n']} | {r['min'] * 1e3:.2f} | {r['p50'] * 1e3:.2f} | "
              f"{r['mean'] * 1e3:.2f} | {r['p99'] * 1e3:.2f} | {r['max'] * 1e3:.2f} | "
              f"{link['bound_mean'] * 1e3:.2f} |")


if __name__ == '__main__':
    main()
