"""hiwalk-play's command sequence: `vx,vy,wz@seconds` segments, read from the command line."""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Segment:
    command: tuple[float, float, float]
    seconds: float


def parse_commands(text: str) -> list[Segment]:
    """'0.4,0,0@5;0,0,0.5@5' -> segments; raises argparse.ArgumentTypeError naming the bad segment."""
    segments = []
    for part in (p.strip() for p in text.split(";")):
        if not part:
            continue
        values, at, seconds = part.partition("@")
        try:
            command = tuple(float(v) for v in values.split(","))
            duration = float(seconds)
        except ValueError:
            command, duration = (), math.nan
        if not at or len(command) != 3 or not all(map(math.isfinite, command)) or not duration > 0 \
                or not math.isfinite(duration):
            raise argparse.ArgumentTypeError(f"segment {part!r}: expected vx,vy,wz@seconds (e.g. 0.4,0,0@5)")
        segments.append(Segment(command, duration))  # type: ignore[arg-type]
    if not segments:
        raise argparse.ArgumentTypeError(f"expected vx,vy,wz@seconds segments separated by ';', got {text!r}")
    return segments



