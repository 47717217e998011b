r"""
Protocol-level Dynamixel servo emulator on a pseudo-terminal (Protocol 1.0 and 2.0).

Each ID is emulated as a given model of :data:`control_table.MODELS` (MX-64 under either
protocol, XM430-W350 and XM540-W270 under Protocol 2.0): its model number, control-table
defaults (Current Limit...), current unit and datasheet torque constant. The real dynamixel-sdk
opens the pty slave (or the ``--link`` symlink to it) like a U2D2. The emulator parses
instruction packets (CRC/checksum, byte stuffing), keeps one control table per servo with the
semantics of hardware.md 3.7 (EEPROM lock, operating-mode side effect, bus watchdog, shutdown +
REBOOT), answers like a servo (error bytes, no answer for a missing ID), models wire time
(bytes * 10 / baud), Return Delay Time and firmware turnaround, and runs a motor model
``J*qdd = Kt*I + tau_load - b*qd`` so current produces motion. In the position modes (P2
Operating Mode 3, 4, 5; P1 with Torque Ctrl Mode Enable 0) the servo's own position loop is
modelled as ``I = clamp(kp*(q_goal - q) - kd*qd, +-I_max)`` with ``I_max`` = Goal Current in
mode 5, Current Limit in modes 3/4 and Torque Limit x 4.5 mA on P1 (an idealisation of the
firmware's PID, see docs/dynamixel_arm_driver.md). Faults on request: dropped or corrupted
replies, hardware errors, unplug/replug of the adapter, servo power cycles, a load torque.

Run it::

    python -m vdc_mm_control.dynamixel.emulator --protocol 2.0 --ids 1 2 3 \
        --models MX-64 MX-64 XM430-W350 --link /tmp/ttyDXL

then type ``help`` for the fault-injection commands.
"""

from __future__ import annotations

import argparse
from collections import deque
from dataclasses import dataclass
import math
import os
import select
import sys
import threading
import time
from typing import Deque, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

from vdc_mm_control.dynamixel import control_table as ct
from vdc_mm_control.dynamixel import conversions as cv
from vdc_mm_control.dynamixel import packets as pk
from vdc_mm_control.pty_link import PtyPair

INST_PING = 0x01
INST_READ = 0x02
INST_WRITE = 0x03
INST_REBOOT = 0x08
INST_SYNC_READ = 0x82
INST_SYNC_WRITE = 0x83
INST_FAST_SYNC_READ = 0x8A
INST_BULK_READ = 0x92
INST_BULK_WRITE = 0x93


@dataclass
class MotorModel:
    """
    Output-side motor parameters: J*qdd = Kt*I + tau_load - b*qd.

    Fields:
        torque_constant: Kt in N·m/A.
        inertia: J in kg·m^2 (rotor through the gearbox plus link).
        damping: b in N·m·s/rad (must be > 0).
        stall_torque: N·m, only used to scale P1 Present Load.
        hold_kp: stiffness of the emulated position loop [A/rad].
        hold_kd: damping of the emulated position loop [A·s/rad].
    """

    torque_constant: float = 1.463
    inertia: float = 0.02
    damping: float = 0.5
    stall_torque: float = 6.0
    hold_kp: float = ct.HOLD_KP
    hold_kd: float = ct.HOLD_KD

    @classmethod
    def of(cls, model: ct.ServoModel, **over: float) -> 'MotorModel':
        """Motor with ``model``'s datasheet torque constant and stall torque."""
        kw = {'torque_constant': model.torque_constant, 'stall_torque': model.stall_torque}
        kw.update(over)
        return cls(**kw)


#: Longest step of the position-loop integration [s] (the loop is sampled, see _integrate).
_POSITION_LOOP_STEP = 0.5e-3


