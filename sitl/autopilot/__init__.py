"""The emulated autopilot: a sans-I/O state machine over the plant.

vehicle (the core: time, status, outbox, message intake), commander (arming, modes,
failsafes, detectors), navigator (what each flight mode flies), commands (COMMAND_*
dispatch and ACKs), setpoints (SET_* decoding), param_specs + parameters (the table),
services (parameters, FTP, time and ping answers), signing (key changes), missions +
mission_executor + mission_control (the mission protocol and AUTO.MISSION), messages +
telemetry (what goes out, when, from a read-only view), loops (outer loops over the inner
loop), world_vehicle (the vehicle's world), config (what is fixed for a vehicle's life),
flavours/ (the autopilot's face: PX4's or ArduCopter's heartbeat, modes, parameter names
and wording over the one core).
"""
