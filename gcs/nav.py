"""Where one vehicle was and is going: what the map and the Mission tab draw, beside
the position and heading the model already keeps.

Plain Python (no I/O, no Textual): home (HOME_POSITION), the track (GLOBAL_POSITION_INT,
one point per ``TRACK_STEP_M`` moved), the mission the GCS last transferred, and the
vehicle's own account of its progress
(``quadlink.mission.progress.MissionProgress``: MISSION_CURRENT and
MISSION_ITEM_REACHED).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

from quadlink.geo import EARTH_RADIUS_M
from quadlink.mission.items import MissionItem
from quadlink.mission.progress import MissionProgress

#: Track resolution: a new point once the vehicle is this far from the last one (a map
#: cell is a metre or more at the closest zoom, so finer points would draw nothing new).
TRACK_STEP_M = 0.5
#: Points kept: 2000 x 0.5 m is a kilometre of track.
TRACK_LEN = 2000


class VehicleNav:
    """Fed by ``VehicleModel``'s handlers (only the few messages it needs: the model's
    per-message cost is what bounds the GCS at a hundred vehicles)."""

    def __init__(self, system_id: int) -> None:
        self.home: tuple[float, float, float] | None = None
        """(lat deg, lon deg, alt AMSL m) from HOME_POSITION."""
        self.track: deque[tuple[float, float]] = deque(maxlen=TRACK_LEN)
        """(lat deg, lon deg), oldest first."""
        self._last_e7 = (0, 0)
        self._m_per_e7 = (0.0, 0.0)
        """Metres per 1e-7 degree north and east at the track's start (flat earth)."""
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

    def set_mission(self, items: tuple[MissionItem, ...]) -> None:
        self.mission = items
        self.items_version += 1
        self.mission_version += 1

    def track_point(self, lat_e7: int, lon_e7: int) -> None:
        """GLOBAL_POSITION_INT's position: kept once ``TRACK_STEP_M`` from the last kept."""
        if not self.track:
            m_per_e7 = math.radians(1e-7) * EARTH_RADIUS_M
            self._m_per_e7 = (m_per_e7, m_per_e7 * math.cos(math.radians(lat_e7 * 1e-7)))
        else:
            north = (lat_e7 - self._last_e7[0]) * self._m_per_e7[0]
            east = (lon_e7 - self._last_e7[1]) * self._m_per_e7[1]
            if north * north + east * east < TRACK_STEP_M * TRACK_STEP_M:
                return
        self._last_e7 = (lat_e7, lon_e7)
        self.track.append((lat_e7 * 1e-7, lon_e7 * 1e-7))

    def home_position(self, msg: Any) -> None:
        self.home = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude / 1000.0)

    def mission_message(self, msg: Any) -> None:
        """MISSION_CURRENT or MISSION_ITEM_REACHED."""
        if self.progress.on_message(msg):
            self.mission_version += 1
