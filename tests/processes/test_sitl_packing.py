"""``quadlink sitl`` packs a flush's frames into datagrams of at most 1400 bytes (default)
or sends one frame per datagram (``--no-pack``); a byte-stream parser (pymavlink's) reads
every frame either way, in order, with no sequence gap."""

from __future__ import annotations

import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import free_udp_port, start_sitl

#: Ethernet MTU 1500 less IPv4 (20 B, RFC 791) and UDP (8 B, RFC 768) headers.
UDP_PAYLOAD_AT_ETHERNET_MTU = 1500 - 20 - 8


def _datagrams(extra: list[str], count: int) -> list[bytes]:
    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    # 4 MB (rmem_max here): 200 datagrams of at most 1400 B fit even if this reader is
    # descheduled, so a gap in the sequence numbers is the sender's, never ours.
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(10.0)
    sitl = start_sitl(["--gcs", f"127.0.0.1:{port}", "--api", "none", "--gcs-local-port", "0",
                       "--bind", "127.0.0.1", *extra])  # fmt: skip
    try:
        return [sock.recv(65536) for _ in range(count)]
    finally:
        sitl.stop()
        sock.close()


def _frames_per_datagram(datagrams: list[bytes]) -> tuple[list[int], list[int]]:
    parser = mavlink2.MAVLink(None)
    per, seqs = [], []
    for data in datagrams:
        msgs = parser.parse_buffer(data) or []
        assert parser.buf_len() == 0, "a frame split across datagrams"
        assert all(m.get_type() != "BAD_DATA" for m in msgs)
        assert sum(len(m.get_msgbuf()) for m in msgs) == len(data)
        per.append(len(msgs))
        seqs += [m.get_seq() for m in msgs]
    return per, seqs


@pytest.mark.parametrize("speedup", ["1", "max"])
def test_packed_by_default_within_the_mtu_in_order(speedup: str) -> None:
    datagrams = _datagrams(["--speedup", speedup], 200)
    per, seqs = _frames_per_datagram(datagrams)
    assert max(len(d) for d in datagrams) <= 1400 <= UDP_PAYLOAD_AT_ETHERNET_MTU
    assert max(per) > 1 and sum(per) > len(per)
    # Sequence numbers count per link: consecutive (mod 256) across datagrams, none lost.
    assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:], strict=False)), seqs[:50]


def test_no_pack_sends_one_frame_per_datagram() -> None:
    per, seqs = _frames_per_datagram(_datagrams(["--no-pack"], 200))
    assert per == [1] * 200
    assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:], strict=False))


def test_signed_frames_packed_each_verify() -> None:
    """Signing is per frame (13-byte signature block after each CRC), so a packed
    datagram of signed frames verifies frame by frame with the shared key."""
    import time

    from quadlink.mavlink.codec import MavlinkCodec, count_frames
    from quadlink.mavlink.signing import SigningKey, SigningSession

    passphrase = "packed-and-signed"
    datagrams = _datagrams(["--signing-key", passphrase], 100)
    reader = MavlinkCodec(255, 190)
    reader.set_signing(SigningSession(SigningKey.from_passphrase(passphrase),
                                      now_unix_s=time.time(), link_id=9))  # fmt: skip
    got = sum(len(reader.decode(d)) for d in datagrams)
    frames = sum(count_frames(d) for d in datagrams)
    assert frames > len(datagrams)  # packed
    assert got == frames and reader.counters.dropped == 0, reader.counters
