"""The ``.tlog`` format (MAVProxy's, read by mavlogdump.py, MAVExplorer, QGroundControl), and the
clock that stamps it.

A tlog is a plain concatenation of entries, one per MAVLink packet::

    entry  = timestamp packet
    timestamp = uint64 big-endian, microseconds since the Unix epoch
    packet = the packet's bytes as on the wire (MAVLink 2: 0xFD, len, incompat_flags, ...,
             12 + len bytes, plus 13 signature bytes when incompat_flags & 0x01;
             MAVLink 1: 0xFE, len, ..., 8 + len bytes)

There is no header and no index: a reader finds each packet's length from its own header.

``TlogClock`` stamps packets from the monotonic clock anchored once to the wall clock, so the
stamps of one run never go backwards (a wall-clock step would make them), and it turns a stamp
back into the monotonic instant the daemon used for that packet: ``mono(t_us)`` is computed the
same way, from the same integers, by the daemon and by ``replay``, so both get the same float.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

TIMESTAMP = struct.Struct(">Q")
MAVLINK2_MAGIC, MAVLINK1_MAGIC = 0xFD, 0xFE
MAVLINK2_OVERHEAD, MAVLINK1_OVERHEAD = 12, 8  # header + checksum
SIGNATURE_LEN = 13
INCOMPAT_SIGNED = 0x01


@dataclass(frozen=True)
class TlogClock:
    """Stamps in microseconds since the epoch, from ``time.monotonic`` anchored at start.

    t_us = anchor_us + round((monotonic - anchor_mono) * 1e6);  mono(t_us) = anchor_mono +
    (t_us - anchor_us) / 1e6, within 0.5 µs of the monotonic reading it came from."""

    anchor_us: int
    anchor_mono: float

    @classmethod
    def start(cls) -> TlogClock:
        return cls(round(time.time() * 1e6), time.monotonic())

    def stamp(self) -> tuple[int, float]:
        """Now: (tlog timestamp, the monotonic instant it stands for)."""
        t_us = self.anchor_us + round((time.monotonic() - self.anchor_mono) * 1e6)
        return t_us, self.mono(t_us)

    def mono(self, t_us: int) -> float:
        return self.anchor_mono + (t_us - self.anchor_us) / 1e6

    def us(self, mono: float) -> int:
        return self.anchor_us + round((mono - self.anchor_mono) * 1e6)


@dataclass(frozen=True)
class TlogEntry:
    t_us: int
    packet: bytes


class TlogError(ValueError):
    """Not a tlog, or a damaged one: says where."""


def entry(t_us: int, packet: bytes) -> bytes:
    return TIMESTAMP.pack(t_us) + packet


def packet_length(data: bytes | memoryview, at: int) -> int | None:
    """Length of the packet starting at ``at``; None when no packet starts there."""
    if at + 3 > len(data):
        return None
    magic, payload = data[at], data[at + 1]
    if magic == MAVLINK2_MAGIC:
        signed = data[at + 2] & INCOMPAT_SIGNED
        return MAVLINK2_OVERHEAD + payload + (SIGNATURE_LEN if signed else 0)
    if magic == MAVLINK1_MAGIC:
        return MAVLINK1_OVERHEAD + payload
    return None


def read_tlog(path: Path) -> Iterator[TlogEntry]:
    """Every entry of a tlog, in file order; TlogError at the first damaged one (a file cut
    short by a crash ends with a torn entry: that one is reported too)."""
    data = memoryview(path.read_bytes())
    at = 0
    while at < len(data):
        if at + TIMESTAMP.size > len(data):
            raise TlogError(f"{path}: byte {at}: torn timestamp at the end of the file")
        (t_us,) = TIMESTAMP.unpack_from(data, at)
        n = packet_length(data, at + TIMESTAMP.size)
        if n is None:
            raise TlogError(f"{path}: byte {at + TIMESTAMP.size}: no MAVLink packet starts here")
        end = at + TIMESTAMP.size + n
        if end > len(data):
            raise TlogError(f"{path}: byte {at}: packet cut short at the end of the file")
        yield TlogEntry(int(t_us), bytes(data[at + TIMESTAMP.size : end]))
        at = end
