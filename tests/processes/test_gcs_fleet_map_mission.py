"""The fleet table, the map and the Mission tab under Textual's pilot, over real UDP.

The vehicles are scripted peers on a loopback socket (``tests/gcs_peer.py``): several
system ids on one link, each answering commands, one of them also the mission protocol.
What the GCS sent is read back from the peer's socket: a command's ``target_system``,
the items of an upload compared with the mission file the test wrote itself.
"""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import Iterator
from pathlib import Path

import pytest
from gcs_peer import HOME, FakeVehicle, VehiclesPeer, offset
from gcs_pilot import press, until
from sitl_harness import free_udp_port, start_sitl

from gcs.app import GcsApp, GcsConfig, make_app
from gcs.widgets.fleet import FleetView
from gcs.widgets.map import MapView
from quadlink.mavlink.dialect import mavlink2

M = mavlink2


@pytest.fixture
def fleet_link() -> Iterator[tuple[int, VehiclesPeer]]:
    port = free_udp_port()
    # five vehicles 5 m apart along east (a spawn grid), noses in different directions
    vehicles = [FakeVehicle(s, north_m=0.0, east_m=5.0 * (s - 3), yaw_rad=0.785 * s)
                for s in range(1, 6)]  # fmt: skip
    app_port = port
    with VehiclesPeer(app_port, vehicles) as peer:
        yield port, peer


def _app(port: int) -> GcsApp:
    return make_app(GcsConfig(url=f"udpin:127.0.0.1:{port}"))


def _screen(app: GcsApp) -> str:
    return app.export_screenshot().replace("&#160;", " ")


def test_fleet_table_selects_a_vehicle_and_commands_reach_only_it(
    fleet_link: tuple[int, VehiclesPeer],
) -> None:
    port, peer = fleet_link

    async def body() -> None:
        app = _app(port)
        async with app.run_test(size=(80, 24)) as pilot:
            await press(pilot, "6")
            table = app.main.query_one(FleetView)
            await until(pilot, lambda: table.row_count == 5, 10, "five rows")
            assert [row[1] for row in table.rows] == ["1", "2", "3", "4", "5"]
            await until(pilot, lambda: app.focused is table, 3, "the table focused")
            # Shown: the first vehicle heard (as QGroundControl's first connected vehicle is
            # active until the user picks), whichever of the five that was.
            first = app.selected_sysid
            assert first in (1, 2, 3, 4, 5)
            await until(pilot, lambda: table.row_of(first)[0] == "▶", 3, "the first heard marked")
            await press(pilot, "down", "down", "down", "enter")  # the fourth row
            await until(pilot, lambda: app.selected_sysid == 4, 5, "vehicle 4 selected")
            await until(pilot, lambda: table.row_of(4)[0] == "▶", 3, "row 4 marked")
            assert table.row_of(4)[2] == "POSCTL" and table.row_of(4)[4] == "10.0"
            # what is on screen: the marked row, with its mode and relative altitude
            await until(pilot, lambda: any(line.startswith("▶ 4 ") and "POSCTL" in line
                                           and "10.0" in line
                                           for line in str(table.render()).split("\n")),
                        3, "row 4 drawn")  # fmt: skip
            await press(pilot, "l")  # land: no confirmation
            await until(pilot, lambda: peer.commands(M.MAV_CMD_NAV_LAND), 5, "NAV_LAND sent")
            await press(pilot, "h")  # hold: DO_SET_MODE
            await until(pilot, lambda: peer.commands(M.MAV_CMD_DO_SET_MODE), 5, "mode sent")
            assert {c.target_system for c in peer.commands()} == {4}
            # the ACK was matched to vehicle 4's record, nobody else's
            shown = app.current_vehicle()
            await until(pilot, lambda: [c.result for c in shown.commands][:1] == ["ACCEPTED"],
                        5, "ACK on vehicle 4")  # fmt: skip
            assert all(not app.fleet.by_sysid[s].commands for s in (1, 2, 3, 5))
            screen = _screen(app)
            for label in ("sys", "mode", "armed", "alt m", "batt", "link", "warnings"):
                assert label in screen

    asyncio.run(body())


