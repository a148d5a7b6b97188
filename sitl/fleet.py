"""A fleet in one process: ``quadlink sitl --count N`` runs N full vehicles on one clock.

Each vehicle is a whole ``Vehicle`` (modes, commands with ACKs, parameters, offboard,
failsafes, signing) with its own ``Runner`` for its links: its own codecs (sequence
numbers and signing per vehicle and link), its own sockets, the single vehicle's packing
of a flush's frames into datagrams. What the fleet adds is one clock and one loop: every
wake-up brings every vehicle to the same simulated time and flushes it, and the loop
sleeps until the earliest telemetry deadline of the fleet, but at least ``tick_s``, so
the fleet's datagrams go out in as few wake-ups as the streams allow.

Quiet vehicles (disarmed, or Hold in the air) cost one compiled call per telemetry
deadline (``Vehicle._quiet_steps``), and all vehicles start on the same schedule, so
their deadlines coincide and a wake-up serves them all; measured in docs/benchmarks.md
(Fleet), the cost that is left is building, encoding and sending the telemetry.

Ports follow PX4's multi-vehicle SITL (PX4-Autopilot
ROMFS/px4fmu_common/init.d-posix/px4-rc.mavlink, instance i): the GCS link listens on
18570 + i and sends to 14550 (every vehicle to the same GCS port), the API link listens
on 14580 + i and sends to 14540 + i, or to 14549 from instance 10 on ("use the same
ports for more than 10 instances to avoid port overlaps": 14550 is the GCS's and
14580 + i the fleet's own). A given ``--gcs-local-port``/``--api-local-port`` is the
base of the same numbering (0: any free port for every vehicle), ``--api HOST:PORT``
the base of the API remotes. System ids are ``--sysid-base`` + i; MAVLink has 254 of
them (uint8, 255 is the GCS's by convention), so past 254 they wrap and such vehicles
are told apart by their ports only.

Vehicles spawn on a square grid ``spacing`` metres apart, north then east: each keeps
its own local frame at its own home (as PX4's vehicles each have their own EKF origin),
and each home is the first one shifted by the vehicle's grid offset, so the global
positions (GLOBAL_POSITION_INT, HOME_POSITION) lie on the grid.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import math
import resource
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from quadlink.geo import ned_to_latlon_deg
from quadlink.io.tcp import TcpServerSpec
from quadlink.io.udp import UdpEndpoint, UdpEndpointSpec
from quadlink.mavlink.endpoints import ARDUPILOT_INSTANCE_STRIDE
from quadlink.mavlink.tlog import TlogWriter
from sitl.autopilot.config import VehicleConfig
from sitl.autopilot.vehicle import Vehicle
from sitl.runner import (
    BEHIND_WARN_S,
    MAX_BATCH_SIM_S,
    MAX_SLEEP_S,
    Runner,
    RunnerConfig,
    serve,
)  # fmt: skip

#: Largest fleet: 1000 vehicles are 2000 sockets, under the usual 1024-per-process file
#: limit only once it is raised (``serve_fleet`` raises the soft limit to the hard one).
MAX_COUNT = 1000
#: MAVLink system ids a vehicle can have (uint8; 0 is broadcast, 255 the GCS convention).
MAX_SYSID = 254
#: PX4 px4-rc.mavlink: instances from 10 on send their API link to 14540 + 9.
API_REMOTE_LAST_OFFSET = 9
#: The fleet's shortest sleep between wake-ups, wall seconds: telemetry is gathered for
#: this long and each vehicle sends one datagram per link per wake-up (50 Hz, a typical
#: radio's packet rate). Two ATTITUDE messages (100 Hz) travel together; their stamps
#: still say when each was built. Half the sends of a 10 ms tick (docs/benchmarks.md).
FLEET_TICK_S = 0.02
#: A wake-up runs at most this many ticks of simulated time (then the event loop turns).
CATCH_UP_TICKS = 5


@dataclass(frozen=True, slots=True)
class FleetLayout:
    """How many vehicles, their system ids and where they stand."""

    count: int
    sysid_base: int = 1
    spacing_m: float = 5.0
    """Distance between neighbours on the spawn grid, metres."""

    def __post_init__(self) -> None:
        if not 1 <= self.count <= MAX_COUNT:
            raise ValueError(f"count must be 1..{MAX_COUNT}")
        if not 1 <= self.sysid_base <= MAX_SYSID:
            raise ValueError(f"sysid base must be 1..{MAX_SYSID}")
        if not (math.isfinite(self.spacing_m) and self.spacing_m >= 0.0):
            raise ValueError("spacing must be >= 0 m")

    @property
    def columns(self) -> int:
        """Vehicles per grid row: the smallest square that holds the fleet."""
        return math.isqrt(self.count - 1) + 1

    def system_id(self, index: int) -> int:
        """Vehicle ``index``'s system id (wrapping past 254, see the module docstring)."""
        return (self.sysid_base - 1 + index) % MAX_SYSID + 1

    @property
    def ids_unique(self) -> bool:
        return self.count <= MAX_SYSID

    def grid_offset_m(self, index: int) -> tuple[float, float]:
        """(north, east) of vehicle ``index`` from vehicle 0, metres."""
        row, column = divmod(index, self.columns)
        return row * self.spacing_m, column * self.spacing_m


