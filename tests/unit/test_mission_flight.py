"""AUTO.MISSION flown by the in-process vehicle (HOSMC inner loop, the outer loops of every
mode) on simulated time, through real codecs: the upload by the client machine, then
MAV_CMD_MISSION_START, progress, pauses, a new mission in flight and the end (PX4's rules,
shared/reference/missions.md §4, §6). Positions are the plant's truth against the points
the mission was written from."""

from __future__ import annotations

import math

import pytest
from vehicle_client import Client

from quadlink.geo import ned_to_latlon_deg
from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.codec import mavlink2 as M
from quadlink.mission.items import MissionItem, renumber
from quadlink.mission.transfer import Transfer, Upload
from quadlink.model import VX, VY, X, Y, Z
from sitl.autopilot.vehicle import Vehicle, VehicleConfig

CONFIG = VehicleConfig()
HOME = (CONFIG.home_lat_deg, CONFIG.home_lon_deg)


def at(north: float, east: float, command: int = M.MAV_CMD_NAV_WAYPOINT, alt: float = 5.0,
       hold_s: float = 0.0, radius_m: float = 0.5) -> MissionItem:  # fmt: skip
    lat, lon = ned_to_latlon_deg(north, east, *HOME)
    return MissionItem.from_params(0, command, [hold_s, radius_m, 0, math.nan, lat, lon, alt])


def do(command: int, p1: float = 0.0, p2: float = 0.0) -> MissionItem:
    return MissionItem.from_params(0, command, [p1, p2, 0, 0, 0, 0, 0], frame=M.MAV_FRAME_MISSION)


def run(client: Client, machine: Transfer) -> None:
    while not machine.done:
        for msg in machine.poll(client.vehicle.now_s):
            client.send(msg)
        for msg in client.inbox:
            machine.on_message(msg, client.vehicle.now_s)
        client.inbox.clear()
        client.advance(0.01)
    assert machine.result is not None and machine.result.ok, machine.result


class Flight:
    """Steps the vehicle, logging each reached item with where the plant was."""

    def __init__(self, client: Client) -> None:
        self.c = client
        self.v = client.vehicle
        self.reached: list[tuple[int, float, float, float, float]] = []
        self.states: list[int] = []
        self.speeds: list[tuple[int, float]] = []
        self.texts: list[str] = []
        self.track: list[tuple[float, float, float, float]] = []

    def advance(self, seconds: float, until: object = None) -> None:
        end = self.v.now_s + seconds
        while self.v.now_s < end - 1e-9:
            self.c.advance(0.02)
            s = self.v.truth_state
            for m in self.c.inbox:
                kind = m.get_type()
                if kind == "MISSION_ITEM_REACHED" and (not self.reached
                                                       or self.reached[-1][0] != m.seq):
                    self.reached.append((m.seq, self.v.now_s, s[X], -s[Y], s[Z]))
                elif kind == "MISSION_CURRENT" and (not self.states
                                                    or self.states[-1] != m.mission_state):
                    self.states.append(m.mission_state)
                elif kind == "STATUSTEXT":
                    self.texts.append(m.text)
            self.c.inbox.clear()
            self.speeds.append((self.v.missions.server.current_seq, math.hypot(s[VX], s[VY])))
            self.track.append((self.v.now_s, s[X], -s[Y], s[Z]))
            if until is not None and until():  # type: ignore[operator]
                return


@pytest.fixture
def client() -> Client:
    return Client(Vehicle(CONFIG))


def test_takeoff_waypoints_hold_land_to_the_end(client: Client) -> None:
    v = client.vehicle
    items = renumber([at(0, 0, M.MAV_CMD_NAV_TAKEOFF), at(12, 0), at(12, 12, hold_s=2.0),
                      at(12, 12, M.MAV_CMD_NAV_LAND, alt=0)])  # fmt: skip
    run(client, Upload(items, 1, 1))
    assert client.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
    assert v.armed and v.mode is modes.AUTO_MISSION  # PX4: MISSION_START arms too
    f = Flight(client)
    f.advance(60.0, until=lambda: not v.armed)
    assert [r[0] for r in f.reached] == [0, 1, 2, 3]
    _, t0, n0, e0, up0 = f.reached[0]
    assert up0 == pytest.approx(5.0, abs=0.8)  # NAV_MC_ALT_RAD
    for seq, (north, east) in ((1, (12, 0)), (2, (12, 12))):
        _, _, n, e, up = f.reached[seq]
        assert math.hypot(n - north, e - east) <= 0.5 + 0.05  # p2, plus one 20 ms log step
        assert up == pytest.approx(5.0, abs=0.8)
    # Item 2 holds 2 s (p1) from reaching its 0.5 m radius at the altitude (±0.8 m).
    arrived = next(t for t, n, e, up in f.track
                   if math.hypot(n - 12, e - 12) <= 0.5 and abs(up - 5.0) <= 0.8)
    assert f.reached[2][1] - arrived == pytest.approx(2.0, abs=0.05)
    _, _, n, e, up = f.reached[3]
    assert math.hypot(n - 12, e - 12) < 1.2 and up == pytest.approx(0.0, abs=0.05)
    assert f.states[-1] == M.MISSION_STATE_COMPLETE
    assert M.MISSION_STATE_ACTIVE in f.states
    assert "Mission finished, landed" in f.texts
    assert not v.armed  # COM_DISARM_LAND after touchdown


