"""The words hiwalk-deploy's options take besides file names: the operator's sources (`--command`), the shipped
gamepad mappings (`--gamepad-mapping`), the excitation signals (`--excite`), declared where its command line
reads them without loading numpy or pydantic."""

from __future__ import annotations

from importlib.resources import files

OPERATOR_SOURCES = ("keyboard", "gamepad")  # --command values an operator drives: the schedule waits for them
GAMEPADS = files("hiwalk.deploy") / "gamepads"
DEFAULT_MAPPING = "logitech-f710"
SIGNALS = ("multisine", "chirp")  # --excite
EXCITATION_S = 60.0  # --excite-time: of the signal, fades included


def shipped_mappings() -> list[str]:
    """The names of the mapping files shipped with hiwalk."""
    return sorted(p.name.removesuffix(".yaml") for p in GAMEPADS.iterdir() if p.name.endswith(".yaml"))
