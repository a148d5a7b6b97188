"""``quadlink mission upload|download|clear|start``: a vehicle's mission from the shell.

``upload FILE`` sends a QGC ``.plan`` or WPL 110 file, ``download FILE`` writes the
vehicle's mission (``.plan`` or ``.waypoints`` by the name), ``clear`` empties it,
``start`` sends MAV_CMD_MISSION_START (PX4: switches to AUTO.MISSION and arms;
``--wait`` follows MISSION_CURRENT to the end). ArduPilot vehicles (HEARTBEAT.autopilot
3) get the file's home as item 0 and give it back on download (missions.md §7).

Exit status: 0 done; 1 no vehicle, or it refused or stopped answering (one line);
2 a bad command line or file (one line).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from quadlink.cliutil import (
    ArgumentParser,
    CliError,
    InputError,
    add_signing_arguments,
    run_main,
    signing_key_from_args,
)
from quadlink.mavlink.dialect import MavlinkMessage, mavlink2
from quadlink.mavlink.flavours import Flavour, flavour_of
from quadlink.mission.files import WPL_SUFFIXES, MissionFileError, read_mission, write_mission
from quadlink.mission.items import HomePosition, MissionPlan
from quadlink.mission.link import run_transfer
from quadlink.mission.progress import MissionProgress
from quadlink.mission.transfer import (
    Clear,
    Command,
    Download,
    Transfer,
    TransferResult,
    TransferTimeouts,
    Upload,
    start_mission,
)

M = mavlink2
PROG = "quadlink mission"


def _parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog=PROG, description=(
        "Upload, download, clear or start a vehicle's mission over MAVLink (QGC .plan and "
        "QGC WPL 110 files). See docs/missions.md."))  # fmt: skip
    p.add_argument("action", choices=("upload", "download", "clear", "start"))
    p.add_argument("file", nargs="?", type=Path, metavar="FILE",
                   help="upload: the .plan or .waypoints file to send; download: where to write "
                        "it (*.plan or *.waypoints)")  # fmt: skip
    p.add_argument("--url", default="udpin:0.0.0.0:14550",
                   help="MAVLink connection string (default udpin:0.0.0.0:14550, where "
                        "'quadlink sitl' sends to the GCS)")  # fmt: skip
    p.add_argument("--sysid", type=int, default=None, help="target system id (default: first seen)")
    p.add_argument("--timeout", type=float, default=10.0, metavar="S",
                   help="how long to wait for the vehicle's heartbeat (default 10)")  # fmt: skip
    p.add_argument("--retries", type=int, default=TransferTimeouts().retries, metavar="N",
                   help="re-sends of one message without an answer before giving up "
                        f"(default {TransferTimeouts().retries})")  # fmt: skip
    p.add_argument("--wait", action="store_true",
                   help="start: follow the mission until the vehicle reports it complete")
    p.add_argument("--wait-timeout", type=float, default=600.0, metavar="S",
                   help="start --wait: give up after this long (default 600)")  # fmt: skip
    add_signing_arguments(p)
    return p


def _check(args: argparse.Namespace) -> MissionPlan | None:
    """The plan to upload (read before any link is opened); InputError on bad input."""
    if args.action in ("upload", "download") and args.file is None:
        raise InputError(f"{args.action} needs a FILE")
    if args.action in ("clear", "start") and args.file is not None:
        raise InputError(f"{args.action} takes no FILE")
    if args.retries < 0 or not args.timeout > 0 or not args.wait_timeout > 0:
        raise InputError("--retries must be >= 0 and the timeouts > 0")
    if args.action == "download" and args.file.suffix not in (".plan", *WPL_SUFFIXES):
        raise InputError(f"{args.file}: name it *.plan or *.waypoints")
    if args.action == "upload":
        try:
            return read_mission(args.file)
        except MissionFileError as exc:
            raise InputError(str(exc)) from None
    return None


def _body(argv: Sequence[str]) -> int:
    args = _parser().parse_args(list(argv))
    plan = _check(args)
    from quadlink.links import ConnectionStringError, LinkError, open_connection

    try:
        link = open_connection(args.url, signing_key=signing_key_from_args(args))
    except ConnectionStringError as exc:
        raise InputError(str(exc)) from None
    except LinkError as exc:
        raise CliError(str(exc)) from None
    with link:
        try:
            heartbeat = link.wait_vehicle(args.timeout, system_id=args.sysid)
        except LinkError as exc:
            raise CliError(str(exc)) from None
        # ArduPilot keeps home as item 0 (missions.md §7, §8).
        home_first = flavour_of(heartbeat.autopilot) is Flavour.ARDUPILOT
        target = (link.target_system, link.target_component)
        timeouts = TransferTimeouts(retries=args.retries)
        own = (link.mav.srcSystem, link.mav.srcComponent)
        homes: list[HomePosition] = []

        def watch(msg: MavlinkMessage) -> None:
            if msg.get_type() == "HOME_POSITION" and msg.get_srcSystem() == target[0]:
                homes.append(HomePosition(msg.latitude / 1e7, msg.longitude / 1e7,
                                          msg.altitude / 1000.0))  # fmt: skip

        def run(machine: Transfer) -> TransferResult:
            result = run_transfer(link, machine, on_message=watch)
            if not result.ok:
                raise CliError(result.error or "failed")
            return result

        if args.action == "upload":
            assert plan is not None
            items = plan.for_vehicle(home_at_seq0=home_first)
            result = run(Upload(items, *target, timeouts=timeouts, own_ids=own))
            print(f"uploaded {len(items)} items to vehicle {target[0]} in "
                  f"{result.elapsed_s:.2f} s ({result.resends} re-sent)")  # fmt: skip
        elif args.action == "download":
            result = run(Download(*target, timeouts=timeouts, own_ids=own))
            got = MissionPlan.from_vehicle(result.items, home_at_seq0=home_first)
            if got.home is None and not homes:
                # The file's planned home: the vehicle's (MAVProxy asks the same way).
                ask = Command(M.MAV_CMD_GET_HOME_POSITION, (), *target,
                              timeouts=TransferTimeouts(retries=2), own_ids=own)
                run_transfer(link, ask, on_message=watch)
                deadline = time.monotonic() + timeouts.ack_timeout_s
                while ask.result is not None and ask.result.ok and not homes and (
                        time.monotonic() < deadline):  # fmt: skip
                    msg = link.recv(0.1)
                    if msg is not None:
                        watch(msg)
            if got.home is None and homes:
                got = MissionPlan(got.items, homes[-1])
            try:
                write_mission(args.file, got)
            except MissionFileError as exc:
                raise InputError(str(exc)) from None
            print(f"downloaded {len(result.items)} items from vehicle {target[0]} in "
                  f"{result.elapsed_s:.2f} s ({result.resends} re-sent) to {args.file}")
        elif args.action == "clear":
            run(Clear(*target, timeouts=timeouts, own_ids=own))
            print(f"cleared the mission of vehicle {target[0]}")
        else:
            progress = MissionProgress(target[0])
            run(start_mission(*target, timeouts=timeouts, own_ids=own))
            print(f"mission started on vehicle {target[0]}")
            if args.wait:
                _follow(link.recv, progress, args.wait_timeout)
    return 0


def _follow(recv: Callable[[float], MavlinkMessage | None], progress: MissionProgress,
            timeout_s: float, clock: Callable[[], float] = time.monotonic) -> None:  # fmt: skip
    """Print each change of MISSION_CURRENT until the mission is COMPLETE."""
    deadline = clock() + timeout_s
    shown: tuple[object, ...] = ()
    while clock() < deadline:
        msg = recv(0.5)
        if msg is None or not progress.on_message(msg):
            continue
        if msg.get_type() == "MISSION_ITEM_REACHED":
            print(f"reached item {msg.seq}", flush=True)
        total = "?" if progress.total is None else progress.total
        now_shown = (progress.current_seq, total, progress.state)
        if now_shown != shown:
            shown = now_shown
            print(f"item {progress.current_seq} of {total}: {progress.state_name}", flush=True)
        if progress.finished:
            return
    raise CliError(f"the mission did not complete within {timeout_s:g} s")


def main(argv: Sequence[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    return run_main(PROG, lambda: _body(args))


if __name__ == "__main__":
    raise SystemExit(main())
