"""Shared test set-up.

- Every test process speaks MAVLink 2 (pymavlink reads MAVLINK20 at import).
- Every process a test starts dies with the test process, however that ends (a killed
  run included): each ``subprocess.Popen`` without a ``preexec_fn`` of its own gets
  ``quadlink.io.process.die_with_parent`` (the kernel's parent-death signal), so no
  SITL, proxy or bridge is left holding ports after a CI job is cut short.
"""

from __future__ import annotations

import os
import subprocess
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from quadlink.io.process import die_with_parent  # noqa: E402

_popen_init = subprocess.Popen.__init__


def _popen_dying_with_the_tests(self: subprocess.Popen[Any], *args: Any, **kwargs: Any) -> None:
    kwargs.setdefault("preexec_fn", die_with_parent)
    _popen_init(self, *args, **kwargs)


subprocess.Popen.__init__ = _popen_dying_with_the_tests  # type: ignore[method-assign]
