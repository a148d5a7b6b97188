"""``quadlink bench``: every speed figure of the project, each beside its baseline, in one run.

Ratios (value / baseline) are what to compare across machines and runs: both sides are
measured in the same process minutes apart, so a busy or slow machine moves both. Each
figure is the median of ``repeats`` timings. A composition root (``quadlink.apps``): it
imports the programs it measures, the SITL's and the GCS's included, lazily.
"""

from __future__ import annotations

import json
import math
import os
import re
import select
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from quadlink.cliutil import ArgumentParser, run_main
from quadlink.io.process import die_with_parent, free_udp_port
from quadlink.measure import Figure, figure, median_time

REPO = Path(__file__).resolve().parents[2]
#: Issue 17 item 4: the demo's own wall time on this project's 2-core machine, at most.
DEMO_TARGET_S = 40.0


# --- 1. in-process closed loop ------------------------------------------------------


def pure_python_closed_loop(n_steps: int) -> float:
    """The baseline: eq. 2.37 (as printed) + eq. 3.3 as a straightforward Python loop,
    no saturation, no ground, u(0) = 0: what ``paper --variant literal`` computes."""
    m, g, ixx, iyy, izz, jr = 0.5, 9.81, 0.005, 0.005, 0.01, 2.8385e-5
    k1 = k2 = k3 = 0.3729
    k4 = k5 = k6 = 5.56e-4
    b, d, arm = 2.984e-5, 3.3e-7, 0.5
    x = vx = y = vy = 0.0
    z, vz, phi, p, th, q, psi, r = 6.0, 1.0, 0.174, 1.74e-3, 0.174, 1.74e-3, 0.174, 1.74e-3
    u_z = u_phi = u_th = u_psi = 0.0
    dt = 0.001

    def st(sigma: float, integral: float, lam: float, alpha: float) -> tuple[float, float]:
        sgn = 1.0 if sigma > 0 else (-1.0 if sigma < 0 else 0.0)
        return -lam * math.sqrt(abs(sigma)) * sgn + integral, integral - alpha * sgn * dt

    for _ in range(n_steps):
        u1, u_z = st(3 * z + vz, u_z, 38.0, 1.0)
        u2, u_phi = st(3 * phi + p, u_phi, 0.5, 1.0)
        u3, u_th = st(3 * th + q, u_th, 1.0, 1.0)
        u4, u_psi = st(3 * psi + r, u_psi, 1.0, 1.0)
        odd, even = 0.5 * (u1 / b + u4 / d), 0.5 * (u1 / b - u4 / d)
        squares = (0.5 * (odd - u3 / (arm * b)), 0.5 * (even - u2 / (arm * b)),
                   0.5 * (odd + u3 / (arm * b)), 0.5 * (even + u2 / (arm * b)))  # fmt: skip
        w = [math.copysign(math.sqrt(abs(s)), s) for s in squares]
        omega_r = w[0] - w[1] + w[2] - w[3]
        cf, sf, ct, sth = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th)
        cp, sp = math.cos(psi), math.sin(psi)
        ax = (cf * sth * cp + sp * sf) * u1 / m - k1 / m * vx
        ay = (cf * sth * sp - sth * cp) * u1 / m - k2 / m * vy
        az = cf * ct * u1 / m - k3 / m * vz - g
        pd = (u2 - jr * omega_r * q - (izz - iyy) * q * r - k4 * p * p) / ixx
        qd = (u3 + jr * omega_r * p - (ixx - izz) * p * r - k5 * q * q) / iyy
        rd = (u4 - (iyy - ixx) * p * q - k6 * r * r) / izz
        x, vx, y, vy, z, vz = (
            x + dt * vx,
            vx + dt * ax,
            y + dt * vy,
            vy + dt * ay,
            z + dt * vz,
            vz + dt * az,
        )
        phi, p, th, q, psi, r = (
            phi + dt * p,
            p + dt * pd,
            th + dt * q,
            q + dt * qd,
            psi + dt * r,
            r + dt * rd,
        )
    return z


