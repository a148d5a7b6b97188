"""Composition root of the SITL: vehicle + codecs + UDP endpoints + a clock.

The only module of the SITL that knows about time and sockets. Three ways to run time:

- real time (``speedup`` 1): simulated time follows ``time.monotonic``;
- faster (``speedup`` X > 1, or ``inf`` = as fast as the CPU allows): simulated time is X
  times the wall clock, and every timeout inside the vehicle (heartbeat, offboard loss,
  auto-disarm) runs on simulated time, so behaviour is the same, only sooner;
- lockstep: simulated time moves only when a client asks, by one lockstep period per
  received setpoint or by a step command (see docs/sitl.md), so a closed loop over UDP
  is deterministic and as fast as the link. A heartbeat still goes out every wall
  second while the clock stands still, so clients can find the vehicle.

Physics runs in whole steps in batches between wake-ups; telemetry carries the
simulated time of the step that produced it.
"""

from __future__ import annotations

import asyncio
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from quadlink.io.tcp import TcpServerEndpoint, TcpServerSpec, open_tcp_server
from quadlink.io.udp import (
    PACKED_DATAGRAM_BYTES,
    Address,
    UdpEndpoint,
    UdpEndpointSpec,
    open_endpoint,
    pack_datagrams,
)
from quadlink.mavlink.codec import CodecCounters, MavlinkCodec, SingleFrameFields, mavlink2
from quadlink.mavlink.fastpack import Packed
from quadlink.mavlink.framing import StreamFramer
from quadlink.mavlink.signing import SigningKey, SigningSession
from quadlink.mavlink.tlog import TlogWriter
from sitl.autopilot.setpoints import ATTITUDE_TARGET_WIRE_ORDER
from sitl.autopilot.vehicle import Vehicle

#: Longest wall-clock sleep between wake-ups, so incoming commands never wait long for
#: the physics to catch up and telemetry batches stay small.
MAX_SLEEP_S = 0.01
#: Most simulated time run in one go before yielding to the event loop (speedup inf).
MAX_BATCH_SIM_S = 0.02
#: Lockstep: after answering a datagram, poll its socket this long for the next one
#: before going back to the event loop to sleep. A lockstep client answers within a
#: fraction of a millisecond, and waking a sleeping CPU (a virtual machine's above all)
#: costs more than that; bounded, so an idle vehicle sleeps 2 ms after the last step.
LOCKSTEP_BUSY_WAIT_S = 0.002
#: Longest run of polled datagrams before the event loop gets a turn (other links,
#: signals, the keep-alive heartbeat).
LOCKSTEP_MAX_POLL_S = 0.01
#: ``--speedup X`` counts as fallen behind once simulated time lags X times the wall
#: clock by this many wall seconds (a few batches' worth would be noise).
BEHIND_WARN_S = 0.5
#: Free-running as fast as the CPU allows, telemetry is held back (per link, in order)
#: until ``HOLD_DATAGRAMS`` full datagrams wait or this much wall time passed: on a
#: virtual machine every datagram to a sleeping listener costs the sender ~150-200 µs of
#: waking it (measured here: 8-15 µs back to back, 140-210 µs 0.5 ms apart), more than
#: a 20 ms batch of physics. Replies to a received datagram still go out at once.
HOLD_WALL_S = 0.002
#: ... and at most this many full datagrams per link: sent back to back, only the first
#: of a burst wakes the listener.
HOLD_DATAGRAMS = 8


@dataclass(frozen=True, slots=True)
class RunnerConfig:
    speedup: float = 1.0
    """Simulated seconds per wall second; inf: free-running."""
    lockstep: bool = False
    duration_s: float | None = None
    """Stop after this much simulated time (None: run until stopped)."""
    accept_mavlink1: bool = True
    signing_key: SigningKey | None = None
    """Sign every frame sent and accept only signed ones (PX4's unsigned allowlist aside,
    MAVLink 1 refused); None: unsigned until a SETUP_SIGNING sets a key."""
    signing_link_id: int = 0
    pack_bytes: int = PACKED_DATAGRAM_BYTES
    """Each flush sends a link's frames packed, in order, into datagrams of at most this
    many bytes, as PX4 and ArduPilot fill a datagram per loop iteration; 0: one frame
    per datagram (``--no-pack``)."""

    def __post_init__(self) -> None:
        if not self.speedup > 0.0:
            raise ValueError("speedup must be > 0")


