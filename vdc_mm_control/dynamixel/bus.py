"""
The Dynamixel bus layer over the real dynamixel-sdk (no ROS), for every model in the table.

One owner thread calls these methods (the SDK's ``port.is_using`` flag is not thread-safe).
Per cycle: one read (P2: SYNC READ of an Indirect Data block holding current, velocity,
position, hardware error, bus watchdog, voltage, temperature and torque enable; P1: BULK READ
of 36..70, sent with ``bulkReadTx`` directly because ``GroupBulkRead.txPacket`` is broken for
P1 in SDK 4.1.0, hardware.md 3.6 defect 1) and one GroupSyncWrite of the goal currents.

Packet timeouts are shortened: the SDK assumes a 16 ms latency timer (>= 34 ms per timeout);
:class:`ShortTimeoutPortHandler` uses the adapter's real (or an assumed 1 ms) latency instead.
Replies are collected packet by packet with the SDK's own ``rxPacket``, so each servo's ERR
byte (which ``GroupSyncRead`` throws away) and its own failure are seen.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
import select
import termios
import time
from typing import Dict, List, Optional, Sequence, Tuple

import dynamixel_sdk as sdk

from vdc_mm_control.dynamixel import control_table as ct
from vdc_mm_control.dynamixel import conversions as cv

SUPPORTED_BAUDRATES = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000,
                       921600, 1000000, 1152000, 2000000, 2500000, 3000000, 3500000, 4000000)


#: What the SDK/pyserial raise when the adapter vanishes (termios.error is no OSError).
IO_ERRORS = (OSError, termios.error)


class BusError(RuntimeError):
    """A bus operation failed; the message names the servo ID and the problem."""


class ServoMismatch(BusError):
    """
    A servo answered but is not what the configuration expects (model, firmware).

    ``dxl_id``, ``expected`` (the configured :class:`~control_table.ServoModel`) and ``found``
    (the Model Number read) are kept for callers; the message names all of them.
    """

    def __init__(self, message: str, dxl_id: Optional[int] = None,
                 expected: Optional[ct.ServoModel] = None,
                 found: Optional[int] = None) -> None:
        super().__init__(message)
        self.dxl_id = dxl_id
        self.expected = expected
        self.found = found


class PortLost(BusError):
    """The serial adapter vanished or cannot be opened."""


class ShortTimeoutPortHandler(sdk.PortHandler):
    """SDK PortHandler whose packet timeout uses the real latency timer, not 16 ms."""

    def __init__(self, port_name: str, latency_ms: float = 1.0, margin_ms: float = 2.0):
        """Create the handler; timeout = wire time + 2 * latency_ms + margin_ms."""
        super().__init__(port_name)
        self.latency_ms = latency_ms
        self.margin_ms = margin_ms

    def setPacketTimeout(self, packet_length):  # noqa: N802 - SDK API name
        """Override of the SDK's timeout (which hard-codes LATENCY_TIMER = 16 ms)."""
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = (self.tx_time_per_byte * packet_length
                               + 2.0 * self.latency_ms + self.margin_ms)

    def readPort(self, length):  # noqa: N802 - SDK API name
        """
        Override of the SDK's read: wait for bytes (select) instead of spinning.

        The SDK opens the port with timeout 0 and calls this in a loop until its packet timeout:
        a busy loop, a whole core for the length of every reply, which under SCHED_FIFO
        (``thread_priority``) nothing else on that core could interrupt. Here, when nothing has
        arrived, the call waits until a byte does, or for at most 1 ms or what is left of the
        packet timeout; bytes are returned as soon as they are there, as before.
        """
        data = self.ser.read(length)
        if data or length <= 0:
            return data
        left_ms = self.packet_timeout - self.getTimeSinceStart()
        if left_ms > 0.0:
            select.select([self.ser.fileno()], [], [], min(left_ms, 1.0) * 1e-3)
            data = self.ser.read(length)
        return data


def latency_timer_path(port: str) -> str:
    """Return the sysfs path of the FTDI latency timer for a serial device (symlinks resolved)."""
    name = os.path.basename(os.path.realpath(port))
    return f'/sys/bus/usb-serial/devices/{name}/latency_timer'


def read_latency_timer(port: str) -> Optional[int]:
    """Latency timer of the USB serial adapter in ms, or None when not readable."""
    try:
        with open(latency_timer_path(port)) as f:
            return int(f.read().strip())
    except (OSError, ValueError):
        return None


