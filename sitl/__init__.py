"""The simulated vehicle: the paper's quadrotor plant inside an emulated PX4-style autopilot."""
