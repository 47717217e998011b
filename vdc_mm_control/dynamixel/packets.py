"""
DYNAMIXEL Protocol 1.0 / 2.0 framing for the servo side (used by the emulator).

Protocol 2.0 (hardware.md 3.1): ``FF FF FD 00 ID LEN_L LEN_H INST PARAM... CRC_L CRC_H`` with
CRC-16/BUYPASS over everything before the CRC (after stuffing) and byte stuffing
``FF FF FD -> FF FF FD FD`` inside INST..params. Protocol 1.0 (3.2):
``FF FF ID LEN INST PARAM... CHK`` with ``CHK = ~(ID + LEN + INST + sum(params)) & 0xFF``.
"""

from dataclasses import dataclass
from typing import List, Optional, Tuple

BROADCAST_ID = 0xFE
P2_HEADER = bytes((0xFF, 0xFF, 0xFD, 0x00))
P2_STATUS = 0x55
P2_MAX_LEN = 1024


def _make_crc_table() -> List[int]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_CRC_TABLE = _make_crc_table()


def crc16(data: bytes, crc: int = 0) -> int:
    """CRC-16/BUYPASS (poly 0x8005, init 0, not reflected), as the P2 packets use."""
    for b in data:
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def p1_checksum(body: bytes) -> int:
    """P1 checksum of ID..last parameter."""
    return (~sum(body)) & 0xFF


def stuff(body: bytes) -> bytes:
    """Insert 0xFD after every ``FF FF FD`` (P2 byte stuffing of INST..params)."""
    out = bytearray()
    for b in body:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            # Only count original bytes: the pattern must not end in an inserted FD.
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Remove the stuffing byte from every ``FF FF FD FD`` in INST..params."""
    out = bytearray()
    i = 0
    n = len(body)
    while i < n:
        b = body[i]
        out.append(b)
        if (b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF
                and i + 1 < n and body[i + 1] == 0xFD):
            i += 2
            continue
        i += 1
    return bytes(out)


@dataclass
class Instruction:
    """A parsed instruction packet."""

    dxl_id: int
    inst: int
    params: bytes
    crc_ok: bool
    raw_len: int


def p2_status(dxl_id: int, err: int, params: bytes = b'') -> bytes:
    """Build a (stuffed) P2 status packet."""
    body = stuff(bytes((P2_STATUS, err & 0xFF)) + bytes(params))
    length = len(body) + 2
    pkt = P2_HEADER + bytes((dxl_id, length & 0xFF, length >> 8)) + body
    crc = crc16(pkt)
    return pkt + bytes((crc & 0xFF, crc >> 8))


def p2_fast_sync_status(slots: List[Tuple[int, int, bytes]]) -> bytes:
    """
    Build a FAST SYNC READ reply: one packet from 0xFE, slots (err, id, data), not stuffed.

    Each slot ends with a running CRC over everything from the header up to that point; the
    last slot's CRC is the packet CRC.
    """
    length = 1 + sum(len(d) + 4 for _e, _i, d in slots)
    pkt = bytearray(P2_HEADER + bytes((BROADCAST_ID, length & 0xFF, length >> 8, P2_STATUS)))
    for err, dxl_id, data in slots:
        pkt += bytes((err & 0xFF, dxl_id)) + bytes(data)
        crc = crc16(pkt)
        pkt += bytes((crc & 0xFF, crc >> 8))
    return bytes(pkt)


def p1_status(dxl_id: int, err: int, params: bytes = b'') -> bytes:
    """Build a P1 status packet."""
    body = bytes((dxl_id, len(params) + 2, err & 0xFF)) + bytes(params)
    return b'\xff\xff' + body + bytes((p1_checksum(body),))


def p2_instruction(dxl_id: int, inst: int, params: bytes = b'') -> bytes:
    """Build a P2 instruction packet (with stuffing; for tests and tools)."""
    body = stuff(bytes((inst,)) + bytes(params))
    length = len(body) + 2
    pkt = P2_HEADER + bytes((dxl_id, length & 0xFF, length >> 8)) + body
    crc = crc16(pkt)
    return pkt + bytes((crc & 0xFF, crc >> 8))


def p1_instruction(dxl_id: int, inst: int, params: bytes = b'') -> bytes:
    """Build a P1 instruction packet (for tests and tools)."""
    body = bytes((dxl_id, len(params) + 2, inst)) + bytes(params)
    return b'\xff\xff' + body + bytes((p1_checksum(body),))


class Parser:
    """Incremental instruction-packet parser for one protocol."""

    def __init__(self, protocol: float) -> None:
        """Create a parser for protocol 1.0 or 2.0."""
        self.protocol = protocol
        self.buf = bytearray()
        self.garbage_bytes = 0

    def feed(self, data: bytes) -> None:
        """Append received bytes."""
        self.buf += data

    def next(self) -> Optional[Instruction]:  # noqa: A003 - iterator-like name
        """Return the next complete instruction packet, or None if more bytes are needed."""
        return self._next_p2() if self.protocol >= 2.0 else self._next_p1()

    def _drop(self, n: int) -> None:
        del self.buf[:n]
        self.garbage_bytes += n

    def _next_p2(self) -> Optional[Instruction]:
        buf = self.buf
        while True:
            idx = buf.find(P2_HEADER)
            if idx < 0:
                # keep a possible partial header at the end
                keep = 0
                for k in (3, 2, 1):
                    if len(buf) >= k and bytes(buf[-k:]) == P2_HEADER[:k]:
                        keep = k
                        break
                self._drop(len(buf) - keep)
                return None
            if idx:
                self._drop(idx)
            if len(buf) < 7:
                return None
            length = buf[5] | (buf[6] << 8)
            if length < 3 or length > P2_MAX_LEN:
                self._drop(1)
                continue
            total = 7 + length
            if len(buf) < total:
                return None
            pkt = bytes(buf[:total])
            del buf[:total]
            crc_ok = crc16(pkt[:-2]) == (pkt[-2] | (pkt[-1] << 8))
            body = unstuff(pkt[7:-2])
            return Instruction(pkt[4], body[0], body[1:], crc_ok, total)

    def _next_p1(self) -> Optional[Instruction]:
        buf = self.buf
        while True:
            idx = buf.find(b'\xff\xff')
            if idx < 0:
                self._drop(len(buf) - (1 if buf[-1:] == b'\xff' else 0))
                return None
            if idx:
                self._drop(idx)
            if len(buf) < 4:
                return None
            if buf[2] == 0xFF:          # FF FF FF ...: slide by one
                self._drop(1)
                continue
            length = buf[3]
            if length < 2:
                self._drop(1)
                continue
            total = 4 + length
            if len(buf) < total:
                return None
            pkt = bytes(buf[:total])
            del buf[:total]
            crc_ok = p1_checksum(pkt[2:-1]) == pkt[-1]
            return Instruction(pkt[2], pkt[4], pkt[5:-1], crc_ok, total)
