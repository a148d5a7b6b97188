"""The client side of the MAVLink mission protocol, sans I/O: upload, download, clear,
and the mission commands (start, set current).

Each machine is driven by its owner: ``poll(now)`` returns the messages to send now
(the first call starts the transfer; later ones re-send on timeout), ``on_message(msg,
now)`` takes whatever arrived, ``done`` / ``result`` say how it ended. No clock, no
socket: a test drives a machine against the vehicle's mission server in-process, the
CLI and the GCS over a link (``quadlink.mission.link.run_transfer``).

Timeouts follow the devguide and QGC (shared/reference/missions.md §2, §3): 1.5 s for a
reply to COUNT, REQUEST_LIST, CLEAR_ALL, the next request and the final ACK; 0.25 s for
an item asked for during a download. What a real vehicle sends is honoured as QGC and
MAVProxy do: a MISSION_REQUEST (legacy) is answered like a MISSION_REQUEST_INT with
MISSION_ITEM_INT; ArduPilot's MISSION_ACK(INVALID_SEQUENCE) during an upload is noise
(the transfer goes on); messages of another mission_type or from another system are
ignored; a request for a seq outside the list fails the upload.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from quadlink.mavlink import client
from quadlink.mavlink.dialect import MavlinkMessage, mavlink2
from quadlink.mission.items import MISSION, MissionItem

M = mavlink2


@dataclass(frozen=True, slots=True)
class TransferTimeouts:
    """How long a machine waits for an answer before it re-sends, and how often."""

    ack_timeout_s: float = 1.5
    """COUNT, REQUEST_LIST, CLEAR_ALL, next request, final ACK, COMMAND_ACK: 1500 ms
    (devguide; QGC ``_ackTimeoutMilliseconds``)."""
    item_timeout_s: float = 0.25
    """An item asked for on download: 250 ms (devguide; QGC ``_retryTimeoutMilliseconds``)."""
    retries: int = 10
    """Re-sends of one message without an answer before giving up. The devguide's 5 let a
    100-item download through 20 % loss each way fail about one time in five (an item is
    lost 6 times running with probability (1 - 0.8^2)^6 = 0.22 %); 10 make it about one
    in 800. Progress resets the count."""

    def __post_init__(self) -> None:
        if not (self.ack_timeout_s > 0 and self.item_timeout_s > 0 and self.retries >= 0):
            raise ValueError("timeouts must be positive and retries at least 0")


@dataclass(frozen=True, slots=True)
class TransferResult:
    """How a transfer or command ended."""

    ok: bool
    error: str | None
    """One line saying what went wrong; None when ``ok``."""
    items: tuple[MissionItem, ...] = ()
    """Downloaded items (a download), or the items uploaded."""
    code: int | None = None
    """The vehicle's answer: MISSION_ACK.type (MAV_MISSION_RESULT), or COMMAND_ACK.result
    (MAV_RESULT) for a command; None if it never answered."""
    opaque_id: int = 0
    """The plan id the vehicle gave in MISSION_COUNT / MISSION_ACK (0: none)."""
    resends: int = 0
    """Messages sent again: after a timeout, or an item the vehicle asked for again."""
    elapsed_s: float = 0.0
    """From the first ``poll`` to the end."""


def mission_result_name(code: int) -> str:
    entry = M.enums["MAV_MISSION_RESULT"].get(code)
    return entry.name.removeprefix("MAV_MISSION_") if entry is not None else str(code)


def command_result_name(code: int) -> str:
    entry = M.enums["MAV_RESULT"].get(code)
    return entry.name.removeprefix("MAV_RESULT_") if entry is not None else str(code)


class Transfer:
    """What every machine shares: the target, the re-send timer, the outbox, the end."""

    name = "transfer"

    def __init__(self, target_system: int, target_component: int, *,
                 mission_type: int = MISSION, timeouts: TransferTimeouts = TransferTimeouts(),
                 own_ids: tuple[int, int] | None = None) -> None:  # fmt: skip
        self.target_system = target_system
        self.target_component = target_component
        self.mission_type = mission_type
        self.timeouts = timeouts
        self.own_ids = own_ids
        """Our (system, component): if given, messages addressed to others are ignored."""
        self.result: TransferResult | None = None
        self._outbox: list[MavlinkMessage] = []
        self._last_sent: MavlinkMessage | None = None
        self._deadline = math.inf
        self._tries = 0
        self._resends = 0
        self._started_s: float | None = None
        self._code: int | None = None
        self._opaque_id = 0

    @property
    def done(self) -> bool:
        return self.result is not None

    @property
    def progress(self) -> tuple[int, int]:
        """(items done, items in all); (0, 0) until the count is known."""
        return 0, 0

    @property
    def next_deadline_s(self) -> float:
        """When ``poll`` next has something to do without a message (inf: nothing)."""
        return -math.inf if self._started_s is None or self._outbox else self._deadline

    def poll(self, now: float) -> list[MavlinkMessage]:
        if self._started_s is None:
            self._started_s = now
            self._start(now)
        elif not self.done and now >= self._deadline:
            if self._tries >= self.timeouts.retries:
                self._fail(now, self._timeout_text())
            elif self._last_sent is None:  # nothing to re-send (a command in progress)
                self._fail(now, self._timeout_text())
            else:
                self._tries += 1
                self._resends += 1
                self._outbox.append(self._last_sent)
                self._deadline = now + self._wait_s()
        out, self._outbox = self._outbox, []
        return out

    def on_message(self, msg: MavlinkMessage, now: float) -> None:
        if self.done or self._started_s is None or not self._from_target(msg):
            return
        self._handle(msg, now)

    # -- for the machines --

    def _start(self, now: float) -> None:
        raise NotImplementedError

    def _handle(self, msg: MavlinkMessage, now: float) -> None:
        raise NotImplementedError

    def _wait_s(self) -> float:
        return self.timeouts.ack_timeout_s

    def _timeout_text(self) -> str:
        return f"{self.name}: no answer from the vehicle"

    def _send(self, msg: MavlinkMessage, now: float, *, wait_s: float | None = None,
              progress: bool = True) -> None:  # fmt: skip
        """Send ``msg`` and wait for its answer; ``progress`` resets the retry count."""
        self._outbox.append(msg)
        self._last_sent = msg
        if progress:
            self._tries = 0
        self._deadline = now + (self._wait_s() if wait_s is None else wait_s)

    def _finish(self, now: float, items: Sequence[MissionItem] = ()) -> None:
        self.result = TransferResult(True, None, tuple(items), self._code, self._opaque_id,
                                     self._resends, self._elapsed(now))  # fmt: skip
        self._deadline = math.inf

    def _fail(self, now: float, error: str) -> None:
        self.result = TransferResult(False, error, (), self._code, self._opaque_id,
                                     self._resends, self._elapsed(now))  # fmt: skip
        self._deadline = math.inf

    def _elapsed(self, now: float) -> float:
        return 0.0 if self._started_s is None else now - self._started_s

    def _from_target(self, msg: MavlinkMessage) -> bool:
        if msg.get_srcSystem() != self.target_system:
            return False
        if self.target_component and msg.get_srcComponent() != self.target_component:
            return False
        if self.own_ids is not None and hasattr(msg, "target_system"):
            ours_s, ours_c = self.own_ids
            if msg.target_system not in (0, ours_s):
                return False
            if getattr(msg, "target_component", 0) not in (0, ours_c):
                return False
        return True

    def _our_type(self, msg: MavlinkMessage) -> bool:
        return int(getattr(msg, "mission_type", MISSION)) == self.mission_type


class Upload(Transfer):
    """MISSION_COUNT, then each item the vehicle requests, until its MISSION_ACK."""

    name = "upload"

    def __init__(self, items: Sequence[MissionItem], target_system: int,
                 target_component: int, *,
                 mission_type: int = MISSION,
                 timeouts: TransferTimeouts = TransferTimeouts(),
                 own_ids: tuple[int, int] | None = None) -> None:  # fmt: skip
        super().__init__(target_system, target_component, mission_type=mission_type,
                         timeouts=timeouts,
                         own_ids=own_ids)
        for i, item in enumerate(items):
            if item.seq != i:
                raise ValueError(f"item {i} has seq {item.seq}: number the items 0..")
        self.items = tuple(items)
        self._highest_sent = -1
        self._requested = False

    @property
    def progress(self) -> tuple[int, int]:
        return self._highest_sent + 1, len(self.items)

    def _start(self, now: float) -> None:
        self._send(M.MAVLink_mission_count_message(self.target_system, self.target_component,
                                                   len(self.items), self.mission_type), now)

    def _timeout_text(self) -> str:
        if not self._requested:
            return "upload: the vehicle never asked for the first item"
        if self._highest_sent + 1 < len(self.items):
            return (f"upload: the vehicle stopped asking for items after "
                    f"{self._highest_sent + 1} of {len(self.items)}")  # fmt: skip
        return "upload: the vehicle never sent its final MISSION_ACK"

    def _handle(self, msg: MavlinkMessage, now: float) -> None:
        kind = msg.get_type()
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and self._our_type(msg):
            seq = msg.seq
            if not 0 <= seq < len(self.items):
                self._fail(now, f"upload: the vehicle asked for item {seq}, the mission has "
                                f"{len(self.items)}")  # fmt: skip
                return
            self._requested = True
            fresh = seq > self._highest_sent
            if not fresh:
                self._resends += 1  # the vehicle asked again: our item (or its ask) was lost
            self._highest_sent = max(self._highest_sent, seq)
            self._send(self.items[seq].to_message(self.target_system, self.target_component),
                       now, progress=fresh)
        elif kind == "MISSION_ACK" and self._our_type(msg):
            self._code = msg.type
            self._opaque_id = getattr(msg, "opaque_id", 0)
            if msg.type == M.MAV_MISSION_ACCEPTED:
                if self._highest_sent + 1 == len(self.items):
                    self._finish(now, self.items)
                else:
                    self._fail(now, f"upload: the vehicle accepted after "
                                    f"{self._highest_sent + 1} of {len(self.items)} items")
            elif msg.type != M.MAV_MISSION_INVALID_SEQUENCE:  # ArduPilot's noise (QGC)
                self._fail(now, f"upload refused: {mission_result_name(msg.type)}")


class Download(Transfer):
    """MISSION_REQUEST_LIST, MISSION_COUNT, each item in turn, then our MISSION_ACK."""

    name = "download"

    def __init__(self, target_system: int, target_component: int, *,
                 mission_type: int = MISSION,
                 timeouts: TransferTimeouts = TransferTimeouts(),
                 own_ids: tuple[int, int] | None = None) -> None:  # fmt: skip
        super().__init__(target_system, target_component, mission_type=mission_type,
                         timeouts=timeouts,
                         own_ids=own_ids)
        self._count: int | None = None
        self._items: list[MissionItem] = []

    @property
    def progress(self) -> tuple[int, int]:
        return len(self._items), self._count or 0

    def _wait_s(self) -> float:
        return self.timeouts.ack_timeout_s if self._count is None else self.timeouts.item_timeout_s

    def _timeout_text(self) -> str:
        if self._count is None:
            return "download: the vehicle never sent MISSION_COUNT"
        return f"download: item {len(self._items)} of {self._count} never came"

    def _start(self, now: float) -> None:
        self._send(M.MAVLink_mission_request_list_message(
            self.target_system, self.target_component, self.mission_type), now)

    def _request_next(self, now: float) -> None:
        if len(self._items) == self._count:
            self._outbox.append(M.MAVLink_mission_ack_message(
                self.target_system, self.target_component, M.MAV_MISSION_ACCEPTED,
                self.mission_type))  # fmt: skip
            self._finish(now, self._items)
            return
        self._send(M.MAVLink_mission_request_int_message(
            self.target_system, self.target_component, len(self._items), self.mission_type),
            now)  # fmt: skip

    def _handle(self, msg: MavlinkMessage, now: float) -> None:
        kind = msg.get_type()
        if not self._our_type(msg):
            return
        if kind == "MISSION_COUNT" and self._count is None:
            self._count = msg.count
            self._opaque_id = getattr(msg, "opaque_id", 0)
            self._request_next(now)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and self._count is not None:
            if msg.seq != len(self._items):
                return  # a late answer to a re-sent request
            try:
                self._items.append(MissionItem.from_message(msg))
            except ValueError as exc:
                self._fail(now, f"download: {exc}")
                return
            self._request_next(now)
        elif kind == "MISSION_ACK":
            self._code = msg.type
            if msg.type != M.MAV_MISSION_ACCEPTED:
                self._fail(now, f"download refused: {mission_result_name(msg.type)}")


class Clear(Transfer):
    """MISSION_CLEAR_ALL until its MISSION_ACK."""

    name = "clear"

    def _start(self, now: float) -> None:
        self._send(M.MAVLink_mission_clear_all_message(
            self.target_system, self.target_component, self.mission_type), now)

    def _handle(self, msg: MavlinkMessage, now: float) -> None:
        if msg.get_type() == "MISSION_ACK" and self._our_type(msg):
            self._code = msg.type
            if msg.type == M.MAV_MISSION_ACCEPTED:
                self._finish(now)
            else:
                self._fail(now, f"clear refused: {mission_result_name(msg.type)}")


class Command(Transfer):
    """COMMAND_LONG until its COMMAND_ACK (IN_PROGRESS waits on, without re-sending);
    re-sends count up in ``confirmation`` as the spec asks. The sends and re-sends are
    ``quadlink.mavlink.client``'s (one retry policy for every command), with the mission
    protocol's timeouts: ``ack_timeout_s`` a try, ``retries`` re-sends."""

    name = "command"

    def __init__(self, command: int, params: Sequence[float], target_system: int,
                 target_component: int, *, timeouts: TransferTimeouts = TransferTimeouts(),
                 own_ids: tuple[int, int] | None = None) -> None:  # fmt: skip
        super().__init__(target_system, target_component, timeouts=timeouts, own_ids=own_ids)
        if len(params) > 7:
            raise ValueError("a command has at most 7 params")
        self.command = command
        self.params = tuple(float(p) for p in params) + (0.0,) * (7 - len(params))
        entry = M.enums["MAV_CMD"].get(command)
        self.name = entry.name.removeprefix("MAV_CMD_") if entry is not None else str(command)
        policy = client.RetryPolicy(timeout_s=timeouts.ack_timeout_s, retries=timeouts.retries)
        self._client = client.MavClient(own_system=own_ids[0] if own_ids else None,
                                        own_component=own_ids[1] if own_ids else None,
                                        system_id=target_system, policy=policy)  # fmt: skip
        self._cmd = self._client.track(client.Command(target_system, target_component, command,
                                                      self.params, self.name))  # fmt: skip

    @property
    def next_deadline_s(self) -> float:
        if self._started_s is None:
            return -math.inf
        if self.done:
            return math.inf
        return self._deadline if self._cmd.progress is not None else self._cmd.next_send_s

    def poll(self, now: float) -> list[MavlinkMessage]:
        if self.done:
            return []
        if self._started_s is None:
            self._started_s = now
        if self._cmd.progress is not None:  # IN_PROGRESS: the vehicle has it; wait, no re-send
            if now >= self._deadline:
                self._fail(now, self._timeout_text())
            return []
        out = self._client.poll(now)
        self._resends = max(0, self._cmd.tries - 1)
        if self._cmd.outcome == "no answer":
            self._fail(now, self._timeout_text())
        return out

    def _handle(self, msg: MavlinkMessage, now: float) -> None:
        if msg.get_type() != "COMMAND_ACK" or msg.command != self.command:
            return
        self._client.on_message(msg, now)
        if self._cmd.outcome == "answered":
            self._code = self._cmd.result
            if self._cmd.accepted:
                self._finish(now)
            else:
                self._fail(now, f"{self.name} refused: {command_result_name(msg.result)}")
        elif msg.result == M.MAV_RESULT_IN_PROGRESS:
            self._code = msg.result
            self._deadline = now + self.timeouts.ack_timeout_s


def start_mission(target_system: int, target_component: int, *, first: int = 0,
                  last: int = 0, timeouts: TransferTimeouts = TransferTimeouts(),
                  own_ids: tuple[int, int] | None = None) -> Command:  # fmt: skip
    """MAV_CMD_MISSION_START (p1 first item, p2 last). PX4 starts at ``first`` and arms;
    ArduCopter takes only p1 = p2 = 0 (shared/reference/missions.md §6, §7)."""
    return Command(M.MAV_CMD_MISSION_START, (first, last), target_system, target_component,
                   timeouts=timeouts, own_ids=own_ids)


def set_current(seq: int, target_system: int, target_component: int, *, reset: bool = False,
                timeouts: TransferTimeouts = TransferTimeouts(),
                own_ids: tuple[int, int] | None = None) -> Command:  # fmt: skip
    """MAV_CMD_DO_SET_MISSION_CURRENT (p1 seq, p2 reset jump counters / a COMPLETE mission)."""
    return Command(M.MAV_CMD_DO_SET_MISSION_CURRENT, (seq, float(reset)), target_system,
                   target_component, timeouts=timeouts, own_ids=own_ids)