def bench_closed_loop(quick: bool, repeats: int) -> dict[str, Figure]:
    from studies.paper.paper import VARIANTS, PaperVariant, run_variant

    steps = 20_000 if quick else 150_000
    baseline_steps = 5_000 if quick else 30_000
    py_s = median_time(lambda: pure_python_closed_loop(baseline_steps), repeats)
    py_rate = baseline_steps / py_s
    out: dict[str, Figure] = {}
    for integrator in ("euler", "rk4"):
        base = VARIANTS["literal"]
        variant = replace(base, options=replace(base.options, integrator=integrator))
        run_variant(variant, duration_s=0.01)  # compile

        def run(v: PaperVariant = variant) -> None:
            run_variant(v, duration_s=steps / 1000.0)

        wall = median_time(run, repeats)
        rate = steps / wall
        out[f"closed_loop_{integrator}_steps_per_s"] = figure(
            rate, "steps/s", py_rate, "plant + HOSMC at 1 kHz vs a pure-Python loop (Euler)"
        )
        out[f"closed_loop_{integrator}_real_time_factor"] = figure(
            rate * 0.001, "x", 1000.0, "target 1000x real time (150 s flight in 0.15 s)"
        )
    return out


# --- 2. batch --------------------------------------------------------------------


def bench_batch(quick: bool, repeats: int) -> dict[str, Figure]:
    import numpy as np

    from quadlink.model import PAPER_INITIAL_STATE, PAPER_PARAMS
    from sitl.plant.batch import simulate_batch
    from studies.paper.paper import VARIANTS

    v = VARIANTS["realizable"]
    x0 = np.asarray(PAPER_INITIAL_STATE)
    out: dict[str, Figure] = {}
    single_rate = math.nan
    for n in (1, 100, 10_000):
        steps = max(20, (200_000 if not quick else 20_000) // n)
        states = np.tile(x0, (n, 1))

        def run(k: int = steps, states: Any = states, n: int = n) -> None:
            simulate_batch(states, PAPER_PARAMS.as_array(), v.gains.as_array(),
                           integrals0=np.zeros((n, 4)), bands=np.full((n, 4), 0.01), dt_s=0.001,
                           n_steps=k)  # fmt: skip

        run(2)
        rate = n * steps / median_time(run, repeats)
        if n == 1:
            single_rate = rate
        target = 10e6 if n == 10_000 else single_rate
        out[f"batch_n{n}_vehicle_steps_per_s"] = figure(
            rate,
            "vehicle-steps/s",
            target,
            "target 10 M/s" if n == 10_000 else "vs one vehicle through the same kernel",
        )
    return out


# --- 3. codec --------------------------------------------------------------------


def bench_codec(quick: bool, repeats: int) -> dict[str, Figure]:
    from quadlink.mavlink.codec import MavlinkCodec, mavlink2

    n = 2_000 if quick else 20_000
    samples = {
        "HEARTBEAT": mavlink2.MAVLink_heartbeat_message(2, 12, 81, 196608, 3, 3),
        "ATTITUDE": mavlink2.MAVLink_attitude_message(1234, 0.1, -0.2, 0.3, 0.01, 0.02, 0.03),
        "LOCAL_POSITION_NED": mavlink2.MAVLink_local_position_ned_message(
            1234, 1.0, 2.0, -3.0, 0.1, 0.2, -0.3),
        "SET_ATTITUDE_TARGET": mavlink2.MAVLink_set_attitude_target_message(
            1234, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.42),
    }  # fmt: skip
    out: dict[str, Figure] = {}
    for name, msg in samples.items():
        enc, raw_enc, dec, raw_dec = _codec_times(MavlinkCodec, mavlink2, msg, n, repeats)
        out[f"codec_encode_{name}_us"] = figure(
            enc * 1e6, "us", raw_enc * 1e6, "MavlinkCodec.encode vs msg.pack (pymavlink)"
        )
        out[f"codec_decode_{name}_us"] = figure(
            dec * 1e6, "us", raw_dec * 1e6, "MavlinkCodec.decode vs parse_buffer"
        )
    return out


def _codec_times(codec_type: Any, dialect: Any, msg: Any, n: int, repeats: int
                 ) -> tuple[float, float, float, float]:  # fmt: skip
    """Seconds per message: our encode, pymavlink's pack, our decode, pymavlink's parse."""
    codec = codec_type(1, 1)
    raw = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    parser = dialect.MAVLink(None)
    frame = codec.encode(msg)
    return (
        median_time(lambda: [codec.encode(msg) for _ in range(n)], repeats) / n,
        median_time(lambda: [msg.pack(raw) for _ in range(n)], repeats) / n,
        median_time(lambda: [codec.decode(frame) for _ in range(n)], repeats) / n,
        median_time(lambda: [parser.parse_buffer(frame) for _ in range(n)], repeats) / n,
    )


# --- 4. and 5. the SITL as a process -------------------------------------------


def _start(args: list[str]) -> tuple[subprocess.Popen[str], str]:
    proc = subprocess.Popen([sys.executable, "-m", "quadlink.cli", *args], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=die_with_parent)  # fmt: skip
    assert proc.stdout is not None
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 0.5)
        if ready:
            line = proc.stdout.readline()
            if line.startswith("READY"):
                return proc, line
            if not line:
                break
    proc.kill()
    raise RuntimeError(f"{args[0]} did not become READY: {proc.communicate()[1][-500:]}")


