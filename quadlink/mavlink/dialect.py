"""MAVLink 2 and pymavlink's ``common`` dialect, chosen once for the whole process.

pymavlink's ``mavutil`` picks its wire version from the ``MAVLINK20`` environment
variable when it is first imported, and speaks MAVLink 1 without it. Every quadlink
module takes pymavlink from here, so the variable is set before any pymavlink import
in the process, whichever module comes first. ``mavutil`` is imported on first use
(``from quadlink.mavlink.dialect import mavutil``): it costs about 0.2 s that the SITL,
which only needs the dialect, does not pay.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

MavlinkMessage = mavlink2.MAVLink_message

__all__ = ["MavlinkMessage", "mavlink2"]


def __getattr__(name: str) -> ModuleType:
    """``mavutil``, imported on first use (after MAVLINK20 is set, above)."""
    if name == "mavutil":
        return importlib.import_module("pymavlink.mavutil")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
