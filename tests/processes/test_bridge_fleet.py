"""Two fleets in two ``quadlink sitl --count 3`` processes (system ids 1-3 and 11-13),
each behind its own ``quadlink bridge``, seen by one GCS link through Zenoh.

Real Zenoh sessions on loopback, multicast scouting off. The GCS link connects to both
bridges; a plain Zenoh peer reads the per-vehicle keys and liveliness tokens. A command
to vehicle 12 reaches vehicle 12 only (its bridge routes by target system; the other
bridge does not know 12 and hands it to its own vehicles, which ignore it).
"""

from __future__ import annotations

import json
import re
import time

import pytest
import zenoh
from sitl_harness import start_sitl
from test_bridge_process import Samples, start_bridge

from quadlink.links import open_connection
from quadlink.mavlink.codec import mavlink2 as M

pytestmark = pytest.mark.timeout(180)

FLEETS = ((1, 2, 3), (11, 12, 13))
ALL = {s for fleet in FLEETS for s in fleet}


def _peer(*endpoints: str) -> zenoh.Session:
    """A plain Zenoh peer connected to every bridge: loopback, no scouting, no port."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps(list(endpoints)))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def _fleet_for(bridge, sysid_base: int):  # noqa: ANN001, ANN202
    return start_sitl(["--count", "3", "--sysid-base", str(sysid_base),
                       "--gcs", f"127.0.0.1:{bridge.udp_port}", "--gcs-local-port", "0",
                       "--api", "none", "--bind", "127.0.0.1", "--param", "QL_SR_ATTQ=0",
                       "--param", "QL_SR_IMU=0"], timeout_s=120)  # fmt: skip


def test_two_fleets_through_two_bridges_seen_by_one_gcs() -> None:
    bridges = [start_bridge(), start_bridge()]
    fleets = []
    peer = link = None
    try:
        fleets = [_fleet_for(b, fleet[0]) for b, fleet in zip(bridges, FLEETS, strict=True)]
        peer = _peer(*(b.endpoint for b in bridges))
        tokens: set[int] = set()

        def token(sample) -> bool:  # noqa: ANN001
            tokens.add(int(str(sample.key_expr).split("/")[1]))
            return tokens >= ALL

        Samples(peer, "mavlink/*/alive", liveliness=True).wait(token, 30, "six tokens")
        assert tokens == ALL, tokens
        hb12 = Samples(peer, "mavlink/12/1/HEARTBEAT")

        endpoints = "&".join(f"connect={b.endpoint}" for b in bridges)
        link = open_connection(f"zenoh:mavlink?{endpoints}")
        heard: dict[int, object] = {}
        deadline = time.monotonic() + 30
        while set(heard) != ALL:
            assert time.monotonic() < deadline, f"the GCS heard only {sorted(heard)}"
            msg = link.recv(0.2)
            if msg is not None and msg.get_type() == "HEARTBEAT":
                heard[msg.get_srcSystem()] = msg
        assert not any(h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED for h in heard.values())  # type: ignore[attr-defined]

        link.mav.command_long_send(12, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        acks: list[tuple[int, int]] = []
        armed: dict[int, bool] = {}
        sim_ms: dict[int, int] = {}
        ack_ms = None
        deadline = time.monotonic() + 60
        # Until every vehicle's clock is 1.5 s past vehicle 12's ACK: each sent a heartbeat.
        while ack_ms is None or len(sim_ms) < len(ALL) or min(sim_ms.values()) < ack_ms + 1500:
            assert time.monotonic() < deadline, (acks, sim_ms)
            msg = link.recv(0.2)
            if msg is None:
                continue
            sysid, kind = msg.get_srcSystem(), msg.get_type()
            if kind == "COMMAND_ACK":
                acks.append((sysid, msg.result))
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                armed[sysid] = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            elif kind == "ATTITUDE" and acks:
                # Vehicle 12's clock at its first ATTITUDE after the ACK (PX4 NORMAL streams
                # it at 15 Hz on the GCS link), then every vehicle's from there on.
                if ack_ms is None and sysid == 12:
                    ack_ms = msg.time_boot_ms
                if ack_ms is not None:
                    sim_ms[sysid] = msg.time_boot_ms
        assert acks == [(12, M.MAV_RESULT_ACCEPTED)]
        assert {s for s, on in armed.items() if on} == {12}
        assert set(armed) == ALL
        bits = lambda s: json.loads(s.payload.to_bytes())["message"]["base_mode"]["bits"]  # noqa: E731
        hb12.wait(lambda s: bits(s) & M.MAV_MODE_FLAG_SAFETY_ARMED, 10, "12 armed on its key")
        # The bridge that knows 12 sent the command to 12's address only; the other knew
        # no 12 and gave it to each of its vehicles (which ignored it).
        link.close()
        link = None
        routed = [re.search(r"(\d+) routed to their target only", b.stop()[1]) for b in bridges]
        assert routed[0] is not None and routed[1] is not None
        assert int(routed[1].group(1)) >= 1
        assert int(routed[0].group(1)) == 0
    finally:
        if link is not None:
            link.close()
        if peer is not None:
            peer.close()
        for fleet in fleets:
            fleet.kill()
        for bridge in bridges:
            bridge.stop()
