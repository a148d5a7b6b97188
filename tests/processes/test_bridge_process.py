"""``quadlink bridge`` as a real process between a real SITL and Zenoh peers on loopback.

The SITL talks UDP to the bridge only; this test process talks to the bridge only
through Zenoh (multicast scouting off, explicit ``tcp/127.0.0.1:PORT``). Every process
is found by its READY line and stopped by the fixture that started it.
"""

from __future__ import annotations

import json
import os
import queue
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import pytest
import zenoh
from sitl_harness import REPO, SitlProcess, free_udp_port, start_sitl

from quadlink.links import open_connection
from quadlink.mavlink.codec import mavlink2 as M

pytestmark = pytest.mark.timeout(60)

ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class BridgeProcess:
    proc: subprocess.Popen
    ready_line: str
    endpoint: str
    """The Zenoh endpoint it listens on."""
    udp_port: int
    stderr: list[str] = field(default_factory=list)

    def stop(self, timeout_s: float = 10.0) -> tuple[int, str]:
        """SIGTERM, wait; (exit status, everything it wrote to stderr). Idempotent."""
        if self.stderr:
            return self.proc.returncode, "".join(self.stderr)
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            _, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate()
        self.stderr.append(err or "")
        return self.proc.returncode, "".join(self.stderr)


def start_bridge(*extra: str, url: str | None = None, timeout_s: float = 30.0) -> BridgeProcess:
    """A bridge on a free Zenoh port; on a free UDP port too unless ``url`` says otherwise."""
    udp, tcp = free_udp_port(), free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{tcp}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "quadlink.cli", "bridge", "--url", url or f"udpin:127.0.0.1:{udp}",
         "--zenoh-listen", endpoint, *extra],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )  # fmt: skip
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 0.5)
        if ready:
            line = proc.stdout.readline()
            if line.startswith("READY "):
                return BridgeProcess(proc, line.strip(), endpoint, udp)
            if not line:
                break
        elif proc.poll() is not None:
            break
    proc.kill()
    _, err = proc.communicate()
    raise RuntimeError(f"bridge did not become READY: {err}")


def sitl_for(bridge: BridgeProcess, instance: int = 0) -> SitlProcess:
    gcs = f"127.0.0.1:{bridge.udp_port}"
    return start_sitl(["--instance", str(instance), "--gcs", gcs, "--api", "none",
                       "--gcs-local-port", "0", "--bind", "127.0.0.1"])  # fmt: skip