def warm_compile_cache() -> None:
    """Compile, in this process, every kernel the SITL and offboard processes call, so
    that they load them from numba's on-disk cache instead of compiling while timed (a
    first run in a fresh environment compiles for tens of seconds)."""
    from quadlink.offboard.controller import Estimate, OffboardController
    from quadlink.offboard.scenarios import Target
    from sitl.autopilot.vehicle import Vehicle

    Vehicle().warm_up()
    controller = OffboardController()
    estimate = Estimate(0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    _ = controller.update(estimate, Target(0.0, 0.0, 2.0, 0.0), 0.004).quaternion


def _takeoff_frames() -> list[bytes]:
    """COMMAND_LONG arm, then NAV_TAKEOFF, as a GCS (255/190) sends them to vehicle 1."""
    from quadlink.mavlink.codec import MavlinkCodec
    from quadlink.mavlink.codec import mavlink2 as m

    gcs = MavlinkCodec(255, 190)
    nan = math.nan
    return [gcs.encode(m.MAVLink_command_long_message(1, 1, cmd, 0, p1, *[nan] * 6))
            for cmd, p1 in ((m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0), (m.MAV_CMD_NAV_TAKEOFF, nan))]


def _landed_state(datagrams: Sequence[bytes]) -> int | None:
    """EXTENDED_SYS_STATE.landed_state of the last such message among ``datagrams``."""
    from quadlink.mavlink.codec import MavlinkCodec

    codec = MavlinkCodec(255, 190)
    state = None
    for data in datagrams:
        for msg in codec.decode(data):
            if msg.get_type() == "EXTENDED_SYS_STATE":
                state = msg.landed_state
    return state


def _free_run(sim_s: float, fly: bool) -> tuple[float, float, int | None]:
    """(simulated s per wall s, messages/s the GCS side got, last landed_state)."""
    from collections import deque

    from quadlink.mavlink.codec import count_frames

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # a GCS that reads and drops
    sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)  # what 100x real time sends
    sink.bind(("127.0.0.1", 0))
    sink.setblocking(False)
    port = sink.getsockname()[1]
    proc, ready = _start(["sitl", "--speedup", "max", "--duration", str(sim_s), "--gcs",
                          f"127.0.0.1:{port}", "--api", "none", "--gcs-local-port", "0",
                          "--bind", "127.0.0.1"])  # fmt: skip
    # Timed from READY to the STOPPED line: the simulation's wall time. Interpreter
    # teardown after it (~0.2 s with numba loaded) is not simulation, and it was half
    # the wall time of a --quick run.
    assert proc.stdout is not None
    started = time.perf_counter()
    if fly:  # arm and take off at once: the vehicle climbs to 2.5 m and holds (Hold)
        vehicle_port = int(re.search(r"gcs=(\d+)", ready).group(1))  # type: ignore[union-attr]
        for frame in _takeoff_frames():
            sink.sendto(frame, ("127.0.0.1", vehicle_port))
    wall = math.nan
    received = 0
    last: deque[bytes] = deque(maxlen=200)
    stopped_line = ""
    while proc.poll() is None:
        watched: list[Any] = [sink, proc.stdout]
        ready_fds, _, _ = select.select(watched, [], [], 0.05)
        try:
            while True:
                data = sink.recv(65536)
                last.append(data)
                received += count_frames(data)  # a datagram may carry several
        except BlockingIOError:
            pass
        if proc.stdout in ready_fds and not stopped_line:
            line = proc.stdout.readline()
            if line.startswith("STOPPED"):
                wall = time.perf_counter() - started
                stopped_line = line
    if not stopped_line:
        wall = time.perf_counter() - started
    out_text = stopped_line + proc.communicate()[0]
    sink.close()
    match = re.search(r"t_sim=([\d.]+)", out_text)
    t_sim = float(match.group(1)) if match else sim_s
    return t_sim / wall, received / wall, _landed_state(last)


