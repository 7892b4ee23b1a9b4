"""MAVLink 2 message signing (pymavlink's ``MAVLink.signing``): the key file and the policy.

The crypto, timestamps and per-stream replay check are pymavlink's (``sign_packet`` and
``MAVLink.check_signature``: sha256_48 over key + packet, a 48-bit timestamp in 10 us units since
2015-01-01 that must grow per (link id, sysid, compid) stream, and a new stream no more than one
minute behind our clock). This module only

- reads the 32-byte secret key from a file that must not be readable by group or others
  (as PX4 keeps ``mavlink-signing-key.bin`` at mode 0600);
- makes both sides' timestamps follow the clock (``Signing.clock``, the OS clock, ``follow_clock``):
  pymavlink's ``sign_packet`` adds 1 per packet and never reads the clock, and our encoders
  decode nothing, so a minute after start their stamps would fall outside the window a receiver
  started since gives a new stream. Every timestamp we sign with is max(last + 1, now), and a
  verifier judges new streams against max(newest verified, now);
- sets up an outgoing ``MAVLink`` object (``sign_outgoing``, ``link_id``);
- sets up an incoming one with the accept policy (``allow_unsigned_callback``) and counters that
  tell a bad signature from a replay from an unsigned packet;
- undoes one pymavlink weakness: ``check_signature`` records a stream's timestamp *before* it
  checks the signature, so one forged packet with a far-future timestamp would lock the real
  sender's stream out. We put the old timestamp back when the check fails.
"""

from __future__ import annotations

import os
import re
import secrets
import stat
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

KEY_BYTES = 32
MAVLINK_EPOCH_UNIX_S = 1420070400  # 2015-01-01T00:00:00Z
TIMESTAMP_UNITS_PER_S = 100_000  # 10 us
PX4_KEY_FILE_BYTES = 40  # PX4's mavlink-signing-key.bin: 32-byte key + 8-byte timestamp
RADIO_STATUS_ID = 109  # the spec suggests always accepting it unsigned (radios cannot sign)
_HEX_KEY = re.compile(rb"\s*([0-9a-fA-F]{64})\s*")


class KeyFileError(ValueError):
    """A signing key file that is missing, unreadable, too open or not a key."""


@dataclass(frozen=True)
class Signing:
    """What a MAVLink endpoint signs with and what it accepts."""

    key: bytes = field(repr=False)  # never in logs or status
    require: bool = True  # False: unsigned packets are accepted (and counted); bad ones never
    link_id: int = 0
    clock: Callable[[], float] = field(default=time.time, repr=False, compare=False)  # Unix s

    def __post_init__(self) -> None:
        if len(self.key) != KEY_BYTES:
            raise ValueError(f"a MAVLink signing key is {KEY_BYTES} bytes, got {len(self.key)}")
        if not 0 <= self.link_id <= 255:
            raise ValueError(f"link_id must be 0..255, got {self.link_id}")


@dataclass
class SigningStats:
    """Incoming packets by signature verdict (one endpoint's decoder)."""

    signed_ok: int = 0
    bad_signature: int = 0  # wrong key or altered packet
    replayed: int = 0  # timestamp not newer than the stream's last one (replay or duplicate)
    stale_stream: int = 0  # a new stream more than one minute behind our clock
    unsigned_rejected: int = 0
    unsigned_accepted: int = 0  # require false, or RADIO_STATUS


