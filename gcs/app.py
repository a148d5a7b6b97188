"""The Textual app: composition of the model, the reader and the views.

``make_app(config)`` is the factory tests use (posting's ``make_posting``). The app holds
no vehicle state itself: a timer at ``refresh_hz`` copies what the visible view needs
out of the model under the reader's lock and hands it down. That timer is the coalescing
point: the link may bring 1000 messages a second, the screen is drawn 10 times.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.text import Text
from textual.app import App, ComposeResult, SystemCommand
from textual.binding import Binding
from textual.containers import Grid
from textual.css.query import NoMatches
from textual.screen import Screen
from textual.widgets import Footer, Static, TabbedContent, TabPane

from gcs import commands, missions
from gcs.model import Fleet, VehicleModel
from gcs.reader import ParamFetchRequest, ParamSetRequest, Reader, RecordRequest, Request
from gcs.widgets.dashboard import (
    AttitudePanel,
    ControllerPanel,
    PositionPanel,
    RotorPanel,
    SetpointPanel,
    StatusPanel,
)
from gcs.widgets.dialogs import ConfirmScreen, InputScreen, PickScreen
from gcs.widgets.fleet import FleetView
from gcs.widgets.link import LinkView
from gcs.widgets.map import MapView
from gcs.widgets.messages import MessagesView
from gcs.widgets.mission import MissionView
from gcs.widgets.params import ParamsView
from gcs.widgets.plots import PlotsView, TrendsPanel
from quadlink.links import open_connection
from quadlink.mavlink.flavours import Flavour
from quadlink.mavlink.signing import SigningKey

#: Terminal size from which the dashboard uses three columns and shows trend charts.
WIDE_COLUMNS = 150
TALL_ROWS = 40


@dataclass(frozen=True, slots=True)
class GcsConfig:
    """How ``quadlink gcs`` connects and draws."""

    url: str = "udpin:0.0.0.0:14550"
    """MAVLink connection string (as QGC: listen on 14550), or ``zenoh:`` for the bridge."""
    system_id: int | None = None
    """Vehicle to show first; None: the first one heard."""
    tlog_path: Path | None = None
    """Record the session to this .tlog from the start."""
    refresh_hz: float = 10.0
    """Screen refresh rate; independent of the telemetry rate."""
    own_system_id: int = 255
    """GCS identity (QGC's 255/190, contract §1)."""
    own_component_id: int = 190
    signing_key: SigningKey | None = None
    """Sign what we send and accept only signed frames (see docs/gcs.md)."""


class MainScreen(Screen[None]):
    """Top bar, the tabs, the footer. Queried through ``app.main`` so refreshes keep
    working while a dialog is on top."""

    def compose(self) -> ComposeResult:
        yield Static(id="topbar")
        with TabbedContent(initial="dash"):
            with TabPane("Dash", id="dash"), Grid(id="dash-grid"):
                yield StatusPanel(id="p-status")
                yield AttitudePanel(id="p-attitude")
                yield PositionPanel(id="p-position")
                yield SetpointPanel(id="p-setpoint")
                yield RotorPanel(id="p-rotors")
                yield ControllerPanel(id="p-controller")
                yield TrendsPanel(id="p-trends")
            with TabPane("Plots", id="plots"):
                yield PlotsView(id="plots-view")
            with TabPane("Link", id="link"):
                yield LinkView(id="link-view")
            with TabPane("Msgs", id="msgs"):
                yield MessagesView(id="msgs-view")
            with TabPane("Params", id="params"):
                yield ParamsView(id="params-view")
            with TabPane("Fleet", id="fleet"):
                yield FleetView(id="fleet-view")
            with TabPane("Map", id="map"):
                yield MapView(id="map-view")
            with TabPane("Mission", id="mission"):
                yield MissionView(id="mission-view")
        yield Footer()

    def on_mount(self) -> None:
        self._fit_layout(self.app.size.width, self.app.size.height)

    def on_resize(self, event: Any) -> None:
        self._fit_layout(event.size.width, event.size.height)

    #: What gets the focus when a tab is shown, so its keys work without a click.
    FOCUS_ON_TAB = {"plots": "#plots-view", "link": "#link-types", "msgs": "#msgs-view",
                    "params": "#param-table", "fleet": "#fleet-view", "map": "#map-view",
                    "mission": "#mission-table"}  # fmt: skip

    def on_tabbed_content_tab_activated(self, event: TabbedContent.TabActivated) -> None:
        target = self.FOCUS_ON_TAB.get(event.pane.id or "")
        if target is not None:
            self.query_one(target).focus()
        else:
            self.set_focus(None)

    def _fit_layout(self, width: int, height: int) -> None:
        """No media queries in TCSS: pick the dashboard layout from the terminal size."""
        grid = self.query_one("#dash-grid", Grid)
        grid.set_class(width >= WIDE_COLUMNS, "wide")
        grid.set_class(width >= WIDE_COLUMNS and height >= TALL_ROWS, "tall")


class GcsApp(App[None]):
    """Terminal ground station; see docs/gcs.md for the keys."""

    CSS_PATH = "gcs.tcss"
    TITLE = "quadlink gcs"
    BINDINGS = [
        Binding("a", "arm", "Arm"),
        Binding("d", "disarm", "Disarm"),
        Binding("t", "takeoff", "Takeoff"),
        Binding("l", "land", "Land"),
        Binding("h", "hold", "Hold"),
        Binding("m", "mode", "Mode"),
        Binding("r", "rate", "Rate", show=False),
        Binding("v", "next_vehicle", "Vehicle"),
        Binding("R", "record", "Rec", show=False),
        Binding("1", "tab('dash')", "Dash", show=False),
        Binding("2", "tab('plots')", "Plots", show=False),
        Binding("3", "tab('link')", "Link", show=False),
        Binding("4", "tab('msgs')", "Msgs", show=False),
        Binding("5", "tab('params')", "Params", show=False),
        Binding("6", "tab('fleet')", "Fleet", show=False),
        Binding("7", "tab('map')", "Map", show=False),
        Binding("8", "tab('mission')", "Mission", show=False),
        Binding("slash", "filter_params", "Filter params", show=False),
        Binding("q", "quit", "Quit"),
    ]

    def __init__(self, config: GcsConfig, connection: Any) -> None:
        super().__init__()
        self.config = config
        self.fleet = Fleet(config.own_system_id)
        self.lock = threading.RLock()
        """Guards the model: the reader writes under it, the UI reads under it (re-entrant,
        so UI helpers can take it inside the refresh that already holds it)."""
        self.reader = Reader(connection, self.fleet, self.lock, tlog_path=config.tlog_path)
        self.selected_sysid: int | None = config.system_id
        self.link_text = str(getattr(connection, "endpoint", config.url))
        self.shown_samples: deque[tuple[float, int, float]] = deque(maxlen=10_000)
        """(refresh time, ATTITUDE time_boot_ms, its receive time) at each screen refresh:
        what the age of the newest sample on screen is, for the load test and benchmarks."""
        self.refreshes = 0
        self.main = MainScreen()
        self._refresh_timer: Any = None

    # -- layout ------------------------------------------------------------------------------

    def get_default_screen(self) -> Screen:
        return self.main

    def on_mount(self) -> None:
        self.reader.start()
        self._refresh_timer = self.set_interval(1.0 / self.config.refresh_hz, self.refresh_views)

    def on_unmount(self) -> None:
        if self._refresh_timer is not None:
            self._refresh_timer.stop()
        self.reader.stop()

    # -- drawing -----------------------------------------------------------------------------

    def current_vehicle(self) -> VehicleModel | None:
        """The vehicle on screen (the first listed until the user picks one)."""
        with self.lock:
            vehicles = self.fleet.vehicles()
        for vehicle in vehicles:
            if vehicle.system_id == self.selected_sysid:
                return vehicle
        if vehicles and (self.selected_sysid is None or self.config.system_id is None):
            self.selected_sysid = vehicles[0].system_id
            return vehicles[0]
        return None

    def refresh_views(self) -> None:
        try:
            self._refresh_views()
        except NoMatches:
            pass  # the main screen is still being built, or already torn down

    def _refresh_views(self) -> None:
        active = self.main.query_one(TabbedContent).active
        with self.lock:
            # Now: the model is frozen from here to the end of the drawing (the reader
            # waits for the lock), so no sample on screen is newer than ``now_s``.
            now_s = time.monotonic()
            vehicle = self.current_vehicle()
            self._draw_topbar(vehicle, now_s)
            if active == "dash":
                for panel in self.main.query("#dash-grid > *"):
                    panel.show(vehicle, now_s)  # type: ignore[attr-defined]
            elif active == "plots":
                self.main.query_one(PlotsView).show(vehicle, now_s)
            elif active == "link":
                self.main.query_one(LinkView).show(vehicle, now_s, self._link_extra())
            elif active == "params":
                self.main.query_one(ParamsView).show(vehicle, now_s)
            else:
                self._refresh_fleet_views(active, vehicle, now_s)
            # the log appends only new lines: keep it current even when hidden
            self.main.query_one(MessagesView).show(vehicle, now_s)
            if vehicle is not None and vehicle.attitude_stamp_ms >= 0:
                rx_s = vehicle.types["ATTITUDE"].last_s
                self.shown_samples.append((now_s, vehicle.attitude_stamp_ms, rx_s))
        if active == "fleet":
            self.main.query_one(FleetView).draw()  # rows taken above; drawn without the lock
        self.refreshes += 1

    def _refresh_fleet_views(self, active: str, vehicle: VehicleModel | None,
                             now_s: float) -> None:  # fmt: skip
        """The fleet table, the map and the Mission tab (drawn only when shown)."""
        if active == "fleet":
            self.main.query_one(FleetView).show(vehicle, self.fleet.vehicles(), now_s)
        elif active == "map":
            plan = self.main.query_one(MissionView).plan
            self.main.query_one(MapView).show(vehicle, self.fleet.vehicles(), now_s,
                                              planned=plan.items if plan else ())  # fmt: skip
        elif active == "mission":
            self.main.query_one(MissionView).show(vehicle, now_s)

    def _link_extra(self) -> str:
        recording = self.reader.recording
        parts = [f"REC {recording.name}"] if recording else []
        signing = getattr(self.reader.connection, "signing", None)
        if signing is not None:
            c = signing.counters
            parts.append(f"signing key {signing.key.fingerprint}: {c.good} signed ok, "
                         f"{c.rejected} refused ({c.unsigned_rejected} unsigned, "
                         f"{c.bad_signature} bad, {c.replayed} replayed)")  # fmt: skip
        return "  ".join(parts)

    def _signing_badge(self, vehicle: VehicleModel | None) -> tuple[str, str]:
        """What the top bar says about signing, and its style."""
        ours = getattr(self.reader.connection, "signing", None) is not None
        if ours:
            return " 🔒 signed", "green"
        if vehicle is not None and vehicle.signs:
            return " vehicle signs: no key, commands refused (--signing-key)", "bold red"
        return "", ""

    def _draw_topbar(self, vehicle: VehicleModel | None, now_s: float) -> None:
        t = Text()
        t.append(" quadlink gcs ", style="bold reverse")
        t.append(f" {self.link_text} ", style="dim")
        listed = self.fleet.vehicles()
        if not listed:
            t.append(" waiting for heartbeat…", style="italic yellow")
        for v in listed:
            stale = v.heartbeat_age_s(now_s) > 3.0
            style = "bold reverse" if vehicle is v else ""
            style += " red" if stale else ""
            t.append(f" [{v.system_id}] " if vehicle is v else f" {v.system_id} ", style=style)
        if vehicle is not None:
            state = vehicle.link_state(now_s)
            if state == "lost":
                age = vehicle.heartbeat_age_s(now_s)
                t.append(f" LINK LOST {age:.0f} s ", style="bold white on red")
            elif state == "regained":
                t.append(f" link regained ({vehicle.last_outage_s:.0f} s out) ",
                         style="bold black on green")  # fmt: skip
            t.append(f" {vehicle.mode} ", style="bold")
            t.append(
                "ARMED" if vehicle.armed else "disarmed",
                style="bold red" if vehicle.armed else "green",
            )
        badge, badge_style = self._signing_badge(vehicle)
        if badge:
            t.append(badge, style=badge_style)
        if self.reader.recording:
            t.append("  ● REC", style="bold red")
        if self.reader.error:
            t.append(f"  {self.reader.error}", style="bold red")
        self.main.query_one("#topbar", Static).update(t, layout=False)

    # -- commands ----------------------------------------------------------------------------

    def _send(self, make: Any, *args: Any) -> bool:
        vehicle = self.current_vehicle()
        if vehicle is None:
            self.notify("no vehicle to command yet", severity="warning")
            return False
        request: Request = make(vehicle.system_id, *args)
        self.reader.submit(request)
        self.notify(
            f"sent {getattr(request, 'label', 'request')} to {vehicle.system_id}", timeout=2
        )
        return True

    def action_arm(self) -> None:
        self._confirm("Arm vehicle?", commands.arm)

    def action_disarm(self) -> None:
        self._confirm("Disarm vehicle? (refused in the air)", commands.disarm)

    def _confirm(self, question: str, make: Any) -> None:
        vehicle = self.current_vehicle()
        if vehicle is None:
            self.notify("no vehicle to command yet", severity="warning")
            return
        sysid, flavour = vehicle.system_id, vehicle.flavour

        def answered(yes: bool | None) -> None:
            if yes:
                self.reader.submit(make(sysid, flavour))

        self.push_screen(ConfirmScreen(f"{question}  (system {sysid})"), answered)

    def action_takeoff(self) -> None:
        self._confirm("Take off? (arms if disarmed)", commands.takeoff)

    def _flavour(self) -> Flavour:
        vehicle = self.current_vehicle()
        return vehicle.flavour if vehicle is not None else Flavour.PX4

    def action_land(self) -> None:
        self._send(commands.land, self._flavour())

    def action_hold(self) -> None:
        self._send(commands.hold, self._flavour())

    def action_rtl(self) -> None:
        self._send(commands.return_to_launch, self._flavour())

    def action_mode(self) -> None:
        """The vehicle's own modes: its flavour's (PX4's or ArduCopter's) everyday list."""
        flavour = self._flavour()
        names = [m.name for m in commands.pickable_modes(flavour)]

        def picked(name: str | None) -> None:
            mode = flavour.mode(name) if name else None
            if mode is not None:
                self._send(commands.set_mode, mode)

        self.push_screen(PickScreen("Flight mode", names), picked)

    def action_rate(self) -> None:
        def entered(text: str | None) -> None:
            if not text:
                return
            try:
                msg_id, name, rate_hz = commands.parse_rate(text)
            except ValueError as exc:
                self.notify(str(exc), severity="error")
                return
            self._send(commands.set_message_rate, msg_id, name, rate_hz)

        self.push_screen(
            InputScreen("Message rate: MESSAGE HZ (0 stops it)", placeholder="ATTITUDE 50"), entered
        )

    def action_refetch(self) -> None:
        vehicle = self.current_vehicle()
        if vehicle is not None:
            self.reader.submit(ParamFetchRequest(vehicle.system_id))

    def action_next_vehicle(self) -> None:
        with self.lock:
            ids = [v.system_id for v in self.fleet.vehicles()]
        if not ids:
            return
        i = ids.index(self.selected_sysid) if self.selected_sysid in ids else -1
        self.select_vehicle(ids[(i + 1) % len(ids)])

    def select_vehicle(self, system_id: int) -> None:
        self.selected_sysid = system_id
        self.notify(f"vehicle {system_id}", timeout=1.5)

    def on_fleet_view_selected(self, event: FleetView.Selected) -> None:
        self.select_vehicle(event.system_id)

    def on_mission_view_requested(self, event: MissionView.Requested) -> None:
        self.mission_request(event.kind, event.plan)

    def mission_request(self, kind: str, plan: Any = None) -> None:
        """Queue a mission transfer for the shown vehicle (the reader runs it)."""
        vehicle = self.current_vehicle()
        if vehicle is None:
            self.notify("no vehicle to command yet", severity="warning")
            return
        own = (self.config.own_system_id, self.config.own_component_id)
        with self.lock:
            running = vehicle.nav.transfer
        if running is not None and not running.machine.done:
            self.notify(f"{running.label} still running on {vehicle.system_id}",
                        severity="warning")  # fmt: skip
            return
        if kind == missions.UPLOAD:
            if plan is None:
                self.notify("load a mission file first (Mission tab, o)", severity="warning")
                return
            request = missions.upload(vehicle, plan, own)
        elif kind == missions.DOWNLOAD:
            request = missions.download(vehicle, own)
        elif kind == missions.CLEAR:
            request = missions.clear(vehicle, own)
        else:
            request = missions.start(vehicle, own)
        self.reader.submit(request)
        self.notify(f"{request.label} on {vehicle.system_id}", timeout=2)

    def action_mission(self, kind: str) -> None:
        view = self.main.query_one(MissionView)
        self.mission_request(kind, view.plan)

    def action_map_zoom(self, step: int) -> None:
        self.main.query_one(MapView).action_zoom(step)

    def action_map_fit(self) -> None:
        self.action_tab("map")
        self.main.query_one(MapView).action_fit()

    def action_load_mission(self) -> None:
        self.action_tab("mission")
        self.main.query_one(MissionView).action_open()

    def action_record(self) -> None:
        if self.reader.recording:
            self.reader.submit(RecordRequest(None))
            self.notify("recording stopped")
        else:
            path = Path(time.strftime("quadlink-%Y%m%d-%H%M%S.tlog"))
            self.reader.submit(RecordRequest(path))
            self.notify(f"recording to {path}")

    def action_tab(self, tab: str) -> None:
        self.main.query_one(TabbedContent).active = tab

    def action_filter_params(self) -> None:
        self.action_tab("params")
        self.main.query_one("#param-filter").focus()

    def on_params_view_edit_requested(self, event: ParamsView.EditRequested) -> None:
        vehicle = self.current_vehicle()
        if vehicle is None or event.name not in vehicle.params:
            return
        sysid, name = vehicle.system_id, event.name
        current = vehicle.params[name].value

        def entered(text: str | None) -> None:
            if text is None or not text.strip():
                return
            try:
                value = float(text)
            except ValueError:
                self.notify(f"{name}: {text!r} is not a number", severity="error")
                return
            if not math.isfinite(value):
                self.notify(f"{name}: value must be finite", severity="error")
                return
            self.set_param(sysid, name, value)

        self.push_screen(InputScreen(f"{name} on system {sysid}", f"{current:g}"), entered)

    def set_param(self, system_id: int, name: str, value: float) -> None:
        self.reader.submit(ParamSetRequest(system_id, name, value))

    def get_system_commands(self, screen: Screen) -> Iterable[SystemCommand]:
        yield from super().get_system_commands(screen)
        yield SystemCommand("Arm", "arm the vehicle (asks first)", self.action_arm)
        yield SystemCommand("Disarm", "disarm the vehicle (asks first)", self.action_disarm)
        flavour = self._flavour()
        yield SystemCommand("Takeoff", "PX4 AUTO.TAKEOFF to MIS_TAKEOFF_ALT; ArduCopter GUIDED, "
                            f"arm, NAV_TAKEOFF {commands.TAKEOFF_ALTITUDE_M:g} m",
                            self.action_takeoff)  # fmt: skip
        yield SystemCommand("Land", f"{flavour.land_mode.name} here", self.action_land)
        yield SystemCommand("Hold", f"{flavour.hold_mode.name}: hold position", self.action_hold)
        yield SystemCommand("Return to launch", flavour.return_mode.name, self.action_rtl)
        for mode in commands.pickable_modes(flavour):
            yield SystemCommand(
                f"Mode {mode.name}", "DO_SET_MODE", lambda m=mode: self._send(commands.set_mode, m)
            )
        yield SystemCommand("Set message rate", "SET_MESSAGE_INTERVAL", self.action_rate)
        yield SystemCommand("Refresh parameters", "PARAM_REQUEST_LIST again", self.action_refetch)
        yield SystemCommand("Record .tlog (start/stop)", "record the session", self.action_record)
        with self.lock:
            listed = self.fleet.vehicles()
        for v in listed:
            yield SystemCommand(
                f"Vehicle {v.system_id}",
                f"show system {v.system_id}",
                lambda s=v.system_id: self.select_vehicle(s),
            )
        yield SystemCommand("Map: zoom in", "closer (+ on the map)",
                            lambda: self.action_map_zoom(-1))  # fmt: skip
        yield SystemCommand("Map: zoom out", "farther (- on the map)",
                            lambda: self.action_map_zoom(1))  # fmt: skip
        yield SystemCommand("Map: fit all", "every vehicle, home and waypoint (f)",
                            self.action_map_fit)  # fmt: skip
        yield SystemCommand("Mission: load file", ".plan or .waypoints (o on the Mission tab)",
                            self.action_load_mission)  # fmt: skip
        for kind, what in (("upload", "send the loaded file to the vehicle (u)"),
                           ("download", "read the vehicle's mission (g)"),
                           ("clear", "MISSION_CLEAR_ALL (x)"),
                           ("start", "MAV_CMD_MISSION_START (s)")):  # fmt: skip
            yield SystemCommand(f"Mission: {kind}", what, lambda k=kind: self.action_mission(k))
        for tab, title in (
            ("dash", "Dashboard"),
            ("plots", "Plots"),
            ("link", "Link"),
            ("msgs", "Messages"),
            ("params", "Parameters"),
            ("fleet", "Fleet"),
            ("map", "Map"),
            ("mission", "Mission"),
        ):
            yield SystemCommand(f"Show {title}", "switch tab", lambda t=tab: self.action_tab(t))


def make_app(config: GcsConfig, connection: Any = None) -> GcsApp:
    """Build the app; opens ``config.url`` unless a connection is given (raises LinkError)."""
    if connection is None:
        connection = open_connection(
            config.url, source_system=config.own_system_id,
            source_component=config.own_component_id, signing_key=config.signing_key,
        )  # fmt: skip
    return GcsApp(config, connection)
