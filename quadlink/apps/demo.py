"""``quadlink demo``: the whole system in one command, and the check that it works.

A composition root (like ``quadlink/cli.py``): it starts ``quadlink sitl --lockstep
--initial paper`` and then two ``quadlink offboard`` flights against it as child
processes, records the vehicle's telemetry to a ``.tlog`` (a ``Recorder`` on an extra
SITL link, vehicle clock), plots it with ``quadlink plot``'s function, and judges the
flight against its targets; then a second vehicle flies a mission by itself
(``demo_mission``: ``quadlink mission upload`` and ``start --wait``). Without
``--headless`` the terminal GCS is attached to the SITL's GCS link in this terminal;
quitting it stops everything.

Lockstep makes the run deterministic and about ten times faster than real time (the
paper's 150 s descent in ~15 s). Every child runs in its own process group and is
stopped in a ``finally``, on success, failure, Ctrl-C or SIGTERM alike.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from quadlink.cliutil import ArgumentParser, InputError, run_main
from quadlink.io.process import Child, ChildError, free_udp_port

#: The paper's altitude settling time (2 %) over MAVLink in lockstep (docs/offboard.md),
#: and the demo's tolerance on it.
PAPER_Z_SETTLE_S = 143.0
PAPER_TOLERANCE = 0.10
#: The waypoint flight ends holding this long at its last point; the hold error is the
#: worst deviation over its last HOLD_WINDOW_S.
HOLD_TOLERANCE_M = 0.05
HOLD_WINDOW_S = 5.0
PAPER_ARGS = ("--scenario", "paper")


class DemoError(Exception):
    """A step of the demo that failed; str() is one line for the user."""


class Stop(Exception):
    """SIGTERM, turned into an exception so every ``finally`` runs."""


@dataclass(frozen=True, slots=True)
class DemoConfig:
    out_dir: Path
    headless: bool = True
    altitude_m: float = 2.5
    ready_timeout_s: float = 180.0
    """The first run on a machine compiles the kernels before READY."""
    flight_timeout_s: float = 300.0


def waypoint_plan(altitude_m: float) -> list[dict[str, float]]:
    """Climb over the origin, a 3 m square's two corners, back home and hold."""
    a = altitude_m
    return [
        {"north_m": 0.0, "east_m": 0.0, "altitude_m": a, "yaw_deg": 0.0, "hold_s": 4.0},
        {"north_m": 3.0, "east_m": 0.0, "altitude_m": a, "yaw_deg": 0.0, "hold_s": 2.0},
        {"north_m": 3.0, "east_m": 3.0, "altitude_m": a, "yaw_deg": 90.0, "hold_s": 2.0},
        {"north_m": 0.0, "east_m": 0.0, "altitude_m": a, "yaw_deg": 0.0, "hold_s": 10.0},
    ]


