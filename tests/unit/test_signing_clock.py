"""MAVLink 2 signing timestamps follow the clock on both sides (DESIGN.md "Safety model").

pymavlink's ``sign_packet`` adds 1 per packet and never reads the clock, and a receiver refuses a
new stream more than one minute behind its own time; so an encoder that has run for a while must
still sign near the clock, and a decoder that has heard nothing for a while must still judge new
streams against the clock. The clocks here are driven by hand (``Signing.clock``); the bytes are
real pymavlink packets.
"""

from __future__ import annotations

from itertools import pairwise

from swarm_common.mavlink import Decoder, Encoder, mavlink2
from swarm_common.signing import (
    MAVLINK_EPOCH_UNIX_S,
    TIMESTAMP_UNITS_PER_S,
    Signing,
    signature_fields,
)

KEY = bytes(range(32))
WRONG_KEY = bytes(32)
T0 = 1_760_000_000.0  # an instant in 2025, Unix seconds


class Clock:
    """A wall clock that only moves when told to."""

    def __init__(self, t: float = T0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def units(unix_s: float) -> int:
    return int((unix_s - MAVLINK_EPOCH_UNIX_S) * TIMESTAMP_UNITS_PER_S)


def heartbeat() -> object:
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE, 3
    )


def stamp(data: bytes) -> int:
    return signature_fields(data)[1]


def test_long_running_encoder_signs_at_its_clock_and_strictly_increasing() -> None:
    clock = Clock()
    enc = Encoder(245, 190, Signing(KEY, clock=clock))
    early = [stamp(enc.encode(heartbeat())) for _ in range(10)]
    clock.t += 3600.0  # an hour of running in which this encoder sent nothing
    burst = [stamp(enc.encode(heartbeat())) for _ in range(2000)]  # all within one 10 us tick
    now = units(clock.t)
    assert abs(burst[0] - now) <= TIMESTAMP_UNITS_PER_S
    assert abs(burst[-1] - now) <= TIMESTAMP_UNITS_PER_S
    stamps = early + burst
    assert all(b > a for a, b in pairwise(stamps))


def test_a_receiver_started_later_accepts_a_long_running_sender() -> None:
    """The field defect: a vehicle joining 90 s after the daemon refused all it sent."""
    sender_clock, receiver_clock = Clock(), Clock()
    enc = Encoder(245, 190, Signing(KEY, clock=sender_clock))
    enc.encode(heartbeat())
    sender_clock.t += 90.0
    receiver_clock.t += 90.0
    dec = Decoder(Signing(KEY, clock=receiver_clock))
    assert len(dec.decode(enc.encode(heartbeat()))) == 1
    assert dec.signing_stats is not None
    assert (dec.signing_stats.signed_ok, dec.signing_stats.stale_stream) == (1, 0)


def test_receiver_judges_new_streams_by_the_clock_after_a_silence() -> None:
    clock = Clock()
    dec = Decoder(Signing(KEY, clock=clock))
    clock.t += 120.0  # two minutes of hearing nothing
    stale = Encoder(1, 1, Signing(KEY, clock=Clock(T0 + 30.0)))  # 90 s behind the receiver
    fresh = Encoder(2, 1, Signing(KEY, clock=Clock(clock.t - 30.0)))  # 30 s behind: in window
    assert dec.decode(stale.encode(heartbeat())) == []
    assert len(dec.decode(fresh.encode(heartbeat()))) == 1
    stats = dec.signing_stats
    assert stats is not None
    assert (stats.stale_stream, stats.signed_ok, stats.bad_signature) == (1, 1, 0)


def test_a_forged_future_packet_moves_neither_the_stream_nor_the_local_time() -> None:
    clock = Clock()
    dec = Decoder(Signing(KEY, clock=clock))
    forger = Encoder(1, 1, Signing(WRONG_KEY, clock=Clock(T0 + 10 * 365 * 86400.0)))
    honest = Encoder(1, 1, Signing(KEY, clock=clock))
    assert dec.decode(forger.encode(heartbeat())) == []
    assert len(dec.decode(honest.encode(heartbeat()))) == 1  # not taken for a replay
    late = Encoder(2, 1, Signing(KEY, clock=Clock(T0 - 90.0)))
    assert dec.decode(late.encode(heartbeat())) == []  # still judged against the clock
    stats = dec.signing_stats
    assert stats is not None
    assert (stats.bad_signature, stats.signed_ok, stats.stale_stream, stats.replayed) == (
        1,
        1,
        1,
        0,
    )
