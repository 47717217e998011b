"""
Reference model of the base MCU firmware (protocol v1.1), in the MCU's integer arithmetic.

This is what ``docs/wheel_base_protocol.md`` §4-9 specifies: the receiver (framing, the 5 ms
partial-frame timeout, the 64-byte limit, error counting), message handling, the 1 kHz current PI
loop, the 100 Hz velocity PI loop, the integrating current foldback, the velocity filter, the
watchdog, the undervoltage hysteresis, the telemetry schedule and the fault flags. It has no I/O:
:meth:`Firmware.receive` consumes received bytes (and :meth:`Firmware.handle` one decoded frame)
and returns the replies, :meth:`Firmware.tick` runs one 1 ms tick from sensor values and returns
the PWM duties, :attr:`Firmware.telemetry_due` says whether that tick is a telemetry sample and
:meth:`Firmware.telemetry` builds it.
"""

from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

from vdc_mm_control.wheel_base import protocol as p

INT32 = 1 << 32


def _wrap32(v: int) -> int:
    v %= INT32
    return v - INT32 if v >= (1 << 31) else v


def _clamp(v: int, lo: int, hi: int) -> int:
    return lo if v < lo else hi if v > hi else v


@dataclass
class FirmwareDefaults:
    """Power-on values and fixed constants (protocol doc §4.9, §4.12, §8, §9)."""

    firmware_version: int = 0x0101
    counts_per_rev: int = 12000
    current_loop_us: int = 1000
    velocity_divider: int = 10       # velocity loop every 10 current-loop ticks (100 Hz)
    telemetry_period_ms: int = 10
    watchdog_ms: int = 250
    current_limit_ma: int = 3000
    current_kp: float = 0.05         # permille per mA
    current_ki: float = 0.15         # permille per (mA tick)
    velocity_kp: float = 0.05        # permille per (count/s)
    velocity_ki: float = 0.005       # permille per (count/s velocity tick)
    undervoltage_mv: int = 10500     # UNDERVOLTAGE sets below this ...
    undervoltage_clear_mv: int = 11000   # ... and clears at or above this (hysteresis)
    foldback_shift: int = 1          # foldback integrates (excess mA) >> 1 permille per tick
    rx_timeout_us: int = 5000        # a gap longer than this discards an unfinished frame
    capabilities: int = 7            # HELLO_REPLY bits: current sensing, velocity, PWM


class McuVelocityFilter:
    """
    The base MCU's wheel velocity filter, in its integer arithmetic (wheel_base_protocol.md §8.3).

    Every MCU tick, per wheel: ``d = count - count_prev; acc += ticks_per_s * d - (acc >> 4);
    v = acc >> 4`` [counts/s] (``>>`` floors, as an arithmetic shift does): a first-order
    low-pass of the count rate, alpha = 1/16 per tick (time constant ~15.5 ms at 1 kHz).
    TELEMETRY carries ``v >> 1`` in units of 2 counts/s. The reference firmware
    (:class:`Firmware`) and the simulator (vdc_mm_control/sim/loop_timing.py) both use it.
    """

    SHIFT = 4
    #: counts/s per LSB of TELEMETRY ``vel``
    TELEMETRY_UNIT = 2

    def __init__(self, n: int, ticks_per_s: int = 1000) -> None:
        self.ticks_per_s = int(ticks_per_s)
        self.acc = [0] * n
        self._prev: Optional[List[int]] = None

    def update(self, counts: Sequence[int]) -> None:
        """Run one tick on the hardware counters ``counts`` (the first tick only stores them)."""
        if self._prev is None:
            self._prev = [int(c) for c in counts]
        tps, sh = self.ticks_per_s, self.SHIFT
        for k, c in enumerate(counts):
            c = int(c)
            self.acc[k] += tps * (c - self._prev[k]) - (self.acc[k] >> sh)
            self._prev[k] = c

    def velocity(self, k: int) -> int:
        """Return the filtered velocity of wheel k [counts/s]."""
        return self.acc[k] >> self.SHIFT

    def telemetry(self, k: int) -> int:
        """Return TELEMETRY ``vel`` of wheel k [2 counts/s] (before the int16 saturation)."""
        return self.velocity(k) >> 1


class _Pi:
    """Discrete PI, Q16.16 gains, output in permille, conditional-integration anti-windup."""

    LIMIT = 1000

    def __init__(self, kp: float, ki: float) -> None:
        self.kp = p.to_q16(kp)
        self.ki = p.to_q16(ki)
        self.integ = 0  # Q16.16 permille

    def reset(self) -> None:
        self.integ = 0

    def run(self, error: int) -> Tuple[int, bool]:
        lim = self.LIMIT << 16
        integ = _clamp(self.integ + self.ki * error, -lim, lim)
        u = (self.kp * error + integ) >> 16
        saturated = u > self.LIMIT or u < -self.LIMIT
        if not (saturated and (u > 0) == (error > 0)):
            self.integ = integ
        return _clamp(u, -self.LIMIT, self.LIMIT), saturated