def open_peer(endpoint: str) -> zenoh.Session:
    """A plain Zenoh peer, as a third-party tool would be: loopback, no scouting, no port."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


class Samples:
    """A subscriber whose callback only enqueues (never calls Zenoh); bounded."""

    def __init__(self, session: zenoh.Session, key: str, liveliness: bool = False) -> None:
        self.queue: queue.Queue = queue.Queue(maxsize=10000)
        if liveliness:
            self.sub = session.liveliness().declare_subscriber(key, self._put, history=True)
        else:
            self.sub = session.declare_subscriber(key, self._put)

    def _put(self, sample: zenoh.Sample) -> None:
        try:
            self.queue.put_nowait(sample)
        except queue.Full:
            pass

    def wait(self, condition: Callable[[zenoh.Sample], bool], timeout_s: float, what: str):  # noqa: ANN201
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                sample = self.queue.get(timeout=left)
            except queue.Empty:
                break
            if condition(sample):
                return sample
        raise AssertionError(f"no {what} within {timeout_s} s")


def body(sample: zenoh.Sample) -> dict:
    return json.loads(sample.payload.to_bytes())


@pytest.fixture
def bridge() -> Iterator[BridgeProcess]:
    # Two heartbeat periods: with exactly one (1 s), a heartbeat a few ms late on the
    # wall clock withdraws a live vehicle's token, and a test may see that DELETE.
    b = start_bridge("--alive-timeout", "2")
    yield b
    b.stop()


@pytest.fixture
def vehicle(bridge: BridgeProcess) -> Iterator[SitlProcess]:
    v = sitl_for(bridge)
    yield v
    v.stop()


@pytest.fixture
def peer(bridge: BridgeProcess) -> Iterator[zenoh.Session]:
    s = open_peer(bridge.endpoint)
    yield s
    s.close()


def test_subscriber_sees_decoded_heartbeat_and_attitude_on_documented_keys(
    bridge: BridgeProcess, vehicle: SitlProcess, peer: zenoh.Session
) -> None:
    hb = Samples(peer, "mavlink/1/1/HEARTBEAT")
    att = Samples(peer, "mavlink/1/1/ATTITUDE")
    out = Samples(peer, "mavlink/out")
    raw = Samples(peer, "mavlink/raw/out")
    doc = body(hb.wait(lambda s: True, 10, "HEARTBEAT"))
    assert doc["header"]["system_id"] == 1 and doc["header"]["component_id"] == 1
    assert doc["message"]["type"] == "HEARTBEAT"
    assert doc["message"]["mavtype"] == {"type": "MAV_TYPE_QUADROTOR"}
    assert doc["message"]["autopilot"] == {"type": "MAV_AUTOPILOT_PX4"}
    assert set(doc["message"]["base_mode"]) == {"bits"}
    a = body(att.wait(lambda s: True, 10, "ATTITUDE"))["message"]
    assert a["type"] == "ATTITUDE" and all(isinstance(a[k], float) for k in ("roll", "yaw"))
    seen = set()
    out.wait(lambda s: seen.add(body(s)["message"]["type"]) or {"HEARTBEAT", "ATTITUDE"} <= seen,
             10, "HEARTBEAT and ATTITUDE on mavlink/out")  # fmt: skip
    parser = M.MAVLink(None)
    raw.wait(lambda s: any(m.get_type() == "HEARTBEAT"
                           for m in parser.parse_buffer(s.payload.to_bytes()) or []),
             10, "a raw HEARTBEAT frame")  # fmt: skip


def test_json_command_on_in_arms_the_vehicle_and_bad_json_is_counted_once(
    bridge: BridgeProcess, vehicle: SitlProcess, peer: zenoh.Session
) -> None:
    hb = Samples(peer, "mavlink/1/1/HEARTBEAT")
    acks = Samples(peer, "mavlink/1/1/COMMAND_ACK")
    pub = peer.declare_publisher("mavlink/in")
    matched = threading.Event()
    listener = pub.declare_matching_listener(lambda st: st.matching and matched.set())
    assert matched.wait(10) or pub.matching_status.matching, (
        "the bridge never subscribed to mavlink/in"
    )
    hb.wait(lambda s: not body(s)["message"]["base_mode"]["bits"] & ARMED, 10, "disarmed HB")
    for bad in (b"{nope", b'{"message": {"type": "NO_SUCH"}}', b"[]"):
        pub.put(bad)
    arm = {
        "header": {"system_id": 255, "component_id": 190, "sequence": 0},
        "message": {"type": "COMMAND_LONG", "target_system": 1, "target_component": 1,
                    "command": {"type": "MAV_CMD_COMPONENT_ARM_DISARM"}, "confirmation": 0,
                    "param1": 1.0, "param2": 0, "param3": None, "param4": None,
                    "param5": None, "param6": None, "param7": None},
    }  # fmt: skip
    pub.put(json.dumps(arm))
    ack = body(acks.wait(lambda s: body(s)["message"]["command"]["type"]
                         == "MAV_CMD_COMPONENT_ARM_DISARM", 10, "COMMAND_ACK"))  # fmt: skip
    assert ack["message"]["result"] == {"type": "MAV_RESULT_ACCEPTED"}
    assert ack["message"]["target_system"] == 255  # answered to the header's ids
    hb.wait(lambda s: body(s)["message"]["base_mode"]["bits"] & ARMED, 5, "armed HEARTBEAT")
    listener.undeclare()
    status, err = bridge.stop()
    assert status == 0, err
    assert err.count("bad JSON on mavlink/in") == 1, err  # logged once...
    assert "3 bad JSON" in err and "Traceback" not in err  # ...and counted


def test_zenoh_client_link_sees_heartbeat_and_sets_a_parameter(
    bridge: BridgeProcess, vehicle: SitlProcess
) -> None:
    with open_connection(f"zenoh:mavlink?connect={bridge.endpoint}") as conn:
        hb = conn.wait_vehicle(10)
        assert hb.get_srcSystem() == 1 and conn.target_system == 1
        name = b"COM_DISARM_PRFLT"

        def exchange(send: Callable[[], None]) -> float:
            for _ in range(3):  # a GCS retries; the first frame may race subscriptions
                send()
                deadline = time.monotonic() + 2.0
                while time.monotonic() < deadline:
                    msg = conn.recv(0.2)
                    if msg is not None and msg.get_type() == "PARAM_VALUE" and (
                            msg.param_id == name.decode()):  # fmt: skip
                        return msg.param_value
            raise AssertionError("no PARAM_VALUE")

        before = exchange(lambda: conn.mav.param_request_read_send(1, 1, name, -1))
        target = before + 7.0
        echoed = exchange(lambda: conn.mav.param_set_send(1, 1, name, target,
                                                          M.MAV_PARAM_TYPE_REAL32))  # fmt: skip
        assert echoed == pytest.approx(target)
        assert exchange(lambda: conn.mav.param_request_read_send(1, 1, name, -1)) == (
            pytest.approx(target))  # fmt: skip


def test_two_vehicles_are_told_apart_by_key_and_liveliness(
    bridge: BridgeProcess, peer: zenoh.Session
) -> None:
    alive = Samples(peer, "mavlink/*/alive", liveliness=True)
    hbs = Samples(peer, "mavlink/*/1/HEARTBEAT")
    first, second = sitl_for(bridge, 0), sitl_for(bridge, 1)
    try:
        tokens: set[str] = set()
        alive.wait(lambda s: s.kind == zenoh.SampleKind.PUT and tokens.add(str(s.key_expr))
                   or tokens == {"mavlink/1/alive", "mavlink/2/alive"},
                   15, "both liveliness tokens")  # fmt: skip
        by_key: dict[str, int] = {}
        hbs.wait(lambda s: by_key.setdefault(str(s.key_expr), body(s)["header"]["system_id"])
                 and len(by_key) == 2, 10, "heartbeats of both vehicles")  # fmt: skip
        assert by_key == {"mavlink/1/1/HEARTBEAT": 1, "mavlink/2/1/HEARTBEAT": 2}
        # One bridge port, two vehicles: a command reaches the one it targets, not the other.
        pub = peer.declare_publisher("mavlink/in")
        matched = threading.Event()
        listener = pub.declare_matching_listener(lambda st: st.matching and matched.set())
        assert matched.wait(10) or pub.matching_status.matching
        arm = {"type": "COMMAND_LONG", "target_system": 2, "target_component": 1,
               "command": M.MAV_CMD_COMPONENT_ARM_DISARM, "param1": 1}  # fmt: skip
        pub.put(json.dumps({"message": arm}))
        armed = lambda s: bool(body(s)["message"]["base_mode"]["bits"] & ARMED)  # noqa: E731
        hbs.wait(lambda s: str(s.key_expr) == "mavlink/2/1/HEARTBEAT" and armed(s), 5,
                 "vehicle 2 armed")  # fmt: skip
        one = hbs.wait(lambda s: str(s.key_expr) == "mavlink/1/1/HEARTBEAT", 5, "vehicle 1 HB")
        assert not armed(one)
        listener.undeclare()
        second.stop()
        gone = alive.wait(lambda s: s.kind == zenoh.SampleKind.DELETE, 10, "a token withdrawn")
        assert str(gone.key_expr) == "mavlink/2/alive"
        left = {str(r.ok.key_expr) for r in peer.liveliness().get("mavlink/*/alive", timeout=5)
                if r.ok is not None}  # fmt: skip
        assert left == {"mavlink/1/alive"}
    finally:
        second.stop()
        first.stop()


def test_bad_command_lines_are_one_line_errors() -> None:
    for args, status in (
        (["--url", "bogus:1"], 2),
        (["--url", "zenoh:mavlink"], 2),
        (["--prefix", "a/*"], 2),
        (["--zenoh-listen", "nonsense"], 2),
        (["--mode", "client"], 2),
        (["--url", f"udpin:127.0.0.1:{free_udp_port()}", "--zenoh-listen", "tcp/192.0.2.1:1"], 1),
    ):
        run = subprocess.run([sys.executable, "-m", "quadlink.cli", "bridge", *args], cwd=REPO,
                             capture_output=True, text=True, timeout=30)  # fmt: skip
        assert run.returncode == status, (args, run.stderr)
        assert len(run.stderr.strip().splitlines()) == 1, run.stderr
        assert run.stderr.startswith("quadlink bridge: ") and "Traceback" not in run.stderr


def test_signing_bridge_signs_json_commands_and_never_forwards_a_key() -> None:
    """Vehicle and bridge share a key: JSON commands (built and signed by the bridge)
    are obeyed, unsigned raw frames are not, SETUP_SIGNING never crosses the bridge, and
    a keyed ``zenoh:`` client verifies the vehicle's signed frames end to end."""
    from quadlink.mavlink.codec import MavlinkCodec
    from quadlink.mavlink.signing import SigningKey

    passphrase = "bridge signing test"
    bridge = start_bridge("--alive-timeout", "2", "--signing-key", passphrase)
    vehicle = start_sitl(["--gcs", f"127.0.0.1:{bridge.udp_port}", "--api", "none",
                          "--gcs-local-port", "0", "--bind", "127.0.0.1",
                          "--signing-key", passphrase])  # fmt: skip
    peer = open_peer(bridge.endpoint)
    try:
        hb = Samples(peer, "mavlink/1/1/HEARTBEAT")
        acks = Samples(peer, "mavlink/1/1/COMMAND_ACK")
        hb.wait(lambda s: True, 10, "a verified HEARTBEAT")
        raw_in = peer.declare_publisher("mavlink/raw/in")
        unsigned = MavlinkCodec(255, 190)
        unsigned_arm = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                      1, 0, 0, 0, 0, 0, 0)  # fmt: skip
        key_frame = unsigned.encode(M.MAVLink_setup_signing_message(1, 1, [0] * 32, 0))
        for _ in range(3):
            raw_in.put(unsigned.encode(unsigned_arm))
            raw_in.put(key_frame)  # would switch signing off if it got through
        with pytest.raises(AssertionError):
            acks.wait(lambda s: True, 2, "an ACK to an unsigned command")
        pub = peer.declare_publisher("mavlink/in")
        arm = {"message": {"type": "COMMAND_LONG", "target_system": 1, "target_component": 1,
                           "command": {"type": "MAV_CMD_COMPONENT_ARM_DISARM"},
                           "confirmation": 0, "param1": 1.0, "param2": 0}}  # fmt: skip
        for _ in range(3):  # the first put may race the bridge's subscription
            pub.put(json.dumps(arm))
            try:
                ack = body(acks.wait(lambda s: True, 2, "COMMAND_ACK"))
                break
            except AssertionError:
                continue
        assert ack["message"]["result"] == {"type": "MAV_RESULT_ACCEPTED"}
        key = SigningKey.from_passphrase(passphrase)
        with open_connection(f"zenoh:mavlink?connect={bridge.endpoint}", signing_key=key) as conn:
            found = conn.wait_vehicle(10)
            assert conn.vehicle_signs and found.get_signed()
            assert found.base_mode & ARMED  # still armed: the key was never switched off
    finally:
        peer.close()
        sitl_out = vehicle.stop()
        status, err = bridge.stop()
    assert status == 0, err
    assert "3 SETUP_SIGNING dropped" in err, err
    stopped = next(line for line in sitl_out.splitlines() if line.startswith("STOPPED"))
    fields = dict(item.split("=", 1) for item in stopped.split()[1:] if "=" in item)
    # the unsigned raw ARMs reached it and were refused
    assert int(fields["unsigned_rejected"]) > 0, stopped
