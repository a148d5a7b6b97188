"""A synthetic vehicle that floods a GCS with telemetry, to measure whether the GCS keeps up.

``python -m gcs.loadgen --to udpout:127.0.0.1:14550 --rate-hz 1000`` sends HEARTBEAT at
1 Hz and ``rate_hz`` messages a second, half of them ATTITUDE stamped with this host's
monotonic clock in ``time_boot_ms``: a GCS on the same host can then tell the age of the
newest sample it shows (``now - time_boot_ms``), queueing in the socket buffer included.
Frames are MAVLink 2 from quadlink's codec, each 1 ms slice's packed into datagrams as
``quadlink sitl`` (and PX4, ArduPilot) pack theirs (``--no-pack``: one per datagram);
``--rate-hz inf`` sends flat out (the generator's own ceiling, for benchmarks).
For ``quadlink bench`` and the GCS load test; not a vehicle (it answers nothing).
``--vehicles N`` spreads the rate over system ids ``sysid .. sysid+N-1`` (a fleet on one
link, each with its own heartbeat and sequence numbers), 10 m apart on the map.
"""

from __future__ import annotations

import math
import socket
import sys
import time
from collections.abc import Sequence
from typing import Any

from quadlink.cliutil import ArgumentParser, run_main
from quadlink.io.udp import PACKED_DATAGRAM_BYTES, pack_datagrams
from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.dialect import mavlink2

#: Pacing granularity: messages due in each slice go out together (a 1 ms burst at 10 kHz
#: is 10 frames, packed into datagrams as ``quadlink sitl`` packs a flush's frames).
SLICE_S = 0.001
M = mavlink2


def stamp_ms(now_s: float) -> int:
    """``time_boot_ms`` carrying CLOCK_MONOTONIC (shared by all processes on the host)."""
    return int(now_s * 1000.0) & 0xFFFFFFFF


def _address(url: str) -> tuple[str, int]:
    kind, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if kind != "udpout" or not host or not port.isdigit():
        raise SystemExit(
            f"python -m gcs.loadgen: error: --to must be udpout:HOST:PORT, got {url!r}")
    return host, int(port)


def _message(k: int, t: float, t0: float, vehicle: int) -> Any:
    """The k-th kind of the cycle (ATTITUDE, GLOBAL_POSITION_INT, ATTITUDE,
    LOCAL_POSITION_NED) at time ``t``, with values that move (a slow circle with a
    wobble), so every view redraws; ``vehicle`` places it on a ~10 m grid."""
    ms = stamp_ms(t)
    phase = t - t0
    if k in (0, 2):
        roll, pitch = 0.2 * math.sin(phase), 0.1 * math.cos(1.3 * phase)
        yaw = math.remainder(0.3 * phase, math.tau)
        return M.MAVLink_attitude_message(ms, roll, pitch, yaw, 0.0, 0.0, 0.0)
    if k == 1:
        lat_e7 = 473977420 + 900 * (vehicle // 10)  # ~10 m grid (1e-7 deg ~ 1.1 cm)
        lon_e7 = 85455940 + 1300 * (vehicle % 10)
        alt_mm = int(10_000 + 2_000 * math.sin(0.5 * phase))
        return M.MAVLink_global_position_int_message(ms, lat_e7, lon_e7, 488_000 + alt_mm,
                                                     alt_mm, 0, 0, 0, 0)  # fmt: skip
    return M.MAVLink_local_position_ned_message(ms, 5 * math.cos(0.2 * phase),
                                                5 * math.sin(0.2 * phase), -10.0, 0.0, 0.0,
                                                -math.cos(0.5 * phase))  # fmt: skip


def run(url: str, rate_hz: float, duration_s: float, system_id: int, vehicles: int = 1,
        pack_bytes: int = PACKED_DATAGRAM_BYTES) -> int:  # fmt: skip
    """Send for ``duration_s``; ``rate_hz`` inf: as fast as this process can (its own
    ceiling, which a benchmark reports to show the generator is not the limit)."""
    address = _address(url)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    # A codec of its own per system id (its own sequence numbers) on the one socket.
    codecs = [MavlinkCodec(system_id + i, 1) for i in range(vehicles)]
    print(f"READY loadgen to={url} rate_hz={rate_hz:g} vehicles={vehicles}", flush=True)
    t0 = time.monotonic()
    sent = 0
    next_hb = t0
    flat_out = math.isinf(rate_hz)
    while (now := time.monotonic()) - t0 < duration_s:
        frames = []
        if now >= next_hb:
            for codec in codecs:
                frames.append(codec.encode(M.MAVLink_heartbeat_message(
                    M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                    0x00030000, M.MAV_STATE_STANDBY, 3)))  # fmt: skip
            next_hb += 1.0
        due = 100 if flat_out else int((now - t0) * rate_hz) - sent
        for _ in range(due):
            # each vehicle sends its four kinds in turn: vehicle i gets messages i, i+N, ...
            index, k = divmod(sent, 4)
            vehicle = index % vehicles
            frames.append(codecs[vehicle].encode(_message(k, time.monotonic(), t0, vehicle)))
            sent += 1
        for datagram in (pack_datagrams(frames, pack_bytes) if pack_bytes > 0 else frames):
            try:
                sock.sendto(datagram, address)
            except OSError:
                pass  # nobody listening yet (ICMP), or a full buffer: a vehicle drops too
        if not flat_out:
            time.sleep(SLICE_S)  # pacing, not synchronisation
    elapsed = time.monotonic() - t0
    print(f"SENT {sent} in {elapsed:.2f} s ({sent / elapsed:.0f} msg/s)", flush=True)
    sock.close()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return run_main("python -m gcs.loadgen", lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    p = ArgumentParser(prog="python -m gcs.loadgen", description=__doc__.split("\n")[0])
    p.add_argument("--to", required=True, help="where the GCS listens, e.g. udpout:127.0.0.1:14550")
    p.add_argument("--rate-hz", type=float, default=1000.0,
                   help="telemetry messages per second ('inf': as fast as it can)")  # fmt: skip
    p.add_argument("--duration-s", type=float, default=10.0)
    p.add_argument("--sysid", type=int, default=7)
    p.add_argument("--vehicles", type=int, default=1, help="system ids sysid.. sysid+N-1")
    p.add_argument("--no-pack", action="store_true",
                   help="one frame per datagram (default: a slice's frames packed up to 1400 B, "
                        "as quadlink sitl sends)")  # fmt: skip
    args = p.parse_args(argv)
    if not 1 <= args.vehicles <= 255 - args.sysid:
        p.error("--vehicles must keep system ids within 1..254")
    return run(args.to, args.rate_hz, args.duration_s, args.sysid, args.vehicles,
               0 if args.no_pack else PACKED_DATAGRAM_BYTES)


if __name__ == "__main__":
    sys.exit(main())
