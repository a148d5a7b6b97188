"""MavConnection's own framing and decoding over a real loopback socket: the bytes on the
wire are pymavlink's, the messages read are pymavlink's, and a send callback (a tlog)
still sees every message."""

from __future__ import annotations

import socket

from quadlink.io.connection import MavConnection
from quadlink.mavlink.codec import MavlinkCodec, mavlink2
from quadlink.mavlink.endpoints import parse_endpoint

M = mavlink2


def test_frames_sent_and_messages_read_are_pymavlinks() -> None:
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    peer.settimeout(5.0)
    conn = MavConnection(parse_endpoint(f"udpout:127.0.0.1:{peer.getsockname()[1]}"),
                         source_system=245, source_component=190)  # fmt: skip
    seen: list[str] = []
    conn.mav.set_send_callback(lambda msg: seen.append(msg.get_type()))
    reference = M.MAVLink(None, srcSystem=245, srcComponent=190)
    try:
        for i in range(300):
            q = [1.0, 0.001 * i, -0.002 * i, 0.5]
            conn.mav.set_attitude_target_send(i, 1, 1, 7, q, 0.0, 0.0, 0.0, 0.3 + 0.001 * i)
            data, addr = peer.recvfrom(2048)
            reference.seq = i % 256
            expected = M.MAVLink_set_attitude_target_message(i, 1, 1, 7, q, 0.0, 0.0, 0.0,
                                                             0.3 + 0.001 * i).pack(reference)
            assert data == bytes(expected)
        assert seen == ["SET_ATTITUDE_TARGET"] * 300
        assert conn.mav.seq == 300 % 256 and conn.mav.total_packets_sent == 300
        # Back: a packed datagram of telemetry, read message by message.
        vehicle = MavlinkCodec(1, 1)
        sent = [M.MAVLink_attitude_message(7, 0.125, -0.25, 0.5, 0.0, 0.0, 0.0),
                M.MAVLink_local_position_ned_message(7, 1.0, 2.0, -3.0, 0.5, 0.25, 0.75),
                M.MAVLink_statustext_message(6, b"hello")]  # fmt: skip
        peer.sendto(b"".join(vehicle.encode(m) for m in sent), addr)
        got = [conn.recv(5.0) for _ in sent]
        assert [m.get_type() for m in got] == ["ATTITUDE", "LOCAL_POSITION_NED", "STATUSTEXT"]
        assert (got[0].roll, got[1].z, got[1].vz, got[2].text) == (0.125, -3.0, 0.75, "hello")
        assert all(m.get_srcSystem() == 1 for m in got)
    finally:
        conn.close()
        peer.close()
