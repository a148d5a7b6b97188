"""The paper's own studies: `quadlink paper` (its Fig. 4-11 and metrics) and `quadlink sweep`.

They run the plant and the HOSMC in one compiled loop (``sitl.plant``) and never touch MAVLink.
"""
