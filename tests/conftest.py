"""Shared test set-up: every test process speaks MAVLink 2 (pymavlink reads this at import)."""

import os

os.environ.setdefault("MAVLINK20", "1")
