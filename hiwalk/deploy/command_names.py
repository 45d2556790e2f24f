"""The words `--command` and `--gamepad-mapping` take besides file names: the operator's sources and the
shipped gamepad mappings, declared where hiwalk-deploy's command line reads them without loading numpy or
pydantic."""

from __future__ import annotations

from importlib.resources import files

OPERATOR_SOURCES = ("keyboard", "gamepad")  # --command values an operator drives: the schedule waits for them
GAMEPADS = files("hiwalk.deploy") / "gamepads"
DEFAULT_MAPPING = "logitech-f710"


def shipped_mappings() -> list[str]:
    """The names of the mapping files shipped with hiwalk."""
    return sorted(p.name.removesuffix(".yaml") for p in GAMEPADS.iterdir() if p.name.endswith(".yaml"))
