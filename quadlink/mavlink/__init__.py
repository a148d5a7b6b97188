"""MAVLink link layer shared by the SITL vehicle, the offboard program and the GCS.

pymavlink's generated ``common`` dialect is the codec; this package adds the sans-I/O
wrapper around it (:mod:`.codec`) and PX4's flight-mode encoding (:mod:`.px4_modes`).
"""