@dataclass
class BusConfig:
    """
    Bus settings.

    Fields:
        port: serial device (e.g. /dev/ttyUSB0 or /dev/serial/by-id/...).
        baudrate: bps.
        protocol: 1.0 or 2.0.
        ids: servo IDs in joint order.
        return_delay_time: Return Delay Time written at start-up (2 us units; 0 for control).
        watchdog: P2 Bus Watchdog in s (0 = off; 20 ms units on the servo).
        latency_ms: assumed adapter latency when sysfs does not tell (ms).
        timeout_margin_ms: added to every cyclic packet timeout (ms; covers OS scheduling).
        startup_margin_ms: the same for start-up and service transactions (ms).
        retries: attempts per start-up/service transaction before giving up.
        low_latency: ask pyserial for ASYNC_LOW_LATENCY (FTDI: 1 ms timer) when supported.
        fast_sync_read: P2 FAST SYNC READ (0x8A, one reply packet) instead of SYNC READ;
            probed at start-up, falls back to SYNC READ if the servos do not answer it.
        models: servo model name per ID (control_table.MODEL_NAMES); empty = MX-64 for all.
        joints: joint name per ID, for messages only; may be empty.
    """

    port: str
    baudrate: int = 1_000_000
    protocol: float = 2.0
    ids: Sequence[int] = (1, 2, 3)
    return_delay_time: int = 0
    watchdog: float = 0.1
    latency_ms: float = 1.0
    timeout_margin_ms: float = 5.0
    startup_margin_ms: float = 20.0
    retries: int = 3
    low_latency: bool = True
    fast_sync_read: bool = False
    models: Sequence[str] = ()
    joints: Sequence[str] = ()


@dataclass
class ServoInfo:
    """What the start-up sequence found out about one servo."""

    model: int = 0
    firmware: int = 0
    current_limit_raw: int = 0      # P2 Current Limit(38); P1: Torque Limit (<= 1023)
    max_current: float = 0.0        # A, from the servo's own limit and the model's unit
    hardware_error: int = 0
    torque_enabled: bool = False


@dataclass
class ServoSample:
    """One servo's part of a cycle read, in servo-side SI units (CCW positive)."""

    ok: bool = False
    result: str = ''                # '' or the failure ('timeout', 'corrupt', ...)
    position: float = 0.0           # rad (P1 unwrapped)
    velocity: float = 0.0           # rad/s
    current: float = 0.0            # A (measured)
    hardware_error: int = 0         # P2 Hardware Error Status; P1 status ERR bits
    status_error: int = 0           # ERR byte of the status packet
    watchdog: int = 0               # P2 Bus Watchdog value (-1 = tripped)
    voltage: float = 0.0            # V
    temperature: float = 0.0        # deg C
    torque_enabled: bool = False
    raw: Dict[str, int] = field(default_factory=dict)


@dataclass
class ServoCounters:
    """Communication statistics of one servo."""

    ok: int = 0
    timeout: int = 0
    corrupt: int = 0
    error_status: int = 0
    reinit: int = 0

    def failures(self) -> int:
        """All failed reads."""
        return self.timeout + self.corrupt