def load_key(path: str | Path) -> bytes:
    """The 32-byte key in ``path``: 64 hex digits, 32 raw bytes, or PX4's 40-byte key file.

    Refused (KeyFileError) when group or others may read or write it: a key others can read is
    no secret, and the error says how to fix it."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError as exc:
        raise KeyFileError(f"signing key {p}: cannot open: {exc.strerror or exc}") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())  # the file we read, not whatever the path names later
        if not stat.S_ISREG(st.st_mode):
            raise KeyFileError(f"signing key {p}: not a regular file")
        if st.st_mode & 0o077:
            raise KeyFileError(
                f"signing key {p}: mode {stat.S_IMODE(st.st_mode):04o} lets group/others access "
                f"it; run: chmod 600 {p}"
            )
        data = f.read(4096)
    return parse_key(data, p)


def parse_key(data: bytes, where: Path | str = "key") -> bytes:
    m = _HEX_KEY.fullmatch(data)
    if m is not None:
        return bytes.fromhex(m.group(1).decode())
    if len(data) in (KEY_BYTES, PX4_KEY_FILE_BYTES):
        return data[:KEY_BYTES]
    raise KeyFileError(
        f"signing key {where}: expected 64 hex digits, {KEY_BYTES} raw bytes or a PX4 "
        f"{PX4_KEY_FILE_BYTES}-byte key file, got {len(data)} bytes"
    )


def write_key(path: str | Path) -> bytes:
    """Create ``path`` (mode 0600, never overwriting) holding a new random key as hex."""
    key = secrets.token_bytes(KEY_BYTES)
    fd = os.open(Path(path), os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    return key


def timestamp_now(clock: Callable[[], float] = time.time) -> int:
    """The MAVLink signing timestamp of this instant (10 us units since 2015-01-01)."""
    return int((clock() - MAVLINK_EPOCH_UNIX_S) * TIMESTAMP_UNITS_PER_S)


def follow_clock(state: Any, clock: Callable[[], float]) -> None:
    """Raise a pymavlink signing state's ``timestamp`` to ``clock``'s now if it is behind.

    pymavlink signs with ``timestamp`` and then adds 1 (never reading the clock), and judges a
    new stream against it; done before every signature and every check, this makes outgoing
    stamps max(last + 1, now), strictly increasing even within one 10 us tick, and our time for
    a new stream's one-minute window right after any silence."""
    state.timestamp = max(state.timestamp, timestamp_now(clock))


def sign_outgoing(mav: Any, signing: Signing) -> None:
    """Make pymavlink sign everything ``mav`` packs from now on; call ``follow_clock`` before
    each pack (``swarm_common.mavlink.Encoder`` does)."""
    mav.signing.secret_key = signing.key
    mav.signing.link_id = signing.link_id
    mav.signing.timestamp = timestamp_now(signing.clock)
    mav.signing.sign_outgoing = True


def verify_incoming(mav: Any, signing: Signing, stats: SigningStats) -> None:
    """Make pymavlink check every packet ``mav`` decodes; ``mav`` must be a VerifyingMAVLink."""
    mav.signing.secret_key = signing.key
    mav.signing.timestamp = timestamp_now(signing.clock)
    mav.signing_clock = signing.clock
    mav.signing_stats = stats

    def allow_unsigned(m: Any, msg_id: int) -> bool:
        # pymavlink asks this for unsigned packets *and* after a failed check; a failed
        # signature is never let through, whatever the policy.
        if m.last_check_failed:
            m.last_check_failed = False
            return False
        if not signing.require or msg_id == RADIO_STATUS_ID:
            stats.unsigned_accepted += 1
            return True
        stats.unsigned_rejected += 1
        return False

    mav.signing.allow_unsigned_callback = allow_unsigned


def signature_fields(msgbuf: bytes | bytearray) -> tuple[int, int]:
    """(link id, timestamp) of a signed packet's 13-byte signature block."""
    link_id = msgbuf[-13]
    low, high = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
    return link_id, low + (high << 32)


def verifying_mavlink_class(base: type) -> type:
    """A subclass of pymavlink's ``MAVLink`` whose failed checks are classified and undone."""

    class VerifyingMAVLink(base):
        last_check_failed = False
        signing_stats: SigningStats | None = None
        signing_clock: Callable[[], float] | None = None

        def check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
            if self.signing_clock is not None:
                # A new stream may be at most one minute behind max(newest verified, now).
                follow_clock(self.signing, self.signing_clock)
            link_id, ts = signature_fields(msgbuf)
            stream = (link_id, src_system, src_component)
            known = self.signing.stream_timestamps.get(stream)
            ok = bool(super().check_signature(msgbuf, src_system, src_component))
            stats = self.signing_stats
            if ok:
                if stats is not None:
                    stats.signed_ok += 1
                return True
            # pymavlink stored the unverified timestamp first: restore the stream's real one.
            if known is None:
                self.signing.stream_timestamps.pop(stream, None)
            else:
                self.signing.stream_timestamps[stream] = known
            self.last_check_failed = True
            if stats is not None:
                if known is not None and ts <= known:
                    stats.replayed += 1
                elif known is None and ts + 60 * TIMESTAMP_UNITS_PER_S < self.signing.timestamp:
                    stats.stale_stream += 1
                else:
                    stats.bad_signature += 1
            return False

    return VerifyingMAVLink