@dataclass
class Session:
    """What one demo run started, and what it has measured so far."""

    config: DemoConfig
    say: Callable[[str], None]
    children: list[Child] = field(default_factory=list)
    flights: dict[str, dict[str, Any]] = field(default_factory=dict)
    api_port: int = 0
    gcs_port: int = 0
    recorder: Any = None
    mission_recorder: Any = None
    first_flight: Child | None = None
    """The first flight's program, started beside the SITL (headless only)."""
    cancelled: threading.Event = field(default_factory=threading.Event)
    lock: threading.Lock = field(default_factory=threading.Lock)
    """Starting a child and ``stop`` exclude each other: no child starts after a stop."""

    def spawn(self, name: str, args: Sequence[str],
              on_line: Callable[[str], None] | None = None) -> Child:  # fmt: skip
        with self.lock:
            if self.cancelled.is_set():
                raise DemoError(f"{name}: stopped")
            child = Child.start(name, args, on_line)
            self.children.append(child)
            return child

    def start_vehicle(self) -> None:
        from quadlink.logs.recorder import Recorder, RecorderConfig

        self.config.out_dir.mkdir(parents=True, exist_ok=True)
        self.recorder = Recorder(RecorderConfig(self.config.out_dir / "flight.tlog",
                                                clock="vehicle"))  # fmt: skip
        self.recorder.start()
        self.api_port = free_udp_port()
        gcs = "none"
        if not self.config.headless:
            self.gcs_port = free_udp_port()
            gcs = f"127.0.0.1:{self.gcs_port}"
        sitl = self.spawn("sitl", ["sitl", "--lockstep", "--initial", "paper",
                                    "--bind", "127.0.0.1",
                                    "--api", f"127.0.0.1:{self.api_port}", "--api-local-port", "0",
                                    "--gcs", gcs, "--gcs-local-port", "0",
                                    "--out", f"udpout:127.0.0.1:{self.recorder.port}",
                                    "--out-mode", "onboard"])  # fmt: skip
        self.say("starting the SITL (lockstep, paper initial state) ...")
        if self.config.headless:
            # The first flight's program starts beside the SITL, waiting for its heartbeat:
            # its start-up overlaps the SITL's kernel compile/load on the other core. With
            # the GCS, the flights wait for the GCS to be up (``make_demo_app``).
            self.first_flight = self.start_flight(
                "paper", PAPER_ARGS, heartbeat_timeout_s=self.config.ready_timeout_s)
        try:
            self.say(sitl.wait_ready(self.config.ready_timeout_s))
        except ChildError as exc:
            raise DemoError(str(exc)) from None

    def start_flight(self, label: str, args: Sequence[str],
                     heartbeat_timeout_s: float | None = None) -> Child:  # fmt: skip
        """Start one ``quadlink offboard --json`` flight (``fly`` waits for it)."""
        self.say(f"{label}: quadlink offboard {' '.join(args)}")
        wait = [] if heartbeat_timeout_s is None else ["--timeout", f"{heartbeat_timeout_s:g}"]
        return self.spawn(label, ["offboard", "--url", f"udpin:127.0.0.1:{self.api_port}",
                                   "--json", *wait, *args],  # lockstep: the vehicle says so
                          on_line=lambda line: self.say(f"  {label}: {line}"))  # fmt: skip

    def fly(self, label: str, args: Sequence[str]) -> dict[str, Any]:
        """One ``quadlink offboard --json`` flight (the one started beside the SITL if it
        is ``label``); its figures, or DemoError."""
        child = self.first_flight
        if child is None or child.name != label:
            child = self.start_flight(label, args)
        self.first_flight = None
        self._finish(child, f"{label} flight", "quadlink offboard:")
        summary = json.loads("".join(child.stdout))
        self.flights[label] = summary
        return summary

    def fly_all(self) -> None:
        paper = self.fly("paper", PAPER_ARGS)
        self.say(f"paper: z settled (2 %) at {paper['settle_2pct_s']['z']:.1f} s, handed back "
                 f"in {paper['handback']}")  # fmt: skip
        plan = self.config.out_dir / "waypoints.json"
        plan.write_text(json.dumps(waypoint_plan(self.config.altitude_m), indent=2) + "\n")
        # The mission's vehicle starts while the waypoints fly (lockstep keeps one core
        # busy; its start-up and kernel load take the other), disarmed on the ground.
        mission_sitl, port = self.start_mission_vehicle()
        wp = self.fly("waypoints", ["--scenario", "waypoints", "--waypoints", str(plan)])
        self.say(f"waypoints: final z {wp['final']['z_m']:.3f} m, handed back in {wp['handback']}")
        self.fly_mission(mission_sitl, port)

    def start_mission_vehicle(self) -> tuple[Child, int]:
        """The second vehicle (system 2, free-running) and its API port, recorded to
        ``mission.tlog``; ``fly_mission`` waits for its READY."""
        from quadlink.apps import demo_mission
        from quadlink.logs.recorder import Recorder, RecorderConfig

        out = self.config.out_dir
        self.mission_recorder = Recorder(RecorderConfig(out / "mission.tlog", clock="vehicle"))
        self.mission_recorder.start()
        port = free_udp_port()
        gcs = f"127.0.0.1:{self.gcs_port}" if self.gcs_port else "none"
        sitl = self.spawn("mission-sitl", [
            "sitl", "--sysid", "2", "--speedup", str(demo_mission.SPEEDUP), "--bind", "127.0.0.1",
            "--api", f"127.0.0.1:{port}", "--api-local-port", "0",
            "--gcs", gcs, "--gcs-local-port", "0",
            "--out", f"udpout:127.0.0.1:{self.mission_recorder.port}",
            "--out-mode", "onboard"])  # fmt: skip
        return sitl, port

    def fly_mission(self, sitl: Child, port: int) -> None:
        """The second vehicle flies the square mission of ``demo_mission`` in
        AUTO.MISSION, uploaded and started with ``quadlink mission``."""
        from quadlink.apps import demo_mission

        out = self.config.out_dir
        plan = demo_mission.write_square_plan(out / "mission.plan")
        self.say(f"mission: a second vehicle (system 2, {demo_mission.SPEEDUP}x) for "
                 f"{len(plan.items)} items in AUTO.MISSION ...")  # fmt: skip
        try:
            sitl.wait_ready(self.config.ready_timeout_s)
        except ChildError as exc:
            raise DemoError(f"mission vehicle: {exc}") from None
        url = f"udpin:127.0.0.1:{port}"
        wall0 = time.monotonic()
        self._run("mission upload", ["mission", "upload", str(out / "mission.plan"), "--url", url])
        self._run("mission start", ["mission", "start", "--wait", "--wait-timeout",
                                    str(self.config.flight_timeout_s), "--url", url])  # fmt: skip
        self.flights["mission"] = {"items": len(plan.items),
                                   "wall_s": round(time.monotonic() - wall0, 2)}  # fmt: skip
        sitl.stop()
        self.say(f"mission: complete in {self.flights['mission']['wall_s']:.1f} s wall")

    def _run(self, label: str, args: Sequence[str]) -> None:
        """One short ``quadlink`` command to its end; DemoError with its last line if it failed."""
        child = self.spawn(label, args, on_line=lambda line: self.say(f"  {label}: {line}"))
        self._finish(child, label, "quadlink mission:")
        for line in child.stdout:
            self.say(f"  {label}: {line.rstrip()}")

    def _finish(self, child: Child, what: str, error_prefix: str) -> None:
        """Wait for ``child`` (at most the flight timeout) and stop it; DemoError with its
        last ``error_prefix`` line (or its exit status) unless it exited 0."""
        try:
            child.proc.wait(timeout=self.config.flight_timeout_s)
        except subprocess.TimeoutExpired:
            raise DemoError(f"{what} took longer than "
                            f"{self.config.flight_timeout_s:g} s") from None  # fmt: skip
        finally:
            child.stop()
        if self.cancelled.is_set():
            raise DemoError(f"{what} stopped")
        if child.proc.returncode != 0:
            err = [ln for ln in child.stderr if ln.startswith(error_prefix)]
            why = err[-1].strip() if err else f"exit status {child.proc.returncode}"
            raise DemoError(f"{what} failed: {why}")

    def stop(self) -> None:
        """Every child, newest first, then the recorder: always, and only once each."""
        with self.lock:
            self.cancelled.set()
            children = list(self.children)
        for child in reversed(children):
            child.stop()
        for recorder in (self.recorder, self.mission_recorder):
            if recorder is not None:
                recorder.stop()