class Link:
    """One endpoint with its own codec (MAVLink sequence numbers count per link)."""

    def __init__(self, spec: UdpEndpointSpec | TcpServerSpec, codec: MavlinkCodec) -> None:
        self.spec = spec
        self.codec = codec
        self.endpoint: UdpEndpoint | TcpServerEndpoint | None = None
        self.encode_errors = 0
        """Messages pymavlink refused to pack (a field out of range): a vehicle bug, counted
        so that it never stops the vehicle."""

    @property
    def name(self) -> str:
        return self.spec.name

    def send(self, message) -> None:  # noqa: ANN001 - a pymavlink message
        data = self.encode(message)
        if data is not None:
            self.transmit(data)

    def frame(self, message, framed_elsewhere: bool = False) -> bytes | None:  # noqa: ANN001
        """``encode`` for a link known to have listeners (``Runner.flush`` asked)."""
        try:
            if type(message) is Packed:
                return self.codec.encode_packed(message)
            return self.codec.encode(message, framed_elsewhere=framed_elsewhere)
        except Exception:  # noqa: BLE001 - struct.error and friends from pymavlink
            self.encode_errors += 1
        return None

    def encode(self, message, framed_elsewhere: bool = False) -> bytes | None:  # noqa: ANN001
        """The frame for ``message``, or None if nobody is listening or pymavlink refuses
        it (then no sequence number is used, as before)."""
        if self.endpoint is not None and self.endpoint.destinations():
            return self.frame(message, framed_elsewhere)
        return None

    def transmit(self, data: bytes) -> None:
        if self.endpoint is not None:
            self.endpoint.send(data)


async def open_link_endpoint(
    spec: UdpEndpointSpec | TcpServerSpec, on_data: Callable[[str, bytes, Address], None]
) -> UdpEndpoint | TcpServerEndpoint:
    """A UDP endpoint, or a TCP server (ArduPilot SITL's SERIALn ports) whose stream is
    cut into whole MAVLink frames per connection, so the codec sees what a datagram has."""
    if isinstance(spec, TcpServerSpec):
        return await open_tcp_server(spec, on_data, framer=lambda: StreamFramer().feed)
    return await open_endpoint(spec, on_data)