class DynamixelBus:
    """Dynamixel servos (MX-64, XM430-W350, XM540-W270) on one serial port, P1.0 or P2.0."""

    def __init__(self, config: BusConfig) -> None:
        """Create the bus (nothing is opened yet); ValueError for an impossible configuration."""
        if config.baudrate not in SUPPORTED_BAUDRATES:
            raise ValueError(f'baudrate {config.baudrate} is not accepted by dynamixel-sdk')
        self.cfg = config
        self.p2 = config.protocol >= 2.0
        self.ids = list(config.ids)
        names = list(config.models) or [ct.DEFAULT_MODEL] * len(self.ids)
        if len(names) != len(self.ids):
            raise ValueError(f'{len(names)} models for {len(self.ids)} servo IDs')
        if config.joints and len(config.joints) != len(self.ids):
            raise ValueError(f'{len(config.joints)} joint names for {len(self.ids)} servo IDs')
        #: the configured model of each ID (raises ValueError for a P1 bus with an X servo)
        self.models: Dict[int, ct.ServoModel] = {
            i: ct.model(n, config.protocol) for i, n in zip(self.ids, names)}
        self._joint = dict(zip(self.ids, config.joints))
        self.ph = sdk.PacketHandler(2.0 if self.p2 else 1.0)
        self.port: Optional[ShortTimeoutPortHandler] = None
        self.info: Dict[int, ServoInfo] = {i: ServoInfo() for i in self.ids}
        self.counters: Dict[int, ServoCounters] = {i: ServoCounters() for i in self.ids}
        self.latency_timer: Optional[int] = None
        self.low_latency_set = False
        self._unwrap = {i: cv.Unwrapper() for i in self.ids}
        self._gsw: Optional[sdk.GroupSyncWrite] = None
        self._gsw_params = False
        self._read_group = None
        self._layout, self._block_len = ct.p2_read_layout()
        if self.p2:
            self._read_addr, self._read_len = ct.P2_INDIRECT_DATA_1, self._block_len
        else:
            self._read_addr, self._read_len = ct.P1_READ_START, ct.P1_READ_LENGTH
        self.goal_item = ct.item(config.protocol, 'goal_current' if self.p2 else 'goal_torque')
        self.last_cycle_read_s = 0.0
        self.last_cycle_write_s = 0.0
        self.fast = False               # FAST SYNC READ in use (after a successful probe)

    # --- port -------------------------------------------------------------------------------
    def open(self) -> None:  # noqa: A003 - the natural name for a port
        """Open the port at the configured baud rate (raises PortLost)."""
        self.close()
        self.latency_timer = read_latency_timer(self.cfg.port)
        latency = float(self.latency_timer) if self.latency_timer is not None \
            else self.cfg.latency_ms
        port = ShortTimeoutPortHandler(self.cfg.port, latency, self.cfg.startup_margin_ms)
        try:
            port.baudrate = self.cfg.baudrate
            if not port.openPort():
                raise PortLost(f'cannot open {self.cfg.port} at {self.cfg.baudrate} bps')
        except IO_ERRORS + (ValueError,) as exc:
            raise PortLost(f'cannot open {self.cfg.port}: {exc}') from exc
        self.low_latency_set = False
        if self.cfg.low_latency:
            try:
                port.ser.set_low_latency_mode(True)
                self.low_latency_set = True
                self.latency_timer = read_latency_timer(self.cfg.port)
            except (OSError, ValueError, AttributeError, NotImplementedError):
                pass
        self.port = port
        self._read_group = None
        self._gsw = None
        self._gsw_params = False
        for u in self._unwrap.values():
            u.reset()

    def close(self) -> None:
        """Close the port (never raises)."""
        if self.port is not None:
            try:
                if self.port.ser is not None:
                    self.port.closePort()
            except Exception:  # noqa: B902 - closing a vanished device may fail any way
                pass
        self.port = None

    @property
    def is_open(self) -> bool:
        """Tell whether a port is open."""
        return self.port is not None

    def _need_port(self) -> ShortTimeoutPortHandler:
        if self.port is None:
            raise PortLost(f'{self.cfg.port} is not open')
        return self.port

    # --- single transactions (start-up, services) ----------------------------------------------
    def _where(self, dxl_id: int) -> str:
        joint = f' (joint {self._joint[dxl_id]})' if dxl_id in self._joint else ''
        return (f'servo ID {dxl_id}{joint} on {self.cfg.port} (protocol {self.cfg.protocol}, '
                f'{self.cfg.baudrate} bps)')

    def _watchdog_units(self) -> int:
        """Bus Watchdog(98) value for ``cfg.watchdog`` (20 ms units, 1..127)."""
        return max(1, min(127, int(round(self.cfg.watchdog / 0.020))))

    def _result_text(self, rc: int) -> str:
        return self.ph.getTxRxResult(rc).strip()

    def _cmd_error(self, err: int) -> int:
        """Error bits that mean the instruction itself failed (not a persistent alarm)."""
        if self.p2:
            return err & 0x7F
        return err & (ct.P1_ERR_RANGE | ct.P1_ERR_CHECKSUM | ct.P1_ERR_INSTRUCTION)

    def read_item(self, dxl_id: int, name: str) -> int:
        """Read one named item (raises BusError naming the ID)."""
        port = self._need_port()
        it = ct.item(self.cfg.protocol, name)
        for _attempt in range(max(1, self.cfg.retries)):
            try:
                data, rc, err = self.ph.readTxRx(port, dxl_id, it.addr, it.size)
            except IO_ERRORS as exc:
                raise PortLost(f'{self.cfg.port}: {exc}') from exc
            if rc == sdk.COMM_SUCCESS and len(data) == it.size:
                break
        if rc != sdk.COMM_SUCCESS or len(data) != it.size:
            raise BusError(f'{self._where(dxl_id)}: reading {name} ({it.addr}) failed: '
                           f'{self._result_text(rc)}')
        if self._cmd_error(err):
            raise BusError(f'{self._where(dxl_id)}: reading {name} ({it.addr}) refused: '
                           f'{self.ph.getRxPacketError(err)}')
        return cv.from_le(data, 0, it.size, it.signed)

    def write_item(self, dxl_id: int, name: str, value: int) -> None:
        """Write one named item and check the status packet (raises BusError naming the ID)."""
        it = ct.item(self.cfg.protocol, name)
        self.write_bytes(dxl_id, it.addr, cv.le_bytes(value, it.size), f'{name} = {value}')

    def write_bytes(self, dxl_id: int, addr: int, data: List[int], what: str) -> None:
        """Write raw bytes at ``addr`` and check the status packet."""
        port = self._need_port()
        _check_no_stuffing_needed(data, what)
        for _attempt in range(max(1, self.cfg.retries)):
            try:
                rc, err = self.ph.writeTxRx(port, dxl_id, addr, len(data), data)
            except IO_ERRORS as exc:
                raise PortLost(f'{self.cfg.port}: {exc}') from exc
            if rc == sdk.COMM_SUCCESS:
                break
        if rc != sdk.COMM_SUCCESS:
            raise BusError(f'{self._where(dxl_id)}: writing {what} (address {addr}) failed: '
                           f'{self._result_text(rc)}')
        if self._cmd_error(err):
            raise BusError(f'{self._where(dxl_id)}: writing {what} (address {addr}) refused: '
                           f'{self.ph.getRxPacketError(err).strip()}')

    def ping(self, dxl_id: int) -> Tuple[int, int]:
        """PING one servo: (model number, firmware) (raises BusError naming the ID)."""
        port = self._need_port()
        for _attempt in range(max(1, self.cfg.retries)):
            try:
                model, rc, _err = self.ph.ping(port, dxl_id)
            except IO_ERRORS as exc:
                raise PortLost(f'{self.cfg.port}: {exc}') from exc
            if rc == sdk.COMM_SUCCESS:
                break
        if rc != sdk.COMM_SUCCESS:
            raise BusError(f'{self._where(dxl_id)}: no reply to PING ({self._result_text(rc)});'
                           ' check power, ID, baudrate and protocol_version')
        firmware = self.read_item(dxl_id, 'firmware_version')
        return model, firmware

    # --- start-up sequence --------------------------------------------------------------------
    def initialise(self, torque_on: bool = True,
                   hold_current: Optional[float] = None) -> Dict[int, ServoInfo]:
        """
        Run the safe start-up sequence on every servo (raises on the first failing ID).

        ``hold_current`` [A]: put each servo into :meth:`hold_position` right after its own
        sequence (servos with a hardware error excepted), so that a servo that was holding is
        limp only during its own start-up sequence, not the whole bus's. Every servo is
        identified first (PING, model, firmware: no writes), and a failure part-way switches
        the servos already held off again, so a failed start-up leaves torque off.
        """
        if hold_current is not None:
            for i in self.ids:
                self.identify(i)
        held: List[int] = []
        try:
            for i in self.ids:
                self.initialise_servo(i, torque_on=False)
                if hold_current is not None and not self.info[i].hardware_error:
                    self.hold_position(hold_current, [i])
                    held.append(i)
        except Exception:
            for i in held:
                try:
                    self.write_item(i, 'torque_enable', 0)
                except Exception:  # noqa: B902 - best effort; the original error matters
                    pass
            raise
        if torque_on and hold_current is None:
            # all at the end, so no servo's Bus Watchdog runs while the others are set up
            self.set_torque(True, [i for i in self.ids if not self.info[i].hardware_error])
        self._make_groups()
        self.fast = False
        if self.p2 and self.cfg.fast_sync_read:
            self.fast = True
            samples = self.read_all()
            if not all(x.ok for x in samples.values()):
                self.fast = False       # UNVERIFIED on MX(2.0) firmware: fall back
        return self.info

    def identify(self, dxl_id: int) -> ServoInfo:
        """
        PING one servo and check it is the configured model with a usable firmware.

        Raises :class:`ServoMismatch` naming the ID, the joint, the expected and the found
        model (or the firmware), BusError when it does not answer. Changes nothing.
        """
        info = ServoInfo()
        info.model, info.firmware = self.ping(dxl_id)
        want = self.models[dxl_id]
        if info.model != want.model_number:
            found = ct.model_by_number(info.model)
            what = (found.label if found is not None else
                    f'not one of the supported models {", ".join(ct.MODEL_NAMES)}')
            hint = (f"; set this joint's entry of 'models' to {found.name}"
                    if found is not None and found.protocol == want.protocol else
                    '; check the ID, the servo fitted and protocol_version')
            raise ServoMismatch(
                f'{self._where(dxl_id)}: expected {want.label} (parameter "models"), found '
                f'model number {info.model}: {what}{hint}', dxl_id, want, info.model)
        if self.p2 and self.cfg.watchdog > 0.0 and info.firmware < ct.P2_MIN_FIRMWARE_WATCHDOG:
            raise ServoMismatch(
                f'{self._where(dxl_id)}: firmware v{info.firmware} has no Bus Watchdog (needs '
                f'v{ct.P2_MIN_FIRMWARE_WATCHDOG}+); update the firmware or set watchdog 0.0')
        return info

    def initialise_servo(self, dxl_id: int, torque_on: bool = True) -> ServoInfo:
        """
        Safe sequence for one servo.

        P2: :meth:`identify` (ping, the configured model's number: 311 MX-64(2.0), 1020
        XM430-W350, 1120 XM540-W270; firmware), Torque Enable 0, Bus Watchdog 0, Status Return
        Level 2, Return Delay Time, Operating Mode 0 (current), indirect read block, Goal
        Current 0, Bus Watchdog, Torque Enable 1. P1: identify (model 310), Torque Enable 0,
        Status Return Level 2, Return Delay Time, Goal Torque 0, Torque Limit = Max Torque,
        Torque Ctrl Mode Enable 1, Goal Torque 0, Torque Enable 1.
        """
        info = self.identify(dxl_id)
        want = self.models[dxl_id]
        self.write_item(dxl_id, 'torque_enable', 0)
        if self.p2:
            self.write_item(dxl_id, 'bus_watchdog', 0)
        srl = self.read_item(dxl_id, 'status_return_level')
        if srl != 2:
            it = ct.item(self.cfg.protocol, 'status_return_level')
            self.ph.writeTxOnly(self._need_port(), dxl_id, it.addr, 1, [2])
            time.sleep(0.002)
            if self.read_item(dxl_id, 'status_return_level') != 2:
                raise BusError(f'{self._where(dxl_id)}: cannot set Status Return Level 2')
        if self.read_item(dxl_id, 'return_delay_time') != self.cfg.return_delay_time:
            self.write_item(dxl_id, 'return_delay_time', self.cfg.return_delay_time)
        if self.p2:
            if self.read_item(dxl_id, 'operating_mode') != ct.P2_OPERATING_MODE_CURRENT:
                # Writing the mode resets Goal Current to Current Limit: Goal Current 0 follows
                # before torque is enabled (hardware.md 2.2).
                self.write_item(dxl_id, 'operating_mode', ct.P2_OPERATING_MODE_CURRENT)
            info.current_limit_raw = self.read_item(dxl_id, 'current_limit')
            info.max_current = cv.p2_raw_to_amps(info.current_limit_raw, want.current_unit_a)
            sources = ct.p2_indirect_sources()
            data: List[int] = []
            for a in sources:
                data += cv.le_bytes(a, 2)
            self.write_bytes(dxl_id, ct.P2_INDIRECT_ADDRESS_1, data, 'indirect read block')
            self.write_item(dxl_id, 'goal_current', 0)
            info.hardware_error = self.read_item(dxl_id, 'hardware_error_status')
            if self.cfg.watchdog > 0.0:
                self.write_item(dxl_id, 'bus_watchdog', self._watchdog_units())
        else:
            self.write_item(dxl_id, 'goal_torque', 0)
            max_torque = self.read_item(dxl_id, 'max_torque')
            self.write_item(dxl_id, 'torque_limit', max_torque)
            info.current_limit_raw = min(max_torque, cv.P1_MAGNITUDE_MAX)
            info.max_current = info.current_limit_raw * want.current_unit_a
            self.write_item(dxl_id, 'torque_ctrl_mode_enable', 1)
            self.write_item(dxl_id, 'goal_torque', 0)
        if torque_on and not info.hardware_error:
            self.write_item(dxl_id, 'torque_enable', 1)
            info.torque_enabled = self.read_item(dxl_id, 'torque_enable') == 1
        self.info[dxl_id] = info
        self._unwrap[dxl_id].reset()
        return info

    def _make_groups(self) -> None:
        port = self._need_port()
        if self.p2:
            gsr = sdk.GroupSyncRead(port, self.ph, self._read_addr, self._read_len)
            for i in self.ids:
                gsr.addParam(i)
        else:
            gsr = sdk.GroupBulkRead(port, self.ph)
            for i in self.ids:
                gsr.addParam(i, self._read_addr, self._read_len)
            gsr.makeParam()
        self._read_group = gsr
        self._gsw = sdk.GroupSyncWrite(port, self.ph, self.goal_item.addr, self.goal_item.size)
        self._gsw_params = False

    # --- torque -----------------------------------------------------------------------------
    def set_torque(self, on: bool, ids: Optional[Sequence[int]] = None) -> None:
        """Torque off, or on with Goal Current/Torque 0 written first (raises BusError)."""
        for i in (ids if ids is not None else self.ids):
            if on:
                self.write_item(i, self.goal_item.name, 0)
                if self.p2 and self.read_item(i, 'bus_watchdog') == -1:
                    self.clear_watchdog(i)
            self.write_item(i, 'torque_enable', 1 if on else 0)
            self.info[i].torque_enabled = on

    def hold_position(self, current_limit: float, ids: Optional[Sequence[int]] = None) -> None:
        """
        Leave the servos holding their present position with torque on, in their own loop.

        Used for ``on_shutdown: hold`` and ``on_command_timeout: hold``. P2 (every model): torque
        off (Operating Mode is EEPROM), Bus Watchdog 0 (the goals are no longer refreshed, and
        a held arm must stay held if the driver dies), Operating Mode 5 (Current-based Position
        Control; the switch set Goal Current to Current Limit), Goal Current = ``current_limit``
        [A] capped at the servo's Current Limit (in mode 5 Goal Current limits the current),
        Goal Position = Present Position (read last, after the torque-off gap), torque on.
        P1: Goal Position = Present Position, Torque Ctrl Mode Enable 0 (back to the MX-64's
        position control, no torque-off gap), Torque Enable 1 (it may come from torque off).
        """
        for i in (ids if ids is not None else self.ids):
            if self.p2:
                m = self.models[i]
                self.write_item(i, 'torque_enable', 0)
                self.write_item(i, 'bus_watchdog', 0)
                self.write_item(i, 'operating_mode', ct.P2_OPERATING_MODE_CURRENT_BASED_POSITION)
                limit = self.info[i].current_limit_raw or m.current_limit_raw
                self.write_item(i, 'goal_current',
                                min(limit, cv.p2_amps_to_raw(current_limit, m.current_unit_a)))
                self.write_item(i, 'goal_position', self.read_item(i, 'present_position'))
                self.write_item(i, 'torque_enable', 1)
            else:
                self.write_item(i, 'goal_position', self.read_item(i, 'present_position'))
                self.write_item(i, 'torque_ctrl_mode_enable', 0)
                self.write_item(i, 'torque_enable', 1)
            self.info[i].torque_enabled = True

    def resume_current_mode(self, ids: Optional[Sequence[int]] = None,
                            torque_on: bool = True) -> None:
        """
        Undo :meth:`hold_position`: back to current (P2) / torque (P1) mode with goal 0.

        P2: Torque Enable 0 (Operating Mode is EEPROM), Operating Mode 0 (the switch sets Goal
        Current to Current Limit), Goal Current 0, Bus Watchdog re-armed, then Torque Enable 1
        if ``torque_on``. The servo is limp from the first write to the last (three writes at
        1 Mbps). P1: Goal Torque 0, Torque Ctrl Mode Enable 1 (torque is not switched, no gap).
        """
        for i in (ids if ids is not None else self.ids):
            if self.p2:
                self.write_item(i, 'torque_enable', 0)
                self.write_item(i, 'operating_mode', ct.P2_OPERATING_MODE_CURRENT)
                self.write_item(i, 'goal_current', 0)
                if self.cfg.watchdog > 0.0:
                    self.write_item(i, 'bus_watchdog', self._watchdog_units())
                if torque_on:
                    self.write_item(i, 'torque_enable', 1)
                self.info[i].torque_enabled = torque_on
            else:
                self.write_item(i, 'goal_torque', 0)
                self.write_item(i, 'torque_ctrl_mode_enable', 1)

    def clear_watchdog(self, dxl_id: int) -> None:
        """P2: clear a Bus Watchdog trip (write 0), Goal Current 0, re-arm the watchdog."""
        self.write_item(dxl_id, 'bus_watchdog', 0)
        self.write_item(dxl_id, 'goal_current', 0)
        if self.cfg.watchdog > 0.0:
            self.write_item(dxl_id, 'bus_watchdog', self._watchdog_units())

    def recover(self, dxl_id: int, torque_on: bool, timeout: float = 2.0) -> ServoInfo:
        """
        Documented hardware-error recovery, then the safe start-up sequence.

        P2: REBOOT (clears Hardware Error Status and the Alert bit), wait for the servo to
        answer PING again. P1 (no REBOOT): write Torque Limit = Max Torque again.
        """
        port = self._need_port()
        if self.p2:
            try:
                rc, err = self.ph.reboot(port, dxl_id)
            except IO_ERRORS as exc:
                raise PortLost(f'{self.cfg.port}: {exc}') from exc
            if rc != sdk.COMM_SUCCESS:
                raise BusError(f'{self._where(dxl_id)}: REBOOT failed: {self._result_text(rc)}')
            deadline = time.monotonic() + timeout
            while True:
                time.sleep(0.02)
                try:
                    self.ping(dxl_id)
                    break
                except BusError:
                    if time.monotonic() > deadline:
                        raise BusError(f'{self._where(dxl_id)}: did not come back after REBOOT')
        else:
            self.write_item(dxl_id, 'torque_limit', self.read_item(dxl_id, 'max_torque'))
        self.counters[dxl_id].reinit += 1
        return self.initialise_servo(dxl_id, torque_on)

    # --- cycle ------------------------------------------------------------------------------
    def read_all(self) -> Dict[int, ServoSample]:
        """One SYNC READ (P2) / BULK READ (P1) of every servo; failures are per servo."""
        port = self._need_port()
        if self._read_group is None:
            self._make_groups()
        t0 = time.perf_counter()
        try:
            if self.p2 and self.fast:
                rc = self._read_group.fastSyncReadTxPacket()
            elif self.p2:
                rc = self._read_group.txPacket()
            else:
                g = self._read_group
                rc = self.ph.bulkReadTx(port, g.param, 3 * len(self.ids))   # SDK defect 1
            if rc != sdk.COMM_SUCCESS:
                raise BusError(f'{self.cfg.port}: read instruction not sent: '
                               f'{self._result_text(rc)}')
            samples = self._receive_fast() if self.fast else self._receive()
        except IO_ERRORS as exc:
            raise PortLost(f'{self.cfg.port}: {exc}') from exc
        finally:
            port.is_using = False      # txPacket took the port; rxPacket may not have run
        self.last_cycle_read_s = time.perf_counter() - t0
        return samples

    def _reply_budget_ms(self) -> float:
        port = self.port
        n = len(self.ids)
        per = (11 + self._read_len) if self.p2 else (6 + self._read_len)
        rdt_ms = self.cfg.return_delay_time * 0.002 + 0.1
        return port.tx_time_per_byte * per * n + n * rdt_ms + 2.0 * port.latency_ms \
            + self.cfg.timeout_margin_ms

    def _wait_readable(self, deadline: float) -> None:
        port = self.port
        if port.ser.in_waiting == 0:
            rem = deadline - time.monotonic()
            if rem > 0.0:
                select.select([port.ser.fileno()], [], [], rem)   # without holding the GIL

    def _receive_fast(self) -> Dict[int, ServoSample]:
        port = self.port
        n, size = len(self.ids), self._read_len + 4
        budget = (port.tx_time_per_byte * (8 + n * size) + self.cfg.return_delay_time * 0.002
                  + 0.1 + 2.0 * port.latency_ms + self.cfg.timeout_margin_ms)
        self._wait_readable(time.monotonic() + budget / 1000.0)
        port.setPacketTimeoutMillis(budget)
        data, rc, _err = self.ph.fastSyncReadRx(port, sdk.BROADCAST_ID, n * size)
        samples = {i: ServoSample(result='timeout' if rc == sdk.COMM_RX_TIMEOUT else 'corrupt')
                   for i in self.ids}
        if rc != sdk.COMM_SUCCESS or len(data) < n * size:
            for i in self.ids:
                if rc == sdk.COMM_RX_TIMEOUT:
                    self.counters[i].timeout += 1
                else:
                    self.counters[i].corrupt += 1
            return samples
        for k in range(n):
            err, dxl_id = data[k * size], data[k * size + 1]
            if dxl_id in samples:
                block = data[k * size + 2:k * size + 2 + self._read_len]
                samples[dxl_id] = self._decode(dxl_id, block, err)
                self.counters[dxl_id].ok += 1
        return samples

    def _receive(self) -> Dict[int, ServoSample]:
        port = self.port
        pending = set(self.ids)
        samples = {i: ServoSample(result='timeout') for i in self.ids}
        deadline = time.monotonic() + self._reply_budget_ms() / 1000.0
        fd = port.ser.fileno()
        id_idx = 4 if self.p2 else 2      # PKT_ID in the SDK's P2 / P1 layouts
        err_idx = 8 if self.p2 else 4
        while pending:
            rem = deadline - time.monotonic()
            if rem <= 0.0:
                break
            if port.ser.in_waiting == 0:
                select.select([fd], [], [], rem)     # wait without holding the GIL
                rem = deadline - time.monotonic()
                if rem <= 0.0 and port.ser.in_waiting == 0:
                    break
            port.setPacketTimeoutMillis(max(rem, 0.0) * 1000.0)
            if self.p2:
                pkt, rc = self.ph.rxPacket(port, False)
            else:
                pkt, rc = self.ph.rxPacket(port)
            if rc == sdk.COMM_SUCCESS:
                dxl_id = pkt[id_idx]
                if dxl_id not in pending:
                    continue
                pending.discard(dxl_id)
                data = pkt[err_idx + 1:err_idx + 1 + self._read_len]
                if len(data) != self._read_len:
                    samples[dxl_id] = ServoSample(result='corrupt')   # short status (SDK #665)
                    self.counters[dxl_id].corrupt += 1
                    continue
                samples[dxl_id] = self._decode(dxl_id, data, pkt[err_idx])
                self.counters[dxl_id].ok += 1
            elif rc == sdk.COMM_RX_CORRUPT:
                dxl_id = pkt[id_idx] if len(pkt) > id_idx else None
                if dxl_id in pending:
                    pending.discard(dxl_id)
                    samples[dxl_id] = ServoSample(result='corrupt')
                    self.counters[dxl_id].corrupt += 1
                elif not pkt:
                    break
            else:
                break
        for i in pending:
            self.counters[i].timeout += 1
        return samples

    def _decode(self, dxl_id: int, data, err: int) -> ServoSample:
        s = ServoSample(ok=True, status_error=err)
        if err:
            self.counters[dxl_id].error_status += 1
        if self.p2:
            lay = self._layout

            def get(name: str, signed: bool = False) -> int:
                off, size = lay[name]
                return cv.from_le(data, off, size, signed)

            cur = get('present_current', True)
            vel = get('present_velocity', True)
            pos = get('present_position', True)
            s.raw = {'present_current': cur, 'present_velocity': vel, 'present_position': pos}
            s.position = cv.counts_to_rad(pos)
            m = self.models[dxl_id]
            s.velocity = cv.p2_raw_to_rad_s(vel, m.velocity_unit_rpm)
            s.current = cv.p2_raw_to_amps(cur, m.current_unit_a)
            s.hardware_error = get('hardware_error_status')
            s.watchdog = get('bus_watchdog', True)
            s.voltage = 0.1 * get('present_input_voltage')
            s.temperature = float(get('present_temperature'))
            s.torque_enabled = get('torque_enable') == 1
        else:
            base = ct.P1_READ_START

            def get(addr: int, size: int) -> int:
                return cv.from_le(data, addr - base, size)

            pos = get(36, 2)
            spd = get(38, 2)
            cur = get(68, 2)
            s.raw = {'present_position': pos, 'present_speed': spd, 'present_load': get(40, 2),
                     'current': cur, 'torque_ctrl_mode_enable': get(70, 1)}
            s.position = cv.counts_to_rad(self._unwrap[dxl_id](pos))
            s.velocity = cv.p1_raw_to_rad_s(spd)
            s.current = cv.p1_current_raw_to_amps(cur)
            s.hardware_error = err & ~(ct.P1_ERR_INSTRUCTION | ct.P1_ERR_CHECKSUM
                                       | ct.P1_ERR_RANGE) & 0x7F
            s.voltage = 0.1 * get(42, 1)
            s.temperature = float(get(43, 1))
            s.torque_enabled = get(70, 1) == 1 and not (s.hardware_error & ct.P1_ERR_OVERLOAD)
        return s

    def write_goals(self, goals: Dict[int, int]) -> None:
        """One SYNC WRITE of Goal Current (P2, signed, model unit) / Goal Torque (P1) raw."""
        self._need_port()
        if self._gsw is None:
            self._make_groups()
        size = self.goal_item.size
        t0 = time.perf_counter()
        for i in self.ids:
            data = cv.le_bytes(int(goals.get(i, 0)), size)
            ok = self._gsw.changeParam(i, data) if self._gsw_params else \
                self._gsw.addParam(i, data)
            if not ok:
                raise BusError(f'servo ID {i}: cannot queue goal {goals.get(i, 0)}')
        self._gsw_params = True
        try:
            rc = self._gsw.txPacket()
        except IO_ERRORS as exc:
            raise PortLost(f'{self.cfg.port}: {exc}') from exc
        if rc != sdk.COMM_SUCCESS:
            raise BusError(f'{self.cfg.port}: goal SYNC WRITE failed: {self._result_text(rc)}')
        self.last_cycle_write_s = time.perf_counter() - t0


def _check_no_stuffing_needed(data: Sequence[int], what: str) -> None:
    """SDK 4.1.0 does not stuff TX packets (defect 2): refuse data containing FF FF FD."""
    for k in range(len(data) - 2):
        if data[k] == 0xFF and data[k + 1] == 0xFF and data[k + 2] == 0xFD:
            raise BusError(f'writing {what}: data contains FF FF FD, which dynamixel-sdk 4.1.0 '
                           'would send unstuffed')