def hold_error(records: Sequence[Any], altitude_m: float, flight_index: int = 2
               ) -> dict[str, float] | None:  # fmt: skip
    """Worst altitude and horizontal error over the last ``HOLD_WINDOW_S`` of the
    ``flight_index``-th OFFBOARD stretch of the log (from its heartbeats), at the origin."""
    from quadlink.mavlink.px4_modes import Px4MainMode, decode_custom_mode

    stretch, in_offboard = 0, False
    samples: list[tuple[float, float, float]] = []
    for rec in records:
        msg = rec.msg
        if msg.get_srcComponent() != 1:
            continue
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            now = decode_custom_mode(msg.custom_mode)[0] == Px4MainMode.OFFBOARD
            stretch += now and not in_offboard
            in_offboard = now
        elif kind == "LOCAL_POSITION_NED" and in_offboard and stretch == flight_index:
            samples.append((msg.time_boot_ms / 1e3, -msg.z, math.hypot(msg.x, msg.y)))
    if not samples:
        return None
    t_end = samples[-1][0]
    window = [s for s in samples if s[0] >= t_end - HOLD_WINDOW_S]
    return {"altitude_m": max(abs(z - altitude_m) for _, z, _ in window),
            "horizontal_m": max(h for _, _, h in window)}  # fmt: skip


