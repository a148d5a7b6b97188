"""The vehicle's side of the MAVLink mission protocol, sans I/O: store, upload, download,
clear, set-current, MISSION_CURRENT and MISSION_ITEM_REACHED.

``MissionServer.receive(msg, link, now)`` takes a mission message and returns what to
send (each ``(message, link)``, link None = every link); ``tick(now)`` re-sends the
pending request, ends a silent transfer and streams MISSION_CURRENT at 1 Hz. The
navigator reads ``items`` and reports progress through ``set_current`` / ``reached`` /
``set_state``; nothing here flies. What differs between autopilots is data, a
``MissionRules`` (``PX4_RULES`` now, ``ARDUCOPTER_RULES`` for the ArduPilot flavour),
every value from shared/reference/missions.md (section numbers cited).

Kept from the reference's checklist (§12) for both flavours, where PX4 is stricter: any
in-range request is served in any order and repeated (MAVProxy pipelines its requests),
the final ACK of a download is optional, and MISSION_REQUEST_INT is what we request.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field

from quadlink.mavlink.codec import MavlinkMessage, mavlink2
from quadlink.mission.items import GLOBAL_FRAMES, MissionError, MissionItem

M = mavlink2
Reply = tuple[MavlinkMessage, str | None]
"""A message and the link it goes back on (None: every link); sitl's ``Outgoing`` shape."""

#: MAV_COMP_ID_MISSIONPLANNER: a target_component PX4 accepts besides its own and 0 (§2).
MISSION_PLANNER_COMPONENT = 190
#: MISSION_CURRENT.total when there is no mission (common.xml MISSION_CURRENT.total).
NO_MISSION_TOTAL = 0xFFFF
#: MISSION_CURRENT is streamed at this period, s (PX4 "on change and at 1 Hz", §4).
CURRENT_PERIOD_S = 1.0
#: MISSION_ITEM_REACHED is repeated with each MISSION_CURRENT this many times (PX4
#: repeats it up to 10 times at 1 Hz, §4), so a lost one is made good.
REACHED_REPEATS = 10
#: Replies a peer can get per second and in a burst: ours, not an autopilot's; enough for
#: a 100-item download at full speed over loopback (about 250 replies/s with a client
#: that waits for each item) while a peer that floods requests cannot flood the links.
REPLY_RATE_PER_S = 400.0
REPLY_BURST = 100

