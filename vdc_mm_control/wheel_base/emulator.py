"""
Emulated base MCU on a pseudo-terminal (protocol v1.1), with a motor and robot model.

Run it for a driver to talk to::

    python -m vdc_mm_control.wheel_base.emulator --link /tmp/ttyBASE --baud 115200

It runs :class:`~vdc_mm_control.wheel_base.firmware.Firmware` (PI loops, watchdog, flags) every
1 ms of wall-clock time against :class:`~vdc_mm_control.wheel_base.plant.BasePlant`, counts
encoder edges (x4, 12,000 counts per wheel turn), integrates the true planar pose and streams
TELEMETRY. Bytes are paced at the configured baud rate (10 bit times per byte, 8N1) in both
directions, so latency and throughput numbers mean something. It misbehaves on request
(:class:`LinkFaults`: drop, corrupt, truncate, inject garbage, delay, stop answering, go deaf) and
can be unplugged and replugged (the pty and the symlink disappear and come back).
"""

import argparse
from collections import deque
from dataclasses import dataclass, replace
import errno
import math
import os
import random
import signal
import sys
import threading
import time
from typing import Deque, Dict, List, Optional, Tuple

from vdc_mm_control.core.actuators import current_reading_ma
from vdc_mm_control.pty_link import PtyPair
from vdc_mm_control.wheel_base import protocol as p
from vdc_mm_control.wheel_base.firmware import Firmware, FirmwareDefaults
from vdc_mm_control.wheel_base.plant import BaseParams, BasePlant, default_motor, MotorParams


@dataclass(frozen=True)
class LinkFaults:
    """Misbehaviour of the emulated link/MCU; rates are probabilities in [0, 1]."""

    drop_rate: float = 0.0        # MCU->host frame lost entirely
    corrupt_rate: float = 0.0     # per MCU->host byte: one random bit flipped
    truncate_rate: float = 0.0    # MCU->host frame cut at a random point
    garbage_rate: float = 0.0     # per MCU->host frame: 1-20 random bytes inserted before it
    delay: float = 0.0            # extra MCU->host latency [s]
    rx_corrupt_rate: float = 0.0  # per host->MCU byte: one random bit flipped
    rx_drop_rate: float = 0.0     # host->MCU chunk (normally one frame) lost
    mute: bool = False            # MCU stops transmitting (telemetry and replies)
    deaf: bool = False            # MCU receives nothing (commands lost -> watchdog)


@dataclass
class EmulatorStats:
    """Counters of the emulator (host-visible behaviour)."""

    rx_bytes: int = 0
    rx_frames: int = 0
    tx_frames: int = 0
    tx_bytes: int = 0
    tx_dropped: int = 0
    tx_overruns: int = 0
    tx_skipped: int = 0
    ticks: int = 0
    late_ticks: int = 0
    replugs: int = 0