def delivered_thrust_peaks(records: Sequence[Any], params: Any = None) -> list[float]:
    """Peak collective thrust the rotors delivered (N) in each OFFBOARD stretch of the log,
    in order: U1 of the rotor speeds the vehicle reports (ACTUATOR_OUTPUT_STATUS, 10 Hz,
    after the mixer's saturation) through ``sitl.plant.mixer.rotor_controls``, the one
    definition of eq. 2.21. ``params``: the vehicle's ``QuadParams`` (the SITL's default)."""
    import numpy as np

    from quadlink.mavlink.px4_modes import Px4MainMode, decode_custom_mode
    from quadlink.model import PAPER_PARAMS
    from sitl.plant.mixer import rotor_controls

    p = (PAPER_PARAMS if params is None else params).as_array()
    peaks: list[float] = []
    in_offboard = False
    for rec in records:
        msg = rec.msg
        if msg.get_srcComponent() != 1:
            continue
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            now = decode_custom_mode(msg.custom_mode)[0] == Px4MainMode.OFFBOARD
            if now and not in_offboard:
                peaks.append(math.nan)  # NaN until a sample: no data is not 0 N
            in_offboard = now
        elif kind == "ACTUATOR_OUTPUT_STATUS" and in_offboard:
            speeds = np.array(msg.actuator[:4], dtype=np.float64)
            u1 = float(rotor_controls(speeds, p)[0])
            peaks[-1] = u1 if math.isnan(peaks[-1]) else max(peaks[-1], u1)
    return peaks


def judge(session: Session, hold: dict[str, float] | None) -> list[tuple[str, str, str, bool]]:
    """(what, measured, target, met) for the summary table."""
    rows: list[tuple[str, str, str, bool]] = []
    paper = session.flights.get("paper")
    if paper is not None:
        z = paper["settle_2pct_s"]["z"]
        lo, hi = PAPER_Z_SETTLE_S * (1 - PAPER_TOLERANCE), PAPER_Z_SETTLE_S * (1 + PAPER_TOLERANCE)
        rows.append(("paper: z settling (2 %)", f"{z:.1f} s", f"{lo:.0f}..{hi:.0f} s",
                     z is not None and lo <= z <= hi))  # fmt: skip
        s = paper["settle_2pct_s"]
        rows.append(
            (
                "paper: phi/theta/psi settling",
                f"{s['phi']:.2f}/{s['theta']:.2f}/{s['psi']:.2f} s",
                "< 5 s",
                all(s[k] is not None and s[k] < 5.0 for k in ("phi", "theta", "psi")),
            )
        )
        rows += _thrust_rows("paper", paper)
        rows.append(("paper: handback", str(paper["handback"]), "AUTO.LAND",
                     paper["handback"] == "AUTO.LAND"))  # fmt: skip
    wp = session.flights.get("waypoints")
    if wp is not None:
        rows += _thrust_rows("waypoints", wp)
        if hold is not None:
            rows.append(
                (
                    "waypoints: hold altitude error",
                    f"{hold['altitude_m']:.3f} m",
                    f"<= {HOLD_TOLERANCE_M} m",
                    hold["altitude_m"] <= HOLD_TOLERANCE_M,
                )
            )
            rows.append(
                (
                    "waypoints: hold horizontal error",
                    f"{hold['horizontal_m']:.3f} m",
                    f"<= {HOLD_TOLERANCE_M} m",
                    hold["horizontal_m"] <= HOLD_TOLERANCE_M,
                )
            )
        else:
            rows.append(("waypoints: hold error", "no samples", "", False))
        rows.append(("waypoints: handback", str(wp["handback"]), "AUTO.LOITER",
                     wp["handback"] == "AUTO.LOITER"))  # fmt: skip
    return rows