def test_hold_pauses_and_the_mission_resumes_at_the_same_item(client: Client) -> None:
    v = client.vehicle
    items = renumber([at(0, 0, M.MAV_CMD_NAV_TAKEOFF), at(20, 0), at(20, 20)])
    run(client, Upload(items, 1, 1))
    client.command(M.MAV_CMD_MISSION_START, 0, 0)
    f = Flight(client)
    f.advance(30.0, until=lambda: v.missions.server.current_seq == 1)
    f.advance(1.0)
    assert client.set_mode(modes.AUTO_LOITER) == M.MAV_RESULT_ACCEPTED
    f.advance(1.5)
    assert f.states[-1] == M.MISSION_STATE_PAUSED
    f.advance(4.0)
    assert math.hypot(v.truth_state[VX], v.truth_state[VY]) < 0.3  # Hold holds
    assert client.set_mode(modes.AUTO_MISSION) == M.MAV_RESULT_ACCEPTED
    f.advance(40.0, until=lambda: v.missions.executor.finished)
    assert [r[0] for r in f.reached] == [0, 1, 2]  # item 1 was not skipped or redone from 0
    f.advance(2.0)
    assert f.states[-1] == M.MISSION_STATE_COMPLETE
    assert v.armed and v.truth_state[Z] == pytest.approx(5.0, abs=0.3)  # PX4: loiter at the end
    assert math.hypot(v.truth_state[X] - 20, -v.truth_state[Y] - 20) < 0.6


def test_change_speed_limits_the_leg(client: Client) -> None:
    v = client.vehicle
    items = renumber([at(0, 0, M.MAV_CMD_NAV_TAKEOFF), do(M.MAV_CMD_DO_CHANGE_SPEED, 1, 1.5),
                      at(25, 0, radius_m=1.0), do(M.MAV_CMD_DO_CHANGE_SPEED, 1, -2),
                      at(0, 0, radius_m=1.0)])  # fmt: skip
    run(client, Upload(items, 1, 1))
    client.command(M.MAV_CMD_MISSION_START, 0, 0)
    f = Flight(client)
    f.advance(90.0, until=lambda: v.missions.executor.finished)
    slow = max(s for seq, s in f.speeds if seq == 2)
    fast = max(s for seq, s in f.speeds if seq == 4)
    # DO_CHANGE_SPEED p2 limits the velocity setpoint; the PI velocity loop overshoots a bit
    assert 1.2 < slow < 1.5 * 1.25
    assert fast > 3.0  # back to MPC_XY_CRUISE


def test_refusals_of_mission_start(client: Client) -> None:
    assert client.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_DENIED
    assert "Mission rejected: no mission" in client.texts()
    run(client, Upload(renumber([at(0, 0, M.MAV_CMD_NAV_LAND, alt=0)]), 1, 1))
    assert client.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_DENIED
    assert "Mission rejected: starts with land waypoint" in client.texts()
    assert not client.vehicle.armed


def test_set_current_skips_ahead_and_a_new_upload_restarts(client: Client) -> None:
    v = client.vehicle
    items = renumber([at(0, 0, M.MAV_CMD_NAV_TAKEOFF), at(30, 0), at(0, 10), at(5, 5)])
    run(client, Upload(items, 1, 1))
    client.command(M.MAV_CMD_MISSION_START, 0, 0)
    f = Flight(client)
    f.advance(30.0, until=lambda: v.missions.server.current_seq == 1)
    assert client.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 3, 0) == M.MAV_RESULT_ACCEPTED
    assert v.mode is modes.AUTO_MISSION
    f.advance(40.0, until=lambda: v.missions.executor.finished)
    assert [r[0] for r in f.reached] == [0, 3]
    _, _, n, e, _ = f.reached[-1]
    assert math.hypot(n - 5, e - 5) < 0.6
    # A new mission while flying: flown from its first item.
    client.set_mode(modes.AUTO_LOITER)
    run(client, Upload(renumber([at(0, 0), at(-5, 0)]), 1, 1))
    client.set_mode(modes.AUTO_MISSION)
    f.reached.clear()
    f.advance(40.0, until=lambda: v.missions.executor.finished)
    assert [r[0] for r in f.reached] == [0, 1]


def test_a_mission_cleared_in_flight_leaves_the_vehicle_loitering(client: Client) -> None:
    from quadlink.mission.transfer import Clear

    v = client.vehicle
    run(client, Upload(renumber([at(0, 0, M.MAV_CMD_NAV_TAKEOFF), at(30, 0)]), 1, 1))
    client.command(M.MAV_CMD_MISSION_START, 0, 0)
    f = Flight(client)
    f.advance(30.0, until=lambda: v.missions.server.current_seq == 1)
    f.advance(2.0)
    run(client, Clear(1, 1))
    f.advance(6.0)
    assert f.states[-1] == M.MISSION_STATE_NO_MISSION
    assert v.armed and v.mode is modes.AUTO_MISSION
    assert math.hypot(v.truth_state[VX], v.truth_state[VY]) < 0.3  # stopped, not going on
    assert v.truth_state[X] < 25.0
