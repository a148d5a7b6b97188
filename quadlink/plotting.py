"""matplotlib set up once for every quadlink figure: files only, no display.

The plots (``quadlink plot``, the robustness study, the paper's figures, the sweep) are
written to PNG files, often on a machine with no display; the Agg backend needs none.
matplotlib is imported on first use: it costs about half a second that commands without
figures should not pay.
"""

from __future__ import annotations

from types import ModuleType


def pyplot() -> ModuleType:
    """``matplotlib.pyplot`` on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