class Firmware:
    """
    State machine of the MCU; time in microseconds of the MCU clock.

    The power-on values are those of the protocol (doc §4.10): ``time_us`` 0 and the encoder
    counters 0. ``time_us`` / ``encoder_offset`` other than 0 deliberately break that, so that
    tests can start the counters near their wrap points (a host must not rely on the power-on
    values, only on differences).
    """

    def __init__(self, defaults: FirmwareDefaults = FirmwareDefaults(), time_us: int = 0,
                 encoder_offset: int = 0) -> None:
        self.d = defaults
        self.time_us = time_us            # unbounded; sent modulo 2**32
        self.tick_count = 0
        self.mode = p.Mode.DISABLED
        self.configured = False
        self.watchdog_tripped = False
        self.watchdog_trips = 0
        self.watchdog_ms = defaults.watchdog_ms
        self.current_limit_ma = defaults.current_limit_ma
        self.telemetry_period_ms = defaults.telemetry_period_ms
        self.current_pi = [_Pi(defaults.current_kp, defaults.current_ki) for _ in range(2)]
        self.velocity_pi = [_Pi(defaults.velocity_kp, defaults.velocity_ki) for _ in range(2)]
        self.setpoint = [0, 0]
        self.duty = [0, 0]                # permille
        self.enc_base = [encoder_offset, encoder_offset]
        self.enc = [encoder_offset, encoder_offset]
        self._reset_encoders = False      # RESET_ENCODERS received, applied at the next tick
        self.velocity_filter = McuVelocityFilter(2, 1_000_000 // defaults.current_loop_us)
        self.velocity_pwm = [0, 0]
        self.fold = [0, 0]                # integrated current foldback [permille], signed
        self.current_ma = [0, 0]
        self.vbat_mv = 12000
        self.undervoltage = False
        self.rx_errors = 0
        self.last_seq = 0
        self.tx_seq = 0
        self.last_accept_us = time_us
        self.estop_input = False
        self._period_flags = 0
        self.accepted = 0
        self._telemetry_countdown = 1     # the first tick after reset is a telemetry sample
        self.telemetry_due = False
        self.parser = p.FrameParser(frame_timeout=defaults.rx_timeout_us,
                                    on_error=self._on_rx_error)
        self._replies: List[p.Message] = []

    # ---------------------------------------------------------------- message handling
    @property
    def inhibited(self) -> bool:
        """Motors may not be enabled (e-stop input or undervoltage)."""
        return self.estop_input or self.undervoltage

    def _accept(self, seq: int) -> None:
        self.last_seq = seq
        self.last_accept_us = self.time_us
        self.accepted += 1

    def _set_mode(self, mode: int) -> None:
        if mode != self.mode:
            self.mode = p.Mode(mode)
            self.setpoint = [0, 0]
            for pi in self.current_pi + self.velocity_pi:
                pi.reset()
            self.velocity_pwm = [0, 0]
            self.fold = [0, 0]

    def bad_frame(self) -> None:
        """Count a dropped block (COBS, CRC, runt, oversize, stale partial frame)."""
        self.rx_errors = (self.rx_errors + 1) & 0xFF
        self._period_flags |= p.Fault.RX_ERROR

    def reject(self, type_: int, seq: int, status: p.AckStatus) -> p.Ack:
        """ACK for a frame with a valid CRC that could not be decoded (unknown type, length)."""
        return p.Ack(type_ & 0xFF, seq & 0xFF, int(status))

    def _on_rx_error(self, kind: p.DecodeError, block: bytes) -> None:
        if kind in (p.DecodeError.UNKNOWN_TYPE, p.DecodeError.BAD_LENGTH):
            body = p.cobs_decode(block)  # valid COBS and CRC: answered, not counted
            status = (p.AckStatus.UNKNOWN_TYPE if kind == p.DecodeError.UNKNOWN_TYPE
                      else p.AckStatus.BAD_LENGTH)
            self._replies.append(self.reject(body[0], body[1], status))
        else:
            self.bad_frame()

    def receive(self, data: bytes) -> List[p.Message]:
        """
        Feed bytes received at the current MCU time; return the replies, in order.

        The receiver (doc §1, §9): frames end at 0x00; an unfinished frame is discarded when the
        next byte comes more than ``rx_timeout_us`` after the previous one, and a block is
        dropped once it exceeds 64 bytes; both, and every COBS/runt/CRC failure, count one rx
        error. Frames are executed in order (:meth:`handle`).
        """
        self._replies = []
        for frame in self.parser.feed(data, now=self.time_us):
            reply = self.handle(frame)
            if reply is not None:
                self._replies.append(reply)
        replies, self._replies = self._replies, []
        return replies

    def handle(self, frame: p.Frame) -> Optional[p.Message]:
        """Process one host frame; return the reply message (or None)."""
        msg, seq = frame.msg, frame.seq
        t = msg.TYPE
        status = p.AckStatus.OK
        if isinstance(msg, p.Hello):
            if msg.major != p.PROTOCOL_MAJOR:
                return p.Ack(t, seq, p.AckStatus.VERSION_MISMATCH)
            # A full switch to DISABLED (as SET_MODE DISABLED); configuration, encoders and a
            # latched WATCHDOG stay; the reply carries the values in force now (doc §4.8).
            self._accept(seq)
            self.configured = True
            self._set_mode(p.Mode.DISABLED)
            return p.HelloReply(p.PROTOCOL_MAJOR, p.PROTOCOL_MINOR, self.d.firmware_version,
                                self.d.counts_per_rev, self.d.current_loop_us,
                                self.d.current_loop_us * self.d.velocity_divider,
                                self.telemetry_period_ms, self.watchdog_ms,
                                self.current_limit_ma, self.d.capabilities)
        if isinstance(msg, (p.SetCurrent, p.SetPwm, p.SetVelocity)):
            wanted = {p.SetCurrent: p.Mode.CURRENT, p.SetPwm: p.Mode.PWM,
                      p.SetVelocity: p.Mode.VELOCITY}[type(msg)]
            if self.mode != wanted:
                return p.Ack(t, seq, p.AckStatus.WRONG_MODE)
            if isinstance(msg, p.SetVelocity) and max(abs(msg.right), abs(msg.left)) > 100000:
                return p.Ack(t, seq, p.AckStatus.BAD_VALUE)
            lim = self.current_limit_ma if isinstance(msg, p.SetCurrent) else 1000
            if isinstance(msg, p.SetVelocity):
                lim = 100000
            self.setpoint = [_clamp(msg.right, -lim, lim), _clamp(msg.left, -lim, lim)]
            self._accept(seq)
            return None
        if isinstance(msg, p.Heartbeat):
            self._accept(seq)
            return None
        if isinstance(msg, p.SetMode):
            needs = {p.Mode.PWM: p.HelloReply.CAP_PWM, p.Mode.CURRENT: p.HelloReply.CAP_CURRENT,
                     p.Mode.VELOCITY: p.HelloReply.CAP_VELOCITY}
            if msg.mode not in tuple(p.Mode) or not self.d.capabilities & needs.get(msg.mode, ~0):
                status = p.AckStatus.BAD_VALUE  # unknown, or a mode this board cannot do
            elif msg.mode != p.Mode.DISABLED and not self.configured:
                status = p.AckStatus.NOT_CONFIGURED
            elif msg.mode != p.Mode.DISABLED and self.inhibited:
                status = p.AckStatus.INHIBITED
            else:
                self._set_mode(msg.mode)
                if msg.mode != p.Mode.DISABLED:
                    self.watchdog_tripped = False
        elif isinstance(msg, p.SetGains):
            if msg.loop not in (0, 1) or msg.kp_q16 < 0 or msg.ki_q16 < 0:
                status = p.AckStatus.BAD_VALUE
            else:
                for pi in (self.current_pi if msg.loop == p.Loop.CURRENT else self.velocity_pi):
                    pi.kp, pi.ki = msg.kp_q16, msg.ki_q16
                    pi.reset()
        elif isinstance(msg, p.SetConfig):
            if not (20 <= msg.watchdog_ms <= 5000 and msg.current_limit_ma <= 5000
                    and 2 <= msg.telemetry_period_ms <= 100):
                status = p.AckStatus.BAD_VALUE
            else:
                self.watchdog_ms = msg.watchdog_ms
                self.current_limit_ma = msg.current_limit_ma
                self.telemetry_period_ms = msg.telemetry_period_ms
        elif isinstance(msg, p.ResetEncoders):
            self._reset_encoders = True  # enc_* = 0 at the next tick; the filter is untouched
        else:  # an MCU->host type sent to the MCU
            status = p.AckStatus.UNKNOWN_TYPE
        if status == p.AckStatus.OK:
            self._accept(seq)
        return p.Ack(t, seq, int(status))

    # ---------------------------------------------------------------- control loop
    def tick(self, raw_counts: Tuple[int, int], current_ma: Tuple[int, int],
             vbat_mv: int) -> Tuple[int, int]:
        """
        Advance one PI period (current_loop_us) and return the PWM duties [permille].

        raw_counts: hardware quadrature counters (unbounded ints, forward positive).
        """
        self.time_us += self.d.current_loop_us
        self.tick_count += 1
        self._telemetry_countdown -= 1
        self.telemetry_due = self._telemetry_countdown <= 0
        if self.telemetry_due:  # reloaded with the period in force now (doc §8.1)
            self._telemetry_countdown = self.telemetry_period_ms * 1000 // self.d.current_loop_us
        self.vbat_mv = vbat_mv
        if vbat_mv < self.d.undervoltage_mv:
            self.undervoltage = True
        elif vbat_mv >= self.d.undervoltage_clear_mv:
            self.undervoltage = False
        self.current_ma = list(current_ma)
        if self._reset_encoders:
            self.enc_base = [-r for r in raw_counts]
            self._reset_encoders = False
        self.velocity_filter.update(raw_counts)
        for k in (0, 1):
            self.enc[k] = _wrap32(self.enc_base[k] + raw_counts[k])
        if (self.mode != p.Mode.DISABLED
                and self.time_us - self.last_accept_us > self.watchdog_ms * 1000):
            self._set_mode(p.Mode.DISABLED)
            self.watchdog_tripped = True
            self.watchdog_trips += 1
        if self.mode != p.Mode.DISABLED and self.inhibited:
            self._set_mode(p.Mode.DISABLED)  # for good: the old mode does not come back
        duty = [0, 0]
        limit_bits = (p.Fault.CURRENT_LIMIT_R, p.Fault.CURRENT_LIMIT_L)
        sat_bits = (p.Fault.SATURATED_R, p.Fault.SATURATED_L)
        velocity_tick = self.tick_count % self.d.velocity_divider == 0
        for k in (0, 1):
            sat = False
            if self.mode == p.Mode.CURRENT:
                duty[k], sat = self.current_pi[k].run(self.setpoint[k] - current_ma[k])
                if abs(self.setpoint[k]) >= self.current_limit_ma:
                    self._period_flags |= limit_bits[k]
            elif self.mode in (p.Mode.PWM, p.Mode.VELOCITY):
                if self.mode == p.Mode.PWM:
                    duty[k] = self.setpoint[k]
                else:
                    if velocity_tick:
                        self.velocity_pwm[k], _ = self.velocity_pi[k].run(
                            self.setpoint[k] - self.velocity_filter.velocity(k))
                    duty[k] = self.velocity_pwm[k]
                self.fold[k] = self._foldback(self.fold[k], current_ma[k])
                if self.fold[k] != 0 or abs(current_ma[k]) > self.current_limit_ma:
                    self._period_flags |= limit_bits[k]
                duty[k] = _clamp(duty[k] - self.fold[k], -1000, 1000)
                sat = abs(duty[k]) >= 1000
            if sat:
                self._period_flags |= sat_bits[k]
        self.duty = duty
        return duty[0], duty[1]

    def _foldback(self, fold: int, i: int) -> int:
        """
        One tick of the integrating current foldback (doc §8.4) [permille, signed].

        Above the limit the fold grows by half the excess (in the current's direction, so the
        duty moves towards the back-EMF and the current shrinks, motoring or regenerating);
        at or below it, it decays towards 0 by half the margin.
        """
        e = abs(i) - self.current_limit_ma
        if e > 0:
            fold += (e >> self.d.foldback_shift) * (1 if i > 0 else -1)
        else:
            dec = min(abs(fold), (-e) >> self.d.foldback_shift)
            fold -= dec if fold > 0 else -dec
        return _clamp(fold, -2000, 2000)

    def velocity(self, k: int) -> int:
        """Return the filtered velocity of wheel k [counts/s]."""
        return self.velocity_filter.velocity(k)

    def telemetry(self) -> p.Telemetry:
        """Build the TELEMETRY message for the current tick and clear per-period flags."""
        flags = self._period_flags
        if self.watchdog_tripped:
            flags |= p.Fault.WATCHDOG
        if not self.configured:
            flags |= p.Fault.NOT_CONFIGURED
        if self.estop_input:
            flags |= p.Fault.ESTOP_INPUT
        if self.undervoltage:
            flags |= p.Fault.UNDERVOLTAGE
        self._period_flags = 0
        v16 = [_clamp(self.velocity_filter.telemetry(k), -32768, 32767) for k in (0, 1)]
        c16 = [_clamp(c, -32768, 32767) for c in self.current_ma]
        return p.Telemetry(self.time_us % INT32, self.enc[0], self.enc[1], v16[0], v16[1],
                           c16[0], c16[1], self.duty[0], self.duty[1],
                           _clamp(self.vbat_mv, 0, 65535), int(self.mode), int(flags),
                           self.rx_errors, self.last_seq)

    def next_seq(self) -> int:
        """Sequence number for the next transmitted frame."""
        s = self.tx_seq
        self.tx_seq = (self.tx_seq + 1) & 0xFF
        return s