def bench_sitl_free_running(quick: bool) -> dict[str, Figure]:
    """The SITL free-running with default telemetry to one GCS: flying (armed, taken
    off, holding: the target) and disarmed on the ground (no control loops run)."""
    from quadlink.mavlink.codec import mavlink2 as m

    warm_compile_cache()
    sim_s = 20.0 if quick else 60.0
    flying, flying_msgs, landed_state = _free_run(sim_s, fly=True)
    if landed_state != m.MAV_LANDED_STATE_IN_AIR:
        raise RuntimeError(f"the vehicle did not fly (landed_state {landed_state})")
    disarmed, disarmed_msgs, _ = _free_run(sim_s, fly=False)
    return {
        "sitl_free_running_flying_real_time_factor": figure(
            flying, "x", 100.0, "armed, took off, holding at 2.5 m; default telemetry to a GCS, "
            "--speedup max; target 100x"),
        "sitl_free_running_flying_messages_per_s": figure(
            flying_msgs, "msg/s", math.nan, "telemetry messages the GCS side received"),
        "sitl_free_running_real_time_factor": figure(
            disarmed, "x", 100.0, "disarmed on the ground, default telemetry, --speedup max"),
        "sitl_free_running_messages_per_s": figure(
            disarmed_msgs, "msg/s", math.nan, "telemetry messages the GCS side received"),
    }  # fmt: skip


#: The lockstep loop's datagrams: SET_ATTITUDE_TARGET (39-byte payload + 12 of MAVLink 2
#: framing) out; back, the step's telemetry, which the SITL packs into one datagram:
#: ATTITUDE and LOCAL_POSITION_NED (28-byte payloads + 12 each) on every step (the
#: slower streams ride along on some steps only).
PING_BYTES = 51
PONG_BYTES = 80


