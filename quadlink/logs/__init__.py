"""Flight logs: record (``recorder``), read (``tlogfile``), plot and export (``plot``),
replay (``replay``). The ``.tlog`` writer itself is :mod:`quadlink.mavlink.tlog`."""