def test_map_draws_every_vehicle_zooms_and_fits(fleet_link: tuple[int, VehiclesPeer]) -> None:
    port, peer = fleet_link

    async def body() -> None:
        app = _app(port)
        async with app.run_test(size=(80, 24)) as pilot:
            await until(pilot, lambda: len(app.fleet.vehicles()) == 5, 10, "five vehicles")
            app.select_vehicle(3)
            await press(pilot, "7")
            view = app.main.query_one(MapView)
            await until(pilot, lambda: app.focused is view, 3, "the map focused")
            text = lambda: str(view.render())  # noqa: E731
            # vehicle 3 in the middle, the others every 5 m (5 columns at 1 m per column)
            await until(pilot, lambda: all(str(s) in text() for s in range(1, 6)), 5, "all 5")
            rows = text().split("\n")
            centre_row = rows[len(rows[:-1]) // 2]
            columns = [centre_row.find(str(s)) - 1 for s in range(1, 6)]
            steps = [b - a for a, b in zip(columns, columns[1:], strict=False)]
            assert steps == [5, 5, 5, 5], centre_row
            assert "1 col = 1 m" in rows[-1]
            # the map's keys in the footer (drawn a frame or two after the focus moves)
            keys = ("Zoom in", "Zoom out", "Fit")
            await until(pilot, lambda: all(k in _screen(app) for k in keys), 3, "map keys")
            await press(pilot, "minus")
            await until(pilot, lambda: "1 col = 2 m" in text(), 3, "zoomed out")
            await press(pilot, "plus", "plus")
            await until(pilot, lambda: "1 col = 0.5 m" in text(), 3, "zoomed in")
            await press(pilot, "f")  # fit: all five (20 m across) on screen at the closest step
            await until(pilot, lambda: "1 col = 0.5 m" in text() and "5" in text(), 3, "fit")
            # the command palette has the map's commands
            await press(pilot, "ctrl+p", *"Map: zoom out")
            await until(pilot, lambda: "zoom out" in str(app.screen.query("CommandList").first()
                                                         .get_option_at_index(0).prompt),
                        3, "palette offers zoom out")  # fmt: skip
            await press(pilot, "enter")
            await until(pilot, lambda: "1 col = 1 m" in text(), 3, "zoomed out from the palette")

    asyncio.run(body())


def _plan(path: Path) -> list[tuple[int, float, float, float]]:
    """A QGC .plan written by hand (QGC's format): takeoff, two waypoints, land."""
    wp1, wp2 = offset(20.0, 0.0), offset(20.0, 20.0)
    items = [(M.MAV_CMD_NAV_TAKEOFF, HOME[0], HOME[1], 10.0), (M.MAV_CMD_NAV_WAYPOINT, *wp1, 10.0),
             (M.MAV_CMD_NAV_WAYPOINT, *wp2, 15.0), (M.MAV_CMD_NAV_LAND, *wp2, 0.0)]  # fmt: skip
    doc = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
           "geoFence": {"circles": [], "polygons": [], "version": 2},
           "rallyPoints": {"points": [], "version": 2},
           "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2,
                       "plannedHomePosition": list(HOME), "cruiseSpeed": 5, "hoverSpeed": 5,
                       "items": [{"type": "SimpleItem", "autoContinue": True, "doJumpId": i + 1,
                                  "command": cmd, "frame": M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                  "params": [0, 0, 0, None, lat, lon, alt]}
                                 for i, (cmd, lat, lon, alt) in enumerate(items)]}}  # fmt: skip
    path.write_text(json.dumps(doc))
    return items


