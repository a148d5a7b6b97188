"""Flat-earth offsets between nearby latitudes/longitudes (metres north/east).

Good to centimetres over the few kilometres a quadrotor flies from home: the local
tangent plane at the origin, with the WGS-84 equatorial radius, the same approximation
as the SITL's own position messages (sitl/messages.py ``_latlon_e7``, which predates this
module and should move onto it). Pure functions, no state.
"""

from __future__ import annotations

import math

#: WGS-84 semi-major axis (NIMA TR8350.2, Table 3.1), metres.
EARTH_RADIUS_M = 6378137.0


def north_east_m(lat0_deg: float, lon0_deg: float,
                 lat_deg: float, lon_deg: float) -> tuple[float, float]:  # fmt: skip
    """Where (lat, lon) is from the origin (lat0, lon0): (north, east) in metres."""
    north = math.radians(lat_deg - lat0_deg) * EARTH_RADIUS_M
    east = math.radians(lon_deg - lon0_deg) * EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))
    return north, east


def lat_lon_deg(lat0_deg: float, lon0_deg: float,
                north_m: float, east_m: float) -> tuple[float, float]:  # fmt: skip
    """The inverse of ``north_east_m``."""
    lat = lat0_deg + math.degrees(north_m / EARTH_RADIUS_M)
    lon = lon0_deg + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))))
    return lat, lon
