"""The bridge benchmark runs, in the shape ``quadlink bench`` expects, and loses nothing."""

from __future__ import annotations

import math

import pytest

from quadlink.bridge.bench import bench_bridge


@pytest.mark.timeout(60)
def test_bench_reports_figures_and_forwards_every_paced_frame() -> None:
    result = bench_bridge(rate_hz=500.0, duration_s=0.5, burst=500, rounds=3)
    figures = result["figures"]
    for name in ("bridge_json_latency_p50", "bridge_json_latency_p99", "bridge_raw_latency_p50",
                 "bridge_added_latency_p50", "bridge_json_throughput", "bridge_raw_throughput",
                 "bridge_delivered_at_rate", "bridge_cpu_per_msg"):  # fmt: skip
        fig = figures[name]
        assert set(fig) == {"value", "unit", "baseline", "ratio"}
        assert math.isfinite(fig["value"]) and math.isfinite(fig["baseline"]), (name, fig)
    assert figures["bridge_delivered_at_rate"]["value"] == 250  # every frame, once
    notes = result["notes"]
    assert notes["burst_delivered_json"] == notes["burst_delivered_direct"] == 500  # every burst
    assert len(notes["burst_rates_json"]) == len(notes["burst_rates_direct"]) == 3
    # A process cannot forward a message in less than a microsecond of CPU, nor take 10 ms.
    assert 1.0 < figures["bridge_cpu_per_msg"]["value"] < 10_000.0
    p50, p99 = (
        figures["bridge_json_latency_p50"]["value"],
        figures["bridge_json_latency_p99"]["value"],
    )
    assert 0 < p50 <= p99 < 1000  # milliseconds: a stuck pipeline would show seconds or nothing
    assert figures["bridge_json_throughput"]["value"] > 500