def _thrust_rows(label: str, flight: dict[str, Any]) -> list[tuple[str, str, str, bool]]:
    """Peak thrust commanded (the controller's U1, unclamped) and delivered (the rotors'),
    apart: a command far above what the rotors give is what the chattering law does, and
    the table must not read as if the vehicle produced it."""
    thrust = flight.get("thrust_n", {})
    commanded = thrust.get("commanded_peak", flight["peak_abs"]["U1"])
    rows = [(f"{label}: peak thrust U1 commanded", f"{commanded:.2f} N", "", True)]
    delivered = thrust.get("delivered_peak")
    top = thrust.get("vehicle_max", math.nan)
    shown = "no ACTUATOR_OUTPUT_STATUS" if delivered is None else f"{delivered:.2f} N"
    # Physics, not a tolerance: rotors at most at full speed give at most their maximum.
    within = delivered is not None and delivered <= top * (1.0 + 1e-6)
    rows.append((f"{label}: peak thrust U1 delivered", shown, f"<= {top:.2f} N (rotors' max)",
                 within))  # fmt: skip
    return rows


def _table(rows: Sequence[tuple[str, str, str, bool]]) -> str:
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    w2 = max(len(r[2]) for r in rows)
    lines = [f"{'':<{w0}}  {'measured':<{w1}}  {'target':<{w2}}  ok"]
    for what, got, target, ok in rows:
        lines.append(f"{what:<{w0}}  {got:<{w1}}  {target:<{w2}}  "
                     f"{('yes' if ok else 'NO') if target else ''}")  # fmt: skip
    return "\n".join(lines)


def make_demo_app(session: Session, director: threading.Thread) -> Any:
    """The GCS on the SITL's GCS link; ``director`` (the flights) starts once it is up,
    and every progress line also shows as a notification."""
    from gcs.app import GcsConfig, make_app

    app = make_app(GcsConfig(url=f"udpin:127.0.0.1:{session.gcs_port}"))
    app.title = "quadlink demo"
    say = session.say

    def to_screen(line: str) -> None:
        say(line)
        if not line.startswith("  "):  # the flights' own chatter stays in the log
            try:
                app.call_from_thread(app.notify, line, timeout=6)
            except RuntimeError:
                pass  # the app is not running (yet, or any more)

    session.say = to_screen
    app.call_later(director.start)
    return app


