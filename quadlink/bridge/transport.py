"""The bridge's I/O: one MAVLink link, one Zenoh session, two threads between them.

Thread model (zenoh-python forbids calling Zenoh, or blocking, inside its callbacks):

* the *uplink* thread (the caller of ``Bridge.run``) reads the MAVLink link and
  publishes raw frames, decoded JSON and liveliness tokens;
* Zenoh callbacks on ``<prefix>/in`` and ``<prefix>/raw/in`` only append the sample to a
  bounded drop-oldest queue;
* the *downlink* thread drains that queue, turns JSON into frames, and writes the link.

Nothing here grows without bound: the inbound queue drops its oldest entry (counted),
the UDP peer list forgets its oldest peer, the publisher cache is capped.
"""

from __future__ import annotations

import collections
import os
import re
import select
import socket
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, TypeVar

import zenoh

from quadlink.bridge.config import DEFAULT_ENDPOINT, ZenohOptions, zenoh_settings
from quadlink.bridge.frame_json import FrameJson, FrameValues
from quadlink.bridge.keys import (
    JsonMapper,
    KeySpace,
    MavlinkMessage,
    PayloadError,
    encode_frame,
    mavlink2,
)
from quadlink.bridge.vehicles import VehicleTracker
from quadlink.io.peers import Address, PeerTable
from quadlink.mavlink.codec import MavlinkCodec, SingleFrameFields
from quadlink.mavlink.endpoints import Endpoint, parse_endpoint
from quadlink.mavlink.signing import SigningKey, SigningSession, carries_signing_key
from quadlink.mavlink.tlog import TlogWriter

T = TypeVar("T")
Datagram = tuple[list[bytes], Sequence[MavlinkMessage | FrameValues]]
"""What the link read: (raw samples to forward, decoded messages; a frame of an id in
``UdpLink.value_fields`` as its values alone)."""

#: Largest UDP payload we read (MAVLink 2 frames are at most 280 bytes; be generous).
_UDP_MAX = 65535
#: Receive buffer asked for: about 4000 small datagrams on Linux.
_RCVBUF = 4 * 1024 * 1024
#: Datagrams the uplink reads before it publishes what they hold (only those already
#: queued: at a telemetry rate that is one). 32 TIMESYNC-sized messages make ~96 samples,
#: ~10 KB, well inside one 64 KB Zenoh batch; building them takes ~0.3 ms.
UPLINK_BATCH = 32
#: The bridge's session, unless its config file says otherwise: room for 16 batches
#: (64 KB each, ~1 MB) of data-priority samples instead of Zenoh's 2. The uplink puts a
#: read's samples back to back (``UPLINK_BATCH``); on a loaded machine Zenoh's transmit
#: thread can wait tens of ms for a core, and with 2 batches the DROP publishers then
#: lost a burst's samples (1016 of 4000 in one run at load 5). 1 MB is ~100 ms of a
#: 30 000 msg/s burst; a subscriber slower than that still loses samples, not the bridge.
BRIDGE_SESSION_DEFAULTS: tuple[tuple[str, str], ...] = (
    ("transport/link/tx/queue/size/data", "16"),
)
#: Added to the nice value of Zenoh's transmit threads (``tx-N``) in the bridge's process.
#: A put wakes the transmit thread when it is parked; at the same priority as the uplink,
#: the woken thread preempted it at once, wrote the one or two samples queued so far and
#: parked again: 0.6 wake-ups (eventfd writes) per message, ~10 us of its CPU and ~5 us
#: more of the uplink's. Niced by 5 it no longer preempts the uplink on every put and
#: writes what a read's puts queued: 0.2 wake-ups and ~4 us per message (by 10: 0.02 and
#: 1 us, but a tenth of a core's share when the machine is busy: latency). Linux only.
TX_THREAD_NICE = 5
#: Peers a ``udpin`` link keeps: a whole ``quadlink sitl --count 1000`` fleet.
MAX_UDP_PEERS = 1024


