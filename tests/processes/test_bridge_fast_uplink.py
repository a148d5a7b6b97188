"""The bridge's UDP link with its fast uplink on and off, fed the same datagrams over
loopback: the same raw samples, the same JSON, the same counts, for good frames (one, or
several packed, as ``quadlink sitl`` sends them) and for every kind of datagram the fast
path leaves to the general one (signed, MAVLink 1, frames of an id not checked among
them, a bad CRC, an unknown id, a truncated frame), on an unsigned link and on a signing
one."""

from __future__ import annotations

import json
import re
import socket
import time
from typing import Any

import pytest
from test_bridge_process import Samples, open_peer, start_bridge

from quadlink.bridge.frame_json import FrameJson
from quadlink.bridge.keys import JsonMapper
from quadlink.bridge.transport import UdpLink
from quadlink.io.process import free_udp_port
from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.dialect import mavlink2
from quadlink.mavlink.endpoints import parse_endpoint
from quadlink.mavlink.fastpack import frame_payload
from quadlink.mavlink.signing import SigningKey, SigningSession

KEY = SigningKey.from_passphrase("fast uplink test")
_REFERENCE = json.JSONEncoder(separators=(",", ":"), allow_nan=False)


def _timesync(i: int) -> Any:
    return mavlink2.MAVLink_timesync_message(1000 + i, -(2**40) - i)


def _datagrams() -> list[tuple[str, bytes]]:
    """(what it is, the datagram): a good one-frame datagram between each odd one."""
    plain = MavlinkCodec(7, 1)
    signer = MavlinkCodec(7, 1)
    signer.set_signing(SigningSession(KEY, now_unix_s=time.time()))
    v1 = mavlink2.MAVLink(None, srcSystem=7, srcComponent=1)
    bad_crc = bytearray(plain.encode(_timesync(90)))
    bad_crc[-1] ^= 0xFF
    cls = mavlink2.MAVLink_timesync_message
    unknown = frame_payload(0xABCDE, 0, bytes(8), 1, 7, 1)  # an id common.xml lacks
    odd = [
        ("signed", signer.encode(_timesync(91))),
        ("mavlink1", _timesync(92).pack(v1, force_mavlink1=True)),
        ("two frames", plain.encode(_timesync(93)) + plain.encode(_timesync(94))),
        ("packed", plain.encode(_timesync(96)) + plain.encode(mavlink2.MAVLink_attitude_message(
            6, 0.1, 0.2, 0.3, 0, 0, 0)) + plain.encode(_timesync(97))),
        ("packed with a heartbeat", plain.encode(_timesync(98)) + plain.encode(
            mavlink2.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))),
        ("packed, torn tail", plain.encode(_timesync(89)) + plain.encode(_timesync(88))[:-4]),
        ("bad crc", bytes(bad_crc)),
        ("unknown id", unknown),
        ("truncated", plain.encode(_timesync(95))[:-3]),
        ("attitude", plain.encode(mavlink2.MAVLink_attitude_message(5, 0.5, float("nan"),
                                                                    float("inf"), 0, 0, 0))),
        ("long payload", frame_payload(cls.id, cls.crc_extra, bytes(range(1, 25)), 2, 7, 1)),
    ]  # fmt: skip
    out: list[tuple[str, bytes]] = []
    for i, item in enumerate(odd):
        out += [("good", plain.encode(_timesync(i))), item]
    return out + [("good", plain.encode(_timesync(99)))]


def _learned_fast(link: UdpLink, mapper: JsonMapper) -> FrameJson:
    """A FrameJson that has checked TIMESYNC and ATTITUDE, as the bridge's does after the
    first frame of each (decoded the general way)."""
    fast = FrameJson(mapper)
    codec = MavlinkCodec(9, 9)
    for msg in (_timesync(0), mavlink2.MAVLink_attitude_message(1, 0, 0, 0, 0, 0, 0)):
        (decoded,) = MavlinkCodec(255, 190).decode(codec.encode(msg))
        fast.learn(decoded)
    link.value_fields = fast.fields
    return fast


def _through(links: list[UdpLink], datagrams: list[tuple[str, bytes]]) -> list[list[Any]]:
    """Each link's ``read_many`` of each datagram, sent one at a time."""
    got: list[list[Any]] = [[] for _ in links]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle:
        for _, data in datagrams:
            for link, out in zip(links, got, strict=True):
                vehicle.sendto(data, ("127.0.0.1", link.local_port))
                (read,) = link.read_many(5.0, 1)
                out.append(read)
    return got


def _json(mapper: JsonMapper, fast: FrameJson, messages: list[Any]) -> list[bytes]:
    return [fast.dumps(m) if type(m) is tuple else mapper.dumps(m) for m in messages]


