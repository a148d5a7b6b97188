"""The offboard program's pure core: scenarios and the HOSMC altitude/position loops.

Everything here is a function of explicit state and time passed in; the MAVLink side
(connection, handshake, streaming) is kept apart so a test can fly the loop in-process.
"""
