"""The GCS-link-loss failsafe (PX4 NAV_DLL_ACT / COM_DL_LOSS_T): the pure vehicle, then a
real ``quadlink sitl`` whose GCS link goes through ``quadlink lossy``."""

from __future__ import annotations

import time

import pytest
from sitl_harness import connect, free_udp_port, start_lossy, start_sitl, wait_for
from vehicle_client import Client

from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.codec import mavlink2 as M
from sitl.autopilot.vehicle import Vehicle


@pytest.fixture
def client() -> Client:
    return Client(Vehicle())


def gcs_heartbeat() -> M.MAVLink_heartbeat_message:
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


def fly_hold(client: Client, *, action: int, timeout_s: float = 10.0) -> Vehicle:
    """Armed in Hold at the takeoff altitude with a GCS heard, loss timeout ``timeout_s``."""
    v = client.vehicle
    v.params.set("NAV_DLL_ACT", action)
    v.params.set("COM_DL_LOSS_T", timeout_s)
    client.send(gcs_heartbeat())
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    client.command(M.MAV_CMD_NAV_TAKEOFF)
    for _ in range(5):  # climb with the GCS alive
        client.advance(1.0)
        client.send(gcs_heartbeat())
    assert v.mode is modes.AUTO_LOITER and v.armed
    client.texts()
    return v


def test_defaults_are_px4s() -> None:
    v = Vehicle()
    assert v.params["NAV_DLL_ACT"] == 0  # disabled, as PX4
    assert v.params["COM_DL_LOSS_T"] == 10.0


def test_loss_is_announced_and_the_action_taken_after_the_timeout(client: Client) -> None:
    v = fly_hold(client, action=3, timeout_s=5.0)  # Land
    client.advance(4.9)
    assert v.mode is modes.AUTO_LOITER and not v.gcs_link_lost
    client.advance(0.2)
    assert v.gcs_link_lost and v.mode is modes.AUTO_LAND and v.failsafe
    texts = client.texts()
    assert "Data link lost" in texts and "Failsafe: GCS link lost, action: Land" in texts
    client.advance(1.0)
    assert client.take("HEARTBEAT")[-1].system_status == M.MAV_STATE_CRITICAL
    client.send(gcs_heartbeat())
    assert not v.gcs_link_lost and client.texts() == ["Data link regained"]
    assert v.mode is modes.AUTO_LAND, "regaining the link does not undo the failsafe"


@pytest.mark.parametrize(("action", "mode"), [(1, modes.AUTO_LOITER), (2, modes.AUTO_RTL)])
def test_hold_and_return_actions(client: Client, action: int, mode: modes.Px4Mode) -> None:
    v = fly_hold(client, action=action)
    client.set_mode(modes.POSCTL)
    client.advance(10.5)
    assert v.mode is mode and v.failsafe


def test_disarm_action(client: Client) -> None:
    v = fly_hold(client, action=6)
    client.advance(10.5)
    assert not v.armed


def test_disabled_only_announces(client: Client) -> None:
    v = fly_hold(client, action=0)
    client.advance(10.5)
    assert v.gcs_link_lost and v.mode is modes.AUTO_LOITER and not v.failsafe
    assert client.texts() == ["Data link lost"]


def test_heartbeats_keep_the_link_and_only_gcs_ones_count(client: Client) -> None:
    v = fly_hold(client, action=3)
    other = M.MAVLink_heartbeat_message(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID,
                                        0, 0, 0, 3)  # fmt: skip
    for _ in range(30):
        client.advance(1.0)
        client.send(gcs_heartbeat())
    assert not v.gcs_link_lost and v.mode is modes.AUTO_LOITER
    for _ in range(11):
        client.advance(1.0)
        client.send(other)  # a companion computer is not a GCS
    assert v.gcs_link_lost and v.mode is modes.AUTO_LAND


def test_no_gcs_ever_seen_no_failsafe(client: Client) -> None:
    v = client.vehicle
    v.params.set("NAV_DLL_ACT", 3)
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    client.command(M.MAV_CMD_NAV_TAKEOFF)
    client.advance(30.0)
    assert not v.gcs_link_lost and v.mode is modes.AUTO_LOITER


