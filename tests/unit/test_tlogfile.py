""".tlog reading: whatever path ``read_tlog`` takes, it returns what pymavlink's own log
reader (``mavutil``, the one MAVProxy and mavlogdump use) returns for the same file."""

from __future__ import annotations

import math
import random
from pathlib import Path
from typing import Any

import pytest

from quadlink.logs.tlogfile import Record, TlogError, _read_with_mavutil, read_tlog, whole_records
from quadlink.mavlink.dialect import mavlink2 as m
from quadlink.mavlink.tlog import TlogWriter

T0_S = 1_797_480_000.25  # 2026-12-17, a stamp with a fraction (µs resolution in the file)


def _frames(seed: int) -> list[bytes]:
    """Frames of many kinds, from two senders: floats with NaN and inf, strings, arrays,
    zero-trimmed payloads, a signed frame and a MAVLink 1 frame."""
    rng = random.Random(seed)
    vehicle = m.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = m.MAVLink(None, srcSystem=255, srcComponent=190)
    signer = m.MAVLink(None, srcSystem=1, srcComponent=1)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.sign_outgoing = True
    signer.signing.timestamp = 1
    frames: list[bytes] = []
    for _ in range(40):
        odd = rng.choice([math.nan, math.inf, -0.0, 0.0, rng.uniform(-5, 5)])
        frames += [
            m.MAVLink_heartbeat_message(2, 12, 29, rng.randrange(1 << 32), 4, 3).pack(vehicle),
            m.MAVLink_attitude_message(rng.randrange(1 << 32), odd, rng.uniform(-1, 1), 0.0,
                                       0.0, 0.0, 0.0).pack(vehicle),  # trailing zeros trimmed
            m.MAVLink_statustext_message(6, b"quadlink %d" % rng.randrange(999)).pack(vehicle),
            m.MAVLink_param_value_message(b"MPC_XY_VEL_MAX", rng.uniform(0, 12), 9,
                                          900, rng.randrange(900)).pack(vehicle),
            m.MAVLink_command_long_message(1, 1, 400, 0, 1.0, *[math.nan] * 6).pack(gcs),
            m.MAVLink_set_attitude_target_message(rng.randrange(1 << 32), 1, 1, 7,
                                                  [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                                  rng.random()).pack(gcs),
        ]
    frames.append(m.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(signer))
    frames.append(m.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(gcs, force_mavlink1=True))
    return frames


def _write(path: Path, frames: list[bytes]) -> Path:
    writer = TlogWriter(path)
    for k, frame in enumerate(frames):
        writer.write_frame(frame, T0_S + k * 0.004)
    writer.close()
    return path


def _same_value(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return a == b and math.copysign(1, a) == math.copysign(1, b)
    return bool(a == b)


def _assert_same(ours: list[Record], reference: list[Record]) -> None:
    assert len(ours) == len(reference) > 0
    for a, b in zip(ours, reference, strict=True):
        assert a.stamp_s == b.stamp_s and a.frame == b.frame
        assert a.msg.get_type() == b.msg.get_type()
        assert (a.msg.get_srcSystem(), a.msg.get_srcComponent(), a.msg.get_seq()) == (
            b.msg.get_srcSystem(), b.msg.get_srcComponent(), b.msg.get_seq())
        assert a.msg._signed == b.msg._signed and a.msg._timestamp == b.msg._timestamp
        for name in b.msg.fieldnames:
            assert _same_value(getattr(a.msg, name), getattr(b.msg, name)), name


@pytest.mark.parametrize("seed", [1, 2])
def test_a_whole_log_is_read_as_mavutil_reads_it(tmp_path: Path, seed: int) -> None:
    path = _write(tmp_path / "flight.tlog", _frames(seed))
    fast = whole_records(path.read_bytes())
    assert fast is not None  # every record whole: the fast path took it
    _assert_same(fast, _read_with_mavutil(path))
    _assert_same(read_tlog(path), _read_with_mavutil(path))


@pytest.mark.parametrize("damage", ["flip a payload byte", "torn tail", "garbage between",
                                    "unknown id"])
def test_a_damaged_log_is_read_exactly_as_mavutil_reads_it(tmp_path: Path, damage: str) -> None:
    frames = _frames(3)
    data = bytearray(_write(tmp_path / "whole.tlog", frames).read_bytes())
    if damage == "flip a payload byte":  # a CRC failure in the 10th record
        at = sum(8 + len(f) for f in frames[:9]) + 8 + 12
        data[at] ^= 0x40
    elif damage == "torn tail":
        data = data[:-5]
    elif damage == "garbage between":
        at = sum(8 + len(f) for f in frames[:30])
        data[at:at] = b"\x00\x17garbage"
    else:  # a frame of an id the dialect does not define (mavutil yields UNKNOWN_...)
        bogus = bytearray(frames[0])
        bogus[7:10] = (54321).to_bytes(3, "little")
        data += (int(T0_S * 1e6)).to_bytes(8, "big") + bytes(bogus)
    path = tmp_path / "damaged.tlog"
    path.write_bytes(bytes(data))
    assert whole_records(bytes(data)) is None  # declined: mavutil's resync decides
    _assert_same(read_tlog(path), _read_with_mavutil(path))


def test_a_file_that_is_not_a_log_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "notes.tlog"
    path.write_bytes(b"these are not MAVLink frames\n" * 20)
    with pytest.raises(TlogError, match="no MAVLink messages"):
        read_tlog(path)


def test_a_packed_datagram_is_one_record_a_frame(tmp_path: Path) -> None:
    """A bridge records datagrams as they cross it, and ``quadlink sitl`` packs several
    frames into one: each becomes its own record (a record holds one frame, the .tlog
    format), so mavutil reads every message back; a SETUP_SIGNING among them is left out."""
    frames = _frames(5)[:12]
    keyed = m.MAVLink_setup_signing_message(1, 1, bytes(32), 1).pack(m.MAVLink(None))
    packed = b"".join(frames[:6]) + keyed + b"".join(frames[6:])
    path = tmp_path / "bridge.tlog"
    writer = TlogWriter(path)
    writer.write_frame(packed, T0_S)
    writer.write_frame(frames[0][:-3], T0_S + 1.0)  # not a whole frame: kept as it came
    writer.close()
    assert writer.frames == len(frames) + 1
    read = _read_with_mavutil(path)
    assert [r.frame for r in read] == frames  # the torn one is skipped, as mavutil skips it
    assert all(r.stamp_s == pytest.approx(T0_S) for r in read)
