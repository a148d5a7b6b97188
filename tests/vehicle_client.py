"""A GCS wired to an in-process ``Vehicle`` through two real codecs, no sockets."""

from __future__ import annotations

from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.client import Command
from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.codec import mavlink2 as M
from quadlink.mavlink.flavours import Flavour
from sitl.autopilot.vehicle import Vehicle


class Client:
    """A GCS (255/190) wired to a vehicle through two codecs, no sockets."""

    def __init__(self, vehicle: Vehicle, sysid: int = 255, compid: int = 190) -> None:
        self.vehicle = vehicle
        self.codec = MavlinkCodec(sysid, compid)
        self.vehicle_side = MavlinkCodec(vehicle.config.system_id, vehicle.config.component_id)
        self.inbox: list = []

    def send(self, msg) -> None:  # noqa: ANN001
        for m in self.vehicle_side.decode(self.codec.encode(msg)):
            self.vehicle.receive(m, "gcs")
        self.collect()

    def collect(self) -> list:
        got = []
        for out in self.vehicle.drain():
            got += self.codec.decode(self.vehicle_side.encode(out.message))
        self.inbox += got
        return got

    def advance(self, seconds: float) -> None:
        self.vehicle.advance_to(self.vehicle.now_s + seconds)
        self.collect()

    def take(self, kind: str) -> list:
        hits = [m for m in self.inbox if m.get_type() == kind]
        self.inbox = [m for m in self.inbox if m.get_type() != kind]
        return hits

    def command(self, cmd: int, *params: float, target: int = 1) -> int:
        """One COMMAND_LONG as the client core frames it (PX4's NaN for unused params);
        exactly one ACK, addressed to us, must come back at once."""
        framed = Command(target, 1, cmd, Flavour.PX4.command_params(*params), "")
        self.send(framed.message())
        acks = [m for m in self.take("COMMAND_ACK") if m.command == cmd]
        assert len(acks) == 1, acks
        assert (acks[0].target_system, acks[0].target_component) == (255, 190)
        return acks[0].result

    def set_mode(self, mode: modes.Px4Mode) -> int:
        return self.command(M.MAV_CMD_DO_SET_MODE, 129, mode.main, mode.sub)

    def texts(self) -> list[str]:
        return [m.text for m in self.take("STATUSTEXT")]