class BridgeError(Exception):
    """A link or session that cannot be opened; str() is one line for the user."""


class DropOldestQueue(Generic[T]):
    """A bounded FIFO for handing samples from Zenoh's threads to ours.

    ``put`` never blocks (safe inside a Zenoh callback): when full, the oldest item is
    dropped and counted, so a slow consumer loses stale data rather than stalling Zenoh.
    """

    def __init__(self, maxlen: int) -> None:
        if maxlen < 1:
            raise ValueError("queue size must be >= 1")
        self._items: collections.deque[T] = collections.deque()
        self._maxlen = maxlen
        self._cond = threading.Condition()
        self.dropped = 0

    def put(self, item: T) -> None:
        with self._cond:
            if len(self._items) >= self._maxlen:
                self._items.popleft()
                self.dropped += 1
            self._items.append(item)
            self._cond.notify()

    def get(self, timeout_s: float) -> T | None:
        """The oldest item, or None after ``timeout_s`` with nothing queued."""
        with self._cond:
            if not self._items and not self._cond.wait_for(lambda: bool(self._items), timeout_s):
                return None
            return self._items.popleft()

    def __len__(self) -> int:
        return len(self._items)


def open_session(options: ZenohOptions,
                 defaults: Sequence[tuple[str, str]] = ()) -> zenoh.Session:  # fmt: skip
    """A Zenoh session from options (config file first, explicit options on top).

    ``defaults``: (key, JSON5 value) pairs applied only where the config still holds
    Zenoh's own default (a config file's choice wins)."""
    try:
        conf = zenoh.Config.from_file(str(options.config_file)) if options.config_file else (
            zenoh.Config())  # fmt: skip
        apply_defaults(conf, defaults)
        for key, value in zenoh_settings(options):
            conf.insert_json5(key, value)
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        where = f" (config {options.config_file})" if options.config_file else ""
        raise BridgeError(f"cannot open the Zenoh session{where}: {_one_line(exc)}") from None
    except OSError as exc:
        raise BridgeError(f"cannot read Zenoh config {options.config_file}: {exc}") from None


def apply_defaults(conf: zenoh.Config, defaults: Sequence[tuple[str, str]]) -> None:
    """Set each (key, JSON5 value) where ``conf`` still holds Zenoh's own default."""
    stock = zenoh.Config()
    for key, value in defaults:
        if conf.get_json(key) == stock.get_json(key):
            conf.insert_json5(key, value)


def nice_transmit_threads(done: set[int], increment: int = TX_THREAD_NICE) -> None:
    """Raise the nice value of this process's Zenoh transmit threads (named ``tx-N``) by
    ``increment``, once each (``done``: the thread ids already seen). Where /proc or
    per-thread priorities are missing, nothing happens."""
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except (OSError, ValueError):
        return
    for tid in tids:
        if tid in done:
            continue
        try:
            with open(f"/proc/self/task/{tid}/comm") as f:
                name = f.read().strip()
        except OSError:
            continue  # ended meanwhile
        if name.startswith("tx-") and name[3:].isdigit():
            done.add(tid)
            try:
                nice = os.getpriority(os.PRIO_PROCESS, tid)
                os.setpriority(os.PRIO_PROCESS, tid, min(19, nice + increment))
            except OSError:
                pass


def _one_line(exc: BaseException) -> str:
    text = re.sub(r" at /\S+", "", " ".join(str(exc).split()))  # drop Rust source paths
    return text[:300] or type(exc).__name__


