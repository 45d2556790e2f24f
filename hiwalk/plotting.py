"""matplotlib's pyplot for writing image files, loaded when a command draws: importing it takes about a second,
which a command's --help or a usage error should not pay."""

from __future__ import annotations

from types import ModuleType


def pyplot() -> ModuleType:
    """matplotlib.pyplot on the Agg backend, imported on first use."""
    import matplotlib

    matplotlib.use("Agg")  # files only; no display needed
    import matplotlib.pyplot

    return matplotlib.pyplot
