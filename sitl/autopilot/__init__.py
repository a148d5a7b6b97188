"""The emulated autopilot: a sans-I/O state machine over the plant.

vehicle (the core: time, outbox, message intake), commander (arming, modes, failsafes,
detectors), navigator (what each flight mode flies), commands (COMMAND_* dispatch and
ACKs), setpoints (SET_* decoding), param_specs + parameters (the table), services
(parameters, FTP, time and ping answers), signing (key changes), messages + telemetry
(what goes out, when, from a read-only view), loops (outer loops over the inner loop),
world_vehicle (the vehicle's world), config (what is fixed for a vehicle's life).
"""
