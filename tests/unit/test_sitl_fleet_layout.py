"""The fleet's layout, pure: PX4's multi-vehicle port numbering, system ids, grid homes.

Expected ports are PX4's (PX4-Autopilot ROMFS/px4fmu_common/init.d-posix/px4-rc.mavlink:
GCS local 18570 + i to 14550, API local 14580 + i to 14540 + i, 14549 from instance 10);
expected homes from the flat-earth relation on the WGS-84 radius, written out here.
"""

from __future__ import annotations

import math

import pytest

from quadlink.io.tcp import TcpServerSpec
from quadlink.io.udp import UdpEndpointSpec
from sitl.autopilot.config import VehicleConfig
from sitl.fleet import FleetLayout, vehicle_configs, vehicle_specs

PX4_SPECS = [UdpEndpointSpec("gcs", "0.0.0.0", 18570, ("127.0.0.1", 14550)),
             UdpEndpointSpec("api", "0.0.0.0", 14580, ("127.0.0.1", 14540))]  # fmt: skip


@pytest.mark.parametrize(("i", "gcs_local", "api_local", "api_remote"), [
    (0, 18570, 14580, 14540), (1, 18571, 14581, 14541), (9, 18579, 14589, 14549),
    (10, 18580, 14590, 14549), (99, 18669, 14679, 14549),
])  # fmt: skip
def test_ports_follow_px4s_multi_vehicle_numbering(i: int, gcs_local: int, api_local: int,
                                                   api_remote: int) -> None:  # fmt: skip
    gcs, api = vehicle_specs(PX4_SPECS, i)
    assert (gcs.bind_port, gcs.remote) == (gcs_local, ("127.0.0.1", 14550))
    assert (api.bind_port, api.remote) == (api_local, ("127.0.0.1", api_remote))


def test_ardupilot_tcp_ports_step_ten_per_vehicle_as_sitl_instances() -> None:
    """ArduPilot SITL's -I N listens on 5760 + 10 N (SERIAL0), 5762 + 10 N, 5763 + 10 N."""
    base = [TcpServerSpec(f"serial{n}", "127.0.0.1", port)
            for n, port in enumerate((5760, 5762, 5763))]  # fmt: skip
    for i in (0, 1, 7):
        ports = [s.bind_port for s in vehicle_specs(base, i) if isinstance(s, TcpServerSpec)]
        assert ports == [5760 + 10 * i, 5762 + 10 * i, 5763 + 10 * i]
    assert [s.bind_port for s in vehicle_specs([TcpServerSpec("serial0", "127.0.0.1", 0)], 5)
            ] == [0]  # fmt: skip


def test_port_zero_stays_any_port_for_every_vehicle() -> None:
    specs = [UdpEndpointSpec("gcs", "127.0.0.1", 0, ("127.0.0.1", 5000))]
    assert vehicle_specs(specs, 7)[0].bind_port == 0


def test_system_ids_count_from_the_base_and_wrap_past_254() -> None:
    layout = FleetLayout(count=300, sysid_base=1)
    assert [layout.system_id(i) for i in (0, 1, 253, 254, 299)] == [1, 2, 254, 1, 46]
    assert not layout.ids_unique
    assert FleetLayout(count=10, sysid_base=11).system_id(9) == 20


def test_homes_lie_on_the_spawn_grid() -> None:
    base = VehicleConfig(home_lat_deg=47.397742, home_lon_deg=8.545594)
    configs = vehicle_configs(base, FleetLayout(count=10, spacing_m=5.0))  # 4 columns
    radius = 6378137.0
    for i, c in enumerate(configs):
        row, col = divmod(i, 4)
        north = math.radians(c.home_lat_deg - base.home_lat_deg) * radius
        east = math.radians(c.home_lon_deg - base.home_lon_deg) * radius * math.cos(
            math.radians(base.home_lat_deg))
        assert (north, east) == (pytest.approx(5.0 * row, abs=1e-6),
                                 pytest.approx(5.0 * col, abs=1e-6))  # fmt: skip
        assert c.system_id == i + 1 and c.home_alt_m == base.home_alt_m


@pytest.mark.parametrize("kwargs", [{"count": 0}, {"count": 1001}, {"count": 2, "sysid_base": 0},
                                    {"count": 2, "spacing_m": -1.0}])  # fmt: skip
def test_bad_layouts_are_refused(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        FleetLayout(**kwargs)
