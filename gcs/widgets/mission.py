"""The Mission tab: load a .plan or .waypoints file, upload, download, clear, start.

The table lists the mission file just loaded, or, once a transfer succeeded, what the
vehicle holds, each item with its state as the vehicle reports it (MISSION_CURRENT,
MISSION_ITEM_REACHED: pending, current, reached). Messages up: the view reads files
(``quadlink.mission.files``) but never sends; it posts ``Requested`` and the app queues
the transfer for the reader thread.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.message import Message
from textual.widgets import DataTable, Input, Static

from gcs.missions import DOWNLOAD, UPLOAD
from gcs.model import VehicleModel
from quadlink.mission.files import MissionFileError, read_mission
from quadlink.mission.items import MissionError, MissionItem, MissionPlan, command_name, frame_name

STATE_STYLE = {"reached": "green", "current": "bold black on yellow", "pending": "",
               "planned": "dim"}  # fmt: skip


class MissionView(Vertical):
    """``o`` file, ``u`` upload, ``g`` download, ``x`` clear, ``s`` start."""

    BINDINGS = [
        Binding("o", "open", "Open file"),
        Binding("u", "request('upload')", "Upload"),
        Binding("g", "request('download')", "Download"),
        Binding("x", "request('clear')", "Clear"),
        Binding("s", "request('start')", "Start"),
    ]

    @dataclass
    class Requested(Message):
        """The user asked for a transfer: UPLOAD (of ``plan``), DOWNLOAD, CLEAR or START."""

        kind: str
        plan: MissionPlan | None

    def __init__(self, **kwargs: object) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self.plan: MissionPlan | None = None
        self.plan_name = ""
        self._plan_over_items_version: int | None = -1
        """The vehicle's ``items_version`` when the file was loaded (None: taken at the next
        draw): until it changes, the table shows the file; after a transfer, the
        vehicle's mission."""
        self._drawn: object = None

    def compose(self) -> ComposeResult:
        yield Input(placeholder="mission file (.plan or .waypoints), Enter loads it",
                    id="mission-file")  # fmt: skip
        yield Static(id="mission-summary")
        yield DataTable(id="mission-table", cursor_type="row", zebra_stripes=True)

    def on_mount(self) -> None:
        table = self.query_one("#mission-table", DataTable)
        for label, width in (("#", 3), ("command", 12), ("alt ref", 7), ("lat", 11),
                             ("lon", 12), ("alt m", 6), ("state", 8)):  # fmt: skip
            table.add_column(label, width=width)

    # -- input -------------------------------------------------------------------------------

    def action_open(self) -> None:
        self.query_one("#mission-file", Input).focus()

    def action_request(self, kind: str) -> None:
        if kind == UPLOAD and self.plan is None:
            self.notify("load a mission file first (o)", severity="warning")
            return
        self.post_message(self.Requested(kind, self.plan if kind == UPLOAD else None))

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        if self.load(event.value.strip()):  # a bad name stays in the field, to be fixed
            self.query_one("#mission-table", DataTable).focus()

    def on_key(self, event: object) -> None:
        """Escape leaves the file name for the table (where the tab's keys work)."""
        if getattr(event, "key", "") == "escape" and self.query_one("#mission-file").has_focus:
            self.query_one("#mission-table", DataTable).focus()

    def load(self, path_text: str) -> bool:
        """Read a mission file; a bad one is a one-line notification, nothing else."""
        if not path_text:
            return False
        try:
            plan = read_mission(Path(path_text).expanduser())
        except (MissionFileError, MissionError, OSError) as exc:
            self.notify(str(exc) if not isinstance(exc, OSError)
                        else f"{path_text}: {exc.strerror}", severity="error")  # fmt: skip
            return False
        self.plan, self.plan_name = plan, Path(path_text).name
        self._plan_over_items_version = None
        self._drawn = None
        self.notify(f"{self.plan_name}: {len(plan.items)} items loaded", timeout=2)
        return True

    # -- drawing -----------------------------------------------------------------------------

    def shown_items(self, vehicle: VehicleModel | None) -> tuple[tuple[MissionItem, ...], bool]:
        """(items, from the vehicle?): the file until a transfer changes the vehicle's."""
        nav = vehicle.nav if vehicle is not None else None
        if nav is not None and self._plan_over_items_version is None:
            self._plan_over_items_version = nav.items_version
        if self.plan is not None and (nav is None
                                      or nav.items_version == self._plan_over_items_version):
            return self.plan.items, False  # fmt: skip
        return (nav.mission if nav is not None else ()), True

    def show(self, vehicle: VehicleModel | None, now_s: float) -> None:
        items, on_vehicle = self.shown_items(vehicle)
        nav = vehicle.nav if vehicle is not None else None
        transfer = nav.transfer if nav is not None else None
        machine = transfer.machine if transfer is not None else None
        state = (vehicle.system_id if vehicle else None, id(items), on_vehicle,
                 nav.mission_version if nav else -1, id(machine),
                 machine.progress if machine else None, machine.done if machine else None)
        if state == self._drawn:
            return
        self._drawn = state
        self.query_one("#mission-summary", Static).update(
            self._summary(vehicle, items, on_vehicle))
        table = self.query_one("#mission-table", DataTable)
        table.clear()
        progress = nav.progress if nav is not None else None
        for item in items:
            item_state = (progress.item_state(item.seq)
                          if on_vehicle and progress is not None else "planned")  # fmt: skip
            table.add_row(*_cells(item), Text(item_state, style=STATE_STYLE[item_state]),
                          key=str(item.seq))  # fmt: skip
        if progress is not None and on_vehicle and progress.current_seq is not None:
            if 0 <= progress.current_seq < table.row_count:
                table.move_cursor(row=progress.current_seq)

    def _summary(self, vehicle: VehicleModel | None, items: tuple[MissionItem, ...],
                 on_vehicle: bool) -> Text:  # fmt: skip
        t = Text()
        if self.plan is not None:
            t.append("file ", style="dim")
            t.append(f"{self.plan_name} ({len(self.plan.items)} items)  ")
        if vehicle is None:
            t.append("no vehicle yet", style="italic")
            return t
        nav = vehicle.nav
        t.append(f"vehicle {vehicle.system_id}: ", style="dim")
        p = nav.progress
        if p.total is None:
            t.append("no mission reported" if p.current_seq is None else f"item {p.current_seq}")
        else:
            done = len(p.reached)
            t.append(f"item {p.current_seq} of {p.total}, {p.state_name}", style="bold")
            t.append(f", {done}/{p.total} reached ({100 * done / p.total:.0f} %)")
        t.append("\ntable: " + ("what the vehicle holds" if on_vehicle else "the file"),
                 style="dim")  # fmt: skip
        transfer = nav.transfer
        if transfer is not None:
            t.append("\n")
            machine = transfer.machine
            done_n, total = machine.progress
            if not machine.done:
                t.append(f"{transfer.label}: {done_n}/{total}…", style="yellow")
            elif machine.result.ok:
                r = machine.result
                t.append(f"{transfer.label}: done", style="green")
                t.append(f" in {r.elapsed_s:.2f} s, {r.resends} re-sent"
                         + (f", {len(r.items)} items" if transfer.kind == DOWNLOAD else ""))
            else:
                t.append(f"{transfer.label}: FAILED {machine.result.error}", style="bold red")
        else:
            t.append("\n[o] file  [u] upload  [g] download  [x] clear  [s] start", style="dim")
        return t


def _cells(item: MissionItem) -> tuple[str, ...]:
    lat = f"{item.lat_deg:.7f}" if item.is_global else f"{item.x}"
    lon = f"{item.lon_deg:.7f}" if item.is_global else f"{item.y}"
    z = "—" if math.isnan(item.z) else f"{item.z:.1f}"
    return (str(item.seq), command_name(item.command)[:12], _frame_short(item.frame), lat, lon, z)


def _frame_short(frame: int) -> str:
    """What the altitude is measured from, in a word (the frame's full name is long)."""
    name = frame_name(frame)
    if "RELATIVE" in name:
        return "home"
    if "TERRAIN" in name:
        return "terrain"
    if name.startswith("GLOBAL"):
        return "AMSL"
    return name.lower()[:7]

