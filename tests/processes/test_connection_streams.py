"""MavConnection's own receive paths over real loopback sockets: a TCP stream cut into
whole frames however it is split, garbage and signed frames left to pymavlink; frames
nobody reads left undecoded but still recorded; and the TCP server endpoint read
outside its event loop, in order (the lockstep runner's poll)."""

from __future__ import annotations

import asyncio
import select
import socket
import time
from pathlib import Path

from quadlink.io.connection import MavConnection
from quadlink.io.tcp import TcpServerSpec, open_tcp_server
from quadlink.mavlink.codec import MavlinkCodec, mavlink2
from quadlink.mavlink.endpoints import parse_endpoint
from quadlink.mavlink.framing import StreamFramer
from quadlink.mavlink.signing import SigningKey, SigningSession

M = mavlink2


def _telemetry(i: int) -> list[M.MAVLink_message]:
    return [M.MAVLink_attitude_message(i, 0.125, -0.25, 0.5, 0.0, 0.0, 0.0),
            M.MAVLink_local_position_ned_message(i, 1.0, 2.0, -3.0, 0.5, 0.25, 0.75),
            M.MAVLink_statustext_message(6, f"step {i}".encode())]  # fmt: skip


def _read(conn: MavConnection, n: int) -> list[M.MAVLink_message]:
    got = []
    while len(got) < n:
        msg = conn.recv(5.0)
        assert msg is not None, f"only {len(got)} of {n} messages"
        got.append(msg)
    return got


def test_a_tcp_stream_split_anywhere_reads_as_its_frames() -> None:
    server = socket.create_server(("127.0.0.1", 0))
    conn = MavConnection(parse_endpoint(f"tcp:127.0.0.1:{server.getsockname()[1]}"),
                         source_system=245, source_component=191)  # fmt: skip
    vehicle = MavlinkCodec(1, 1)
    try:
        peer, _ = server.accept()
        stream = b"".join(vehicle.encode(m) for i in range(20) for m in _telemetry(i))
        # Cut at every prime-ish stride: frames split across reads, headers split too.
        at, cuts = 0, [1, 2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37]
        k = 0
        while at < len(stream):
            step = cuts[k % len(cuts)]
            peer.sendall(stream[at : at + step])
            at += step
            k += 1
        got = _read(conn, 60)
        reference = MavlinkCodec(245, 191).decode(stream)  # pymavlink's parse of it whole
        assert [(m.get_type(), m.get_srcSystem()) for m in got] == \
            [(m.get_type(), m.get_srcSystem()) for m in reference]  # fmt: skip
        assert [m.time_boot_ms for m in got if m.get_type() == "ATTITUDE"] == list(range(20))
        assert [m.text for m in got if m.get_type() == "STATUSTEXT"][-1] == "step 19"
        # Garbage between frames: pymavlink's parser skips it; the frames after it arrive.
        peer.sendall(b"\x00\x13garbage!" + vehicle.encode(_telemetry(99)[0]))
        peer.sendall(vehicle.encode(_telemetry(100)[1]))
        after = _read(conn, 2)
        assert [m.get_type() for m in after] == ["ATTITUDE", "LOCAL_POSITION_NED"]
        assert (after[0].time_boot_ms, after[1].time_boot_ms) == (99, 100)
        # A stray marker announces a 261-byte frame: as with mavutil's parser, what it
        # swallows is lost (a bad CRC drops the whole length), and the frames after it
        # arrive, in order.
        tail = b"\xfe\xfd" + b"".join(vehicle.encode(_telemetry(200 + i)[0]) for i in range(40))
        peer.sendall(tail)
        parser = M.MAVLink(None)
        parser.robust_parsing = True
        expected = [m.time_boot_ms for m in parser.parse_buffer(tail) or []
                    if m.get_type() == "ATTITUDE"]  # fmt: skip
        assert 0 < len(expected) < 40
        late = [m.time_boot_ms for m in _read(conn, len(expected))]
        assert late == expected
        assert conn.recv(0.0) is None
        peer.close()
    finally:
        conn.close()
        server.close()


