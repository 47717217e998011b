"""The MCU emulator over a real pty with real pyserial: handshake, PI loops, watchdog, faults."""

import math
import time

from hypothesis import given, settings, strategies as st
import pytest

from vdc_mm_control.wheel_base import protocol as p
from vdc_mm_control.wheel_base.emulator import WheelBaseEmulator
from vdc_mm_control.wheel_base.firmware import Firmware
from vdc_mm_control.wheel_base.link import SerialLink
from vdc_mm_control.wheel_base.plant import BasePlant


class Host:
    """A minimal host on SerialLink collecting every frame."""

    def __init__(self, port: str, baud: int = 115200) -> None:
        self.frames = []
        self.link = SerialLink(port, baud, on_frame=lambda f, *_: self.frames.append(f),
                               reconnect_period=0.05)
        self.link.start()
        assert self.wait(lambda: self.link.connected, 3.0)

    def wait(self, pred, timeout: float = 2.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if pred():
                return True
            time.sleep(0.005)
        return pred()

    def of(self, cls):
        return [f.msg for f in self.frames if isinstance(f.msg, cls)]

    def request(self, msg, timeout: float = 1.0):
        """Send msg and return the answer (ACK or HELLO_REPLY) to it."""
        n = len(self.frames)
        seq = self.link.send(msg)
        assert seq is not None

        def answer():
            for f in self.frames[n:]:
                if isinstance(f.msg, p.Ack) and f.msg.acked_seq == seq:
                    return f.msg
                if isinstance(f.msg, p.HelloReply) and isinstance(msg, p.Hello):
                    return f.msg
            return None
        assert self.wait(lambda: answer() is not None, timeout), msg
        return answer()

    def close(self) -> None:
        self.link.stop()


@pytest.fixture
def emu(tmp_path):
    e = WheelBaseEmulator(str(tmp_path / 'ttyBASE'), time_offset_us=2**32 - 500_000,
                          encoder_offset=2**31 - 3000).start()
    yield e
    e.stop()


@pytest.fixture
def host(emu):
    h = Host(emu.port)
    yield h
    h.close()


def test_handshake_and_refusals(emu, host):
    assert host.wait(lambda: len(host.of(p.Telemetry)) >= 3)
    assert host.of(p.Telemetry)[-1].faults & p.Fault.NOT_CONFIGURED
    assert host.request(p.SetMode(p.Mode.CURRENT)).status == p.AckStatus.NOT_CONFIGURED
    assert host.request(p.Hello(major=2)).status == p.AckStatus.VERSION_MISMATCH
    reply = host.request(p.Hello())
    assert isinstance(reply, p.HelloReply)
    assert reply.counts_per_rev == 12000 == emu.motor.counts_per_rev
    assert host.link.send(p.SetCurrent(100, 100)) is not None
    assert host.wait(lambda: any(a.status == p.AckStatus.WRONG_MODE for a in host.of(p.Ack)))
    assert host.request(p.SetConfig(10, 2000, 10)).status == p.AckStatus.BAD_VALUE
    assert host.request(p.SetConfig(300, 2000, 20)).status == p.AckStatus.OK
    assert host.request(p.SetMode(7)).status == p.AckStatus.BAD_VALUE
    unknown = p.encode_raw(0x42, 9, b'')
    host.link._ser.write(unknown)
    assert host.wait(lambda: any(a.acked_type == 0x42 and a.status == p.AckStatus.UNKNOWN_TYPE
                                 for a in host.of(p.Ack)))
    snap = emu.snapshot()
    assert (snap['watchdog_ms'], snap['current_limit_ma'], snap['telemetry_period_ms']) == (
        300, 2000, 20)
    emu.set_estop_input(True)
    assert host.request(p.SetMode(p.Mode.CURRENT)).status == p.AckStatus.INHIBITED
    assert host.wait(lambda: host.of(p.Telemetry)[-1].faults & p.Fault.ESTOP_INPUT)


def test_current_mode_motion_matches_motor_model_and_watchdog_stops(emu, host):
    host.request(p.Hello())
    assert host.request(p.SetMode(p.Mode.CURRENT)).status == p.AckStatus.OK
    i_ma = 150  # 0.062 N m: about 7 rad/s after 1 s, far from voltage saturation
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:
        host.link.send(p.SetCurrent(i_ma, i_ma))
        time.sleep(0.02)
    tel = [t for t in host.of(p.Telemetry) if t.mode == p.Mode.CURRENT]
    # The current loop holds the setpoint (within two ADC steps) once it has settled.
    assert all(abs(t.cur_right - i_ma) <= 20 for t in tel[10:])
    # Wheel acceleration from the motor model: (K i - tc - b w) / (Jw + m r^2 / 2), solved in
    # closed form between two telemetry samples (encoder counts and the MCU clock).
    plant = BasePlant(emu.motor, emu.base)
    m = emu.motor
    j = plant.straight_inertia
    tau = m.torque_constant * i_ma / 1000.0 - m.coulomb_friction
    a, b = tel[20], tel[-5]
    dt = ((b.time_us - a.time_us) % 2**32) * 1e-6
    k = 2 * math.pi / m.counts_per_rev
    w_inf = tau / m.viscous_friction
    w0 = a.vel_right * 2 * k
    decay = math.exp(-m.viscous_friction * dt / j)
    w1 = w_inf + (w0 - w_inf) * decay
    dphi = w_inf * dt + (w0 - w_inf) * j / m.viscous_friction * (1 - decay)
    assert b.vel_right * 2 * k == pytest.approx(w1, rel=0.03)
    enc = ((b.enc_right - a.enc_right) % 2**32) * k
    assert enc == pytest.approx(dphi, rel=0.03)
    # Counters crossed the int32 / uint32 wrap during the run (offsets near the limits).
    assert any(t.enc_right < 0 for t in tel) and any(t.enc_right > 0 for t in tel)
    # Stop sending: the MCU watchdog (250 ms) disables and the wheels brake to a stop.
    last_seq = host.link.send(p.SetCurrent(i_ma, i_ma))
    assert host.wait(lambda: host.of(p.Telemetry)[-1].faults & p.Fault.WATCHDOG, 3.0)
    tel = host.of(p.Telemetry)
    seen = next(t for t in tel if t.last_seq == last_seq)       # <= 10 ms after acceptance
    trip = next(t for t in tel if t.faults & p.Fault.WATCHDOG)  # <= 10 ms after the trip
    gap_ms = ((trip.time_us - seen.time_us) % 2**32) * 1e-3     # MCU clock, not host timing
    assert 250 - 10 <= gap_ms <= 250 + 10 + 1
    assert host.of(p.Telemetry)[-1].mode == p.Mode.DISABLED
    assert host.wait(lambda: abs(emu.snapshot()['wheel_omega'][0]) < 0.05, 5.0)
    assert emu.snapshot()['watchdog_trips'] == 1


def test_velocity_mode_reaches_setpoint(emu, host):
    host.request(p.Hello())
    host.request(p.SetMode(p.Mode.VELOCITY))
    target = 12000  # one wheel turn per second
    t_end = time.monotonic() + 2.5
    while time.monotonic() < t_end:
        host.link.send(p.SetVelocity(target, -target))
        time.sleep(0.02)
    t = host.of(p.Telemetry)[-1]
    assert t.vel_right * 2 == pytest.approx(target, rel=0.03)
    assert t.vel_left * 2 == pytest.approx(-target, rel=0.03)
    snap = emu.snapshot()
    assert snap['wheel_omega'][0] == pytest.approx(2 * math.pi, rel=0.03)


def test_faults_are_seen_by_the_host(emu, host):
    host.request(p.Hello())
    emu.set_faults(corrupt_rate=0.01, rx_corrupt_rate=0.01, garbage_rate=0.2,
                   truncate_rate=0.05, drop_rate=0.05)
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:
        host.link.send(p.Heartbeat())
        time.sleep(0.01)
    s = host.link.snapshot()
    assert s['crc_errors'] + s['cobs_errors'] > 0 and s['garbage_bytes'] > 0
    assert s['frames_lost'] > 0
    assert emu.snapshot()['rx_errors'] > 0
    emu.clear_faults()
    emu.set_faults(mute=True)
    time.sleep(0.3)  # frames queued before the mute (at most two) are delivered
    n = len(host.of(p.Telemetry))
    time.sleep(0.3)
    assert len(host.of(p.Telemetry)) == n
    assert host.link.counters.timeouts >= 1
    emu.set_faults(mute=False)
    assert host.wait(lambda: len(host.of(p.Telemetry)) > n + 3)


def test_unplug_replug(emu, host):
    assert host.wait(lambda: len(host.of(p.Telemetry)) > 2)
    emu.unplug()
    assert host.wait(lambda: not host.link.connected, 2.0)
    emu.replug()
    assert host.wait(lambda: host.link.connected, 3.0)
    n = len(host.of(p.Telemetry))
    assert host.wait(lambda: len(host.of(p.Telemetry)) > n + 5, 2.0)
    assert host.link.counters.connects == 2 and host.link.counters.read_errors >= 1


def test_baud_pacing_limits_throughput(tmp_path):
    # At 57600 baud a 2 ms telemetry period cannot be met: one 37-byte frame takes 6.4 ms.
    with WheelBaseEmulator(str(tmp_path / 'tty57'), baud=57600) as emu:
        h = Host(emu.port, 57600)
        try:
            h.request(p.Hello(), timeout=2.0)
            h.request(p.SetConfig(250, 2000, 2), timeout=2.0)
            time.sleep(0.2)
            n0 = len(h.of(p.Telemetry))
            time.sleep(1.0)
            tel = h.of(p.Telemetry)[n0:]
        finally:
            h.close()
    # Rate in MCU time (the pacing is simulated, so this does not depend on host load).
    span = ((tel[-1].time_us - tel[0].time_us) % 2**32) * 1e-6
    rate = (len(tel) - 1) / span
    bound = 57600 / 10 / p.wire_size(p.Telemetry)
    assert rate <= bound * 1.05
    assert rate > 0.5 * bound
    assert emu.stats.tx_skipped > 0


def test_firmware_pi_is_integer_and_antiwindup():
    fw = Firmware()
    fw.handle(p.Frame(0, p.Hello()))
    fw.handle(p.Frame(1, p.SetMode(p.Mode.CURRENT)))
    fw.handle(p.Frame(2, p.SetCurrent(2000, -2000)))
    # No current flows (open circuit): the output saturates and the integrator stops at the limit.
    for _ in range(200):
        duty = fw.tick((0, 0), (0, 0), 12000)
    assert duty == (1000, -1000)
    assert abs(fw.current_pi[0].integ) <= 1000 << 16
    assert all(isinstance(v, int) for v in duty)


def _host_messages():
    i16 = st.integers(-32768, 32767)
    i32 = st.integers(-2**31, 2**31 - 1)
    return st.one_of(
        st.builds(p.SetVelocity, i32, i32), st.builds(p.SetCurrent, i16, i16),
        st.builds(p.SetPwm, i16, i16), st.builds(p.SetMode, st.integers(0, 255)),
        st.builds(p.SetGains, st.integers(0, 255), i32, i32), st.just(p.ResetEncoders()),
        st.just(p.Heartbeat()), st.builds(p.Hello, st.integers(0, 255), st.integers(0, 255)),
        st.builds(p.SetConfig, st.integers(0, 65535), st.integers(0, 65535),
                  st.integers(0, 255)),
        st.builds(p.Ack, st.integers(0, 255), st.integers(0, 255), st.integers(0, 255)))


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(_host_messages(), st.integers(0, 20), st.integers(-5000, 5000)),
                max_size=30))
