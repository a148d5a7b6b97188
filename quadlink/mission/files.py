"""Mission files: QGroundControl's ``.plan`` (JSON) and the QGC WPL 110 text format.

Formats as shared/reference/missions.md §9 gives them. WPL: a ``QGC WPL 110`` header and
one item per line, 12 TAB-separated columns ``seq current frame command p1 p2 p3 p4 lat
lon alt autocontinue`` in degrees; line 0 is the planned home (ArduPilot's convention,
which QGC follows on load); ``QGC WPL 120`` files have no home line (QGC). Reading splits
on any whitespace, as pymavlink's mavwp does. ``.plan``: fileType "Plan", version 1,
mission version 2, SimpleItems with ``params[7]`` (null allowed), ``plannedHomePosition``;
a DO_JUMP's param1 is a ``doJumpId`` (numbered from 1), mapped to a seq on load as QGC
does; the empty geoFence/rallyPoints objects MAVSDK requires are written.
Everything wrong with a file is one ``MissionFileError`` line naming the file and place.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

from quadlink.mavlink.dialect import mavlink2
from quadlink.mission.items import (
    HomePosition,
    MissionError,
    MissionItem,
    MissionPlan,
    renumber,
)

M = mavlink2
WPL_HEADER = "QGC WPL 110"
WPL_HEADER_NO_HOME = "QGC WPL 120"
#: .plan defaults QGC writes for a multicopter (plan.md): MAV_TYPE_QUADROTOR, PX4, m/s.
PLAN_VEHICLE_TYPE = M.MAV_TYPE_QUADROTOR
PLAN_FIRMWARE_TYPE = M.MAV_AUTOPILOT_PX4
PLAN_CRUISE_SPEED_M_S = 15.0
PLAN_HOVER_SPEED_M_S = 5.0
#: Suffixes ``write_mission`` takes for WPL; anything else but ``.plan`` is refused.
WPL_SUFFIXES = (".waypoints", ".txt", ".wpl", ".mission")


class MissionFileError(MissionError):
    """A mission file that cannot be read or written; ``str()`` is one line."""


def read_mission(path: str | Path) -> MissionPlan:
    """A ``.plan`` or WPL file (told apart by content, not name) as a ``MissionPlan``."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise MissionFileError(f"{path}: not a text file") from None
    return parse_mission(text, str(path))


def parse_mission(text: str, name: str = "<mission>") -> MissionPlan:
    start = text.lstrip()
    if start.startswith("QGC WPL"):
        return parse_waypoints(text, name)
    if start.startswith("{"):
        return parse_plan(text, name)
    raise MissionFileError(f"{name}: neither a QGC .plan (JSON) nor a 'QGC WPL 110' file")


def write_mission(path: str | Path, plan: MissionPlan) -> None:
    """``write_plan`` for ``*.plan``, ``write_waypoints`` for the WPL suffixes."""
    path = Path(path)
    if path.suffix == ".plan":
        write_plan(path, plan)
    elif path.suffix in WPL_SUFFIXES:
        write_waypoints(path, plan)
    else:
        raise MissionFileError(f"{path}: name it *.plan or *{'/'.join(WPL_SUFFIXES)}")


def _write(path: Path, text: str) -> None:
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot write: {exc.strerror or exc}") from None


# ---- QGC WPL 110 ---------------------------------------------------------------------


