"""``quadlink sitl``: run one simulated PX4-style quadrotor over MAVLink 2/UDP.

Parses the command line into a ``VehicleConfig``, endpoint specs and a ``RunnerConfig``,
starts the runner, prints one ``READY ...`` line once every socket is bound, and exits 0
on Ctrl-C/SIGTERM (or after ``--duration``). Bad input is one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from quadlink.cliutil import (
    RaisingArgumentParser,
    UsageError,
    add_signing_arguments,
    run_main,
    signing_key_from_args,
)
from quadlink.io.tcp import TcpServerSpec
from quadlink.io.udp import UdpEndpointSpec, parse_host_port
from quadlink.mavlink.endpoints import (
    ARDUPILOT_INSTANCE_STRIDE,
    ARDUPILOT_SERIAL_OFFSETS,
    ARDUPILOT_TCP_PORT,
)  # fmt: skip
from quadlink.mavlink.tlog import TlogWriter

#: PX4 SITL ports (docs/en/simulation/index.md): remote GCS 14550 from local 18570,
#: remote offboard API 14540 from local 14580.
GCS_REMOTE_PORT = 14550
GCS_LOCAL_PORT = 18570
API_REMOTE_PORT = 14540
API_LOCAL_PORT = 14580
#: Default homes: PX4 SITL's Zurich; ArduPilot SITL's CMAC (Canberra, locations.txt).
DEFAULT_HOMES = {"px4": "47.397742,8.545594,488.0", "ardupilot": "-35.363261,149.165230,584.0"}


def build_parser() -> argparse.ArgumentParser:
    p = RaisingArgumentParser(prog="quadlink sitl", description=(
        "Simulated PX4-style quadrotor (paper model, HOSMC or PID inner loop, a world around "
        "it) speaking MAVLink 2 over UDP. Sends to the GCS (14550) and offboard API (14540) "
        "ports first and answers whoever talks to it. See docs/sitl.md."))  # fmt: skip
    p.add_argument(
        "--instance",
        type=int,
        default=0,
        metavar="N",
        help="offset every default port by N and use sysid N+1 (multi-vehicle)",
    )
    p.add_argument("--sysid", type=int, default=None, help="MAVLink system id (default N+1)")
    p.add_argument(
        "--autopilot", default="px4", metavar="px4|ardupilot",
        help="the autopilot the vehicle shows itself as: PX4 (default) or ArduCopter "
             "(its modes, parameters, GUIDED; TCP 5760/5762/5763+10N and UDP to 14550, as "
             "ArduPilot SITL); same plant and loops",
    )  # fmt: skip
    p.add_argument(
        "--tcp-port", type=int, default=None, metavar="PORT",
        help="ardupilot: SERIAL0's TCP port (default 5760+10N; SERIAL1/2 at +2/+3; 0: any "
             "free ports)",
    )  # fmt: skip
    p.add_argument(
        "--gcs",
        default=None,
        metavar="HOST:PORT|none",
        help=f"GCS remote (default 127.0.0.1:{GCS_REMOTE_PORT}+N)",
    )
    p.add_argument(
        "--gcs-local-port",
        type=int,
        default=None,
        metavar="PORT",
        help=f"local port of the GCS link (default {GCS_LOCAL_PORT}+N; 0: any)",
    )
    p.add_argument(
        "--api",
        default=None,
        metavar="HOST:PORT|none",
        help=f"offboard API remote (default 127.0.0.1:{API_REMOTE_PORT}+N)",
    )
    p.add_argument(
        "--api-local-port",
        type=int,
        default=None,
        metavar="PORT",
        help=f"local port of the API link (default {API_LOCAL_PORT}+N; 0: any)",
    )
    p.add_argument(
        "--bind",
        default="0.0.0.0",
        metavar="HOST",
        help="address the fixed-port links bind to (default 0.0.0.0)",
    )
    p.add_argument(
        "--out",
        action="append",
        default=[],
        metavar="udpout:HOST:PORT",
        help="extra endpoint that sends to HOST:PORT first (repeatable)",
    )
    p.add_argument(
        "--out-mode", choices=("normal", "onboard"), default="normal",
        help="the --out links' default streams, as PX4's `mavlink start -m`: normal (a "
             "GCS's, the default) or onboard (the API link's full rates, e.g. for a logger)",
    )  # fmt: skip
    p.add_argument(
        "--in",
        dest="inputs",
        action="append",
        default=[],
        metavar="udpin:HOST:PORT",
        help="extra endpoint listening on HOST:PORT, answering peers (repeatable)",
    )
    p.add_argument(
        "--speedup",
        default="1",
        metavar="X|max",
        help="simulated seconds per wall second (default 1; 'max': free-running)",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="advance physics only on client request (see docs/sitl.md)",
    )
    p.add_argument(
        "--lockstep-period-ms",
        type=float,
        default=4.0,
        metavar="MS",
        help="simulated time one setpoint advances in lockstep (default 4)",
    )
    p.add_argument("--physics-hz", type=float, default=1000.0, help="physics rate (default 1000)")
    p.add_argument(
        "--initial",
        choices=("ground", "paper"),
        default="ground",
        help="'paper': eq. 3.17 (z=6 m, 10 deg offsets), plant held until armed",
    )
    p.add_argument("--integrator", choices=("euler", "rk4"), default="euler")
    p.add_argument(
        "--home",
        default=None,
        metavar="LAT,LON,ALT",
        help="home position, degrees and metres AMSL (default PX4's Zurich; ardupilot: "
             "ArduPilot SITL's CMAC)",
    )
    p.add_argument(
        "--no-mavlink1", action="store_true", help="drop (and count) incoming MAVLink 1 frames"
    )
    p.add_argument(
        "--no-pack", action="store_true",
        help="one MAVLink frame per datagram (default: a flush's frames packed up to 1400 B)",
    )  # fmt: skip
    p.add_argument(
        "--duration", type=float, default=None, metavar="S", help="exit after S simulated seconds"
    )
    p.add_argument(
        "--tlog", type=Path, default=None, metavar="FILE",
        help="record every message in and out as a .tlog, stamped on the vehicle's clock "
             "(with --count: a folder, one instanceI-sysidK.tlog per vehicle)",
    )  # fmt: skip
    p.add_argument(
        "--param", action="append", default=[], metavar="NAME=VALUE",
        help="set a parameter at start-up (repeatable), e.g. COM_DISARM_PRFLT=0",
    )  # fmt: skip
    world = p.add_argument_group("world and controller (docs/sitl.md, World)")
    world.add_argument(
        "--world", default="calm", metavar="NAME|FILE",
        help="the simulated world: a named world (calm, const_wind, noisy_sensors, ...) or a "
             "TOML file (default calm)",
    )  # fmt: skip
    world.add_argument(
        "--wind", default=None, metavar="N,E,D",
        help="constant wind, the air's velocity in NED m/s (replaces the world's mean wind)",
    )  # fmt: skip
    world.add_argument(
        "--seed", default="0", metavar="N",
        help="seed of the world's random streams (turbulence, sensor noise; default 0)",
    )  # fmt: skip
    world.add_argument(
        "--attitude-controller", default="hosmc", metavar="hosmc|pid",
        help="inner loop of every mode: the paper's super-twisting HOSMC (default) or the "
             "PX4-style PID cascade",
    )  # fmt: skip
    add_signing_arguments(p)
    add_fleet_arguments(p)
    return p


def add_fleet_arguments(p: argparse.ArgumentParser) -> None:
    """``--count N`` and its layout (sitl/fleet.py; docs/sitl.md, Fleet)."""
    fleet = p.add_argument_group("fleet: N vehicles in one process (docs/sitl.md, Fleet)")
    fleet.add_argument(
        "--count", type=int, default=None, metavar="N",
        help="run N vehicles (1..1000), PX4's multi-vehicle ports: vehicle i's GCS link "
             "from 18570+i to 14550, its API link from 14580+i to 14540+i (14549 from i=10)",
    )  # fmt: skip
    fleet.add_argument("--sysid-base", type=int, default=1, metavar="ID",
                       help="system id of the first vehicle (default 1; then +1 each)")
    fleet.add_argument("--spacing", type=float, default=5.0, metavar="M",
                       help="spawn grid spacing, metres; homes shifted to match (default 5)")


def world_from_args(world_text: str, wind_text: str | None):  # noqa: ANN201 - World
    """The ``--world`` (name or TOML file) with ``--wind`` as its mean wind; UsageError."""
    from sitl import world as worldlib

    try:
        world = worldlib.world_from_arg(world_text)
    except worldlib.WorldError as exc:
        raise UsageError(f"--world: {exc}") from None
    if wind_text is not None:
        try:
            wind = tuple(float(v) for v in wind_text.split(","))
        except ValueError:
            wind = ()
        if len(wind) != 3 or not all(math.isfinite(v) for v in wind):
            raise UsageError(f"--wind expects N,E,D in m/s (three numbers), got {wind_text!r}")
        try:
            world = worldlib.with_constant_wind(world, wind)
        except worldlib.WorldError as exc:
            raise UsageError(f"--wind: {exc}") from None
    return world


def _endpoint(text: str, kind: str, name: str) -> UdpEndpointSpec:
    prefix = f"{kind}:"
    if not text.startswith(prefix):
        raise UsageError(
            f"--{'out' if kind == 'udpout' else 'in'} expects {kind}:HOST:PORT, got {text!r}"
        )
    try:
        host, port = parse_host_port(text[len(prefix) :])
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if kind == "udpout":
        if port == 0:
            raise UsageError(f"udpout needs a real port: {text!r}")
        return UdpEndpointSpec(name, "0.0.0.0", 0, (host if host != "0.0.0.0" else "127.0.0.1",
                                                    port))  # fmt: skip
    return UdpEndpointSpec(name, host, port, None)


def _fixed_link(
    name: str,
    remote_text: str | None,
    default_remote_port: int,
    local_port: int | None,
    default_local: int,
    instance: int,
    bind: str,
) -> UdpEndpointSpec | None:
    if remote_text is not None and remote_text.lower() == "none":
        return None
    if remote_text is None:
        remote = ("127.0.0.1", default_remote_port + instance)
    else:
        try:
            remote = parse_host_port(remote_text)
        except ValueError as exc:
            raise UsageError(f"--{name}: {exc}") from None
        if remote[1] == 0:
            raise UsageError(f"--{name}: port 0 is not a destination")
    local = default_local + instance if local_port is None else local_port
    if not 0 <= local <= 65535:
        raise UsageError(f"--{name}-local-port out of range: {local}")
    return UdpEndpointSpec(name, bind, local, remote)


def ardupilot_tcp_links(instance: int, tcp_port: int | None, bind: str) -> list[TcpServerSpec]:
    """SERIAL0..2 as ArduPilot SITL listens: TCP servers on 5760, 5762, 5763 (+10 N)."""
    base = ARDUPILOT_TCP_PORT + ARDUPILOT_INSTANCE_STRIDE * instance if tcp_port is None \
        else tcp_port
    if not 0 <= base <= 65535 - max(ARDUPILOT_SERIAL_OFFSETS):
        raise UsageError(f"--tcp-port out of range: {base}")
    return [TcpServerSpec(f"serial{i}", bind, 0 if base == 0 else base + offset)
            for i, offset in enumerate(ARDUPILOT_SERIAL_OFFSETS)]  # fmt: skip


def parse_args(argv: Sequence[str]):  # noqa: ANN201 - (vehicle, links, runner, params, tlog)
    args = build_parser().parse_args(list(argv))
    if not 0 <= args.instance <= 200:
        raise UsageError("--instance must be 0..200")
    sysid = args.instance + 1 if args.sysid is None else args.sysid
    if not 1 <= sysid <= 254:
        raise UsageError("--sysid must be 1..254")
    try:
        speedup = math.inf if args.speedup == "max" else float(args.speedup)
    except ValueError:
        raise UsageError(f"--speedup expects a number or 'max', got {args.speedup!r}") from None
    if not speedup > 0.0:
        raise UsageError("--speedup must be > 0")
    if args.autopilot not in DEFAULT_HOMES:
        raise UsageError(f"--autopilot must be px4 or ardupilot, got {args.autopilot!r}")
    ardupilot = args.autopilot == "ardupilot"
    if args.tcp_port is not None and not ardupilot:
        raise UsageError("--tcp-port is for --autopilot ardupilot (ArduPilot SITL's TCP ports)")
    home = DEFAULT_HOMES[args.autopilot] if args.home is None else args.home
    try:
        lat, lon, alt = (float(v) for v in home.split(","))
    except ValueError:
        raise UsageError(f"--home expects LAT,LON,ALT, got {home!r}") from None
    if not (-90 < lat < 90 and -180 <= lon <= 180 and math.isfinite(alt)):
        raise UsageError("--home out of range")
    if not 50.0 <= args.physics_hz <= 20000.0:
        raise UsageError("--physics-hz must be 50..20000")
    if not 0.0 < args.lockstep_period_ms <= 1000.0:
        raise UsageError("--lockstep-period-ms must be in (0, 1000]")
    if args.duration is not None and not args.duration > 0.0:
        raise UsageError("--duration must be > 0")
    from quadlink.control.select import CONTROLLER_NAMES  # light: before any usage error

    if args.attitude_controller not in CONTROLLER_NAMES:
        raise UsageError(f"--attitude-controller must be one of {', '.join(CONTROLLER_NAMES)}, "
                         f"got {args.attitude_controller!r}")  # fmt: skip
    try:
        seed = int(args.seed)
    except ValueError:
        seed = -1
    if not 0 <= seed < 2**63:
        raise UsageError(f"--seed expects an integer >= 0, got {args.seed!r}")
    world = world_from_args(args.world, args.wind)

    # ArduPilot SITL has no offboard API port: off unless asked for.
    api = "none" if ardupilot and args.api is None else args.api
    specs: list[UdpEndpointSpec | TcpServerSpec] = [s for s in (
        _fixed_link("gcs", args.gcs, GCS_REMOTE_PORT, args.gcs_local_port, GCS_LOCAL_PORT,
                    args.instance, args.bind),
        _fixed_link("api", api, API_REMOTE_PORT, args.api_local_port, API_LOCAL_PORT,
                    args.instance, args.bind),
    ) if s is not None]  # fmt: skip
    if ardupilot:
        specs = [*ardupilot_tcp_links(args.instance, args.tcp_port, args.bind), *specs]
    specs += [_endpoint(t, "udpout", f"out{i}") for i, t in enumerate(args.out)]
    specs += [_endpoint(t, "udpin", f"in{i}") for i, t in enumerate(args.inputs)]
    if not specs:
        raise UsageError("no links: give at least one of --gcs, --api, --out, --in")

    from quadlink.model import PAPER_INITIAL_STATE  # the compiled plant: after the usage checks
    from sitl.autopilot.config import VehicleConfig
    from sitl.plant.quadrotor import ModelOptions
    from sitl.runner import RunnerConfig

    paper = args.initial == "paper"
    vehicle_config = VehicleConfig(
        system_id=sysid,
        physics_rate_hz=args.physics_hz,
        model=ModelOptions(integrator=args.integrator),
        initial_state=PAPER_INITIAL_STATE if paper else None,
        hold_until_armed=paper,
        home_lat_deg=lat, home_lon_deg=lon, home_alt_m=alt,
        lockstep_period_s=args.lockstep_period_ms / 1000.0 if args.lockstep else None,
        boot_unix_time_s=time.time(),
        world=world, world_seed=seed, controller=args.attitude_controller,
        autopilot=args.autopilot,
        onboard_links=("api", *(f"out{i}" for i in range(len(args.out))
                                if args.out_mode == "onboard")),
    )  # fmt: skip
    runner_config = RunnerConfig(speedup=speedup, lockstep=args.lockstep,
                                 duration_s=args.duration,
                                 accept_mavlink1=not args.no_mavlink1,
                                 signing_key=signing_key_from_args(args),
                                 **({"pack_bytes": 0} if args.no_pack else {}))  # fmt: skip
    params: list[tuple[str, float]] = []
    for item in args.param:
        name, sep, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            raise UsageError(f"--param expects NAME=VALUE, got {item!r}") from None
        if not sep or not name.strip():
            raise UsageError(f"--param expects NAME=VALUE, got {item!r}")
        params.append((name.strip(), number))
    return vehicle_config, specs, runner_config, tuple(params), args.tlog


async def _serve(vehicle_config, specs, runner_config, params, tlog_path) -> int:  # noqa: ANN001
    from sitl.autopilot.parameters import SetOutcome
    from sitl.autopilot.vehicle import Vehicle
    from sitl.runner import Runner, serve

    vehicle = Vehicle(vehicle_config)
    for name, value in params:
        outcome = vehicle.params.set(name, value, force=True)
        if outcome != SetOutcome.OK:
            reasons = {SetOutcome.DOES_NOT_EXIST: "no such parameter",
                       SetOutcome.OUT_OF_RANGE: "value out of range"}  # fmt: skip
            reason = reasons.get(outcome, "refused")
            print(f"quadlink sitl: error: --param {name}={value:g}: {reason}", file=sys.stderr)
            return 2
    vehicle.warm_up()  # compile/load the kernels before we claim READY
    vehicle.advance_to(vehicle.dt_s)
    vehicle.drain()
    tlog = None
    if tlog_path is not None:
        try:
            tlog = TlogWriter(tlog_path)
        except OSError as exc:
            print(f"quadlink sitl: cannot write {tlog_path}: {exc.strerror}", file=sys.stderr)
            return 2
    runner = Runner(vehicle, specs, runner_config, tlog=tlog,
                    warn=lambda line: print(f"quadlink sitl: warning: {line}", file=sys.stderr,
                                            flush=True))  # fmt: skip
    return await serve(runner, after_close=None if tlog is None else tlog.close)


def _serve_fleet_or_one(argv: Sequence[str]):  # noqa: ANN202 - a coroutine giving the status
    """``--count N``: the fleet (sitl/fleet.py); otherwise the one vehicle."""
    count = build_parser().parse_args(list(argv)).count
    if count is None:
        return _serve(*parse_args(argv))
    from sitl import fleet

    layout = fleet.check_fleet_args(build_parser().parse_args(list(argv)))
    vehicle_config, specs, runner_config, params, tlog_folder = parse_args(argv)
    return fleet.serve_fleet(layout, vehicle_config, specs, runner_config, params, tlog_folder)


def main(argv: Sequence[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    return run_main("quadlink sitl", lambda: _serve_fleet_or_one(args), interrupted=0)


if __name__ == "__main__":
    raise SystemExit(main())
