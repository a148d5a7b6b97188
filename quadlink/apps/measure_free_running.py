"""The free-running SITL's real-time factor as users run it (issue 17, item 1).

``quadlink sitl --speedup max`` with both default links and real listeners: a pymavlink
GCS on the GCS link (parsing everything, heartbeats at 1 Hz, as MAVProxy would) and a
plain socket reading the offboard API link, with the vehicle flying (taken off, armed,
holding). The factor is read from the vehicle's own clock: TIMESYNC probes sent every
``PROBE_INTERVAL_S`` come back with ``tc1`` = simulated ns at the moment the vehicle
handled them and ``ts1`` = our send time, so listener lag (a queue of stale telemetry in
front of the reply) does not bias it. ``compare_packing`` alternates packed and
unpacked trials in one run so both see the same machine. For ``quadlink bench``.
"""

from __future__ import annotations

import json
import socket
import statistics
import threading
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass

from quadlink.cliutil import ArgumentParser, run_main
from quadlink.io.process import Child, counts, free_udp_port
from quadlink.mavlink import px4_modes
from quadlink.mavlink.dialect import mavlink2, mavutil

#: Wall seconds between TIMESYNC probes during the measuring window.
PROBE_INTERVAL_S = 0.1
#: Wall seconds allowed for start-up and for take-off to Hold.
START_TIMEOUT_S = 60.0
FLYING_TIMEOUT_S = 30.0
#: After the window, keep reading this long for probe replies queued behind telemetry.
DRAIN_S = 1.5


@dataclass(frozen=True, slots=True)
class Trial:
    """One trial: a fresh SITL process, flown to Hold, measured for ``window_s``."""

    pack: bool
    real_time_factor: float
    """Simulated seconds per wall second over the window (TIMESYNC, vehicle clock)."""
    window_s: float
    probes_answered: int
    gcs_messages_per_s: float
    """What the pymavlink GCS parsed per wall second (it drops when it cannot keep up)."""
    api_datagrams_per_s: float
    api_bytes_per_s: float
    sitl_tx_messages: float
    """Frames the vehicle sent (all links), from its STOPPED line."""


