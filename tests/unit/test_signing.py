"""MAVLink 2 signing without sockets: keys, the codec's accept policy, replays, SETUP_SIGNING.

Frames are made by one codec and fed to another exactly as a datagram would be, so what
is tested is the byte-level behaviour a peer on the network meets.
"""

from __future__ import annotations

import hashlib
import struct
import time
from pathlib import Path

import pytest
from interop_peers import require

from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.codec import mavlink2 as M
from quadlink.mavlink.signing import (
    SigningKey,
    SigningSession,
    carries_signing_key,
    frame_is_signed,
    signing_timestamp,
)
from quadlink.mavlink.tlog import TlogWriter
from sitl.autopilot.vehicle import Vehicle

KEY = SigningKey.from_passphrase("correct horse battery staple")
OTHER_KEY = SigningKey.from_passphrase("wrong")


def _arm() -> M.MAVLink_command_long_message:
    return M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                          1, 0, 0, 0, 0, 0, 0)  # fmt: skip


def _heartbeat() -> M.MAVLink_heartbeat_message:
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


def _session(key: SigningKey = KEY, link_id: int = 0) -> SigningSession:
    return SigningSession(key, now_unix_s=time.time(), link_id=link_id)


def _codec(session: SigningSession | None, sysid: int = 255, compid: int = 190) -> MavlinkCodec:
    codec = MavlinkCodec(sysid, compid)
    codec.set_signing(session)
    return codec


def test_key_is_sha256_of_the_passphrase_as_mavproxy_derives_it() -> None:
    assert KEY.secret == hashlib.sha256(b"correct horse battery staple").digest()
    mavproxy = require("MAVProxy.modules.mavproxy_signing",
                       "pip install --no-deps MAVProxy==1.8.75")  # fmt: skip
    derived = mavproxy.SigningModule.passphrase_to_key(None, "correct horse battery staple")
    assert derived == KEY.secret
    assert "correct" not in repr(KEY) and KEY.secret.hex() not in repr(KEY)


def test_key_file_holds_a_passphrase_or_the_key_in_hex(tmp_path: Path) -> None:
    passphrase = tmp_path / "pass"
    passphrase.write_text("correct horse battery staple\n")
    assert SigningKey.from_file(passphrase) == KEY
    hex_file = tmp_path / "hex"
    hex_file.write_text(KEY.secret.hex().upper() + "\n")
    assert SigningKey.from_file(hex_file) == KEY
    for bad, message in ((tmp_path / "missing", "cannot read"), (tmp_path / "empty", "empty")):
        if message == "empty":
            bad.write_text("\n  \n")
        with pytest.raises(ValueError, match=message):
            SigningKey.from_file(bad)
    with pytest.raises(ValueError, match="empty"):
        SigningKey.from_passphrase("")


def test_signed_frames_pass_and_everything_else_is_refused_and_counted() -> None:
    sender = _codec(_session(link_id=3))
    receiver_session = _session()
    receiver = _codec(receiver_session, 1, 1)
    signed = sender.encode(_arm())
    assert frame_is_signed(signed) and signed[-13] == 3  # link id in the signature block
    [msg] = receiver.decode(signed)
    assert msg.get_type() == "COMMAND_LONG" and msg.get_signed()

    unsigned = _codec(None).encode(_arm())
    wrong_key = _codec(_session(OTHER_KEY)).encode(_arm())
    assert receiver.decode(unsigned) == []
    assert receiver.decode(wrong_key) == []
    c = receiver_session.counters
    assert (c.good, c.unsigned_rejected, c.bad_signature) == (1, 2, 1)  # wrong key: both
    assert receiver.counters.signature_rejected == 2

    # PX4's allowlist: an unsigned HEARTBEAT is heard (it commands nothing).
    [hb] = receiver.decode(_codec(None).encode(_heartbeat()))
    assert hb.get_type() == "HEARTBEAT" and c.unsigned_accepted == 1


def test_mavlink1_is_refused_once_signing_is_on_even_for_allowlisted_ids() -> None:
    v1 = M.MAVLink(None, srcSystem=255, srcComponent=190)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    frame = _heartbeat().pack(v1, force_mavlink1=True)
    assert frame[0] == M.PROTOCOL_MARKER_V1
    assert len(_codec(None, 1, 1).decode(frame)) == 1  # unsigned link: accepted
    receiver = _codec(_session(), 1, 1)
    assert receiver.decode(frame) == []
    assert receiver.counters.mavlink1_rejected == 1
    command_v1 = _arm().pack(v1, force_mavlink1=True)
    assert receiver.decode(command_v1) == []


def test_a_replayed_frame_is_refused_on_the_same_and_on_another_link() -> None:
    sender = _codec(_session())
    shared = _session()
    gcs_link, api_link = _codec(shared, 1, 1), _codec(shared, 1, 1)
    first, second = sender.encode(_arm()), sender.encode(_arm())
    assert len(gcs_link.decode(first)) == 1
    assert gcs_link.decode(first) == []  # the same frame again
    assert api_link.decode(first) == []  # captured on one link, replayed on the other
    assert len(api_link.decode(second)) == 1  # the sender's next frame is fine
    assert shared.counters.replayed == 2


