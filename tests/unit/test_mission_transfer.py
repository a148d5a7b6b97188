"""The client machines (quadlink.mission.transfer) against the vehicle's mission server
(sitl/mission_server.py), in-process on simulated time, every message through a real
MAVLink 2 codec each way; clean, and with 20 % of the messages lost in each direction.

Expected values come from the protocol (shared/reference/missions.md): what the
vehicle stores is what the client sent, as MISSION_ITEM_INT carries it (float32 params).
"""

from __future__ import annotations

import math
import random

import pytest

from quadlink.mavlink.dialect import mavlink2 as M
from quadlink.mission.items import MissionItem, renumber
from quadlink.mission.transfer import (
    Clear,
    Download,
    Transfer,
    TransferResult,
    Upload,
    set_current,
    start_mission,
)
from sitl.autopilot.missions import PX4_RULES, MissionServer

CLIENT = (255, 190)
VEHICLE = (1, 1)
LAT0, LON0 = 47.397742, 8.545594


def _codec(ids: tuple[int, int]) -> M.MAVLink:
    return M.MAVLink(None, srcSystem=ids[0], srcComponent=ids[1])


def wire(msg: M.MAVLink_message, sender: M.MAVLink, receiver: M.MAVLink) -> M.MAVLink_message:
    """``msg`` as the far side decodes it (header, float32 fields and all)."""
    return receiver.decode(bytearray(msg.pack(sender)))


