"""MAVLink shared by the SITL vehicle, the offboard program and the GCS, sans I/O.

pymavlink's generated ``common`` dialect is the codec (:mod:`.dialect`, MAVLink 2 chosen
once); this package adds the wrapper around it (:mod:`.codec`), the autopilots' mode
tables (:mod:`.px4_modes`, :mod:`.ardupilot_modes`) and conventions (:mod:`.flavours`),
and the one client core (:mod:`.client`).
"""
