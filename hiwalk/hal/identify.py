"""Identify, then move: what each motor said to the start-up probe, and whether robot.yaml lets it move.

`MotorBus.probe` sends the queries and feeds every frame it reads to `Identification.feed`; `refusals()`
then gives one sentence per motor that must not be enabled: silent, answering in a layout no decoder knows,
running HighTorque's older protocol, reporting a firmware older than robot.yaml's table needs or a motor
model other than robot.yaml's. A motor that answers state requests but reports no firmware version or model
is refused too, unless the operator accepts unidentified motors (`accept_unidentified`).

Only replies on this table's int16 reply ids identify a motor of this protocol; the older protocol's answer
comes on other ids (see protocol.older_version_answer), which is how the two are told apart.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hiwalk.hal.protocol import (
    DataType,
    FirmwareTable,
    FrameKind,
    ProtocolError,
    ReportedModel,
    Version,
    VersionItem,
    decode_acknowledgement,
    decode_model_reply,
    decode_reply,
    decode_version_reply,
    frame_kind,
    older_version_answer,
    parse_id,
)
from hiwalk.robot import Robot

OLDER_PROTOCOL = "HighTorque's older protocol (SDK 3.3.6: int16 ids 0x08000 | id, every mode from BRAKE one code lower)"
OVERRIDE_OPTION = "--accept-unidentified-motors"


@dataclass
class MotorReport:
    """What one motor said during the probe."""

    joint: str
    port: str
    motor_id: int
    expected_model: str
    answered_state: bool = False  # a state reply in this table's layout (the bus decodes those)
    versions: dict[VersionItem, Version] = field(default_factory=dict)
    model: ReportedModel | None = None
    undecoded: list[str] = field(default_factory=list)  # its frames no decoder accepted, as "id 0x..: hex"
    older_version: Version | None = None  # it answered the older protocol's version query

    @property
    def who(self) -> str:
        return f"{self.joint} ({self.port} id {self.motor_id})"

    @property
    def complete(self) -> bool:
        return self.answered_state and self.model is not None and len(self.versions) == 2

    @property
    def heard(self) -> bool:
        return self.answered_state or bool(self.versions or self.model or self.undecoded)

    @property
    def missing(self) -> list[str]:
        return [what for what, present in (("firmware version", VersionItem.FIRMWARE in self.versions),
                                           ("motor model", self.model is not None)) if not present]


class Identification:
    def __init__(self, robot: Robot, table: FirmwareTable) -> None:
        self.table = table
        self.reports = [MotorReport(j.name, j.motor.port, j.motor.id, j.motor.model.name) for j in robot.joints]
        self._index = {(r.port, r.motor_id): i for i, r in enumerate(self.reports)}

    def report(self, port: str, motor_id: int) -> MotorReport | None:
        i = self._index.get((port, motor_id))
        return None if i is None else self.reports[i]

    def feed(self, port: str, arbitration_id: int, data: bytes) -> None:
        """One frame read on `port`; frames from motors robot.yaml does not list there are ignored."""
        try:
            frame = parse_id(arbitration_id)
        except ProtocolError:
            return  # not a motor id at all (another device on the bus)
        report = self.report(port, frame.sender)
        if report is None:
            return
        if frame.is_command or frame.dtype is DataType.ONE_TO_MANY_INT16 or frame.mit or frame.one_to_many:
            older = older_version_answer(arbitration_id, data)
            if older is not None:
                report.older_version = older[1]
            return  # otherwise a command from another host, none of the probe's business
        try:
            kind = frame_kind(arbitration_id, data)
            if kind is FrameKind.VERSION_REPLY and frame.dtype is DataType.INT16:
                reply = decode_version_reply(arbitration_id, data)
                report.versions[reply.item] = reply.version
            elif kind is FrameKind.MODEL_REPLY and frame.dtype is DataType.INT16:
                report.model = decode_model_reply(arbitration_id, data)[1]
            elif kind is FrameKind.ACKNOWLEDGEMENT:
                decode_acknowledgement(arbitration_id, data)
            else:
                decode_reply(arbitration_id, data, table=self.table)
        except ProtocolError as error:
            report.undecoded.append(f"id 0x{arbitration_id:05X}: {bytes(data).hex(' ') or 'no data'} ({error})")

    def refusal(self, report: MotorReport, *, accept_unidentified: bool) -> str | None:
        """Why this motor must not move, in a clause that names it; None when it may or stays silent."""
        table, who = self.table, report.who
        if not report.answered_state and report.older_version is not None:
            return (f"{who} answers only {OLDER_PROTOCOL}, firmware {report.older_version}; robot.yaml's "
                    f"{table.name} needs motor firmware {table.min_version} or later")
        if report.undecoded:
            return f"{who} answers in a layout hiwalk does not know ({report.undecoded[0]})"
        if not report.answered_state:
            return None if not report.heard else f"{who} answers no state request"
        firmware = report.versions.get(VersionItem.FIRMWARE)
        if firmware is not None and firmware < table.min_version:
            return (f"{who} reports firmware {firmware}; robot.yaml's {table.name} needs {table.min_version} "
                    "or later")
        if report.model is not None and not report.model.matches(report.expected_model):
            return f"{who} reports motor model {report.model}, robot.yaml says {report.expected_model}"
        if report.missing and not accept_unidentified:
            return (f"{who} answers state requests but reports no {' and no '.join(report.missing)}; if its "
                    f"firmware cannot report them, {OVERRIDE_OPTION} accepts it (the run folder records that)")
        return None

    def refusals(self, *, accept_unidentified: bool, timeout_s: float) -> list[str]:
        """One clause per motor that must not move; the silent ones share the first."""
        silent = [r.who for r in self.reports if not r.heard and r.older_version is None]
        found = [self.refusal(r, accept_unidentified=accept_unidentified) for r in self.reports]
        clauses = [f"no reply within {timeout_s:g} s from {len(silent)} of {len(self.reports)} motors: "
                   f"{', '.join(silent)} (check power, wiring and the ids in robot.yaml)"] if silent else []
        return clauses + [text for text in found if text is not None]
