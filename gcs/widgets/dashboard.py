"""Dashboard panels: one Static per concern, each rendering a ``VehicleModel`` it is handed.

Attributes down: the app calls ``show(vehicle, now_s)`` at the refresh rate; panels keep
no state of their own beyond what they draw, and never touch the link.
"""

from __future__ import annotations

import math
import re

from rich.text import Text
from textual.widgets import Static

from gcs.model import SEVERITY_NAMES, VehicleModel

#: Degrees of pitch per text row in the horizon (a row is about two columns tall).
HORIZON_DEG_PER_ROW = 10.0


def fmt(value: float, spec: str = ".1f", unit: str = "") -> str:
    """A number for the screen; NaN (never received) shows as a dash."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        width = re.match(r"[+\- ]?0?(\d*)", spec)
        return "—".rjust(int(width[1]) if width and width[1] else 1) + unit
    return f"{value:{spec}}{unit}"


class Panel(Static):
    """A bordered dashboard panel with a title; subclasses implement ``show``.

    Panels have fixed grid cells, so updates skip the relayout (``layout=False``), and are
    skipped altogether when nothing changed: at 10 Hz, re-laying out and recompositing
    every panel cost more than reading the link.
    """

    TITLE = ""

    _drawn: object = None

    def on_mount(self) -> None:
        self.border_title = self.TITLE

    def draw(self, content: Text | str) -> None:
        """Update only when the text changed: an unchanged panel is not recomposited."""
        if content != self._drawn:
            self._drawn = content
            self.update(content, layout=False)

    def show(self, vehicle: VehicleModel | None, now_s: float) -> None:
        raise NotImplementedError


class StatusPanel(Panel):
    TITLE = "Status"

    def show(self, vehicle: VehicleModel | None, now_s: float) -> None:
        if vehicle is None:
            self.draw(Text("waiting for a vehicle heartbeat…", style="italic"))
            return
        t = Text()
        t.append("Mode  ", style="dim")
        t.append(f"{vehicle.mode}\n", style="bold")
        t.append("      ")
        if vehicle.armed:
            t.append(" ARMED ", style="bold white on red")
        else:
            t.append(" DISARMED ", style="bold black on green")
        t.append(f" {vehicle.system_status}\n")
        t.append("Land  ", style="dim")
        t.append(f"{vehicle.landed_state}\n")
        t.append("Batt  ", style="dim")
        pct = vehicle.battery_pct
        style = "red" if pct < 20 else "yellow" if pct < 40 else ""
        t.append(f"{fmt(vehicle.battery_v, '.2f', ' V')} {fmt(pct, '.0f', ' %')}", style=style)
        t.append(f" {fmt(vehicle.battery_a, '.1f', ' A')}\n")
        age = vehicle.heartbeat_age_s(now_s)
        t.append("HB    ", style="dim")
        t.append(f"{fmt(age, '.1f', ' s ago')}", style="red bold" if age > 3.0 else "")
        if vehicle.link_state(now_s) == "lost":
            t.append("  LINK LOST", style="bold white on red")
        self.draw(t)


def horizon(roll_deg: float, pitch_deg: float, width: int, height: int) -> Text:
    """An artificial horizon as text: sky above, ground below, the line tilted by roll.

    Rolling right turns the world (so the line) counter-clockwise, as on a real attitude
    indicator; pitching up moves the line down.
    """
    t = Text()
    if math.isnan(roll_deg) or math.isnan(pitch_deg):
        roll_deg = pitch_deg = 0.0
    slope = math.tan(math.radians(max(-80.0, min(80.0, roll_deg))))
    offset_rows = -pitch_deg / HORIZON_DEG_PER_ROW
    mid_row = height // 2
    centre = (width - 1) / 2
    for r in range(height):
        for c in range(width):
            x = (c - centre) * 0.5  # cells are ~2:1, x in row units
            line_row = math.floor(height / 2 - (offset_rows + slope * x))
            if r == mid_row and abs(c - centre) <= 2:
                t.append("━" if abs(c - centre) > 0.5 else "◆", style="bold yellow")
            elif r == line_row:
                t.append("─", style="bold white on #6b4a2b")
            elif r < line_row:
                t.append(" ", style="on #1f5fa0")
            else:
                t.append(" ", style="on #6b4a2b")
        if r < height - 1:
            t.append("\n")
    return t


class AttitudePanel(Panel):
    TITLE = "Attitude"

    def show(self, vehicle: VehicleModel | None, now_s: float) -> None:
        roll = vehicle.roll_deg if vehicle else math.nan
        pitch = vehicle.pitch_deg if vehicle else math.nan
        yaw = vehicle.yaw_deg if vehicle else math.nan
        height = max(3, min(15, self.content_region.height))
        width = max(9, min(4 * height + 1, self.content_region.width - 16))
        box = horizon(roll, pitch, width, height).split("\n")
        first = max(0, height // 2 - 1)
        labels = {
            first: f" roll  {fmt(roll, '+6.1f', '°')}",
            first + 1: f" pitch {fmt(pitch, '+6.1f', '°')}",
            first + 2: f" yaw   {fmt(yaw, '+6.1f', '°')}",
        }
        out = Text()
        for i, line in enumerate(box):
            out.append_text(line)
            if i in labels:
                out.append(labels[i])
            if i < len(box) - 1:
                out.append("\n")
        self.draw(out)


class PositionPanel(Panel):
    TITLE = "Position"

    def show(self, vehicle: VehicleModel | None, now_s: float) -> None:
        v = vehicle
        if v is None:
            self.draw("")
            return
        t = Text()
        t.append("Alt   ", style="dim")
        t.append(f"{fmt(v.alt_m, '.2f', ' m')}", style="bold")
        t.append(f"  AMSL {fmt(v.alt_amsl_m, '.1f', ' m')}\n")
        t.append("Climb ", style="dim")
        t.append(
            f"{fmt(v.climb_m_s, '+.2f', ' m/s')}  GS {fmt(v.ground_speed_m_s, '.1f', ' m/s')}\n"
        )
        t.append("NED   ", style="dim")
        t.append(f"{fmt(v.north_m, '.1f')} {fmt(v.east_m, '.1f')} {fmt(v.down_m, '.1f')} m\n")
        t.append("Lat   ", style="dim")
        t.append(f"{fmt(v.lat_deg, '.7f')}\n")
        t.append("Lon   ", style="dim")
        t.append(f"{fmt(v.lon_deg, '.7f')}")
        self.draw(t)


class SetpointPanel(Panel):
    TITLE = "Setpoint vs measured"

    def show(self, vehicle: VehicleModel | None, now_s: float) -> None:
        v = vehicle
        if v is None:
            self.draw("")
            return
        t = Text()
        t.append("        target  meas.   err\n", style="dim")
        measured = (v.roll_deg, v.pitch_deg, v.yaw_deg)
        for name, target, meas in zip(
            ("roll", "pitch", "yaw"), v.target_deg, measured, strict=True
        ):
            err = target - meas
            if name == "yaw":
                err = (err + 180.0) % 360.0 - 180.0
            t.append(f"{name:<6}", style="dim")
            t.append(f"{fmt(target, '+7.1f')} {fmt(meas, '+7.1f')} {fmt(err, '+6.1f')}°\n")
        t.append("thrust", style="dim")
        t.append(f" {fmt(v.target_thrust, '.3f')}")
        self.draw(t)


class RotorPanel(Panel):
    TITLE = "Rotors"

    def show(self, vehicle: VehicleModel | None, now_s: float) -> None:
        v = vehicle
        if v is None or not v.rotor_us:
            self.draw(Text("no SERVO_OUTPUT_RAW yet", style="dim"))
            return
        bar_w = max(4, self.content_region.width - 20)
        t = Text()
        for i, us in enumerate(v.rotor_us):
            frac = max(0.0, min(1.0, (us - 1000) / 1000.0))
            full = round(frac * bar_w)
            t.append(f"M{i + 1} ", style="dim")
            t.append("█" * full, style="green")
            t.append("░" * (bar_w - full), style="dim")
            rad_s = v.rotor_rad_s[i] if i < len(v.rotor_rad_s) else math.nan
            t.append(f" {us:4d}µs {fmt(rad_s, '4.0f', 'r/s')}")
            if i < len(v.rotor_us) - 1:
                t.append("\n")
        self.draw(t)


class ControllerPanel(Panel):
    """The HOSMC's sliding variables, when the vehicle publishes them, and command results."""

    TITLE = "Controller · commands"

    def show(self, vehicle: VehicleModel | None, now_s: float) -> None:
        v = vehicle
        if v is None:
            self.draw("")
            return
        t = Text()
        if v.named_values:
            items = sorted(v.named_values.items())[:3]
            t.append("  ".join(f"{k} {val:+.3g}" for k, val in items) + "\n")
        else:
            t.append("sliding vars: not published\n", style="dim")
        for record in list(v.commands)[-4:]:
            style = {"ACCEPTED": "green", "pending": "yellow"}.get(record.result, "red")
            if record.result.startswith("IN_PROGRESS"):
                style = "yellow"
            t.append(f"{record.label[:18]:<18} ", style="dim")
            t.append(f"{record.result}\n", style=style)
        t.rstrip()
        self.draw(t)


def severity_style(severity: int) -> str:
    """MAV_SEVERITY → a colour: emergencies bold red … debug dim (as QGC's message list)."""
    return ("bold red", "bold red", "bold red", "red", "yellow", "cyan", "", "dim")[
        max(0, min(7, severity))
    ]


def severity_name(severity: int) -> str:
    return SEVERITY_NAMES[max(0, min(7, severity))]
