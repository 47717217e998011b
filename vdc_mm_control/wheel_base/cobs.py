"""
Consistent Overhead Byte Stuffing (COBS), as used by the wheel-base protocol.

Cheshire and Baker, "Consistent Overhead Byte Stuffing", IEEE/ACM ToN 7(2), 1999. The encoded
block contains no 0x00 byte, so 0x00 can delimit frames; overhead is at most one byte per 254.
"""


class CobsError(ValueError):
    """Raised by :func:`decode` on a block that is not valid COBS."""


def encode(data: bytes) -> bytes:
    """Return the COBS encoding of ``data`` (no trailing delimiter)."""
    out = bytearray([0])
    code_index = 0
    code = 1
    for byte in data:
        if byte == 0:
            out[code_index] = code
            code_index = len(out)
            out.append(0)
            code = 1
            continue
        out.append(byte)
        code += 1
        if code == 0xFF:
            out[code_index] = code
            code_index = len(out)
            out.append(0)
            code = 1
    out[code_index] = code
    return bytes(out)


def decode(block: bytes) -> bytes:
    """Decode one COBS block (without its 0x00 delimiter); raise CobsError if invalid."""
    out = bytearray()
    i = 0
    n = len(block)
    while i < n:
        code = block[i]
        if code == 0:
            raise CobsError('zero byte inside a COBS block')
        end = i + code
        if end > n:
            raise CobsError('COBS code points past the end of the block')
        chunk = block[i + 1:end]
        if 0 in chunk:
            raise CobsError('zero byte inside a COBS block')
        out += chunk
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)
