"""Named worlds, the TOML format and the command-line forms; bad input is one clear line."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl.world import (
    WORLD_NAMES,
    WorldError,
    load_world,
    named_world,
    parse_wind,
    with_constant_wind,
    world_from_arg,
)

SUITE = ("calm", "actuator_lag", "const_wind", "light_turb", "mod_turb_gust", "payload_30",
         "noisy_sensors", "motor2_80", "latency_50ms", "lipschitz_probe")  # fmt: skip


def test_the_suite_has_exactly_the_issue_names() -> None:
    assert WORLD_NAMES == SUITE
    for name in SUITE:
        assert named_world(name).name == name
        assert world_from_arg(name) == named_world(name)


def test_named_worlds_carry_the_reference_values() -> None:
    assert named_world("const_wind").wind.mean_ned_m_s == (4.0, 0.0, 0.0)
    gusty = named_world("mod_turb_gust").wind
    assert gusty.turbulence == "moderate" and gusty.gust is not None
    assert (gusty.gust.start_s, gusty.gust.build_up_s) == (10.0, 1.0)
    assert named_world("motor2_80").actuators.fault_rotor == 2
    assert named_world("latency_50ms").latency.setpoint_s == 0.05
    assert named_world("payload_30").mismatch.mass_scale == 1.3
    assert named_world("noisy_sensors").sensors.enabled


def test_toml_world_starts_from_a_base(tmp_path: Path) -> None:
    path = tmp_path / "gusty.toml"
    path.write_text(
        'base = "const_wind"\n[wind]\nturbulence = "light"\n'
        "[wind.gust]\namplitude_ned_m_s = [0.0, 0.0, 2.0]\n"
        "[actuators]\ntau_up_s = 0.01\ntau_down_s = 0.02\n[probe]\namplitude_m_s2 = 0.7\n"
    )
    world = world_from_arg(str(path))
    assert world.name == "gusty"
    assert world.wind.mean_ned_m_s == (4.0, 0.0, 0.0)
    assert world.wind.gust is not None and world.wind.gust.amplitude_ned_m_s == (0.0, 0.0, 2.0)
    assert world.actuators.tau_down_s == 0.02 and world.probe.amplitude_m_s2 == 0.7


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[wind]\nspeed = 3\n", "unknown key 'speed' in [wind]"),
        ('[wind]\nturbulence = "hurricane"\n', "wind.turbulence must be one of"),
        ("[actuators]\ntau_up_s = -1\n", "actuators.tau_up_s must be a number >= 0"),
        ("[actuators]\nfault_rotor = 5\n", "fault_rotor must be 0 (none) or 1..4"),
        ('base = "stormy"\n', "unknown world 'stormy'"),
        ("[wind\n", "world file"),
        ("[wind]\nmean_ned_m_s = [1, 2]\n", "three numbers"),
        ("colour = 1\n", "unknown key 'colour'"),
    ],
)
def test_bad_toml_is_one_line(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(WorldError) as info:
        load_world(path)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_bad_names_and_paths_are_one_line(tmp_path: Path) -> None:
    for text in ("stormy", str(tmp_path / "missing.toml")):
        with pytest.raises(WorldError) as info:
            world_from_arg(text)
        assert "\n" not in str(info.value)


def test_constant_wind_shorthand() -> None:
    world = with_constant_wind(named_world("noisy_sensors"), parse_wind("1,-2,0.5"))
    assert world.wind.mean_ned_m_s == (1.0, -2.0, 0.5) and world.sensors.enabled
    with pytest.raises(WorldError, match="three numbers"):
        parse_wind("1,2")


def test_telemetry_delay_line_releases_in_order_after_the_delay() -> None:
    from sitl.world import DelayLine

    line: DelayLine[str] = DelayLine(named_world("latency_50ms").latency.setpoint_s)
    line.push(0.0, "a")
    line.push(0.01, "b")
    assert line.pop_due(0.049) == []
    assert line.pop_due(0.05) == ["a"]
    assert line.pop_due(1.0) == ["b"] and len(line) == 0


def test_the_toml_example_in_docs_loads(tmp_path: Path) -> None:
    import re

    doc = (Path(__file__).resolve().parents[2] / "docs" / "world.md").read_text()
    example = re.search(r"```toml\n(.*?)```", doc, re.S)
    assert example is not None
    path = tmp_path / "example.toml"
    path.write_text(example.group(1))
    world = load_world(path)
    assert world.probe.lipschitz_m_s3 == pytest.approx(1.1 * 2.0, rel=1e-3)  # 1.1 alpha K_m
