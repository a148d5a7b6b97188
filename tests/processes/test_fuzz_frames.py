"""Byte-level fuzzing of the vehicle's receive path: directly, and through its real socket.

The corpus is what a noisy radio or a hostile peer sends: random bytes, oversized and
truncated datagrams, wrong CRCs, unknown ids, unknown incompat flags, forged signature
blocks, several frames in one datagram, and (directly only) frames of every known id with
random payload bytes and the CRC fixed, so they get past the parser into the handlers.
Seeded; ``QUADLINK_FUZZ_SCALE=10`` runs ten times as many inputs.

After the socket run the vehicle must still answer, be in the same state (none of that
corpus is a valid command), and have logged no handler error.
"""

from __future__ import annotations

import math
import os
import random
import socket
import struct
from collections.abc import Iterator

import pytest
from sitl_harness import command, connect, free_udp_port, start_sitl, wait_for

from quadlink.mavlink.codec import MAX_REASONS, MavlinkCodec
from quadlink.mavlink.codec import mavlink2 as M
from sitl.autopilot.vehicle import Vehicle

SCALE = max(1, int(os.environ.get("QUADLINK_FUZZ_SCALE", "1")))
DIRECT_INPUTS = 20_000 * SCALE
SOCKET_INPUTS = 4_000 * SCALE
pytestmark = pytest.mark.timeout(120 + 60 * SCALE)

_KNOWN_IDS = sorted(M.mavlink_map)
_UNKNOWN_IDS = [i for i in (10753, 4242, 65000, 300_000, 0xFFFFFF) if i not in M.mavlink_map]


def _frame(rng: random.Random, msg_id: int, payload: bytes, *, fix_crc: bool,
           incompat: int = 0) -> bytes:  # fmt: skip
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), incompat, 0, rng.randrange(256),
                         rng.choice((255, 1, 0, 42)), rng.choice((190, 1, 0)),
                         msg_id & 0xFFFF, msg_id >> 16)  # fmt: skip
    if fix_crc and msg_id in M.mavlink_map:
        crc = M.x25crc(header[1:] + payload)
        crc.accumulate(bytes((M.mavlink_map[msg_id].crc_extra,)))
        checksum = crc.crc
    else:
        checksum = rng.randrange(65536)
    return header + payload + struct.pack("<H", checksum)


def _payload(rng: random.Random, msg_id: int) -> bytes:
    """Random bytes, usually the message's own length (sometimes shorter: MAVLink 2
    trims trailing zeros, and the parser must zero-extend)."""
    cls = M.mavlink_map.get(msg_id)
    full = cls.unpacker.size if cls is not None else rng.randrange(256)
    n = full if rng.random() < 0.7 else rng.randrange(0, min(full, 255) + 1)
    extreme = rng.random() < 0.3
    return bytes(rng.choice((0, 0xFF, 0x7F, 0x80)) if extreme else rng.randrange(256)
                 for _ in range(min(n, 255)))  # fmt: skip


