"""What is fixed for one vehicle's life, what it sends out, and the constants its rooms share."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

from quadlink.control.hosmc import HosmcGains, actuator_limited_gains
from quadlink.control.pid import CONTROLLER_NAMES
from quadlink.mavlink import px4_modes as modes
from quadlink.mavlink.codec import MavlinkMessage, mavlink2
from quadlink.model import PAPER_PARAMS, QuadParams
from sitl import world as worldlib
from sitl.autopilot.loops import OuterLoopGains
from sitl.plant.quadrotor import ModelOptions

M = mavlink2
#: PX4's force-arm/disarm magic number in COMPONENT_ARM_DISARM param2 (MAVSDK kill/QGC force).
FORCE_MAGIC = (21196.0, 2989.0)
#: Read-only parameter that tells clients the vehicle runs lockstep and its period, µs
#: (0: free-running), so they need no flag; a real PX4 has no such parameter.
LOCKSTEP_PARAM = "QL_LOCKSTEP_US"
#: Vendor command that advances a lockstep vehicle: param1 = simulated seconds (NaN or 0:
#: one lockstep period). MAV_CMD_USER_1 is reserved for such vendor use in common.xml.
MAV_CMD_LOCKSTEP_STEP = M.MAV_CMD_USER_1
#: Repeats of a state-changing command inside this window are retries: re-ACKed, not re-run.
DUPLICATE_WINDOW_S = 1.0
#: Ground contact counts as landed below this vertical speed (land detector), m/s.
LANDED_MAX_VZ_M_S = 0.3
#: MANUAL_CONTROL input older than this counts as centred sticks (PX4 COM_RC_LOSS_T 0.5 s).
STICK_TIMEOUT_S = 0.5
#: Frames refused by signing are announced in a STATUSTEXT at most this often (simulated s),
#: so a flood of unsigned frames cannot flood the links with notices.
SIGNING_NOTICE_PERIOD_S = 5.0

SEV_CRITICAL = M.MAV_SEVERITY_CRITICAL
SEV_WARNING = M.MAV_SEVERITY_WARNING
SEV_NOTICE = M.MAV_SEVERITY_NOTICE
SEV_INFO = M.MAV_SEVERITY_INFO

#: Modes this vehicle can fly. PX4 multicopter MANUAL is attitude-stabilised as well.
SUPPORTED_MODES = (
    modes.MANUAL, modes.STABILIZED, modes.ALTCTL, modes.POSCTL, modes.OFFBOARD,
    modes.AUTO_TAKEOFF, modes.AUTO_LOITER, modes.AUTO_LAND, modes.AUTO_RTL, modes.AUTO_MISSION,
)  # fmt: skip

#: COM_OBL_RC_ACT values (PX4 failsafe.cpp fromOffboardLossActParam).
OFFBOARD_LOSS_ACTIONS: dict[int, str] = {
    0: "Position", 1: "Altitude", 2: "Stabilized", 3: "Return", 4: "Land", 5: "Hold",
    6: "Terminate", 7: "Disarm",
}  # fmt: skip
#: NAV_DLL_ACT values (PX4 commander_params.c: 0 Disabled, 1 Hold, 2 Return, 3 Land,
#: 5 Terminate, 6 Disarm; 4 is unused there and flies Hold here).
GCS_LOSS_ACTIONS: dict[int, str] = {
    0: "None", 1: "Hold", 2: "Return", 3: "Land", 4: "Hold", 5: "Terminate", 6: "Disarm",
}  # fmt: skip


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """Everything fixed for one vehicle's life."""

    system_id: int = 1
    component_id: int = M.MAV_COMP_ID_AUTOPILOT1
    physics_rate_hz: float = 1000.0
    """Plant and inner-loop rate; also the fastest any stream can go."""
    quad: QuadParams = PAPER_PARAMS
    model: ModelOptions = field(default_factory=ModelOptions)
    gains: HosmcGains = field(default_factory=lambda: actuator_limited_gains(PAPER_PARAMS))
    """Table I with U_M at the rotors' limits (anti-windup; see actuator_limited_gains)."""
    outer: OuterLoopGains = field(default_factory=OuterLoopGains)
    initial_state: tuple[float, ...] | None = None
    """Paper-frame 12-state to start from; None: at rest on the ground at home."""
    hold_until_armed: bool = False
    """Freeze the plant at ``initial_state`` until the first arming, so a run from the
    paper's initial conditions (eq. 3.17, in the air) starts when the controller does."""
    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    """Home on the ground, AMSL; defaults are PX4 SITL's (Zurich)."""
    lockstep_period_s: float | None = None
    """None: time is the runner's clock. Else physics advances this much per received
    SET_ATTITUDE_TARGET / SET_POSITION_TARGET_LOCAL_NED (see docs/sitl.md)."""
    boot_unix_time_s: float = 0.0
    """Wall-clock time at simulated t = 0 (SYSTEM_TIME.time_unix_usec)."""
    world: worldlib.World | None = None
    """The world the vehicle flies in (``sitl.world``); None: calm."""
    world_seed: int = 0
    """Seed of the world's random streams (turbulence, sensor noise): same seed, same run."""
    controller: str = "hosmc"
    """Inner loop: 'hosmc' (the paper's) or 'pid' (the PX4-style baseline)."""
    autopilot: str = "px4"
    """The autopilot's face (``sitl.autopilot.flavours``): 'px4' or 'ardupilot'
    (ArduCopter's heartbeat, modes, parameters and GUIDED); same plant and loops."""
    onboard_links: tuple[str, ...] = ("api",)
    """Links (the runner's names) PX4 would start in MAVLINK_MODE_ONBOARD (``mavlink start
    -m onboard``: the API link, ROMFS px4-rc.mavlink); every other link is NORMAL's, a
    GCS's. ``quadlink sitl --out-mode onboard`` adds the ``--out`` links (a logger)."""

    def __post_init__(self) -> None:
        if not 1 <= self.system_id <= 254:
            raise ValueError("system id must be 1..254 (255 is the GCS convention)")
        if not self.physics_rate_hz >= 50.0:
            raise ValueError("physics rate must be at least 50 Hz")
        if self.controller not in CONTROLLER_NAMES:
            raise ValueError(f"controller must be one of {sorted(CONTROLLER_NAMES)}")
        if self.autopilot not in ("px4", "ardupilot"):
            raise ValueError("autopilot must be 'px4' or 'ardupilot'")


@dataclass(frozen=True, slots=True)
class SigningChange:
    """An accepted SETUP_SIGNING, for the runner to apply to every link's codec."""

    key: bytes | None
    """The new 32-byte key; None: signing off (the all-zero key)."""
    initial_timestamp: int
    """The sender's signing timestamp: ours becomes at least this."""


class Outgoing(NamedTuple):
    """A message to send, to every link (``link`` None) or back on the one it came from.

    A named tuple rather than a frozen dataclass: one is made per message sent, and a
    frozen dataclass's __init__ costs three times as much."""

    message: MavlinkMessage
    link: str | None = None


