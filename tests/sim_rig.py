"""An in-process flight rig on simulated time: a real ``Vehicle``, a client link through
two seeded ``FaultyChannel``s, and one clock for everyone.

The offboard program (or any client written against the ``Link`` protocol of
quadlink/io/link.py) runs unchanged on a ``SimLink``, a ``LinkBase`` like the real links:
every frame is real MAVLink 2 bytes through pymavlink on both sides, every datagram
goes through the same pure fault model ``quadlink lossy`` uses, and time is the
vehicle's simulated clock. A ``recv`` that waits advances the vehicle instead
of the wall clock, so loss rules, failsafes and hover bands are judged the same way on an
idle laptop and on a CI machine with a core busy. The vehicle runs free at 1x simulated
time with the program as a computer of zero latency: what is tested is the protocol and
the control loop, not the host's scheduler.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from quadlink.io.faults import FaultyChannel, LinkFaults
from quadlink.io.link import LinkBase
from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.dialect import mavlink2
from sitl.autopilot.config import VehicleConfig
from sitl.autopilot.vehicle import Vehicle

#: Parameters every rig vehicle starts with (as the process tests pass --param): no
#: auto-disarm before the program arms it.
DEFAULT_PARAMS = {"COM_DISARM_PRFLT": 0.0}


class _Sink:
    """What pymavlink's encoder writes to: the uplink channel, at the rig's time."""

    def __init__(self, link: SimLink) -> None:
        self._link = link

    def write(self, data: bytes | bytearray) -> None:
        self._link.transmit(bytes(data))


@dataclass
class Observer:
    """Everything the vehicle sent on another link (e.g. the GCS's), decoded, in order."""

    messages: list[Any] = field(default_factory=list)

    def modes(self) -> list[tuple[float, int]]:
        """(vehicle time s, custom_mode) of each autopilot heartbeat."""
        return [(t, m.custom_mode) for t, m in self.messages if m.get_type() == "HEARTBEAT"]

    def statustexts(self) -> list[str]:
        return [m.text for _, m in self.messages if m.get_type() == "STATUSTEXT"]


class SimLink(LinkBase):
    """A client's MAVLink link to an in-process vehicle, on the vehicle's simulated clock.

    A ``LinkBase`` (counts, stats, recording, ``wait_vehicle``) whose transport is the
    rig's two fault channels: ``_recv`` advances the vehicle instead of waiting.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        *,
        up: LinkFaults | None = None,
        down: LinkFaults | None = None,
        seed: int = 1,
        link_name: str = "api",
        source_system: int = 245,
        source_component: int = 191,
    ) -> None:
        self.vehicle = vehicle
        self.link_name = link_name
        self.up = FaultyChannel(up or LinkFaults(), seed=f"{seed}-up")
        self.down = FaultyChannel(down or LinkFaults(), seed=f"{seed}-down")
        self.vehicle_codec = MavlinkCodec(vehicle.config.system_id, vehicle.config.component_id)
        self.other_links: dict[str, MavlinkCodec] = {}
        self.observers: dict[str, Observer] = {}
        super().__init__(f"sim:{link_name}", mavlink2.MAVLink(
            _Sink(self), srcSystem=source_system, srcComponent=source_component))  # fmt: skip
        self._pending: deque[Any] = deque()
        self.at_time: list[tuple[float, Callable[[], None]]] = []
        """(vehicle time, action): run once when the clock passes the time (a pilot's
        command, a GCS heartbeat, an outage switched on)."""

    # --- the clock ---

    def now(self) -> float:
        """The one clock of the rig: the vehicle's simulated time, s."""
        return self.vehicle.now_s

    def observe(self, link: str) -> Observer:
        """Decode what the vehicle sends on ``link`` (messages for every link included)."""
        self.other_links[link] = MavlinkCodec(255, 190)
        self.observers[link] = observer = Observer()
        return observer

    def schedule(self, t_s: float, action: Callable[[], None]) -> None:
        self.at_time.append((t_s, action))
        self.at_time.sort(key=lambda item: item[0])

    # --- the client side ---

    def transmit(self, data: bytes) -> None:
        self.up.push(data, self.now())

    def _recv(self, timeout_s: float) -> Any:
        """The next message from the vehicle, or None once ``timeout_s`` of simulated time
        passed without one (the vehicle flies on meanwhile)."""
        deadline = self.now() + max(timeout_s, 0.0)
        while True:
            self._exchange()
            if self._pending:
                return self._pending.popleft()
            if self.now() >= deadline:
                return None
            self._advance(deadline)

    def wait_vehicle(self, timeout_s: float, *, system_id: int | None = None,
                     clock: Callable[[], float] | None = None) -> Any:  # fmt: skip
        """``LinkBase.wait_vehicle`` on the rig's clock."""
        return super().wait_vehicle(timeout_s, system_id=system_id, clock=self.now)

    def _close(self) -> None:
        pass

    # --- the vehicle side ---

    def inject(self, message: Any, link: str = "gcs") -> None:
        """A message from another peer (e.g. a GCS's heartbeat), straight to the vehicle."""
        codec = MavlinkCodec(255, 190)
        for m in self.vehicle_codec.decode(codec.encode(message)):
            self.vehicle.receive(m, link)

    def _exchange(self) -> None:
        """Deliver what is due both ways at the current time."""
        vehicle, now = self.vehicle, self.now()
        while self.at_time and self.at_time[0][0] <= now:
            _, action = self.at_time.pop(0)
            action()
        for data in self.up.pop_due(now):
            for message in self.vehicle_codec.decode(data):
                vehicle.receive(message, self.link_name)
        for out in vehicle.drain():
            if out.link is None or out.link == self.link_name:
                self.down.push(self.vehicle_codec.encode(out.message), now)
            for name, observer in self.observers.items():
                if out.link is None or out.link == name:
                    observer.messages.append((now, out.message))
        mav = self.mav
        for data in self.down.pop_due(now):
            whole = self._whole_frames(data)  # as a UDP link decodes (LinkBase)
            for message in whole if whole is not None else (mav.parse_buffer(data) or []):
                if isinstance(message, tuple) or message.get_type() != "BAD_DATA":
                    self._pending.append(message)  # a light tuple is never BAD_DATA

    def _advance(self, deadline: float) -> None:
        """Run the vehicle to its next event: a telemetry deadline, a datagram due, a
        scheduled action, or ``deadline`` (at least one physics step)."""
        vehicle = self.vehicle
        events = [deadline, vehicle.next_deadline_s()]
        for channel in (self.up, self.down):
            due = channel.next_due_s
            if due is not None:
                events.append(due)
        if self.at_time:
            events.append(self.at_time[0][0])
        target = max(min(events), vehicle.now_s + vehicle.dt_s)
        vehicle.advance_to(target)


def make_vehicle(params: dict[str, float] | None = None,
                 config: VehicleConfig | None = None) -> Vehicle:  # fmt: skip
    """A vehicle at rest at home with ``DEFAULT_PARAMS`` and ``params`` set."""
    vehicle = Vehicle(config or VehicleConfig())
    for name, value in {**DEFAULT_PARAMS, **(params or {})}.items():
        vehicle.params.set(name, value)
    return vehicle


def heartbeat_gcs() -> Any:
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


def lines_starting(lines: Iterable[str], prefix: str) -> list[str]:
    return [line for line in lines if line.startswith(prefix)]