class UdpLink:
    """A blocking UDP socket speaking to one or more MAVLink peers.

    ``udpin``: bound where a GCS listens; learns its peers from what arrives (up to
    ``max_peers``, oldest forgotten), so one bridge serves a whole fleet. A frame for one
    system (a nonzero ``target_system``) goes to the address that system's frames come
    from; broadcasts, and frames for a system not heard yet, go to every peer (each
    vehicle ignores frames targeted at another).
    ``udpout``: sends to a fixed address first, and answers whoever replies.
    """

    def __init__(self, endpoint: Endpoint, max_peers: int = MAX_UDP_PEERS) -> None:
        self.endpoint = endpoint
        self._by_sysid: dict[int, Address] = {}
        """Where each system's frames last came from (written by ``read``'s thread)."""
        self._last_addr: Address | None = None
        self._router = mavlink2.MAVLink(None)
        """Reads the target of outgoing frames (``send``'s thread only; verifies nothing)."""
        self._router.robust_parsing = True
        self.routed = 0
        """Frames sent to their target system's address alone."""
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            # Room for a telemetry burst while Zenoh is busy (the kernel caps it at rmem_max).
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _RCVBUF)
            if endpoint.kind == "udpin":
                self._sock.bind((endpoint.host, endpoint.port))
                fixed: tuple[Address, ...] = ()
            else:
                self._sock.bind(("0.0.0.0", 0))
                fixed = ((socket.gethostbyname(endpoint.host), endpoint.port),)
        except OSError as exc:
            self._sock.close()
            raise BridgeError(f"cannot open {endpoint}: {exc.strerror or exc}") from None
        self._peers = PeerTable(fixed, max_learned=max_peers)
        self._sock.setblocking(False)  # ``recv`` waits in select, ``send`` never blocks long
        self._codec = MavlinkCodec(255, 190)  # decode only: the ids are never sent
        self.send_errors = 0
        self.value_fields: dict[int, SingleFrameFields] = {}
        """Ids whose unsigned frames ``read`` returns as ``FrameValues``, in a datagram whose
        frames are all of these ids: the caller's ``FrameJson.fields`` (it writes their
        JSON from the values)."""

    def set_signing(self, session: SigningSession) -> None:
        """Verify what the vehicle sends: only fully verified datagrams go on as raw."""
        self._codec.set_signing(session)

    @property
    def local_port(self) -> int:
        return self._sock.getsockname()[1]

    def read(self, timeout_s: float) -> Datagram | None:
        """One datagram as (raw samples, decoded messages), or None after ``timeout_s``.

        The raw sample is the datagram itself, so frames of unknown ids and signatures pass.
        """
        data = self.recv(timeout_s)
        return None if data is None else self._decode(data)

    def read_many(self, timeout_s: float, limit: int) -> list[Datagram]:
        """Up to ``limit`` datagrams as ``read`` gives them: the first waits up to
        ``timeout_s``, the others are only those already queued (none waits)."""
        first = self.read(timeout_s)
        if first is None:
            return []
        out = [first]
        while len(out) < limit:
            data = self._recv_queued()
            if data is None:
                break
            out.append(self._decode(data))
        return out

    def _decode(self, data: bytes) -> Datagram:
        codec = self._codec
        value_fields = self.value_fields
        if len(data) > 9 and (data[7] | data[8] << 8 | data[9] << 16) in value_fields:
            # Whole unsigned frames, every one of an id read as values (one frame, or a
            # packing sender's several), counted as ``decode`` counts them; None (signed,
            # another id among them, a bad CRC, ...): the general way.
            found = codec.decode_frames_values(data, value_fields)
            if found is not None:
                addr = self._last_addr
                if addr is not None:
                    for item in found:
                        self._by_sysid[item[1]] = addr
                return [data], found  # each a FrameValues
        signed = codec.signing is not None
        dropped = codec.counters.dropped if signed else 0  # a sum of counters: only if read
        messages = codec.decode(data)
        addr = self._last_addr
        if addr is not None:
            for msg in messages:
                self._by_sysid[msg.get_srcSystem()] = addr
        if not signed:
            return [data], messages
        verified = messages and codec.counters.dropped == dropped
        return ([data] if verified else []), messages

    @property
    def undecodable(self) -> int:
        return self._codec.counters.dropped

    def recv(self, timeout_s: float) -> bytes | None:
        """One datagram, or None after ``timeout_s``."""
        # Read first, wait only when nothing is there: a socket timeout would poll before
        # every read, and setting one is a system call too (twice per datagram in a burst).
        sock = self._sock
        try:
            data, addr = sock.recvfrom(_UDP_MAX)
        except BlockingIOError:
            try:
                if not select.select((sock,), (), (), timeout_s)[0]:
                    return None
                data, addr = sock.recvfrom(_UDP_MAX)
            except (BlockingIOError, InterruptedError, ValueError):
                return None  # ValueError: closed meanwhile (select on fd -1)
            except OSError:
                return None  # e.g. ICMP port unreachable surfacing on Linux
        except OSError:
            return None  # e.g. ICMP port unreachable surfacing on Linux
        self._learn(addr)
        return data

    def _recv_queued(self) -> bytes | None:
        """A datagram already queued on the socket, else None at once."""
        try:
            data, addr = self._sock.recvfrom(_UDP_MAX)
        except OSError:  # BlockingIOError: none queued; others as in ``recv``
            return None
        self._learn(addr)
        return data

    def _learn(self, addr: Address) -> None:
        if addr != self._last_addr:  # the last source is the newest peer: already known
            self._peers.learn(addr)  # one tuple replaced whole: the sending thread sees a table
        self._last_addr = addr

    def _destinations(self, data: bytes) -> tuple[Address, ...]:
        """The target system's address if every frame in ``data`` targets one system
        heard from; else every peer."""
        try:
            messages = self._router.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - an unparsable frame still goes out, to everyone
            messages = []
        targets = {getattr(m, "target_system", 0) for m in messages if m.get_type() != "BAD_DATA"}
        if len(targets) == 1:
            addr = self._by_sysid.get(targets.pop())  # 0 (broadcast) is never a source
            if addr is not None:
                self.routed += 1
                return (addr,)
        return self._peers.all

    def send(self, data: bytes) -> int:
        """Send to the target's peer or every known peer (``_destinations``); the number
        of peers it went to (0: none known yet)."""
        peers = self._destinations(data) if len(self._peers.all) > 1 else self._peers.all
        for addr in peers:
            try:
                self._sock.sendto(data, addr)
            except OSError:
                self.send_errors += 1
        return len(peers)

    def close(self) -> None:
        self._sock.close()


