"""The one thread that owns the link: reads, feeds the model, sends, records.

pymavlink connections are not thread-safe (the codec's sequence counter, the socket),
so everything that touches the link happens here, and the UI asks for sends through a
queue. The protocol itself (which vehicle, command retries and ACKs, parameter
encoding per flavour) is the client core's, ``quadlink.mavlink.client.MavClient``; this
thread only feeds it what arrives and sends what it asks. The reader never waits on the
UI: the model is updated per message under a lock that the UI holds only while it copies
what it draws, at its own (coalesced) rate.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.fastpath import TelemetryFolder
from gcs.missions import MissionRequest, MissionTransfers
from gcs.model import CommandRecord, Fleet, command_name
from quadlink.mavlink.client import Command, MavClient, gcs_heartbeat
from quadlink.mavlink.codec import mavlink2
from quadlink.mavlink.tlog import TlogWriter

#: GCS heartbeat period (contract §1: every client sends one at 1 Hz).
HEARTBEAT_PERIOD_S = 1.0
#: Longest the reader blocks in recv, which bounds how late a queued send goes out.
RECV_TIMEOUT_S = 0.02
#: Housekeeping (heartbeat, command retries, link checks, rates) at most this often while
#: messages stream in, and at once for a request from the UI: once per message it was
#: most of the reader's time at 10 000 msg/s, taken from the UI thread under the GIL.
HOUSEKEEPING_S = 0.01
#: After the parameter stream has been quiet this long, re-request missing indices (MAVProxy).
PARAM_QUIET_S = 1.0


@dataclass(frozen=True, slots=True)
class CommandRequest:
    """A command for ``system_id``'s autopilot; params beyond those given are filled the
    vehicle's way (NaN on PX4, 0 on ArduPilot) by the client core."""

    system_id: int
    command: int
    params: tuple[float, ...]
    label: str
    then: tuple[CommandRequest, ...] = ()
    """Sent one after another, each once the one before was ACCEPTED (ArduCopter's
    take-off: GUIDED, arm, NAV_TAKEOFF)."""


@dataclass(frozen=True, slots=True)
class ParamSetRequest:
    system_id: int
    name: str
    value: float


@dataclass(frozen=True, slots=True)
class ParamFetchRequest:
    system_id: int


@dataclass(frozen=True, slots=True)
class RecordRequest:
    """Start recording to ``path``, or stop with ``path=None``."""

    path: Path | None


Request = CommandRequest | ParamSetRequest | ParamFetchRequest | RecordRequest | MissionRequest


@dataclass(slots=True)
class _Pending:
    request: CommandRequest
    record: CommandRecord
    command: Command


