"""Scrolling time series of the selected vehicle, one group (altitude/attitude/controls) at a time.

The model keeps every sample; this view draws only the last ``window_s`` seconds, and only
when the app refreshes it (10-20 Hz), so the drawing cost is fixed whatever the message
rate; ``Chart`` bins the samples into its width by time.
"""

from __future__ import annotations

import bisect

from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import Label, Static

from gcs.model import NAMED_PREFIX, PLOT_GROUPS, VehicleModel
from gcs.widgets.chart import Chart
from gcs.widgets.dashboard import fmt

#: Units for the series names (the model's names carry them; this is the label text).
_LABELS = {
    "alt_m": "altitude (m, rel. home)",
    "climb_m_s": "climb (m/s)",
    "roll_deg": "roll (°)",
    "pitch_deg": "pitch (°)",
    "yaw_deg": "yaw (°)",
    "thrust": "thrust setpoint (0..1)",
    "rotor1_us": "rotor 1 (µs)",
    "rotor2_us": "rotor 2 (µs)",
    "rotor3_us": "rotor 3 (µs)",
    "rotor4_us": "rotor 4 (µs)",
}


def _label(name: str) -> str:
    return _LABELS.get(name) or name.removeprefix(NAMED_PREFIX)


def _dom_id(name: str) -> str:
    """A widget id from a series name (named values may hold dots and odd characters)."""
    return "".join(c if c.isalnum() or c in "_-" else "_" for c in name)


_COLORS = ("green", "cyan", "magenta", "yellow", "bright_blue")

#: Plot windows offered by + and - (seconds of history).
WINDOWS_S = (5.0, 10.0, 20.0, 60.0)


class PlotsView(Vertical):
    """All series of one group, stacked; ``g`` cycles the group, ``+``/``-`` the window."""

    BINDINGS = [
        ("g", "next_group", "Plot group"),
        ("plus,equals_sign", "wider", "Wider"),
        ("minus", "narrower", "Narrower"),
    ]
    can_focus = True

    def __init__(self, **kwargs: object) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self.group = "altitude"
        self.window_s = 20.0
        self._built_for: tuple[str, tuple[str, ...]] = ("", ())
        self._groups: dict[str, tuple[str, ...]] = dict(PLOT_GROUPS)

    def compose(self) -> ComposeResult:
        yield Static(id="plot-title")
        yield Vertical(id="plot-rows")

    def action_next_group(self) -> None:
        names = list(self._groups)
        self.group = names[(names.index(self.group) + 1) % len(names)]

    def action_wider(self) -> None:
        i = WINDOWS_S.index(self.window_s)
        self.window_s = WINDOWS_S[min(i + 1, len(WINDOWS_S) - 1)]

    def action_narrower(self) -> None:
        i = WINDOWS_S.index(self.window_s)
        self.window_s = WINDOWS_S[max(i - 1, 0)]

    def _rebuild(self) -> None:
        rows = self.query_one("#plot-rows", Vertical)
        rows.remove_children()
        for i, name in enumerate(self._groups[self.group]):
            rows.mount(Label(id=f"lbl-{_dom_id(name)}", classes="plot-label"))
            rows.mount(Chart(_COLORS[i % len(_COLORS)], id=f"chart-{_dom_id(name)}"))
        self._built_for = (self.group, self._groups[self.group])

    def show(self, vehicle: VehicleModel | None, now_s: float) -> None:
        if vehicle is not None:
            self._groups = vehicle.plot_groups()
        if self.group not in self._groups:
            self.group = "altitude"
        if self._built_for != (self.group, self._groups[self.group]):
            self._rebuild()
            return  # the new widgets mount before the next refresh
        groups = " ".join(f"[b]{g}[/b]" if g == self.group else g for g in self._groups)
        self.query_one("#plot-title", Static).update(
            f"{groups}   window {self.window_s:g} s   [dim]g: group  +/-: window[/dim]"
        )
        if vehicle is None:
            return
        start_s = now_s - self.window_s
        for name in self._groups[self.group]:
            series = vehicle.series[name]
            t_s = list(series.t_s)
            values = list(series.v)
            try:
                chart = self.query_one(f"#chart-{_dom_id(name)}", Chart)
                label = self.query_one(f"#lbl-{_dom_id(name)}", Label)
            except Exception:  # noqa: BLE001 - mid-rebuild
                return
            chart.plot(t_s, values, now_s, self.window_s)
            values = values[bisect.bisect_left(t_s, start_s) :]
            if values:
                label.update(
                    f"{_label(name)}  [b]{fmt(values[-1], '.2f')}[/b]  "
                    f"[dim]min {min(values):.2f} max {max(values):.2f}[/dim]"
                )
            else:
                label.update(f"{_label(name)}  [dim]no data[/dim]")


class TrendsPanel(Horizontal):
    """Dashboard strip of short charts, shown only when the terminal is wide and tall."""

    SERIES = (
        ("alt_m", "altitude m"),
        ("climb_m_s", "climb m/s"),
        ("roll_deg", "roll °"),
        ("pitch_deg", "pitch °"),
    )
    WINDOW_S = 30.0

    def compose(self) -> ComposeResult:
        for i, (name, title) in enumerate(self.SERIES):
            chart = Chart(_COLORS[i % len(_COLORS)], id=f"trend-{name}", classes="trend")
            chart.border_title = f"{title} · {self.WINDOW_S:g} s"
            yield chart

    def show(self, vehicle: VehicleModel | None, now_s: float) -> None:
        if vehicle is None or not self.display:
            return
        for name, _ in self.SERIES:
            series = vehicle.series[name]
            self.query_one(f"#trend-{name}", Chart).plot(
                list(series.t_s), list(series.v), now_s, self.WINDOW_S
            )