def test_a_new_stream_more_than_a_minute_old_is_a_replay() -> None:
    old = SigningSession(KEY, now_unix_s=time.time() - 120.0)
    receiver_session = _session()
    receiver = _codec(receiver_session, 1, 1)
    assert receiver.decode(_codec(old).encode(_arm())) == []
    assert receiver_session.counters.replayed == 1
    recent = SigningSession(KEY, now_unix_s=time.time() - 30.0)
    assert len(receiver.decode(_codec(recent, 250, 1).encode(_arm()))) == 1


def _forge_far_future(frame: bytes) -> bytes:
    """The frame with its timestamp pushed years ahead and the signature left wrong."""
    far = signing_timestamp(time.time() + 10 * 365 * 86400)
    stamp = struct.pack("<Q", far)[:6]
    return frame[:-12] + stamp + frame[-6:]


def test_a_forged_far_future_timestamp_does_not_lock_out_the_real_sender() -> None:
    sender = _codec(_session())
    receiver_session = _session()
    receiver = _codec(receiver_session, 1, 1)
    assert len(receiver.decode(sender.encode(_arm()))) == 1
    forged = _forge_far_future(sender.encode(_arm()))
    assert receiver.decode(forged) == []
    assert receiver_session.counters.bad_signature == 1
    assert len(receiver.decode(sender.encode(_arm()))) == 1  # still heard

    # pymavlink's own check stores the timestamp first: the same forgery locks it out,
    # which is why SigningSession replaces it.
    stock = M.MAVLink(None, srcSystem=1, srcComponent=1)
    stock.robust_parsing = True
    stock.signing.secret_key = KEY.secret
    stock.signing.timestamp = signing_timestamp(time.time())
    sender2 = _codec(_session())
    assert stock.parse_buffer(sender2.encode(_arm()))[0].get_type() == "COMMAND_LONG"
    stock.parse_buffer(_forge_far_future(sender2.encode(_arm())))
    assert stock.parse_buffer(sender2.encode(_arm()))[0].get_type() == "BAD_DATA"


def test_outgoing_timestamps_increase_across_all_links_of_a_component() -> None:
    shared = _session()
    a, b = _codec(shared, 1, 1), _codec(shared, 1, 1)
    stamps = []
    for codec in (a, b, a, b):
        frame = codec.encode(_heartbeat())
        stamps.append(int.from_bytes(frame[-12:-6], "little"))
    assert stamps == sorted(set(stamps))


def test_setup_signing_is_refused_while_armed_and_applied_when_disarmed() -> None:
    vehicle = Vehicle()
    vehicle.advance_to(0.1)
    key = list(KEY.secret)
    setup = M.MAVLink_setup_signing_message(1, 1, key, signing_timestamp(time.time()))
    setup._header = M.MAVLink_header(setup.id, srcSystem=255, srcComponent=190)
    vehicle.armed = True
    vehicle.receive(setup, "gcs")
    assert vehicle.take_signing_change() is None
    assert any("refused while armed" in o.message.text for o in vehicle.drain()
               if o.message.get_type() == "STATUSTEXT")  # fmt: skip
    vehicle.armed = False
    vehicle.receive(setup, "gcs")
    change = vehicle.take_signing_change()
    assert change is not None and change.key == KEY.secret
    assert vehicle.take_signing_change() is None
    disable = M.MAVLink_setup_signing_message(1, 1, [0] * 32, 0)
    disable._header = setup._header
    vehicle.receive(disable, "gcs")
    change = vehicle.take_signing_change()
    assert change is not None and change.key is None
    other = M.MAVLink_setup_signing_message(7, 1, key, 0)  # another vehicle's
    other._header = setup._header
    vehicle.receive(other, "gcs")
    assert vehicle.take_signing_change() is None


def test_refusals_are_announced_at_most_every_few_seconds() -> None:
    vehicle = Vehicle()
    for total, t in ((3, 0.0), (10, 1.0), (11, 6.0)):
        vehicle.advance_to(t)
        vehicle.note_signing_rejections(total)
    texts = [o.message.text for o in vehicle.drain() if o.message.get_type() == "STATUSTEXT"]
    assert [t for t in texts if "Signing" in t] == [
        "Signing: rejected 3 unsigned/bad/replayed msgs",
        "Signing: rejected 8 unsigned/bad/replayed msgs",
    ]


def test_setup_signing_never_reaches_a_tlog(tmp_path: Path) -> None:
    codec = _codec(None)
    setup = codec.encode(M.MAVLink_setup_signing_message(1, 1, list(KEY.secret), 1))
    assert carries_signing_key(setup) and not carries_signing_key(codec.encode(_arm()))
    writer = TlogWriter(tmp_path / "s.tlog")
    writer.write_frame(setup, time.time())
    writer.write_frame(codec.encode(_arm()), time.time())
    writer.close()
    data = (tmp_path / "s.tlog").read_bytes()
    assert writer.frames == 1 and KEY.secret not in data
