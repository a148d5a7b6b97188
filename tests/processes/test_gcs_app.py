"""The GCS app driven by Textual's pilot against a real ``quadlink sitl`` on loopback.

The SITL also streams to an independent pymavlink observer (``--out``), so what the app
shows and what it made the vehicle do are checked against the vehicle itself.
"""

from __future__ import annotations

import asyncio
import math
import re
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from gcs_pilot import pick_mode, press, text_of, until
from pymavlink import mavutil
from sitl_harness import SitlProcess, free_udp_port, start_sitl, wait_for

from gcs.app import GcsApp, GcsConfig, make_app
from gcs.widgets.dashboard import PositionPanel, StatusPanel
from gcs.widgets.dialogs import ConfirmScreen
from gcs.widgets.link import LinkView
from gcs.widgets.messages import MessagesView


class Rig:
    def __init__(self, sitl: SitlProcess, gcs_port: int, observer: mavutil.mavfile) -> None:
        self.sitl = sitl
        self.gcs_port = gcs_port
        self.observer = observer

    def app(self, **kwargs: object) -> GcsApp:
        return make_app(GcsConfig(url=f"udpin:127.0.0.1:{self.gcs_port}", **kwargs))  # type: ignore[arg-type]


def _rig(extra: list[str]) -> Iterator[Rig]:
    gcs_port, obs_port = free_udp_port(), free_udp_port()
    observer = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{obs_port}", source_system=254, source_component=190, dialect="common"
    )
    sitl = start_sitl(
        [
            "--gcs",
            f"127.0.0.1:{gcs_port}",
            "--api",
            "none",
            "--gcs-local-port",
            "0",
            "--bind",
            "127.0.0.1",
            "--out",
            f"udpout:127.0.0.1:{obs_port}",
            *extra,
        ]
    )
    try:
        yield Rig(sitl, gcs_port, observer)
    finally:
        sitl.stop()
        observer.close()


@pytest.fixture
def rig() -> Iterator[Rig]:
    yield from _rig([])


@pytest.fixture
def fast_rig() -> Iterator[Rig]:
    # no preflight auto-disarm: on a loaded machine arming and takeoff may be seconds apart
    yield from _rig(["--speedup", "4", "--param", "COM_DISARM_PRFLT=0"])


def fresh(conn: mavutil.mavfile, kind: str) -> object:
    """The next ``kind`` after everything already queued on ``conn`` is thrown away."""
    while conn.recv_match(blocking=False) is not None:
        pass
    return wait_for(conn, kind, 5)


def test_dashboard_shows_mode_and_altitude_then_arm_and_takeoff(fast_rig: Rig) -> None:
    async def body() -> None:
        app = fast_rig.app()
        async with app.run_test(size=(80, 24)) as pilot:
            await until(pilot, lambda: "POSCTL" in text_of(app, StatusPanel), 10, "POSCTL shown")
            assert "DISARMED" in text_of(app, StatusPanel)
            assert re.search(r"Alt\s+0\.\d\d m", text_of(app, PositionPanel))
            await press(pilot, "a")
            await until(pilot, lambda: isinstance(app.screen, ConfirmScreen), 10,
                        "a confirmation first")  # fmt: skip
            assert not app.current_vehicle().commands  # nothing sent yet
            await press(pilot, "y")
            await until(pilot, lambda: app.current_vehicle().armed, 5, "armed in heartbeat")
            arm = [c for c in app.current_vehicle().commands if c.label == "ARM"]
            await until(pilot, lambda: arm[0].result != "pending", 2, "the ARM ack")
            assert [c.result for c in arm] == ["ACCEPTED"]
            await until(pilot, lambda: re.search(r"\bARMED", text_of(app, StatusPanel)), 2, "ARMED")
            await press(pilot, "t", "y")  # takeoff arms a vehicle: it asks first too
            await until(
                pilot,
                lambda: "AUTO.LOITER" in text_of(app, StatusPanel),
                20,
                "takeoff completes into Hold",
            )
            await until(pilot, lambda: app.current_vehicle().alt_m > 2.3, 5, "altitude 2.5 m")
            # the vehicle's own heartbeats on the independent link say armed as well
            fresh(fast_rig.observer, "HEARTBEAT")
            wait_for(fast_rig.observer, "HEARTBEAT", 5, lambda m: m.base_mode & 128)
            shown = float(re.search(r"Alt\s+([-\d.]+) m", text_of(app, PositionPanel))[1])
            truth = fresh(fast_rig.observer, "GLOBAL_POSITION_INT").relative_alt / 1000
            assert abs(shown - truth) < 0.2 and 2.2 < shown < 2.8
            # land with one key; the log tab shows the vehicle's own account of it
            await press(pilot, "l")
            await until(pilot, lambda: not app.current_vehicle().armed, 15, "landed, disarmed")
            await press(pilot, "4")
            log = app.main.query_one(MessagesView)
            await until(pilot, lambda: any("Disarmed by landing" in line.text
                                           for line in log.lines), 10, "log line")  # fmt: skip

    asyncio.run(body())


