"""The SITL's CPU per lockstep step, in process: a real ``Runner`` with both default links
on real UDP sockets (the GCS link's NORMAL streams included), driven one SET_ATTITUDE_TARGET
datagram at a time as ``quadlink offboard`` drives it (ATTITUDE and LOCAL_POSITION_NED at
the lockstep rate on the API link, a hover on a small altitude loop).

CPU per step = ``time.process_time`` around ``Runner._handle_datagram`` (decode, the
vehicle's step, telemetry, framing, the sends), over STEPS steps after a climb; the
runner's busy-poll for the next datagram is not in it (it waits on the client). Prints
one JSON line: mean, median and 25th percentile µs per step, and digests of every byte
each link sent and of the final state, so two trees can be compared for identical
output. Run it alternately in two trees (the machine is shared):

    PYTHONPATH=. python scripts/sitl_lockstep_cpu.py 5000 [--tilt]
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import socket
import sys
import time

from quadlink.frames import euler_to_quaternion
from quadlink.io.udp import UdpEndpointSpec
from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.dialect import mavlink2 as M
from quadlink.model import VZ, Z
from sitl.autopilot.config import VehicleConfig
from sitl.autopilot.vehicle import Vehicle
from sitl.runner import Runner, RunnerConfig

#: What ``quadlink offboard`` asks for on a lockstep vehicle (``program.connect``): Hz.
OFFBOARD_RATES_HZ = ((M.MAVLINK_MSG_ID_ATTITUDE, 250.0),
                     (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 250.0),
                     (M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 10.0))  # fmt: skip
PERIOD_S = 0.004
HOVER_M = 2.5


def _socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    return sock


async def measure(steps: int, tilt: bool) -> dict[str, object]:
    vehicle = Vehicle(VehicleConfig(lockstep_period_s=PERIOD_S, onboard_links=("api",)))
    vehicle.params.set("COM_DISARM_PRFLT", 0.0, force=True)
    vehicle.warm_up()
    vehicle.advance_to(vehicle.dt_s)
    vehicle.drain()
    api, gcs = _socket(), _socket()
    runner = Runner(vehicle, [UdpEndpointSpec("gcs", "127.0.0.1", 0, gcs.getsockname()),
                              UdpEndpointSpec("api", "127.0.0.1", 0, api.getsockname())],
                    RunnerConfig(lockstep=True))  # fmt: skip
    await runner.open()
    for msg_id, rate_hz in OFFBOARD_RATES_HZ:
        vehicle.streams.set_rate_hz(msg_id, rate_hz, vehicle.now_s, link="api")
    client = M.MAVLink(None, srcSystem=245, srcComponent=191)
    q = list(euler_to_quaternion(0.02, -0.03, 0.7)) if tilt else [1.0, 0.0, 0.0, 0.0]
    hover = vehicle.config.quad.hover_thrust_n / vehicle.config.quad.max_thrust_n
    digests = {"api": hashlib.sha256(), "gcs": hashlib.sha256()}
    integral = 0.0

    def read_all() -> None:
        for name, sock in (("api", api), ("gcs", gcs)):
            while True:
                try:
                    digests[name].update(sock.recv(65536))
                except BlockingIOError:
                    break

    def setpoint(step: int) -> bytes:
        nonlocal integral
        error = HOVER_M - float(vehicle.estimate[Z])
        integral += error * PERIOD_S
        thrust = hover * (1 + 0.3 * error - 0.4 * float(vehicle.estimate[VZ]) + 0.05 * integral)
        thrust = max(0.0, min(1.0, thrust)) if vehicle.armed else 0.0
        msg = M.MAVLink_set_attitude_target_message(step * 4, 1, 1, 7, q, 0.0, 0.0, 0.0, thrust)
        return bytes(msg.pack(client))

    n = 0
    for _ in range(150):  # setpoints streaming before OFFBOARD, disarmed
        runner._handle_datagram("api", setpoint(n))
        n += 1
        read_all()
    vehicle.commander.arm(force=True)
    vehicle.request_mode(modes.OFFBOARD)
    for _ in range(1500):  # the climb
        runner._handle_datagram("api", setpoint(n))
        n += 1
        read_all()
    per_step = []
    for _ in range(steps):
        data = setpoint(n)
        n += 1
        t0 = time.process_time()
        runner._handle_datagram("api", data)
        per_step.append(time.process_time() - t0)
        read_all()
    runner.close()
    per_step.sort()
    return {
        "us_per_step": sum(per_step) / steps * 1e6,
        "median_us": per_step[steps // 2] * 1e6,
        "p25_us": per_step[steps // 4] * 1e6,
        "steps": steps,
        "api_bytes": digests["api"].hexdigest()[:12],
        "gcs_bytes": digests["gcs"].hexdigest()[:12],
        "state": hashlib.sha256(vehicle.truth_state.tobytes()).hexdigest()[:12],
        "frames_sent": runner.counters().sent,
    }


if __name__ == "__main__":
    count = int(sys.argv[1]) if len(sys.argv) > 1 and sys.argv[1].isdigit() else 5000
    print(json.dumps(asyncio.run(measure(count, "--tilt" in sys.argv))))
