"""The motors' state checked before any of them moves: no fault latched (a latched command timeout only with
--clear-timeouts, which acknowledges it) and none hotter than the safety limit."""

from __future__ import annotations

from collections.abc import Mapping

from hiwalk.hal.bus import MotorInfo
from hiwalk.hal.protocol import Fault


def latched_timeouts(infos: Mapping[str, MotorInfo]) -> list[str]:
    """The joints whose motor reports a latched command timeout (the last session's end, docs/hal.md)."""
    return [name for name, info in infos.items() if info.fault == Fault.COMMUNICATION_TIMEOUT]


def motor_refusal(infos: Mapping[str, MotorInfo], max_temperature_c: float, *, clear_timeouts: bool) -> str | None:
    """Why the probed motors must not move (one line), or None."""
    faulted = [f"{name}: {info.fault_text}" for name, info in infos.items() if info.fault]
    latched = latched_timeouts(infos)
    if faulted and not (clear_timeouts and len(latched) == len(faulted)):
        if len(latched) == len(faulted):
            return (f"motor faults before start: command timeout (0x15) latched in {', '.join(latched)} (the last "
                    "session's end, docs/hal.md): run again with --clear-timeouts (a STOP, zero torque, "
                    "acknowledges it)")
        return (f"motor faults before start: {'; '.join(faulted)}; clear them (power-cycle or reboot the motors) "
                "before deploying")
    hot = [f"{name} {info.temperature:.1f} C" for name, info in infos.items() if info.temperature > max_temperature_c]
    if hot:
        return f"motors over {max_temperature_c:g} C before start: {', '.join(hot)}"
    return None