def test_parameter_edit_reaches_the_vehicle(rig: Rig) -> None:
    async def body() -> None:
        app = rig.app()
        async with app.run_test(size=(80, 24)) as pilot:
            vehicle = lambda: app.current_vehicle()  # noqa: E731
            await until(
                pilot,
                lambda: (
                    vehicle()
                    and vehicle().param_count
                    and len(vehicle().params) == vehicle().param_count
                ),
                10,
                "all params",
            )
            # As a user would: tab 5, and once it shows, / to filter ("/" pressed while the
            # tab is still being laid out focuses a hidden input: under load that lost the key).
            await press(pilot, "5")
            await until(pilot, lambda: app.main.query_one("#param-filter").region.area > 0, 10,
                        "the params tab shown")  # fmt: skip
            await press(pilot, "slash")
            # A user types once the cursor is in the filter; keys typed before it has the
            # focus are the app's bindings ("t" is takeoff), so wait for it.
            await until(pilot, lambda: app.main.query_one("#param-filter").has_focus, 10,
                        "the filter focused")  # fmt: skip
            await press(pilot, *"takeoff", "enter")  # filter, then Enter moves to the table
            await until(pilot, lambda: app.focused is app.query_one("#param-table"), 10,
                        "the table focused")  # fmt: skip
            await until(pilot, lambda: app.query_one("#param-table").row_count == 1, 2, "filter")
            await press(pilot, "enter")  # edit the highlighted row
            await until(pilot, lambda: app.screen.query("#answer"), 10, "edit dialog")
            answer = app.screen.query_one("#answer")
            answer.value = ""
            await press(pilot, *"4.25", "enter")
            await until(
                pilot,
                lambda: vehicle().params["MIS_TAKEOFF_ALT"].note == "confirmed",
                5,
                "PARAM_VALUE confirmation",
            )
            assert vehicle().params["MIS_TAKEOFF_ALT"].value == pytest.approx(4.25)
            await until(
                pilot,
                lambda: (
                    "confirmed" in str(app.query_one("#param-table").get_row("MIS_TAKEOFF_ALT"))
                ),
                2,
                "row shows it",
            )
        # read back on an independent link
        obs = rig.observer
        wait_for(obs, "HEARTBEAT", 5)
        obs.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
        reply = wait_for(obs, "PARAM_VALUE", 5, lambda m: m.param_id == "MIS_TAKEOFF_ALT")
        assert reply.param_value == pytest.approx(4.25)

    asyncio.run(body())


def test_link_panel_counts_messages_and_rates(rig: Rig) -> None:
    async def body() -> None:
        app = rig.app()
        async with app.run_test(size=(80, 24)) as pilot:
            await press(pilot, "3")
            vehicle = lambda: app.current_vehicle()  # noqa: E731
            # rates are refreshed once a second; wait for two refreshes of real counting
            await until(
                pilot,
                lambda: (
                    vehicle()
                    and vehicle().types.get("ATTITUDE")
                    and vehicle().types["ATTITUDE"].count > 45
                ),
                10,
                "45 ATTITUDE",
            )
            table = app.query_one("#link-types")
            await until(pilot, lambda: "ATTITUDE" in table.rows, 2, "ATTITUDE row")
            await until(pilot, lambda: int(table.get_row("ATTITUDE")[1]) > 45, 2, "drawn")
            await until(pilot, lambda: "ATTITUDE_QUATERNION" in table.rows, 2, "ATTQ row")
            row = table.get_row("ATTITUDE")
            assert int(row[1]) <= vehicle().types["ATTITUDE"].count
            # On the GCS link the SITL streams PX4's MAVLINK_MODE_NORMAL rates of its time
            # (PX4-Autopilot mavlink_main.cpp streams_mode_normal: ATTITUDE 15 Hz,
            # ATTITUDE_QUATERNION 10 Hz; docs/sitl.md). The rates are counts over the same
            # wall-clock second, so a stall of either process scales both alike: judge
            # their ratio (the rate arithmetic itself is tested on injected time in
            # tests/unit/test_gcs_model.py).
            attitude_hz = float(row[2])
            quaternion_hz = float(table.get_row("ATTITUDE_QUATERNION")[2])
            assert attitude_hz > 0 and quaternion_hz > 0, (row, quaternion_hz)
            assert attitude_hz / quaternion_hz == pytest.approx(15 / 10, rel=0.2), (
                attitude_hz, quaternion_hz)
            heartbeats = vehicle().types["HEARTBEAT"].count
            assert 1 <= heartbeats <= 6
            summary = str(app.query_one("#link-summary").render())
            assert "lost 0 (0.0 %)" in summary, summary
            # the inspector shows the highlighted type's last message, field by field
            table.move_cursor(row=list(table.rows).index("ATTITUDE"))
            await until(
                pilot,
                lambda: "rollspeed" in str(app.query_one("#inspector").render()),
                2,
                "inspector fields",
            )
            assert isinstance(app.query_one(LinkView), LinkView)

    asyncio.run(body())