_FENCE_RALLY_COMMANDS = frozenset({
    M.MAV_CMD_NAV_FENCE_RETURN_POINT, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, M.MAV_CMD_NAV_RALLY_POINT,
})  # fmt: skip
#: Executed by the navigator (docs/missions.md).
FLOWN_COMMANDS = frozenset({
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_DO_JUMP, M.MAV_CMD_DO_CHANGE_SPEED,
})  # fmt: skip
#: PX4's positional commands (global frames 0/3/5/6) and its MAV_FRAME_MISSION ones
#: (mavlink_mission.cpp parse_mavlink_mission_item, §6): RTL, DO_JUMP and DO_CHANGE_SPEED
#: only in frame 2. Stored; those not in FLOWN_COMMANDS are skipped in flight (a camera
#: or gimbal command on a vehicle without either).
PX4_POSITION_COMMANDS = frozenset({
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TURNS,
    M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_NAV_LOITER_TO_ALT, M.MAV_CMD_DO_SET_ROI_LOCATION,
})  # fmt: skip
PX4_MISSION_FRAME_COMMANDS = frozenset({
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_DO_JUMP, M.MAV_CMD_DO_CHANGE_SPEED,
    M.MAV_CMD_NAV_DELAY, M.MAV_CMD_DO_SET_ROI_NONE, M.MAV_CMD_DO_SET_HOME,
    M.MAV_CMD_DO_DIGICAM_CONTROL, M.MAV_CMD_DO_MOUNT_CONTROL, M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    M.MAV_CMD_IMAGE_START_CAPTURE, M.MAV_CMD_IMAGE_STOP_CAPTURE,
    M.MAV_CMD_VIDEO_START_CAPTURE, M.MAV_CMD_VIDEO_STOP_CAPTURE,
    M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, M.MAV_CMD_DO_LAND_START, M.MAV_CMD_DO_SET_SERVO,
})  # fmt: skip
#: PX4 parses frames 0 and 3 always, 5 and 6 in INT mode, 2 as non-positional (§6).
PX4_GLOBAL_FRAMES = frozenset({
    M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_INT,
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
})  # fmt: skip
#: PX4 sends items back in INT frames: a frame-3 upload reads back as 6 (§3).
PX4_INT_FRAMES = {M.MAV_FRAME_GLOBAL: M.MAV_FRAME_GLOBAL_INT,
                  M.MAV_FRAME_GLOBAL_RELATIVE_ALT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


@dataclass(frozen=True, slots=True)
class MissionRules:
    """What one autopilot does differently (§2-§5, §8); everything else is shared."""

    name: str
    home_at_seq0: bool
    """ArduPilot: item 0 is home, counted in MISSION_COUNT, not in MISSION_CURRENT.total."""
    capacity: int
    """Items storable; a larger MISSION_COUNT gets NO_SPACE."""
    strict: bool
    """PX4: refuse frames and commands it does not parse (UNSUPPORTED_FRAME /
    UNSUPPORTED) and abort; ArduPilot: store anything, skip it in flight."""
    wrong_seq_nack: bool
    """ArduPilot: an item with the wrong seq gets MISSION_ACK(INVALID_SEQUENCE) and the
    transfer goes on; PX4 ignores it and re-requests on its timer."""
    busy_result: int
    """Answer to a second peer while a transfer runs: PX4 ERROR, ArduPilot DENIED."""
    recount_restarts: bool
    """MISSION_COUNT from the same peer mid-upload: ArduPilot restarts, PX4 refuses (ERROR)."""
    request_retry_s: float
    """Re-send period of the pending request: PX4 250 ms, ArduPilot 1000 ms."""
    upload_timeout_s: float
    """Silence that ends a transfer: PX4 5 s (STATUSTEXT), ArduPilot 8 s (ACK CANCELLED)."""
    cancel_ack_on_timeout: bool
    clear_while_running: bool
    """PX4 clears a running mission; ArduPilot answers ERROR in AUTO."""
    opaque_ids: bool
    """PX4: CRC32 of the items in MISSION_COUNT / MISSION_ACK; ArduPilot: 0. Kept in
    ``opaque_id``; the pymavlink dialect we use has no opaque_id field to send it in."""
    int_frames_on_download: bool
    """PX4 sends frames 0/3 back as 5/6."""
    busy_text: str = "WPM: REJ. CMD: Busy"


PX4_RULES = MissionRules(
    name="PX4", home_at_seq0=False, capacity=2000, strict=True, wrong_seq_nack=False,
    busy_result=M.MAV_MISSION_ERROR, recount_restarts=False, request_retry_s=0.25,
    upload_timeout_s=5.0, cancel_ack_on_timeout=False, clear_while_running=True,
    opaque_ids=True, int_frames_on_download=True,
)  # fmt: skip
"""PX4 mavlink_mission.cpp (§2, §3, §4). The capacity is ours (a real one is what the
board's storage holds): 2000 keeps a 100-item test mission far from the edge."""
ARDUCOPTER_RULES = MissionRules(
    name="ArduCopter", home_at_seq0=True, capacity=724, strict=False, wrong_seq_nack=True,
    busy_result=M.MAV_MISSION_DENIED, recount_restarts=True, request_retry_s=1.0,
    upload_timeout_s=8.0, cancel_ack_on_timeout=True, clear_while_running=False,
    opaque_ids=False, int_frames_on_download=False, busy_text="Mission upload busy",
)  # fmt: skip
"""ArduPilot MissionItemProtocol.cpp (§2-§4). The capacity is ours, as PX4's (ArduPilot's
``num_commands_max`` follows the board's storage)."""


@dataclass(slots=True)
class _Bucket:
    tokens: float
    at_s: float


@dataclass(slots=True)
class _Upload:
    peer: tuple[int, int]
    link: str
    count: int
    received: list[MissionItem] = field(default_factory=list)
    last_heard_s: float = 0.0
    next_retry_s: float = 0.0


class MissionServer:
    """One vehicle's mission list (mission_type 0) and the protocol around it."""

    def __init__(self, rules: MissionRules = PX4_RULES, *, system_id: int = 1,
                 component_id: int = M.MAV_COMP_ID_AUTOPILOT1) -> None:  # fmt: skip
        self.rules = rules
        self.system_id = system_id
        self.component_id = component_id
        self.items: tuple[MissionItem, ...] = ()
        """The stored mission, seq 0.. (ArduPilot: item 0 is home)."""
        self.version = 0
        """Counts stored missions (uploads and clears): the navigator restarts on a change."""
        self.opaque_id = 0
        self.current_seq = 0
        self.state = M.MISSION_STATE_NO_MISSION
        self.mission_mode = 0
        """MISSION_CURRENT.mission_mode: 0 unknown, 1 in mission mode, 2 suspended."""
        self.running = False
        """The vehicle is flying the mission (ArduPilot refuses a clear then)."""
        self._upload: _Upload | None = None
        self._last_upload: tuple[tuple[int, int], MissionItem] | None = None
        """(peer, last item) of the last completed upload, to re-ACK a repeated last item."""
        self._buckets: dict[tuple[int, int], _Bucket] = {}
        self._next_current_s = 0.0
        self._reached: int | None = None
        self._reached_repeats = 0
        self.counters = {"rate_limited": 0, "uploads": 0, "refused": 0}

    HANDLED = frozenset({
        "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
        "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_CLEAR_ALL",
        "MISSION_SET_CURRENT",
    })  # fmt: skip
    """The message types ``receive`` handles: a vehicle routes these here."""

    # ---- what the vehicle asks -----------------------------------------------------

    @property
    def count(self) -> int:
        return len(self.items)

    @property
    def total(self) -> int:
        """MISSION_CURRENT.total: items without ArduPilot's home; UINT16_MAX: none."""
        n = self.count - (1 if self.rules.home_at_seq0 and self.items else 0)
        return n if n > 0 else NO_MISSION_TOTAL

    @property
    def first_seq(self) -> int:
        """The first item a mission flies (ArduPilot: 1, after home)."""
        return 1 if self.rules.home_at_seq0 else 0

    @property
    def transferring(self) -> bool:
        return self._upload is not None

    def current_message(self) -> MavlinkMessage:
        return M.MAVLink_mission_current_message(
            self.current_seq, self.total, self.state, self.mission_mode,
        )  # fmt: skip

    def set_current(self, seq: int) -> list[Reply]:
        """The navigator moved on to ``seq``: MISSION_CURRENT at once if it changed."""
        if seq == self.current_seq:
            return []
        self.current_seq = seq
        return [(self.current_message(), None)]

    def set_state(self, state: int, mission_mode: int | None = None) -> list[Reply]:
        """MISSION_STATE (and mission_mode) from the navigator; MISSION_CURRENT on change."""
        mode = self.mission_mode if mission_mode is None else mission_mode
        if self.count == 0:
            state = M.MISSION_STATE_NO_MISSION
        if (state, mode) == (self.state, self.mission_mode):
            return []
        self.state, self.mission_mode = state, mode
        return [(self.current_message(), None)]

    def reached(self, seq: int) -> list[Reply]:
        """MISSION_ITEM_REACHED to every link, repeated with the next MISSION_CURRENTs."""
        self._reached = seq
        self._reached_repeats = REACHED_REPEATS
        return [(M.MAVLink_mission_item_reached_message(seq), None)]

    def do_set_current(self, seq_param: float, reset_param: float) -> tuple[int, list[Reply]]:
        """MAV_CMD_DO_SET_MISSION_CURRENT: (MAV_RESULT, messages). p1 -1 keeps the item;
        out of range or no mission: FAILED; not an integer: DENIED (§4, PX4 navigator).
        MISSION_CURRENT is sent even when nothing changed (common.xml)."""
        if not (math.isfinite(seq_param) and seq_param == int(seq_param)):
            return M.MAV_RESULT_DENIED, []
        seq = int(seq_param)
        if seq == -1:
            seq = self.current_seq
        if self.count == 0 or not self.first_seq <= seq < self.count:
            return M.MAV_RESULT_FAILED, [(self.current_message(), None)]
        self.current_seq = seq
        if reset_param >= 0.5 and self.state == M.MISSION_STATE_COMPLETE:
            self.state = M.MISSION_STATE_NOT_STARTED
        return M.MAV_RESULT_ACCEPTED, [(self.current_message(), None)]

    def store(self, items: Sequence[MissionItem]) -> None:
        """Replace the mission (an upload's end, a clear, a test): current back to the first."""
        self.items = tuple(items)
        self.version += 1
        self.opaque_id = _crc32(self.items) if self.rules.opaque_ids and self.items else 0
        self.current_seq = self.first_seq if self.items else 0
        self.state = M.MISSION_STATE_NOT_STARTED if self.items else M.MISSION_STATE_NO_MISSION
        self._reached = None
        self._reached_repeats = 0

    # ---- time ----------------------------------------------------------------------

    def tick(self, now: float) -> list[Reply]:
        out: list[Reply] = []
        up = self._upload
        if up is not None:
            if now - up.last_heard_s >= self.rules.upload_timeout_s:
                self._upload = None
                if self.rules.cancel_ack_on_timeout:
                    out.append(self._ack(up.peer, up.link, M.MAV_MISSION_OPERATION_CANCELLED, 0))
                    out.append(self._text(M.MAV_SEVERITY_WARNING, "Mission upload timeout"))
                else:
                    out.append(self._text(M.MAV_SEVERITY_WARNING, "Operation timeout"))
            elif now >= up.next_retry_s:
                up.next_retry_s = now + self.rules.request_retry_s
                out.append(self._request(up))
        if now >= self._next_current_s:
            self._next_current_s = now + CURRENT_PERIOD_S
            out.append((self.current_message(), None))
            if self._reached is not None and self._reached_repeats > 0:
                self._reached_repeats -= 1
                out.append((M.MAVLink_mission_item_reached_message(self._reached), None))
        return out

    def next_deadline_s(self) -> float:
        up = self._upload
        retry = math.inf if up is None else up.next_retry_s
        return min(retry, self._next_current_s)

    # ---- messages ------------------------------------------------------------------

    def receive(self, msg: MavlinkMessage, link: str, now: float) -> list[Reply]:
        """Handle one mission message (``HANDLED``); what to send in reply."""
        target = (getattr(msg, "target_system", 0), getattr(msg, "target_component", 0))
        if target[0] not in (0, self.system_id) or target[1] not in (
                0, self.component_id, MISSION_PLANNER_COMPONENT):  # fmt: skip
            return []
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if not self._allow(peer, now):
            self.counters["rate_limited"] += 1
            return []
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            return self._on_count(msg, peer, link, now)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._on_item(msg, peer, link, now)
        if kind == "MISSION_REQUEST_LIST":
            return self._on_request_list(msg, peer, link)
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_request(msg, peer, link)
        if kind == "MISSION_CLEAR_ALL":
            return self._on_clear(msg, peer, link)
        if kind == "MISSION_ACK":
            return self._on_client_ack(msg, peer)
        if kind == "MISSION_SET_CURRENT":
            result, out = self.do_set_current(float(msg.seq), 0.0)
            if result != M.MAV_RESULT_ACCEPTED:
                out.append(self._text(M.MAV_SEVERITY_WARNING,
                                      f"WPM: MISSION_SET_CURRENT seq {msg.seq} out of bounds"))
            return out
        return []

    def _allow(self, peer: tuple[int, int], now: float) -> bool:
        bucket = self._buckets.get(peer)
        if bucket is None:
            bucket = self._buckets[peer] = _Bucket(REPLY_BURST, now)
        bucket.tokens = min(REPLY_BURST, bucket.tokens + (now - bucket.at_s) * REPLY_RATE_PER_S)
        bucket.at_s = now
        if bucket.tokens < 1.0:
            return False
        bucket.tokens -= 1.0
        return True

    def _on_count(self, msg: MavlinkMessage, peer: tuple[int, int], link: str,
                  now: float) -> list[Reply]:  # fmt: skip
        mtype = msg.mission_type
        if mtype != M.MAV_MISSION_TYPE_MISSION:
            # No fence or rally here (§5): an empty list is fine, anything else is not.
            result = M.MAV_MISSION_ACCEPTED if msg.count == 0 else M.MAV_MISSION_UNSUPPORTED
            return [self._ack(peer, link, result, mtype)]
        up = self._upload
        if up is not None:
            if up.peer != peer:
                return self._refuse(peer, link, self.rules.busy_result, self.rules.busy_text)
            if not up.received and msg.count == up.count:
                return [self._request(up)]  # a re-sent COUNT: our request was lost
            if not self.rules.recount_restarts:
                self._upload = None
                return self._refuse(peer, link, M.MAV_MISSION_ERROR, self.rules.busy_text)
        if msg.count > self.rules.capacity:
            self._upload = None
            text = f"Only {self.rules.capacity} items are supported"
            return self._refuse(peer, link, M.MAV_MISSION_NO_SPACE, text)
        if msg.count == 0:
            self._upload = None
            self.store(())
            self._last_upload = None
            return [self._ack(peer, link, M.MAV_MISSION_ACCEPTED, mtype),
                    (self.current_message(), None)]  # fmt: skip
        self._upload = _Upload(peer, link, msg.count, last_heard_s=now,
                               next_retry_s=now + self.rules.request_retry_s)  # fmt: skip
        return [self._request(self._upload)]

    def _on_item(self, msg: MavlinkMessage, peer: tuple[int, int], link: str,
                 now: float) -> list[Reply]:  # fmt: skip
        up = self._upload
        if up is None:
            last = self._last_upload
            if last is not None and last[0] == peer and msg.seq == last[1].seq:
                # Our final ACK was lost and the client sent the last item again (§2).
                return [self._ack(peer, link, M.MAV_MISSION_ACCEPTED, msg.mission_type)]
            return self._refuse(peer, link, M.MAV_MISSION_ERROR, "IGN MISSION_ITEM: No transfer",
                                mission_type=msg.mission_type)  # fmt: skip
        if up.peer != peer:
            return self._refuse(peer, link, self.rules.busy_result, self.rules.busy_text)
        up.last_heard_s = now
        if msg.mission_type != M.MAV_MISSION_TYPE_MISSION:
            self._upload = None
            return self._refuse(peer, link, M.MAV_MISSION_ERROR, "WPM: wrong mission type",
                                mission_type=msg.mission_type)  # fmt: skip
        expected = len(up.received)
        if msg.seq != expected:
            if self.rules.wrong_seq_nack:
                return [self._ack(peer, link, M.MAV_MISSION_INVALID_SEQUENCE, 0)]
            return []  # the retry timer asks for the expected one again
        try:
            item = MissionItem.from_message(msg)
        except MissionError:
            self._upload = None
            return self._refuse(peer, link, M.MAV_MISSION_ERROR, "WPM: item out of range")
        refusal = self.check_item(item, up.count)
        if refusal is not None:
            self._upload = None
            return self._refuse(peer, link, *refusal)
        up.received.append(item.with_seq(item.seq, current=0))
        if len(up.received) < up.count:
            up.next_retry_s = now + self.rules.request_retry_s
            return [self._request(up)]
        self._upload = None
        self.store(up.received)
        self._last_upload = (peer, item)
        self.counters["uploads"] += 1
        return [self._ack(peer, link, M.MAV_MISSION_ACCEPTED, 0),
                (self.current_message(), None)]  # fmt: skip

    def check_item(self, item: MissionItem, count: int) -> tuple[int, str] | None:
        """(MAV_MISSION_RESULT, STATUSTEXT) refusing ``item`` of a ``count``-item upload,
        or None. Both flavours: fence/rally commands in a mission (ERROR), a DO_JUMP to an
        item that does not exist (ERROR; ArduPilot: also to home). PX4 also: frames it
        does not parse (UNSUPPORTED_FRAME) and commands it does not know or that sit in
        the wrong kind of frame (UNSUPPORTED) (§2, §6)."""
        seq = item.seq
        if item.frame in GLOBAL_FRAMES:
            # A position nobody can fly: refused by both (MAV_MISSION_INVALID_PARAM5_X..7).
            if not abs(item.x) <= 90 * 10**7:
                return M.MAV_MISSION_INVALID_PARAM5_X, f"WPM: item {seq}: latitude out of range"
            if not abs(item.y) <= 180 * 10**7:
                return M.MAV_MISSION_INVALID_PARAM6_Y, f"WPM: item {seq}: longitude out of range"
            if not math.isfinite(item.z):
                return M.MAV_MISSION_INVALID_PARAM7, f"WPM: item {seq}: altitude not finite"
        if item.command in _FENCE_RALLY_COMMANDS:
            return M.MAV_MISSION_ERROR, f"WPM: item {seq}: fence/rally item in a mission"
        if item.command == M.MAV_CMD_DO_JUMP:
            target = item.param1
            lowest = 1 if self.rules.home_at_seq0 else 0
            if not (math.isfinite(target) and target == int(target) and lowest <= target < count):
                return M.MAV_MISSION_ERROR, f"WPM: item {seq}: DO_JUMP target {target:g} invalid"
        if not self.rules.strict:
            return None
        if item.frame in PX4_GLOBAL_FRAMES:
            if item.command in PX4_POSITION_COMMANDS:
                return None
            if item.command in PX4_MISSION_FRAME_COMMANDS:
                return (M.MAV_MISSION_UNSUPPORTED,
                        f"WPM: item {seq}: command {item.command} needs MAV_FRAME_MISSION")
        elif item.frame == M.MAV_FRAME_MISSION:
            if item.command in PX4_MISSION_FRAME_COMMANDS:
                return None
            if item.command in PX4_POSITION_COMMANDS:
                return (M.MAV_MISSION_UNSUPPORTED,
                        f"WPM: item {seq}: command {item.command} needs a global frame")
        else:
            return M.MAV_MISSION_UNSUPPORTED_FRAME, f"WPM: item {seq}: frame {item.frame}"
        return M.MAV_MISSION_UNSUPPORTED, f"WPM: item {seq}: unsupported command {item.command}"

    def _on_request_list(self, msg: MavlinkMessage, peer: tuple[int, int],
                         link: str) -> list[Reply]:  # fmt: skip
        mtype = msg.mission_type
        if mtype != M.MAV_MISSION_TYPE_MISSION:
            return [(M.MAVLink_mission_count_message(*peer, 0, mtype), link)]
        if self._upload is not None:
            return self._refuse(peer, link, self.rules.busy_result, self.rules.busy_text)
        return [(M.MAVLink_mission_count_message(*peer, self.count, mtype), link)]

    def _on_request(self, msg: MavlinkMessage, peer: tuple[int, int], link: str) -> list[Reply]:
        up = self._upload
        if up is not None:
            return self._refuse(peer, link, self.rules.busy_result, self.rules.busy_text)
        if msg.mission_type != M.MAV_MISSION_TYPE_MISSION:
            return [self._ack(peer, link, M.MAV_MISSION_ERROR, msg.mission_type)]
        if not 0 <= msg.seq < self.count:
            return self._refuse(peer, link, M.MAV_MISSION_ERROR,
                                f"WPM: requested item {msg.seq} of {self.count}")  # fmt: skip
        item = self.items[msg.seq]
        frame = item.frame
        if self.rules.int_frames_on_download:
            frame = PX4_INT_FRAMES.get(frame, frame)
        current = int(msg.seq == self.current_seq and self.state != M.MISSION_STATE_NO_MISSION)
        out = MissionItem(item.seq, frame, item.command, current, item.autocontinue,
                          item.param1, item.param2, item.param3, item.param4, item.x, item.y,
                          item.z)  # fmt: skip
        return [(out.to_message(*peer), link)]

    def _on_clear(self, msg: MavlinkMessage, peer: tuple[int, int], link: str) -> list[Reply]:
        mtype = msg.mission_type
        if self._upload is not None:
            if self.rules.strict:  # PX4 ignores it (the client's retry gets the answer)
                return [self._text(M.MAV_SEVERITY_WARNING, "WPM: IGN CLEAR CMD: Busy")]
            return self._refuse(peer, link, M.MAV_MISSION_ERROR, self.rules.busy_text,
                                mission_type=mtype)  # fmt: skip
        if mtype in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_ALL):
            if self.running and not self.rules.clear_while_running:
                return self._refuse(peer, link, M.MAV_MISSION_ERROR,
                                    "Mission clear failed: running", mission_type=mtype)
            self.store(())
            self._last_upload = None
            return [self._ack(peer, link, M.MAV_MISSION_ACCEPTED, mtype),
                    (self.current_message(), None)]  # fmt: skip
        return [self._ack(peer, link, M.MAV_MISSION_ACCEPTED, mtype)]  # no fence/rally: empty

    def _on_client_ack(self, msg: MavlinkMessage, peer: tuple[int, int]) -> list[Reply]:
        up = self._upload
        if up is not None and up.peer == peer and msg.type != M.MAV_MISSION_ACCEPTED:
            self._upload = None  # the client cancelled its upload
        return []  # a download's final ACK ends nothing here: downloads are stateless

    # ---- building replies ----------------------------------------------------------

    def _request(self, up: _Upload) -> Reply:
        seq = len(up.received)
        return (M.MAVLink_mission_request_int_message(*up.peer, seq, 0), up.link)

    def _ack(self, peer: tuple[int, int], link: str, result: int, mission_type: int) -> Reply:
        return (M.MAVLink_mission_ack_message(*peer, result, mission_type), link)

    def _refuse(self, peer: tuple[int, int], link: str, result: int, text: str, *,
                mission_type: int = 0) -> list[Reply]:  # fmt: skip
        self.counters["refused"] += 1
        return [self._ack(peer, link, result, mission_type),
                self._text(M.MAV_SEVERITY_WARNING, text)]  # fmt: skip

    def statustext(self, severity: int, text: str) -> Reply:
        """STATUSTEXT to every link (50 characters)."""
        return self._text(severity, text)

    @staticmethod
    def _text(severity: int, text: str) -> Reply:
        return (M.MAVLink_statustext_message(severity, text.encode("ascii", "replace")[:50]),
                None)


def _crc32(items: Sequence[MissionItem]) -> int:
    """PX4's plan id: a CRC32 over the items (ours covers every field; only its change
    matters to a client). Never 0, which means "no id"."""
    crc = 0
    for item in items:
        crc = zlib.crc32(repr(item._key()).encode(), crc)
    return crc or 1