def test_firmware_survives_any_message_sequence(script):
    fw = Firmware()
    counts = 0
    for k, (msg, ticks, current) in enumerate(script):
        reply = fw.handle(p.Frame(k & 0xFF, msg))
        if reply is not None:
            assert isinstance(reply, (p.Ack, p.HelloReply))
            p.encode(reply, 0)  # every reply fits its wire format
        for _ in range(ticks):
            counts += 3
            duty = fw.tick((counts, -counts), (current, -current), 12000)
            assert all(isinstance(d, int) and -1000 <= d <= 1000 for d in duty)
        p.encode(fw.telemetry(), 0)
        if fw.mode != p.Mode.DISABLED:
            assert fw.configured


# ---------------------------------------------------------------------------------------------
# The answers of docs/wheel_base_protocol.md on the emulated MCU (motor model, paced link).

ADC_MA = 10000.0 / 1024.0


def _hold(host: Host, msg, seconds: float) -> None:
    """Send msg every 20 ms for seconds (feeds the watchdog)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        host.link.send(msg)
        time.sleep(0.02)


def test_power_on_values_after_an_mcu_reset(tmp_path):
    # §4.10: after a reset time_us and enc_* restart from 0 (the first sample is the first tick,
    # time_us = 1000), mode DISABLED, NOT_CONFIGURED; HELLO_REPLY shows the power-on config.
    with WheelBaseEmulator(str(tmp_path / 'tty'), time_offset_us=123_456_789,
                           encoder_offset=5000) as emu:
        host = Host(emu.port)
        try:
            host.request(p.Hello())
            assert host.request(p.SetConfig(300, 2000, 20)).status == p.AckStatus.OK
            assert host.wait(lambda: len(host.of(p.Telemetry)) > 3)
            assert host.of(p.Telemetry)[-1].enc_right == 5000
            emu.reset_mcu()

            def after():
                return [t for t in host.of(p.Telemetry) if t.time_us < 100_000_000]
            assert host.wait(lambda: len(after()) >= 2)
            first = after()[0]
            assert (first.time_us, first.enc_right, first.enc_left) == (1000, 0, 0)
            assert (first.vel_right, first.mode, first.rx_errors) == (0, p.Mode.DISABLED, 0)
            assert first.faults & p.Fault.NOT_CONFIGURED
            assert after()[1].time_us == 11000  # the power-on period, 10 ms
            reply = host.request(p.Hello())
            assert (reply.watchdog_ms, reply.current_limit_ma, reply.telemetry_period_ms) == (
                250, 3000, 10)
        finally:
            host.close()


def _w(a: p.Telemetry, b: p.Telemetry, cpr: int) -> float:
    """Mean wheel speed between two samples from the counts and the MCU clock [rad/s]."""
    dt = ((b.time_us - a.time_us) % 2**32) * 1e-6
    return ((b.enc_right - a.enc_right + 2**31) % 2**32 - 2**31) * 2 * math.pi / cpr / dt


def _bracketed(tel, pwm, motor) -> int:
    """
    Check cur_right against the armature equation i = (d Vbat - Ke N w) / R (doc §8.5).

    For each sample whose neighbours have the same duty, w at the sample lies between the mean
    speeds of the interval before and after it (the wheel decelerates monotonically); returns the
    number of samples checked.
    """
    ken = motor.ke * motor.gear_ratio
    checked = 0
    for a, b, c in zip(tel, tel[1:], tel[2:]):
        if not a.pwm_right == b.pwm_right == c.pwm_right == pwm:
            continue
        w_before, w_after = _w(a, b, motor.counts_per_rev), _w(b, c, motor.counts_per_rev)
        if w_after < 1.0:
            continue
        v = pwm / 1000.0 * b.vbat_mv / 1000.0
        i_lo = (v - ken * w_before) / motor.resistance * 1000.0 - 2 * ADC_MA
        i_hi = (v - ken * w_after) / motor.resistance * 1000.0 + 2 * ADC_MA
        assert b.cur_right < 0 < b.vel_right and b.pwm_right >= 0
        assert i_lo <= b.cur_right <= i_hi, (b, i_lo, i_hi)
        checked += 1
    return checked


def test_current_sign_while_regenerating_and_braking(emu, host):
    # §8.5: cur_* is the signed armature current (the sign of the motor torque): negative for a
    # wheel turning forward while regenerating (duty below the back-EMF) and while braking at
    # duty 0 (DISABLED), 0 at rest.
    host.request(p.Hello())
    assert host.request(p.SetMode(p.Mode.PWM)).status == p.AckStatus.OK
    _hold(host, p.SetPwm(600, 600), 1.0)  # ~12 rad/s
    n = len(host.frames)
    _hold(host, p.SetPwm(400, 400), 0.2)
    regen = [t for t in host.of(p.Telemetry)[n:] if t.mode == p.Mode.PWM]
    n = len(host.frames)
    assert host.request(p.SetMode(p.Mode.DISABLED)).status == p.AckStatus.OK
    time.sleep(0.3)
    brake = [t for t in host.of(p.Telemetry)[n:] if t.mode == p.Mode.DISABLED]
    assert _bracketed(regen, 400, emu.motor) >= 3
    assert _bracketed(brake, 0, emu.motor) >= 3
    assert host.wait(lambda: abs(emu.snapshot()['wheel_omega'][0]) < 1e-3, 5.0)
    time.sleep(0.05)
    assert host.of(p.Telemetry)[-1].cur_right == 0


def test_foldback_holds_the_current_limit_on_the_motor_model(emu, host):
    # §8.4: in PWM mode from rest at full duty (stall current 3 A) the integrating foldback
    # holds the current at the 1.0 A limit while the wheel speeds up, then lets the full duty
    # through once the back-EMF keeps the current below it.
    host.request(p.Hello())
    assert host.request(p.SetConfig(250, 1000, 10)).status == p.AckStatus.OK
    assert host.request(p.SetMode(p.Mode.PWM)).status == p.AckStatus.OK
    n = len(host.frames)
    _hold(host, p.SetPwm(1000, 1000), 0.6)
    tel = [t for t in host.of(p.Telemetry)[n:] if t.pwm_right != 0]
    limited = [t for t in tel[1:] if t.pwm_right < 1000]   # tel[0]: maybe the first tick
    assert len(limited) >= 10 and all(abs(t.cur_right - 1000) <= 2 * ADC_MA for t in limited)
    assert all(t.faults & p.Fault.CURRENT_LIMIT_R for t in limited)
    assert all(t.cur_right <= 1000 + 2 * ADC_MA for t in tel[1:])
    assert tel[-1].pwm_right == 1000 and tel[-1].cur_right < 1000


def test_skipped_telemetry_takes_no_sequence_number_and_keeps_its_flags(tmp_path):
    # §4.10 / §5: at 57600 baud a 2 ms period cannot be met; skipped samples are never built:
    # no seq gap on a clean link, time_us steps of whole periods, and a skipped period's flags
    # (here RX_ERROR of a corrupted host frame) arrive with the next TELEMETRY sent.
    bad = bytearray(p.encode(p.Heartbeat(), 1))
    bad[2] ^= 0x02
    assert 0 not in bad[:-1] and p.decode_block(bytes(bad[:-1])) == p.DecodeError.CRC
    with WheelBaseEmulator(str(tmp_path / 'tty57'), baud=57600) as emu:
        h = Host(emu.port, 57600)
        try:
            h.request(p.Hello(), timeout=2.0)
            h.request(p.SetConfig(250, 2000, 2), timeout=2.0)
            time.sleep(0.1)
            n0 = len(h.frames)
            lost0 = h.link.counters.frames_lost
            for _ in range(8):
                h.link._ser.write(bytes(bad))
                time.sleep(0.04)
            time.sleep(0.1)
            tel = [f.msg for f in h.frames[n0:] if isinstance(f.msg, p.Telemetry)]
            lost = h.link.counters.frames_lost - lost0
        finally:
            h.close()
    assert emu.stats.tx_skipped > 0 and lost == 0
    steps = [(b.time_us - a.time_us) % 2**32 for a, b in zip(tel, tel[1:])]
    assert all(s % 2000 == 0 for s in steps) and max(steps) > 2000
    changed = [b for a, b in zip(tel, tel[1:]) if b.rx_errors != a.rx_errors]
    assert len(changed) == 8 and all(t.faults & p.Fault.RX_ERROR for t in changed)


def test_stale_partial_frame_is_discarded(emu, host):
    # §1 (receiver): bytes of a frame followed by a gap > 5 ms are dropped (one rx error), so the
    # next frame is received intact instead of merging with them.
    host.request(p.Hello())
    frame = p.encode(p.SetMode(p.Mode.DISABLED), 77)
    host.link._ser.write(frame[:4])
    time.sleep(0.05)
    host.link._ser.write(frame)
    assert host.wait(lambda: any(a.acked_seq == 77 and a.status == p.AckStatus.OK
                                 for a in host.of(p.Ack)))
    assert host.wait(lambda: host.of(p.Telemetry)[-1].rx_errors == 1)