def _pingpong_server(port_file: str) -> None:
    """Child side of the UDP floor: answer each datagram with one of ``PONG_BYTES``, as the
    lockstep SITL answers a setpoint with one datagram of the step's telemetry."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    Path(port_file).write_text(str(sock.getsockname()[1]))
    reply = bytes(PONG_BYTES)
    while True:
        data, addr = sock.recvfrom(2048)
        if data == b"stop":
            return
        sock.sendto(reply, addr)


def bench_udp_floor(n: int) -> tuple[float, float, float]:
    """Round trips/s, p50 and p99 (us) of a bare ping-pong between two Python processes
    with the lockstep loop's datagrams: SET_ATTITUDE_TARGET (51 B) out, one datagram of
    ATTITUDE + LOCAL_POSITION_NED (80 B) back, as the SITL packs a step's telemetry."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        port_file = os.path.join(tmp, "port")
        child = subprocess.Popen([sys.executable, "-c",
                                  f"from quadlink.apps.bench import _pingpong_server; "
                                  f"_pingpong_server({port_file!r})"], cwd=REPO,
                                 preexec_fn=die_with_parent)  # fmt: skip
        try:
            deadline = time.monotonic() + 30
            while not os.path.exists(port_file) or not Path(port_file).read_text():
                if time.monotonic() > deadline or child.poll() is not None:
                    raise RuntimeError("ping-pong server did not start")
                time.sleep(0.01)
            port = int(Path(port_file).read_text())
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.connect(("127.0.0.1", port))
            sock.settimeout(2.0)
            ping = bytes(PING_BYTES)
            rtts = []
            started = time.perf_counter()
            for _ in range(n):
                t0 = time.perf_counter()
                sock.send(ping)
                sock.recv(2048)
                rtts.append(time.perf_counter() - t0)
            wall = time.perf_counter() - started
            sock.send(b"stop")
            sock.close()
        finally:
            child.wait(timeout=10)
    rtts.sort()
    return n / wall, rtts[len(rtts) // 2] * 1e6, rtts[int(len(rtts) * 0.99)] * 1e6


#: Rounds of the lockstep bench (a ping-pong, a flight, a ping-pong each): the figures are
#: the rounds' medians. One round's ratio swung 0.17-0.40 within ten minutes on this
#: 2-core machine (where the two processes land on the cores, and whether one of them
#: sleeps between steps, moves a whole round); the median of alternated rounds does not.
LOCKSTEP_ROUNDS_QUICK = 3
LOCKSTEP_ROUNDS = 5


def _lockstep_flight(quick: bool) -> dict[str, Any]:
    """One ``quadlink offboard`` hover (no flags) against a fresh ``quadlink sitl
    --lockstep`` with both its links: the program's --json summary."""
    api = free_udp_port()
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    sitl, _ = _start(["sitl", "--lockstep", "--api", f"127.0.0.1:{api}", "--gcs",
                      f"127.0.0.1:{gcs.getsockname()[1]}", "--api-local-port", "0",
                      "--gcs-local-port", "0", "--bind", "127.0.0.1"])  # fmt: skip
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "quadlink.cli", "offboard", "--url", f"udpin:127.0.0.1:{api}",
             "--scenario", "hover", "--duration", "20" if quick else "60", "--json"],
            cwd=REPO, capture_output=True, text=True, timeout=600, preexec_fn=die_with_parent,
        )  # fmt: skip
    finally:
        sitl.terminate()
        sitl.communicate(timeout=10)
        gcs.close()
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr.strip().splitlines()[-1])
    if "vehicle runs lockstep" not in proc.stderr:
        raise RuntimeError("offboard did not find the vehicle's lockstep (QL_LOCKSTEP_US)")
    flight: dict[str, Any] = json.loads(proc.stdout)
    return flight


