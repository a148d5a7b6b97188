"""The fleet table: one row per vehicle on the link; Enter shows (and commands) that one.

Built to hold a hundred vehicles at full telemetry: rows are added once, and a refresh
rewrites only the cells whose text changed (a DataTable cell update repaints its row),
so a steady fleet costs little more than the rows that move. Messages up: the table
never sends anything; it posts ``Selected`` and the app switches the shown vehicle, to
which every command goes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from textual.message import Message
from textual.widgets import DataTable

from gcs.model import VehicleModel
from gcs.widgets.dashboard import fmt

#: A STATUSTEXT of WARNING or worse stays in the warnings column this long (QGC shows
#: such a message until acknowledged; a table of a hundred needs them to clear).
WARNING_SHOW_S = 10.0
#: Battery percentage below which the row warns (the dashboard draws it red below 20 %).
LOW_BATTERY_PCT = 20.0
#: MAV_SEVERITY_WARNING (common.xml): this and the more severe ones are warnings.
SEVERITY_WARNING = 4

COLUMNS = (("", 1), ("sys", 4), ("mode", 12), ("armed", 5), ("alt m", 7), ("batt", 9),
           ("link", 6), ("warnings", 40))  # fmt: skip
KEYS = ("shown", "sys", "mode", "armed", "alt", "batt", "link", "warnings")


def vehicle_warnings(vehicle: VehicleModel, now_s: float) -> list[str]:
    """What needs the pilot's eye: a lost link, a low battery, recent warnings."""
    out = []
    if vehicle.link_state(now_s) == "lost":
        out.append("LINK LOST")
    if vehicle.battery_pct < LOW_BATTERY_PCT:
        out.append(f"battery {vehicle.battery_pct:.0f} %")
    for line in reversed(vehicle.status_log):
        if now_s - line.time_s > WARNING_SHOW_S:
            break
        if line.severity <= SEVERITY_WARNING and not line.text.startswith("GCS:"):
            out.append(line.text)
            break
    return out


def fleet_row(vehicle: VehicleModel, now_s: float, shown: bool) -> tuple[str, ...]:
    age = now_s - vehicle.last_rx_s
    link = "—" if math.isnan(age) else f"{age:.1f}s" if age < 100 else f"{age:.0f}s"
    return (
        "▶" if shown else " ",
        str(vehicle.system_id),
        vehicle.mode,
        "ARMED" if vehicle.armed else "-",
        fmt(vehicle.alt_m, ".1f"),
        f"{fmt(vehicle.battery_pct, '.0f', '%')} {fmt(vehicle.battery_v, '.1f', 'V')}",
        link,
        "; ".join(vehicle_warnings(vehicle, now_s)),
    )


class FleetView(DataTable[str]):
    """Every vehicle: system id, mode, armed, altitude, battery, link age, warnings."""

    @dataclass
    class Selected(Message):
        system_id: int

    def __init__(self, **kwargs: object) -> None:
        super().__init__(cursor_type="row", zebra_stripes=True, **kwargs)  # type: ignore[arg-type]
        self._cells: dict[str, tuple[str, ...]] = {}

    def on_mount(self) -> None:
        for (label, width), key in zip(COLUMNS, KEYS, strict=True):
            self.add_column(label, key=key, width=width)

    def show(self, shown: VehicleModel | None, vehicles: Sequence[VehicleModel],
             now_s: float) -> None:  # fmt: skip
        added = False
        for vehicle in vehicles:
            key = str(vehicle.system_id)
            row = fleet_row(vehicle, now_s, vehicle is shown)
            old = self._cells.get(key)
            if old is None:
                self.add_row(*row, key=key)
                added = True
            else:
                for column, new, was in zip(KEYS, row, old, strict=True):
                    if new != was:
                        self.update_cell(key, column, new)
            self._cells[key] = row
        if added:  # by system id, wherever a late one joined
            self.sort("sys", key=int)
        if len(self._cells) > len(vehicles):  # a system turned out not to be a vehicle
            listed = {str(v.system_id) for v in vehicles}
            for key in [k for k in self._cells if k not in listed]:
                self.remove_row(key)
                del self._cells[key]

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        event.stop()
        if event.row_key.value is not None:
            self.post_message(self.Selected(int(event.row_key.value)))
