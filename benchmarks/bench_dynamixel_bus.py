"""
Bus cycle time (one read + one goal SYNC WRITE) for 3 MX-64 against the emulator at 1 Mbps.

The emulator runs in its own process (``python -m vdc_mm_control.dynamixel.emulator``) and
models the wire (bytes x 10 / baud, the bus serialised), Return Delay Time (0 after the
driver's start-up sequence) and a 50 us firmware turnaround per reply. The bus layer
(:class:`DynamixelBus`, real dynamixel-sdk) runs here. Each row is printed beside the physical
lower bound from the bytes on the wire (hardware.md section 4), the ratio, and the bound a real
U2D2 with the FTDI latency timer at 1 ms would allow (wire + up to 1 ms for the adapter to hand
over the last reply bytes). ``--no-timing`` rows show the software cost alone (emulator replies
at once).

A second table times the switch of ``on_command_timeout: hold`` (``DynamixelBus.hold_position``
into the servos' own position control, ``resume_current_mode`` back to current / torque mode)
for one servo and for all three: under P2 the servo is limp between its Torque Enable 0 and
Torque Enable 1 writes (Operating Mode is EEPROM), which bounds the gap by the per-servo time.

Run: ``.venv/bin/python benchmarks/bench_dynamixel_bus.py [--cycles 1000] [--switches 50]``.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

from scenario_runs import machine
from vdc_mm_control.dynamixel import control_table as ct
from vdc_mm_control.dynamixel.bus import BusConfig, DynamixelBus

BAUD = 1_000_000
N = 3
TURNAROUND = 50e-6
U2D2_LATENCY = 1e-3


def wire_bytes(protocol: float, fast: bool) -> int:
    """Bytes on the wire per cycle for this driver's read block and the goal write."""
    if protocol >= 2.0:
        _layout, block = ct.p2_read_layout()
        read_inst = 14 + N
        replies = 8 + N * (block + 4) if fast else N * (11 + block)
        write = 14 + 3 * N                       # SYNC WRITE Goal Current (2 bytes each)
    else:
        block = ct.P1_READ_LENGTH
        read_inst = 7 + 3 * N                    # BULK READ
        replies = N * (6 + block)
        write = 8 + 3 * N                        # SYNC WRITE Goal Torque
    return read_inst + replies + write


def lower_bound(protocol: float, fast: bool) -> float:
    """Physical minimum of one cycle [s]: wire time + turnaround (RDT = 0)."""
    turn = TURNAROUND * (1 if fast else N)
    return wire_bytes(protocol, fast) * 10.0 / BAUD + turn


def start_emulator(protocol: float, timing: bool):
    """Start the emulator process; return (process, link)."""
    link = os.path.join(tempfile.mkdtemp(prefix='bench_dxl_'), 'ttyDXL')
    cmd = [sys.executable, '-m', 'vdc_mm_control.dynamixel.emulator', '--protocol',
           str(protocol), '--ids', '1', '2', '3', '--baudrate', str(BAUD), '--link', link,
           '--no-stdin'] + ([] if timing else ['--no-timing'])
    emu = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 10.0
    while not os.path.exists(link):
        if time.monotonic() > deadline:
            emu.terminate()
            raise RuntimeError('emulator did not start')
        time.sleep(0.05)
    return emu, link


def run_case(protocol: float, fast: bool, timing: bool, cycles: int):
    """Return the sorted cycle times [s] of one configuration."""
    emu, link = start_emulator(protocol, timing)
    try:
        bus = DynamixelBus(BusConfig(link, BAUD, protocol, (1, 2, 3), return_delay_time=0,
                                     watchdog=0.0, fast_sync_read=fast,
                                     timeout_margin_ms=20.0))
        bus.open()
        bus.initialise(torque_on=True)
        if fast and not bus.fast:
            raise RuntimeError('FAST SYNC READ probe failed')
        goals = {1: 100, 2: -100, 3: 0} if protocol >= 2.0 else {1: 100, 2: 1124, 3: 0}
        times = []
        failures = 0
        for k in range(cycles + 50):
            t0 = time.perf_counter()
            samples = bus.read_all()
            bus.write_goals(goals)
            dt = time.perf_counter() - t0
            failures += sum(not s.ok for s in samples.values())
            if k >= 50:                      # warm-up excluded
                times.append(dt)
        bus.set_torque(False)
        bus.close()
        return sorted(times), failures
    finally:
        emu.terminate()
        emu.wait(5.0)