class Reader:
    """Runs the link in a daemon thread; ``submit`` is the UI's only way to send."""

    def __init__(
        self,
        connection: Any,
        fleet: Fleet,
        lock: AbstractContextManager[Any],
        *,
        tlog_path: Path | None = None,
        clock: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self.connection = connection
        self.fleet = fleet
        self.lock = lock
        self.clock = clock
        self.wall_clock = wall_clock
        self.tlog: TlogWriter | None = TlogWriter(tlog_path) if tlog_path else None
        self.error: str | None = None
        """Set (one line) if the link failed while running; the UI shows it."""
        self._requests: queue.SimpleQueue[Request] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="gcs-reader", daemon=True)
        self._next_heartbeat_s = -math.inf
        mav = getattr(connection, "mav", None)
        self.client = MavClient(own_system=getattr(mav, "srcSystem", None))
        """Vehicles, command retries and ACKs, parameter encodings: the client core."""
        self._pending: list[_Pending] = []
        self._param_fetched: set[int] = set()
        self._param_last_rx_s: dict[int, float] = {}
        self.missions = MissionTransfers(fleet)
        self.folder: TelemetryFolder | None = (
            TelemetryFolder(fleet) if getattr(connection, "reads_datagrams", False) else None
        )
        """UDP: telemetry folded into the model from the frames (gcs.fastpath)."""

    # -- UI side -----------------------------------------------------------------------------

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)
        if self.tlog is not None:
            self.tlog.close()
            self.tlog = None
        self.connection.close()

    def submit(self, request: Request) -> None:
        """Thread-safe: queue a send for the reader thread."""
        self._requests.put(request)

    @property
    def recording(self) -> Path | None:
        tlog = self.tlog
        return tlog.path if tlog is not None else None

    # -- reader thread -----------------------------------------------------------------------

    def _run(self) -> None:
        try:
            next_housekeeping_s = -math.inf
            requests = self._requests
            connection, folder = self.connection, self.folder
            while not self._stop.is_set():
                now_s = self.clock()
                if now_s >= next_housekeeping_s or not requests.empty():
                    next_housekeeping_s = now_s + HOUSEKEEPING_S
                    self._housekeeping(now_s)
                if self._fast(folder):
                    data = connection.recv_datagram(RECV_TIMEOUT_S)
                    if data is not None:
                        now_s = self.clock()
                        with self.lock:  # once a datagram, not once a message
                            folder.feed(data, now_s, self._receive_frames)  # type: ignore[union-attr]
                        continue
                    msg = connection.recv(0)  # what an earlier recv left parsed, if any
                else:
                    msg = connection.recv(RECV_TIMEOUT_S)
                if msg is None:
                    continue
                self._receive(msg)
        except Exception as exc:  # noqa: BLE001 - a dead link is shown, not a traceback
            self.error = f"link stopped: {type(exc).__name__}: {exc}"

    def _fast(self, folder: TelemetryFolder | None) -> bool:
        """Frames folded (gcs.fastpath) unless recording (the .tlog wants every message
        as an object) or signing (the link verifies each frame in ``recv``)."""
        return (folder is not None and folder.enabled and self.tlog is None
                and self.connection.signing is None)  # fmt: skip

    def _receive_frames(self, data: bytes) -> None:
        """What the fast path leaves: decoded the general way, in order."""
        for msg in self.connection.messages_of(data):
            self._receive(msg)

    def _receive(self, msg: Any) -> None:
        now_s = self.clock()
        if self.tlog is not None:
            self.tlog.write(msg, self.wall_clock())
        self.client.on_message(msg, now_s)
        with self.lock:
            vehicle = self.fleet.apply(msg, now_s)
        if vehicle is None:
            return
        self._missions_receive(msg, now_s)
        kind = msg.get_type()
        if kind == "PARAM_VALUE":
            self._param_last_rx_s[vehicle.system_id] = now_s
        elif (
            kind == "HEARTBEAT"
            and vehicle.heartbeat is not None
            and vehicle.system_id not in self._param_fetched
        ):
            self._param_fetched.add(vehicle.system_id)
            self._fetch_params(vehicle.system_id, now_s)

    def _housekeeping(self, now_s: float) -> None:
        while True:
            try:
                request = self._requests.get_nowait()
            except queue.Empty:
                break
            self._handle(request, now_s)
        if now_s >= self._next_heartbeat_s:
            self._next_heartbeat_s = now_s + HEARTBEAT_PERIOD_S
            self._send(gcs_heartbeat())
            self._retry_missing_params(now_s)
        for msg in self.client.poll(now_s):
            self._send(msg)
        for pending in list(self._pending):
            cmd = pending.command
            if not cmd.done:
                continue
            self._pending.remove(pending)
            if cmd.outcome == "no answer":
                with self.lock:
                    pending.record.result = "no answer"
                    pending.record.done_s = now_s
            elif cmd.accepted and pending.request.then:
                first, *rest = pending.request.then
                self._handle(CommandRequest(first.system_id, first.command, first.params,
                                            first.label, (*first.then, *rest)), now_s)  # fmt: skip
        with self.lock:
            self.fleet.tick(now_s)
        self._missions_poll(now_s)

    def _handle(self, request: Request, now_s: float) -> None:
        if isinstance(request, CommandRequest):
            try:
                cmd = self.client.command(request.command, *request.params,
                                          system_id=request.system_id, label=request.label)
            except LookupError:
                return  # no autopilot heartbeat from it (yet): nothing to command
            with self.lock:
                vehicle = self.fleet.by_sysid.get(request.system_id)
                record = (
                    vehicle.command_sent(request.command, request.label, now_s) if vehicle else None
                )
            if record is None:
                return
            self._pending.append(_Pending(request, record, cmd))
            for msg in self.client.poll(now_s):
                self._send(msg)
        elif isinstance(request, ParamSetRequest):
            with self.lock:
                vehicle = self.fleet.by_sysid.get(request.system_id)
                param = vehicle.params.get(request.name) if vehicle else None
            param_type = param.param_type if param else mavlink2.MAV_PARAM_TYPE_REAL32
            try:
                self.client.set_param(request.name, request.value, param_type,
                                      system_id=request.system_id)  # fmt: skip
            except (LookupError, ValueError) as exc:
                with self.lock:
                    if param is not None:
                        param.note = f"not sent: {exc}"
                        if vehicle is not None:
                            vehicle.params_version += 1
                return
            with self.lock:
                if vehicle is not None:
                    vehicle.param_set_sent(request.name, request.value)
        elif isinstance(request, ParamFetchRequest):
            self._fetch_params(request.system_id, now_s)
        elif isinstance(request, MissionRequest):
            with self.lock:
                self.missions.start(request)
        elif isinstance(request, RecordRequest):
            if self.tlog is not None:
                self.tlog.close()
                self.tlog = None
            if request.path is not None:
                self.tlog = TlogWriter(request.path)

    def _fetch_params(self, system_id: int, now_s: float) -> None:
        self._param_last_rx_s[system_id] = now_s
        try:
            self.client.request_param_list(system_id=system_id)
        except LookupError:
            return  # not an autopilot the core knows (yet)
        for msg in self.client.poll(now_s):
            self._send(msg)

    def _retry_missing_params(self, now_s: float) -> None:
        """Ask again, by index, for parameters a lossy link dropped (as MAVProxy does)."""
        for system_id, last_s in self._param_last_rx_s.items():
            if now_s - last_s < PARAM_QUIET_S:
                continue
            with self.lock:
                vehicle = self.fleet.by_sysid.get(system_id)
                if vehicle is None or not vehicle.param_count:
                    continue
                have = {p.index for p in vehicle.params.values()}
                missing = [i for i in range(vehicle.param_count) if i not in have][:10]
            for index in missing:
                self.client.request_param_index(index, system_id=system_id)

    # -- mission transfers (gcs/missions.py holds the logic; here only the sending) ------

    def _missions_receive(self, msg: Any, now_s: float) -> None:
        if not self.missions.wants(msg):
            return
        with self.lock:
            out = self.missions.on_message(msg, now_s)
        for reply in out:
            self._send(reply)

    def _missions_poll(self, now_s: float) -> None:
        if not self.missions.busy:
            return
        with self.lock:
            out = self.missions.poll(now_s)
        for msg in out:
            self._send(msg)

    def _send(self, msg: Any) -> None:
        self.connection.send(msg)
        if self.tlog is not None:
            self.tlog.write(msg, self.wall_clock())


def command_request(
    system_id: int, command: int, *params: float, label: str = "",
    then: tuple[CommandRequest, ...] = (),
) -> CommandRequest:  # fmt: skip
    """A COMMAND_LONG for ``system_id``'s autopilot; unset params are filled the vehicle's
    way (NaN on PX4 as MAVSDK sends them, 0 on ArduPilot) when it is sent."""
    return CommandRequest(system_id, command, tuple(params), label or command_name(command),
                          then)  # fmt: skip