def square(n: int) -> tuple[MissionItem, ...]:
    """Takeoff, n - 2 waypoints on a 20 m grid, land: what MAVSDK's examples upload."""
    items = [MissionItem.from_params(0, M.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, math.nan, LAT0, LON0, 10])]
    for i in range(n - 2):
        lat = LAT0 + (i % 5) * 20 / 111_320
        lon = LON0 + (i // 5) * 20 / 75_000
        items.append(MissionItem.from_params(0, M.MAV_CMD_NAV_WAYPOINT,
                                             [0.5, 2.0, 0, math.nan, lat, lon, 10 + 0.1 * i]))
    items.append(MissionItem.from_params(0, M.MAV_CMD_NAV_LAND, [0, 0, 0, math.nan, LAT0, LON0, 0]))
    return renumber(items)


def as_sent(item: MissionItem) -> MissionItem:
    """The item as MISSION_ITEM_INT delivers it (float32 params), from pymavlink's codec."""
    msg = wire(item.to_message(*VEHICLE), _codec(CLIENT), _codec(VEHICLE))
    return MissionItem.from_message(msg)


class Exchange:
    """A client machine and a server joined by a lossy wire, on simulated time."""

    def __init__(self, server: MissionServer, loss: float = 0.0, seed: int = 1) -> None:
        self.server = server
        self.loss = loss
        self.rng = random.Random(seed)
        self.client_mav, self.vehicle_mav = _codec(CLIENT), _codec(VEHICLE)
        self.now = 0.0
        self.sent = {"up": 0, "down": 0}

    def _lost(self) -> bool:
        return self.rng.random() < self.loss

    def run(self, machine: Transfer, limit_s: float = 120.0, step_s: float = 0.005
            ) -> TransferResult:  # fmt: skip
        while machine.result is None and self.now < limit_s:
            for msg in machine.poll(self.now):
                self.sent["up"] += 1
                if not self._lost():
                    self.deliver_to_vehicle(wire(msg, self.client_mav, self.vehicle_mav), machine)
            for reply, _ in self.server.tick(self.now):
                self.deliver_to_client(reply, machine)
            self.now += step_s
        for msg in machine.poll(self.now):  # a download's final ACK
            if not self._lost():
                self.deliver_to_vehicle(wire(msg, self.client_mav, self.vehicle_mav), machine)
        assert machine.result is not None, "the machine never finished"
        return machine.result

    def deliver_to_vehicle(self, msg: M.MAVLink_message, machine: Transfer) -> None:
        if msg.get_type() in MissionServer.HANDLED:
            for reply, _ in self.server.receive(msg, "gcs", self.now):
                self.deliver_to_client(reply, machine)
        elif msg.get_type() == "COMMAND_LONG":
            if msg.command == M.MAV_CMD_DO_SET_MISSION_CURRENT:
                result, out = self.server.do_set_current(msg.param1, msg.param2)
            else:
                result, out = M.MAV_RESULT_ACCEPTED, []
            ack = M.MAVLink_command_ack_message(msg.command, result, 0, 0, *CLIENT)
            for reply in [ack, *(m for m, _ in out)]:
                self.deliver_to_client(reply, machine)

    def deliver_to_client(self, reply: M.MAVLink_message, machine: Transfer) -> None:
        self.sent["down"] += 1
        if not self._lost():
            machine.on_message(wire(reply, self.vehicle_mav, self.client_mav), self.now)


def test_upload_then_download_returns_the_items_as_sent() -> None:
    items = square(12)
    ex = Exchange(MissionServer(PX4_RULES))
    up = ex.run(Upload(items, *VEHICLE))
    assert up.ok and up.code == M.MAV_MISSION_ACCEPTED and up.resends == 0
    expected = tuple(as_sent(i) for i in items)
    assert ex.server.items == tuple(i.with_seq(i.seq, current=0) for i in expected)
    down = ex.run(Download(*VEHICLE))
    assert down.ok and down.resends == 0
    # PX4 marks the active item current (the first one before the mission runs).
    assert down.items == tuple(i.with_seq(i.seq, current=int(i.seq == 0)) for i in expected)


def test_frame_3_upload_reads_back_in_the_int_frame_on_px4() -> None:
    item = MissionItem(0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_WAYPOINT, 1, 1, 0, 0,
                       0, 0, 473977420, 85455940, 10.0)  # fmt: skip
    ex = Exchange(MissionServer(PX4_RULES))
    assert ex.run(Upload((item,), *VEHICLE)).ok
    (back,) = ex.run(Download(*VEHICLE)).items
    assert back.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT  # §3: 3 reads back as 6


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_transfers_complete_at_20_percent_loss_each_way(seed: int) -> None:
    items = square(30)
    ex = Exchange(MissionServer(PX4_RULES), loss=0.2, seed=seed)
    up = ex.run(Upload(items, *VEHICLE))
    assert up.ok, up.error
    assert ex.server.items == tuple(as_sent(i).with_seq(i.seq, current=0) for i in items)
    down = ex.run(Download(*VEHICLE))
    assert down.ok, down.error
    assert [i.command for i in down.items] == [i.command for i in items]
    assert [(i.x, i.y) for i in down.items] == [(i.x, i.y) for i in items]
    assert up.resends + down.resends > 0  # the loss was real and made good
    assert ex.run(Clear(*VEHICLE)).ok
    assert ex.server.items == ()


def test_empty_upload_clears_and_empty_download_is_acked() -> None:
    ex = Exchange(MissionServer(PX4_RULES))
    assert ex.run(Upload(square(3), *VEHICLE)).ok
    result = ex.run(Upload((), *VEHICLE))
    assert result.ok and ex.server.items == ()  # count 0 = clear (devguide)
    down = ex.run(Download(*VEHICLE))
    assert down.ok and down.items == ()


def test_refused_upload_fails_with_the_result_and_keeps_the_old_mission() -> None:
    ex = Exchange(MissionServer(PX4_RULES))
    assert ex.run(Upload(square(3), *VEHICLE)).ok
    old = ex.server.items
    bad = MissionItem(1, M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT)
    result = ex.run(Upload((square(3)[0], bad), *VEHICLE))
    assert not result.ok and result.code == M.MAV_MISSION_UNSUPPORTED_FRAME
    assert "UNSUPPORTED_FRAME" in (result.error or "")
    assert ex.server.items == old  # devguide: an error ends the upload, old mission stays


def test_silent_vehicle_times_out_after_the_retries() -> None:
    class Deaf(MissionServer):
        def receive(self, msg, link, now):  # type: ignore[no-untyped-def]
            return []

    ex = Exchange(Deaf(PX4_RULES))
    machine = Upload(square(3), *VEHICLE)
    result = ex.run(machine)
    assert not result.ok and "never asked for the first item" in (result.error or "")
    # 1 + retries sends of MISSION_COUNT, 1.5 s apart (QGC's ack timeout).
    retries = machine.timeouts.retries
    assert ex.sent["up"] == 1 + retries
    # each deadline is seen at most one 5 ms step late
    assert result.elapsed_s == pytest.approx(1.5 * (retries + 1), abs=0.005 * (retries + 1) + 1e-9)


def test_set_current_and_start_commands() -> None:
    ex = Exchange(MissionServer(PX4_RULES))
    assert ex.run(Upload(square(5), *VEHICLE)).ok
    assert ex.run(set_current(3, *VEHICLE)).ok
    assert ex.server.current_seq == 3
    failed = ex.run(set_current(9, *VEHICLE))
    assert not failed.ok and failed.code == M.MAV_RESULT_FAILED
    assert ex.run(start_mission(*VEHICLE)).ok


def test_ardupilot_rules_home_first_through_loss() -> None:
    """ArduCopter's server (home at 0, INVALID_SEQUENCE NACKs, 1 s re-requests): the
    client's re-sends draw NACKs it must ignore (QGC does), and home comes back apart."""
    from quadlink.mission.items import HomePosition, MissionPlan
    from sitl.autopilot.missions import ARDUCOPTER_RULES

    nacks = []

    class Counting(MissionServer):
        def receive(self, msg, link, now):  # type: ignore[no-untyped-def]
            out = super().receive(msg, link, now)
            nacks.extend(m for m, _ in out if m.get_type() == "MISSION_ACK"
                         and m.type == M.MAV_MISSION_INVALID_SEQUENCE)  # fmt: skip
            return out

    plan = MissionPlan(square(8), HomePosition(LAT0, LON0, 488.0))
    ex = Exchange(Counting(ARDUCOPTER_RULES), loss=0.2, seed=4)  # a seed with a NACK
    up = ex.run(Upload(plan.for_vehicle(home_at_seq0=True), *VEHICLE))
    assert up.ok, up.error
    assert nacks  # the path under test was taken
    assert ex.server.count == 9 and ex.server.total == 8  # home counted, not in the total
    down = ex.run(Download(*VEHICLE))
    assert down.ok, down.error
    back = MissionPlan.from_vehicle(down.items, home_at_seq0=True)
    assert back.home == HomePosition(LAT0, LON0, 488.0)
    assert [(i.command, i.x, i.y) for i in back.items] == [(i.command, i.x, i.y)
                                                           for i in plan.items]  # fmt: skip


def _ack(command: int, result: int, progress: int = 0) -> M.MAVLink_message:
    ack = M.MAVLink_command_ack_message(command, result, progress, 0, CLIENT[0], CLIENT[1])
    return wire(ack, _codec(VEHICLE), _codec(CLIENT))


def _step(machine: Transfer, until_s: float, dt_s: float = 0.005) -> list[tuple[float, object]]:
    """Poll ``machine`` every ``dt_s`` of simulated time; (time, message) of each send."""
    sent, now = [], 0.0
    while now <= until_s and not machine.done:
        sent += [(now, m) for m in machine.poll(now)]
        now = round(now + dt_s, 9)
    return sent


def test_a_command_nobody_answers_is_resent_with_counting_confirmation() -> None:
    """COMMAND_LONG re-sent every ack timeout (QGC's 1.5 s) with confirmation 0, 1, 2, ...
    (common.xml COMMAND_LONG.confirmation), 1 + retries sends, then a one-line failure."""
    machine = start_mission(*VEHICLE, own_ids=CLIENT)
    retries, timeout_s = machine.timeouts.retries, machine.timeouts.ack_timeout_s
    sent = _step(machine, 60.0)
    assert [m.confirmation for _, m in sent] == list(range(retries + 1))  # type: ignore[attr-defined]
    assert all(m.command == M.MAV_CMD_MISSION_START for _, m in sent)  # type: ignore[attr-defined]
    gaps = [b[0] - a[0] for a, b in zip(sent, sent[1:], strict=False)]
    assert all(g == pytest.approx(timeout_s, abs=0.0051) for g in gaps), gaps
    result = machine.result
    assert result is not None and not result.ok and result.code is None
    assert result.resends == retries and "no answer" in (result.error or "")
    assert result.elapsed_s == pytest.approx(timeout_s * (retries + 1), abs=0.0051)


def test_a_command_in_progress_waits_without_resending() -> None:
    """IN_PROGRESS: the vehicle has the command, so no re-send; the final ACK ends it, and
    silence after IN_PROGRESS for an ack timeout fails it (MAVLink command protocol)."""
    done = start_mission(*VEHICLE, own_ids=CLIENT)
    assert len(done.poll(0.0)) == 1
    done.on_message(_ack(M.MAV_CMD_MISSION_START, M.MAV_RESULT_IN_PROGRESS, 50), 0.1)
    assert done.poll(1.55) == [] and not done.done  # past a try's timeout: no re-send
    done.on_message(_ack(M.MAV_CMD_MISSION_START, M.MAV_RESULT_ACCEPTED), 1.5)
    assert done.done and done.result is not None and done.result.ok
    assert done.result.code == M.MAV_RESULT_ACCEPTED and done.result.resends == 0

    silent = start_mission(*VEHICLE, own_ids=CLIENT)
    silent.poll(0.0)
    silent.on_message(_ack(M.MAV_CMD_MISSION_START, M.MAV_RESULT_IN_PROGRESS, 10), 0.2)
    assert silent.next_deadline_s == pytest.approx(0.2 + silent.timeouts.ack_timeout_s)
    assert silent.poll(1.69) == [] and not silent.done
    assert silent.poll(1.71) == [] and silent.done
    assert silent.result is not None and not silent.result.ok
    assert silent.result.code == M.MAV_RESULT_IN_PROGRESS


def test_an_ack_for_another_client_or_command_is_not_ours() -> None:
    machine = start_mission(*VEHICLE, own_ids=CLIENT)
    machine.poll(0.0)
    other = M.MAVLink_command_ack_message(M.MAV_CMD_MISSION_START, M.MAV_RESULT_ACCEPTED, 0, 0,
                                          200, 190)  # another GCS's answer  # fmt: skip
    machine.on_message(wire(other, _codec(VEHICLE), _codec(CLIENT)), 0.1)
    machine.on_message(_ack(M.MAV_CMD_DO_SET_MISSION_CURRENT, M.MAV_RESULT_ACCEPTED), 0.1)
    assert not machine.done
    machine.on_message(_ack(M.MAV_CMD_MISSION_START, M.MAV_RESULT_DENIED), 0.2)
    assert machine.result is not None and not machine.result.ok
    assert machine.result.code == M.MAV_RESULT_DENIED and "DENIED" in (machine.result.error or "")
