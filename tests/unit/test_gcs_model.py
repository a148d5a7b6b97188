"""The GCS's headless core: the model from messages, command encodings, tlog round trip."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
from gcs_frames import _codec, _heartbeat, _wire
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from gcs import commands
from gcs.model import Fleet
from quadlink.mavlink.params import decode_param_value, encode_param_value
from quadlink.mavlink.tlog import TlogWriter

REPO = Path(__file__).resolve().parents[2]


def test_heartbeat_mode_armed_and_vehicle_list() -> None:
    fleet = Fleet(255)
    mav = _codec(3)
    fleet.apply(_heartbeat(mav, 0x03040000, armed=True), 1.0)
    gcs = _codec(200, 190)
    fleet.apply(
        _wire(
            gcs,
            gcs.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0),
        ),
        1.0,
    )
    (vehicle,) = fleet.vehicles()
    assert (vehicle.system_id, vehicle.mode, vehicle.armed) == (3, "AUTO.LOITER", True)
    assert vehicle.system_status == "STANDBY"
    assert vehicle.heartbeat_age_s(3.5) == 2.5


def test_sequence_gaps_count_as_loss_and_rates_per_type() -> None:
    fleet = Fleet()
    mav = _codec(1)
    for i in range(10):
        if i in (3, 4, 7):
            mav.seq += 1  # a frame lost on the way
            continue
        fleet.apply(_wire(mav, mav.attitude_encode(i, 0.0, 0.0, 0.0, 0, 0, 0)), 0.1 * i)
    fleet.tick(0.0)
    vehicle = fleet.by_sysid[1]
    assert (vehicle.link.received, vehicle.link.lost) == (7, 3)
    assert math.isclose(vehicle.link.loss_pct, 30.0)
    fleet.tick(2.0)
    assert math.isclose(vehicle.types["ATTITUDE"].rate_hz, 3.5)  # 7 in 2 s


def test_command_ack_matches_the_pending_command() -> None:
    fleet = Fleet()
    mav = _codec(1)
    fleet.apply(_heartbeat(mav), 0.0)
    vehicle = fleet.by_sysid[1]
    vehicle.command_sent(400, "ARM", 0.0)
    vehicle.command_sent(22, "TAKEOFF", 0.0)
    fleet.apply(_wire(mav, mav.command_ack_encode(400, mavlink2.MAV_RESULT_DENIED)), 0.5)
    assert [(c.label, c.result) for c in vehicle.commands] == [
        ("ARM", "DENIED"),
        ("TAKEOFF", "pending"),
    ]


def test_param_value_bytewise_and_set_confirmation() -> None:
    assert (
        decode_param_value(
            encode_param_value(7, mavlink2.MAV_PARAM_TYPE_INT32), mavlink2.MAV_PARAM_TYPE_INT32
        )
        == 7.0
    )
    fleet = Fleet()
    mav = _codec(1)
    wire = encode_param_value(5, mavlink2.MAV_PARAM_TYPE_INT32)
    fleet.apply(
        _wire(
            mav,
            mav.param_value_encode(b"COM_OBL_RC_ACT", wire, mavlink2.MAV_PARAM_TYPE_INT32, 2, 0),
        ),
        0.0,
    )
    vehicle = fleet.by_sysid[1]
    assert vehicle.params["COM_OBL_RC_ACT"].value == 5.0
    vehicle.param_set_sent("COM_OBL_RC_ACT", 4.0)
    fleet.apply(
        _wire(
            mav,
            mav.param_value_encode(b"COM_OBL_RC_ACT", wire, mavlink2.MAV_PARAM_TYPE_INT32, 2, 0),
        ),
        0.1,
    )
    assert vehicle.params["COM_OBL_RC_ACT"].note == "rejected (kept 5)"


def test_command_encodings() -> None:
    from quadlink.mavlink import px4_modes

    mode = commands.set_mode(1, px4_modes.AUTO_LOITER)
    assert (mode.command, mode.params) == (176, (1.0, 4.0, 3.0))
    assert commands.parse_rate("attitude 50")[0] == mavlink2.MAVLINK_MSG_ID_ATTITUDE
    assert commands.set_message_rate(1, 30, "ATTITUDE", 0.0).params == (30.0, -1.0)
    for bad in ("ATTITUDE", "NOPE 5", "ATTITUDE fast", "ATTITUDE -1"):
        try:
            commands.parse_rate(bad)
        except ValueError as exc:
            assert "\n" not in str(exc)
        else:
            raise AssertionError(f"{bad!r} accepted")


def test_tlog_reads_back_with_mavutil(tmp_path: Path) -> None:
    path = tmp_path / "s.tlog"
    writer = TlogWriter(path)
    mav = _codec(1)
    for i in range(5):
        msg = mav.attitude_encode(i, 0.1 * i, 0.0, 0.0, 0, 0, 0)
        msg.pack(mav)
        writer.write(msg, 1_700_000_000.0 + i)
    writer.close()
    log = mavutil.mavlink_connection(str(path), dialect="common")
    got = [log.recv_match(type="ATTITUDE") for _ in range(5)]
    assert [m.time_boot_ms for m in got] == [0, 1, 2, 3, 4]
    assert [m._timestamp for m in got] == [1_700_000_000.0 + i for i in range(5)]
    assert log.recv_match() is None


def test_cli_bad_url_is_one_line_and_exit_2() -> None:
    for url in ("bogus", "udpin:1.2.3.4:14550"):
        proc = subprocess.run(
            [sys.executable, "-m", "quadlink.cli", "gcs", "--url", url],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
        assert proc.stderr.startswith("quadlink gcs: ")


def test_headless_core_needs_no_textual() -> None:
    code = (
        "import sys, gcs.model, gcs.reader, gcs.commands, quadlink.mavlink.tlog; "
        "assert 'textual' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True, timeout=60)


def test_gcs_and_sitl_never_import_each_other() -> None:
    code = (
        "import sys, gcs.app, gcs.cli, gcs.loadgen; "
        "assert not [m for m in sys.modules if m == 'sitl' or m.startswith('sitl.')]"
    )
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True, timeout=60)
    for path in (REPO / "sitl").rglob("*.py"):
        assert "import gcs" not in path.read_text() and "from gcs" not in path.read_text()


def test_sliding_variables_from_named_value_float_and_debug_vect() -> None:
    fleet = Fleet()
    mav = _codec(1)
    fleet.apply(_wire(mav, mav.named_value_float_encode(10, b"S_Z", -0.25)), 0.0)
    fleet.apply(_wire(mav, mav.debug_vect_encode(b"S_ATT", 0, 0.5, 1.5, -2.0)), 0.0)
    assert fleet.by_sysid[1].named_values == {
        "S_Z": -0.25, "S_ATT.x": 0.5, "S_ATT.y": 1.5, "S_ATT.z": -2.0,
    }  # fmt: skip


def test_named_values_become_a_controller_plot_group() -> None:
    fleet = Fleet()
    mav = _codec(1)
    vehicle = fleet.apply(_heartbeat(mav), 0.0)
    assert "controller" not in vehicle.plot_groups()
    for i in range(3):
        fleet.apply(_wire(mav, mav.named_value_float_encode(i, b"S_Z", 0.1 * i)), 0.1 * i)
    assert vehicle.plot_groups()["controller"] == ("named:S_Z",)
    assert list(vehicle.series["named:S_Z"].v) == pytest.approx([0.0, 0.1, 0.2])


def test_lockstep_shows_from_the_advertised_period() -> None:
    """QL_LOCKSTEP_US (INT32, bytewise as PX4) > 0 is a lockstep vehicle; 0 runs free."""
    fleet = Fleet()
    mav = _codec(1)
    int32 = mavlink2.MAV_PARAM_TYPE_INT32
    for us, expected in ((4000, 0.004), (0, None)):
        fleet.apply(_wire(mav, mav.param_value_encode(
            b"QL_LOCKSTEP_US", encode_param_value(us, int32), int32, 40, 21)), 0.0)  # fmt: skip
        period = fleet.by_sysid[1].lockstep_period_s
        assert period == (None if expected is None else pytest.approx(expected))