def bench_lockstep_loop(quick: bool) -> dict[str, Figure]:
    """The lockstep loop as users run it: ``quadlink sitl --lockstep`` with both its links
    (the GCS link's port bound by a socket that reads nothing: a sender pays the same
    whoever listens) and ``quadlink offboard`` with no flags (it reads QL_LOCKSTEP_US and
    flies one setpoint per step), beside a bare two-process UDP ping-pong in the same run.

    Each round is a ping-pong, a flight and a ping-pong; the round's baseline is the faster
    ping-pong (a load that comes or goes mid-round must not make the floor look slower
    than the machine offers). Every figure is the median over the rounds, and the ratio
    the median of the rounds' own ratios."""
    warm_compile_cache()
    floor_n = 5_000 if quick else 20_000
    rounds = []
    for _ in range(LOCKSTEP_ROUNDS_QUICK if quick else LOCKSTEP_ROUNDS):
        before = bench_udp_floor(floor_n)
        flight = _lockstep_flight(quick)
        rounds.append((flight, max(before, bench_udp_floor(floor_n))))

    def per_round(get: Callable[[dict[str, Any], tuple[float, float, float]], float],
                  ) -> list[float]:  # fmt: skip
        return [get(flight, floor) for flight, floor in rounds]

    def median_figure(values: list[float], baselines: list[float], ratios: list[float],
                      unit: str, note: str) -> Figure:  # fmt: skip
        fig = figure(statistics.median(values), unit, statistics.median(baselines), note)
        fig["ratio"] = statistics.median(ratios)
        fig["rounds"] = [round(r, 3) for r in ratios]
        return fig

    rates = per_round(lambda f, fl: f["steps_per_s"])
    floor_rates = per_round(lambda f, fl: fl[0])
    p50s = per_round(lambda f, fl: f["loop_interval_us"]["p50"])
    floor_p50s = per_round(lambda f, fl: fl[1])
    p99s = per_round(lambda f, fl: f["loop_interval_us"]["p99"])
    floor_p99s = per_round(lambda f, fl: fl[2])
    n = len(rounds)
    return {
        "lockstep_steps_per_s": median_figure(
            rates, floor_rates, [rates[i] / floor_rates[i] for i in range(n)], "steps/s",
            "quadlink sitl --lockstep (both links) + quadlink offboard (no flags) vs a bare "
            "UDP ping-pong (51 B out, one 80 B datagram back, as the SITL packs a step's "
            f"telemetry), same run: medians of {n} rounds (ping-pong, flight, ping-pong; the "
            "faster ping-pong each round's baseline), ratio the median of the rounds' "
            "ratios, each in 'rounds'; issue 17's target: ratio >= 0.25"),
        "lockstep_steps_per_s_at_p50": median_figure(
            [1e6 / v for v in p50s], [1e6 / v for v in floor_p50s],
            [floor_p50s[i] / p50s[i] for i in range(n)], "steps/s",
            "the same two loops' rates at their median round trips: steadier than the means "
            "on a shared machine, where a few stalled steps move a whole run's mean"),
        "lockstep_round_trip_p50_us": median_figure(
            p50s, floor_p50s, [p50s[i] / floor_p50s[i] for i in range(n)], "us",
            "setpoint to setpoint"),
        "lockstep_round_trip_p99_us": median_figure(
            p99s, floor_p99s, [p99s[i] / floor_p99s[i] for i in range(n)], "us",
            "setpoint to setpoint"),
        "lockstep_real_time_factor": figure(
            statistics.median(per_round(lambda f, fl: f["real_time_factor"])), "x", math.nan,
            "simulated s per wall s at 4 ms per step"),
        "lockstep_offboard_cpu_us_per_step": figure(
            statistics.median(per_round(lambda f, fl: f["cpu_us_per_step"])), "us", math.nan,
            "quadlink offboard's CPU time over its flight loop per setpoint (its busy wait "
            "for the step's answer included): the figure a shared machine distorts least"),
    }  # fmt: skip


# --- 6. bridge and 7. GCS, from their own packages --------------------------------


def bench_bridge(quick: bool) -> dict[str, Figure]:
    from quadlink.bridge.bench import bench_bridge as run

    result = run(duration_s=1.0 if quick else 3.0)
    return {name: {**fig, "note": "Zenoh bridge vs direct UDP (see docs/zenoh.md)"}
            for name, fig in result["figures"].items()}  # fmt: skip


