"""The vehicle's answers that change nothing it flies: parameters, the mission protocol
(routed to ``VehicleMissions``), MAVLink FTP (refused), TIMESYNC and PING.

Each handler takes a decoded message and the link it came on and emits its replies through
the vehicle's outbox; targets are checked with the vehicle's own ids.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from quadlink.mavlink.codec import MavlinkMessage
from sitl.autopilot.config import M
from sitl.autopilot.mission_control import VehicleMissions

if TYPE_CHECKING:
    from sitl.autopilot.vehicle import Vehicle

#: MAVLink FTP opcodes that open something (OpenFileRO, CreateFile, OpenFileWO,
#: ListDirectory-ish) get ERR_FileNotFound, the rest ERR_UnknownCommand (mavlink FTP spec).
FTP_OPEN_OPCODES = (4, 6, 7, 13)
FTP_ERR_FILE_NOT_FOUND = 10
FTP_ERR_UNKNOWN_COMMAND = 7
FTP_OP_NAK = 129


class Services:
    """PARAM_*, MISSION_*, FILE_TRANSFER_PROTOCOL, TIMESYNC, PING."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.v = vehicle

    def handlers(self) -> dict[str, Callable[[MavlinkMessage, str], None]]:
        """Message type -> handler, merged into the vehicle's dispatch table."""
        return {
            "PARAM_REQUEST_LIST": self.on_param_request_list,
            "PARAM_REQUEST_READ": self.on_param_request_read,
            "PARAM_SET": self.on_param_set,
            **{kind: self.on_mission for kind in VehicleMissions.HANDLED},
            "FILE_TRANSFER_PROTOCOL": self.on_ftp,
            "TIMESYNC": self.on_timesync,
            "PING": self.on_ping,
        }

    # --- parameters ---

    def on_param_request_list(self, msg: MavlinkMessage, link: str) -> None:
        v = self.v
        if v.targets_us(msg.target_system, msg.target_component):
            for m in v.params.handle_request_list():
                v.emit(m, link)

    def on_param_request_read(self, msg: MavlinkMessage, link: str) -> None:
        v = self.v
        if v.targets_us(msg.target_system, msg.target_component):
            for m in v.params.handle_request_read(msg):
                v.emit(m, link)

    def on_param_set(self, msg: MavlinkMessage, link: str) -> None:
        v = self.v
        if v.targets_us(msg.target_system, msg.target_component):
            for m in v.params.handle_set(msg):
                # PARAM_VALUE goes to every link (devguide: the drone broadcasts it).
                v.emit(m, None if m.get_type() == "PARAM_VALUE" else link)

    # --- missions: the protocol is the mission server's (sitl.autopilot.missions) ---

    def on_mission(self, msg: MavlinkMessage, link: str) -> None:
        v = self.v
        if msg.get_type() == "MISSION_SET_CURRENT":
            if not v.targets_us(msg.target_system, msg.target_component):
                return
            result, out = v.missions.set_current(float(msg.seq), 0.0, v.now_s, v.position_ned())
            if result != M.MAV_RESULT_ACCEPTED:
                v.statustext(M.MAV_SEVERITY_WARNING, f"WPM: set current {msg.seq} refused")
        else:
            out = v.missions.receive(msg, link, v.now_s)
        for message, to in out:
            v.emit(message, to)

    # --- FTP, time, ping ---

    def on_ftp(self, msg: MavlinkMessage, link: str) -> None:
        """MAVLink FTP: NAK everything, so MAVProxy falls back to PARAM_REQUEST_LIST at once
        (contract §3). Payload: seq u16, session, opcode, size, req_opcode, burst, pad, offset
        u32, data."""
        v = self.v
        if not v.targets_us(msg.target_system, msg.target_component):
            return
        payload = bytes(msg.payload)
        if len(payload) < 12:
            return
        seq = int.from_bytes(payload[0:2], "little")
        session, opcode = payload[2], payload[3]
        error = FTP_ERR_FILE_NOT_FOUND if opcode in FTP_OPEN_OPCODES else FTP_ERR_UNKNOWN_COMMAND
        reply = bytearray(251)
        reply[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        reply[2] = session
        reply[3] = FTP_OP_NAK
        reply[4] = 1  # size: one error byte
        reply[5] = opcode
        reply[12] = error
        v.emit(M.MAVLink_file_transfer_protocol_message(
            0, msg.get_srcSystem(), msg.get_srcComponent(), list(reply)), link)  # fmt: skip

    def on_timesync(self, msg: MavlinkMessage, link: str) -> None:
        if msg.tc1 == 0:  # a request: answer with our (simulated) time, echo theirs
            self.v.emit(M.MAVLink_timesync_message(int(self.v.now_s * 1e9), msg.ts1), link)

    def on_ping(self, msg: MavlinkMessage, link: str) -> None:
        if msg.target_system == 0:
            self.v.emit(M.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                               msg.get_srcComponent()), link)  # fmt: skip