def vehicle_configs(base: VehicleConfig, layout: FleetLayout) -> list[VehicleConfig]:
    """One config per vehicle: ``base`` with its system id and its home on the grid."""
    configs = []
    for i in range(layout.count):
        north, east = layout.grid_offset_m(i)
        lat, lon = ned_to_latlon_deg(north, east, base.home_lat_deg, base.home_lon_deg)
        configs.append(replace(base, system_id=layout.system_id(i),
                               home_lat_deg=lat, home_lon_deg=lon))  # fmt: skip
    return configs


def vehicle_specs(base: Sequence[UdpEndpointSpec | TcpServerSpec], index: int
                  ) -> list[UdpEndpointSpec | TcpServerSpec]:  # fmt: skip
    """Vehicle ``index``'s links from the single vehicle's (instance 0's) specs, numbered
    as PX4 numbers its instances: fixed local ports + index (0 stays 0: any), the API
    remote + index up to 9, every other remote shared (the GCS, ``--out``); the ArduPilot
    flavour's TCP servers as ArduPilot SITL numbers its instances, + 10 per vehicle."""
    specs: list[UdpEndpointSpec | TcpServerSpec] = []
    for spec in base:
        if isinstance(spec, TcpServerSpec):
            tcp_port = spec.bind_port + ARDUPILOT_INSTANCE_STRIDE * index if spec.bind_port else 0
            specs.append(replace(spec, bind_port=tcp_port))
            continue
        port = spec.bind_port + index if spec.bind_port else 0
        remote = spec.remote
        if spec.name == "api" and remote is not None:
            remote = (remote[0], remote[1] + min(index, API_REMOTE_LAST_OFFSET))
        specs.append(replace(spec, bind_port=port, remote=remote))
    return specs


