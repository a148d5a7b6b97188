"""The vehicle's mission server against the reference's checklist (shared/reference/
missions.md §2-§5, §12): every refusal with the result the reference gives, per flavour.
Messages go through a real MAVLink 2 codec each way."""

from __future__ import annotations

import math

from quadlink.mavlink.dialect import mavlink2 as M
from quadlink.mission.items import MissionItem
from sitl.autopilot.missions import ARDUCOPTER_RULES, PX4_RULES, MissionServer

GCS = (255, 190)
OTHER_GCS = (250, 1)
VEHICLE = (1, 1)
LAT, LON = 473977420, 85455940


def _codec(ids: tuple[int, int]) -> M.MAVLink:
    return M.MAVLink(None, srcSystem=ids[0], srcComponent=ids[1])


def send(server: MissionServer, msg: M.MAVLink_message, now: float = 0.0,
         src: tuple[int, int] = GCS) -> list[M.MAVLink_message]:  # fmt: skip
    decoded = _codec(VEHICLE).decode(bytearray(msg.pack(_codec(src))))
    return [_codec(src).decode(bytearray(m.pack(_codec(VEHICLE))))
            for m, _ in server.receive(decoded, "gcs", now)]  # fmt: skip


def only(replies: list[M.MAVLink_message], kind: str) -> list[M.MAVLink_message]:
    return [m for m in replies if m.get_type() == kind]


def item_msg(seq: int, command: int = M.MAV_CMD_NAV_WAYPOINT,
             frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, p1: float = 0.0,
             mission_type: int = 0) -> M.MAVLink_message:  # fmt: skip
    x, y = (0, 0) if frame == M.MAV_FRAME_MISSION else (LAT + seq, LON)
    return M.MAVLink_mission_item_int_message(*VEHICLE, seq, frame, command, 0, 1, p1, 0, 0, 0,
                                              x, y, 10.0, mission_type)  # fmt: skip


def count(n: int, mission_type: int = 0) -> M.MAVLink_message:
    return M.MAVLink_mission_count_message(*VEHICLE, n, mission_type)


def ack_types(replies: list[M.MAVLink_message]) -> list[int]:
    return [m.type for m in only(replies, "MISSION_ACK")]


def upload(server: MissionServer, items: list[M.MAVLink_message]) -> list[M.MAVLink_message]:
    send(server, count(len(items)))
    replies: list[M.MAVLink_message] = []
    for msg in items:
        replies = send(server, msg)
    return replies


def test_count_is_answered_with_request_int_0_to_the_sender() -> None:
    server = MissionServer(PX4_RULES)
    (req,) = send(server, count(3))
    assert req.get_type() == "MISSION_REQUEST_INT"  # §2: the INT request all clients take
    assert (req.seq, req.target_system, req.target_component, req.mission_type) == (0, *GCS, 0)
    (again,) = send(server, count(3))  # a repeated COUNT before item 0 is a retry
    assert again.get_type() == "MISSION_REQUEST_INT" and again.seq == 0


def test_pending_request_is_resent_every_250_ms_and_the_upload_ends_after_5_s() -> None:
    server = MissionServer(PX4_RULES)
    send(server, count(2))
    requests = 0
    t = 0.0
    while t < 6.0 and server.transferring:
        requests += len(only([m for m, _ in server.tick(t)], "MISSION_REQUEST_INT"))
        t += 0.01
    assert not server.transferring and 4.99 <= t <= 5.02  # PX4: 5 s of silence
    assert 19 <= requests <= 20  # one per 250 ms
    replies = send(server, item_msg(0), now=t)
    assert ack_types(replies) == [M.MAV_MISSION_ERROR]  # "IGN MISSION_ITEM: No transfer"


def test_items_in_order_then_accepted_and_a_repeated_last_item_is_acked_again() -> None:
    server = MissionServer(PX4_RULES)
    send(server, count(2))
    assert only(send(server, item_msg(0)), "MISSION_REQUEST_INT")[0].seq == 1
    last = send(server, item_msg(1))
    assert ack_types(last) == [M.MAV_MISSION_ACCEPTED]
    assert len(server.items) == 2
    assert ack_types(send(server, item_msg(1))) == [M.MAV_MISSION_ACCEPTED]  # lost-ACK case


def test_wrong_seq_is_ignored_on_px4_and_nacked_on_ardupilot() -> None:
    px4 = MissionServer(PX4_RULES)
    send(px4, count(3))
    assert send(px4, item_msg(2)) == []
    assert px4.transferring
    ap = MissionServer(ARDUCOPTER_RULES)
    send(ap, count(3))
    assert ack_types(send(ap, item_msg(2))) == [M.MAV_MISSION_INVALID_SEQUENCE]
    assert ap.transferring  # the transfer goes on


