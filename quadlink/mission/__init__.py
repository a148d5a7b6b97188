"""Missions: items, files, and the client side of the MAVLink mission protocol (sans I/O).

The public API (stable; the GCS Mission tab and ``quadlink mission`` use only this):

``quadlink.mission.items``
    ``MissionItem(seq, frame, command, current=0, autocontinue=1, param1..param4=0.0,
    x=0, y=0, z=0.0, mission_type=0)``, frozen: the MISSION_ITEM_INT payload (x/y int,
    degrees x 1e7 in global frames). ``.lat_deg``, ``.lon_deg``, ``.is_global``,
    ``.params`` (p1..p7 as files show them), ``.with_seq(seq, current=None)``,
    ``.to_message(target_system, target_component)``, ``MissionItem.from_message(msg)``
    (MISSION_ITEM_INT or legacy MISSION_ITEM), ``MissionItem.from_params(seq, command,
    params7, frame=6, current=0, autocontinue=1, mission_type=0)``.
    ``HomePosition(lat_deg, lon_deg, alt_m)``; ``MissionPlan(items, home=None)`` with
    ``.for_vehicle(home_at_seq0=...)`` (ArduPilot: home is item 0, DO_JUMP targets + 1)
    and ``MissionPlan.from_vehicle(items, home_at_seq0=...)``; ``renumber(items)``;
    ``command_name(cmd)``, ``frame_name(frame)``, ``GLOBAL_FRAMES``,
    ``POSITION_COMMANDS``; ``MissionError`` (ValueError, one line).
``quadlink.mission.files``
    ``read_mission(path) -> MissionPlan`` (.plan JSON or QGC WPL 110/120, by content),
    ``parse_mission(text, name)``, ``write_plan(path, plan)``,
    ``write_waypoints(path, plan)``, ``write_mission(path, plan)`` (by suffix),
    ``format_plan(plan)``, ``format_waypoints(plan)``; ``MissionFileError``
    (a MissionError: one line naming the file and the line or item).
``quadlink.mission.transfer``
    Machines ``Upload(items, target_system, target_component)``,
    ``Download(target_system, target_component)``, ``Clear(...)``,
    ``Command(command, params, target_system, target_component)``,
    ``start_mission(ts, tc, first=0, last=0)``, ``set_current(seq, ts, tc, reset=False)``;
    keywords ``timeouts=TransferTimeouts(), own_ids=None`` (our (sysid, compid): ignore
    messages addressed to others), and for Upload/Download/Clear ``mission_type=0``; each has
    ``.poll(now) -> list[MAVLink_message]`` (to send; the first call starts),
    ``.on_message(msg, now)``, ``.done``, ``.result: TransferResult | None``,
    ``.progress -> (done, total)``, ``.next_deadline_s``.
    ``TransferResult(ok, error, items, code, opaque_id, resends, elapsed_s)``;
    ``TransferTimeouts(ack_timeout_s=1.5, item_timeout_s=0.25, retries=10)``.
``quadlink.mission.progress``
    ``MissionProgress(system_id=None)``: ``.on_message(msg) -> changed``,
    ``.current_seq``, ``.total``, ``.state`` (MISSION_STATE), ``.state_name``,
    ``.reached``, ``.finished``, ``.item_state(seq)``.
``quadlink.mission.link``
    ``run_transfer(link, machine, clock=time.monotonic, on_message=None) ->
    TransferResult``: a machine over a blocking link (``send``/``recv(timeout_s)``).

Protocol rules, timeouts and file formats: shared/reference/missions.md; docs/missions.md.
"""

from quadlink.mission.files import MissionFileError, read_mission, write_mission
from quadlink.mission.items import HomePosition, MissionError, MissionItem, MissionPlan
from quadlink.mission.transfer import TransferResult, TransferTimeouts

__all__ = [
    "HomePosition", "MissionError", "MissionFileError", "MissionItem", "MissionPlan",
    "TransferResult", "TransferTimeouts", "read_mission", "write_mission",
]  # fmt: skip
