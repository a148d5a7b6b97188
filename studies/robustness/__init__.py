"""``quadlink robustness``: Monte Carlo of the hover-hold task over worlds x controllers.

- ``seeds``: the common random numbers (run i of world w, whatever the controller);
- ``engine``: chunks of runs, executed in-process or on a Dask cluster;
- ``summary``: per-run metrics -> success rate and percentiles (the JSON's ``scenarios``);
- ``cli``: the command; ``plots``, ``chatter`` and ``bench`` the rest of issue 13.
"""
