"""The plant numerics: the paper's quadrotor model (eq. 2.21-2.37) as compiled kernels.

dynamics (the equations of motion, Euler/RK4, the ground), mixer (U1..U4 <-> rotor speeds,
saturation), quadrotor (one vehicle's state and step), closed_loop (plant + HOSMC in one
compiled loop, the paper's Fig. 3), batch (the same kernels over N vehicles). No MAVLink,
no clocks: the emulated autopilot (``sitl.autopilot``) and the studies build on this.
"""