#: What the main screen must show, at any size (text in the SVG screenshot).
SCREEN_LABELS = (
    "quadlink gcs",
    "Status",
    "Attitude",
    "Position",
    "Setpoint vs measured",
    "Rotors",
    "POSCTL",
    "DISARMED",
    "ON_GROUND",
    "Arm",
    "Takeoff",
    "roll",
)


def test_main_screen_snapshot_at_80x24_and_200x50(rig: Rig, tmp_path: Path) -> None:
    async def body(size: tuple[int, int]) -> None:
        app = rig.app()
        async with app.run_test(size=size) as pilot:
            await until(pilot, lambda: "POSCTL" in text_of(app, StatusPanel), 10, "POSCTL")
            await until(
                pilot, lambda: "M4" in str(app.query_one("#p-rotors").render()), 15, "rotors"
            )
            wide = size[0] >= 150

            def laid_out() -> bool:
                """Every shown panel fits on screen, in the layout for this size."""
                grid = app.query_one("#dash-grid")
                panels = [w for w in app.query("#dash-grid > *") if w.display]
                return (
                    grid.has_class("wide") is wide
                    and app.query_one("#p-trends").display is (size == (200, 50))
                    and all(
                        p.region.width >= 30
                        and p.region.height >= 6
                        and p.region.bottom <= size[1] - 1
                        for p in panels
                    )
                    and len(panels) == (7 if size == (200, 50) else 6)
                )

            await until(pilot, laid_out, 3, f"dashboard layout at {size}")

            def missing() -> list[str]:
                svg = app.export_screenshot().replace("&#160;", " ")
                return [label for label in SCREEN_LABELS if label not in svg]

            # the footer and borders are drawn a frame or two after the panels' text
            await until(pilot, lambda: not missing(), 3, f"labels at {size}: {missing()}")
            path = app.save_screenshot(path=str(tmp_path), filename=f"main{size[0]}.svg")
            assert Path(path).stat().st_size > 10_000

    for size in ((80, 24), (200, 50)):
        asyncio.run(body(size))


def test_tlog_recording_reads_back_with_mavutil(rig: Rig, tmp_path: Path) -> None:
    path = tmp_path / "session.tlog"

    async def body() -> None:
        app = rig.app(tlog_path=path)
        async with app.run_test(size=(80, 24)) as pilot:
            await until(
                pilot,
                lambda: (
                    app.current_vehicle() is not None
                    and app.current_vehicle().types["HEARTBEAT"].count >= 2
                ),
                5,
                "2 heartbeats",
            )

    t0 = time.time()
    asyncio.run(body())
    log = mavutil.mavlink_connection(str(path), dialect="common")
    seen: dict[tuple[int, str], int] = {}
    stamps = []
    while (msg := log.recv_match()) is not None:
        key = (msg.get_srcSystem(), msg.get_type())
        seen[key] = seen.get(key, 0) + 1
        stamps.append(msg._timestamp)
    # Two 1 Hz heartbeats span a second of ATTITUDE at PX4 NORMAL's 15 Hz (the GCS link).
    assert seen[(1, "HEARTBEAT")] >= 2 and seen[(1, "ATTITUDE")] > 10
    assert seen[(255, "HEARTBEAT")] >= 1  # our own heartbeat is recorded too
    assert seen[(255, "PARAM_REQUEST_LIST")] == 1
    assert stamps == sorted(stamps) and t0 - 1 < stamps[0] and stamps[-1] < time.time() + 1
    assert not any(math.isnan(s) for s in stamps)


