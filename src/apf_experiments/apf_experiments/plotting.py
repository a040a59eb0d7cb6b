"""matplotlib for the experiments' figures: the non-interactive Agg backend, selected once.

Every plotting module of this package gets ``pyplot`` from :func:`pyplot`, so a figure never opens
a window and the backend is chosen in one place, before the first figure.
"""

from __future__ import annotations

from types import ModuleType

import matplotlib

_BACKEND = 'Agg'


def pyplot() -> ModuleType:
    """``matplotlib.pyplot`` on the Agg backend (selected on the first call)."""
    if matplotlib.get_backend().lower() != _BACKEND.lower():
        matplotlib.use(_BACKEND)
    import matplotlib.pyplot as plt  # noqa: PLC0415 (only after the backend is chosen)

    return plt
