"""
Serial link to the base MCU over pyserial: reader thread, reconnect, error counters.

:class:`SerialLink` owns the port. Its reader thread opens it (retrying every
``reconnect_period`` while it is missing), feeds received bytes to a
:class:`~vdc_mm_control.wheel_base.protocol.FrameParser` and hands every valid frame to
``on_frame(frame, rx_monotonic, rx_stamp)``. A read or write failure (port vanished, device
unplugged) closes the port and the thread reopens it by path, so a replugged adapter is picked up.
No ROS here.
"""

from dataclasses import asdict, dataclass
import threading
import time
from typing import Callable, Dict, Optional

import serial

from vdc_mm_control.wheel_base import protocol as p


@dataclass
class LinkCounters:
    """Link-level counters (monotonic)."""

    bytes_tx: int = 0
    frames_tx: int = 0
    frames_lost: int = 0      # gaps in the MCU's sequence numbers
    timeouts: int = 0         # episodes of telemetry silence longer than telemetry_timeout
    connects: int = 0
    disconnects: int = 0
    open_failures: int = 0
    read_errors: int = 0
    write_errors: int = 0
    write_timeouts: int = 0
    send_while_closed: int = 0


FrameCallback = Callable[[p.Frame, float, float], None]


class SerialLink:
    """
    Thread-safe link; ``send`` may be called from any thread.

    port: device path (e.g. /dev/ttyUSB0 or an emulator symlink). baudrate [baud].
    telemetry_timeout [s]: silence after which a timeout episode is counted. reconnect_period [s].
    frame_timeout [s]: an unfinished frame older than this is discarded as partial.
    stamp_clock: returns the time used for ``rx_stamp`` [s] (default time.time).
    """

    def __init__(self, port: str, baudrate: int, on_frame: Optional[FrameCallback] = None,
                 telemetry_timeout: float = 0.05, reconnect_period: float = 0.5,
                 frame_timeout: float = 0.1,
                 stamp_clock: Callable[[], float] = time.time,
                 on_connect: Optional[Callable[[], None]] = None,
                 on_disconnect: Optional[Callable[[str], None]] = None) -> None:
        self.port = port
        self.baudrate = baudrate
        self.on_frame = on_frame
        self.telemetry_timeout = telemetry_timeout
        self.reconnect_period = reconnect_period
        self.stamp_clock = stamp_clock
        self.on_connect = on_connect
        self.on_disconnect = on_disconnect
        self.parser = p.FrameParser(frame_timeout=frame_timeout)
        self.counters = LinkCounters()
        self.last_error = ''
        self._ser: Optional[serial.Serial] = None
        self._lock = threading.Lock()
        self._broken = False
        self._seq = 0
        self._last_rx_seq: Optional[int] = None
        self._last_rx = 0.0
        self._silent = False
        self._running = False
        self._thread: Optional[threading.Thread] = None
        self._connected_at = 0.0

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Start the reader thread (it opens the port)."""
        if self._thread is not None:
            return
        self._running = True
        self._thread = threading.Thread(target=self._run, name='wheel_base_link', daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the reader thread and close the port."""
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close('stopped')

    @property
    def connected(self) -> bool:
        """Whether the port is open."""
        return self._ser is not None

    def silence(self, now: Optional[float] = None) -> float:
        """Seconds since the last valid frame (since connecting if none) [monotonic]."""
        now = time.monotonic() if now is None else now
        return now - max(self._last_rx, self._connected_at)

    def snapshot(self) -> Dict[str, object]:
        """All counters (link and parser) as a flat dict."""
        d: Dict[str, object] = asdict(self.counters)
        d.update(asdict(self.parser.stats))
        d['bad_frames'] = self.parser.stats.bad_frames
        d['connected'] = self.connected
        d['port'] = self.port
        d['baudrate'] = self.baudrate
        d['last_error'] = self.last_error
        return d

    # ------------------------------------------------------------------ sending
    def send(self, msg: p.Message) -> Optional[int]:
        """Encode and write ``msg``; return its sequence number, or None if not sent."""
        with self._lock:
            ser = self._ser
            if ser is None or self._broken:
                self.counters.send_while_closed += 1
                return None
            seq = self._seq
            frame = p.encode(msg, seq)
            try:
                ser.write(frame)
            except serial.SerialTimeoutException:
                self.counters.write_timeouts += 1
                return None
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                self.counters.write_errors += 1
                self.last_error = f'write: {exc}'
                self._broken = True
                return None
            self._seq = (seq + 1) & 0xFF
            self.counters.frames_tx += 1
            self.counters.bytes_tx += len(frame)
            return seq

    # ------------------------------------------------------------------ reader thread
    def _open(self) -> bool:
        # pyserial flushes the input on open; the parser starts synced: a partial first frame
        # fails its check (counted), while waiting for a first delimiter would lose a whole one.
        try:
            ser = serial.Serial(self.port, self.baudrate, timeout=0.02, write_timeout=0.2)
        except (serial.SerialException, OSError, ValueError) as exc:
            self.counters.open_failures += 1
            self.last_error = f'open: {exc}'
            return False
        with self._lock:
            self._ser = ser
            self._broken = False
        self.parser.reset(synced=True)
        self._last_rx_seq = None
        self._connected_at = time.monotonic()
        self._silent = False
        self.counters.connects += 1
        if self.on_connect is not None:
            self.on_connect()
        return True

    def _close(self, reason: str) -> None:
        with self._lock:
            ser, self._ser = self._ser, None
            self._broken = False
        if ser is None:
            return
        try:
            ser.close()
        except (serial.SerialException, OSError):
            pass
        self.parser.reset(synced=True)
        self.counters.disconnects += 1
        if self.on_disconnect is not None:
            self.on_disconnect(reason)

    def _run(self) -> None:
        while self._running:
            if self._ser is None:
                if not self._open():
                    self._sleep(self.reconnect_period)
                continue
            if self._broken:
                self._close(self.last_error or 'write failed')
                continue
            ser = self._ser
            try:
                n = ser.in_waiting
                data = ser.read(n if n > 0 else 1)
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                self.counters.read_errors += 1
                self.last_error = f'read: {exc}'
                self._close(self.last_error)
                self._sleep(self.reconnect_period)
                continue
            now = time.monotonic()
            stamp = self.stamp_clock()
            for frame in self.parser.feed(data, now) if data else ():
                self._on_valid(frame, now, stamp)
            if not data:
                self.parser.expire(now)
            if self.silence(now) > self.telemetry_timeout:
                if not self._silent:
                    self._silent = True
                    self.counters.timeouts += 1
            else:
                self._silent = False

    def _on_valid(self, frame: p.Frame, now: float, stamp: float) -> None:
        if self._last_rx_seq is not None:
            gap = (frame.seq - self._last_rx_seq - 1) & 0xFF
            if gap < 128:
                self.counters.frames_lost += gap
        self._last_rx_seq = frame.seq
        self._last_rx = now
        if self.on_frame is not None:
            try:
                self.on_frame(frame, now, stamp)
            except Exception as exc:  # noqa: B902 - a consumer bug must not kill the reader
                self.last_error = f'on_frame: {exc!r}'

    def _sleep(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while self._running and time.monotonic() < end:
            time.sleep(min(0.05, end - time.monotonic()))
