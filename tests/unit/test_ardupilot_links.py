"""ArduPilot SITL's link layout and the stream framing under it.

Ports: ArduPilot SITL listens on TCP 5760 (SERIAL0), 5762 (SERIAL1), 5763 (SERIAL2), plus
10 per instance (ardupilot.org "SITL serial mapping", sim_vehicle.py ``-I``), and sends
to the GCS on UDP 14550. Frames: lengths from the MAVLink serialisation spec (v1: 8
bytes around the payload, v2: 12, +13 signed).
"""

from __future__ import annotations

import pytest

from quadlink.cliutil import UsageError
from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.codec import mavlink2 as M
from quadlink.mavlink.framing import StreamFramer
from sitl.cli import parse_args


def _ports(*argv: str) -> dict[str, int]:
    _, specs, *_ = parse_args(list(argv))
    out = {}
    for spec in specs:
        remote = getattr(spec, "remote", None)
        out[spec.name] = remote[1] if remote else spec.bind_port
    return out


def test_ardupilot_links_are_arducopter_sitls() -> None:
    assert _ports("--autopilot", "ardupilot") == {
        "serial0": 5760, "serial1": 5762, "serial2": 5763, "gcs": 14550}  # fmt: skip
    two = _ports("--autopilot", "ardupilot", "--instance", "2", "--gcs", "none")
    assert two == {"serial0": 5780, "serial1": 5782, "serial2": 5783}
    assert "serial0" not in _ports()  # PX4 stays on UDP only
    with pytest.raises(UsageError):
        parse_args(["--tcp-port", "5760"])  # the TCP ports are ArduPilot's


def test_ardupilot_vehicle_config_and_home() -> None:
    vehicle, *_ = parse_args(["--autopilot", "ardupilot"])
    assert vehicle.autopilot == "ardupilot"
    # ArduPilot SITL's default home, CMAC (Tools/autotest/locations.txt)
    assert (vehicle.home_lat_deg, vehicle.home_lon_deg) == (-35.363261, 149.165230)
    assert parse_args([])[0].autopilot == "px4"
    with pytest.raises(UsageError):
        parse_args(["--autopilot", "inav"])


def test_stream_framer_hands_on_whole_frames_only() -> None:
    sender, receiver = MavlinkCodec(1, 1), MavlinkCodec(255, 190)
    frames = b"".join(sender.encode(M.MAVLink_heartbeat_message(2, 3, 0, i, 0, 3))
                      for i in range(3))  # fmt: skip
    framer = StreamFramer()
    got = []
    for i in range(0, len(frames), 7):  # the stream cut every 7 bytes
        chunk = framer.feed(frames[i : i + 7])
        if chunk:
            got += receiver.decode(chunk)
    assert [m.custom_mode for m in got] == [0, 1, 2]
    assert framer.pending == 0 and receiver.counters.truncated == 0
    assert framer.feed(b"\x00\x01") == b"\x00\x01"  # garbage is passed on, for counting