def _compare(signing: bool) -> None:
    mapper = JsonMapper()
    links = [UdpLink(parse_endpoint(f"udpin:127.0.0.1:{free_udp_port()}")) for _ in range(2)]
    try:
        if signing:
            for link in links:
                link.set_signing(SigningSession(KEY, now_unix_s=time.time()))
        fast = _learned_fast(links[0], mapper)
        general = FrameJson(mapper)  # never learns: links[1] stays on the general path
        datagrams = _datagrams()
        quick, slow = _through(links, datagrams)
        for (what, _), (q_raw, q_msgs), (s_raw, s_msgs) in zip(datagrams, quick, slow,
                                                                strict=True):  # fmt: skip
            assert q_raw == s_raw, what
            assert _json(mapper, fast, q_msgs) == _json(mapper, general, s_msgs), what
            took_fast = [type(m) is tuple for m in q_msgs]
            assert not any(type(m) is tuple for m in s_msgs)
            fast_frames = {"good": 1, "attitude": 1, "two frames": 2, "packed": 3}.get(what)
            assert took_fast == ([True] * fast_frames if fast_frames and not signing else
                                 [False] * len(s_msgs)), what  # fmt: skip
        assert links[0]._codec.counters == links[1]._codec.counters
        assert links[0]._by_sysid == links[1]._by_sysid == {7: ("127.0.0.1", _sender_port(
            links[1]))}  # fmt: skip
        counters = links[1]._codec.counters
        if signing:
            # the signed frame, and the HEARTBEAT that PX4's allowlist lets in unsigned
            # (quadlink/mavlink/signing.py: ALLOWED_UNSIGNED_IDS)
            assert counters.messages == 2
            # every other unsigned frame that parses: 12 good, MAVLink 1, two, attitude,
            # long, three packed, the TIMESYNC packed with the heartbeat, the torn pair's first
            assert counters.signature_rejected == 12 + 1 + 2 + 1 + 1 + 3 + 1 + 1
        else:
            assert counters.bad_crc >= 1 and counters.unknown_id == 1 and counters.truncated == 2
            # goods, signed, v1, two, attitude, long, packed, packed with the heartbeat,
            # the torn pair's first
            assert counters.messages == 12 + 1 + 1 + 2 + 1 + 1 + 3 + 2 + 1
    finally:
        for link in links:
            link.close()


def _sender_port(link: UdpLink) -> int:
    addr = link._last_addr
    assert addr is not None
    return addr[1]


def test_fast_and_general_links_agree_on_every_datagram() -> None:
    _compare(signing=False)


def test_a_signing_link_never_takes_the_fast_path_and_counts_the_same() -> None:
    _compare(signing=True)


def _not_probe(sample: Any) -> bool:
    """Not the JSON of a probe (TIMESYNC tc1 = -1, sent until the subscriptions met)."""
    return b'"tc1":-1,' not in sample.payload.to_bytes()


def _not_raw_probe(sample: Any) -> bool:
    msgs = MavlinkCodec(255, 190).decode(sample.payload.to_bytes())
    return not (len(msgs) == 1 and msgs[0].get_type() == "TIMESYNC" and msgs[0].tc1 == -1)


@pytest.mark.timeout(60)
def test_bridge_process_publishes_the_general_paths_json_for_fast_frames() -> None:
    """A ``quadlink bridge`` process fed one-frame datagrams (fast after each id's first)
    and a packed one (general): every JSON sample on ``<prefix>/out`` and on the message's
    own key is ``json``'s text for the frame decoded the general way, in order; the raw
    samples are the datagrams; the summary counts every message once."""
    bridge = start_bridge()
    peer = open_peer(bridge.endpoint)
    try:
        out, own, raw = (Samples(peer, key) for key in
                         ("mavlink/out", "mavlink/1/1/TIMESYNC", "mavlink/raw/out"))  # fmt: skip
        codec = MavlinkCodec(1, 1)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle:
            to = ("127.0.0.1", bridge.udp_port)
            probe = codec.encode(mavlink2.MAVLink_timesync_message(-1, 0))
            deadline = time.monotonic() + 20.0
            while own.queue.empty() or out.queue.empty():  # the subscriptions have met
                assert time.monotonic() < deadline, "the bridge never published"
                vehicle.sendto(probe, to)
                time.sleep(0.05)
            nan, inf = float("nan"), float("inf")
            datagrams = [codec.encode(_timesync(i)) for i in range(20)]
            datagrams += [codec.encode(mavlink2.MAVLink_attitude_message(i, nan, inf, -0.0,
                                                                         1e-30, -inf, 2.5))
                          for i in range(5)]  # fmt: skip
            datagrams.append(codec.encode(_timesync(30)) + codec.encode(_timesync(31)))
            datagrams.append(codec.encode(mavlink2.MAVLink_statustext_message(
                4, b"caf\xc3\xa9 \"x\"\0rest", 0, 0)))  # fmt: skip
            datagrams += [codec.encode(_timesync(40 + i)) for i in range(5)]
            for data in datagrams:
                vehicle.sendto(data, to)
        decoded = [m for data in datagrams for m in MavlinkCodec(255, 190).decode(data)]
        expected = [_REFERENCE.encode(JsonMapper().to_json(m)).encode() for m in decoded]
        got_out = [out.wait(_not_probe, 10.0, f"JSON {i}").payload.to_bytes()
                   for i in range(len(expected))]  # fmt: skip
        assert got_out == expected
        timesync = [e for m, e in zip(decoded, expected, strict=True)
                    if m.get_type() == "TIMESYNC"]  # fmt: skip
        assert [own.wait(_not_probe, 10.0, "TIMESYNC").payload.to_bytes()
                for _ in timesync] == timesync  # fmt: skip
        assert [raw.wait(_not_raw_probe, 10.0, "raw").payload.to_bytes()
                for _ in datagrams] == datagrams  # fmt: skip
        assert json.loads(expected[20])["message"]["pitch"] is None  # NaN is null
    finally:
        peer.close()
        status, err = bridge.stop()
    assert status == 0, err
    match = re.search(r"bridge: (\d+) raw samples / (\d+) messages up", err)
    assert match is not None, err
    probes = int(match.group(1)) - len(datagrams)
    assert probes >= 1 and int(match.group(2)) == probes + len(decoded), err
    assert "0 undecodable" in err, err