class FleetRunner:
    """Drives many vehicles, each through its own ``Runner``, on one clock and one loop."""

    def __init__(
        self,
        runners: Sequence[Runner],
        config: RunnerConfig,
        clock: Callable[[], float] = time.monotonic,
        warn: Callable[[str], None] = lambda line: None,
        tick_s: float = FLEET_TICK_S,
    ) -> None:
        if not runners:
            raise ValueError("a fleet needs at least one vehicle")
        if config.lockstep:
            raise ValueError("a fleet runs on the clock, not lockstep")
        self.runners = list(runners)
        self.config = config
        self._clock = clock
        self._warn = warn
        self.tick_s = tick_s
        self._stop = asyncio.Event()
        self._wall0 = 0.0
        self._sim0 = 0.0
        self._behind_warned = False
        self.wakeups = 0

    @property
    def vehicles(self) -> list[Vehicle]:
        return [r.vehicle for r in self.runners]

    async def open(self) -> None:
        """Bind every vehicle's endpoints; OSError if one cannot be bound (all closed)."""
        try:
            for runner in self.runners:
                await runner.open()
        except OSError:
            self.close()
            raise

    def close(self) -> None:
        for runner in self.runners:
            runner.close()

    def stop(self) -> None:
        self._stop.set()

    def ready_line(self) -> str:
        first = self.runners[0]
        parts = ["READY", f"count={len(self.runners)}"]
        for runner in self.runners:
            sysid = runner.vehicle.config.system_id
            for link in runner.links:
                assert link.endpoint is not None
                parts.append(f"{link.name}.{sysid}=" + link.spec.describe(
                    link.endpoint.local_port).partition("=")[2])  # fmt: skip
        # The rest as the single vehicle's READY line has it (speedup, world, ...).
        tail = first.ready_line().split()
        parts += [t for t in tail if t.partition("=")[0] in (
            "speedup", "lockstep", "physics_hz", "signing", "world", "wind", "seed",
            "controller")]  # fmt: skip
        return " ".join(parts)

    def datagrams_sent(self) -> int:
        """Datagrams handed to the kernel so far, every vehicle and link."""
        return sum(link.endpoint.datagrams_sent for r in self.runners for link in r.links
                   if isinstance(link.endpoint, UdpEndpoint))  # fmt: skip

    def summary_line(self) -> str:
        t_sim = min(v.now_s for v in self.vehicles)
        rx = tx = errors = 0
        for runner in self.runners:
            c = runner.counters()
            rx, tx = rx + c.messages, tx + c.sent
            errors += runner.handler_errors
        return (f"STOPPED count={len(self.runners)} t_sim={t_sim:.3f} rx_messages={rx} "
                f"tx_messages={tx} handler_errors={errors} wakeups={self.wakeups} "
                f"speedup_achieved={self.achieved_speedup():.2f}")  # fmt: skip

    # --- time ---

    def achieved_speedup(self) -> float:
        """Simulated seconds per wall second since ``run()`` began, the slowest vehicle's."""
        wall = self._clock() - self._wall0
        slowest = min(v.now_s for v in self.vehicles)
        return (slowest - self._sim0) / wall if wall > 0.0 else math.nan

    def _sim_target(self) -> float:
        target = self._sim0 + (self._clock() - self._wall0) * self.config.speedup
        if self.config.duration_s is not None:
            target = min(target, self.config.duration_s)
        return target

    def _check_pace(self, slowest_s: float) -> None:
        speedup = self.config.speedup
        if self._behind_warned or math.isinf(speedup):
            return
        lag_wall_s = (self._sim_target() - slowest_s) / speedup
        if lag_wall_s > BEHIND_WARN_S:
            self._behind_warned = True
            self._warn(f"the fleet falls behind the clock: {self.achieved_speedup():.2f}x so "
                       f"far, {lag_wall_s:.1f} s behind (this machine cannot hold "
                       f"{len(self.runners)} vehicles at {speedup:g}x)")  # fmt: skip

    async def run(self) -> None:
        """Run until ``stop()`` (or ``duration_s`` of simulated time)."""
        wall0 = self._clock()
        self._wall0 = wall0
        self._sim0 = min(v.now_s for v in self.vehicles)
        for runner in self.runners:
            runner.start_clock(wall0)
            runner.flush()
        speedup = self.config.speedup
        free_running = math.isinf(speedup)
        # Most simulated time one wake-up runs: a few ticks' worth, so a slow wake-up
        # (a busy machine, a big fleet) catches up on the next instead of falling behind.
        batch = max(MAX_BATCH_SIM_S, CATCH_UP_TICKS * self.tick_s) * (
            1.0 if free_running else max(1.0, speedup))
        duration = self.config.duration_s
        runners = self.runners
        while not self._stop.is_set():
            self.wakeups += 1
            target = self._sim_target()
            slowest = math.inf
            earliest = math.inf
            for runner in runners:
                vehicle = runner.vehicle
                vehicle.advance_to(min(target, vehicle.now_s + batch))
                runner.flush(hold=free_running)
                slowest = min(slowest, vehicle.now_s)
                earliest = min(earliest, vehicle.next_deadline_s())
            self._check_pace(slowest)
            if duration is not None and slowest >= duration - 1e-9:
                break
            if free_running:
                await asyncio.sleep(0)
                continue
            wake_sim = min(earliest, slowest + MAX_SLEEP_S * speedup)
            delay = (wake_sim - self._sim0) / speedup - (self._clock() - self._wall0)
            if delay <= 0.0:
                await asyncio.sleep(0)  # behind: no tick to wait for, only the loop's turn
            else:
                await asyncio.sleep(min(max(delay, self.tick_s), max(self.tick_s, MAX_SLEEP_S)))
        for runner in runners:
            runner.flush()  # whatever was held back


# --- the command line (``quadlink sitl --count N``; parsed by sitl/cli.py) ---


def check_fleet_args(args: argparse.Namespace) -> FleetLayout:
    """The layout asked for; ``UsageError`` for what a fleet cannot do."""
    from quadlink.cliutil import UsageError

    for flag, given in (("--instance", args.instance != 0), ("--sysid", args.sysid is not None),
                        ("--lockstep", args.lockstep)):  # fmt: skip
        if given:
            raise UsageError(f"--count and {flag} exclude each other "
                             "(a fleet: --sysid-base, one clock)")  # fmt: skip
    if args.tlog is not None and args.tlog.exists() and not args.tlog.is_dir():
        raise UsageError(f"--count: --tlog {args.tlog} is a file; a fleet records into a "
                         "folder, one .tlog per vehicle")  # fmt: skip
    if any(not text.endswith(":0") for text in args.inputs):
        raise UsageError("--count: --in needs port 0 (every vehicle binds its own)")
    try:
        return FleetLayout(args.count, args.sysid_base, args.spacing)
    except ValueError as exc:
        raise UsageError(f"--count/--sysid-base/--spacing: {exc}") from None


