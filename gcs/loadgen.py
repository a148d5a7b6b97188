"""A synthetic vehicle that floods a GCS with telemetry, to measure whether the GCS keeps up.

``python -m gcs.loadgen --to udpout:127.0.0.1:14550 --rate-hz 1000`` sends HEARTBEAT at
1 Hz and ``rate_hz`` messages a second, half of them ATTITUDE stamped with this host's
monotonic clock in ``time_boot_ms``: a GCS on the same host can then tell the age of the
newest sample it shows (``now - time_boot_ms``), queueing in the socket buffer included.
For ``quadlink bench`` and the GCS load test; not a vehicle (it answers nothing).
``--vehicles N`` spreads the rate over system ids ``sysid .. sysid+N-1`` (a fleet on one
link, each with its own heartbeat and sequence numbers), 10 m apart on the map.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence

from quadlink.cliutil import ArgumentParser, run_main
from quadlink.mavlink.dialect import mavlink2, mavutil

#: Pacing granularity: messages due in each slice go out together (a 1 ms burst at 10 kHz
#: is 10 datagrams, well inside a default socket buffer).
SLICE_S = 0.001


def stamp_ms(now_s: float) -> int:
    """``time_boot_ms`` carrying CLOCK_MONOTONIC (shared by all processes on the host)."""
    return int(now_s * 1000.0) & 0xFFFFFFFF


def run(url: str, rate_hz: float, duration_s: float, system_id: int, vehicles: int = 1) -> int:
    conn = mavutil.mavlink_connection(
        url, source_system=system_id, source_component=1, dialect="common"
    )
    codecs = [_codec(conn, system_id + i) for i in range(vehicles)]
    print(f"READY loadgen to={url} rate_hz={rate_hz:g} vehicles={vehicles}", flush=True)
    t0 = time.monotonic()
    sent = 0
    next_hb = t0
    while (now := time.monotonic()) - t0 < duration_s:
        if now >= next_hb:
            for mav in codecs:
                mav.heartbeat_send(
                    mavlink2.MAV_TYPE_QUADROTOR,
                    mavlink2.MAV_AUTOPILOT_PX4,
                    mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                    0x00030000,
                    mavlink2.MAV_STATE_STANDBY,
                )
            next_hb += 1.0
        due = int((now - t0) * rate_hz) - sent
        for _ in range(due):
            # each vehicle sends its four kinds in turn: vehicle i gets messages i, i+N, ...
            index, k = divmod(sent, 4)
            vehicle = index % vehicles
            mav = codecs[vehicle]
            lat_e7 = 473977420 + 900 * (vehicle // 10)  # ~10 m grid (1e-7 deg ~ 1.1 cm)
            lon_e7 = 85455940 + 1300 * (vehicle % 10)
            t = time.monotonic()
            ms = stamp_ms(t)
            # values that move (a slow circle with a wobble), so every view redraws
            phase = t - t0
            if k in (0, 2):
                mav.attitude_send(
                    ms,
                    0.2 * math.sin(phase),
                    0.1 * math.cos(1.3 * phase),
                    math.remainder(0.3 * phase, math.tau),
                    0.0,
                    0.0,
                    0.0,
                )
            elif k == 1:
                alt_mm = int(10_000 + 2_000 * math.sin(0.5 * phase))
                mav.global_position_int_send(
                    ms, lat_e7, lon_e7, 488_000 + alt_mm, alt_mm, 0, 0, 0, 0
                )
            else:
                mav.local_position_ned_send(
                    ms,
                    5 * math.cos(0.2 * phase),
                    5 * math.sin(0.2 * phase),
                    -10.0,
                    0.0,
                    0.0,
                    -math.cos(0.5 * phase),
                )
            sent += 1
        time.sleep(SLICE_S)  # pacing, not synchronisation
    print(f"SENT {sent} in {time.monotonic() - t0:.2f} s", flush=True)
    conn.close()
    return 0


def _codec(conn: object, system_id: int) -> mavlink2.MAVLink:
    """A codec of its own per system id (its own sequence numbers) on the one socket."""
    return mavlink2.MAVLink(conn, srcSystem=system_id, srcComponent=1)


def main(argv: Sequence[str] | None = None) -> int:
    return run_main("python -m gcs.loadgen", lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    p = ArgumentParser(prog="python -m gcs.loadgen", description=__doc__.split("\n")[0])
    p.add_argument("--to", required=True, help="where the GCS listens, e.g. udpout:127.0.0.1:14550")
    p.add_argument("--rate-hz", type=float, default=1000.0, help="telemetry messages per second")
    p.add_argument("--duration-s", type=float, default=10.0)
    p.add_argument("--sysid", type=int, default=7)
    p.add_argument("--vehicles", type=int, default=1, help="system ids sysid.. sysid+N-1")
    args = p.parse_args(argv)
    if not 1 <= args.vehicles <= 255 - args.sysid:
        p.error("--vehicles must keep system ids within 1..254")
    return run(args.to, args.rate_hz, args.duration_s, args.sysid, args.vehicles)


if __name__ == "__main__":
    sys.exit(main())
