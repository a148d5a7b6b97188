"""A synthetic vehicle that floods a GCS with telemetry, to measure whether the GCS keeps up.

``python -m gcs.loadgen --to udpout:127.0.0.1:14550 --rate-hz 1000`` sends HEARTBEAT at
1 Hz and ``rate_hz`` messages a second, half of them ATTITUDE stamped with this host's
monotonic clock in ``time_boot_ms``: a GCS on the same host can then tell the age of the
newest sample it shows (``now - time_boot_ms``), queueing in the socket buffer included.
For ``quadlink bench`` and the GCS load test; not a vehicle (it answers nothing).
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


def run(url: str, rate_hz: float, duration_s: float, system_id: int) -> int:
    conn = mavutil.mavlink_connection(
        url, source_system=system_id, source_component=1, dialect="common"
    )
    mav = conn.mav
    print(f"READY loadgen to={url} rate_hz={rate_hz:g}", flush=True)
    t0 = time.monotonic()
    sent = 0
    next_hb = t0
    while (now := time.monotonic()) - t0 < duration_s:
        if now >= next_hb:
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
            k = sent % 4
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
                    ms, 473977420, 85455940, 488_000 + alt_mm, alt_mm, 0, 0, 0, 0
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


def main(argv: Sequence[str] | None = None) -> int:
    return run_main("python -m gcs.loadgen", lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    p = ArgumentParser(prog="python -m gcs.loadgen", description=__doc__.split("\n")[0])
    p.add_argument("--to", required=True, help="where the GCS listens, e.g. udpout:127.0.0.1:14550")
    p.add_argument("--rate-hz", type=float, default=1000.0, help="telemetry messages per second")
    p.add_argument("--duration-s", type=float, default=10.0)
    p.add_argument("--sysid", type=int, default=7)
    args = p.parse_args(argv)
    return run(args.to, args.rate_hz, args.duration_s, args.sysid)


if __name__ == "__main__":
    sys.exit(main())
