"""Signing end to end: a real ``quadlink sitl`` with a key, real clients over loopback UDP.

The attacker's side is plain bytes on a UDP socket (unsigned, wrongly signed, MAVLink 1
and replayed frames), so the test sees exactly what an intruder on the network would.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest
from sitl_harness import REPO, SitlProcess, free_udp_port, start_sitl

from quadlink.mavlink.codec import MavlinkCodec
from quadlink.mavlink.codec import mavlink2 as M
from quadlink.mavlink.signing import SigningKey, SigningSession, frame_is_signed

pytestmark = pytest.mark.timeout(180)
PASSPHRASE = "quadlink test key"
KEY = SigningKey.from_passphrase(PASSPHRASE)
ARM, DISARM = 1.0, 0.0


class RawClient:
    """A UDP socket where the vehicle's GCS link sends, and codecs to speak through it."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.vehicle: tuple[str, int] | None = None
        self.reader = MavlinkCodec(255, 190)
        self.reader.set_signing(SigningSession(KEY, now_unix_s=time.time(), link_id=9))
        self.signed_frames = self.unsigned_frames = 0
        self.texts: list[str] = []
        """Every STATUSTEXT seen, whatever was being waited for."""

    def recv_until(self, predicate, timeout_s: float):  # noqa: ANN001, ANN201
        """The first decoded message satisfying ``predicate``, or None at the timeout."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            self.sock.settimeout(left)
            try:
                data, addr = self.sock.recvfrom(4096)
            except TimeoutError:
                return None
            self.vehicle = addr
            if frame_is_signed(data):
                self.signed_frames += 1
            else:
                self.unsigned_frames += 1
            for msg in self.reader.decode(data):
                if msg.get_type() == "STATUSTEXT":
                    self.texts.append(msg.text)
                if predicate(msg):
                    return msg
        return None

    def send(self, frame: bytes) -> None:
        assert self.vehicle is not None
        self.sock.sendto(frame, self.vehicle)

    def arm_ack(self, frame: bytes, timeout_s: float = 1.5):  # noqa: ANN201
        self.send(frame)
        arm = M.MAV_CMD_COMPONENT_ARM_DISARM
        return self.recv_until(
            lambda m: m.get_type() == "COMMAND_ACK" and m.command == arm, timeout_s
        )

    def armed(self) -> bool:
        hb = self.recv_until(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1,
                             5.0)  # fmt: skip
        assert hb is not None
        return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def _arm_frame(codec: MavlinkCodec, value: float) -> bytes:
    return codec.encode(M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, value, 0, 0, 0, 0, 0, 0))  # fmt: skip


@pytest.fixture
def signed_vehicle() -> Iterator[tuple[SitlProcess, RawClient]]:
    port = free_udp_port()
    client = RawClient(port)
    sitl = start_sitl(["--gcs", f"127.0.0.1:{port}", "--gcs-local-port", "0", "--api", "none",
                       "--speedup", "4", "--signing-key", PASSPHRASE])  # fmt: skip
    try:
        yield sitl, client
    finally:
        sitl.stop()
        client.sock.close()


def test_signed_vehicle_obeys_only_signed_fresh_commands(signed_vehicle) -> None:  # noqa: ANN001
    sitl, client = signed_vehicle
    assert f"signing={KEY.fingerprint}" in sitl.ready_line
    assert not client.armed()
    assert client.signed_frames > 0 and client.unsigned_frames == 0  # telemetry is signed

    unsigned = MavlinkCodec(255, 190)
    wrong = MavlinkCodec(255, 190)
    wrong.set_signing(SigningSession(SigningKey.from_passphrase("guess"), now_unix_s=time.time()))
    v1 = M.MAVLink(None, srcSystem=255, srcComponent=190)
    v1_arm = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0,
                                            0, 0, 0).pack(v1, force_mavlink1=True)  # fmt: skip
    for frame in (_arm_frame(unsigned, ARM), _arm_frame(wrong, ARM), v1_arm):
        assert client.arm_ack(frame) is None, "an unauthenticated command was answered"
    assert any(text.startswith("Signing: rejected") for text in client.texts), client.texts
    assert not client.armed()

    signer = MavlinkCodec(255, 190)
    signer.set_signing(SigningSession(KEY, now_unix_s=time.time(), link_id=1))
    ack = client.arm_ack(_arm_frame(signer, ARM))
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    captured_disarm = _arm_frame(signer, DISARM)
    client.send(captured_disarm)
    assert client.recv_until(lambda m: m.get_type() == "COMMAND_ACK", 2.0) is not None
    assert not client.armed()
    ack = client.arm_ack(_arm_frame(signer, ARM))
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert client.arm_ack(captured_disarm) is None  # the replay is refused...
    assert client.armed()  # ...and the vehicle is still armed

    setup = signer.encode(M.MAVLink_setup_signing_message(1, 1, [7] * 32, 0))
    client.send(setup)
    client.recv_until(lambda m: m.get_type() == "STATUSTEXT"
                      and "refused while armed" in m.text, 3.0)  # fmt: skip
    assert "Signing: key change refused while armed" in client.texts
    summary = sitl.stop()
    stopped = next(line for line in summary.splitlines() if line.startswith("STOPPED"))
    fields = dict(item.split("=", 1) for item in stopped.split()[1:])
    assert fields["signing"] == "on" and int(fields["signed_ok"]) >= 4
    assert int(fields["unsigned_rejected"]) >= 3  # unsigned, MAVLink 1, and the wrong key
    assert int(fields["bad_signature"]) >= 1 and int(fields["replayed"]) >= 1


def _offboard(api: int, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "quadlink.cli", "offboard", "--url", f"udpin:127.0.0.1:{api}",
         *args], cwd=REPO, capture_output=True, text=True, timeout=120,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )  # fmt: skip


def test_offboard_flies_a_signed_vehicle_and_says_why_it_cannot_fly_an_unsigned_one(
    tmp_path,  # noqa: ANN001
) -> None:
    key_file = tmp_path / "key"
    key_file.write_text(KEY.secret.hex() + "\n")
    api = free_udp_port()
    sitl = start_sitl(["--api", f"127.0.0.1:{api}", "--gcs", "none", "--api-local-port", "0",
                       "--bind", "127.0.0.1", "--lockstep", "--signing-key-file",
                       str(key_file)])  # fmt: skip
    try:
        flight = _offboard(api, "--scenario", "hover", "--duration", "8", "--lockstep",
                           "--rate", "250", "--json", "--signing-key", PASSPHRASE)  # fmt: skip
        assert flight.returncode == 0, flight.stderr
        result = json.loads(flight.stdout)
        assert result["final"]["z_m"] == pytest.approx(2.5, abs=0.1)
    finally:
        summary = sitl.stop()
    stopped = next(line for line in summary.splitlines() if line.startswith("STOPPED"))
    assert "unsigned_rejected=0 bad_signature=0 replayed=0" in stopped

    api = free_udp_port()
    unsigned_sitl = start_sitl(["--api", f"127.0.0.1:{api}", "--gcs", "none",
                                "--api-local-port", "0", "--bind", "127.0.0.1",
                                "--speedup", "4"])  # fmt: skip
    try:
        refused = _offboard(api, "--timeout", "3", "--signing-key", PASSPHRASE)
    finally:
        unsigned_sitl.stop()
    assert refused.returncode == 1
    assert "does not sign its messages" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1, refused.stderr
