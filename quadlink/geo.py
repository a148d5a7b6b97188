"""Flat-earth offsets around a reference point: north/east metres <-> latitude/longitude.

The SITL reports its position this way around its configured home (GLOBAL_POSITION_INT,
HOME_POSITION), reads mission items back with the inverse, and a map draws with it: one
definition for all three. Over a mission's few kilometres the error of the flat-earth
approximation (a sphere of the WGS-84 equatorial radius, the longitude scale of the
reference latitude) is far below a GPS's.
"""

from __future__ import annotations

import math

EARTH_RADIUS_M = 6378137.0
"""WGS-84 equatorial radius (NIMA TR8350.2), m."""


def ned_to_latlon_deg(north_m: float, east_m: float, lat0_deg: float,
                      lon0_deg: float) -> tuple[float, float]:  # fmt: skip
    """(lat, lon) in degrees of a point ``north_m``/``east_m`` from (lat0, lon0)."""
    lat = lat0_deg + math.degrees(north_m / EARTH_RADIUS_M)
    lon = lon0_deg + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))))
    return lat, lon


def latlon_to_ned_m(lat_deg: float, lon_deg: float, lat0_deg: float,
                    lon0_deg: float) -> tuple[float, float]:  # fmt: skip
    """(north, east) in metres of (lat, lon) from (lat0, lon0): ``ned_to_latlon_deg``'s
    inverse."""
    north = math.radians(lat_deg - lat0_deg) * EARTH_RADIUS_M
    east = math.radians(lon_deg - lon0_deg) * EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))
    return north, east