def test_mission_tab_loads_uploads_starts_follows_downloads_and_clears(
    fleet_link: tuple[int, VehiclesPeer], tmp_path: Path
) -> None:
    port, peer = fleet_link
    plan_path = tmp_path / "square.plan"
    planned = _plan(plan_path)
    (tmp_path / "bad.plan").write_text('{"fileType": "Plan", "version": 1}')

    async def body() -> None:
        app = _app(port)
        async with app.run_test(size=(100, 40)) as pilot:
            await until(pilot, lambda: len(app.fleet.vehicles()) == 5, 10, "five vehicles")
            app.select_vehicle(2)
            table = app.main.query_one("#mission-table")
            await press(pilot, "8")  # the tab's keys work once its table has the focus
            await until(pilot, lambda: app.focused is table, 3, "the mission table focused")
            await press(pilot, "o")
            await until(pilot, lambda: app.focused is app.main.query_one("#mission-file"), 3,
                        "the file field")  # fmt: skip
            # a bad file: one line, nothing loaded
            await press(pilot, *str(tmp_path / "bad.plan"), "enter")
            view = app.main.query_one("#mission-view")
            field = app.main.query_one("#mission-file")
            said = lambda: [n.message for n in app._notifications]  # noqa: E731
            await until(pilot, lambda: any("bad.plan: no 'mission' object" in m
                                           for m in said()), 3, "the error")  # fmt: skip
            assert view.plan is None and app.focused is field  # kept, to be corrected
            field.value = ""
            await press(pilot, *str(plan_path), "enter")
            await until(pilot, lambda: table.row_count == 4, 5, "four items listed")
            assert str(table.get_row_at(0)[1]) == "TAKEOFF" and str(table.get_row_at(3)[6]) == \
                "planned"
            await press(pilot, "u")
            vehicle = peer.vehicles[2]
            await until(pilot, lambda: len(vehicle.mission) == 4 and vehicle.expected_count
                        is None, 10, "the vehicle holds four items")  # fmt: skip
            got = [(m.command, m.x, m.y, m.z) for m in vehicle.mission]
            assert got == [(cmd, round(lat * 1e7), round(lon * 1e7), alt)
                           for cmd, lat, lon, alt in planned]  # fmt: skip
            assert all(not peer.vehicles[s].mission for s in (1, 3, 4, 5))
            summary = lambda: str(app.main.query_one("#mission-summary").render())  # noqa: E731
            await until(pilot, lambda: "mission upload: done" in summary(), 5, "upload done")
            # start; the vehicle flies item 0 and 1: progress, per-item state, the map
            await press(pilot, "s")
            await until(pilot, lambda: peer.commands(M.MAV_CMD_MISSION_START), 5, "START sent")
            assert {c.target_system for c in peer.commands()} == {2}
            await until(pilot, lambda: "active" in summary(), 5, "mission active")
            peer.advance(2)
            peer.advance(2)
            await until(pilot, lambda: "item 2 of 4, active, 2/4 reached (50 %)" in summary(),
                        5, "progress")  # fmt: skip
            states = lambda: [str(table.get_row_at(i)[6]) for i in range(4)]  # noqa: E731
            await until(pilot, lambda: states() == ["reached", "reached", "current", "pending"],
                        3, "per-item state")  # fmt: skip
            await press(pilot, "7")
            view_map = app.main.query_one(MapView)
            await until(pilot, lambda: app.focused is view_map, 3, "the map focused")
            await press(pilot, "f")
            # waypoints 1 (20 m north) and 2, 3 (north-east) carry their numbers on the map
            await until(pilot, lambda: "1 col = 1 m" in str(view_map.render()), 3, "fitted")
            drawn = str(view_map.render())
            rows = drawn.split("\n")
            centre_row, centre_col = len(rows[:-1]) // 2, view_map.content_region.width // 2
            # centred on vehicle 2, 5 m west of home: waypoint 1 (20 m north of home) is
            # 10 rows up and 5 columns right, waypoints 2 and 3 (also 20 m east) 25 right
            row = rows[centre_row - 10]
            assert row[centre_col + 5] == "1" and row[centre_col + 25] in "23", row
            # download back: the same items; then clear
            await press(pilot, "8")
            await until(pilot, lambda: app.focused is table, 3, "the mission table again")
            await press(pilot, "g")
            await until(pilot, lambda: "mission download: done" in summary(), 10, "downloaded")
            assert [(i.command, i.x, i.y, i.z) for i in app.fleet.by_sysid[2].nav.mission] == got
            await press(pilot, "x")
            await until(pilot, lambda: not vehicle.mission, 5, "cleared on the vehicle")
            await until(pilot, lambda: "mission clear: done" in summary(), 5, "clear done")

    asyncio.run(body())