class StreamLink:
    """TCP or serial MAVLink through pymavlink's mavutil (ports, baud, reconnects).

    A byte stream has no datagram boundaries, so a parser keeps its state across reads
    and each valid frame is one raw sample (frames the common dialect cannot check are
    dropped and counted: on a stream they cannot be told from noise).
    """

    def __init__(self, endpoint: Endpoint) -> None:
        from quadlink.mavlink.dialect import mavutil

        self.endpoint = endpoint
        try:
            self._conn: Any = mavutil.mavlink_connection(
                endpoint.mavutil_string(), baud=endpoint.baud, dialect="common",
                autoreconnect=endpoint.kind == "tcp", source_system=255, source_component=190,
            )  # fmt: skip
        except ImportError as exc:
            raise BridgeError(f"{endpoint}: needs {exc.name} (pip install pyserial)") from None
        except Exception as exc:  # noqa: BLE001 - serial.SerialException, socket errors, ...
            raise BridgeError(f"cannot open {endpoint}: {_one_line(exc)}") from None
        self._parser = mavlink2.MAVLink(None)
        self._parser.robust_parsing = True
        self._signing: SigningSession | None = None
        self.undecodable = 0
        self.read_errors = 0
        self.send_errors = 0

    def set_signing(self, session: SigningSession) -> None:
        """Verify what the vehicle sends (each good frame is its own raw sample)."""
        session.attach(self._parser)
        self._signing = session

    @property
    def local_port(self) -> int:
        return self.endpoint.port

    def read(self, timeout_s: float) -> tuple[list[bytes], list[MavlinkMessage]] | None:
        """The frames completed by the next chunk of bytes, or None after ``timeout_s``."""
        try:
            if not self._conn.select(timeout_s):
                return None
            data = self._conn.recv(4096)
        except OSError:
            data = b""  # a dropped TCP peer (mavutil reconnects on the next read), a gone tty
        if not data:
            # Readable but empty is EOF or an error: back off rather than spin on select.
            time.sleep(timeout_s)
            self.read_errors += 1
            return None
        good: list[MavlinkMessage] = []
        for msg in self._parser.parse_buffer(bytes(data)) or []:
            v1 = msg.get_msgbuf()[:1] == bytes((mavlink2.PROTOCOL_MARKER_V1,))
            if msg.get_type() == "BAD_DATA" or (v1 and self._signing is not None):
                self.undecodable += 1
            else:
                good.append(msg)
        return [bytes(m.get_msgbuf()) for m in good], good

    def read_many(self, timeout_s: float, limit: int) -> list[Datagram]:
        """``read`` as a list (a chunk of the stream already holds every frame it completed)."""
        got = self.read(timeout_s)
        return [] if got is None else [got]

    def send(self, data: bytes) -> int:
        try:
            self._conn.write(data)
        except OSError:
            self.send_errors += 1
            return 0
        return 1

    def close(self) -> None:
        self._conn.close()


