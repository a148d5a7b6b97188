"""Third-party peers the interoperability tests need: missing is a failure, never a skip.

scripts/test.sh installs every one of them; a run without one must not look green.
"""

from __future__ import annotations

import importlib
from types import ModuleType


def require(module: str, how: str) -> ModuleType:
    """Import ``module`` or fail the run with how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ImportError(f"the interoperability tests need {module}: {how}") from exc