@pytest.fixture
def two_vehicles() -> Iterator[int]:
    """Two SITL vehicles (system ids 1 and 2) streaming to one GCS port, as to one QGC."""
    port = free_udp_port()
    common = ["--gcs", f"127.0.0.1:{port}", "--api", "none", "--gcs-local-port", "0",
              "--bind", "127.0.0.1"]  # fmt: skip
    first = start_sitl([*common, "--sysid", "1"])
    try:
        second = start_sitl([*common, "--sysid", "2"])
        try:
            yield port
        finally:
            second.stop()
    finally:
        first.stop()


def test_two_vehicles_switch_and_commands_reach_only_the_shown_one(two_vehicles: int) -> None:
    async def body() -> None:
        app = make_app(GcsConfig(url=f"udpin:127.0.0.1:{two_vehicles}"))
        async with app.run_test(size=(80, 24)) as pilot:
            await until(pilot, lambda: len(app.fleet.vehicles()) == 2, 10, "both vehicles")
            # Shown: the first heard (either, as their heartbeats race), until the user picks;
            # ``two`` is the other one, which ``v`` switches to.
            one = app.current_vehicle()
            (two,) = [v for v in app.fleet.vehicles() if v is not one]
            await press(pilot, "v")
            await until(pilot, lambda: app.current_vehicle() is two, 10, "the other shown")
            await until(
                pilot,
                lambda: f"[{two.system_id}]" in str(app.main.query_one("#topbar").render()),
                2,
                "the other highlighted",
            )
            # message rate from its dialog: ATTITUDE 50 Hz on the shown vehicle only
            await press(pilot, "r", *"ATTITUDE 50", "enter")
            await until(
                pilot,
                lambda: [c.result for c in two.commands] == ["ACCEPTED"],
                3,
                "RATE ack from the shown vehicle",
            )
            assert two.commands[0].label == "RATE ATTITUDE 50 Hz" and not one.commands
            # a mode through the command palette
            await press(pilot, "ctrl+p", *"Mode ALTCTL")
            await until(
                pilot,
                lambda: (
                    "ALTCTL"
                    in str(app.screen.query("CommandList").first().get_option_at_index(0).prompt)
                ),
                3,
                "palette offers the mode",
            )
            await press(pilot, "enter")
            await until(pilot, lambda: two.mode == "ALTCTL", 3, "the shown vehicle in ALTCTL")
            assert one.mode == "POSCTL"
            # rates are measured over whole seconds: wait for two refreshes after the change
            ticks = two.types["ATTITUDE"].count
            await until(pilot, lambda: two.types["ATTITUDE"].count >= ticks + 50, 5, "50 more")
            await until(pilot, lambda: 40 <= two.types["ATTITUDE"].rate_hz <= 60, 3, "~50 Hz")
            # the other keeps PX4 NORMAL's 15 Hz on the GCS link
            assert 10 <= one.types["ATTITUDE"].rate_hz <= 20

    asyncio.run(body())


SIGNING_PASSPHRASE = "gcs signing test"


@pytest.fixture
def signed_rig() -> Iterator[Rig]:
    yield from _rig(["--speedup", "4", "--param", "COM_DISARM_PRFLT=0",
                     "--signing-key", SIGNING_PASSPHRASE])  # fmt: skip