class Servo:
    """One emulated servo of a given model: control table memory, semantics, motor state."""

    def __init__(self, protocol: float, dxl_id: int, motor: Optional[MotorModel] = None,
                 firmware: int = 41, initial_position: float = 0.0,
                 model: Union[str, ct.ServoModel] = ct.DEFAULT_MODEL) -> None:
        """Create a servo in its power-up state (angle ``initial_position`` rad)."""
        self.protocol = protocol
        self.p2 = protocol >= 2.0
        self.model = model if isinstance(model, ct.ServoModel) else ct.model(model, protocol)
        if self.model.protocol != (2.0 if self.p2 else 1.0):
            raise ValueError(f'{self.model.name} is a Protocol {self.model.protocol} model')
        self.items = self.model.items
        self.current_unit = self.model.current_unit_a
        self.velocity_unit = self.model.velocity_unit_rpm
        self.by_name = {it.name: it for it in self.items}
        self.addr_item: Dict[int, ct.Item] = {}
        for it in self.items:
            for k in range(it.size):
                self.addr_item[it.addr + k] = it
        self.mem = bytearray(ct.P2_TABLE_SIZE if self.p2 else ct.P1_TABLE_SIZE)
        self.motor = motor if motor is not None else MotorModel.of(self.model)
        self.firmware = firmware
        self.theta = initial_position      # rad, continuous
        self.omega = 0.0                   # rad/s
        self.amps = 0.0                    # A, actual motor current
        self.load_torque = 0.0             # N·m, external torque on the output (e.g. gravity)
        self.t = time.monotonic()
        self.last_instruction = self.t
        self.booting_until = 0.0
        self.present = True
        self.frozen = False                # True: present_* items are left as they are
        self.p1_error = 0                  # P1 status error bits (persistent faults)
        self.alert = False                 # P2 Alert (shutdown happened, needs REBOOT)
        self.reset_table(eeprom=True)
        self.set_item('id', dxl_id)

    # --- memory ---------------------------------------------------------------------------
    def reset_table(self, eeprom: bool) -> None:
        """Load defaults: RAM only (reboot) or everything (power-up)."""
        for it in self.items:
            if it.eeprom and not eeprom:
                continue
            if it.default is not None:
                self._store(it.addr, it.size, it.default)
        if self.p2:
            for k in range(ct.P2_INDIRECT_COUNT):
                self._store(ct.P2_INDIRECT_ADDRESS_1 + 2 * k, 2, ct.P2_INDIRECT_DATA_1 + k)
                self.mem[ct.P2_INDIRECT_DATA_1 + k] = 0
                self._store(ct.P2_INDIRECT_ADDRESS_29 + 2 * k, 2, ct.P2_INDIRECT_DATA_29 + k)
                self.mem[ct.P2_INDIRECT_DATA_29 + k] = 0
        self._store(self.by_name['firmware_version'].addr, 1, self.firmware)
        self.alert = False
        self.p1_error = 0

    def _store(self, addr: int, size: int, value: int) -> None:
        self.mem[addr:addr + size] = bytes(cv.le_bytes(int(value), size))

    def get_item(self, name: str) -> int:
        """Value of a named item (signed where the item is)."""
        it = self.by_name[name]
        return cv.from_le(self.mem, it.addr, it.size, it.signed)

    def set_item(self, name: str, value: int) -> None:
        """Set a named item directly (no access checks; for the emulator and tests)."""
        it = self.by_name[name]
        self._store(it.addr, it.size, value)

    def _indirect_target(self, addr: int) -> Optional[int]:
        if ct.P2_INDIRECT_DATA_1 <= addr < ct.P2_INDIRECT_DATA_1 + ct.P2_INDIRECT_COUNT:
            slot = ct.P2_INDIRECT_ADDRESS_1 + 2 * (addr - ct.P2_INDIRECT_DATA_1)
        elif ct.P2_INDIRECT_DATA_29 <= addr < ct.P2_INDIRECT_DATA_29 + ct.P2_INDIRECT_COUNT:
            slot = ct.P2_INDIRECT_ADDRESS_29 + 2 * (addr - ct.P2_INDIRECT_DATA_29)
        else:
            return None
        target = cv.from_le(self.mem, slot, 2)
        return None if target == addr else target

    def _is_indirect_address(self, addr: int) -> bool:
        return (ct.P2_INDIRECT_ADDRESS_1 <= addr < ct.P2_INDIRECT_ADDRESS_1 + 56
                or ct.P2_INDIRECT_ADDRESS_29 <= addr < ct.P2_INDIRECT_ADDRESS_29 + 56)

    def read(self, addr: int, length: int) -> bytes:
        """Read ``length`` bytes (indirect data resolved); out-of-table bytes read 0."""
        out = bytearray()
        for a in range(addr, addr + length):
            if self.p2:
                target = self._indirect_target(a)
                if target is not None:
                    a = target
            out.append(self.mem[a] if 0 <= a < len(self.mem) else 0)
        return bytes(out)

    def write(self, addr: int, data: bytes) -> int:
        """Write bytes with the servo's checks; return the P2 error number or P1 error bits."""
        targets = []
        for k, b in enumerate(data):
            a = addr + k
            if self.p2:
                t = self._indirect_target(a)
                if t is not None:
                    a = t
            targets.append((a, b))
        err = self._check_write(targets)
        if err:
            return err
        mode_before = self.get_item('operating_mode') if self.p2 else None
        for a, b in targets:
            self.mem[a] = b
        self._after_write({a for a, _b in targets}, mode_before)
        return 0

    def _check_write(self, targets: List[Tuple[int, int]]) -> int:
        torque_on = self.get_item('torque_enable') == 1
        new = dict(targets)
        for a, _b in targets:
            if not 0 <= a < len(self.mem):
                return ct.P2_ERR_ACCESS if self.p2 else ct.P1_ERR_RANGE
            it = self.addr_item.get(a)
            if it is None:
                if self.p2 and self._is_indirect_address(a):
                    if torque_on:
                        return ct.P2_ERR_ACCESS
                    continue
                if self.p2 and self._indirect_target(a) is None and (
                        ct.P2_INDIRECT_DATA_1 <= a < ct.P2_INDIRECT_DATA_1 + 28
                        or ct.P2_INDIRECT_DATA_29 <= a < ct.P2_INDIRECT_DATA_29 + 28):
                    continue
                return ct.P2_ERR_ACCESS if self.p2 else ct.P1_ERR_RANGE
            if it.access == 'R':
                return ct.P2_ERR_ACCESS if self.p2 else ct.P1_ERR_RANGE
            if self.p2 and it.eeprom and torque_on:
                return ct.P2_ERR_ACCESS
        if self.p2:
            goal_names = ('goal_pwm', 'goal_current', 'goal_velocity', 'goal_position')
            touched = {self.addr_item[a].name for a, _b in targets if a in self.addr_item}
            if self.get_item('bus_watchdog') == -1 and touched & set(goal_names):
                return ct.P2_ERR_DATA_RANGE
            if 'goal_current' in touched:
                it = self.by_name['goal_current']
                raw = bytearray(self.mem[it.addr:it.addr + 2])
                for k in range(2):
                    raw[k] = new.get(it.addr + k, raw[k])
                if abs(cv.from_le(raw, 0, 2, True)) > self.get_item('current_limit'):
                    return ct.P2_ERR_DATA_LIMIT
            if 'torque_enable' in touched and new.get(64) == 1 and (
                    self.alert or self.get_item('hardware_error_status')):
                return ct.P2_ERR_RESULT_FAIL
        else:
            touched = {self.addr_item[a].name for a, _b in targets if a in self.addr_item}
            if 'goal_torque' in touched:
                it = self.by_name['goal_torque']
                raw = bytearray(self.mem[it.addr:it.addr + 2])
                for k in range(2):
                    raw[k] = new.get(it.addr + k, raw[k])
                if cv.from_le(raw, 0, 2) > 2047:
                    return ct.P1_ERR_RANGE
        return 0

    def _after_write(self, addrs: Iterable[int], mode_before: Optional[int]) -> None:
        names = {self.addr_item[a].name for a in addrs if a in self.addr_item}
        if self.p2:
            if 'operating_mode' in names and self.get_item('operating_mode') != mode_before:
                # e-Manual NOTE: switching Operating Mode resets Goal Current to Current Limit.
                self.set_item('goal_current', self.get_item('current_limit'))
                self.set_item('goal_pwm', self.get_item('pwm_limit'))
                self.set_item('profile_acceleration', 0)
                self.set_item('profile_velocity', 0)
        else:
            if 'torque_limit' in names and self.get_item('torque_limit') > 0 and self.p1_error:
                # Re-arming Torque Limit after the fault has cleared lets the motor run again.
                self.p1_error = 0

    # --- faults -----------------------------------------------------------------------------
    def hardware_error(self, bits: int) -> None:
        """Raise a hardware error; with a Shutdown bit, torque goes off (P2) / output 0 (P1)."""
        if self.p2:
            self.set_item('hardware_error_status', self.get_item('hardware_error_status') | bits)
            if bits & self.get_item('shutdown'):
                self.set_item('torque_enable', 0)
                self.alert = True
        else:
            self.p1_error |= bits
            if bits & self.get_item('shutdown'):
                self.set_item('torque_limit', 0)

    def status_error(self) -> int:
        """Return the persistent part of the ERR byte of every status packet."""
        if self.p2:
            return ct.P2_ERR_ALERT if (self.alert or self.get_item('hardware_error_status')) else 0
        return self.p1_error

    def reboot(self, now: float, boot_time: float) -> None:
        """P2 REBOOT: RAM back to defaults, hardware error cleared, silent for ``boot_time``."""
        self.advance(now)
        self.reset_table(eeprom=False)
        self.booting_until = now + boot_time

    # --- motor model ------------------------------------------------------------------------
    def position_goal(self) -> Optional[Tuple[float, float]]:
        """
        Return (goal angle [rad], current bound [A]) if the servo's position loop drives now.

        The goal angle is on the continuous branch of ``theta``; None in the other modes.
        P2 modes 3/4/5 (bound: Current Limit; in mode 5 Goal Current, which "sets a limit to
        current in Current-based Position Control mode"); P1 joint mode (Torque Ctrl Mode
        Enable 0; bound: Torque Limit in 4.5 mA units). P1 positions are 0..4095: the goal is
        taken on the branch of the present angle.
        """
        if self.get_item('torque_enable') != 1:
            return None
        if self.p2:
            mode = self.get_item('operating_mode')
            if self.get_item('bus_watchdog') == -1 or mode not in (
                    ct.P2_OPERATING_MODE_POSITION, ct.P2_OPERATING_MODE_EXTENDED_POSITION,
                    ct.P2_OPERATING_MODE_CURRENT_BASED_POSITION):
                return None
            limit = self.get_item('current_limit')
            if mode == ct.P2_OPERATING_MODE_CURRENT_BASED_POSITION:
                limit = min(limit, abs(self.get_item('goal_current')))
            goal = cv.counts_to_rad(self.get_item('goal_position'))
            return goal, cv.p2_raw_to_amps(limit, self.current_unit)
        if self.get_item('torque_ctrl_mode_enable') != 0 or self.p1_error:
            return None
        present = cv.rad_to_counts(self.theta)
        goal = present - present % cv.COUNTS_PER_REV + self.get_item('goal_position')
        limit = min(self.get_item('torque_limit'), cv.P1_MAGNITUDE_MAX) * self.current_unit
        return cv.counts_to_rad(goal), limit

    def commanded_amps(self) -> float:
        """Motor current the firmware drives now (A), at the present motor state."""
        held = self.position_goal()
        if held is not None:
            goal, bound = held
            m = self.motor
            return ct.hold_current(goal, self.theta, self.omega, bound, m.hold_kp, m.hold_kd)
        if self.p2:
            if (self.get_item('torque_enable') != 1
                    or self.get_item('operating_mode') != ct.P2_OPERATING_MODE_CURRENT
                    or self.get_item('bus_watchdog') == -1):
                return 0.0
            return cv.p2_raw_to_amps(self.get_item('goal_current'), self.current_unit)
        if (self.get_item('torque_enable') != 1 or self.get_item('torque_ctrl_mode_enable') != 1
                or self.p1_error):
            return 0.0
        raw = self.get_item('goal_torque')
        limit = self.get_item('torque_limit')
        mag = min(raw & cv.P1_MAGNITUDE_MAX, limit)
        return cv.p1_goal_torque_to_amps(mag | (raw & cv.P1_DIRECTION_BIT))

    def advance(self, now: float) -> None:
        """Integrate the motor exactly from the last update to ``now`` (piecewise constant I)."""
        if now <= self.t:
            return
        if self.p2:
            bw = self.get_item('bus_watchdog')
            if bw > 0 and self.get_item('torque_enable') == 1:
                trip = self.last_instruction + bw * 0.020
                if trip < now:
                    self._integrate(max(self.t, trip))
                    self.set_item('bus_watchdog', -1)
        self._integrate(now)

    def _integrate(self, until: float) -> None:
        """
        Advance the motor to ``until``.

        The current is held constant over each step and the mechanics are integrated exactly
        for it: with ``w_inf = (Kt*I + tau_load)/b`` and ``tau = J/b``,
        ``w(t) = w_inf + (w0 - w_inf) e^(-t/tau)``. In current mode the current is the goal
        (one step to ``until``); in a position mode it is the position loop's output,
        re-evaluated every step of at most 0.5 ms (and 0.2 tau, so the loop stays stable for
        small inertias): a sampled loop, like the firmware's.
        """
        if until - self.t <= 0.0:
            return
        if self.frozen:
            self.t = until
            return
        m = self.motor
        tau = m.inertia / m.damping
        kt_b, load_b = m.torque_constant / m.damping, self.load_torque / m.damping
        held = self.position_goal()          # the table does not change during the interval
        if held is None:
            self.amps = self.commanded_amps()
            self._step(until - self.t, tau, kt_b * self.amps + load_b)
        else:
            goal, bound = held
            step = max(1e-5, min(_POSITION_LOOP_STEP, 0.2 * tau))
            kp, kd = m.hold_kp, m.hold_kd
            while self.t < until:
                dt = min(step, until - self.t)
                self.amps = ct.hold_current(goal, self.theta, self.omega, bound, kp, kd)
                self._step(dt, tau, kt_b * self.amps + load_b)
                self.t += dt
        self.t = until
        self._publish_state(until)

    def _step(self, dt: float, tau: float, w_inf: float) -> None:
        """Exact motion over ``dt`` towards the steady speed ``w_inf`` [rad/s]."""
        e = math.exp(-dt / tau)
        self.theta += w_inf * dt + (self.omega - w_inf) * tau * (1.0 - e)
        self.omega = w_inf + (self.omega - w_inf) * e

    def _publish_state(self, now: float) -> None:
        tick = int(now * 1000.0) % 32768
        if self.p2:
            self.set_item('present_current', cv.p2_amps_to_raw(self.amps, self.current_unit))
            self.set_item('present_velocity', cv.p2_rad_s_to_raw(self.omega, self.velocity_unit))
            self.set_item('present_position', cv.rad_to_counts(self.theta))
            self.set_item('moving', 1 if abs(self.omega) > 0.02 else 0)
        else:
            self.set_item('current', cv.p1_amps_to_current_raw(self.amps))
            self.set_item('present_speed', cv.p1_rad_s_to_raw(self.omega))
            self.set_item('present_position', cv.rad_to_counts(self.theta) % cv.COUNTS_PER_REV)
            torque = self.motor.torque_constant * self.amps
            load = min(1023, int(round(1000.0 * abs(torque) / self.motor.stall_torque)))
            self.set_item('present_load', load | (cv.P1_DIRECTION_BIT if torque < 0 and load
                                                  else 0))
            self.set_item('moving', 1 if abs(self.omega) > 0.02 else 0)
        self.set_item('realtime_tick', tick)