def test_px4_refusals_keep_the_old_mission() -> None:
    cases = [
        (item_msg(1, command=31337), M.MAV_MISSION_UNSUPPORTED),  # unknown command
        (item_msg(1, frame=M.MAV_FRAME_LOCAL_NED), M.MAV_MISSION_UNSUPPORTED_FRAME),
        (item_msg(1, frame=M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT), M.MAV_MISSION_UNSUPPORTED_FRAME),
        (item_msg(1, command=M.MAV_CMD_NAV_RETURN_TO_LAUNCH), M.MAV_MISSION_UNSUPPORTED),
        (item_msg(1, command=M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION), M.MAV_MISSION_ERROR),
        (item_msg(1, command=M.MAV_CMD_DO_JUMP, frame=M.MAV_FRAME_MISSION, p1=7),
         M.MAV_MISSION_ERROR),  # a jump past the list
        (item_msg(1, mission_type=M.MAV_MISSION_TYPE_RALLY), M.MAV_MISSION_ERROR),
        (M.MAVLink_mission_item_int_message(*VEHICLE, 1, 6, 16, 0, 1, 0, 0, 0, 0, 95 * 10**7,
                                            LON, 10.0), M.MAV_MISSION_INVALID_PARAM5_X),
        (M.MAVLink_mission_item_int_message(*VEHICLE, 1, 6, 16, 0, 1, 0, 0, 0, 0, LAT, LON,
                                            math.inf), M.MAV_MISSION_INVALID_PARAM7),
    ]
    for bad, result in cases:
        server = MissionServer(PX4_RULES)
        upload(server, [item_msg(0), item_msg(1)])
        old = server.items
        send(server, count(2))
        send(server, item_msg(0))
        replies = send(server, bad)
        assert ack_types(replies) == [result], (bad, replies)
        assert only(replies, "STATUSTEXT")
        assert not server.transferring and server.items == old


def test_ardupilot_stores_what_px4_refuses() -> None:
    server = MissionServer(ARDUCOPTER_RULES)
    replies = upload(server, [item_msg(0), item_msg(1, command=31337),
                              item_msg(2, frame=M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)])
    assert ack_types(replies) == [M.MAV_MISSION_ACCEPTED]
    # ... but not a jump to home (item 0) or past the list.
    replies = upload(server, [item_msg(0), item_msg(1, M.MAV_CMD_DO_JUMP, M.MAV_FRAME_MISSION)])
    assert ack_types(replies) == [M.MAV_MISSION_ERROR]


def test_no_space_and_count_zero() -> None:
    server = MissionServer(PX4_RULES)
    assert ack_types(send(server, count(PX4_RULES.capacity + 1))) == [M.MAV_MISSION_NO_SPACE]
    upload(server, [item_msg(0)])
    assert ack_types(send(server, count(0))) == [M.MAV_MISSION_ACCEPTED]
    assert server.items == ()


def test_a_second_peer_is_refused_while_a_transfer_runs() -> None:
    for rules, result in ((PX4_RULES, M.MAV_MISSION_ERROR),
                          (ARDUCOPTER_RULES, M.MAV_MISSION_DENIED)):  # fmt: skip
        server = MissionServer(rules)
        send(server, count(2))
        assert ack_types(send(server, count(2), src=OTHER_GCS)) == [result]
        assert ack_types(send(server, item_msg(0), src=OTHER_GCS)) == [result]
        req = M.MAVLink_mission_request_list_message(*VEHICLE, 0)
        assert ack_types(send(server, req, src=OTHER_GCS)) == [result]
        assert server.transferring  # the first peer's upload is untouched
        assert only(send(server, item_msg(0)), "MISSION_REQUEST_INT")[0].seq == 1


def test_count_mid_upload_px4_errors_ardupilot_restarts() -> None:
    px4 = MissionServer(PX4_RULES)
    send(px4, count(3))
    send(px4, item_msg(0))
    assert ack_types(send(px4, count(3))) == [M.MAV_MISSION_ERROR]
    ap = MissionServer(ARDUCOPTER_RULES)
    send(ap, count(3))
    send(ap, item_msg(0))
    (req,) = send(ap, count(2))
    assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == 0


def test_fence_and_rally_answered_as_a_vehicle_without_them() -> None:
    server = MissionServer(PX4_RULES)
    for mtype in (M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY):
        (c,) = send(server, M.MAVLink_mission_request_list_message(*VEHICLE, mtype))
        assert (c.get_type(), c.count, c.mission_type) == ("MISSION_COUNT", 0, mtype)
        (a,) = send(server, count(3, mtype))
        assert (a.type, a.mission_type) == (M.MAV_MISSION_UNSUPPORTED, mtype)
    upload(server, [item_msg(0)])
    (a,) = only(send(server, M.MAVLink_mission_clear_all_message(*VEHICLE, 255)), "MISSION_ACK")
    assert (a.type, a.mission_type) == (M.MAV_MISSION_ACCEPTED, 255)
    assert server.items == ()  # 255 clears all


def test_target_components_0_1_and_190_are_accepted_others_ignored() -> None:
    server = MissionServer(PX4_RULES)
    for comp in (0, 1, 190):
        assert send(server, M.MAVLink_mission_request_list_message(1, comp, 0))
    assert send(server, M.MAVLink_mission_request_list_message(1, 5, 0)) == []
    assert send(server, M.MAVLink_mission_request_list_message(2, 1, 0)) == []


