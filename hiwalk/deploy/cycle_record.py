"""What the deploy loop records each cycle: the telemetry columns, declared once with how a cycle gives each.

`COLUMNS` names every column of the run folder's cycle rows with its width (one value, one per joint, one per
policy action, or a fixed count), its dtype and its value for one `Cycle`; `cycle_fields` gives the shapes the
run log preallocates and `cycle_row` the row the loop records, both from that table. Enum-valued columns are
indices into STATES, MODES and TRIP_CAUSES, which meta.json lists.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from operator import attrgetter
from typing import Any

import numpy as np

from hiwalk.deploy.clock import Tick
from hiwalk.deploy.cycle_times import Spans
from hiwalk.deploy.safety import FilterReport, SafeCommand, Trip, TripCause
from hiwalk.deploy.state_machine import State
from hiwalk.hal.bus import JointState
from hiwalk.hal.bus_stats import BusStats
from hiwalk.hal.command_frames import COMMAND_MODES, JointCommand
from hiwalk.hal.imu_frames import ImuSample
from hiwalk.hal.protocol import Mode

STATES = tuple(State)
MODES = COMMAND_MODES  # a telemetry row records its command's mode by index here
TRIP_CAUSES = (None, *TripCause)  # index 0: no trip


@dataclass(frozen=True)
class Decision:
    """What one cycle decided: the command, what the filter did, and the policy's part when walking."""

    command: SafeCommand
    report: FilterReport | None = None
    action: np.ndarray | None = None
    velocity: np.ndarray | None = None  # the velocity command the policy saw
    inference: float | None = None  # s


# The report columns of a command the filter did not see (not MIT): no joint limited, no torque estimate.
NO_REPORT = FilterReport(False, False, False, math.nan)  # type: ignore[arg-type]


@dataclass(slots=True)
class Cycle:
    """Everything one cycle's row is made of."""

    elapsed: float  # s since the session started
    state: State
    trip: Trip | None
    tick: Tick
    joints: JointState
    imu: ImuSample | None
    decision: Decision
    report: FilterReport  # the decision's, or NO_REPORT where the command was not filtered (not MIT)
    command: JointCommand  # the decision's, as sent
    spans: Spans  # the stopwatch's, taken when the command is out
    tilt: float
    bus: BusStats


@dataclass(frozen=True)
class Column:
    """One telemetry column: `width` None (one value), "joints", "actions" or a count; its value in a cycle, a
    function of the Cycle or the path of a Cycle attribute ("joints.position")."""

    width: str | int | None
    dtype: Any
    value: Callable[[Cycle], Any] | str


def _or_nan(value: Any) -> Any:
    return math.nan if value is None else value


def _target(cycle: Cycle) -> Any:
    command = cycle.command
    return command.position if command.mode is Mode.MIT else math.nan


COLUMNS: dict[str, Column] = {
    "time": Column(None, np.float64, "elapsed"),
    "state": Column(None, np.int8, lambda c: STATES.index(c.state)),
    "mode": Column(None, np.int8, lambda c: MODES.index(c.command.mode)),
    "trip": Column(None, np.int8, lambda c: TRIP_CAUSES.index(c.trip.cause if c.trip is not None else None)),
    "lateness": Column(None, np.float32, "tick.lateness"),
    "missed": Column(None, np.bool_, "tick.missed"),
    "work": Column(None, np.float32, "spans.work"),  # replies in -> command ready
    "request": Column(None, np.float32, "spans.request"),
    "send": Column(None, np.float32, "spans.send"),
    "receive": Column(None, np.float32, "spans.receive"),
    "warm": Column(None, np.float32, "spans.warm"),  # nan: not warmed
    "inference": Column(None, np.float32, lambda c: _or_nan(c.decision.inference)),
    "position": Column("joints", np.float32, "joints.position"),
    "velocity": Column("joints", np.float32, "joints.velocity"),
    "torque": Column("joints", np.float32, "joints.torque"),
    "temperature": Column("joints", np.float32, "joints.temperature"),
    "age": Column("joints", np.float32, "joints.age_s"),
    "target": Column("joints", np.float32, _target),
    "torque_estimate": Column("joints", np.float32, "report.torque_estimate"),
    "fault": Column("joints", np.int16, "joints.fault"),
    "position_clamped": Column("joints", np.bool_, "report.position_clamped"),
    "rate_limited": Column("joints", np.bool_, "report.rate_limited"),
    "effort_limited": Column("joints", np.bool_, "report.effort_limited"),
    "action": Column("actions", np.float32, lambda c: _or_nan(c.decision.action)),
    "command": Column(3, np.float32, lambda c: _or_nan(c.decision.velocity)),
    "imu_quaternion": Column(4, np.float32, lambda c: _or_nan(c.imu and c.imu.quaternion)),
    "imu_gyro": Column(3, np.float32, lambda c: _or_nan(c.imu and c.imu.gyro)),
    "tilt": Column(None, np.float32, "tilt"),
    "lost": Column(None, np.int32, "bus.lost"),
    "late": Column(None, np.int32, "bus.late"),
    "rejected": Column(None, np.int32, "bus.rejected"),
    "implausible": Column(None, np.int32, "bus.implausible"),
}
# The row is built every cycle before the next tick: every attribute path in one attrgetter call (C, no Python
# call per column), then the columns that compute their value.
_PATHS = tuple(name for name, column in COLUMNS.items() if isinstance(column.value, str))
_READ_PATHS = attrgetter(*(COLUMNS[name].value for name in _PATHS))
_COMPUTED = tuple((name, column.value) for name, column in COLUMNS.items() if not isinstance(column.value, str))


def cycle_fields(joints: int, actions: int) -> dict[str, tuple[tuple[int, ...], Any]]:
    """Each column's shape in a row and dtype, for `joints` joints and `actions` policy actions."""
    widths: dict[str | int | None, tuple[int, ...]] = {None: (), "joints": (joints,), "actions": (actions,)}
    return {name: (widths[column.width] if column.width in widths else (int(column.width),), column.dtype)
            for name, column in COLUMNS.items()}


def cycle_row(cycle: Cycle) -> dict[str, Any]:
    """One cycle's row, a value for every column."""
    row = dict(zip(_PATHS, _READ_PATHS(cycle), strict=True))
    for name, value in _COMPUTED:
        row[name] = value(cycle)
    return row
