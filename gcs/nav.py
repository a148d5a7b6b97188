"""Where one vehicle is, was and is going: what the map and the Mission tab draw.

Plain Python fed by ``VehicleModel.apply`` (no I/O, no Textual, time passed in): home
(HOME_POSITION), the track (GLOBAL_POSITION_INT, one point per ``TRACK_STEP_M`` moved),
the heading, the mission the GCS last transferred, and the vehicle's own account of its
progress (``quadlink.mission.progress.MissionProgress``: MISSION_CURRENT and
MISSION_ITEM_REACHED).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any

from quadlink.geo import north_east_m
from quadlink.mission.items import MissionItem
from quadlink.mission.progress import MissionProgress

#: Track resolution: a new point once the vehicle is this far from the last one (a map
#: cell is a metre or more at the closest zoom, so finer points would draw nothing new).
TRACK_STEP_M = 0.5
#: Points kept: 2000 x 0.5 m is a kilometre of track.
TRACK_LEN = 2000


class VehicleNav:
    def __init__(self, system_id: int) -> None:
        self.home: tuple[float, float, float] | None = None
        """(lat deg, lon deg, alt AMSL m) from HOME_POSITION."""
        self.lat_deg = self.lon_deg = math.nan
        self.heading_deg = math.nan
        """Where the nose points (ATTITUDE yaw, 0 = north, clockwise)."""
        self.track: deque[tuple[float, float]] = deque(maxlen=TRACK_LEN)
        """(lat deg, lon deg), oldest first."""
        self.progress = MissionProgress(system_id)
        self.mission: tuple[MissionItem, ...] = ()
        """The mission as the GCS last uploaded or downloaded it (empty: not known)."""
        self.transfer: Any = None
        """The last mission transfer asked for (gcs.missions.MissionRequest): its machine
        tells progress and result."""
        self.items_version = 0
        """Bumped when ``mission`` is replaced (a transfer succeeded)."""
        self.mission_version = 0
        """Bumped when ``mission`` or the progress changes, so the views redraw only then."""

    def apply(self, kind: str, msg: Any, now_s: float) -> None:
        handler = _HANDLERS.get(kind)
        if handler is not None:
            handler(self, msg)

    def set_mission(self, items: tuple[MissionItem, ...]) -> None:
        self.mission = items
        self.items_version += 1
        self.mission_version += 1

    def _global_position(self, msg: Any) -> None:
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        self.lat_deg, self.lon_deg = lat, lon
        if not self.track:
            self.track.append((lat, lon))
            return
        last_lat, last_lon = self.track[-1]
        north, east = north_east_m(last_lat, last_lon, lat, lon)
        if north * north + east * east >= TRACK_STEP_M * TRACK_STEP_M:
            self.track.append((lat, lon))

    def _attitude(self, msg: Any) -> None:
        self.heading_deg = math.degrees(msg.yaw) % 360.0

    def _home_position(self, msg: Any) -> None:
        self.home = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude / 1000.0)

    def _mission(self, msg: Any) -> None:
        if self.progress.on_message(msg):
            self.mission_version += 1


_HANDLERS: dict[str, Callable[[VehicleNav, Any], None]] = {
    "GLOBAL_POSITION_INT": VehicleNav._global_position,
    "ATTITUDE": VehicleNav._attitude,
    "HOME_POSITION": VehicleNav._home_position,
    "MISSION_CURRENT": VehicleNav._mission,
    "MISSION_ITEM_REACHED": VehicleNav._mission,
}
