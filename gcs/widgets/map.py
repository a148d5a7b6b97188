"""The map: a top-down view in text cells, north up, around the shown vehicle or home.

``render_map`` is pure (a test calls it with numbers and reads the text back); ``MapView``
gathers its inputs from the fleet and owns the zoom. A text cell is about twice as tall
as it is wide, so a row spans twice the metres of a column: distances on screen keep
their proportions. Drawn, bottom layer first: the shown vehicle's track, the mission's
legs and its waypoints with their numbers, home (``H``), every vehicle on the link as an
arrow along its heading (the shown one bold, its system id beside it), a scale bar.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import islice

from rich.text import Text
from textual.binding import Binding
from textual.widgets import Static

from gcs.model import VehicleModel
from quadlink.geo import latlon_to_ned_m
from quadlink.mission.items import POSITION_COMMANDS, MissionItem

#: Metres per text column at each zoom step (a row is twice that).
ZOOM_M_PER_COL = (0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0)
DEFAULT_ZOOM = 2
#: Text rows per column width: terminal cells are about 2:1 (as the horizon assumes).
CELL_ASPECT = 2.0
#: Arrows for headings in 45° sectors from north, clockwise.
ARROWS = "↑↗→↘↓↙←↖"
#: How many of the other vehicles' newest track points are drawn (a short tail each: at
#: 100 vehicles, whole tracks would cost more than the link).
OTHER_TAIL_POINTS = 20

STYLE_TRACK = "dim cyan"
STYLE_LEG = "dim yellow"
STYLE_WAYPOINT = {"pending": "bold yellow", "current": "bold black on yellow",
                  "reached": "bold green"}  # fmt: skip
STYLE_HOME = "bold magenta"
STYLE_SHOWN = "bold red"
STYLE_OTHER = "cyan"
STYLE_STALE = "dim red"


@dataclass(frozen=True, slots=True)
class MapVehicle:
    system_id: int
    lat_deg: float
    lon_deg: float
    heading_deg: float
    shown: bool = False
    stale: bool = False


@dataclass(frozen=True, slots=True)
class MapWaypoint:
    seq: int
    lat_deg: float
    lon_deg: float
    state: str = "pending"
    """``pending``, ``current`` or ``reached`` (MissionProgress.item_state)."""


def arrow(heading_deg: float) -> str:
    if math.isnan(heading_deg):
        return "●"
    return ARROWS[round((heading_deg % 360.0) / 45.0) % 8]


def scale_label(m_per_col: float, width: int) -> str:
    """A scale bar about a fifth of the width: ``├────┤ 20 m``."""
    cols = max(4, width // 5)
    metres = cols * m_per_col
    nice = _nice(metres)
    cols = max(2, round(nice / m_per_col))
    text = f"{nice:g} m" if nice < 1000 else f"{nice / 1000:g} km"
    return "├" + "─" * (cols - 2) + "┤ " + text


def _nice(x: float) -> float:
    """1, 2 or 5 times a power of ten, at most ``x``."""
    p = 10 ** math.floor(math.log10(x))
    return max(m * p for m in (1, 2, 5) if m * p <= x)


class _Canvas:
    def __init__(self, width: int, height: int, centre: tuple[float, float],
                 m_per_col: float) -> None:  # fmt: skip
        self.width, self.height = width, height
        self.centre = centre
        self.m_per_col = m_per_col
        self.chars = [[" "] * width for _ in range(height)]
        self.styles: list[list[str]] = [[""] * width for _ in range(height)]

    def cell(self, lat: float, lon: float) -> tuple[int, int] | None:
        if math.isnan(lat) or math.isnan(lon):
            return None
        north, east = latlon_to_ned_m(lat, lon, *self.centre)
        col = self.width // 2 + round(east / self.m_per_col)
        row = self.height // 2 - round(north / (self.m_per_col * CELL_ASPECT))
        if 0 <= col < self.width and 0 <= row < self.height:
            return row, col
        return None

    def put(self, rc: tuple[int, int] | None, text: str, style: str) -> None:
        if rc is None:
            return
        row, col = rc
        for i, ch in enumerate(text):
            if col + i < self.width:
                self.chars[row][col + i] = ch
                self.styles[row][col + i] = style

    def line(self, a: tuple[float, float], b: tuple[float, float], ch: str, style: str) -> None:
        """Dots along a leg, in cell steps (both ends may be off screen)."""
        na, ea = latlon_to_ned_m(*a, *self.centre)
        nb, eb = latlon_to_ned_m(*b, *self.centre)
        ca, ra = ea / self.m_per_col, -na / (self.m_per_col * CELL_ASPECT)
        cb, rb = eb / self.m_per_col, -nb / (self.m_per_col * CELL_ASPECT)
        steps = int(min(4 * (self.width + self.height), max(abs(cb - ca), abs(rb - ra))))
        for i in range(1, steps):
            f = i / steps
            col = self.width // 2 + round(ca + f * (cb - ca))
            row = self.height // 2 + round(ra + f * (rb - ra))
            if 0 <= col < self.width and 0 <= row < self.height:
                self.chars[row][col] = ch
                self.styles[row][col] = style

    def text(self) -> Text:
        out = Text()
        for r in range(self.height):
            row_chars, row_styles = self.chars[r], self.styles[r]
            start = 0
            for c in range(1, self.width + 1):  # one segment per run of one style
                if c == self.width or row_styles[c] != row_styles[start]:
                    out.append("".join(row_chars[start:c]), style=row_styles[start] or None)
                    start = c
            if r < self.height - 1:
                out.append("\n")
        return out


def render_map(
    width: int,
    height: int,
    centre: tuple[float, float],
    m_per_col: float,
    *,
    home: tuple[float, float] | None = None,
    waypoints: Sequence[MapWaypoint] = (),
    vehicles: Sequence[MapVehicle] = (),
    tracks: Iterable[tuple[Sequence[tuple[float, float]], str]] = (),
) -> Text:
    """The map as ``height`` rows of ``width`` cells; the last row is the scale bar."""
    canvas = _Canvas(width, max(1, height - 1), centre, m_per_col)
    for points, style in tracks:
        for lat, lon in points:
            canvas.put(canvas.cell(lat, lon), "·", style)
    for a, b in zip(waypoints, waypoints[1:], strict=False):
        canvas.line((a.lat_deg, a.lon_deg), (b.lat_deg, b.lon_deg), "∙", STYLE_LEG)
    for wp in waypoints:
        canvas.put(canvas.cell(wp.lat_deg, wp.lon_deg), str(wp.seq),
                   STYLE_WAYPOINT.get(wp.state, STYLE_WAYPOINT["pending"]))  # fmt: skip
    if home is not None:
        canvas.put(canvas.cell(*home), "H", STYLE_HOME)
    for v in sorted(vehicles, key=lambda v: v.shown):  # the shown one on top
        rc = canvas.cell(v.lat_deg, v.lon_deg)
        style = STYLE_SHOWN if v.shown else STYLE_STALE if v.stale else STYLE_OTHER
        canvas.put(rc, arrow(v.heading_deg), style)
        if rc is not None and (v.shown or len(vehicles) <= 10):
            canvas.put((rc[0], rc[1] + 1), str(v.system_id), style)
    out = canvas.text()
    out.append("\n")
    out.append(scale_label(m_per_col, width), style="bold")
    out.append(f"  1 col = {m_per_col:g} m  N↑", style="dim")
    return out


def fit_zoom(width: int, height: int, centre: tuple[float, float],
             points: Iterable[tuple[float, float]]) -> int:  # fmt: skip
    """The closest zoom step at which every point is on screen around ``centre``."""
    reach_n = reach_e = 0.0
    for lat, lon in points:
        if math.isnan(lat) or math.isnan(lon):
            continue
        north, east = latlon_to_ned_m(lat, lon, *centre)
        reach_n, reach_e = max(reach_n, abs(north)), max(reach_e, abs(east))
    for step, m_per_col in enumerate(ZOOM_M_PER_COL):
        if (reach_e <= (width // 2 - 2) * m_per_col
                and reach_n <= (height // 2 - 2) * m_per_col * CELL_ASPECT):  # fmt: skip
            return step
    return len(ZOOM_M_PER_COL) - 1


class MapView(Static, can_focus=True):
    """The Map tab. ``+``/``-`` zoom, ``f`` fits everything, ``c`` centres on home or
    follows the shown vehicle."""

    BINDINGS = [
        Binding("plus,equals_sign", "zoom(-1)", "Zoom in"),
        Binding("minus", "zoom(1)", "Zoom out"),
        Binding("f", "fit", "Fit"),
        Binding("c", "centre", "Centre"),
    ]

    def __init__(self, **kwargs: object) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self.zoom = DEFAULT_ZOOM
        self.follow = True
        """Centre on the shown vehicle (else on its home)."""
        self._fit_next = False
        self._drawn: object = None

    def action_zoom(self, step: int) -> None:
        self.zoom = max(0, min(len(ZOOM_M_PER_COL) - 1, self.zoom + step))

    def action_fit(self) -> None:
        self._fit_next = True

    def action_centre(self) -> None:
        self.follow = not self.follow

    @property
    def m_per_col(self) -> float:
        return ZOOM_M_PER_COL[self.zoom]

    def show(self, vehicle: VehicleModel | None, vehicles: Sequence[VehicleModel],
             now_s: float, planned: Sequence[MissionItem] = ()) -> None:  # fmt: skip
        """``planned``: a loaded file's items, drawn while the vehicle's mission is not
        known."""
        width, height = self.content_region.width, self.content_region.height
        if width < 4 or height < 2:
            return
        if vehicle is None:
            self._draw(Text("no vehicle yet: the map centres on the first one heard",
                            style="italic"))  # fmt: skip
            return
        nav = vehicle.nav
        home = nav.home[:2] if nav.home is not None else None
        here = (vehicle.lat_deg, vehicle.lon_deg)
        centre = here if self.follow or home is None else home
        if math.isnan(centre[0]):
            centre = home if home is not None else centre
        if math.isnan(centre[0]):
            self._draw(Text(f"vehicle {vehicle.system_id}: no position yet", style="italic"))
            return
        progress = nav.progress
        waypoints = [
            MapWaypoint(item.seq, item.lat_deg, item.lon_deg, progress.item_state(item.seq))
            for item in (nav.mission or planned)
            if item.is_global and item.command in POSITION_COMMANDS and (item.x or item.y)
        ]
        marks = [MapVehicle(v.system_id, v.lat_deg, v.lon_deg, v.yaw_deg,
                            v is vehicle, v.link_state(now_s) == "lost")
                 for v in vehicles]  # fmt: skip
        if self._fit_next:
            self._fit_next = False
            points = [(m.lat_deg, m.lon_deg) for m in marks] + [
                (w.lat_deg, w.lon_deg) for w in waypoints] + ([home] if home else [])
            self.zoom = fit_zoom(width, height - 1, centre, points)
        tracks: list[tuple[Sequence[tuple[float, float]], str]] = [
            (list(islice(reversed(v.nav.track), OTHER_TAIL_POINTS)), "dim")
            for v in vehicles if v is not vehicle
        ]
        tracks.append((list(nav.track), STYLE_TRACK))
        self._draw(render_map(width, height, centre, self.m_per_col, home=home,
                              waypoints=waypoints, vehicles=marks, tracks=tracks))  # fmt: skip

    def _draw(self, content: Text) -> None:
        if content != self._drawn:
            self._drawn = content
            self.update(content, layout=False)
