"""The hooks a face offers the vehicle core, with the PX4 behaviour as their defaults."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.codec import MavlinkMessage
from sitl.autopilot.mission_executor import PX4_EXECUTION, ExecutionRules
from sitl.autopilot.missions import PX4_RULES, MissionRules
from sitl.autopilot.parameters import ParameterTable
from sitl.autopilot.telemetry import PX4_NORMAL_RATES_HZ, PX4_ONBOARD_RATES_HZ

if TYPE_CHECKING:
    from sitl.autopilot.commands import Command
    from sitl.autopilot.setpoints import AttitudeSetpoint, PositionSetpoint
    from sitl.autopilot.vehicle import Vehicle


class AutopilotFace:
    """Every hook answers "the core's way" (None, False, the text unchanged): a face
    overrides only what its autopilot does differently."""

    name = "px4"
    #: The core's OFFBOARD loss failsafe (COM_OF_LOSS_T / COM_OBL_RC_ACT) applies.
    watches_offboard_loss = True

    def __init__(self, vehicle: Vehicle) -> None:
        self.v = vehicle

    def parameter_table(self) -> ParameterTable | None:
        """The table clients see; None: the core's own (PX4 names, bytewise)."""
        return None

    def start(self) -> None:
        """Once the core is built (its streams, its rooms)."""

    def link_rates(self, link: str) -> Mapping[int, float]:
        """The default stream rates of ``link`` (PX4: the mode of its mavlink instance,
        ``VehicleConfig.onboard_links``)."""
        onboard = link in self.v.config.onboard_links
        return PX4_ONBOARD_RATES_HZ if onboard else PX4_NORMAL_RATES_HZ

    def links_named(self) -> None:
        """The runner named the links (``Vehicle.name_links``): each has its schedule."""

    def mission_rules(self) -> tuple[MissionRules, ExecutionRules]:
        """How the mission protocol and its flight behave (docs/missions.md)."""
        return PX4_RULES, PX4_EXECUTION

    def handlers(self) -> dict[str, Callable[[MavlinkMessage, str], None]]:
        """Extra message handlers (merged over the core's)."""
        return {}

    def heartbeat(self) -> MavlinkMessage | None:
        """The HEARTBEAT to send; None: the core's PX4 one."""
        return None

    def version(self) -> tuple[int, int] | None:
        """(capabilities, flight_sw_version) of AUTOPILOT_VERSION; None: the core's."""
        return None

    def on_set_mode(self, msg: MavlinkMessage, link: str) -> bool:
        """Handle a SET_MODE already addressed to us; False: the core's way."""
        return False

    def execute(self, cmd: Command) -> tuple[int, list[MavlinkMessage]] | None:
        """Run a command the face treats its own way: (MAV_RESULT, messages after the
        ACK); None: the core runs it."""
        return None

    def take_setpoint(self, kind: str, setpoint: AttitudeSetpoint | PositionSetpoint) -> bool:
        """A valid SET_* setpoint: True if the face dealt with it (flown or refused)."""
        return False

    def mode_changed(self, previous: modes.Px4Mode, mode: modes.Px4Mode) -> str | None:
        """The core's mode changed: the STATUSTEXT that announces it (None: none)."""
        return f"Mode: {mode.name}"

    def check_timers(self) -> None:
        """Once per physics step, after the commander's timers."""

    def rtl_loiter_s(self) -> float:
        """How long a return hovers above home before it lands (PX4: at once)."""
        return 0.0

    def reword(self, text: str) -> str | None:
        """A core STATUSTEXT in the autopilot's words (None: the autopilot says nothing)."""
        return text
