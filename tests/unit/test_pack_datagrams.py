"""Several MAVLink frames per datagram (``quadlink.io.udp.pack_datagrams``), read back by
pymavlink's own byte-stream parser and by quadlink's client link."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import random  # noqa: E402

from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from quadlink.io.udp import PACKED_DATAGRAM_BYTES, pack_datagrams  # noqa: E402
from quadlink.mavlink.codec import MavlinkCodec  # noqa: E402

#: Ethernet MTU 1500 less IPv4 (20 B, RFC 791) and UDP (8 B, RFC 768) headers.
UDP_PAYLOAD_AT_ETHERNET_MTU = 1500 - 20 - 8


def _frames(n: int, seed: int = 1) -> list[bytes]:
    """Real frames of varied lengths: ATTITUDE (28 B payload), STATUSTEXT (up to 54 B)."""
    rng = random.Random(seed)
    codec = MavlinkCodec(1, 1)
    out = []
    for i in range(n):
        if rng.random() < 0.5:
            msg = mavlink2.MAVLink_attitude_message(i, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
        else:
            text = "x" * rng.randint(1, 50)
            msg = mavlink2.MAVLink_statustext_message(6, text.encode(), 0, 0)
        out.append(codec.encode(msg))
    return out


def test_order_kept_bound_held_no_frame_split() -> None:
    frames = _frames(300)
    datagrams = pack_datagrams(frames)
    assert PACKED_DATAGRAM_BYTES <= UDP_PAYLOAD_AT_ETHERNET_MTU
    assert b"".join(datagrams) == b"".join(frames)  # same bytes, same order
    assert all(len(d) <= PACKED_DATAGRAM_BYTES for d in datagrams)
    assert len(datagrams) < len(frames) / 10  # ~30-60 B frames: dozens per datagram
    # Every datagram boundary is a frame boundary.
    ends = set()
    total = 0
    for f in frames:
        total += len(f)
        ends.add(total)
    total = 0
    for d in datagrams:
        total += len(d)
        assert total in ends


def test_a_frame_longer_than_the_limit_goes_alone_and_whole() -> None:
    frames = _frames(5)
    datagrams = pack_datagrams(frames, max_bytes=10)
    assert datagrams == frames


def test_pymavlink_parses_every_frame_of_a_packed_datagram_in_order() -> None:
    frames = _frames(200, seed=7)
    parser = mavlink2.MAVLink(None)
    got = []
    for datagram in pack_datagrams(frames):
        got += parser.parse_buffer(datagram) or []
    assert [m.get_msgbuf() for m in got] == frames
    assert [m.get_seq() for m in got] == [i % 256 for i in range(200)]


def test_quadlink_codec_decodes_packed_datagrams_without_drops() -> None:
    frames = _frames(200, seed=3)
    receiver = MavlinkCodec(255, 190)
    got = []
    for datagram in pack_datagrams(frames):
        got += receiver.decode(datagram)
    assert [bytes(m.get_msgbuf()) for m in got] == frames
    assert receiver.counters.dropped == 0


def test_whole_frames_fast_path_matches_pymavlink_and_falls_back_on_a_bad_frame() -> None:
    from quadlink.mavlink.codec import decode_whole_frames

    frames = _frames(20, seed=5)
    (datagram,) = pack_datagrams(frames)
    fast = decode_whole_frames(mavlink2.MAVLink(None), datagram)
    slow = mavlink2.MAVLink(None).parse_buffer(datagram)
    assert fast is not None and [m.get_msgbuf() for m in fast] == [m.get_msgbuf() for m in slow]
    broken = bytearray(datagram)
    broken[-1] ^= 0xFF  # the last frame's CRC
    assert decode_whole_frames(mavlink2.MAVLink(None), bytes(broken)) is None
    receiver = MavlinkCodec(255, 190)
    got = receiver.decode(bytes(broken))  # the general parser: 19 good, 1 counted bad
    assert len(got) == 19 and receiver.counters.bad_crc == 1


def test_count_frames_reads_the_headers_of_v2_and_v1_frames() -> None:
    from pymavlink.dialects.v10 import common as mavlink1

    from quadlink.mavlink.codec import count_frames

    frames = _frames(30, seed=9)
    v1 = mavlink1.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mavlink1.MAVLink(None))
    assert v1[0] == 0xFE  # MAVLink 1 start marker (mavlink-devguide: serialization)
    datagrams = pack_datagrams([*frames, v1])
    assert sum(count_frames(d) for d in datagrams) == 31
    assert count_frames(b"") == 0 and count_frames(b"\x00garbage") == 0
