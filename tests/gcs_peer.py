"""Scripted vehicles on a real loopback UDP socket, for the GCS's fleet, map and mission tests.

Several system ids share one socket, as a multi-vehicle simulator's vehicles reach one
GCS port; each sends a heartbeat (1 Hz), HOME_POSITION, GLOBAL_POSITION_INT and ATTITUDE,
answers every COMMAND_LONG with an ACCEPTED COMMAND_ACK and records it. A vehicle may also
keep a mission and answer the mission protocol as common.xml and
shared/reference/missions.md §2-4 describe it (MISSION_COUNT → MISSION_REQUEST_INT per
item → MISSION_ACK; REQUEST_LIST → COUNT → ITEM_INT; CLEAR_ALL → ACK; MISSION_START →
COMMAND_ACK, then MISSION_CURRENT/ITEM_REACHED as the test advances it). It keeps raw
MAVLink fields: nothing here comes from the GCS's own code or quadlink.mission.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from pymavlink import mavutil

from quadlink.mavlink.dialect import mavlink2

M = mavlink2
R_EARTH_M = 6378137.0  # WGS-84 semi-major axis
HOME = (47.3977420, 8.5455940, 488.0)
#: How often the peer's loop sends telemetry and reads: pacing of a fake vehicle only;
#: no test waits on it (they wait on what the GCS shows).
PERIOD_S = 0.05


def offset(north_m: float, east_m: float) -> tuple[float, float]:
    lat0 = HOME[0]
    east_deg = math.degrees(east_m / (R_EARTH_M * math.cos(math.radians(lat0))))
    return lat0 + math.degrees(north_m / R_EARTH_M), HOME[1] + east_deg


@dataclass
class FakeVehicle:
    system_id: int
    north_m: float = 0.0
    east_m: float = 0.0
    yaw_rad: float = 0.0
    custom_mode: int = 0x00030000  # PX4 POSCTL
    mission: list[Any] = field(default_factory=list)
    """The stored MISSION_ITEM_INT messages, in seq order."""
    expected_count: int | None = None
    current_seq: int = 0
    reached: list[int] = field(default_factory=list)
    state: int = M.MISSION_STATE_NO_MISSION
    codec: Any = None


class VehiclesPeer:
    def __init__(self, gcs_port: int, vehicles: list[FakeVehicle]) -> None:
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs_port}", dialect="common",
                                               source_system=250)  # fmt: skip
        self.vehicles = {v.system_id: v for v in vehicles}
        for v in vehicles:
            v.codec = M.MAVLink(None, srcSystem=v.system_id, srcComponent=1)
        self.received: list[Any] = []
        """Every message the GCS sent us, in order."""
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="vehicles-peer", daemon=True)
        self._next_hb = 0.0

    def __enter__(self) -> VehiclesPeer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5)
        self.conn.close()

    def commands(self, command: int | None = None) -> list[Any]:
        with self.lock:
            return [m for m in self.received if m.get_type() == "COMMAND_LONG"
                    and (command is None or m.command == command)]  # fmt: skip

    def advance(self, system_id: int) -> None:
        """The vehicle reaches its current item and moves to the next."""
        with self.lock:
            v = self.vehicles[system_id]
            v.reached.append(v.current_seq)
            self._send(v, v.codec.mission_item_reached_encode(v.current_seq))
            v.current_seq += 1

    # -- the loop --

    def _send(self, v: FakeVehicle, msg: Any) -> None:
        self.conn.write(msg.pack(v.codec))
        v.codec.seq = (v.codec.seq + 1) % 256

    def _run(self) -> None:
        boot = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            with self.lock:
                if now >= self._next_hb:
                    self._next_hb = now + 1.0
                    for v in self.vehicles.values():
                        self._send(v, v.codec.heartbeat_encode(
                            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                            M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, v.custom_mode,
                            M.MAV_STATE_STANDBY))  # fmt: skip
                        lat, lon = HOME[0] * 1e7, HOME[1] * 1e7
                        self._send(v, v.codec.home_position_encode(
                            round(lat), round(lon), round(HOME[2] * 1000), 0, 0, 0,
                            [1, 0, 0, 0], 0, 0, 0))  # fmt: skip
                ms = int((now - boot) * 1000)
                for v in self.vehicles.values():
                    lat, lon = offset(v.north_m, v.east_m)
                    self._send(v, v.codec.global_position_int_encode(
                        ms, round(lat * 1e7), round(lon * 1e7), 498_000, 10_000, 0, 0, 0,
                        0xFFFF))  # fmt: skip
                    self._send(v, v.codec.attitude_encode(ms, 0.0, 0.0, v.yaw_rad, 0, 0, 0))
                    total = len(v.mission) if v.mission else 0
                    self._send(v, v.codec.mission_current_encode(
                        v.current_seq, total, v.state))  # fmt: skip
            while (msg := self.conn.recv_match(blocking=False)) is not None:
                with self.lock:
                    self.received.append(msg)
                    self._answer(msg)
            self._stop.wait(PERIOD_S)

    def _answer(self, msg: Any) -> None:
        target = getattr(msg, "target_system", None)
        v = self.vehicles.get(target) if target is not None else None
        if v is None:
            return
        kind = msg.get_type()
        c = v.codec
        gcs = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "COMMAND_LONG":
            self._send(v, c.command_ack_encode(msg.command, M.MAV_RESULT_ACCEPTED))
            if msg.command == M.MAV_CMD_MISSION_START and v.mission:
                v.state, v.current_seq, v.reached = M.MISSION_STATE_ACTIVE, 0, []
        elif kind == "MISSION_COUNT":
            v.mission, v.expected_count = [], msg.count
            v.state = M.MISSION_STATE_NO_MISSION
            if msg.count == 0:
                self._send(v, c.mission_ack_encode(*gcs, M.MAV_MISSION_ACCEPTED))
            else:
                self._send(v, c.mission_request_int_encode(*gcs, 0))
        elif kind == "MISSION_ITEM_INT" and v.expected_count is not None:
            if msg.seq == len(v.mission):
                v.mission.append(msg)
            if len(v.mission) < v.expected_count:
                self._send(v, c.mission_request_int_encode(*gcs, len(v.mission)))
            else:
                v.expected_count = None
                v.state, v.current_seq = M.MISSION_STATE_NOT_STARTED, 0
                self._send(v, c.mission_ack_encode(*gcs, M.MAV_MISSION_ACCEPTED))
        elif kind == "MISSION_REQUEST_LIST":
            self._send(v, c.mission_count_encode(*gcs, len(v.mission)))
        elif kind == "MISSION_REQUEST_INT" and msg.seq < len(v.mission):
            m = v.mission[msg.seq]
            self._send(v, c.mission_item_int_encode(
                *gcs, m.seq, m.frame, m.command, m.current, m.autocontinue, m.param1,
                m.param2, m.param3, m.param4, m.x, m.y, m.z))  # fmt: skip
        elif kind == "MISSION_CLEAR_ALL":
            v.mission, v.state, v.current_seq, v.reached = [], M.MISSION_STATE_NO_MISSION, 0, []
            self._send(v, c.mission_ack_encode(*gcs, M.MAV_MISSION_ACCEPTED))