def parse_waypoints(text: str, name: str = "<waypoints>") -> MissionPlan:
    lines = [(n, line) for n, line in enumerate(text.splitlines(), 1)
             if line.strip() and not line.lstrip().startswith("#")]  # fmt: skip
    if not lines:
        raise MissionFileError(f"{name}: empty file")
    header = " ".join(lines[0][1].split())
    if header not in (WPL_HEADER, WPL_HEADER_NO_HOME):
        raise MissionFileError(f"{name}: line {lines[0][0]}: header {header!r} is not "
                               f"{WPL_HEADER!r} or {WPL_HEADER_NO_HOME!r}")  # fmt: skip
    rows: list[MissionItem] = []
    for number, line in lines[1:]:
        where = f"{name}: line {number}"
        fields = line.split()
        if len(fields) != 12:
            raise MissionFileError(f"{where}: {len(fields)} columns, a WPL item has 12")
        try:
            seq, current, frame, command = (int(f) for f in fields[:4])
            values = [float(f) for f in fields[4:11]]
            autocontinue = int(float(fields[11]))
        except ValueError:
            raise MissionFileError(f"{where}: a column is not a number") from None
        if seq != len(rows):
            raise MissionFileError(f"{where}: seq {seq}, expected {len(rows)}")
        if seq == 0 and command == 0:
            command = M.MAV_CMD_NAV_WAYPOINT  # pymavlink mavwp: an empty home row
        try:
            rows.append(MissionItem.from_params(seq, command, values, frame=frame,
                                                current=current, autocontinue=autocontinue))
        except MissionError as exc:
            raise MissionFileError(f"{where}: {exc}") from None
    if header == WPL_HEADER_NO_HOME:
        return MissionPlan(tuple(rows))
    if not rows:
        raise MissionFileError(f"{name}: no home line after the header")
    try:
        plan = MissionPlan.from_vehicle(rows, home_at_seq0=True)
        return MissionPlan(renumber(plan.items), plan.home)
    except MissionError as exc:
        raise MissionFileError(f"{name}: {exc}") from None


def format_waypoints(plan: MissionPlan) -> str:
    """QGC WPL 110 text: home on line 0 (the first item's position at 0 m without one)."""
    lines = [WPL_HEADER]
    for item in plan.for_vehicle(home_at_seq0=True):
        p = item.params
        cols = [str(item.seq), str(item.current), str(item.frame), str(item.command),
                *(_wpl_number(v, 6) for v in p[:4]), _wpl_number(p[4], 8),
                _wpl_number(p[5], 8), _wpl_number(p[6], 6), str(item.autocontinue)]  # fmt: skip
        lines.append("\t".join(cols))
    return "\n".join(lines) + "\n"


def _wpl_number(value: float, decimals: int) -> str:
    # pymavlink writes %f; 8 decimals on lat/lon keep x 1e7 integers exact.
    return "nan" if math.isnan(value) else f"{value:.{decimals}f}"


def write_waypoints(path: str | Path, plan: MissionPlan) -> None:
    _write(Path(path), format_waypoints(plan))


# ---- QGC .plan -----------------------------------------------------------------------


def parse_plan(text: str, name: str = "<plan>") -> MissionPlan:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{name}: not JSON: {exc.msg} at line {exc.lineno}") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionFileError(f"{name}: not a QGC plan (fileType is not 'Plan')")
    if doc.get("version") != 1:
        raise MissionFileError(f"{name}: plan version {doc.get('version')!r}, expected 1")
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise MissionFileError(f"{name}: no 'mission' object")
    if mission.get("version") != 2:
        raise MissionFileError(f"{name}: mission version {mission.get('version')!r}, expected 2")
    raw_items = mission.get("items", [])
    if not isinstance(raw_items, list):
        raise MissionFileError(f"{name}: mission 'items' is not a list")
    items: list[MissionItem] = []
    jump_ids: dict[int, int] = {}
    for index, raw in enumerate(raw_items):
        where = f"{name}: mission item {index + 1}"
        item, jump_id = _plan_item(raw, len(items), where)
        if jump_id is not None:
            jump_ids[jump_id] = item.seq
        items.append(item)
    for i, item in enumerate(items):
        if item.command == M.MAV_CMD_DO_JUMP:
            target = jump_ids.get(int(item.param1))
            if target is None:
                raise MissionFileError(f"{name}: mission item {i + 1}: DO_JUMP to doJumpId "
                                       f"{item.param1:g}, which no item has")  # fmt: skip
            items[i] = replace(item, param1=float(target))
    return MissionPlan(tuple(items), _plan_home(mission.get("plannedHomePosition"), name))


