"""Which telemetry message is due when: a stream scheduler on simulated time.

Streams are message ids with an interval. The scheduler knows nothing of messages'
contents or of sockets: the vehicle asks ``due(now_s)`` once per physics step and builds
the messages it is told to. Deadlines advance by whole intervals from the stream's
start, so a 250 Hz stream is exactly 250 messages per simulated second whatever the
step size divides, and a late caller gets one message, not a burst.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from quadlink.mavlink.codec import mavlink2

#: PX4 runs one mavlink instance per link, each in its own mode, and each mode has its
#: own default rates: ``streams_mode_onboard`` / ``streams_mode_normal`` in PX4-Autopilot
#: src/modules/mavlink/mavlink_main.cpp (``configure_streams_to_default``; read at commit
#: 002d0ab4fd6a). The SITL's PX4 face gives the API link (udp 14540, ``-m onboard`` in
#: ROMFS px4-rc.mavlink) ONBOARD's rates and every other link (the GCS's udp 14550 is
#: ``-m normal``; ``mavlink start`` without ``-m`` is normal too) NORMAL's.
#: HEARTBEAT is not in those tables: every instance sends it at 1 Hz.

#: MAVLINK_MODE_ONBOARD, which is what MAVSDK expects unprompted. Where quadlink differs:
#: GPS_RAW_INT is "unlimited" in PX4 (every GPS sample) and 5 Hz here; VFR_HUD is 4 Hz
#: (PX4: 10), as when one schedule served every link, so the API link's load stays the
#: 372 messages per simulated second the benchmarks are set against; ACTUATOR_OUTPUT_STATUS
#: (rotor speeds) is quadlink's own.
PX4_ONBOARD_RATES_HZ: Mapping[int, float] = {
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE: 100.0,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
    mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
    mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    mavlink2.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 10.0,
    mavlink2.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 10.0,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
    mavlink2.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    # The HOSMC's sliding variables, one NAMED_VALUE_FLOAT per tick in turn (S_Z, S_PHI,
    # S_THE, S_PSI): 40 Hz here is PX4 ONBOARD's NAMED_VALUE_FLOAT 10 Hz for each.
    mavlink2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 40.0,
}

#: MAVLINK_MODE_NORMAL (a GCS's link): what PX4's table gives the messages this vehicle
#: streams; HIGHRES_IMU, SYSTEM_TIME and ACTUATOR_OUTPUT_STATUS are not in it (off until
#: asked for). NAMED_VALUE_FLOAT: NORMAL's 1 Hz for each sliding variable.
PX4_NORMAL_RATES_HZ: Mapping[int, float] = {
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE: 15.0,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
    mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    mavlink2.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 1.0,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE_TARGET: 2.0,
    mavlink2.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    mavlink2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 4.0,
}

#: The API link's rates: what a vehicle with no links named (an in-process test) streams
#: to every link, and what the benchmarks count per vehicle.
DEFAULT_RATES_HZ: Mapping[int, float] = PX4_ONBOARD_RATES_HZ

#: A message is due once ``now + DUE_TOLERANCE_S`` reaches its deadline: float steps of
#: 1 ms must not make a 4 ms stream slip by a step now and then.
DUE_TOLERANCE_S = 1e-9

#: SET_MESSAGE_INTERVAL's special values (common.xml MAV_CMD_SET_MESSAGE_INTERVAL).
INTERVAL_DISABLE_US = -1
INTERVAL_DEFAULT_US = 0


@dataclass(slots=True)
class _Stream:
    interval_s: float  # inf: disabled
    next_due_s: float


class StreamScheduler:
    """Intervals and deadlines of the streamed messages, all in simulated seconds."""

    def __init__(
        self,
        streamable: Iterable[int],
        defaults_hz: Mapping[int, float] = DEFAULT_RATES_HZ,
        *,
        max_rate_hz: float = 1000.0,
        now_s: float = 0.0,
    ) -> None:
        self.streamable = frozenset(streamable)
        """Ids the vehicle can build, streamed by default or not."""
        self.max_rate_hz = max_rate_hz
        """The physics rate: no stream can be faster than one message per step."""
        self._defaults = {m: r for m, r in defaults_hz.items() if m in self.streamable}
        self._streams: dict[int, _Stream] = {}
        self._queue: list[tuple[float, int]] = []
        """(next_due_s, msg_id) of every enabled stream, a heap: ``due`` looks at the
        streams due, not at all of them."""
        self._started = False
        # Sorted: at equal deadlines HEARTBEAT (id 0) goes first, as a client expects.
        for msg_id in sorted(self.streamable):
            self._streams[msg_id] = _Stream(math.inf, math.inf)
            self.set_rate_hz(msg_id, self._defaults.get(msg_id, 0.0), now_s)
        self._started = True
        self._earliest = self._compute_earliest()

    def _compute_earliest(self) -> float:
        """The next deadline, after a rate change: the heap made afresh."""
        self._queue = [(s.next_due_s, msg_id) for msg_id, s in self._streams.items()
                       if s.next_due_s < math.inf]  # fmt: skip
        heapq.heapify(self._queue)
        return self._queue[0][0] if self._queue else math.inf

    @property
    def next_due_s(self) -> float:
        """When the next message is due (inf if nothing streams)."""
        return self._earliest

    def default_rate_hz(self, msg_id: int) -> float:
        return self._defaults.get(msg_id, 0.0)

    def rate_hz(self, msg_id: int) -> float:
        stream = self._streams.get(msg_id)
        if stream is None or math.isinf(stream.interval_s):
            return 0.0
        return 1.0 / stream.interval_s

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL's encoding: -1 disabled, else microseconds."""
        rate = self.rate_hz(msg_id)
        return INTERVAL_DISABLE_US if rate <= 0.0 else round(1e6 / rate)

    def set_rate_hz(self, msg_id: int, rate_hz: float, now_s: float) -> float:
        """Stream at ``rate_hz`` (0 stops it), capped at ``max_rate_hz``; returns the rate
        in force. The first message is due one interval after ``now_s``, so the stamps of a
        changed stream are evenly spaced from the start (at start-up every stream is due
        at once: a client sees the vehicle immediately)."""
        stream = self._streams[msg_id]
        if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
            stream.interval_s = math.inf
            stream.next_due_s = math.inf
            rate = 0.0
        else:
            rate = min(rate_hz, self.max_rate_hz)
            stream.interval_s = 1.0 / rate
            stream.next_due_s = now_s + (stream.interval_s if self._started else 0.0)
        self._earliest = self._compute_earliest()
        return rate

    def set_interval_us(self, msg_id: int, interval_us: float, now_s: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics; False for a message this vehicle cannot stream."""
        if msg_id not in self._streams:
            return False
        if interval_us == INTERVAL_DEFAULT_US:
            self.set_rate_hz(msg_id, self.default_rate_hz(msg_id), now_s)
        elif interval_us < 0:
            self.set_rate_hz(msg_id, 0.0, now_s)
        else:
            self.set_rate_hz(msg_id, 1e6 / interval_us, now_s)
        return True

    def due(self, now_s: float) -> list[int]:
        """Ids due at ``now_s`` (each at most once), deadlines advanced past ``now_s``.

        Deadlines are compared with a tolerance of a microsecond so float steps of 1 ms
        do not make a 4 ms stream slip by a step now and then.
        """
        limit = now_s + DUE_TOLERANCE_S
        if limit < self._earliest:
            return []
        queue = self._queue
        out: list[int] = []
        while queue and queue[0][0] <= limit:
            out.append(heapq.heappop(queue)[1])
        streams = self._streams
        for msg_id in out:
            stream = streams[msg_id]
            stream.next_due_s += stream.interval_s
            if stream.next_due_s <= limit:
                # Fell behind by more than an interval (a stalled caller): skip ahead.
                stream.next_due_s = now_s + stream.interval_s
            heapq.heappush(queue, (stream.next_due_s, msg_id))
        out.sort()
        self._earliest = queue[0][0] if queue else math.inf
        return out


#: The link name of a schedule that serves every link (a vehicle whose links were never
#: named: in-process tests).
EVERY_LINK = None


class LinkStreams:
    """One ``StreamScheduler`` per link, as PX4 runs one mavlink instance per link and
    ArduPilot keeps SRn_ rates per serial port: SET_MESSAGE_INTERVAL acts on the link it
    came on. Until ``set_links`` names the links, one schedule serves every link
    (``EVERY_LINK``). ``due`` says, per message due, on which links, so a message is built
    once per tick whatever the number of links it goes to."""

    def __init__(
        self,
        streamable: Iterable[int],
        defaults_hz: Mapping[int, float] = DEFAULT_RATES_HZ,
        *,
        max_rate_hz: float = 1000.0,
        now_s: float = 0.0,
    ) -> None:
        self.streamable = frozenset(streamable)
        self.max_rate_hz = max_rate_hz
        self._links: dict[str | None, StreamScheduler] = {
            EVERY_LINK: StreamScheduler(self.streamable, defaults_hz, max_rate_hz=max_rate_hz,
                                        now_s=now_s)}  # fmt: skip
        self._earliest = self._links[EVERY_LINK].next_due_s

    def set_links(self, defaults_by_link: Mapping[str, Mapping[int, float]],
                  now_s: float) -> None:  # fmt: skip
        """Name the links, each with its default rates; every stream of each starts due
        now (a client sees the vehicle at once). Replaces the every-link schedule."""
        self._links = {name: StreamScheduler(self.streamable, defaults,
                                             max_rate_hz=self.max_rate_hz, now_s=now_s)
                       for name, defaults in defaults_by_link.items()}  # fmt: skip
        if not self._links:
            self._links[EVERY_LINK] = StreamScheduler(self.streamable,
                                                      max_rate_hz=self.max_rate_hz,
                                                      now_s=now_s)  # fmt: skip
        self.changed()

    @property
    def links(self) -> tuple[str | None, ...]:
        return tuple(self._links)

    def of(self, link: str | None) -> StreamScheduler:
        """The schedule of ``link``: the every-link one while links are not named (or for
        a link name this vehicle does not know, the first link's)."""
        found = self._links.get(link)
        if found is None:
            found = next(iter(self._links.values()))
        return found

    def schedules(self) -> list[tuple[str | None, StreamScheduler]]:
        return list(self._links.items())

    def changed(self) -> None:
        """A schedule's rate changed (through ``of``): recompute the next deadline."""
        self._earliest = min(s.next_due_s for s in self._links.values())

    # The every-link (or first link's) view, for callers that judge one schedule.
    def rate_hz(self, msg_id: int, link: str | None = EVERY_LINK) -> float:
        return self.of(link).rate_hz(msg_id)

    def interval_us(self, msg_id: int, link: str | None = EVERY_LINK) -> int:
        return self.of(link).interval_us(msg_id)

    def set_rate_hz(self, msg_id: int, rate_hz: float, now_s: float,
                    link: str | None = EVERY_LINK) -> float:  # fmt: skip
        rate = self.of(link).set_rate_hz(msg_id, rate_hz, now_s)
        self.changed()
        return rate

    def set_rate_everywhere(self, msg_id: int, rate_hz: float, now_s: float) -> None:
        for schedule in self._links.values():
            schedule.set_rate_hz(msg_id, rate_hz, now_s)
        self.changed()

    def set_interval_us(self, msg_id: int, interval_us: float, now_s: float,
                        link: str | None = EVERY_LINK) -> bool:  # fmt: skip
        ok = self.of(link).set_interval_us(msg_id, interval_us, now_s)
        self.changed()
        return ok

    @property
    def next_due_s(self) -> float:
        return self._earliest

    def due(self, now_s: float) -> list[tuple[int, list[str | None]]]:
        """(message id, the links it is due on) at ``now_s``, by message id."""
        if now_s + DUE_TOLERANCE_S < self._earliest:
            return []
        links = self._links
        if len(links) == 1:
            (name, schedule), = links.items()
            out1 = [(msg_id, [name]) for msg_id in schedule.due(now_s)]
            self._earliest = schedule.next_due_s
            return out1
        found: list[tuple[str | None, list[int]]] = []
        earliest = math.inf
        limit = now_s + DUE_TOLERANCE_S
        for name, schedule in links.items():
            if limit >= schedule._earliest:  # ``due`` would say [] otherwise
                ids = schedule.due(now_s)
                if ids:
                    found.append((name, ids))
            if schedule._earliest < earliest:
                earliest = schedule._earliest
        self._earliest = earliest
        if len(found) == 1:  # the usual case: one link's streams are due
            name, ids = found[0]
            return [(msg_id, [name]) for msg_id in ids]
        by_id: dict[int, list[str | None]] = {}
        for name, ids in found:
            for msg_id in ids:
                by_id.setdefault(msg_id, []).append(name)
        return sorted(by_id.items())