class _Faults:
    """Pending reply faults for one servo (counted down)."""

    def __init__(self) -> None:
        self.drop = 0
        self.corrupt = 0


ModelSpec = Union[None, str, Sequence[str], Mapping[int, str]]


def models_per_id(ids: Sequence[int], models: ModelSpec) -> Dict[int, str]:
    """
    Model name of each ID from ``models``.

    ``models`` is None (MX-64 everywhere), one name for every ID, one name per ID in the order
    of ``ids``, or a mapping {id: name} (IDs not in it are MX-64).
    """
    ids = list(ids)
    if models is None:
        return {i: ct.DEFAULT_MODEL for i in ids}
    if isinstance(models, str):
        return {i: models for i in ids}
    if isinstance(models, Mapping):
        unknown = set(models) - set(ids)
        if unknown:
            raise ValueError(f'models given for IDs {sorted(unknown)} not on the bus {ids}')
        return {i: models.get(i, ct.DEFAULT_MODEL) for i in ids}
    models = list(models)
    if len(models) == 1:
        return {i: models[0] for i in ids}
    if len(models) != len(ids):
        raise ValueError(f'{len(models)} models for {len(ids)} IDs (give one, or one per ID)')
    return dict(zip(ids, models))


class DynamixelEmulator:
    """A bus of emulated Dynamixel servos behind a pty (the SDK opens ``port``)."""

    def __init__(self, protocol: float = 2.0, ids: Sequence[int] = (1, 2, 3),
                 baudrate: int = 1_000_000, link: Optional[str] = None,
                 timing: bool = True, precise_timing: bool = True,
                 turnaround: float = 50e-6, boot_time: float = 0.05,
                 motor: Union[None, MotorModel, Mapping[int, MotorModel]] = None,
                 firmware: int = 41, model_number: Optional[int] = None,
                 initial_positions: Optional[Dict[int, float]] = None,
                 models: ModelSpec = None) -> None:
        """
        Create the bus (call :meth:`start`).

        Arguments (keyword meanings):
            protocol: 1.0 or 2.0.
            ids: servo IDs present on the bus.
            baudrate: bit rate used for the wire-time model (bps).
            link: optional symlink path pointing at the pty slave.
            timing: model wire time, Return Delay Time and turnaround.
            precise_timing: spin for the last 1.5 ms of each wait (else sleep only).
            turnaround: firmware turnaround per reply (s), ~50 us for MX-64.
            boot_time: silence after REBOOT (s).
            motor: motor model for every servo, or one per ID ({id: MotorModel}); None: each
                model's datasheet Kt and stall torque with the default inertia and damping.
            firmware: firmware version reported.
            model_number: override the model number of every servo (to test the start-up
                check).
            initial_positions: servo angle (rad) per ID at power-up.
            models: servo model of each ID (see :func:`models_per_id`); default MX-64.
        """
        self.protocol = float(protocol)
        self.p2 = self.protocol >= 2.0
        self.baudrate = baudrate
        self.byte_time = 10.0 / baudrate
        self.link = link
        self.timing = timing
        self.precise_timing = precise_timing
        self.turnaround = turnaround
        self.boot_time = boot_time
        self.firmware = firmware
        self.lock = threading.RLock()
        self.servos: Dict[int, Servo] = {}
        names = models_per_id(ids, models)
        if motor is None and len(set(names.values())) == 1:
            motor = MotorModel.of(ct.model(next(iter(names.values())), self.protocol))
        #: the motor model shared by every servo (None when each ID has its own)
        self.motor: Optional[MotorModel] = motor if isinstance(motor, MotorModel) else None
        for i in ids:
            own = motor.get(i) if isinstance(motor, Mapping) else motor
            s = Servo(self.protocol, i, own, firmware, (initial_positions or {}).get(i, 0.0),
                      model=names[i])
            if model_number is not None:
                s.set_item('model_number', model_number)
            self.servos[i] = s
        self.faults: Dict[int, _Faults] = {i: _Faults() for i in ids}
        self.stats = {'packets': 0, 'crc_errors': 0, 'replies': 0, 'dropped': 0,
                      'corrupted': 0, 'garbage_bytes': 0}
        self.inst_counts: Dict[int, int] = {}
        #: (time, id, address, data) of every accepted write, for checking write order
        self.write_log: Deque[Tuple[float, int, int, bytes]] = deque(maxlen=20000)
        self._pty = PtyPair(link)
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self._bus_free = 0.0

    # --- lifecycle --------------------------------------------------------------------------
    def start(self) -> 'DynamixelEmulator':
        """Create the pty (and symlink) and start serving."""
        self._open_pty()
        self._bus_free = 0.0
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name='mx64-emulator', daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and close the pty (removes the symlink)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close_pty()

    def __enter__(self) -> 'DynamixelEmulator':
        """Start on entering a with-block."""
        return self.start()

    def __exit__(self, *exc) -> None:
        """Stop on leaving a with-block."""
        self.stop()

    def unplug(self) -> None:
        """Make the adapter disappear: stop serving, close the pty, remove the symlink."""
        self.stop()

    def replug(self, power_cycle: bool = False) -> None:
        """
        Bring the adapter back on a new pty (the symlink follows).

        The servos keep their state unless ``power_cycle``.
        """
        if power_cycle:
            for i in list(self.servos):
                self.power_cycle(i)
        self.start()

    def _open_pty(self) -> None:
        self._pty.open()

    def _close_pty(self) -> None:
        self._pty.close()

    @property
    def _master(self) -> Optional[int]:
        return self._pty.master

    @property
    def port(self) -> Optional[str]:
        """Return the pty slave device (what the symlink points at)."""
        return self._pty.slave_name

    @property
    def device(self) -> str:
        """Path the SDK should open: the symlink if any, else the pty slave."""
        return self.link or self.port

    # --- fault injection and inspection (thread-safe) -------------------------------------
    def drop_replies(self, dxl_id: int, count: int = 1) -> None:
        """Do not send the next ``count`` status packets of ``dxl_id``."""
        with self.lock:
            self.faults[dxl_id].drop += count

    def corrupt_replies(self, dxl_id: int, count: int = 1) -> None:
        """Flip a bit in the next ``count`` status packets of ``dxl_id`` (CRC then fails)."""
        with self.lock:
            self.faults[dxl_id].corrupt += count

    def raise_hardware_error(self, dxl_id: int, bits: int = 0x20) -> None:
        """Raise a hardware error (default overload) on ``dxl_id``."""
        with self.lock:
            s = self.servos[dxl_id]
            s.advance(time.monotonic())
            s.hardware_error(bits)

    def power_cycle(self, dxl_id: int) -> None:
        """Servo loses and regains power: the whole table back to defaults except EEPROM."""
        with self.lock:
            s = self.servos[dxl_id]
            s.advance(time.monotonic())
            eeprom = {it.name: s.get_item(it.name) for it in s.items if it.eeprom}
            s.reset_table(eeprom=True)
            for name, value in eeprom.items():
                s.set_item(name, value)

    def freeze(self, dxl_id: int, frozen: bool = True) -> None:
        """Stop (or restart) the motor model so that present_* items keep written values."""
        with self.lock:
            s = self.servos[dxl_id]
            s.advance(time.monotonic())
            s.frozen = frozen

    def set_load(self, dxl_id: int, torque: float) -> None:
        """Apply a constant external torque [N·m] to one servo's output (e.g. gravity)."""
        with self.lock:
            s = self.servos[dxl_id]
            s.advance(time.monotonic())
            s.load_torque = float(torque)

    def set_present(self, dxl_id: int, present: bool) -> None:
        """Make one servo answer (True) or stay silent (False)."""
        with self.lock:
            self.servos[dxl_id].present = present

    def read_item(self, dxl_id: int, name: str) -> int:
        """Return the value of a named control-table item (motor state brought up to date)."""
        with self.lock:
            s = self.servos[dxl_id]
            s.advance(time.monotonic())
            return s.get_item(name)

    def write_item(self, dxl_id: int, name: str, value: int) -> None:
        """Set a named item directly (bypasses the servo's checks)."""
        with self.lock:
            self.servos[dxl_id].set_item(name, value)

    def set_state(self, dxl_id: int, position: Optional[float] = None,
                  velocity: Optional[float] = None) -> None:
        """Force the motor state (servo angle in rad, rad/s)."""
        with self.lock:
            s = self.servos[dxl_id]
            s.advance(time.monotonic())
            if position is not None:
                s.theta = position
            if velocity is not None:
                s.omega = velocity
            s._publish_state(time.monotonic())

    def model_of(self, dxl_id: int) -> ct.ServoModel:
        """Return the model table entry one servo emulates."""
        return self.servos[dxl_id].model

    def motor_state(self, dxl_id: int) -> Tuple[float, float, float]:
        """Return the true (angle rad, velocity rad/s, current A) of one servo now."""
        with self.lock:
            s = self.servos[dxl_id]
            s.advance(time.monotonic())
            return s.theta, s.omega, s.amps

    # --- serving ------------------------------------------------------------------------------
    def _wait_until(self, t: float) -> None:
        if not self.timing:
            return
        while True:
            rem = t - time.monotonic()
            if rem <= 0.0:
                return
            if not self.precise_timing:
                time.sleep(rem)
                return
            if rem > 0.0015:
                time.sleep(rem - 0.001)

    def _serve(self) -> None:
        parser = pk.Parser(self.protocol)
        master = self._master
        first_byte_t = None
        while not self._stop.is_set():
            try:
                r, _w, _x = select.select([master], [], [], 0.05)
            except (OSError, ValueError):
                return
            if not r:
                continue
            try:
                data = os.read(master, 4096)
            except BlockingIOError:
                continue
            except OSError:
                time.sleep(0.01)     # no slave open right now
                continue
            if not data:
                continue
            now = time.monotonic()
            if first_byte_t is None or not parser.buf:
                first_byte_t = now
            parser.feed(data)
            while True:
                inst = parser.next()
                if inst is None:
                    break
                start = max(first_byte_t, self._bus_free)
                end = start + inst.raw_len * self.byte_time
                self._bus_free = end
                self._wait_until(end)
                try:
                    self._handle(inst, end)
                except OSError:
                    break
                first_byte_t = time.monotonic()
            self.stats['garbage_bytes'] = parser.garbage_bytes

    def _write(self, s: Servo, addr: int, data: bytes, now: float) -> int:
        err = s.write(addr, data)
        if not err:
            self.write_log.append((now, s.get_item('id'), addr, bytes(data)))
        return err

    def _reply_servo(self, dxl_id: int, now: float) -> Optional[Servo]:
        s = self.servos.get(dxl_id)
        if s is None or not s.present or now < s.booting_until:
            return None
        return s

    def _send(self, dxl_id: int, pkt: bytes, t: float, rdt_servo: Optional[Servo]) -> float:
        """Send one status packet after RDT + turnaround + its wire time; return end time."""
        if rdt_servo is not None:
            t += self.turnaround + 2e-6 * rdt_servo.get_item('return_delay_time')
        t += len(pkt) * self.byte_time
        f = self.faults.get(dxl_id)
        with self.lock:
            if f is not None and f.drop > 0:
                f.drop -= 1
                self.stats['dropped'] += 1
                return t
            if f is not None and f.corrupt > 0:
                f.corrupt -= 1
                self.stats['corrupted'] += 1
                b = bytearray(pkt)
                b[len(b) - 3] ^= 0x10
                pkt = bytes(b)
        self._wait_until(t)
        self._bus_free = t
        os.write(self._master, pkt)
        self.stats['replies'] += 1
        return t

    def _status(self, s: Servo, err: int, params: bytes = b'') -> bytes:
        dxl_id = s.get_item('id')
        if self.p2:
            return pk.p2_status(dxl_id, err | s.status_error(), params)
        return pk.p1_status(dxl_id, err | s.status_error(), params)

    def _srl(self, s: Servo) -> int:
        return s.get_item('status_return_level')

    def _handle(self, inst: pk.Instruction, now: float) -> None:
        self.stats['packets'] += 1
        self.inst_counts[inst.inst] = self.inst_counts.get(inst.inst, 0) + 1
        with self.lock:
            for s in self.servos.values():
                s.advance(now)
                if inst.crc_ok and (inst.dxl_id == pk.BROADCAST_ID
                                    or inst.dxl_id == s.get_item('id')
                                    or inst.inst in (INST_SYNC_WRITE, INST_SYNC_READ,
                                                     INST_FAST_SYNC_READ, INST_BULK_READ,
                                                     INST_BULK_WRITE)):
                    s.last_instruction = now
        if not inst.crc_ok:
            self.stats['crc_errors'] += 1
            s = self._reply_servo(inst.dxl_id, now)
            if s is not None and inst.dxl_id != pk.BROADCAST_ID:
                err = ct.P2_ERR_CRC if self.p2 else ct.P1_ERR_CHECKSUM
                with self.lock:
                    pkt = self._status(s, err)
                self._send(inst.dxl_id, pkt, now, s)
            return
        if self.p2:
            self._handle_p2(inst, now)
        else:
            self._handle_p1(inst, now)

    # P2 ------------------------------------------------------------------------------------
    def _handle_p2(self, inst: pk.Instruction, now: float) -> None:
        p = inst.params
        code = inst.inst
        if code == INST_SYNC_WRITE or code == INST_BULK_WRITE:
            with self.lock:
                if code == INST_SYNC_WRITE and len(p) >= 4:
                    addr, length = p[0] | p[1] << 8, p[2] | p[3] << 8
                    for k in range(4, len(p) - length, length + 1):
                        s = self._reply_servo(p[k], now)
                        if s is not None:
                            self._write(s, addr, p[k + 1:k + 1 + length], now)
                elif code == INST_BULK_WRITE:
                    k = 0
                    while k + 5 <= len(p):
                        addr, length = p[k + 1] | p[k + 2] << 8, p[k + 3] | p[k + 4] << 8
                        s = self._reply_servo(p[k], now)
                        if s is not None:
                            self._write(s, addr, p[k + 5:k + 5 + length], now)
                        k += 5 + length
            return
        if code in (INST_SYNC_READ, INST_FAST_SYNC_READ) and len(p) >= 4:
            addr, length = p[0] | p[1] << 8, p[2] | p[3] << 8
            ids = list(p[4:])
            if code == INST_SYNC_READ:
                self._reply_reads([(i, addr, length) for i in ids], now)
            else:
                slots = []
                rdt = 0
                for i in ids:
                    s = self._reply_servo(i, now)
                    if s is None:
                        return          # a missing servo breaks the single shared packet
                    with self.lock:
                        slots.append((s.status_error(), i, s.read(addr, length)))
                        rdt = max(rdt, s.get_item('return_delay_time'))
                pkt = pk.p2_fast_sync_status(slots)
                t = now + self.turnaround + 2e-6 * rdt + len(pkt) * self.byte_time
                self._wait_until(t)
                self._bus_free = t
                os.write(self._master, pkt)
                self.stats['replies'] += 1
            return
        if code == INST_BULK_READ:
            self._reply_reads([(p[k], p[k + 1] | p[k + 2] << 8, p[k + 3] | p[k + 4] << 8)
                               for k in range(0, len(p) - 4, 5)], now)
            return
        targets = (sorted(self.servos) if inst.dxl_id == pk.BROADCAST_ID else [inst.dxl_id])
        t = now
        for i in targets:
            s = self._reply_servo(i, now)
            if s is None:
                continue
            reply = None
            with self.lock:
                srl = self._srl(s)
                if code == INST_PING:
                    fw = s.get_item('firmware_version')
                    reply = self._status(s, 0, bytes(cv.le_bytes(s.get_item('model_number'), 2)
                                                     + [fw]))
                elif code == INST_READ and len(p) == 4:
                    addr, length = p[0] | p[1] << 8, p[2] | p[3] << 8
                    if srl >= 1:
                        reply = self._status(s, 0, s.read(addr, length))
                elif code == INST_WRITE and len(p) >= 2:
                    err = self._write(s, p[0] | p[1] << 8, p[2:], now)
                    if srl >= 2:
                        reply = self._status(s, err)
                elif code == INST_REBOOT:
                    reply = self._status(s, 0)
                    s.reboot(now, self.boot_time)
                else:
                    reply = self._status(s, ct.P2_ERR_INSTRUCTION)
            if reply is not None and (inst.dxl_id != pk.BROADCAST_ID or code == INST_PING):
                t = self._send(i, reply, t, s)

    def _reply_reads(self, reads, now: float) -> None:
        """Answer (id, address, length) reads one status packet each, in order (SYNC/BULK)."""
        t = now
        for i, addr, length in reads:
            s = self._reply_servo(i, now)
            if s is None:
                continue
            with self.lock:
                pkt = self._status(s, 0, s.read(addr, length))
            t = self._send(i, pkt, t, s)

    # P1 ------------------------------------------------------------------------------------
    def _handle_p1(self, inst: pk.Instruction, now: float) -> None:
        p = inst.params
        code = inst.inst
        if code == INST_SYNC_WRITE and len(p) >= 2:
            addr, length = p[0], p[1]
            with self.lock:
                for k in range(2, len(p) - length, length + 1):
                    s = self._reply_servo(p[k], now)
                    if s is not None:
                        self._write(s, addr, p[k + 1:k + 1 + length], now)
            return
        if code == INST_BULK_READ and len(p) >= 1:   # [length, id, address] per servo
            self._reply_reads([(p[k + 1], p[k + 2], p[k]) for k in range(1, len(p) - 2, 3)],
                              now)
            return
        if inst.dxl_id == pk.BROADCAST_ID:
            with self.lock:
                if code == INST_WRITE and len(p) >= 1:
                    for s in self.servos.values():
                        if s.present:
                            self._write(s, p[0], p[1:], now)
            return
        s = self._reply_servo(inst.dxl_id, now)
        if s is None:
            return
        reply = None
        with self.lock:
            srl = self._srl(s)
            if code == INST_PING:
                reply = self._status(s, 0)
            elif code == INST_READ and len(p) == 2:
                if srl >= 1:
                    reply = self._status(s, 0, s.read(p[0], p[1]))
            elif code == INST_WRITE and len(p) >= 1:
                err = self._write(s, p[0], p[1:], now)
                if srl >= 2:
                    reply = self._status(s, err)
            else:
                reply = self._status(s, ct.P1_ERR_INSTRUCTION)
        if reply is not None:
            self._send(inst.dxl_id, reply, now, s)