class Runner:
    """Drives one ``Vehicle`` over UDP links (and TCP servers, ``open_link_endpoint``)."""

    def __init__(
        self,
        vehicle: Vehicle,
        specs: Sequence[UdpEndpointSpec | TcpServerSpec],
        config: RunnerConfig,
        clock: Callable[[], float] = time.monotonic,
        tlog: TlogWriter | None = None,
        warn: Callable[[str], None] = lambda line: None,
    ) -> None:
        self.vehicle = vehicle
        self._warn = warn
        """Told once, in one line, when ``--speedup X`` falls behind."""
        self._behind_warned = False
        self.config = config
        self.tlog = tlog
        """Records every message in and out (each outgoing one once, whatever the number
        of links), stamped with the boot wall time plus the vehicle's clock, so a lockstep
        or sped-up session replays at the pace the vehicle lived it."""
        self._clock = clock
        sysid, compid = vehicle.config.system_id, vehicle.config.component_id
        self.links = [Link(spec, MavlinkCodec(sysid, compid,
                                              accept_mavlink1=config.accept_mavlink1))
                      for spec in specs]  # fmt: skip
        self._by_name = {link.name: link for link in self.links}
        if len(self._by_name) != len(self.links):
            raise ValueError("link names must be unique")
        vehicle.name_links([link.name for link in self.links], packed=True)
        self.signing: SigningSession | None = None
        """Shared by every link, so a frame captured on one cannot be replayed on another."""
        self._signing_rejected = 0
        """Refused frames from sessions that were replaced (key rotation, disable)."""
        self.handler_errors = 0
        """Messages whose handler raised (a vehicle bug: reported, never fatal)."""
        if config.signing_key is not None:
            self._set_signing(config.signing_key, 0)
        self._pending: dict[Link, list[bytes]] = {link: [] for link in self.links}
        """Each link's encoded frames not sent yet (``flush(hold=True)``), in order."""
        self._send_order: dict[Link | None, tuple[Link, ...]] = {
            first: (first, *(link for link in self.links if link is not first))
            for first in self.links}  # fmt: skip
        """The order ``flush(first=...)`` sends the links' datagrams in."""
        self._send_order[None] = tuple(self.links)
        self._held_count = 0
        self._held_since = 0.0
        self._stop = asyncio.Event()
        self._wall0 = 0.0
        self._sim0 = 0.0
        self._polling = False
        self._attitude_values = attitude_target_values(vehicle)
        """How this runner reads a datagram that is one SET_ATTITUDE_TARGET (a lockstep
        step's input): straight from the payload's bytes, when the vehicle takes it as
        values and the dialect's wire order is the one it reads; None: as a message."""

    # --- life cycle ---

    async def open(self) -> None:
        """Bind every endpoint; OSError if one cannot be bound (others are closed)."""
        try:
            for link in self.links:
                link.endpoint = await open_link_endpoint(link.spec, self._on_datagram)
        except OSError:
            self.close()
            raise

    def close(self) -> None:
        for link in self.links:
            if link.endpoint is not None:
                link.endpoint.close()

    def stop(self) -> None:
        self._stop.set()

    def ready_line(self) -> str:
        parts = ["READY", f"sysid={self.vehicle.config.system_id}"]
        for link in self.links:
            assert link.endpoint is not None
            parts.append(link.spec.describe(link.endpoint.local_port))
        speed = "max" if math.isinf(self.config.speedup) else f"{self.config.speedup:g}"
        signing = "off" if self.signing is None else self.signing.key.fingerprint
        vehicle = self.vehicle.config
        parts += [f"speedup={speed}", f"lockstep={'on' if self.config.lockstep else 'off'}",
                  f"physics_hz={vehicle.physics_rate_hz:g}", f"signing={signing}",
                  f"world={self.vehicle.world.world.name}",
                  "wind=" + ",".join(f"{v:g}" for v in self.vehicle.world.world.wind.mean_ned_m_s),
                  f"seed={vehicle.world_seed}",
                  f"controller={vehicle.controller}"]  # fmt: skip
        return " ".join(parts)

    def counters(self) -> CodecCounters:
        total = CodecCounters()
        for link in self.links:
            c = link.codec.counters
            for name in ("datagrams", "messages", "bad_prefix", "bad_crc", "unknown_id",
                         "truncated", "mavlink1_rejected", "signature_rejected",
                         "sent"):  # fmt: skip
                setattr(total, name, getattr(total, name) + getattr(c, name))
        return total

    def summary_line(self) -> str:
        c = self.counters()
        line = (
            f"STOPPED t_sim={self.vehicle.now_s:.3f} rx_datagrams={c.datagrams} "
            f"rx_messages={c.messages} dropped={c.dropped} bad_prefix={c.bad_prefix} "
            f"bad_crc={c.bad_crc} unknown_id={c.unknown_id} truncated={c.truncated} "
            f"mavlink1_rejected={c.mavlink1_rejected} tx_messages={c.sent} "
            f"encode_errors={sum(link.encode_errors for link in self.links)} "
            f"handler_errors={self.handler_errors} "
            f"bad_setpoints={self.vehicle.counters['bad_setpoint']} "
            f"speedup_achieved={self.achieved_speedup():.2f}"
        )
        s = self.signing
        if s is not None:
            line += (
                f" signing=on key={s.key.fingerprint} signed_ok={s.counters.good} "
                f"unsigned_rejected={s.counters.unsigned_rejected} "
                f"bad_signature={s.counters.bad_signature} replayed={s.counters.replayed}"
            )
        return line

    # --- signing ---

    def _set_signing(self, key: SigningKey | None, initial_timestamp: int) -> None:
        """One new session for every link (or none): a rotated key starts fresh streams."""
        if self.signing is not None:
            self._signing_rejected += self.signing.counters.rejected
        self.signing = None if key is None else SigningSession(
            key, now_unix_s=time.time(), link_id=self.config.signing_link_id,
            initial_timestamp=initial_timestamp,
        )  # fmt: skip
        for link in self.links:
            link.codec.set_signing(self.signing)

    def _apply_signing_change(self) -> None:
        change = self.vehicle.take_signing_change()
        if change is not None:
            key = None if change.key is None else SigningKey(change.key)
            self._set_signing(key, change.initial_timestamp)

    # --- time ---

    def start_clock(self, wall0_s: float) -> None:
        """Simulated time starts now, at wall time ``wall0_s``: for a driver that runs its
        own loop (sitl/fleet.py: many vehicles on one clock) instead of ``run()``."""
        self._wall0 = wall0_s
        self._sim0 = self.vehicle.now_s

    def _sim_target(self) -> float:
        return self._sim0 + (self._clock() - self._wall0) * self.config.speedup

    def achieved_speedup(self) -> float:
        """Simulated seconds per wall second since ``run()`` began (NaN before)."""
        wall = self._clock() - self._wall0
        return (self.vehicle.now_s - self._sim0) / wall if wall > 0.0 else math.nan

    def _check_pace(self) -> None:
        """``--speedup X``: warn once when simulated time lags X times the wall clock by
        ``BEHIND_WARN_S`` (the machine cannot hold X); catching up continues as before."""
        speedup = self.config.speedup
        if self._behind_warned or self.config.lockstep or math.isinf(speedup):
            return
        lag_wall_s = (self._sim_target() - self.vehicle.now_s) / speedup
        if self.config.duration_s is not None and self.vehicle.now_s >= self.config.duration_s:
            return
        if lag_wall_s > BEHIND_WARN_S:
            self._behind_warned = True
            self._warn(f"--speedup {speedup:g} falls behind: {self.achieved_speedup():.1f}x so "
                       f"far, {lag_wall_s:.1f} s behind the wall clock (this machine cannot "
                       "hold it)")  # fmt: skip

    def _catch_up(self) -> None:
        """Free-running modes: bring simulated time up to the wall clock's."""
        if not self.config.lockstep:
            target = self._sim_target()
            if self.config.duration_s is not None:
                target = min(target, self.config.duration_s)
            speedup = self.config.speedup
            batch = MAX_BATCH_SIM_S * (1.0 if math.isinf(speedup) else max(1.0, speedup))
            self.vehicle.advance_to(min(target, self.vehicle.now_s + batch))

    # --- I/O ---

    def _on_datagram(self, name: str, data: bytes, addr: Address) -> None:
        self._handle_datagram(name, data)
        if self.config.lockstep and not self._polling:
            self._poll_for_next(name)

    def _poll_for_next(self, name: str) -> None:
        """Lockstep: handle the datagrams that follow on this link while they come within
        ``LOCKSTEP_BUSY_WAIT_S`` of each other (each one through ``_on_datagram``, as from
        the event loop), for at most ``LOCKSTEP_MAX_POLL_S``."""
        endpoint = self._by_name[name].endpoint
        if endpoint is None:
            return
        self._polling = True
        try:
            now = time.perf_counter()
            give_up, slice_end = now + LOCKSTEP_BUSY_WAIT_S, now + LOCKSTEP_MAX_POLL_S
            while now < give_up and now < slice_end and not self._stop.is_set():
                got = endpoint.receive_waiting()
                if not got:
                    os.sched_yield()  # the client may share this CPU: let it run
                now = time.perf_counter()
                if got:
                    give_up = now + LOCKSTEP_BUSY_WAIT_S
        finally:
            self._polling = False

    def _handle_datagram(self, name: str, data: bytes) -> None:
        link = self._by_name[name]
        if self._attitude_values is not None and self.tlog is None:
            # A lockstep client's setpoint, one frame a datagram: its values, no object.
            found = link.codec.decode_values(data, self._attitude_values)
            if found is not None:
                self._catch_up()
                try:
                    self.vehicle.receive_attitude_target_values(*found, name)
                except Exception as exc:  # noqa: BLE001 - as for a decoded message
                    self._handler_failed("SET_ATTITUDE_TARGET", exc)
                self._answer(link)
                return
        messages = link.codec.decode(data)
        if self.signing is not None and link.codec.counters.signature_rejected:
            self.vehicle.note_signing_rejections(
                self._signing_rejected + self.signing.counters.rejected
            )
        if not messages:
            if self.signing is not None:
                self.flush()  # a refusal notice
            return
        self._catch_up()
        vehicle = self.vehicle
        for message in messages:
            if self.tlog is not None:
                self.tlog.write(message, self._tlog_stamp())
            try:
                vehicle.receive(message, name)
            except Exception as exc:  # noqa: BLE001 - one bad message must not stop the vehicle
                self._handler_failed(message.get_type(), exc)
            if self.config.lockstep:
                self._step_as_asked()
        self._apply_signing_change()
        self.flush(first=link)

    def _answer(self, link: Link) -> None:
        """After the one message of a datagram: its lockstep step, then every reply (the
        asking link's first)."""
        if self.config.lockstep:
            self._step_as_asked()
        self._apply_signing_change()
        self.flush(first=link)

    def _step_as_asked(self) -> None:
        """Lockstep: run the simulated time the message just handled granted."""
        vehicle = self.vehicle
        request = vehicle.take_lockstep_request_s()
        if request > 0.0:
            vehicle.advance_to(vehicle.now_s + request)

    def _handler_failed(self, kind: str, exc: Exception) -> None:
        self.handler_errors += 1
        self.vehicle.statustext(4, f"error handling {kind}: {type(exc).__name__}")

    def _tlog_stamp(self) -> float:
        return self.vehicle.config.boot_unix_time_s + self.vehicle.now_s

    def flush(self, hold: bool = False, first: Link | None = None) -> None:
        """Send everything the vehicle has queued: all frames are encoded first, then sent
        back to back, each link's packed into as few datagrams as ``pack_bytes`` allows
        (in order; a frame is never split), so a lockstep client finds a step's telemetry
        in one datagram and wakes once per step. ``hold`` (packing only): keep them until
        a link has ``HOLD_DATAGRAMS`` full datagrams' worth or ``HOLD_WALL_S`` passed.
        ``first``: the link whose datagram answers the one just handled goes out before
        the others' (a lockstep client waits for it; a GCS link's send is ~10 µs here)."""
        outgoing = self.vehicle.drain()
        pending = self._pending
        if not outgoing and not self._held_count:
            return
        if hold and not self._held_count:  # only a holding flush reads it
            self._held_since = self._clock()
        links, by_name, tlog = self.links, self._by_name, self.tlog
        # Who listens, once per flush: a link nobody listens on frames nothing (no
        # sequence number used).
        listening = [link for link in links
                     if link.endpoint is not None and link.endpoint.destinations()]  # fmt: skip
        count = 0
        # One message the vehicle sent to several links (one entry each) is recorded once
        # and its payload framed once.
        last_message: object = None
        recorded = framed = False
        for message, target in outgoing:
            if target is None:
                targets: Sequence[Link] = listening
            else:
                link = by_name.get(target)
                if link is None or link not in listening:
                    continue
                targets = (link,)
            if message is not last_message:
                last_message, recorded, framed = message, tlog is None, False
            for link in targets:
                data = link.frame(message, framed)
                if data is None:
                    continue
                framed = True
                pending[link].append(data)
                count += 1
                if not recorded:  # the frame just packed, as the first link got it
                    tlog.write_frame(data, self._tlog_stamp())  # type: ignore[union-attr]
                    recorded = True
        self._held_count += count
        pack = self.config.pack_bytes
        if (hold and pack > 0 and self._held_count
                and max(sum(map(len, frames)) for frames in pending.values())
                < pack * HOLD_DATAGRAMS
                and self._clock() - self._held_since < HOLD_WALL_S):  # fmt: skip
            return
        self._held_count = 0
        for link in self._send_order[first]:
            frames = pending[link]
            if not frames:
                continue
            if pack <= 0:
                for data in frames:
                    link.transmit(data)
            elif len(frames) == 1:
                link.transmit(frames[0])
            else:
                joined = b"".join(frames)  # a lockstep step's telemetry: one datagram
                if len(joined) <= pack:
                    link.transmit(joined)
                else:
                    for datagram in pack_datagrams(frames, pack):
                        link.transmit(datagram)
            frames.clear()

    async def run(self) -> None:
        """Run until ``stop()`` (or ``duration_s`` of simulated time)."""
        self._wall0 = self._clock()
        self._sim0 = self.vehicle.now_s
        vehicle = self.vehicle
        self.flush()
        if self.config.lockstep:
            await self._run_lockstep()
            return
        speedup = self.config.speedup
        while not self._stop.is_set():
            self._catch_up()
            self.flush(hold=math.isinf(speedup))
            self._check_pace()
            if (
                self.config.duration_s is not None
                and vehicle.now_s >= self.config.duration_s - 1e-9
            ):
                break
            if math.isinf(speedup):
                await asyncio.sleep(0)
                continue
            wake_sim = min(vehicle.next_deadline_s(), vehicle.now_s + MAX_SLEEP_S * speedup)
            delay = (wake_sim - self._sim0) / speedup - (self._clock() - self._wall0)
            await asyncio.sleep(min(max(delay, 0.0), MAX_SLEEP_S))
        self.flush()  # whatever was held back

    async def _run_lockstep(self) -> None:
        vehicle = self.vehicle
        last_sim = vehicle.now_s
        while not self._stop.is_set():
            try:
                await asyncio.wait_for(self._stop.wait(), timeout=1.0)
            except TimeoutError:
                pass
            if vehicle.now_s - last_sim < 1.0:
                # The clock stood (nearly) still for a wall second: keep the link alive.
                vehicle.emit_heartbeat()
                self.flush()
            last_sim = vehicle.now_s
            if self.config.duration_s is not None and vehicle.now_s >= self.config.duration_s:
                break