def bench_demo(quick: bool) -> dict[str, Figure]:
    """``quadlink demo --headless`` as a user runs it (the SITL in lockstep, the paper and
    the waypoint flights, the log, the plots, the summary): its own wall time."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run([sys.executable, "-m", "quadlink.cli", "demo", "--headless",
                               "--out", os.path.join(tmp, "demo")], cwd=REPO,
                              capture_output=True, text=True, timeout=600,
                              preexec_fn=die_with_parent)  # fmt: skip
    match = re.search(r"demo (PASSED|FAILED) in ([\d.]+) s wall", proc.stdout)
    if match is None or match.group(1) != "PASSED":
        last = (proc.stderr.strip().splitlines() or ["no verdict"])[-1]
        raise RuntimeError(f"the demo did not pass: {last}")
    return {"demo_wall_s": figure(float(match.group(2)), "s", DEMO_TARGET_S,
                                  "quadlink demo --headless, the time it prints; issue 17's "
                                  "target: at most 40 s (ratio <= 1)")}  # fmt: skip


SECTIONS: dict[str, Callable[[bool, int], dict[str, Figure]]] = {
    "closed_loop": bench_closed_loop,
    "batch": bench_batch,
    "codec": bench_codec,
    "sitl": lambda quick, _repeats: bench_sitl_free_running(quick),
    "lockstep": lambda quick, _repeats: bench_lockstep_loop(quick),
    "bridge": lambda quick, _repeats: bench_bridge(quick),
    "robustness": lambda quick, _repeats: _bench_robustness(quick),
    "sitl_users": lambda quick, _repeats: bench_sitl_as_users_run_it(quick),
    "demo": lambda quick, _repeats: bench_demo(quick),
    "fleet": lambda quick, _repeats: _bench_fleet(quick),
}


def _bench_fleet(quick: bool) -> dict[str, Figure]:
    """``--count 100`` at real time (quadlink/apps/fleet_bench.py; docs/benchmarks.md)."""
    from quadlink.apps.fleet_bench import bench_fleet

    return bench_fleet(quick)


def bench_sitl_as_users_run_it(quick: bool) -> dict[str, Figure]:
    """The SITL as users run it: --speedup max with both default links and real listeners
    (a parsing pymavlink GCS, a reader on the API link), flying; frames packed per
    datagram (the default) against --no-pack, alternated in the same run."""
    from quadlink.apps.measure_free_running import compare_packing

    warm_compile_cache()
    result = compare_packing(2 if quick else 3, 2.0 if quick else 3.0)
    return {"sitl_users_real_time_factor": figure(
        float(result["packed_real_time_factor"]), "x",  # type: ignore[arg-type]
        float(result["unpacked_real_time_factor"]),  # type: ignore[arg-type]
        "both default links with real listeners, flying, --speedup max; baseline: the same "
        "with --no-pack (one frame per datagram), alternated; issue 17's target 100x")}


def _bench_robustness(quick: bool) -> dict[str, Figure]:
    from studies.robustness.bench import bench_robustness

    return bench_robustness(quick)


def _optional_gcs() -> None:
    try:
        from gcs.bench import bench_gcs
    except ImportError:
        return

    def run(quick: bool, _repeats: int) -> dict[str, Figure]:
        from sitl.autopilot.telemetry import DEFAULT_RATES_HZ

        return bench_gcs(quick, vehicle_rate_msg_per_s=sum(DEFAULT_RATES_HZ.values()))

    SECTIONS["gcs"] = run


def _fmt(value: float) -> str:
    if not math.isfinite(value):
        return "-"
    return f"{value:,.0f}" if abs(value) >= 100 else f"{value:.3g}"


def main(argv: Sequence[str] | None = None) -> int:
    return run_main("quadlink bench", lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    _optional_gcs()
    p = ArgumentParser(prog="quadlink bench", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="shorter runs (a minute or so)")
    p.add_argument("--json", action="store_true", help='print {"figures": {...}} as JSON')
    p.add_argument("--only", action="append", choices=sorted(SECTIONS),
                   help="run only these sections (repeatable)")  # fmt: skip
    p.add_argument("--repeats", type=int, default=3, help="timings per in-process figure")
    args = p.parse_args(argv)
    figures: dict[str, Figure] = {}
    failures: dict[str, str] = {}
    for name in args.only or list(SECTIONS):
        try:
            figures.update(SECTIONS[name](args.quick, max(1, args.repeats)))
        except Exception as exc:  # noqa: BLE001 - one broken section must not hide the rest
            failures[name] = f"{type(exc).__name__}: {exc}"
            print(f"quadlink bench: {name} failed: {failures[name]}", file=sys.stderr)
    if args.json:
        print(json.dumps({"figures": figures, "failed": failures}, indent=2))
    else:
        width = max((len(k) for k in figures), default=10)
        print(f"{'figure':<{width}}  {'value':>14}  {'unit':<16} {'baseline':>14}  {'ratio':>8}")
        for name, f in figures.items():
            print(f"{name:<{width}}  {_fmt(f['value']):>14}  {f['unit']:<16} "
                  f"{_fmt(f['baseline']):>14}  {_fmt(f['ratio']):>8}")  # fmt: skip
    return 1 if failures else 0