def _plan_item(raw: Any, seq: int, where: str) -> tuple[MissionItem, int | None]:
    if not isinstance(raw, dict):
        raise MissionFileError(f"{where}: not an object")
    kind = raw.get("type")
    if kind != "SimpleItem":
        raise MissionFileError(f"{where}: {kind!r} items are not supported (SimpleItem only)")
    missing = [k for k in ("command", "frame", "params") if k not in raw]
    if missing:
        raise MissionFileError(f"{where}: missing {', '.join(missing)}")
    command, frame, params = raw["command"], raw["frame"], raw["params"]
    if not (_is_int(command) and _is_int(frame)):
        raise MissionFileError(f"{where}: command and frame must be integers")
    if not isinstance(params, list) or len(params) != 7:
        raise MissionFileError(f"{where}: params must be a list of 7 numbers or nulls")
    values = []
    for p in params:
        if p is None:
            values.append(math.nan)
        elif isinstance(p, int | float) and not isinstance(p, bool):
            values.append(float(p))
        else:
            raise MissionFileError(f"{where}: param {p!r} is not a number or null")
    auto = raw.get("autoContinue", True)
    if not isinstance(auto, bool):
        raise MissionFileError(f"{where}: autoContinue must be true or false")
    jump_id = raw.get("doJumpId")
    if jump_id is not None and not _is_int(jump_id):
        raise MissionFileError(f"{where}: doJumpId must be an integer")
    try:
        item = MissionItem.from_params(seq, command, values, frame=frame,
                                       current=int(seq == 0), autocontinue=int(auto))
    except MissionError as exc:
        raise MissionFileError(f"{where}: {exc}") from None
    return item, jump_id


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _plan_home(raw: Any, name: str) -> HomePosition | None:
    if raw is None:
        return None
    if (not isinstance(raw, list) or len(raw) != 3
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in raw)):
        raise MissionFileError(f"{name}: plannedHomePosition must be [lat, lon, alt]")
    lat, lon, alt = (float(v) for v in raw)
    if not (abs(lat) <= 90.0 and abs(lon) <= 180.0 and math.isfinite(alt)):
        raise MissionFileError(f"{name}: plannedHomePosition {raw} out of range")
    return HomePosition(lat, lon, alt)


def format_plan(plan: MissionPlan, *, firmware_type: int = PLAN_FIRMWARE_TYPE) -> str:
    """The plan as QGC's JSON: doJumpId = seq + 1, DO_JUMP param1 = target's doJumpId."""
    items = []
    for item in plan.items:
        params: list[float | None] = [None if math.isnan(v) else v for v in item.params]
        if item.command == M.MAV_CMD_DO_JUMP:
            params[0] = item.param1 + 1
        items.append({
            "type": "SimpleItem", "command": item.command, "frame": item.frame,
            "params": params, "autoContinue": bool(item.autocontinue),
            "doJumpId": item.seq + 1,
        })  # fmt: skip
    home = plan.home or HomePosition(*plan.first_position(), 0.0)
    doc = {
        "fileType": "Plan", "version": 1, "groundStation": "quadlink",
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": []},
        "mission": {
            "version": 2, "firmwareType": firmware_type, "vehicleType": PLAN_VEHICLE_TYPE,
            "cruiseSpeed": PLAN_CRUISE_SPEED_M_S, "hoverSpeed": PLAN_HOVER_SPEED_M_S,
            "globalPlanAltitudeMode": 1,
            "plannedHomePosition": [home.lat_deg, home.lon_deg, home.alt_m],
            "items": items,
        },
    }  # fmt: skip
    return json.dumps(doc, indent=2) + "\n"


def write_plan(path: str | Path, plan: MissionPlan) -> None:
    _write(Path(path), format_plan(plan))