def _raise_file_limit(sockets: int) -> None:
    """Room for ``sockets`` descriptors (the soft limit raised as far as the hard one)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    want = sockets + 64
    if soft != resource.RLIM_INFINITY and soft < want:
        new = want if hard == resource.RLIM_INFINITY else min(want, hard)
        resource.setrlimit(resource.RLIMIT_NOFILE, (new, hard))


def tlog_path(folder: Path, layout: FleetLayout, index: int) -> Path:
    """Vehicle ``index``'s recording in a fleet's ``--tlog`` folder: named by its PX4
    instance and system id (ids repeat past 254, instances do not)."""
    return folder / f"instance{index}-sysid{layout.system_id(index)}.tlog"


def build_fleet(
    layout: FleetLayout,
    vehicle_config: VehicleConfig,
    specs: Sequence[UdpEndpointSpec | TcpServerSpec],
    runner_config: RunnerConfig,
    params: Sequence[tuple[str, float]] = (),
    warn: Callable[[str], None] = lambda line: None,
    tlog_folder: Path | None = None,
) -> FleetRunner:
    """The vehicles (parameters set, kernels warm) and their runners, not yet bound.
    ValueError names a ``--param`` a vehicle refused; OSError a recording that cannot be
    opened (those already opened are closed)."""
    from sitl.autopilot.parameters import SetOutcome

    runners: list[Runner] = []
    for i, config in enumerate(vehicle_configs(vehicle_config, layout)):
        vehicle = Vehicle(config)
        for name, value in params:
            outcome = vehicle.params.set(name, value, force=True)
            if outcome != SetOutcome.OK:
                reasons = {SetOutcome.DOES_NOT_EXIST: "no such parameter",
                           SetOutcome.OUT_OF_RANGE: "value out of range"}  # fmt: skip
                raise ValueError(f"--param {name}={value:g}: {reasons.get(outcome, 'refused')}")
        if i == 0:
            vehicle.warm_up()  # the kernels are shared: compile/load them once
        vehicle.advance_to(vehicle.dt_s)
        vehicle.drain()
        tlog = None
        if tlog_folder is not None:
            try:
                tlog = TlogWriter(tlog_path(tlog_folder, layout, i))
            except OSError:
                close_tlogs(runners)
                raise
        runners.append(Runner(vehicle, vehicle_specs(specs, i), runner_config, tlog=tlog,
                              warn=warn))  # fmt: skip
    return FleetRunner(runners, runner_config, warn=warn)


def close_tlogs(runners: Sequence[Runner]) -> None:
    for runner in runners:
        if runner.tlog is not None:
            runner.tlog.close()


async def serve_fleet(
    layout: FleetLayout,
    vehicle_config: VehicleConfig,
    specs: Sequence[UdpEndpointSpec | TcpServerSpec],
    runner_config: RunnerConfig,
    params: Sequence[tuple[str, float]],
    tlog_folder: Path | None = None,
) -> int:
    """``quadlink sitl --count N``: build, bind, print READY, run until stopped."""

    def warn(line: str) -> None:
        print(f"quadlink sitl: warning: {line}", file=sys.stderr, flush=True)

    if not layout.ids_unique:
        warn(f"{layout.count} vehicles but {MAX_SYSID} MAVLink system ids: ids repeat past "
             f"vehicle {MAX_SYSID} (tell those apart by their ports)")  # fmt: skip
    _raise_file_limit(layout.count * (len(specs) + (tlog_folder is not None)))
    try:
        if tlog_folder is not None:
            tlog_folder.mkdir(parents=True, exist_ok=True)
        fleet = build_fleet(layout, vehicle_config, specs, runner_config, params, warn,
                            tlog_folder)  # fmt: skip
    except ValueError as exc:
        print(f"quadlink sitl: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"quadlink sitl: cannot record into {tlog_folder}: {exc.strerror or exc}",
              file=sys.stderr)  # fmt: skip
        return 2
    # The fleet's long-lived objects (vehicles, tables, codecs) out of the cyclic GC's
    # sight: a full collection would otherwise walk all of them, ever more often as the
    # telemetry allocates, a cost that grows with N times the message rate.
    gc.collect()
    gc.freeze()
    return await serve(fleet, after_close=lambda: close_tlogs(fleet.runners))