#: The name the emulator had while it emulated only the MX-64 (kept for existing callers).
MX64Emulator = DynamixelEmulator


# --- command line ----------------------------------------------------------------------------
_HELP = """commands:
  show                      table summary per servo
  drop ID [N]               drop the next N replies of ID
  corrupt ID [N]            corrupt the next N replies of ID
  hwerr ID [BITS]           raise a hardware error (default 32 = overload)
  unplug / replug           adapter disappears / comes back (same symlink)
  powercycle ID             servo power cycle (RAM defaults)
  absent ID / present ID    servo stops / resumes answering
  load ID TORQUE_mNm        constant external torque on ID's output [mN m] (0 = none)
  quit"""


def _show(emu: DynamixelEmulator) -> str:
    lines = []
    for i in sorted(emu.servos):
        th, om, amps = emu.motor_state(i)
        s = emu.servos[i]
        mode = (f'mode={s.get_item("operating_mode")}' if s.p2 else
                f'torque_mode={s.get_item("torque_ctrl_mode_enable")}')
        lines.append(f'ID {i} {s.model.name}: torque={s.get_item("torque_enable")} {mode} '
                     f'theta={th:+.4f} rad omega={om:+.4f} rad/s I={amps:+.4f} A '
                     f'err=0x{s.status_error():02x}')
    return '\n'.join(lines)


