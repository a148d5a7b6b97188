"""``quadlink offboard``: fly a vehicle with the paper's HOSMC (or PX4's PID altitude loop,
``--controller pid``) by streaming setpoints.

Exit status: 0 flown and handed back; 1 the vehicle never showed up, refused, or the
link stayed lost past ``--recover`` (one line on stderr); 2 bad command line; 130 Ctrl-C
(vehicle handed back).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from quadlink.cliutil import (
    ArgumentParser,
    InputError,
    UsageError,
    add_signing_arguments,
    run_main,
    signing_key_from_args,
)
from quadlink.control.select import CONTROLLER_NAMES
from quadlink.links import ConnectionStringError, LinkError, open_connection
from quadlink.offboard import scenarios
from quadlink.offboard.errors import FlightError

SCENARIOS = ("paper", "hover", "step", "waypoints")


def _parser() -> argparse.ArgumentParser:
    p = ArgumentParser(
        prog="quadlink offboard",
        description="Fly a PX4 vehicle in OFFBOARD or an ArduCopter in GUIDED_NOGPS (the "
        "flavour from its heartbeat) with the super-twisting altitude loop and an x/y "
        "position cascade, streaming SET_ATTITUDE_TARGET.",
    )
    p.add_argument("--url", default="udpin:0.0.0.0:14540",
                   help="MAVLink connection string (default udpin:0.0.0.0:14540, the offboard "
                        "API port; also udpout:, tcp:127.0.0.1:5760 for ArduPilot SITL, "
                        "/dev/ttyUSB0,57600, zenoh:)")  # fmt: skip
    p.add_argument("--sysid", type=int, default=None, help="target system id (default: first seen)")
    p.add_argument("--scenario", choices=SCENARIOS, default="hover")
    p.add_argument("--waypoints", type=Path, metavar="FILE",
                   help="JSON list of waypoints for --scenario waypoints")  # fmt: skip
    p.add_argument("--controller", choices=tuple(CONTROLLER_NAMES), default="hosmc",
                   help="altitude loop: the paper's super-twisting 'hosmc' (default) or PX4's "
                        "vertical cascade 'pid' (docs/pid.md)")  # fmt: skip
    p.add_argument("--altitude", type=float, default=2.5, help="hover altitude, m (default 2.5)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="scenario seconds to fly (default: the scenario's own)")  # fmt: skip
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="setpoint and telemetry rate (default: the vehicle's lockstep rate if "
                        "it advertises QL_LOCKSTEP_US, else 100; up to 1000)")  # fmt: skip
    p.add_argument("--lockstep", action="store_true", default=None,
                   help="fly lockstep even if the vehicle does not advertise it "
                        "(QL_LOCKSTEP_US; quadlink's SITL does)")  # fmt: skip
    p.add_argument("--max-thrust", type=float, default=None, metavar="N",
                   help="collective thrust at normalised 1.0 (default: the vehicle's "
                        "QL_THR_MAX_N parameter)")  # fmt: skip
    p.add_argument("--mass", type=float, default=None, metavar="KG",
                   help="vehicle mass (default: QL_MASS_KG)")  # fmt: skip
    p.add_argument("--timeout", type=float, default=10.0, metavar="S",
                   help="how long to wait for the vehicle's heartbeat (default 10)")  # fmt: skip
    p.add_argument("--link-timeout", type=float, default=0.5, metavar="S",
                   help="seconds without telemetry before the link counts as lost (default 0.5)")
    p.add_argument("--recover", type=float, default=30.0, metavar="S",
                   help="keep trying this long after a link loss: stream setpoints, switch "
                        "back to OFFBOARD from the failsafe (default 30; 0: stop at once)")
    p.add_argument("--tlog", type=Path, metavar="FILE",
                   help="record the link (both directions) as a .tlog")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the flight's figures as JSON")
    add_signing_arguments(p)
    return p


def _scenario(args: argparse.Namespace, parser: argparse.ArgumentParser) -> scenarios.Scenario:
    if args.scenario == "paper":
        return scenarios.paper()
    if args.scenario == "hover":
        return scenarios.hover(args.altitude)
    if args.scenario == "step":
        return scenarios.step()
    if args.waypoints is None:
        parser.error("--scenario waypoints needs --waypoints FILE")
    try:
        return scenarios.waypoints(scenarios.load_waypoints(args.waypoints))
    except ValueError as exc:
        parser.error(str(exc))
    raise AssertionError("unreachable")


def main(argv: Sequence[str] | None = None) -> int:
    # Exit status by exception type: a connection string that does not parse is the
    # user's input (2); a link or a vehicle that fails is 1.
    return run_main("quadlink offboard", lambda: _main(argv),
                    exit_statuses={ConnectionStringError: 2, LinkError: 1, FlightError: 1})


def _main(argv: Sequence[str] | None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.rate is not None and not (math.isfinite(args.rate) and 1.0 <= args.rate <= 1000.0):
        parser.error("--rate must be between 1 and 1000 Hz")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        parser.error("--duration must be a positive number of seconds")
    if not (math.isfinite(args.link_timeout) and 0.05 <= args.link_timeout <= 60.0):
        parser.error("--link-timeout must be between 0.05 and 60 seconds")
    if not (math.isfinite(args.recover) and 0.0 <= args.recover <= 3600.0):
        parser.error("--recover must be between 0 and 3600 seconds")
    if (args.max_thrust is None) != (args.mass is None):
        parser.error("give --max-thrust and --mass together (or neither, to ask the vehicle)")
    try:
        signing_key = signing_key_from_args(args)
    except UsageError as exc:
        parser.error(str(exc))
    scenario = _scenario(args, parser)
    # The compiled controller after the usage checks: a refused command line is 0.5 CPU-s,
    # not 1.1 (numba's import and kernel loads, 2026-12-17).
    from quadlink.offboard.controller import VehicleModel
    from quadlink.offboard.program import OffboardProgram, ProgramConfig

    vehicle = None
    if args.max_thrust is not None:
        try:
            vehicle = VehicleModel(mass_kg=args.mass, max_thrust_n=args.max_thrust)
        except ValueError as exc:
            parser.error(str(exc))
    config = ProgramConfig(
        scenario=scenario,
        rate_hz=args.rate or 0.0,
        duration_s=args.duration,
        lockstep=args.lockstep,
        heartbeat_timeout_s=args.timeout,
        vehicle=vehicle,
        z_start="bumpless" if args.scenario == "paper" else "feedforward",
        controller=args.controller,
        target_system=args.sysid,
        link_timeout_s=args.link_timeout,
        recover_s=args.recover,
    )
    conn = open_connection(args.url, signing_key=signing_key)
    if args.tlog is not None:
        try:
            conn.record(args.tlog)
        except OSError as exc:
            conn.close()
            raise InputError(f"cannot write {args.tlog}: {exc.strerror}") from None
    if args.url.startswith("udpout:"):
        _say_hello(conn)
    program = OffboardProgram(conn, config)
    status = 0
    try:
        program.connect()
        summary = program.fly()
    except KeyboardInterrupt:
        program.hand_back()
        print("quadlink offboard: interrupted; vehicle handed back", file=sys.stderr)
        summary, status = program.flight.summary(lockstep=bool(program.config.lockstep)), 130
    except (LinkError, FlightError):
        program.hand_back()
        raise  # run_main: one line, exit status by its type
    finally:
        conn.close()
    if args.json:
        print(json.dumps({"scenario": scenario.name, **summary}, indent=2))
    else:
        settle = summary.get("settle_2pct_s", {})
        print(f"{scenario.name}: {summary['setpoints']} setpoints in {summary['wall_s']:.1f} s; "
              f"settle 2% {settle}; handed back in {summary['handback']}")  # fmt: skip
    return status


def _say_hello(conn) -> None:  # noqa: ANN001 - a MavConnection
    """One HEARTBEAT first on a ``udpout:`` link: a vehicle's link answers whoever talks
    to it (PX4's, a fleet vehicle's own port past instance 9, docs/sitl.md Fleet), and
    a program that only listens would never be heard; MAVSDK says hello the same way."""
    from quadlink.mavlink.dialect import mavlink2

    conn.mav.heartbeat_send(mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                            mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE)
