"""Parameter list with a filter; Enter edits the highlighted one (the app sends PARAM_SET).

Messages up: the view does not send anything itself, it posts ``EditRequested`` and the
app asks for the new value and queues the PARAM_SET.
"""

from __future__ import annotations

from dataclasses import dataclass

from textual.app import ComposeResult
from textual.containers import Vertical
from textual.message import Message
from textual.widgets import DataTable, Input, Static

from gcs.model import VehicleModel
from quadlink.mavlink.codec import mavlink2


class ParamsView(Vertical):
    @dataclass
    class EditRequested(Message):
        """The user wants to edit parameter ``name`` (the app owns the link)."""

        name: str

    def __init__(self, **kwargs: object) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self._drawn: tuple[int, int, str] = (-1, -1, "")

    def compose(self) -> ComposeResult:
        yield Input(placeholder="filter parameters (/)", id="param-filter")
        yield Static(id="param-summary")
        yield DataTable(id="param-table", cursor_type="row", zebra_stripes=True)

    def on_mount(self) -> None:
        table = self.query_one("#param-table", DataTable)
        table.add_column("name", key="name")
        table.add_column("value", key="value", width=12)
        table.add_column("type", key="type")
        table.add_column("edit", key="note", width=24)

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self.query_one("#param-table", DataTable).focus()

    def on_key(self, event: object) -> None:
        """Escape leaves the filter for the table (where the app's keys work again)."""
        if getattr(event, "key", "") == "escape" and self.query_one("#param-filter").has_focus:
            self.query_one("#param-table", DataTable).focus()

    def show(self, vehicle: VehicleModel | None, now_s: float) -> None:
        if vehicle is None:
            return
        needle = self.query_one("#param-filter", Input).value.strip().upper()
        state = (vehicle.system_id, vehicle.params_version, needle)
        if state == self._drawn:
            return
        self._drawn = state
        self.query_one("#param-summary", Static).update(
            f"{len(vehicle.params)}/{vehicle.param_count} parameters from sys "
            f"{vehicle.system_id}   [dim]Enter: edit  /: filter[/dim]"
        )
        table = self.query_one("#param-table", DataTable)
        wanted = sorted(p for p in vehicle.params if needle in p)
        if list(table.rows) != wanted:
            cursor_key = _cursor_key(table)
            table.clear()
            for name in wanted:
                table.add_row(*_cells(vehicle, name), key=name)
            if cursor_key in wanted:
                table.move_cursor(row=wanted.index(cursor_key))
        else:
            for name in wanted:
                for key, value in zip(
                    ("name", "value", "type", "note"), _cells(vehicle, name), strict=True
                ):
                    table.update_cell(name, key, value)

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        event.stop()
        if event.row_key.value is not None:
            self.post_message(self.EditRequested(event.row_key.value))


def _cursor_key(table: DataTable) -> str | None:
    if not table.row_count:
        return None
    return table.coordinate_to_cell_key(table.cursor_coordinate).row_key.value


def _cells(vehicle: VehicleModel, name: str) -> tuple[str, str, str, str]:
    p = vehicle.params[name]
    is_float = p.param_type in (mavlink2.MAV_PARAM_TYPE_REAL32, mavlink2.MAV_PARAM_TYPE_REAL64)
    value = f"{p.value:.6g}" if is_float else str(int(p.value))
    kind = "FLOAT" if is_float else "INT32"
    note = p.note if p.pending is None else f"sent {p.pending:g}…"
    return name, value, kind, note
