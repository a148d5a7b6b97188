"""A fleet of 20 vehicles in one ``quadlink sitl --count 20`` process, over real sockets.

The test is the GCS: it holds the GCS port every vehicle sends to and the ten API
ports PX4's numbering gives (14540 + i up to i = 9; here a block of free ports), so no
datagram leaves for a port someone else owns. Like a GCS of many vehicles, it learns
each system id's address from its datagrams and sends what it sends to every vehicle
(as a GCS or a bridge without routing does): only the targeted vehicle must act.
Expected values come from the request itself and from MAVLink's rules, never from the
vehicle's code.
"""

from __future__ import annotations

import math
import socket
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterator

import pytest
from sitl_harness import REPO, SitlProcess, start_sitl

from quadlink.io.process import die_with_parent
from quadlink.mavlink.codec import mavlink2 as M

#: Long flights on the wall clock: one xdist worker runs every such file in turn, so they
#: never starve each other (scripts/test.sh: --dist loadgroup; docs/testing.md).
pytestmark = [pytest.mark.timeout(240), pytest.mark.xdist_group("wall-clock")]

COUNT = 20
API_BLOCK = 10  # PX4: instances 0..9 send to 14540 + i, the rest to 14540 + 9
EARTH_RADIUS_M = 6378137.0  # WGS-84 equatorial radius (as a flat-earth GCS map uses it)
SPACING_M = 7.0
#: Lighter streams (about 160 messages a simulated second instead of 372), so that the
#: fleet and this test's parser keep up beside a busy core; the default rates at scale
#: are the bench's business (quadlink/apps/fleet_bench.py).
LIGHT_TELEMETRY = ("--param", "QL_SR_ATT=20", "--param", "QL_SR_ATTQ=0", "--param",
                   "QL_SR_IMU=0", "--param", "QL_SR_GPOS=20")  # fmt: skip


def bind_block(n: int) -> list[socket.socket]:
    """``n`` UDP sockets on consecutive loopback ports."""
    for _ in range(200):
        first = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        first.bind(("127.0.0.1", 0))
        socks = [first]
        try:
            for k in range(1, n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", first.getsockname()[1] + k))
            return socks
        except OSError:
            for s in socks:
                s.close()
    raise RuntimeError("no block of free ports")


class FleetGcs:
    """A GCS socket that keeps every vehicle's messages and address, by system id."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.parser = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser.robust_parsing = True
        self.sender = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.addresses: dict[int, tuple[str, int]] = {}
        self.latest: dict[tuple[int, str], object] = {}
        self.sim_ms: dict[int, int] = defaultdict(int)
        self.log: dict[str, list[tuple[int, object]]] = defaultdict(list)
        """Every message by type, in arrival order (scanned from a mark, never whole)."""

    def pump(self, timeout_s: float = 0.2) -> None:
        self.sock.settimeout(timeout_s)
        try:
            data, addr = self.sock.recvfrom(65536)
        except TimeoutError:
            return
        self._take(data, addr)

    def drain(self) -> None:
        """Take in every datagram already queued: all the vehicles sent before this call
        (loopback queues a datagram at its send), however far behind the parsing ran."""
        self.sock.setblocking(False)
        try:
            while True:
                try:
                    data, addr = self.sock.recvfrom(65536)
                except BlockingIOError:
                    return
                self._take(data, addr)
        finally:
            self.sock.setblocking(True)

    def _take(self, data: bytes, addr: tuple[str, int]) -> None:
        for msg in self.parser.parse_buffer(data) or []:
            if msg.get_type() == "BAD_DATA":
                continue
            sysid = msg.get_srcSystem()
            self.addresses[sysid] = addr
            self.latest[(sysid, msg.get_type())] = msg
            self.log[msg.get_type()].append((sysid, msg))
            stamp = getattr(msg, "time_boot_ms", None)
            if stamp is not None:
                self.sim_ms[sysid] = max(self.sim_ms[sysid], stamp)

    def until(self, cond: Callable[[], object], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {what}")
            self.pump()

    def broadcast(self, msg: object) -> None:
        """Send to every vehicle heard (each must ignore what is not for it)."""
        data = msg.pack(self.sender)  # type: ignore[attr-defined]
        self.sender.seq = (self.sender.seq + 1) % 256
        for addr in self.addresses.values():
            self.sock.sendto(data, addr)

    def after(self, sim_s: float) -> None:
        """Wait until every vehicle's telemetry stamps passed simulated ``sim_s``."""
        self.until(lambda: len(self.sim_ms) == COUNT
                   and min(self.sim_ms.values()) > sim_s * 1000.0, 60,
                   f"every vehicle past t = {sim_s:.1f} s")  # fmt: skip

    def mark(self, kind: str) -> int:
        return len(self.log[kind])

    def messages(self, kind: str, since: int = 0) -> list[tuple[int, object]]:
        return self.log[kind][since:]

    def armed(self, sysid: int) -> bool:
        hb = self.latest[(sysid, "HEARTBEAT")]
        return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)  # type: ignore[attr-defined]

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def fleet() -> Iterator[tuple[SitlProcess, FleetGcs, list[socket.socket]]]:
    gcs = FleetGcs()
    api = bind_block(API_BLOCK)
    sitl = start_sitl(["--count", str(COUNT), "--spacing", str(SPACING_M),
                       "--gcs", f"127.0.0.1:{gcs.port}", "--gcs-local-port", "0",
                       "--api", f"127.0.0.1:{api[0].getsockname()[1]}",
                       "--api-local-port", "0", "--param", "COM_DISARM_PRFLT=0",
                       *LIGHT_TELEMETRY],
                      timeout_s=180)  # fmt: skip
    try:
        gcs.until(lambda: len(gcs.addresses) == COUNT, 60, "all 20 vehicles heard")
        yield sitl, gcs, api
    finally:
        sitl.kill()
        gcs.close()
        for s in api:
            s.close()