def test_signed_frames_over_tcp_take_pymavlinks_path() -> None:
    key = SigningKey.from_passphrase("streams")
    server = socket.create_server(("127.0.0.1", 0))
    conn = MavConnection(parse_endpoint(f"tcp:127.0.0.1:{server.getsockname()[1]}"),
                         source_system=245, source_component=191)  # fmt: skip
    conn.enable_signing(key)
    vehicle = MavlinkCodec(1, 1)
    vehicle.set_signing(SigningSession(key, now_unix_s=time.time()))
    try:
        peer, _ = server.accept()
        peer.sendall(b"".join(vehicle.encode(m) for m in _telemetry(5)))
        got = _read(conn, 3)
        assert [m.get_type() for m in got] == ["ATTITUDE", "LOCAL_POSITION_NED", "STATUSTEXT"]
        assert all(m.get_signed() for m in got)
        unsigned = MavlinkCodec(1, 1)
        peer.sendall(unsigned.encode(_telemetry(6)[0]))  # refused: not signed
        peer.sendall(vehicle.encode(_telemetry(7)[0]))
        (last,) = _read(conn, 1)
        assert last.time_boot_ms == 7
        peer.close()
    finally:
        conn.close()
        server.close()


def test_frames_nobody_reads_stay_undecoded_but_a_recording_keeps_them(tmp_path: Path) -> None:
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    conn = MavConnection(parse_endpoint(f"udpout:127.0.0.1:{peer.getsockname()[1]}"),
                         source_system=245, source_component=191)  # fmt: skip
    vehicle = MavlinkCodec(1, 1)
    try:
        conn.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        _, addr = peer.recvfrom(2048)
        conn.read_only(frozenset({M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_STATUSTEXT}))
        peer.sendto(b"".join(vehicle.encode(m) for m in _telemetry(1)), addr)
        got = _read(conn, 2)
        assert [m.get_type() for m in got] == ["ATTITUDE", "STATUSTEXT"]
        assert conn.recv(0.0) is None  # LOCAL_POSITION_NED was passed over
        tlog = tmp_path / "link.tlog"
        conn.record(tlog)
        peer.sendto(b"".join(vehicle.encode(m) for m in _telemetry(2)), addr)
        assert [m.get_type() for m in _read(conn, 3)] == ["ATTITUDE", "LOCAL_POSITION_NED",
                                                           "STATUSTEXT"]  # fmt: skip
        conn.close()
        recorded = MavlinkCodec(255, 190).decode(
            b"".join(_tlog_frames(tlog.read_bytes())))  # fmt: skip
        assert [m.get_type() for m in recorded] == ["ATTITUDE", "LOCAL_POSITION_NED",
                                                     "STATUSTEXT"]  # fmt: skip
    finally:
        conn.close()
        peer.close()


def _tlog_frames(data: bytes) -> list[bytes]:
    """A .tlog's frames: each after an 8-byte stamp, its length from its own header."""
    out, i = [], 0
    while i < len(data):
        i += 8
        length = data[i + 1] + 12 + (13 if data[i + 2] & 1 else 0)
        out.append(data[i : i + length])
        i += length
    return out


def test_a_wait_with_nothing_coming_ends_at_its_timeout() -> None:
    conn = MavConnection(parse_endpoint("udpout:127.0.0.1:9"), source_system=245,
                         source_component=191)  # fmt: skip
    try:
        assert conn.recv(0.0) is None
        start = time.monotonic()
        assert conn.recv(0.25) is None
        assert time.monotonic() - start >= 0.25
    finally:
        conn.close()


def test_the_tcp_server_reads_a_client_outside_its_loop_in_order() -> None:
    vehicle_side: list[bytes] = []

    async def scenario() -> None:
        endpoint = await open_tcp_server(
            TcpServerSpec("serial0", "127.0.0.1", 0),
            lambda name, frames, addr: vehicle_side.append(frames),
            framer=lambda: StreamFramer().feed)  # fmt: skip
        client = socket.create_connection(("127.0.0.1", endpoint.local_port))
        try:
            while not endpoint.destinations():
                await asyncio.sleep(0.01)  # the loop accepts the connection
            assert endpoint.receive_waiting() is False  # nothing sent yet
            codec = MavlinkCodec(245, 191)
            frames = [codec.encode(m) for m in _telemetry(3)]
            client.sendall(frames[0] + frames[1][:5])
            (conn,) = endpoint._clients.values()
            assert conn.sock is not None
            select.select([conn.sock], [], [], 5.0)  # readable, without running the loop
            assert endpoint.receive_waiting() is True
            assert vehicle_side == [frames[0]]  # the split frame is held back
            client.sendall(frames[1][5:] + frames[2])
            while b"".join(vehicle_side) != b"".join(frames):
                await asyncio.sleep(0.01)  # now the loop reads the rest
        finally:
            client.close()
            endpoint.close()

    asyncio.run(scenario())
