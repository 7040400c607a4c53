"""SCIP 2.0, the Hokuyo URG protocol: checksums, the character encoding, and reply framing.

A request is a command, parameters and LF. A reply is the echo of the request, a status line
(two characters and a checksum), data lines (each ending in its checksum character), and an
empty line. Each data character carries six bits, ``c − 0x30``, most significant first.
"""

from __future__ import annotations

import numpy as np

from .contracts import HardwareError

__all__ = ["ScipError", "checksum", "decode", "decode_block", "encode", "encode_block", "line"]


class ScipError(HardwareError, ValueError):
    """A SCIP line or reply is malformed (bad checksum, bad characters, short data)."""

    role = "scan source"


def checksum(data: bytes) -> bytes:
    """The checksum character of a line: ``(sum of its bytes & 0x3F) + 0x30``."""
    return bytes([(sum(data) & 0x3F) + 0x30])


def line(data: bytes) -> bytes:
    """A data line with its checksum character and LF."""
    return data + checksum(data) + b"\n"


def decode(chars: bytes | str) -> int:
    """Decode a 2-, 3- or 4-character SCIP value (6 bits a character, most significant first)."""
    if isinstance(chars, str):
        chars = chars.encode("ascii")
    value = 0
    for c in chars:
        if not 0x30 <= c <= 0x6F:
            raise ScipError(f"{chars!r}: character {c:#x} outside the SCIP range 0x30–0x6F")
        value = (value << 6) | (c - 0x30)
    return value


def encode(value: int, width: int) -> bytes:
    """Encode ``value`` in ``width`` SCIP characters."""
    if not 0 <= value < 1 << (6 * width):
        raise ValueError(f"{value} does not fit in {width} SCIP characters")
    return bytes(((value >> (6 * (width - 1 - k))) & 0x3F) + 0x30 for k in range(width))


def encode_block(values: np.ndarray, width: int) -> bytes:
    """Values as data lines of at most 64 characters, each with its checksum and LF."""
    v = np.asarray(values, dtype=np.int64)
    shifts = 6 * np.arange(width - 1, -1, -1)
    chars = (((v[:, None] >> shifts) & 0x3F) + 0x30).astype(np.uint8).tobytes()
    return b"".join(line(chars[i:i + 64]) for i in range(0, len(chars), 64))


def decode_block(lines: list[bytes], width: int) -> np.ndarray:
    """Check and strip the data lines' checksums, join them, decode ``width``-character values.

    Raises
    ------
    ScipError
        On a bad checksum, a character outside the SCIP range, or a length that is not a
        multiple of ``width``.
    """
    if not lines:
        return np.zeros(0, dtype=np.int64)
    lengths = np.fromiter(map(len, lines), dtype=np.int64, count=len(lines))
    if lengths.min() < 2:
        k = int(np.argmin(lengths))
        raise ScipError(f"data line {lines[k]!r} is too short")
    buf = np.frombuffer(b"".join(lines), dtype=np.uint8)
    ends = np.cumsum(lengths)
    last = buf[ends - 1]  # each line's checksum character
    sums = np.add.reduceat(buf, ends - lengths, dtype=np.int64) - last
    bad = np.flatnonzero((sums & 0x3F) + 0x30 != last)
    if bad.size:
        raise ScipError(f"data line {lines[int(bad[0])][:12]!r}… has a bad checksum")
    keep = np.ones(buf.size, dtype=bool)
    keep[ends - 1] = False
    data = buf[keep]
    if data.size % width:
        raise ScipError(f"{data.size} data characters is not a multiple of {width}")
    if data.size and (data.min() < 0x30 or data.max() > 0x6F):
        raise ScipError("data characters outside the SCIP range")
    v = data.reshape(-1, width).astype(np.int64) - 0x30
    out = v[:, 0].copy()
    for k in range(1, width):
        out = (out << 6) | v[:, k]
    return out