def ready_line_lists_px4_ports_and_the_homes_lie_on_the_grid(fleet) -> None:  # noqa: ANN001
    sitl, gcs, api = fleet
    api_base = api[0].getsockname()[1]
    for i in range(COUNT):
        sysid = i + 1
        assert f"gcs.{sysid}=" in sitl.ready_line
        remote = api_base + min(i, 9)  # PX4 px4-rc.mavlink: 14540 + i, 14549 from i = 10
        assert f"api.{sysid}={sitl.ports[f'api.{sysid}']}->127.0.0.1:{remote}" in sitl.ready_line
    gcs.until(lambda: all((s, "HOME_POSITION") in gcs.latest for s in range(1, COUNT + 1)),
              30, "every home")  # fmt: skip
    home = {s: gcs.latest[(s, "HOME_POSITION")] for s in range(1, COUNT + 1)}
    lat0 = math.radians(home[1].latitude / 1e7)  # type: ignore[attr-defined]
    columns = math.isqrt(COUNT - 1) + 1  # the smallest square grid: 5 x 5 for 20
    for i in range(COUNT):
        h = home[i + 1]
        north = math.radians((h.latitude - home[1].latitude) / 1e7) * EARTH_RADIUS_M  # type: ignore[attr-defined]
        east = (math.radians((h.longitude - home[1].longitude) / 1e7)  # type: ignore[attr-defined]
                * EARTH_RADIUS_M * math.cos(lat0))  # fmt: skip
        row, column = divmod(i, columns)
        assert north == pytest.approx(row * SPACING_M, abs=0.02)
        assert east == pytest.approx(column * SPACING_M, abs=0.02)