def attitude_target_values(vehicle: Vehicle) -> SingleFrameFields | None:
    """The decoder of SET_ATTITUDE_TARGET payloads for ``vehicle``, or None when it must
    be handed the message object (a face handles it, the dialect's fields differ)."""
    cls = mavlink2.MAVLink_set_attitude_target_message
    fields = SingleFrameFields(cls)
    wire = list(zip(cls.ordered_fieldnames, cls.lengths, strict=True))
    if (not vehicle.takes_attitude_target_values or not fields.enabled
            or wire != list(ATTITUDE_TARGET_WIRE_ORDER)):  # fmt: skip
        return None
    return fields


class Servable(Protocol):
    """What ``serve`` drives: a ``Runner`` or a ``FleetRunner`` (sitl/fleet.py)."""

    async def open(self) -> None: ...
    def stop(self) -> None: ...
    def ready_line(self) -> str: ...
    async def run(self) -> None: ...
    def close(self) -> None: ...
    def summary_line(self) -> str: ...


async def serve(server: Servable, after_close: Callable[[], None] | None = None) -> int:
    """Bind, print READY, run until stopped (SIGINT/SIGTERM stop it cleanly), print
    STOPPED: the exit status (1 when a port cannot be bound, one line on stderr)."""
    try:
        await server.open()
    except OSError as exc:
        print(f"quadlink sitl: cannot bind: {exc.strerror or exc}", file=sys.stderr)
        return 1
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, server.stop)
    print(server.ready_line(), flush=True)
    try:
        await server.run()
    finally:
        server.close()
        if after_close is not None:
            after_close()
        print(server.summary_line(), flush=True)
    return 0