def run_switch_case(protocol: float, timing: bool, switches: int):
    """Return {what: sorted durations [s]} of the hold / resume sequences."""
    emu, link = start_emulator(protocol, timing)
    out = {'hold, 1 servo': [], 'resume, 1 servo': [], 'hold, 3 servos': [],
           'resume, 3 servos': []}
    try:
        bus = DynamixelBus(BusConfig(link, BAUD, protocol, (1, 2, 3), return_delay_time=0,
                                     watchdog=0.1 if protocol >= 2.0 else 0.0,
                                     timeout_margin_ms=20.0))
        bus.open()
        bus.initialise(torque_on=True)
        for _ in range(switches):
            for ids, n in (([1], '1 servo'), ([1, 2, 3], '3 servos')):
                t0 = time.perf_counter()
                bus.hold_position(2.0, ids)
                t1 = time.perf_counter()
                bus.resume_current_mode(ids)
                t2 = time.perf_counter()
                out[f'hold, {n}'].append(t1 - t0)
                out[f'resume, {n}'].append(t2 - t1)
        bus.set_torque(False)
        bus.close()
        return {k: sorted(v) for k, v in out.items()}
    finally:
        emu.terminate()
        emu.wait(5.0)


def main() -> None:
    """Run every case and print the tables."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--cycles', type=int, default=1000)
    ap.add_argument('--switches', type=int, default=50)
    args = ap.parse_args()
    cases = [('P2 SYNC READ', 2.0, False), ('P2 FAST SYNC READ', 2.0, True),
             ('P1 BULK READ', 1.0, False)]
    head = ('| read | emulator | bytes/cycle | median [ms] | p99 [ms] | wire bound [ms] | '
            'ratio (median/bound) | U2D2 @1 ms bound [ms] | rate at median [Hz] | failed |')
    print(f'3 servos, {BAUD} bps, RDT 0, {args.cycles} cycles each, cycle = read + SYNC WRITE; '
          f'{machine()}')
    print(head)
    print('|' + '---|' * 10)
    for label, proto, fast in cases:
        bound = lower_bound(proto, fast)
        u2d2 = bound + U2D2_LATENCY
        for timing in (True, False):
            times, failures = run_case(proto, fast, timing, args.cycles)
            med = statistics.median(times)
            p99 = times[int(0.99 * (len(times) - 1))]
            print(f'| {label} | {"wire model" if timing else "no timing"} | '
                  f'{wire_bytes(proto, fast)} | {1e3 * med:.3f} | {1e3 * p99:.3f} | '
                  f'{1e3 * bound:.3f} | {med / bound:.2f} | {1e3 * u2d2:.3f} '
                  f'({1.0 / u2d2:.0f} Hz) | {1.0 / med:.0f} | {failures} |', flush=True)
    if args.switches <= 0:
        return
    print()
    print(f'hold / resume switch, {args.switches} repetitions, MX-64, {BAUD} bps, RDT 0 '
          '(P2: the servo is limp inside its resume and hold sequences)')
    print('| protocol | emulator | sequence | transactions | median [ms] | p99 [ms] |')
    print('|' + '---|' * 6)
    per_servo = {2.0: {'hold': 7, 'resume': 5}, 1.0: {'hold': 4, 'resume': 2}}
    for proto in (2.0, 1.0):
        for timing in (True, False):
            res = run_switch_case(proto, timing, args.switches)
            for what, times in res.items():
                kind, count = what.split(', ')
                n = per_servo[proto][kind] * int(count.split()[0])
                print(f'| P{proto:.0f} | {"wire model" if timing else "no timing"} | {what} | '
                      f'{n} | {1e3 * statistics.median(times):.2f} | '
                      f'{1e3 * times[int(0.99 * (len(times) - 1))]:.2f} |', flush=True)


if __name__ == '__main__':
    main()