def a_command_to_vehicle_7_acts_on_vehicle_7_only(fleet) -> None:  # noqa: ANN001
    _, gcs, _ = fleet
    gcs.until(lambda: all((s, "HEARTBEAT") in gcs.latest for s in range(1, COUNT + 1)),
              30, "every heartbeat")  # fmt: skip
    assert not any(gcs.armed(s) for s in range(1, COUNT + 1))
    mark = gcs.mark("COMMAND_ACK")
    gcs.broadcast(M.MAVLink_command_long_message(7, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                 1, 0, 0, 0, 0, 0, 0))  # fmt: skip
    gcs.until(lambda: any(m.command == M.MAV_CMD_COMPONENT_ARM_DISARM  # type: ignore[attr-defined]
                          for _, m in gcs.messages("COMMAND_ACK", mark)), 30, "the ACK")
    acked_at_s = gcs.sim_ms[7] / 1000.0
    gcs.after(acked_at_s + 1.5)  # every vehicle sent a heartbeat since (1 Hz)
    acks = [(s, m.result) for s, m in gcs.messages("COMMAND_ACK", mark)]  # type: ignore[attr-defined]
    assert acks == [(7, M.MAV_RESULT_ACCEPTED)]
    assert gcs.armed(7)
    assert [s for s in range(1, COUNT + 1) if gcs.armed(s)] == [7]
    gcs.broadcast(M.MAVLink_command_long_message(7, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
    gcs.until(lambda: not gcs.armed(7), 30, "vehicle 7 disarmed")


def _read_param(gcs: FleetGcs, sysid: int, name: bytes) -> float:
    mark = gcs.mark("PARAM_VALUE")
    gcs.broadcast(M.MAVLink_param_request_read_message(sysid, 1, name, -1))
    gcs.until(lambda: any(s == sysid for s, _ in gcs.messages("PARAM_VALUE", mark)), 20,
              f"PARAM_VALUE from {sysid}")  # fmt: skip
    values = [m for s, m in gcs.messages("PARAM_VALUE", mark)]
    assert all(m.get_srcSystem() == sysid for m in values)  # type: ignore[attr-defined]
    return float(values[0].param_value)  # type: ignore[attr-defined]


def parameters_are_per_vehicle(fleet) -> None:  # noqa: ANN001
    _, gcs, _ = fleet
    name = b"MPC_XY_P"
    before = {s: _read_param(gcs, s, name) for s in (4, 5, 6)}
    assert before[4] == before[5] == before[6]
    new = before[5] + 0.25
    mark = gcs.mark("PARAM_VALUE")
    gcs.broadcast(M.MAVLink_param_set_message(5, 1, name, new, M.MAV_PARAM_TYPE_REAL32))
    gcs.until(lambda: any(s == 5 for s, _ in gcs.messages("PARAM_VALUE", mark)), 20, "echo")
    assert {s for s, _ in gcs.messages("PARAM_VALUE", mark)} == {5}
    assert _read_param(gcs, 5, name) == pytest.approx(new, rel=1e-6)
    assert _read_param(gcs, 4, name) == before[4]
    assert _read_param(gcs, 6, name) == before[6]


def an_offboard_flight_of_vehicle_3_while_the_rest_hold(fleet) -> None:  # noqa: ANN001
    _, gcs, api = fleet
    port = api[2].getsockname()[1]  # vehicle 3 (instance 2) sends its API link here
    api[2].close()
    proc = subprocess.Popen(
        [sys.executable, "-m", "quadlink.cli", "offboard", "--url", f"udpin:127.0.0.1:{port}",
         "--sysid", "3", "--scenario", "hover", "--altitude", "2", "--duration", "4",
         "--timeout", "30"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=die_with_parent)  # fmt: skip
    try:
        highest: dict[int, float] = defaultdict(float)
        cursor = gcs.mark("GLOBAL_POSITION_INT")

        def track() -> bool:
            nonlocal cursor
            done = proc.poll() is not None
            if done:  # the flight's telemetry may still be queued behind a busy parser
                gcs.drain()
            for s, m in gcs.messages("GLOBAL_POSITION_INT", cursor):
                highest[s] = max(highest[s], m.relative_alt / 1000.0)  # type: ignore[attr-defined]
            cursor = gcs.mark("GLOBAL_POSITION_INT")
            return done

        gcs.until(track, 120, "the offboard program's end")
        out, err = proc.communicate()
        assert proc.returncode == 0, err
        assert highest[3] > 1.5, "vehicle 3 climbed towards the 2 m hover"
        others = [s for s in range(1, COUNT + 1) if s != 3]
        assert all(highest[s] < 0.05 for s in others), {s: highest[s] for s in others}
        assert not any(gcs.armed(s) for s in others)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def mavsdk_on_vehicle_2s_api_port_sees_only_vehicle_2(fleet) -> None:  # noqa: ANN001
    from interop_peers import require

    require("mavsdk.asyncio", "pip install 'mavsdk>=4.1' (the test extra has it)")
    import asyncio

    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    _, gcs, api = fleet
    port = api[1].getsockname()[1]  # vehicle 2 (instance 1)
    api[1].close()

    async def look() -> tuple[list[int], float]:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as mavsdk:
            await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = await mavsdk.first_autopilot(timeout_s=30.0)
            assert system is not None
            telemetry = TelemetryAsync(system)
            deadline = time.monotonic() + 30.0
            position = await telemetry.home()
            while not math.isfinite(position.longitude_deg):  # until HOME_POSITION came
                assert time.monotonic() < deadline, "MAVSDK never saw a home"
                gcs.pump(0.05)
                position = await telemetry.home()
            # Two more seconds of vehicle time: another vehicle would have shown by now.
            start = gcs.sim_ms[2]
            while gcs.sim_ms[2] < start + 2000:
                gcs.pump(0.05)
                await asyncio.sleep(0)
            ids = []
            for seen in await mavsdk.get_systems():
                sysid = seen.get_system_id()
                ids.append(await sysid if asyncio.iscoroutine(sysid) else sysid)
            return ids, position.longitude_deg

    ids, home_lon = asyncio.run(look())
    gcs.until(lambda: {(1, "HOME_POSITION"), (2, "HOME_POSITION")} <= gcs.latest.keys(), 30,
              "the homes of vehicles 1 and 2")  # fmt: skip
    assert ids == [2]
    # Vehicle 2's own home (one grid step east of vehicle 1's), not another vehicle's.
    own = gcs.latest[(2, "HOME_POSITION")].longitude / 1e7  # type: ignore[attr-defined]
    first = gcs.latest[(1, "HOME_POSITION")].longitude / 1e7  # type: ignore[attr-defined]
    assert home_lon == pytest.approx(own, abs=1e-7)
    assert abs(home_lon - first) > 1e-5


def two_offboard_programs_fly_two_vehicles_at_once(fleet) -> None:  # noqa: ANN001
    """Vehicle 5 over its API remote (instance 4: its own port of the block), vehicle 12
    over its own local port (instance 11 shares the 14549-like port with the rest, so
    the program talks first: ``udpout``)."""
    sitl, gcs, api = fleet
    port5 = api[4].getsockname()[1]
    api[4].close()
    urls = {5: f"udpin:127.0.0.1:{port5}", 12: f"udpout:127.0.0.1:{sitl.ports['api.12']}"}
    procs = {sysid: subprocess.Popen(
        [sys.executable, "-m", "quadlink.cli", "offboard", "--url", url, "--sysid", str(sysid),
         "--scenario", "hover", "--altitude", "2", "--duration", "4", "--timeout", "30"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=die_with_parent) for sysid, url in urls.items()}  # fmt: skip
    try:
        highest: dict[int, float] = defaultdict(float)
        cursor = gcs.mark("GLOBAL_POSITION_INT")

        def track() -> bool:
            nonlocal cursor
            done = all(p.poll() is not None for p in procs.values())
            if done:  # the flights' telemetry may still be queued behind a busy parser
                gcs.drain()
            for s, m in gcs.messages("GLOBAL_POSITION_INT", cursor):
                highest[s] = max(highest[s], m.relative_alt / 1000.0)  # type: ignore[attr-defined]
            cursor = gcs.mark("GLOBAL_POSITION_INT")
            return done

        gcs.until(track, 150, "both offboard programs' end")
        for sysid, proc in procs.items():
            _, err = proc.communicate()
            assert proc.returncode == 0, (sysid, err)
            assert highest[sysid] > 1.5, (sysid, highest[sysid])
        assert all(highest[s] < 0.05 for s in range(1, COUNT + 1) if s not in (3, 5, 12))
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.communicate()


def test_a_fleet_of_20_vehicles_in_one_process(fleet) -> None:  # noqa: ANN001
    """One test over one fleet, the phases in order (each below says what it checks):
    one function, so a parallel run (``pytest -n``) never starts a second fleet of 20
    beside this one on a 2-core machine. Vehicle 3 stays in Hold after its flight."""
    ready_line_lists_px4_ports_and_the_homes_lie_on_the_grid(fleet)
    a_command_to_vehicle_7_acts_on_vehicle_7_only(fleet)
    parameters_are_per_vehicle(fleet)
    an_offboard_flight_of_vehicle_3_while_the_rest_hold(fleet)
    mavsdk_on_vehicle_2s_api_port_sees_only_vehicle_2(fleet)
    two_offboard_programs_fly_two_vehicles_at_once(fleet)