@dataclass(frozen=True, slots=True)
class BridgeConfig:
    """Everything ``quadlink bridge`` needs; see docs/zenoh.md for the defaults' reasons."""

    url: str = "udpin:0.0.0.0:14550"
    """The MAVLink side. Default: where a GCS listens, since the bridge stands in for one."""
    prefix: str = "mavlink"
    zenoh: ZenohOptions = field(default_factory=lambda: ZenohOptions(listen=(DEFAULT_ENDPOINT,)))
    source_system: int = 255
    """Ids for frames built from JSON without a header (a GCS's, as QGC uses)."""
    source_component: int = 190
    alive_timeout_s: float = 3.0
    """A vehicle's liveliness token is withdrawn after this long without a heartbeat."""
    queue_size: int = 1024
    """Inbound samples (JSON and raw) waiting for the MAVLink link, oldest dropped."""
    tlog: Path | None = None
    """Record every frame crossing the MAVLink side, both directions, as a .tlog."""
    signing_key: SigningKey | None = None
    """Verify the vehicle's frames (only verified ones reach Zenoh) and sign the frames
    built from JSON. Raw frames from Zenoh pass as they are: their senders sign them."""


@dataclass(slots=True)
class BridgeCounters:
    """A mutable tally, read at exit and by the bench."""

    frames_up: int = 0
    messages_up: int = 0
    raw_down: int = 0
    json_down: int = 0
    bad_json: int = 0
    no_peer: int = 0
    vehicles_seen: int = 0
    key_frames_dropped: int = 0
    """SETUP_SIGNING frames: never forwarded (they carry the key in clear)."""