class _Gcs(threading.Thread):
    """The pymavlink GCS: reads everything; arms, takes off, then probes the clock."""

    def __init__(self, port: int, window_s: float) -> None:
        super().__init__(name="gcs", daemon=True)
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                               source_component=190, dialect="common")  # fmt: skip
        self.window_s = window_s
        self.messages = 0
        self.flying = threading.Event()
        self.done = threading.Event()
        self.error: str | None = None
        self.replies: list[tuple[int, int]] = []
        """(our send ns, vehicle ns) of each probe answered."""
        self.window_messages = 0
        """Messages parsed during the measuring window."""

    def run(self) -> None:
        try:
            self._run()
        except Exception as exc:  # noqa: BLE001 - reported by the caller as one line
            self.error = f"{type(exc).__name__}: {exc}"
        finally:
            self.done.set()

    def _run(self) -> None:
        conn, mav = self.conn, self.conn.mav
        sent: set[int] = set()
        started = time.monotonic()
        next_hb = next_cmd = next_probe = 0.0
        window_end = drain_end = None
        found = False
        first_message = 0
        while True:
            now = time.monotonic()
            if now >= next_hb and found:
                mav.heartbeat_send(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_hb = now + 1.0
            if not self.flying.is_set():
                if now - started > START_TIMEOUT_S + FLYING_TIMEOUT_S:
                    raise TimeoutError("the vehicle never reached Hold after take-off")
                if found and now >= next_cmd:
                    mav.command_long_send(1, 1, mavlink2.MAV_CMD_NAV_TAKEOFF, 0,
                                          0, 0, 0, float("nan"), float("nan"), float("nan"),
                                          float("nan"))  # fmt: skip
                    mav.command_long_send(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                          1, 0, 0, 0, 0, 0, 0)  # fmt: skip
                    next_cmd = now + 0.5
            elif window_end is None:
                window_end, drain_end = now + self.window_s, now + self.window_s + DRAIN_S
                first_message = self.messages
            elif now < window_end:
                if now >= next_probe:
                    ours = time.monotonic_ns()
                    sent.add(ours)
                    mav.timesync_send(0, ours)
                    next_probe = now + PROBE_INTERVAL_S
                self.window_messages = self.messages - first_message
            elif now >= drain_end:  # type: ignore[operator]
                return
            msg = conn.recv_match(blocking=True, timeout=0.05)
            if msg is None:
                continue
            self.messages += 1
            kind = msg.get_type()
            if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                found = True
                mode = px4_modes.mode_from_custom_mode(msg.custom_mode)
                armed = msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
                if armed and mode is not None and mode.name == "AUTO.LOITER":
                    self.flying.set()
            elif kind == "TIMESYNC" and msg.tc1 != 0 and msg.ts1 in sent:
                sent.discard(msg.ts1)
                self.replies.append((msg.ts1, msg.tc1))


class _ApiReader(threading.Thread):
    """A plain socket on the API link, reading every datagram (as an offboard API would)."""

    def __init__(self, port: int) -> None:
        super().__init__(name="api", daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.1)
        self.datagrams = 0
        self.bytes = 0
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                data = self.sock.recv(65536)
            except (TimeoutError, OSError):
                continue
            self.datagrams += 1
            self.bytes += len(data)


def measure_trial(pack: bool, window_s: float = 3.0) -> Trial:
    """Start a SITL (``--no-pack`` unless ``pack``), fly it to Hold, measure ``window_s``."""
    gcs_port, api_port = free_udp_port(), free_udp_port()
    gcs, api = _Gcs(gcs_port, window_s), _ApiReader(api_port)
    args = ["sitl", "--speedup", "max", "--gcs", f"127.0.0.1:{gcs_port}",
            "--api", f"127.0.0.1:{api_port}", "--gcs-local-port", "0", "--api-local-port", "0",
            "--bind", "127.0.0.1", *([] if pack else ["--no-pack"])]  # fmt: skip
    child = Child.start("sitl", args)
    try:
        child.wait_ready(START_TIMEOUT_S)
        api.start()
        gcs.start()
        if not gcs.flying.wait(START_TIMEOUT_S + FLYING_TIMEOUT_S) and gcs.error is None:
            raise RuntimeError("the vehicle never reached Hold after take-off")
        api_d0, api_b0, t0 = api.datagrams, api.bytes, time.monotonic()
        time.sleep(window_s)  # the GCS thread probes meanwhile; the wall is what is measured
        api_d1, api_b1, t1 = api.datagrams, api.bytes, time.monotonic()
        gcs.done.wait(DRAIN_S + 10.0)
        if gcs.error is not None:
            raise RuntimeError(gcs.error)
    finally:
        child.stop()
        api.stop.set()
        gcs.conn.close()
    stopped = next((line for line in child.stdout if line.startswith("STOPPED")), "")
    replies = sorted(gcs.replies)
    if len(replies) < 2:
        raise RuntimeError(f"only {len(replies)} TIMESYNC probes answered")
    (ts_a, tc_a), (ts_b, tc_b) = replies[0], replies[-1]
    wall = t1 - t0
    return Trial(pack=pack, real_time_factor=(tc_b - tc_a) / (ts_b - ts_a), window_s=wall,
                 probes_answered=len(replies), gcs_messages_per_s=gcs.window_messages / window_s,
                 api_datagrams_per_s=(api_d1 - api_d0) / wall,
                 api_bytes_per_s=(api_b1 - api_b0) / wall,
                 sitl_tx_messages=counts(stopped).get("tx_messages", float("nan")))  # fmt: skip


def compare_packing(trials: int = 3, window_s: float = 3.0) -> dict[str, object]:
    """Packed and unpacked trials alternated (on, off, on, ...): medians and their ratio."""
    runs = [measure_trial(pack, window_s) for _ in range(trials) for pack in (True, False)]
    on = [t.real_time_factor for t in runs if t.pack]
    off = [t.real_time_factor for t in runs if not t.pack]
    median_on, median_off = statistics.median(on), statistics.median(off)
    return {"packed_real_time_factor": median_on, "unpacked_real_time_factor": median_off,
            "ratio": median_on / median_off, "trials": [asdict(t) for t in runs]}  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    return run_main("python -m quadlink.apps.measure_free_running", lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    p = ArgumentParser(prog="python -m quadlink.apps.measure_free_running",
                       description=__doc__.splitlines()[0])  # fmt: skip
    p.add_argument("--trials", type=int, default=3, help="trials each way (default 3)")
    p.add_argument("--window", type=float, default=3.0, help="wall seconds measured per trial")
    args = p.parse_args(argv)
    print(json.dumps(compare_packing(args.trials, args.window), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