def test_disarmed_loss_is_announced_without_action(client: Client) -> None:
    v = client.vehicle
    v.params.set("NAV_DLL_ACT", 3)
    client.send(gcs_heartbeat())
    client.advance(10.5)
    assert v.gcs_link_lost and not v.failsafe and v.mode is modes.POSCTL
    assert client.texts() == ["Data link lost"]


def test_a_landing_is_not_interrupted_by_hold(client: Client) -> None:
    v = fly_hold(client, action=1)
    client.command(M.MAV_CMD_NAV_LAND)
    client.advance(10.5)
    assert v.gcs_link_lost and v.mode is modes.AUTO_LAND


def _mode_of(hb) -> str:  # type: ignore[no-untyped-def]
    mode = modes.mode_from_custom_mode(hb.custom_mode)
    return mode.name if mode else "?"


def test_real_gcs_link_outage_trips_the_failsafe_and_is_announced() -> None:
    """sitl gcs link -> lossy -> a pymavlink GCS sending 1 Hz GCS heartbeats; the proxy cuts
    the link; an observer on a separate --out link sees the vehicle's reaction."""
    gcs_port, listen, obs_port = free_udp_port(), free_udp_port(), free_udp_port()
    proxy = start_lossy(["--listen", f"127.0.0.1:{listen}", "--to", f"127.0.0.1:{gcs_port}"])
    observer = connect(obs_port)
    sitl = start_sitl(["--gcs", f"127.0.0.1:{listen}", "--api", "none", "--gcs-local-port", "0",
                       "--bind", "127.0.0.1", "--out", f"udpout:127.0.0.1:{obs_port}",
                       "--speedup", "2", "--param", "NAV_DLL_ACT=3",
                       "--param", "COM_DL_LOSS_T=5"])  # fmt: skip
    gcs = connect(gcs_port)
    next_beat = 0.0

    def beat() -> None:
        nonlocal next_beat
        if time.monotonic() >= next_beat:
            gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            next_beat = time.monotonic() + 0.5  # 2 Hz wall = 1 Hz simulated at speedup 2

    def until(kind: str, cond, timeout_s: float):  # type: ignore[no-untyped-def]
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            beat()
            msg = observer.recv_match(type=kind, blocking=True, timeout=0.1)
            if msg is not None and cond(msg):
                return msg
        raise AssertionError(f"no {kind} within {timeout_s} s")

    try:
        wait_for(gcs, "HEARTBEAT", 10.0)
        beat()
        for cmd in (M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF):
            gcs.mav.command_long_send(1, 1, cmd, 0, 1, 0, 0, 0, 0, 0, 0)
            ack = wait_for(gcs, "COMMAND_ACK", 2.0, lambda m, c=cmd: m.command == c)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            beat()
        until("HEARTBEAT", lambda m: m.get_srcComponent() == 1 and _mode_of(m) == "AUTO.LOITER",
              20.0)  # fmt: skip
        cut = until("ATTITUDE", lambda m: True, 2.0).time_boot_ms
        proxy.outage(True)
        text = until("STATUSTEXT", lambda m: "Data link lost" in m.text, 10.0)
        hb = until("HEARTBEAT", lambda m: m.get_srcComponent() == 1 and _mode_of(m) == "AUTO.LAND",
                   5.0)  # fmt: skip
        lost_at = until("ATTITUDE", lambda m: True, 2.0).time_boot_ms
        # COM_DL_LOSS_T = 5 s after the last heartbeat through (<= 1 s before the cut)
        assert 4.0 <= (lost_at - cut) / 1000.0 <= 5.0 + 1.0 + 0.5
        assert hb.system_status == M.MAV_STATE_CRITICAL and text.severity == M.MAV_SEVERITY_CRITICAL
        proxy.outage(False)
        until("STATUSTEXT", lambda m: "Data link regained" in m.text, 10.0)
    finally:
        gcs.close()
        observer.close()
        sitl.stop()
        proxy.stop()
