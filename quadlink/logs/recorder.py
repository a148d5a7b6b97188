"""A ``.tlog`` recorder on a UDP port: what a component adds to write its session log.

It listens where a vehicle sends (e.g. ``quadlink sitl --out udpout:127.0.0.1:PORT``),
splits each datagram into frames and appends them through the shared ``TlogWriter``.
Stamps come from one of two clocks:

- ``wall``: arrival time, as MAVProxy and ``quadlink gcs --tlog`` record;
- ``vehicle``: the session's start time plus the vehicle's own clock (time_boot_ms /
  time_usec, never going back). A lockstep vehicle runs ten times faster than the wall,
  so only this clock makes ``quadlink replay`` at 1x show the flight at its real pace.
"""

from __future__ import annotations

import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from quadlink.logs.tlogfile import vehicle_time_s
from quadlink.mavlink.codec import decode_whole_frames
from quadlink.mavlink.dialect import mavlink2
from quadlink.mavlink.fastunpack import FrameUnpacker
from quadlink.mavlink.tlog import TlogWriter

#: Receive buffer asked for (the kernel caps it at net.core.rmem_max). The default
#: (208 KiB, about 200 small datagrams) overflowed while the recorder's thread waited
#: for a core on a loaded host (the test suite on six workers), with the demo's mission
#: vehicle at 20x: a 1.2 simulated-second hole in its track, 2026-12-17.
RECEIVE_BUFFER_BYTES = 4 << 20


@dataclass(frozen=True, slots=True)
class RecorderConfig:
    path: Path
    host: str = "127.0.0.1"
    port: int = 0
    """0: let the kernel choose (read ``Recorder.port``)."""
    clock: Literal["wall", "vehicle"] = "wall"


class Recorder:
    """Binds at construction (so nothing sent after that is lost); ``start``/``stop``."""

    def __init__(self, config: RecorderConfig) -> None:
        self.config = config
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        self._sock.bind((config.host, config.port))
        self._sock.settimeout(0.2)
        self.port: int = self._sock.getsockname()[1]
        self._writer = TlogWriter(config.path)
        self._parser = mavlink2.MAVLink(None)
        self._parser.robust_parsing = True
        self._unpacker = FrameUnpacker(mavlink2)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="tlog-recorder", daemon=True)
        self._t0_s = time.time()
        self._vehicle_s = 0.0
        self.counts: dict[str, int] = {}

    @property
    def frames(self) -> int:
        return self._writer.frames

    def start(self) -> None:
        self._thread.start()

    def _stamp(self, msg: mavlink2.MAVLink_message) -> float:
        if self.config.clock == "wall":
            return time.time()
        t = vehicle_time_s(msg)
        if t is not None and msg.get_srcComponent() == 1:
            self._vehicle_s = max(self._vehicle_s, t)
        return self._t0_s + self._vehicle_s

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self._sock.recv(65535)
            except TimeoutError:
                continue
            except OSError:
                return
            self._record(data)
        self._sock.setblocking(False)  # what arrived before stop() still belongs to the log
        while True:
            try:
                self._record(self._sock.recv(65535))
            except OSError:
                return

    def _record(self, data: bytes) -> None:
        # Whole frames (what a packing sender sends) are cut by their lengths and decoded
        # at once; anything else, unknown ids included (recorded, as MAVProxy does), and a
        # frame split across datagrams go through pymavlink's parser.
        parser = self._parser
        whole = None if parser.buf_len() else decode_whole_frames(parser, data, self._unpacker)
        for msg in whole if whole is not None else (parser.parse_buffer(data) or ()):
            if msg.get_type() == "BAD_DATA":
                continue
            self._writer.write(msg, self._stamp(msg))
            self.counts[msg.get_type()] = self.counts.get(msg.get_type(), 0) + 1

    def stop(self) -> None:
        """Stop, drain what is already in the socket, close the file. Idempotent."""
        if self._thread.is_alive():
            self._stop.set()
            self._thread.join(timeout=5.0)
        if self._sock.fileno() >= 0:
            self._sock.close()
            self._writer.close()