def corpus(rng: random.Random, n: int, *, valid_crc_frames: bool) -> Iterator[bytes]:
    """``n`` hostile datagrams. ``valid_crc_frames``: include frames that pass the CRC."""
    good = MavlinkCodec(255, 190).encode(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    kinds = ["random", "oversized", "truncated", "bad_crc", "unknown_id", "incompat",
             "forged_signature", "concatenated", "v1_garbage"]  # fmt: skip
    if valid_crc_frames:
        kinds += ["valid_crc"] * 4
    for _ in range(n):
        kind = rng.choice(kinds)
        msg_id = rng.choice(_KNOWN_IDS)
        if kind == "random":
            yield bytes(rng.randrange(256) for _ in range(rng.randrange(0, 600)))
        elif kind == "oversized":
            size = rng.randrange(281, 9000)  # longer than any MAVLink 2 frame
            yield bytes((0xFD,)) + bytes(rng.randrange(256) for _ in range(size))
        elif kind == "truncated":
            frame = _frame(rng, msg_id, _payload(rng, msg_id), fix_crc=True)
            yield frame[: rng.randrange(1, len(frame))]
        elif kind == "bad_crc":
            yield _frame(rng, msg_id, _payload(rng, msg_id), fix_crc=False)
        elif kind == "unknown_id":
            unknown = rng.choice(_UNKNOWN_IDS)
            yield _frame(rng, unknown, _payload(rng, unknown), fix_crc=False)
        elif kind == "incompat":
            yield _frame(rng, msg_id, _payload(rng, msg_id), fix_crc=True,
                         incompat=rng.choice((0x02, 0x80, 0xFE)))  # fmt: skip
        elif kind == "forged_signature":
            # A COMMAND_LONG with the signed flag and 13 random bytes: valid CRC, no key.
            frame = _frame(rng, M.MAVLINK_MSG_ID_COMMAND_LONG,
                           _payload(rng, M.MAVLINK_MSG_ID_COMMAND_LONG), fix_crc=True,
                           incompat=0x01)  # fmt: skip
            yield frame + bytes(rng.randrange(256) for _ in range(13))
        elif kind == "concatenated":
            parts = [good, _frame(rng, msg_id, _payload(rng, msg_id), fix_crc=False), good[:7]]
            rng.shuffle(parts)
            yield b"".join(parts)
        elif kind == "v1_garbage":
            yield bytes((0xFE, rng.randrange(256))) + bytes(
                rng.randrange(256) for _ in range(rng.randrange(0, 300)))  # fmt: skip
        else:
            yield _frame(rng, msg_id, _payload(rng, msg_id), fix_crc=True)


def test_random_frames_through_the_codec_into_the_handlers_never_break_the_vehicle() -> None:
    rng = random.Random(11)
    vehicle = Vehicle()
    codec = MavlinkCodec(1, 1)
    replies = MavlinkCodec(1, 1)
    reached = 0
    for i, datagram in enumerate(corpus(rng, DIRECT_INPUTS, valid_crc_frames=True)):
        for msg in codec.decode(datagram):
            vehicle.receive(msg, "gcs")  # raises on a handler bug: the test fails
            reached += 1
        if i % 50 == 0:
            vehicle.advance_to(vehicle.now_s + 0.01)
            for out in vehicle.drain():
                replies.encode(out.message)  # raises if the vehicle built an unpackable reply
    c = codec.counters
    assert c.datagrams == DIRECT_INPUTS and reached == c.messages
    assert reached > DIRECT_INPUTS // 5, "too few inputs got past the parser to matter"
    assert c.bad_crc > 0 and c.unknown_id > 0 and c.truncated > 0 and c.bad_prefix > 0
    assert "invalid incompat_flags" in c.reasons and len(c.reasons) <= MAX_REASONS  # bounded
    assert all(math.isfinite(v) for v in vehicle.plant.state)
    assert len(vehicle.params) == len(Vehicle().params)  # the table never changes shape


def test_hostile_datagrams_on_the_real_socket_leave_the_vehicle_answering_and_unchanged(
) -> None:  # fmt: skip
    gcs_port = free_udp_port()
    sitl = start_sitl(["--gcs", f"127.0.0.1:{gcs_port}", "--gcs-local-port", "0",
                       "--api", "none", "--speedup", "4"])  # fmt: skip
    try:
        conn = connect(gcs_port)
        before = conn.wait_heartbeat(timeout=10)
        conn.mav.param_request_read_send(1, 1, b"MPC_XY_VEL_MAX", -1)
        param_before = wait_for(conn, "PARAM_VALUE", 5).param_value
        vehicle = ("127.0.0.1", sitl.ports["gcs"])
        rng = random.Random(12)
        sent = 0
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for i, datagram in enumerate(corpus(rng, SOCKET_INPUTS, valid_crc_frames=False)):
                s.sendto(datagram, vehicle)
                sent += 1
                if i % 200 == 199:  # let the vehicle's 1 MiB receive buffer drain
                    conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.05)
        while conn.recv_match(blocking=False) is not None:
            pass
        after = wait_for(conn, "HEARTBEAT", 5, lambda m: m.get_srcComponent() == 1)
        assert (after.base_mode, after.custom_mode) == (before.base_mode, before.custom_mode)
        assert command(conn, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
        conn.mav.param_request_read_send(1, 1, b"MPC_XY_VEL_MAX", -1)
        assert wait_for(conn, "PARAM_VALUE", 5).param_value == param_before
        out = sitl.stop()
    finally:
        sitl.kill()
    assert sitl.proc.returncode == 0 and "Traceback" not in out
    stopped = next(line for line in out.splitlines() if line.startswith("STOPPED"))
    fields = dict(item.split("=", 1) for item in stopped.split()[1:])
    assert int(fields["handler_errors"]) == 0 and int(fields["encode_errors"]) == 0
    assert int(fields["rx_datagrams"]) >= 0.95 * sent  # loopback may drop a few under load
    assert int(fields["dropped"]) >= 0.8 * sent  # nearly every datagram held a bad frame