def main(argv: Optional[List[str]] = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description='Dynamixel servo emulator on a pty')
    ap.add_argument('--protocol', type=float, default=2.0, choices=[1.0, 2.0])
    ap.add_argument('--ids', type=int, nargs='+', default=[1, 2, 3])
    ap.add_argument('--models', nargs='+', default=None, choices=list(ct.MODEL_NAMES),
                    help='servo model: one for every ID, or one per ID (default MX-64)')
    ap.add_argument('--baudrate', type=int, default=1_000_000)
    ap.add_argument('--link', default=None, help='symlink to create for the pty slave')
    ap.add_argument('--no-timing', action='store_true', help='reply at once (no wire time)')
    ap.add_argument('--coarse-timing', action='store_true', help='sleep only, no spinning')
    ap.add_argument('--turnaround-us', type=float, default=50.0)
    ap.add_argument('--kt', type=float, default=None,
                    help="torque constant N·m/A (default: each model's datasheet value)")
    ap.add_argument('--inertia', type=float, default=MotorModel.inertia, help='kg·m^2')
    ap.add_argument('--damping', type=float, default=MotorModel.damping, help='N·m·s/rad')
    ap.add_argument('--firmware', type=int, default=41)
    ap.add_argument('--no-stdin', action='store_true', help='ignore stdin, run until killed')
    args = ap.parse_args(argv)
    try:
        names = models_per_id(args.ids, args.models)
        servo_models = {i: ct.model(n, args.protocol) for i, n in names.items()}
    except ValueError as exc:
        ap.error(str(exc))
    over = {'inertia': args.inertia, 'damping': args.damping}
    if args.kt is not None:
        over['torque_constant'] = args.kt
    motor = {i: MotorModel.of(m, **over) for i, m in servo_models.items()}
    emu = DynamixelEmulator(args.protocol, args.ids, args.baudrate, args.link,
                            timing=not args.no_timing, precise_timing=not args.coarse_timing,
                            turnaround=args.turnaround_us * 1e-6, motor=motor,
                            firmware=args.firmware, models=names)
    emu.start()
    kinds = ', '.join(f'{i}: {n}' for i, n in names.items())
    print(f'Dynamixel emulator (protocol {args.protocol}, IDs {kinds}) on {emu.port}'
          + (f' -> {args.link}' if args.link else ''), flush=True)
    try:
        if args.no_stdin:
            while True:
                time.sleep(1.0)
        for line in sys.stdin:
            words = line.split()
            if not words:
                continue
            cmd, rest = words[0], [int(w, 0) for w in words[1:]]
            try:
                if cmd == 'quit':
                    break
                elif cmd == 'show':
                    print(_show(emu))
                elif cmd == 'drop':
                    emu.drop_replies(rest[0], rest[1] if len(rest) > 1 else 1)
                elif cmd == 'corrupt':
                    emu.corrupt_replies(rest[0], rest[1] if len(rest) > 1 else 1)
                elif cmd == 'hwerr':
                    emu.raise_hardware_error(rest[0], rest[1] if len(rest) > 1 else 0x20)
                elif cmd == 'unplug':
                    emu.unplug()
                elif cmd == 'replug':
                    emu.replug()
                    print(f'now on {emu.port}')
                elif cmd == 'powercycle':
                    emu.power_cycle(rest[0])
                elif cmd in ('absent', 'present'):
                    emu.set_present(rest[0], cmd == 'present')
                elif cmd == 'load':
                    emu.set_load(rest[0], 1e-3 * rest[1])
                else:
                    print(_HELP)
            except (IndexError, KeyError) as exc:
                print(f'bad command: {exc!r}\n{_HELP}')
            sys.stdout.flush()
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
    return 0


if __name__ == '__main__':
    sys.exit(main())
