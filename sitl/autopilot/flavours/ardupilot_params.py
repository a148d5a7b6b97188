"""ArduCopter's parameter face: the names, units and encoding ArduPilot users know.

The vehicle core reads its settings by the PX4 names it was written with
(``MPC_TKO_SPEED`` in m/s, ``RTL_RETURN_ALT`` in m, ...). The ArduPilot flavour shows a
table of ArduCopter names in ArduCopter's units (cm, cm/s, centidegrees) instead, and
each core setting the flavour has a counterpart for is read through it (``ALIASES``):
one stored value, two names. What ArduCopter has no counterpart for keeps a fixed value
(``FIXED``), and quadlink's own ``QL_*`` parameters (gains, facts) stay as they are.

Values travel C-cast, as ArduPilot sends them: an integer parameter's value, not its
bits, in PARAM_VALUE's float (contract §2.7; ``Flavour.ARDUPILOT.encode_param``).

Sources: ArduCopter/Parameters.cpp, libraries/AC_WPNav/AC_WPNav.cpp,
libraries/GCS_MAVLink/GCS_Common.cpp (SRn_ stream groups), ArduCopter/events.cpp
(FS_GCS_ENABLE), ardupilot.org Copter parameter list.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

from quadlink.mavlink.flavours import Flavour
from sitl.autopilot.config import M, VehicleConfig
from sitl.autopilot.param_specs import vehicle_parameter_specs
from sitl.autopilot.parameters import INT32, ParameterTable, ParamSpec
from sitl.autopilot.telemetry import DEFAULT_RATES_HZ

#: ArduPilot's serial ports that carry MAVLink in SITL: SERIAL0..2 (tcp 5760, 5762, 5763).
STREAM_PORTS = (0, 1, 2)


@dataclass(frozen=True, slots=True)
class Alias:
    """A core setting read through an ArduCopter parameter: ``to_core(value)``."""

    public: str
    to_core: Callable[[float], float]


def _scale(factor: float) -> Callable[[float], float]:
    return lambda value: value * factor


#: FS_GCS_ENABLE -> the core's NAV_DLL_ACT (0 off, 2 Return, 3 Land). ArduCopter:
#: 1 RTL, 2 RTL (continue in AUTO), 3 SmartRTL or RTL, 4 SmartRTL or LAND, 5 LAND,
#: 6 DO_LAND_START or RTL, 7 BRAKE or LAND (Parameters.cpp FS_GCS_ENABLE); SmartRTL,
#: AUTO and BRAKE fall back as ArduCopter does when they cannot run: RTL or LAND.
FS_GCS_TO_CORE = {0: 0, 1: 2, 2: 2, 3: 2, 4: 3, 5: 3, 6: 2, 7: 3}

#: Core name -> the ArduCopter parameter it is read through.
ALIASES: Mapping[str, Alias] = {
    "MPC_TKO_SPEED": Alias("WPNAV_SPEED_UP", _scale(0.01)),
    "MPC_LAND_SPEED": Alias("LAND_SPEED", _scale(0.01)),
    "RTL_RETURN_ALT": Alias("RTL_ALT", _scale(0.01)),
    "MPC_XY_VEL_MAX": Alias("WPNAV_SPEED", _scale(0.01)),
    "MPC_TILTMAX_AIR": Alias("ANGLE_MAX", _scale(0.01)),
    "MPC_XY_P": Alias("PSC_POSXY_P", float),
    "MPC_XY_VEL_P_ACC": Alias("PSC_VELXY_P", float),
    "MPC_XY_VEL_I_ACC": Alias("PSC_VELXY_I", float),
    "NAV_DLL_ACT": Alias("FS_GCS_ENABLE", lambda v: float(FS_GCS_TO_CORE.get(int(v), 0))),
    "COM_DL_LOSS_T": Alias("FS_GCS_TIMEOUT", float),
    "COM_DISARM_PRFLT": Alias("DISARM_DELAY", float),
    "MPC_THR_HOVER": Alias("MOT_THST_HOVER", float),
    "MAV_SYS_ID": Alias("SYSID_THISMAV", float),
    # The mission executor's defaults (docs/missions.md, "switching the rules on").
    "NAV_ACC_RAD": Alias("WPNAV_RADIUS", _scale(0.01)),
    "MPC_XY_CRUISE": Alias("WPNAV_SPEED", _scale(0.01)),
}

#: Core settings ArduCopter has no parameter for, at the value that makes the core fly
#: as ArduCopter does.
FIXED: Mapping[str, float] = {
    # LAND disarms once the land detector has seen the ground for LAND_DETECTOR_TRIGGER_SEC
    # (1 s, ArduCopter/land_detector.cpp); the core's detector is the plant's contact.
    "COM_DISARM_LAND": 1.0,
    # ArduCopter has no offboard-loss action: GUIDED keeps its last target, and the
    # flavour's GUID_TIMEOUT levels an attitude target (flavours/ardupilot.py).
    "COM_OF_LOSS_T": math.inf,
    "COM_OBL_RC_ACT": 5.0,
    # A user takeoff needs its altitude in param7: the default is never flown.
    "MIS_TAKEOFF_ALT": 2.5,
    "SYS_FAILURE_EN": 0.0,
}

#: SRn_ groups -> the streamed messages each governs (GCS_Common.cpp / Copter
#: GCS_Mavlink.cpp STREAM_* lists, restricted to the messages this vehicle sends).
STREAM_GROUPS: Mapping[str, tuple[int, ...]] = {
    "RAW_SENS": (M.MAVLINK_MSG_ID_HIGHRES_IMU,),
    "EXT_STAT": (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT),
    "RC_CHAN": (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,),
    "POSITION": (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    "EXTRA1": (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION),
    "EXTRA2": (M.MAVLINK_MSG_ID_VFR_HUD,),
    "EXTRA3": (M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_BATTERY_STATUS,
               M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE),
}  # fmt: skip

#: REQUEST_DATA_STREAM's stream_id (common.xml MAV_DATA_STREAM) -> SRn_ group.
DATA_STREAM_GROUPS: Mapping[int, str] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: "RAW_SENS",
    M.MAV_DATA_STREAM_EXTENDED_STATUS: "EXT_STAT",
    M.MAV_DATA_STREAM_RC_CHANNELS: "RC_CHAN",
    M.MAV_DATA_STREAM_POSITION: "POSITION",
    M.MAV_DATA_STREAM_EXTRA1: "EXTRA1",
    M.MAV_DATA_STREAM_EXTRA2: "EXTRA2",
    M.MAV_DATA_STREAM_EXTRA3: "EXTRA3",
}

#: SRn_ values are whole Hz, at most 50 (ArduPilot's stream-rate parameter range).
MAX_STREAM_HZ = 50


def stream_param(port: int, group: str) -> str:
    return f"SR{port}_{group}"


def ardupilot_parameter_specs(config: VehicleConfig) -> list[ParamSpec]:
    """The ArduCopter-named table: its own parameters, the counterparts of the core's
    settings (defaults: the core's own values, in ArduCopter's units), ``QL_*`` as is."""
    core = {spec.name: spec for spec in vehicle_parameter_specs(config)}
    outer = config.outer
    specs = [
        ParamSpec("SYSID_THISMAV", config.system_id, "MAVLink system id of this vehicle",
                  INT32, 1, 255, read_only=True),
        ParamSpec("FRAME_CLASS", 1, "Frame class: 1 Quad", INT32, 0, 20, read_only=True),
        ParamSpec("FRAME_TYPE", 1, "Frame type: 1 X", INT32, 0, 20, read_only=True),
        ParamSpec("ARMING_CHECK", 1, "Pre-arm checks: 0 none, 1 all (bitmask)", INT32,
                  0, 2**20),
        ParamSpec("DISARM_DELAY", core["COM_DISARM_PRFLT"].default,
                  "Disarm after this long landed and not taking off (0: never)", INT32, 0,
                  127, unit="s"),
        ParamSpec("GUID_OPTIONS", 0, "Guided options: bit 3 (8) SET_ATTITUDE_TARGET thrust "
                  "is thrust, not a climb rate", INT32, 0, 2**16),
        ParamSpec("GUID_TIMEOUT", 3.0, "Guided attitude/velocity target timeout, then level "
                  "and hold altitude", minimum=0.1, maximum=5.0, unit="s"),
        ParamSpec("WPNAV_SPEED", outer.max_speed_xy_m_s * 100.0, "Horizontal speed limit",
                  minimum=20.0, maximum=2000.0, unit="cm/s"),
        ParamSpec("WPNAV_RADIUS", 200.0, "Mission waypoint acceptance radius (ArduCopter "
                  "default)", minimum=5.0, maximum=1000.0, unit="cm"),
        ParamSpec("WPNAV_SPEED_UP", outer.climb_speed_m_s * 100.0,
                  "Climb speed (takeoff, GUIDED climb-rate demand 1.0)", minimum=10.0,
                  maximum=500.0, unit="cm/s"),
        ParamSpec("WPNAV_SPEED_DN", outer.descent_speed_m_s * 100.0,
                  "Descent speed (GUIDED climb-rate demand 0.0)", minimum=10.0,
                  maximum=500.0, unit="cm/s"),
        ParamSpec("LAND_SPEED", round(core["MPC_LAND_SPEED"].default * 100.0),
                  "Final descent speed of LAND and RTL", INT32, 30, 200, unit="cm/s"),
        ParamSpec("RTL_ALT", 1500, "RTL return altitude above home (ArduCopter default)",
                  INT32, 30, 300000, unit="cm"),
        ParamSpec("RTL_LOIT_TIME", 5000, "RTL: hover above home this long before landing",
                  INT32, 0, 60000, unit="ms"),
        ParamSpec("ANGLE_MAX", round(math.degrees(outer.max_tilt_rad) * 100.0),
                  "Lean angle limit", INT32, 1000, 8000, unit="cdeg"),
        ParamSpec("PSC_POSXY_P", outer.pos_p_per_s, "Position loop P", minimum=0.0,
                  maximum=5.0),
        ParamSpec("PSC_VELXY_P", outer.vel_p_per_s, "Velocity loop P", minimum=0.0,
                  maximum=10.0),
        ParamSpec("PSC_VELXY_I", outer.vel_i_per_s2, "Velocity loop I", minimum=0.0,
                  maximum=60.0),
        ParamSpec("MOT_THST_HOVER", core["MPC_THR_HOVER"].default,
                  "Hover thrust, normalised (read-only: from the model)", read_only=True),
        ParamSpec("FS_GCS_ENABLE", 0, "GCS failsafe: 0 off 1 RTL 2 RTL 3 SmartRTL/RTL "
                  "4 SmartRTL/LAND 5 LAND 6 RTL 7 BRAKE/LAND", INT32, 0, 7),
        ParamSpec("FS_GCS_TIMEOUT", 5.0, "GCS failsafe timeout (GCS heartbeats)",
                  minimum=2.0, maximum=120.0, unit="s"),
    ]  # fmt: skip
    for port in STREAM_PORTS:
        for group, msg_ids in STREAM_GROUPS.items():
            # SERIAL0 streams what the core streams by default; the others start silent.
            rate = min(MAX_STREAM_HZ, round(DEFAULT_RATES_HZ[msg_ids[0]])) if port == 0 else 0
            specs.append(ParamSpec(stream_param(port, group), rate,
                                   f"Stream rate of the {group} group on SERIAL{port}",
                                   INT32, 0, MAX_STREAM_HZ, unit="Hz"))  # fmt: skip
    taken = {spec.name for spec in specs}
    own = [spec for spec in core.values() if spec.name.startswith("QL_")
           and not spec.name.startswith("QL_SR_")]  # fmt: skip
    return specs + [spec for spec in own if spec.name not in taken]


class ArduPilotParameters(ParameterTable):
    """The ArduCopter-named table; the core's names read through ``ALIASES``/``FIXED``.

    Observers hear the core's name with the core's value when an aliased parameter
    changes (``WPNAV_SPEED`` 300 -> ``MPC_XY_VEL_MAX`` 3.0), the public name otherwise."""

    def __init__(self, specs: Iterable[ParamSpec]) -> None:
        super().__init__(specs)
        self._public_to_core: dict[str, list[str]] = {}
        for core, alias in ALIASES.items():
            self._public_to_core.setdefault(alias.public, []).append(core)

    def __getitem__(self, name: str) -> float:
        alias = ALIASES.get(name)
        if alias is not None:
            return alias.to_core(super().__getitem__(alias.public))
        fixed = FIXED.get(name)
        if fixed is not None:
            return fixed
        return super().__getitem__(name)

    def observe(self, callback: Callable[[str, float], None]) -> None:
        def translated(name: str, value: float) -> None:
            cores = self._public_to_core.get(name)
            if cores is None:
                callback(name, value)
            for core in cores or ():
                callback(core, ALIASES[core].to_core(value))

        super().observe(translated)

    def encode_wire(self, value: float, param_type: int) -> float:
        return Flavour.ARDUPILOT.encode_param(value, param_type)

    def decode_wire(self, wire: float, param_type: int) -> float:
        return Flavour.ARDUPILOT.decode_param(wire, param_type)