def main(argv: Sequence[str] | None = None) -> int:
    return run_main("quadlink demo", lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    p = ArgumentParser(prog="quadlink demo", description=(
        "Start the SITL, fly the paper scenario and a waypoint/hover sequence with the "
        "offboard HOSMC, record a .tlog, plot it and check the flight met its targets "
        "(exit 0 only then). With the terminal GCS attached unless --headless."))  # fmt: skip
    p.add_argument(
        "--headless", action="store_true", help="no GCS: progress lines and a summary table"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="output folder (default: ./quadlink-demo-YYYYmmdd-HHMMSS)",
    )
    args = p.parse_args(argv)
    out = args.out or Path(time.strftime("quadlink-demo-%Y%m%d-%H%M%S"))
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create {out}: {exc.strerror}") from None
    config = DemoConfig(out_dir=out, headless=args.headless)
    wall0 = time.monotonic()
    progress: list[str] = []

    def say(line: str) -> None:
        progress.append(line)
        if config.headless:
            print(f"[{time.monotonic() - wall0:6.1f} s] {line}", flush=True)

    session = Session(config, say)
    errors: list[str] = []

    def direct() -> None:
        try:
            session.fly_all()
            session.say("flights done" + ("" if config.headless else "; q quits"))
        except DemoError as exc:
            errors.append(str(exc))
            session.say(f"failed: {exc}")
        except Exception as exc:  # noqa: BLE001 - reported in one line, children still stopped
            errors.append(f"{type(exc).__name__}: {exc}")

    def on_term(signum: int, frame: Any) -> None:
        raise Stop

    previous = signal.signal(signal.SIGTERM, on_term)
    try:
        session.start_vehicle()
        if config.headless:
            direct()
        else:
            director = threading.Thread(target=direct, name="demo-flights", daemon=True)
            make_demo_app(session, director).run()
            if director.is_alive():  # quit before the flights ended: nothing to judge
                session.stop()
                director.join(timeout=10.0)
                print(f"quadlink demo: GCS closed before the flights ended; everything "
                      f"stopped (log so far in {out})", file=sys.stderr)  # fmt: skip
                return 1
    except DemoError as exc:
        errors.append(str(exc))
    except (KeyboardInterrupt, Stop):
        session.stop()
        print("quadlink demo: interrupted; everything stopped", file=sys.stderr)
        return 130
    finally:
        session.stop()
        signal.signal(signal.SIGTERM, previous)
    return _report(session, out, errors, time.monotonic() - wall0)


def _report(session: Session, out: Path, errors: list[str], wall_s: float) -> int:
    """Plots, the summary table and the verdict, from the recorded log."""
    from quadlink.logs.plot import write_plots
    from quadlink.logs.tlogfile import TlogError, read_tlog

    tlog = out / "flight.tlog"
    files: list[Path] = []
    hold = None
    try:
        records = read_tlog(tlog)
        files = [tlog, *write_plots(records, out)]
        hold = hold_error(records, session.config.altitude_m)
        for label, peak in zip(("paper", "waypoints"), delivered_thrust_peaks(records),
                               strict=False):  # fmt: skip
            if label in session.flights and not math.isnan(peak):
                session.flights[label].setdefault("thrust_n", {})["delivered_peak"] = peak
    except TlogError as exc:
        errors.append(str(exc))
    mission_rows: list[tuple[str, str, str, bool]] = []
    if "mission" in session.flights:
        try:
            mission_rows = _mission_report(out, files, session.flights["mission"])
        except TlogError as exc:
            errors.append(str(exc))
    plan = out / "waypoints.json"
    if plan.exists():
        files.append(plan)
    summary = out / "summary.json"
    rows = judge(session, hold) + mission_rows
    ok = not errors and bool(rows) and all(r[3] for r in rows) and len(session.flights) == 3
    report = {"ok": ok, "wall_s": wall_s, "errors": errors, "hold": hold,
              "flights": session.flights, "checks": [list(r) for r in rows]}  # fmt: skip
    summary.write_text(json.dumps(report, indent=2) + "\n")
    files.append(summary)
    print()
    if rows:
        print(_table(rows))
    frames = session.recorder.frames if session.recorder is not None else 0
    print(f"\nfolder: {out}  ({frames} frames recorded)")
    for path in files:
        print(f"  {path}")
    for err in errors:
        print(f"quadlink demo: {err}", file=sys.stderr)
    print(f"demo {'PASSED' if ok else 'FAILED'} in {wall_s:.1f} s wall")
    return 0 if ok else 1


def _mission_report(out: Path, files: list[Path], flight: dict[str, Any]
                    ) -> list[tuple[str, str, str, bool]]:  # fmt: skip
    """The mission's track plot, and a row per waypoint: the track came within the
    plan's acceptance radius of it."""
    from quadlink.apps import demo_mission
    from quadlink.logs.tlogfile import read_tlog
    from quadlink.mission.files import read_mission

    records = read_tlog(out / "mission.tlog")
    plan = read_mission(out / "mission.plan")
    files += [out / "mission.plan", out / "mission.tlog",
              demo_mission.write_track_plot(records, plan, out / "mission_track.png")]  # fmt: skip
    closest = demo_mission.closest_approach_m(demo_mission.track_ned(records),
                                              demo_mission.waypoints_ned(plan))  # fmt: skip
    flight["closest_approach_m"] = {str(k): round(v, 3) for k, v in closest.items()}
    radius = demo_mission.ACCEPT_RADIUS_M
    return [(f"mission: waypoint {seq} passed within", f"{d:.2f} m", f"<= {radius:g} m",
             d <= radius) for seq, d in closest.items()]  # fmt: skip