def test_signing_gcs_commands_a_signed_vehicle_and_an_unkeyed_one_is_told_why_not(
    signed_rig: Rig,
) -> None:
    from textual.widgets import Static

    from quadlink.mavlink.signing import SigningKey

    def topbar(app: GcsApp) -> str:
        return str(app.main.query_one("#topbar", Static).render())

    async def body() -> None:
        unkeyed = signed_rig.app()
        async with unkeyed.run_test(size=(120, 30)) as pilot:
            await until(pilot, lambda: "vehicle signs: no key" in topbar(unkeyed), 10,
                        "the unkeyed GCS warns")  # fmt: skip
            await press(pilot, "a", "y")
            vehicle = unkeyed.current_vehicle()
            await until(pilot, lambda: any(c.label == "ARM" for c in vehicle.commands), 5,
                        "ARM sent")  # fmt: skip
            arm = [c for c in vehicle.commands if c.label == "ARM"]
            await until(pilot, lambda: arm[0].result == "no answer", 15, "ARM unanswered")
            assert not unkeyed.current_vehicle().armed
        keyed = signed_rig.app(signing_key=SigningKey.from_passphrase(SIGNING_PASSPHRASE))
        async with keyed.run_test(size=(120, 30)) as pilot:
            await until(pilot, lambda: "signed" in topbar(keyed), 10, "the signed badge")
            # The badge is the link's; arming needs the vehicle heard (signed heartbeats).
            await until(pilot, lambda: "POSCTL" in text_of(keyed, StatusPanel), 10,
                        "the vehicle on a signed link")  # fmt: skip
            await press(pilot, "a", "y")
            await until(pilot, lambda: keyed.current_vehicle().armed, 10, "armed")
            await press(pilot, "3")
            summary = keyed.main.query_one("#link-summary", Static)
            await until(pilot, lambda: "signed ok, 0 refused" in str(summary.render()), 5,
                        "signing stats")  # fmt: skip

    asyncio.run(body())


def test_keys_disarm_mode_hold_tabs_and_quit(fast_rig: Rig) -> None:
    """The footer's keys a pilot uses besides arm/takeoff/land: d (asks; n keeps it armed),
    m (the mode picker), h (Hold), 1-4 (tabs), q (quit). Each is checked against the
    vehicle's own heartbeats on the independent observer link."""
    from textual.widgets import TabbedContent


    def vehicle_armed() -> bool:
        return bool(fresh(fast_rig.observer, "HEARTBEAT").base_mode & 128)  # type: ignore[attr-defined]

    async def body() -> None:
        app = fast_rig.app()
        async with app.run_test(size=(80, 24)) as pilot:
            await until(pilot, lambda: "POSCTL" in text_of(app, StatusPanel), 10, "POSCTL")
            tabs = app.main.query_one(TabbedContent)
            # (5, Params, is tested with its filter above: its table takes the digit keys)
            for key, tab in (("2", "plots"), ("3", "link"), ("4", "msgs"), ("1", "dash")):
                await press(pilot, key)
                await until(pilot, lambda t=tab: tabs.active == t, 5, f"tab {tab}")
                # the switch posts messages of its own (tabs, content switcher): let them
                # land before the next key, as a person's next key stroke would
                await pilot.pause()  # type: ignore[attr-defined]
            await press(pilot, "a", "y")
            await until(pilot, lambda: app.current_vehicle().armed, 5, "armed")
            await press(pilot, "d")
            await until(pilot, lambda: isinstance(app.screen, ConfirmScreen), 5, "asks first")
            await press(pilot, "n")
            await until(pilot, lambda: not isinstance(app.screen, ConfirmScreen), 5, "closed")
            assert vehicle_armed(), "n keeps it armed"
            await press(pilot, "d", "y")
            await until(pilot, lambda: not app.current_vehicle().armed, 5, "disarmed")
            assert not vehicle_armed()
            await pick_mode(pilot, app, "ALTCTL")
            await until(pilot, lambda: app.current_vehicle().mode == "ALTCTL", 5, "ALTCTL")
            await press(pilot, "h")
            await until(pilot, lambda: app.current_vehicle().mode == "AUTO.LOITER", 5, "Hold")
            wait_for(fast_rig.observer, "HEARTBEAT", 5,
                     lambda m: m.custom_mode == 0x03040000)  # AUTO.LOITER  # fmt: skip
            await press(pilot, "q")
            await until(pilot, lambda: not app.is_running, 5, "quit")

    asyncio.run(body())


@pytest.fixture
def lockstep_rig() -> Iterator[Rig]:
    yield from _rig(["--lockstep"])


def test_link_tab_shows_a_lockstep_vehicle(lockstep_rig: Rig) -> None:
    """QL_LOCKSTEP_US (4000 µs: the SITL's default 4 ms period) from the parameter list
    the GCS fetches is shown as 'lockstep 4 ms' on the Link tab."""

    async def body() -> None:
        app = lockstep_rig.app()
        async with app.run_test(size=(100, 24)) as pilot:
            await press(pilot, "3")
            summary = lambda: str(app.query_one("#link-summary").render())  # noqa: E731
            await until(pilot, lambda: "lockstep 4 ms" in summary(), 15, "lockstep shown")

    asyncio.run(body())