class WheelBaseEmulator:
    """
    A base MCU + motors + robot, on a pty; thread-safe API for tests and the CLI.

    baud: serial rate used for byte pacing. time_offset_us / encoder_offset: initial MCU clock
    and encoder counter values (start them near 2**32 / 2**31 to exercise wrap handling).
    motor: the wheel drives (None: the package actuator file's wheel type, ``default_motor``).
    """

    TICK = 0.001

    def __init__(self, link: Optional[str] = None, baud: int = 115200,
                 motor: Optional[MotorParams] = None, base: BaseParams = BaseParams(),
                 defaults: FirmwareDefaults = FirmwareDefaults(),
                 faults: LinkFaults = LinkFaults(), seed: int = 0, time_offset_us: int = 0,
                 encoder_offset: int = 0) -> None:
        self.link = link
        self.baud = baud
        self.byte_time = 10.0 / baud
        motor = default_motor() if motor is None else motor
        self.motor = motor
        self.base = base
        self.defaults = replace(defaults, counts_per_rev=motor.counts_per_rev)
        self._faults = faults
        self._rng = random.Random(seed)
        self._lock = threading.RLock()
        self.stats = EmulatorStats()
        self.plant = BasePlant(motor, base)
        self.firmware = Firmware(self.defaults, time_us=time_offset_us,
                                 encoder_offset=encoder_offset)
        self._time_offset_us = time_offset_us
        self._rx: Deque[Tuple[float, bytes]] = deque()   # (arrival time, bytes)
        self._rx_line_free = 0.0
        self._tx: Deque[Tuple[float, bytes]] = deque()   # (delivery time, bytes)
        self._tx_line_free = 0.0
        self._pty = PtyPair(link)
        self._thread: Optional[threading.Thread] = None
        self._running = False
        self._t0 = 0.0
        self._sim_time = 0.0
        self._history: Deque[Tuple[float, float, float, float]] = deque(maxlen=20000)

    # ------------------------------------------------------------------ public API
    @property
    def port(self) -> str:
        """Path the host should open (the symlink if given, else the pty slave)."""
        return self.link or self.slave_name or ''

    def start(self) -> 'WheelBaseEmulator':
        """Open the pty and start the MCU thread."""
        self._open_pty()
        self._running = True
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name='wheel_base_emulator',
                                        daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread, close the pty and remove the symlink."""
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        with self._lock:
            self._close_pty()

    def __enter__(self) -> 'WheelBaseEmulator':
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def set_faults(self, **changes) -> None:
        """Change fault settings (keyword arguments: LinkFaults fields, e.g. mute=True)."""
        with self._lock:
            self._faults = replace(self._faults, **changes)

    def clear_faults(self) -> None:
        """Return to a clean link: every fault setting back to its LinkFaults default."""
        with self._lock:
            self._faults = LinkFaults()

    @property
    def faults(self) -> LinkFaults:
        """Return the current fault settings."""
        return self._faults

    def unplug(self) -> None:
        """Close the pty (the host's reads fail) and remove the symlink."""
        with self._lock:
            self._close_pty()

    def replug(self) -> None:
        """Create a fresh pty (and symlink); the host must reopen the port."""
        with self._lock:
            if self._master is None:
                self._open_pty()
                self.stats.replugs += 1

    @property
    def plugged(self) -> bool:
        """Whether the pty exists."""
        return self._master is not None

    def reset_mcu(self) -> None:
        """Power-cycle the MCU (brown-out): clock and encoder counters restart from 0."""
        with self._lock:
            cpr = self.motor.counts_per_rev
            raw = [math.floor(a * cpr / (2.0 * math.pi)) for a in self.plant.angle]
            fw = Firmware(self.defaults, time_us=0)
            fw.enc_base = [-r for r in raw]
            fw.tx_seq = self.firmware.tx_seq
            self.firmware = fw

    def inject(self, data: bytes) -> None:
        """Put raw bytes on the MCU->host line now (e.g. a forged but CRC-valid frame)."""
        with self._lock:
            start = max(time.monotonic(), self._tx_line_free)
            self._tx_line_free = start + len(data) * self.byte_time
            self._tx.append((self._tx_line_free, bytes(data)))

    def forged_telemetry(self, enc_offset: int) -> bytes:
        """Return a CRC-valid TELEMETRY frame of the current state with counts shifted."""
        with self._lock:
            t = self.firmware.telemetry()
            wrap = (lambda v: (v + 2**31) % 2**32 - 2**31)
            t = replace(t, enc_right=wrap(t.enc_right + enc_offset),
                        enc_left=wrap(t.enc_left - enc_offset))
            return p.encode(t, self.firmware.next_seq())

    def set_estop_input(self, active: bool) -> None:
        """Drive the MCU's hardware e-stop input."""
        with self._lock:
            self.firmware.estop_input = active

    def true_pose(self) -> Tuple[float, float, float]:
        """Return the true pose (x, y, yaw) of the axle midpoint in the start frame [m, m, rad]."""
        with self._lock:
            return self.plant.x, self.plant.y, self.plant.yaw

    def snapshot(self) -> Dict[str, object]:
        """Consistent copy of the emulator state (for tests)."""
        with self._lock:
            fw = self.firmware
            return {
                'sim_time': self._sim_time, 'mcu_time_us': fw.time_us,
                'pose': (self.plant.x, self.plant.y, self.plant.yaw),
                'wheel_angle': tuple(self.plant.angle), 'wheel_omega': tuple(self.plant.omega),
                'current': tuple(self.plant.current), 'vbat': self.plant.vbat,
                'mode': fw.mode, 'setpoint': tuple(fw.setpoint), 'duty': tuple(fw.duty),
                'watchdog_tripped': fw.watchdog_tripped, 'watchdog_trips': fw.watchdog_trips,
                'configured': fw.configured, 'rx_errors': fw.rx_errors,
                'accepted': fw.accepted, 'last_seq': fw.last_seq,
                'watchdog_ms': fw.watchdog_ms, 'current_limit_ma': fw.current_limit_ma,
                'current_gains': (fw.current_pi[0].kp, fw.current_pi[0].ki),
                'telemetry_period_ms': fw.telemetry_period_ms,
            }

    def history(self) -> List[Tuple[float, float, float, float]]:
        """Recent true poses as (MCU time [s], x, y, yaw), one per telemetry sample."""
        with self._lock:
            return list(self._history)

    # ------------------------------------------------------------------ pty handling
    def _open_pty(self) -> None:
        # The MCU's receiver is not reset (a replug does not reset the MCU): a frame cut by the
        # unplug is discarded by its partial-frame timeout (doc §1).
        self._pty.open()
        self._rx.clear()
        self._tx.clear()

    def _close_pty(self) -> None:
        self._pty.close()
        self._rx.clear()
        self._tx.clear()

    @property
    def _master(self) -> Optional[int]:
        return self._pty.master

    @property
    def slave_name(self) -> Optional[str]:
        """Return the pty slave device (what the symlink points at)."""
        return self._pty.slave_name

    # ------------------------------------------------------------------ MCU loop
    def _tx_backlogged(self) -> bool:
        """
        Whether a TELEMETRY sample must be skipped now (doc §8.1).

        The MCU's UART buffer holds the frame being sent plus one more: a sample that would have
        to wait longer than its own transmission time is skipped before it is built, so it takes
        no sequence number and clears no per-period flags.
        """
        backlog = self._tx_line_free - (self._t0 + self._sim_time)
        return backlog > p.wire_size(p.Telemetry) * self.byte_time

    def _send(self, msg: p.Message) -> None:
        """Queue a frame for transmission at the current simulated time."""
        f = self._faults
        ready = self._t0 + self._sim_time
        frame = p.encode(msg, self.firmware.next_seq())
        if f.mute or self._master is None:
            return
        if f.drop_rate and self._rng.random() < f.drop_rate:
            self.stats.tx_dropped += 1
            return
        data = bytearray(frame)
        if f.truncate_rate and self._rng.random() < f.truncate_rate:
            del data[self._rng.randrange(1, len(data)):]
        if f.corrupt_rate:
            for i in range(len(data)):
                if self._rng.random() < f.corrupt_rate:
                    data[i] ^= 1 << self._rng.randrange(8)
        if f.garbage_rate and self._rng.random() < f.garbage_rate:
            junk = bytes(self._rng.randrange(256) for _ in range(self._rng.randrange(1, 21)))
            data[0:0] = junk
        start = max(ready, self._tx_line_free)
        self._tx_line_free = start + len(data) * self.byte_time
        self._tx.append((self._tx_line_free + f.delay, bytes(data)))
        self.stats.tx_frames += 1

    def _read_rx(self, now: float) -> None:
        if self._master is None:
            return
        try:
            data = os.read(self._master, 4096)
        except BlockingIOError:
            return
        except OSError as exc:
            if exc.errno in (errno.EIO, errno.EAGAIN):
                return
            raise
        if not data:
            return
        f = self._faults
        self.stats.rx_bytes += len(data)
        if f.deaf:
            return
        if f.rx_corrupt_rate:
            buf = bytearray(data)
            for i in range(len(buf)):
                if self._rng.random() < f.rx_corrupt_rate:
                    buf[i] ^= 1 << self._rng.randrange(8)
            data = bytes(buf)
        # Pace: each byte occupies the line for one byte time after the previous one.
        start = max(now, self._rx_line_free)
        self._rx_line_free = start + len(data) * self.byte_time
        if f.rx_drop_rate and self._rng.random() < f.rx_drop_rate:
            return  # the whole chunk (normally one frame) is lost on the radio
        self._rx.append((self._rx_line_free, data))

    def _deliver_rx(self, t: float) -> None:
        while self._rx and self._rx[0][0] <= t:
            _, data = self._rx.popleft()
            fw = self.firmware
            ok = fw.parser.stats.frames_ok
            for reply in fw.receive(data):
                self._send(reply)
            self.stats.rx_frames += fw.parser.stats.frames_ok - ok

    def _write_tx(self, now: float) -> None:
        while self._tx and self._tx[0][0] <= now:
            _, data = self._tx.popleft()
            if self._master is None:
                continue
            try:
                os.write(self._master, data)
                self.stats.tx_bytes += len(data)
            except (BlockingIOError, OSError):
                self.stats.tx_overruns += 1

    def _tick(self) -> None:
        plant, fw = self.plant, self.firmware
        cpr = self.motor.counts_per_rev
        raw = tuple(math.floor(a * cpr / (2.0 * math.pi)) for a in plant.angle)
        m = self.motor
        cur = tuple(current_reading_ma(i, d * 1e-3, plant.vbat, m.inductance,
                                       m.current_sense_resolution * 1000.0, m.pwm_frequency,
                                       m.current_samples)
                    for i, d in zip(plant.current, fw.duty))
        pose = (plant.x, plant.y, plant.yaw)  # at the instant the sensors are sampled
        duty = fw.tick(raw, cur, int(round(plant.vbat * 1000.0)))
        plant.step(self.TICK, (duty[0] / 1000.0, duty[1] / 1000.0))
        self._sim_time += self.TICK
        self.stats.ticks += 1
        if fw.telemetry_due:
            self._history.append((fw.time_us * 1e-6,) + pose)
            if self._tx_backlogged():
                self.stats.tx_skipped += 1
            else:
                self._send(fw.telemetry())

    def _run(self) -> None:
        import select
        while self._running:
            now = time.monotonic()
            with self._lock:
                self._read_rx(now)
                behind = now - self._t0 - self._sim_time
                if behind > 0.5:  # the process was stalled: do not replay half a second
                    skip = int(behind / self.TICK) - 50
                    self._t0 += skip * self.TICK
                    self.stats.late_ticks += skip
                while self._t0 + self._sim_time + self.TICK <= now:
                    self._deliver_rx(self._t0 + self._sim_time)
                    self._tick()
                self._write_tx(now)
                master = self._master
                next_event = self._t0 + self._sim_time + self.TICK
                if self._tx:
                    next_event = min(next_event, self._tx[0][0])
            timeout = max(0.0, min(0.002, next_event - time.monotonic()))
            if master is None:
                time.sleep(timeout)
                continue
            try:
                select.select([master], [], [], timeout)
            except (OSError, ValueError):
                time.sleep(timeout)


def main(argv: Optional[List[str]] = None) -> int:
    """Command line entry point: run the emulator until SIGINT/SIGTERM."""
    ap = argparse.ArgumentParser(description='Emulated wheel-base MCU on a pty.')
    ap.add_argument('--link', default='/tmp/ttyBASE', help='symlink to the pty slave')
    ap.add_argument('--baud', type=int, default=115200, help='paced serial rate [baud]')
    ap.add_argument('--telemetry-period', type=int, default=10, help='power-on period [ms]')
    ap.add_argument('--wheel-radius', type=float, default=BaseParams.wheel_radius)
    ap.add_argument('--wheel-separation', type=float, default=BaseParams.wheel_separation)
    ap.add_argument('--mass', type=float, default=BaseParams.mass)
    ap.add_argument('--drop', type=float, default=0.0, help='telemetry frame drop rate')
    ap.add_argument('--corrupt', type=float, default=0.0, help='per-byte bit-flip rate')
    ap.add_argument('--truncate', type=float, default=0.0, help='frame truncation rate')
    ap.add_argument('--garbage', type=float, default=0.0, help='garbage insertion rate')
    ap.add_argument('--delay', type=float, default=0.0, help='extra latency [s]')
    ap.add_argument('--rx-corrupt', type=float, default=0.0, help='host->MCU bit-flip rate')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--status-period', type=float, default=0.0,
                    help='print the true pose every N seconds (0: never)')
    args = ap.parse_args(argv)
    base = replace(BaseParams(), wheel_radius=args.wheel_radius,
                   wheel_separation=args.wheel_separation, mass=args.mass)
    faults = LinkFaults(drop_rate=args.drop, corrupt_rate=args.corrupt,
                        truncate_rate=args.truncate, garbage_rate=args.garbage,
                        delay=args.delay, rx_corrupt_rate=args.rx_corrupt)
    emu = WheelBaseEmulator(args.link, args.baud, base=base, faults=faults, seed=args.seed,
                            defaults=FirmwareDefaults(telemetry_period_ms=args.telemetry_period))
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    emu.start()
    print(f'wheel base emulator: {emu.slave_name} (link {emu.link}), {args.baud} baud',
          flush=True)
    try:
        while not stop.wait(args.status_period or 3600.0):
            if args.status_period:
                x, y, yaw = emu.true_pose()
                s = emu.snapshot()
                print(f'pose {x:.3f} {y:.3f} {yaw:.3f} mode {int(s["mode"])} '
                      f'rx {emu.stats.rx_frames} tx {emu.stats.tx_frames}', flush=True)
    finally:
        emu.stop()
    return 0


if __name__ == '__main__':
    sys.exit(main())