def test_download_serves_any_order_repeats_legacy_requests_and_refuses_out_of_range() -> None:
    server = MissionServer(PX4_RULES)
    upload(server, [item_msg(0), item_msg(1), item_msg(2)])
    (c,) = send(server, M.MAVLink_mission_request_list_message(*VEHICLE, 0))
    assert c.count == 3
    for seq in (2, 0, 0, 1):
        (it,) = send(server, M.MAVLink_mission_request_int_message(*VEHICLE, seq, 0))
        assert it.get_type() == "MISSION_ITEM_INT" and it.seq == seq and it.x == LAT + seq
    (legacy,) = send(server, M.MAVLink_mission_request_message(*VEHICLE, 1, 0))
    assert legacy.get_type() == "MISSION_ITEM_INT"  # devguide: answer REQUEST with ITEM_INT
    assert ack_types(send(server, M.MAVLink_mission_request_int_message(*VEHICLE, 3, 0))) == [
        M.MAV_MISSION_ERROR]  # fmt: skip


def test_legacy_float_mission_item_is_stored_in_degrees_e7() -> None:
    server = MissionServer(PX4_RULES)
    send(server, count(1))
    msg = M.MAVLink_mission_item_message(*VEHICLE, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                         M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, 47.5, 8.25, 5)
    assert ack_types(send(server, msg)) == [M.MAV_MISSION_ACCEPTED]
    assert (server.items[0].x, server.items[0].y) == (475000000, 82500000)


def test_mission_current_total_and_state() -> None:
    px4 = MissionServer(PX4_RULES)
    cur = px4.current_message()
    assert (cur.total, cur.mission_state) == (0xFFFF, M.MISSION_STATE_NO_MISSION)
    upload(px4, [item_msg(0), item_msg(1)])
    cur = px4.current_message()
    assert (cur.seq, cur.total, cur.mission_state) == (0, 2, M.MISSION_STATE_NOT_STARTED)
    ap = MissionServer(ARDUCOPTER_RULES)
    upload(ap, [item_msg(0), item_msg(1), item_msg(2)])
    cur = ap.current_message()
    assert (cur.seq, cur.total) == (1, 2)  # home excluded, the mission starts at 1 (§4, §7)
    streamed = [m for t in (0.0, 0.5, 1.0, 2.0) for m, _ in px4.tick(t)]
    assert len(only(streamed, "MISSION_CURRENT")) == 3  # 1 Hz


def test_do_set_mission_current() -> None:
    server = MissionServer(PX4_RULES)
    result, out = server.do_set_current(0.0, 0.0)
    assert result == M.MAV_RESULT_FAILED and out  # no mission; MISSION_CURRENT anyway
    upload(server, [item_msg(0), item_msg(1), item_msg(2)])
    assert server.do_set_current(2.0, 0.0)[0] == M.MAV_RESULT_ACCEPTED
    assert server.current_seq == 2
    assert server.do_set_current(-1.0, 0.0)[0] == M.MAV_RESULT_ACCEPTED  # keep
    assert server.current_seq == 2
    assert server.do_set_current(3.0, 0.0)[0] == M.MAV_RESULT_FAILED
    assert server.do_set_current(math.nan, 0.0)[0] == M.MAV_RESULT_DENIED


def test_clear_during_upload_and_while_running() -> None:
    px4 = MissionServer(PX4_RULES)
    send(px4, count(2))
    replies = send(px4, M.MAVLink_mission_clear_all_message(*VEHICLE, 0))
    assert ack_types(replies) == [] and only(replies, "STATUSTEXT")  # PX4 ignores it
    ap = MissionServer(ARDUCOPTER_RULES)
    upload(ap, [item_msg(0), item_msg(1)])
    ap.running = True
    assert ack_types(send(ap, M.MAVLink_mission_clear_all_message(*VEHICLE, 0))) == [
        M.MAV_MISSION_ERROR]  # fmt: skip
    assert len(ap.items) == 2


def test_a_flooding_peer_is_rate_limited_and_others_are_still_served() -> None:
    server = MissionServer(PX4_RULES)
    req = M.MAVLink_mission_request_list_message(*VEHICLE, 0)
    answered = sum(len(send(server, req, now=0.0)) for _ in range(1000))
    assert answered < 1000 and server.counters["rate_limited"] > 0
    assert send(server, req, now=0.0, src=OTHER_GCS)
    assert send(server, req, now=1.0)  # the bucket refills


def test_stored_items_are_what_was_sent() -> None:
    server = MissionServer(PX4_RULES)
    upload(server, [item_msg(0), item_msg(1, M.MAV_CMD_NAV_LAND)])
    assert server.items[1] == MissionItem(1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                          M.MAV_CMD_NAV_LAND, 0, 1, 0, 0, 0, 0, LAT + 1, LON,
                                          10.0)  # fmt: skip
