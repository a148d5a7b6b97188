"""Studies: programs that compose the simulation layer (sitl) and the core (quadlink).

A study may import ``quadlink`` and ``sitl``; never ``gcs`` or ``textual``.
"""