@pytest.fixture
def sitl_port() -> Iterator[int]:
    """A real ``quadlink sitl`` (PX4 flavour, twice real time) sending to a GCS port."""
    port = free_udp_port()
    sitl = start_sitl(["--gcs", f"127.0.0.1:{port}", "--gcs-local-port", "0", "--api", "none",
                       "--bind", "127.0.0.1", "--speedup", "2"])  # fmt: skip
    try:
        yield port
    finally:
        sitl.stop()


def test_mission_tab_flies_a_real_vehicle_through_its_mission(sitl_port: int,
                                                              tmp_path: Path) -> None:  # fmt: skip
    """Upload, download, start and follow to MISSION_STATE_COMPLETE against the SITL's own
    mission server: takeoff to 5 m, a waypoint 5 m north, land (PX4 AUTO.MISSION)."""
    wp = offset(5.0, 0.0)
    path = tmp_path / "hop.plan"
    items = [(M.MAV_CMD_NAV_TAKEOFF, HOME[0], HOME[1], 5.0), (M.MAV_CMD_NAV_WAYPOINT, *wp, 5.0),
             (M.MAV_CMD_NAV_LAND, *wp, 0.0)]  # fmt: skip
    path.write_text(json.dumps({"fileType": "Plan", "version": 1, "mission": {
        "version": 2, "plannedHomePosition": list(HOME), "items": [
            {"type": "SimpleItem", "command": c, "frame": M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
             "params": [0, 0, 0, None, lat, lon, alt], "autoContinue": True}
            for c, lat, lon, alt in items]}}))  # fmt: skip

    async def body() -> None:
        app = _app(sitl_port)
        async with app.run_test(size=(100, 30)) as pilot:
            await until(pilot, lambda: app.current_vehicle() is not None, 10, "the vehicle")
            vehicle = app.current_vehicle()
            table = app.main.query_one("#mission-table")
            await press(pilot, "8")
            await until(pilot, lambda: app.focused is table, 3, "the mission table focused")
            await press(pilot, "o", *str(path), "enter")
            await until(pilot, lambda: table.row_count == 3, 5, "three items listed")
            summary = lambda: str(app.main.query_one("#mission-summary").render())  # noqa: E731
            await press(pilot, "u")
            await until(pilot, lambda: "mission upload: done" in summary(), 10, "uploaded")
            await until(pilot, lambda: vehicle.nav.progress.total == 3, 10, "vehicle: 3 items")
            await press(pilot, "g")
            await until(pilot, lambda: "mission download: done" in summary(), 10, "downloaded")
            got = [(i.command, i.x, i.y, i.z) for i in vehicle.nav.mission]
            assert got == [(c, round(lat * 1e7), round(lon * 1e7), alt)
                           for c, lat, lon, alt in items]  # fmt: skip
            await press(pilot, "s")  # PX4: MISSION_START arms and flies AUTO.MISSION
            await until(pilot, lambda: vehicle.armed and "AUTO.MISSION" in vehicle.mode, 10,
                        "armed in AUTO.MISSION")  # fmt: skip
            await until(pilot, lambda: vehicle.nav.progress.finished, 60, "mission complete")
            assert {0, 1} <= vehicle.nav.progress.reached
            await until(pilot, lambda: "complete" in summary(), 3, "shown complete")
            states = [str(table.get_row_at(i)[6]) for i in range(3)]
            assert states[:2] == ["reached", "reached"], states
            # the vehicle flew to the waypoint: its track went 5 m north of home
            norths = [(lat - HOME[0]) * math.radians(1) * 6378137.0
                      for lat, _ in vehicle.nav.track]  # fmt: skip
            assert max(norths) > 4.0

    asyncio.run(body())
