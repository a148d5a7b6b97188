"""The bridge over stream links (TCP, serial via a pty): frames split across reads are
reassembled, published decoded and raw, and JSON from ``<prefix>/in`` is written back."""

from __future__ import annotations

import json
import os
import select
import socket
import threading
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from dataclasses import dataclass

import pytest
import zenoh
from test_bridge_process import BridgeProcess, Samples, body, open_peer, start_bridge

from quadlink.mavlink.codec import mavlink2 as M

pytestmark = pytest.mark.timeout(60)


@dataclass
class Stream:
    """The vehicle's end of the link: write bytes, read what the bridge sent."""

    write: Callable[[bytes], None]
    read: Callable[[float], bytes]
    url: str


@pytest.fixture(params=["tcp", "serial"])
def stream(request: pytest.FixtureRequest) -> Iterator[tuple[Stream, BridgeProcess]]:
    """A bridge on a TCP connection to us, or on the slave side of a pty we hold."""
    with ExitStack() as stack:
        if request.param == "tcp":
            server = stack.enter_context(socket.create_server(("127.0.0.1", 0)))
            server.settimeout(10)
            port = server.getsockname()[1]
            accepted: list[socket.socket] = []
            t = threading.Thread(target=lambda: accepted.append(server.accept()[0]), daemon=True)
            t.start()  # mavutil connects while the bridge starts, before READY
            bridge = start_bridge(url=f"tcp:127.0.0.1:{port}")
            stack.callback(bridge.stop)
            t.join(10)
            assert accepted, "the bridge never connected"
            conn = stack.enter_context(accepted[0])

            def read(timeout_s: float) -> bytes:
                return conn.recv(4096) if select.select([conn], [], [], timeout_s)[0] else b""

            yield Stream(conn.sendall, read, f"tcp:127.0.0.1:{port}"), bridge
        else:
            master, slave = os.openpty()
            stack.callback(os.close, master)
            stack.callback(os.close, slave)
            path = os.ttyname(slave)
            bridge = start_bridge(url=f"{path},115200")
            stack.callback(bridge.stop)

            def read_pty(timeout_s: float) -> bytes:
                ready = select.select([master], [], [], timeout_s)[0]
                return os.read(master, 4096) if ready else b""

            def write_pty(data: bytes) -> None:
                os.write(master, data)

            yield Stream(write_pty, read_pty, path), bridge


def test_stream_link_reassembles_frames_and_carries_json_back(
    stream: tuple[Stream, BridgeProcess],
) -> None:
    link, bridge = stream
    peer = open_peer(bridge.endpoint)
    try:
        hb_key = Samples(peer, "mavlink/7/1/HEARTBEAT")
        raw = Samples(peer, "mavlink/raw/out")
        alive = Samples(peer, "mavlink/*/alive", liveliness=True)
        vehicle = M.MAVLink(None, srcSystem=7, srcComponent=1)
        hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 3, 3)
        att = M.MAVLink_attitude_message(5, 0.1, -0.2, 0.3, 0, 0, 0)
        frames: list[bytes] = []

        def send_split() -> None:
            data = hb.pack(vehicle) + att.pack(vehicle)
            frames[:] = [data[: len(data) - len(att.pack(vehicle))]]
            cut = 7  # inside the first frame's header, then across the frame boundary
            link.write(data[:cut])
            link.write(data[cut : cut + 20])
            link.write(data[cut + 20 :])

        parser = M.MAVLink(None)
        found: dict[str, zenoh.Sample] = {}

        def poll(name: str, samples: Samples, condition: Callable[[zenoh.Sample], bool]) -> None:
            if name not in found:
                try:
                    found[name] = samples.wait(condition, 0.05, name)
                except AssertionError:
                    pass

        def raw_attitude(s: zenoh.Sample) -> bool:
            kinds = [m.get_type() for m in parser.parse_buffer(s.payload.to_bytes()) or []]
            return kinds == ["ATTITUDE"]  # one raw sample per frame, reassembled

        for _ in range(100):  # a vehicle streams; the first frames may beat the subscriptions
            send_split()
            poll("hb", hb_key, lambda s: True)
            poll("raw", raw, raw_attitude)
            if len(found) == 2:
                break
        assert set(found) == {"hb", "raw"}, found
        doc = body(found["hb"])
        assert doc["header"]["system_id"] == 7
        assert doc["message"]["mavtype"] == {"type": "MAV_TYPE_QUADROTOR"}
        assert str(alive.wait(lambda s: True, 5, "token").key_expr) == "mavlink/7/alive"

        pub = peer.declare_publisher("mavlink/in")
        matched = threading.Event()
        listener = pub.declare_matching_listener(lambda st: st.matching and matched.set())
        assert matched.wait(10) or pub.matching_status.matching
        command = {"type": "COMMAND_LONG", "target_system": 7, "target_component": 1,
                   "command": 400, "param1": 1}  # fmt: skip
        pub.put(json.dumps({"header": {"system_id": 250, "component_id": 191}, "message": command}))
        back = M.MAVLink(None)
        msgs: list = []
        for _ in range(50):
            msgs += [
                m for m in back.parse_buffer(link.read(0.1)) or [] if m.get_type() != "BAD_DATA"
            ]
            if msgs:
                break
        (cmd,) = msgs
        assert cmd.get_type() == "COMMAND_LONG" and cmd.target_system == 7
        assert (cmd.get_srcSystem(), cmd.get_srcComponent(), cmd.param1) == (250, 191, 1.0)
        listener.undeclare()
    finally:
        peer.close()
    status, err = bridge.stop()
    assert status == 0 and "Traceback" not in err, err