class Bridge:
    """Joins one MAVLink link to one Zenoh session until ``stop`` is set."""

    def __init__(
        self,
        config: BridgeConfig,
        *,
        log: Callable[[str], None] = lambda line: print(line, file=sys.stderr, flush=True),
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self.keys = KeySpace(config.prefix)
        self._log = log
        self._clock = clock
        self._mapper = JsonMapper()
        self._frame_json = FrameJson(self._mapper)
        self.counters = BridgeCounters()
        self._inbound: DropOldestQueue[tuple[str, Any]] = DropOldestQueue(config.queue_size)
        self._tracker = VehicleTracker(config.alive_timeout_s)
        self._seq: dict[tuple[int, int], int] = {}
        self._logged_bad = False
        try:
            endpoint = parse_endpoint(config.url)
        except ValueError as exc:
            raise BridgeError(str(exc)) from None
        if endpoint.kind == "zenoh":
            raise BridgeError("--url is the MAVLink side: a UDP, TCP or serial link, not zenoh:")
        udp = endpoint.kind in ("udpin", "udpout")
        self._link: UdpLink | StreamLink = UdpLink(endpoint) if udp else StreamLink(endpoint)
        if isinstance(self._link, UdpLink):
            self._link.value_fields = self._frame_json.fields  # filled as ids are checked
        self._signing = None if config.signing_key is None else SigningSession(
            config.signing_key, now_unix_s=time.time()
        )  # fmt: skip
        if self._signing is not None:
            self._link.set_signing(self._signing)
        try:
            self._tlog = None if config.tlog is None else TlogWriter(config.tlog)
        except OSError as exc:
            self._link.close()
            raise BridgeError(f"cannot write {config.tlog}: {exc.strerror}") from None
        try:
            self._session = open_session(config.zenoh, BRIDGE_SESSION_DEFAULTS)
        except BridgeError:
            self._link.close()
            raise
        self._tokens: dict[int, Any] = {}
        self._pubs: dict[str, Any] = {}
        self._matching: dict[str, list[bool]] = {}
        """Per publisher key: [anyone subscribes], set by its matching listener."""
        self._listeners: list[Any] = []
        self._routes: dict[tuple[int, int, str], tuple[Callable[[bytes], Any], list[bool]]] = {}
        """Per (sysid, compid, name): its own key's put and matching flag (``_route``)."""
        self._out_put: Callable[[bytes], Any] = lambda payload: None
        self._out_flag: list[bool] = [False]
        self._subs: list[Any] = []

    @property
    def inbound_dropped(self) -> int:
        return self._inbound.dropped

    def ready_line(self) -> str:
        z = self.config.zenoh
        listen = ",".join(z.listen or ()) or "-"
        connect = ",".join(z.connect) or "-"
        return (
            f"READY bridge url={self._link.endpoint} port={self._link.local_port} "
            f"prefix={self.keys.prefix} mode={z.mode or 'config'} listen={listen} "
            f"connect={connect} zid={self._session.info.zid()}"
        )

    def _publisher(self, key: str) -> Any:
        pub = self._pubs.get(key)
        if pub is None:
            if len(self._pubs) >= 4096:  # a flood of distinct (sysid, compid, name) keys
                return None
            # Batched (not express): as fast at 1 kHz, and no drops in a 10 kHz burst.
            pub = self._session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.DROP
            )
            self._pubs[key] = pub
            # Whether anyone subscribes, kept current by Zenoh's matching listener: asking
            # ``matching_status`` costs a call into Zenoh, twice per message on the uplink.
            status: Any = pub.matching_status
            flag = [bool(status.matching)]

            def update(new: Any, flag: list[bool] = flag) -> None:
                flag[0] = bool(new.matching)  # only a store: no Zenoh call in a callback

            self._listeners.append(pub.declare_matching_listener(update))
            self._matching[key] = flag
        return pub

    def run(self, stop: threading.Event, on_ready: Callable[[str], None] | None = None) -> None:
        """Bridge until ``stop`` is set; ``on_ready`` gets the READY line once both sides are up."""
        session, keys, inbound = self._session, self.keys, self._inbound
        # Callbacks only enqueue: no Zenoh calls, no blocking (zenoh-python's rule).
        self._subs = [
            session.declare_subscriber(keys.inbound, lambda s: inbound.put(("json", s))),
            session.declare_subscriber(keys.raw_in, lambda s: inbound.put(("raw", s))),
        ]
        raw_put = self._publisher(keys.raw_out).put
        self._out_put = self._publisher(keys.out).put
        self._out_flag = self._matching[keys.out]
        down = threading.Thread(target=self._downlink, args=(stop,), name="bridge-down",
                                daemon=True)  # fmt: skip
        down.start()
        if on_ready is not None:
            on_ready(self.ready_line())
        next_check = next_nice = 0.0
        niced: set[int] = set()
        counters, read_many = self.counters, self._link.read_many
        try:
            while not stop.is_set():
                batch = read_many(0.1, UPLINK_BATCH)
                now = self._clock()
                if batch:
                    # Build every sample of what is queued, then put them back to back:
                    # Zenoh's transmit thread then writes them as one batch, where a put
                    # at a time woke it (and a TCP write, and the peer's receive) per
                    # sample, which cost more than the bridging itself.
                    puts: list[tuple[Callable[[bytes], Any], bytes]] = []
                    born: list[int] = []
                    for raw, messages in batch:
                        for data in raw:
                            if carries_signing_key(data):
                                counters.key_frames_dropped += 1
                                continue
                            counters.frames_up += 1
                            puts.append((raw_put, data))
                            if self._tlog is not None:
                                self._tlog.write_frame(data, time.time())
                        for msg in messages:
                            if type(msg) is tuple:  # FrameValues
                                self._from_values(puts, msg)
                            else:
                                self._decoded(puts, born, msg, now)
                    for put, payload in puts:
                        put(payload)
                    for sysid in born:
                        self._declare_alive(sysid)
                if now >= next_check:
                    next_check = now + 0.1
                    if now >= next_nice:  # Zenoh starts its transmit thread with a link
                        next_nice = now + 1.0
                        nice_transmit_threads(niced)
                    for sysid in self._tracker.expired(now):
                        token = self._tokens.pop(sysid, None)
                        if token is not None:
                            token.undeclare()
                            self._log(f"bridge: vehicle {sysid} silent, token withdrawn")
        finally:
            stop.set()
            down.join(timeout=2.0)

    def _decoded(self, puts: list[tuple[Callable[[bytes], Any], bytes]], born: list[int],
                 msg: MavlinkMessage, now: float) -> None:  # fmt: skip
        """Queue a decoded message's JSON on ``puts`` (if anyone subscribes to it), and
        note on ``born`` a vehicle it makes alive."""
        self.counters.messages_up += 1
        ids = (msg.get_srcSystem(), msg.get_srcComponent(), msg.get_type())
        own_put, to_out = self._json_targets(ids)
        # JSON costs as much as decoding; skip it when nobody subscribes (raw-only clients).
        if to_out or own_put is not None:
            self._queue_json(puts, self._mapper.dumps(msg), own_put, to_out)
        sysid = self._tracker.observe(msg, now)
        if sysid is not None:
            born.append(sysid)
        self._frame_json.learn(msg)

    def _from_values(self, puts: list[tuple[Callable[[bytes], Any], bytes]],
                     item: FrameValues) -> None:  # fmt: skip
        """``_decoded`` for a frame read as values: the same samples, the same counts
        (never a HEARTBEAT: ``frame_json.OBJECT_IDS``, so the tracker has nothing to see)."""
        self.counters.messages_up += 1
        msg_id, sysid, compid, seq, values = item
        writer, name = self._frame_json.writers[msg_id]
        own_put, to_out = self._json_targets((sysid, compid, name))
        if to_out or own_put is not None:
            self._queue_json(puts, writer(values, sysid, compid, seq).encode(), own_put, to_out)

    def _json_targets(self, ids: tuple[int, int, str]
                      ) -> tuple[Callable[[bytes], Any] | None, bool]:  # fmt: skip
        """Where a message of (sysid, compid, name) goes as JSON: its own key's put (None
        while nobody subscribes there) and whether anyone subscribes to ``out``."""
        route = self._routes.get(ids)
        if route is None:
            route = self._route(ids)
        own_put, own_flag = route
        return (own_put if own_flag[0] else None), self._out_flag[0]

    def _queue_json(self, puts: list[tuple[Callable[[bytes], Any], bytes]], payload: bytes,
                    own_put: Callable[[bytes], Any] | None, to_out: bool) -> None:  # fmt: skip
        if to_out:
            puts.append((self._out_put, payload))
        if own_put is not None:
            puts.append((own_put, payload))

    def _route(self, ids: tuple[int, int, str]) -> tuple[Callable[[bytes], Any], list[bool]]:
        """How a message of (sysid, compid, name) is put on its own key, and whether
        anyone subscribes there; cached up to 4096 keys (then built per message)."""
        key = self.keys.message(*ids)
        own = self._publisher(key)
        if own is None:  # past the publisher cap: a plain put, always made
            session = self._session
            route: tuple[Callable[[bytes], Any], list[bool]] = (
                lambda payload: session.put(key, payload), [True])  # fmt: skip
        else:
            route = (own.put, self._matching[key])
        if len(self._routes) < 4096:
            self._routes[ids] = route
        return route

    def _declare_alive(self, sysid: int) -> None:
        self.counters.vehicles_seen += 1
        self._tokens[sysid] = self._session.liveliness().declare_token(self.keys.alive(sysid))
        self._log(f"bridge: vehicle {sysid} alive on {self.keys.alive(sysid)}")

    def _downlink(self, stop: threading.Event) -> None:
        while not stop.is_set():
            item = self._inbound.get(0.1)
            if item is None:
                continue
            kind, sample = item
            data = sample.payload.to_bytes()
            if kind == "raw":
                self.counters.raw_down += 1
                frame: bytes | None = data
            else:
                frame = self._frame_from_json(data)
            if frame is None:
                continue
            if carries_signing_key(frame):
                self.counters.key_frames_dropped += 1
                continue
            if self._link.send(frame) == 0:
                self.counters.no_peer += 1
            elif self._tlog is not None:
                self._tlog.write_frame(frame, time.time())

    def _frame_from_json(self, data: bytes) -> bytes | None:
        try:
            header, msg = self._mapper.loads(data)
        except PayloadError as exc:
            self.counters.bad_json += 1
            if not self._logged_bad:
                self._logged_bad = True
                self._log(f"bridge: bad JSON on {self.keys.inbound}: {exc} (further ones counted)")
            return None
        sysid, compid = self.config.source_system, self.config.source_component
        if header is not None and header.system_id != 0:
            sysid, compid = header.system_id, header.component_id
        seq = self._seq.get((sysid, compid), 0)
        self._seq[(sysid, compid)] = (seq + 1) % 256
        if len(self._seq) > 1024:
            self._seq.pop(next(iter(self._seq)))
        self.counters.json_down += 1
        return encode_frame(msg, sysid, compid, seq, self._signing)

    def close(self) -> None:
        """Undeclare everything and close both sides (tokens vanish for the subscribers)."""
        for listener in self._listeners:
            listener.undeclare()
        for sub in self._subs:
            sub.undeclare()
        for token in self._tokens.values():
            token.undeclare()
        self._tokens.clear()
        self._session.close()
        self._link.close()
        if self._tlog is not None:
            self._tlog.close()

    def summary(self) -> str:
        c = self.counters
        return (
            f"bridge: {c.frames_up} raw samples / {c.messages_up} messages up, "
            f"{c.raw_down} raw + {c.json_down} JSON down, {c.bad_json} bad JSON, "
            f"{self._inbound.dropped} inbound dropped, {c.no_peer} with no vehicle to send to, "
            f"{self._link.undecodable} undecodable, {c.key_frames_dropped} SETUP_SIGNING dropped"
            + (f", {self._link.routed} routed to their target only"
               if isinstance(self._link, UdpLink) else "")
            + ("" if self._signing is None else
               f", signing {self._signing.key.fingerprint}: "
               f"{self._signing.counters.rejected} refused")
        )  # fmt: skip


__all__ = ["Bridge", "BridgeConfig", "BridgeError", "DropOldestQueue", "StreamLink", "UdpLink"]
