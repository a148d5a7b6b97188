"""``tcp:HOST:PORT`` client links (ArduPilot SITL's SERIAL0 on 5760) over real loopback
sockets: open_connection connects, finds an ArduCopter's heartbeat, and a command sent
through the client core arrives whole at the server and its ACK comes back."""

from __future__ import annotations

import socket

from quadlink.links import open_connection
from quadlink.mavlink.client import MavClient
from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.dialect import mavlink2 as M


def test_a_tcp_link_to_an_ardupilot_style_server() -> None:
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    vehicle = MavlinkCodec(1, 1)
    conn = open_connection(f"tcp:127.0.0.1:{port}")
    try:
        peer, _ = server.accept()
        peer.settimeout(10.0)
        peer.sendall(vehicle.encode(M.MAVLink_heartbeat_message(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
            M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 5, M.MAV_STATE_STANDBY, 3)))
        hb = conn.wait_vehicle(10.0)
        assert (conn.target_system, hb.autopilot, hb.custom_mode) == (1, 3, 5)
        client = MavClient(own_system=conn.mav.srcSystem)
        client.on_message(hb, 0.0)
        cmd = client.set_mode("GUIDED")
        for msg in client.poll(0.0):
            conn.send(msg)
        got: list = []
        while not got:
            got = [m for m in vehicle.decode(peer.recv(4096)) if m.get_type() == "COMMAND_LONG"]
        assert (got[0].command, got[0].param1, got[0].param2) == (M.MAV_CMD_DO_SET_MODE, 1.0, 4.0)
        peer.sendall(vehicle.encode(M.MAVLink_command_ack_message(
            M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_ACCEPTED, 0, 0, conn.mav.srcSystem, 0)))
        for _ in range(100):
            msg = conn.recv(0.1)
            if msg is not None:
                client.on_message(msg, 0.1)
            if cmd.done:
                break
        assert cmd.accepted
        stats = conn.stats()
        assert stats.received >= 2 and stats.sent >= 1
        peer.close()
    finally:
        conn.close()
        server.close()


def test_offboard_against_a_closed_tcp_port_is_one_line_and_exit_1() -> None:
    """Nothing listening on the port (ArduPilot SITL not started): one line on stderr,
    nothing on stdout (mavutil's per-try prints are swallowed), exit status 1."""
    import subprocess
    import sys

    probe = socket.create_server(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    done = subprocess.run(
        [sys.executable, "-m", "quadlink.cli", "offboard", "--url", f"tcp:127.0.0.1:{port}",
         "--timeout", "1"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 1, done
    assert done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot open tcp:127.0.0.1" in lines[0], done.stderr
