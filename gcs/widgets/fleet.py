"""The fleet table: one row per vehicle on the link; Enter shows (and commands) that one.

Built to hold a hundred vehicles at full telemetry (see ``FleetView``). Messages up: the
table never sends anything; it posts ``Selected`` and the app switches the shown
vehicle, to which every command goes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from rich.segment import Segment
from rich.style import Style
from rich.text import Text
from textual import events
from textual.binding import Binding
from textual.message import Message
from textual.strip import Strip
from textual.widget import Widget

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


class FleetView(Widget, can_focus=True):
    """Every vehicle: system id, mode, armed, altitude, battery, link age, warnings.

    Not a DataTable: at a hundred rows changing ten times a second, the DataTable's
    per-cell repaint held the screen to 3 draws/s and the model lock long enough to delay
    the link by a second and a half (measured by tests/processes/test_gcs_fleet_load.py).
    Not a Static's text either: Textual wraps and formats a text anew on every draw, 40 %
    of the widget rendering with a hundred vehicles at 37 200 msg/s (py-spy). This is
    Textual's line API: each visible row one strip of two segments, made when its text
    changed, handed over as it is (``render_line``). ``up``/``down``/``pageup``/
    ``pagedown``/``home``/``end`` move the cursor, ``enter`` shows (and commands) the
    vehicle under it."""

    BINDINGS = [
        Binding("up", "cursor(-1)", "Up", show=False),
        Binding("down", "cursor(1)", "Down", show=False),
        Binding("pageup", "page(-1)", "Page up", show=False),
        Binding("pagedown", "page(1)", "Page down", show=False),
        Binding("home", "cursor(-100000)", "First", show=False),
        Binding("end", "cursor(100000)", "Last", show=False),
        Binding("enter", "select", "Select vehicle"),
    ]

    @dataclass
    class Selected(Message):
        system_id: int

    def __init__(self, **kwargs: object) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self.rows: list[tuple[str, ...]] = []
        """The rows as last drawn, by system id."""
        self.cursor_row = 0
        self._top = 0
        self._drawn: object = None
        self._strips: list[Strip] = []
        """The visible lines as drawn (header first)."""
        self._strip_cache: dict[tuple[tuple[str, ...], str], Strip] = {}

    @property
    def row_count(self) -> int:
        return len(self.rows)

    def row_of(self, system_id: int) -> tuple[str, ...] | None:
        key = str(system_id)
        return next((row for row in self.rows if row[1] == key), None)

    def show(self, shown: VehicleModel | None, vehicles: Sequence[VehicleModel],
             now_s: float) -> None:  # fmt: skip
        """Take the rows (call under the model lock); ``draw`` puts them on screen."""
        self.rows = [fleet_row(v, now_s, v is shown) for v in vehicles]
        self.cursor_row = max(0, min(self.cursor_row, len(self.rows) - 1))

    def draw(self) -> None:
        """Render the visible rows (outside the lock: the reader need not wait for it)."""
        height = max(2, self.content_region.height) - 1  # the header line
        if self.cursor_row < self._top:
            self._top = self.cursor_row
        elif self.cursor_row >= self._top + height:
            self._top = self.cursor_row - height + 1
        self._top = max(0, min(self._top, max(0, len(self.rows) - height)))
        visible = self.rows[self._top : self._top + height]
        state = (self._top, self.cursor_row, height, tuple(visible), self.has_focus)
        if state == self._drawn:
            return
        self._drawn = state
        base = self.rich_style
        cache = self._strip_cache
        fresh: dict[tuple[tuple[str, ...], str], Strip] = {}
        header = tuple(label for label, _ in COLUMNS)
        strips = [self._strip(header, "header", base, cache, fresh)]
        for i, row in enumerate(visible, start=self._top):
            mark = ("cursor" if self.has_focus else "current") if i == self.cursor_row else ""
            strips.append(self._strip(row, mark, base, cache, fresh))
        self._strips, self._strip_cache = strips, fresh  # rows gone from view are dropped
        self.refresh()

    #: Row looks: the header, the cursor (focused / not), warnings (rich style names).
    STYLES = {"header": "bold", "cursor": "reverse", "current": "bold", "": ""}

    def _strip(self, row: tuple[str, ...], mark: str, base: Style,
               cache: dict[tuple[tuple[str, ...], str], Strip],
               fresh: dict[tuple[tuple[str, ...], str], Strip]) -> Strip:  # fmt: skip
        """One line's strip, reused while its text and look stay the same."""
        key = (row, mark)
        strip = cache.get(key)
        if strip is None:
            style = base + Style.parse(self.STYLES[mark])
            warn = style + Style(color="yellow") if row[-1] and mark != "header" else style
            strip = Strip([Segment(_line(row[:-1]) + " ", style),
                           Segment(row[-1][: COLUMNS[-1][1]], warn)])  # fmt: skip
        fresh[key] = strip
        return strip

    def render_line(self, y: int) -> Strip:
        width = self.size.width
        if y < len(self._strips):
            return self._strips[y].crop_extend(0, width, self.rich_style)
        return Strip.blank(width, self.rich_style)

    def render(self) -> Text:
        """The visible lines as text (what ``render_line`` draws, for a test to read)."""
        return Text("\n".join(strip.text.rstrip() for strip in self._strips))

    def action_cursor(self, step: int) -> None:
        self.cursor_row = max(0, min(len(self.rows) - 1, self.cursor_row + step))
        self.draw()

    def action_page(self, pages: int) -> None:
        self.action_cursor(pages * max(1, self.content_region.height - 2))

    def action_select(self) -> None:
        if self.rows:
            self.post_message(self.Selected(int(self.rows[self.cursor_row][1])))

    def on_click(self, event: events.Click) -> None:
        row = self._top + event.y - 1  # below the header line
        if 0 <= row < len(self.rows):
            self.cursor_row = row
            self.action_select()

    def on_focus(self) -> None:
        self.draw()

    def on_blur(self) -> None:
        self.draw()


def _line(cells: tuple[str, ...]) -> str:
    """Cells padded to their columns' widths, one space between."""
    widths = [width for _, width in COLUMNS]
    return " ".join(cell[:w].ljust(w) for cell, w in zip(cells, widths, strict=False))
