"""quadlink: a quadrotor over MAVLink: SITL vehicle, HOSMC offboard control, GCS, Zenoh bridge.

``quadlink`` is the shared core (physical parameters, frames, the super-twisting
controller, the MAVLink link layer, the command line). ``sitl`` and ``gcs`` build on it
and never import each other.
"""

__version__ = "0.1.0"
