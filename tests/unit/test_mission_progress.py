"""MissionProgress from the vehicle's MISSION_CURRENT / MISSION_ITEM_REACHED (common.xml:
total UINT16_MAX = no mission; MISSION_STATE), through a real codec."""

from __future__ import annotations

from quadlink.mavlink.dialect import mavlink2 as M
from quadlink.mission.progress import MissionProgress

VEHICLE = M.MAVLink(None, srcSystem=1, srcComponent=1)
OTHER = M.MAVLink(None, srcSystem=2, srcComponent=1)
GCS = M.MAVLink(None, srcSystem=255, srcComponent=190)


def wire(msg: M.MAVLink_message, sender: M.MAVLink = VEHICLE) -> M.MAVLink_message:
    return GCS.decode(bytearray(msg.pack(sender)))


def test_states_items_and_other_vehicles() -> None:
    p = MissionProgress(system_id=1)
    assert p.on_message(wire(M.MAVLink_mission_current_message(0, 0xFFFF, 1)))
    assert p.total is None and p.state_name == "no mission"
    assert p.on_message(wire(M.MAVLink_mission_current_message(0, 3, 2)))
    assert (p.current_seq, p.total, p.state_name) == (0, 3, "not started")
    assert not p.on_message(wire(M.MAVLink_mission_current_message(0, 3, 2)))  # no change
    p.on_message(wire(M.MAVLink_mission_current_message(1, 3, 3)))
    assert p.on_message(wire(M.MAVLink_mission_item_reached_message(0)))
    assert not p.on_message(wire(M.MAVLink_mission_item_reached_message(0)))  # PX4's repeat
    assert [p.item_state(i) for i in range(3)] == ["reached", "current", "pending"]
    assert not p.on_message(wire(M.MAVLink_mission_current_message(2, 3, 5), OTHER))
    p.on_message(wire(M.MAVLink_mission_current_message(2, 3, 5)))
    assert p.finished and p.item_state(2) == "pending"  # complete: nothing is current
    p.on_message(wire(M.MAVLink_mission_current_message(0, 4, 2)))  # a new mission
    assert p.reached == set() and not p.finished
