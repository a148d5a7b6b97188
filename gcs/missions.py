"""Mission transfers of the GCS: quadlink.mission's sans-I/O machines, one per vehicle.

The UI builds a ``MissionRequest`` (upload, download, clear, start) and submits it like
any other request; the reader thread, which owns the link, hands it here and sends what
``poll`` and ``on_message`` return. Nothing here does I/O or reads a clock. Only the
public API of ``quadlink.mission`` is used (items, transfer machines, progress).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gcs.model import Fleet, VehicleModel
from quadlink.mavlink.codec import mavlink2
from quadlink.mavlink.flavours import Flavour
from quadlink.mission.items import MissionItem, MissionPlan
from quadlink.mission.transfer import Clear, Download, Upload, start_mission

#: Which side the vehicle's mission ends up as when a transfer succeeds.
UPLOAD, DOWNLOAD, CLEAR, START = "upload", "download", "clear", "start"


@dataclass(frozen=True, slots=True)
class MissionRequest:
    system_id: int
    kind: str
    """UPLOAD, DOWNLOAD, CLEAR or START."""
    machine: Any
    """A quadlink.mission.transfer machine (``poll``/``on_message``/``done``/``result``)."""
    items: tuple[MissionItem, ...] = ()
    """For an upload: what the vehicle holds once it ACKs."""

    @property
    def label(self) -> str:
        return f"mission {self.kind}"


def home_at_seq0(vehicle: VehicleModel) -> bool:
    """ArduPilot keeps home as mission item 0 (shared/reference/missions.md); PX4 does not."""
    return vehicle.flavour is Flavour.ARDUPILOT


def upload(vehicle: VehicleModel, plan: MissionPlan, own_ids: tuple[int, int]) -> MissionRequest:
    items = plan.for_vehicle(home_at_seq0=home_at_seq0(vehicle))
    machine = Upload(items, vehicle.system_id, mavlink2.MAV_COMP_ID_AUTOPILOT1, own_ids=own_ids)
    return MissionRequest(vehicle.system_id, UPLOAD, machine, items)


def download(vehicle: VehicleModel, own_ids: tuple[int, int]) -> MissionRequest:
    machine = Download(vehicle.system_id, mavlink2.MAV_COMP_ID_AUTOPILOT1, own_ids=own_ids)
    return MissionRequest(vehicle.system_id, DOWNLOAD, machine)


def clear(vehicle: VehicleModel, own_ids: tuple[int, int]) -> MissionRequest:
    machine = Clear(vehicle.system_id, mavlink2.MAV_COMP_ID_AUTOPILOT1, own_ids=own_ids)
    return MissionRequest(vehicle.system_id, CLEAR, machine)


def start(vehicle: VehicleModel, own_ids: tuple[int, int]) -> MissionRequest:
    machine = start_mission(vehicle.system_id, mavlink2.MAV_COMP_ID_AUTOPILOT1, own_ids=own_ids)
    return MissionRequest(vehicle.system_id, START, machine)


class MissionTransfers:
    """The running transfer of each vehicle; its outcome lands in ``vehicle.nav``.

    Call under the model lock: the UI reads ``vehicle.nav.transfer`` (progress, result)."""

    def __init__(self, fleet: Fleet) -> None:
        self.fleet = fleet
        self._running: dict[int, MissionRequest] = {}

    @property
    def busy(self) -> bool:
        """A transfer is running (the reader skips the lock otherwise: it polls per message)."""
        return bool(self._running)

    def wants(self, msg: Any) -> bool:
        return msg.get_srcSystem() in self._running

    def start(self, request: MissionRequest) -> None:
        """A new request replaces the vehicle's running one (the user asked again)."""
        vehicle = self.fleet.by_sysid.get(request.system_id)
        if vehicle is None:
            return
        self._running[request.system_id] = request
        vehicle.nav.transfer = request

    def poll(self, now_s: float) -> list[Any]:
        out: list[Any] = []
        for request in list(self._running.values()):
            out += request.machine.poll(now_s)
            self._finish_if_done(request)
        return out

    def on_message(self, msg: Any, now_s: float) -> list[Any]:
        request = self._running.get(msg.get_srcSystem())
        if request is None:
            return []
        request.machine.on_message(msg, now_s)
        out = list(request.machine.poll(now_s))  # the next request goes out at once
        self._finish_if_done(request)
        return out

    def _finish_if_done(self, request: MissionRequest) -> None:
        if not request.machine.done:
            return
        del self._running[request.system_id]
        vehicle = self.fleet.by_sysid.get(request.system_id)
        result = request.machine.result
        if vehicle is None or not result.ok:
            return
        if request.kind == UPLOAD:
            vehicle.nav.set_mission(request.items)
        elif request.kind == DOWNLOAD:
            vehicle.nav.set_mission(tuple(result.items))
        elif request.kind == CLEAR:
            vehicle.nav.set_mission(())
