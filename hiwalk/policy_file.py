"""The policy file: an ONNX model carrying one metadata record, validated as a schema, and the digest of its
network.

The record (`hiwalk_policy`, JSON) says what the policy was trained for. It is read with pydantic's own JSON
parser into a frozen `PolicyMetadata`: every field typed, every number finite, every list sized, nesting
bounded; a bad record is one line, `file: field: what was expected`. The network digest is the SHA-256 of the
model (graph, weights, opsets, every other metadata entry) serialised without the record itself, so the
record can carry it: the exporter stamps it, and `read_policy_file` recomputes it and refuses a file whose
network is not the one the record was stamped for. Nothing here imports torch.

Formats: `hiwalk-policy/4` (what hiwalk-export writes) says how its gait clock behaves under a standing command
(`gait.standing_clock`); `hiwalk-policy/3` adds, to the network digest, what evaluation reads back (the gait
reference's joints, the training randomisation ranges), and its clock runs on while standing; `hiwalk-policy/2`
(the network digest only) is still read, deployed and evaluated, evaluation falling back to its defaults;
`hiwalk-policy/1` (no digest) is refused with the command that re-stamps it as `hiwalk-policy/2`.
An older reader refuses a newer format rather than build an observation the policy was not trained on.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

from google.protobuf.message import DecodeError
from pydantic import AfterValidator, ConfigDict, Field, TypeAdapter, ValidationError, model_validator
from pydantic.dataclasses import dataclass
from typing_extensions import NotRequired, TypedDict

from hiwalk.schema import describe_validation_error

if TYPE_CHECKING:
    import onnx  # at run time imported where a model is read or written: it costs a second, --help does not

METADATA_KEY = "hiwalk_policy"
FORMAT = "hiwalk-policy/4"
RUNNING_CLOCK_FORMAT = "hiwalk-policy/3"  # the gait clock runs on while standing: still read
DIGEST_FORMAT = "hiwalk-policy/2"  # the network digest without the gait joints and randomisation: still read
FORMATS = (DIGEST_FORMAT, RUNNING_CLOCK_FORMAT, FORMAT)
OLD_FORMATS = ("hiwalk-policy/1",)  # no network digest: hiwalk-export --restamp adds one
EVALUATION_FIELDS = ("gait", "randomization")  # in every record but a DIGEST_FORMAT one
MAX_RECORD_CHARS = 1 << 16  # the shipped record is 2 kB
MAX_POLICY_BYTES = 1 << 28  # 256 MB; the shipped policy is 0.65 MB
# The gait clock: sampled at least twice per cycle (else its phase aliases), and a cycle slower than this is
# standing still, not a gait.
MAX_CYCLE_TIME_S = 10.0
MAX_ACTION_SCALE_RAD = 2 * math.pi  # one unit of action moving a joint more than a full turn is no policy


class PolicyFileError(ValueError):
    """A file that is not a usable hiwalk ONNX policy; the message names the file and is one line."""


Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Name = Annotated[str, Field(min_length=1, max_length=64)]
Count = Annotated[int, Field(ge=0, le=10**15)]
Size = Annotated[int, Field(ge=1, le=100_000)]
Short = Annotated[list[Finite], Field(max_length=64)]


def _rising(pair: list[float]) -> list[float]:
    if not pair[0] < pair[1]:
        raise ValueError(f"expected [low, high] with low < high, got {pair}")
    return pair


Range = Annotated[list[Finite], Field(min_length=2, max_length=2), AfterValidator(_rising)]
Pair = Annotated[list[int | Finite], Field(min_length=2, max_length=2)]  # [x, x] fixes a randomised value


class ObservationRecord(TypedDict):
    """`ObservationSpec.to_dict()`; what the terms mean is ObservationSpec's to check."""

    __pydantic_config__ = ConfigDict(extra="forbid", strict=True)  # type: ignore[misc]
    layout: Name
    actor_frames: Size
    critic_frames: Size
    actor_terms: Annotated[list[tuple[Name, Size]], Field(max_length=64)]
    scales: Annotated[dict[Name, Finite | Short], Field(max_length=64)]
    noise: Annotated[dict[Name, Finite], Field(max_length=64)]


class CommandRecord(TypedDict):
    """`CommandConfig` as trained: a range per command axis (robot.COMMAND_AXES) and how commands were drawn."""

    __pydantic_config__ = ConfigDict(extra="forbid", strict=True)  # type: ignore[misc]
    lin_vel_x: Range  # m/s
    lin_vel_y: Range  # m/s
    ang_vel_z: Range  # rad/s
    resample_interval_s: Positive
    standing_fraction: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]
    single_axis_fraction: NotRequired[Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]]
    edge_fraction: NotRequired[Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]]
    # vx, vy, wz: an axis within it was drawn as zero; absent (policies before it): none
    standing_deadband: NotRequired[Annotated[list[Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]],
                                             Field(min_length=3, max_length=3)]]


class GaitRecord(TypedDict):
    """`GaitConfig`'s joints as trained: each leg's hip, knee and ankle pitch, and the shoulder pitches the arms
    swing with; evaluation scores the gait on these joints."""

    __pydantic_config__ = ConfigDict(extra="forbid", strict=True)  # type: ignore[misc]
    left_leg: tuple[Name, Name, Name]
    right_leg: tuple[Name, Name, Name]
    arms: tuple[Name, Name]
    standing_clock: NotRequired[Literal["holds", "runs"]]  # FORMAT only (RUNNING_CLOCK_FORMAT: it runs)


# `RandomizationConfig` as trained, a table of flags, numbers, [low, high] pairs and tables of numbers (the
# identified motors' centres); what each entry means is the training config's to check when evaluation rebuilds
# the environment from it.
RandomizationRecord = Annotated[dict[Name, bool | int | Finite | Pair | Annotated[dict[Name, Finite],
                                                                                  Field(max_length=64)]],
                                Field(max_length=64)]


@dataclass(frozen=True, config=ConfigDict(strict=True, extra="forbid"))
class PolicyMetadata:
    """What a policy needs from the deployment to act as it did in training. Validated on construction
    (also by `dataclasses.replace`); the robot description, not this record, decides what the deploy uses."""

    robot_name: Name
    description_hash: Annotated[str, Field(pattern=r"^[0-9a-f]{16}$")]
    joint_names: Annotated[tuple[Name, ...], Field(min_length=1, max_length=64)]  # policy joints, action order
    policy_rate_hz: Annotated[float, Field(gt=0, le=10_000, allow_inf_nan=False)]
    observation: ObservationRecord
    obs_dim: Size
    action_dim: Size
    action_scale: Annotated[float, Field(gt=0, le=MAX_ACTION_SCALE_RAD, allow_inf_nan=False)]  # rad per unit
    action_clip: Positive
    default_joint_pos: tuple[Finite, ...]  # action order
    kp: tuple[Positive, ...]
    kd: tuple[Positive, ...]
    cycle_time: Positive  # s, the gait clock's period
    commands: CommandRecord  # the command ranges it was trained on
    arch: Name
    iteration: Count
    env_steps: Count
    network_sha256: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
    gait: GaitRecord | None = None  # not in DIGEST_FORMAT: the gait reference's joints (and clock)
    randomization: RandomizationRecord | None = None  # not in DIGEST_FORMAT: the training randomisation ranges
    format: Literal["hiwalk-policy/2", "hiwalk-policy/3", "hiwalk-policy/4"] = FORMAT
    # the policy file a fine-tune's actor started from (hiwalk-train --init-policy): SHA-256 of its bytes
    init_policy_sha256: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")] | None = None

    @model_validator(mode="after")
    def _consistent(self) -> PolicyMetadata:
        for name in ("joint_names", "default_joint_pos", "kp", "kd"):
            if len(getattr(self, name)) != self.action_dim:
                raise ValueError(f"{name}: expected {self.action_dim} values (action_dim), "
                                 f"got {len(getattr(self, name))}")
        if len(set(self.joint_names)) != len(self.joint_names):
            raise ValueError(f"joint_names: expected distinct names, got {list(self.joint_names)}")
        shortest = 2.0 / self.policy_rate_hz
        if not shortest <= self.cycle_time <= MAX_CYCLE_TIME_S:
            raise ValueError(f"cycle_time: expected a gait cycle of {shortest:g} s (two policy steps) to "
                             f"{MAX_CYCLE_TIME_S:g} s, got {self.cycle_time:g}")
        carried = [name for name in EVALUATION_FIELDS if getattr(self, name) is not None]
        if self.format != DIGEST_FORMAT and len(carried) < len(EVALUATION_FIELDS):
            missing = next(name for name in EVALUATION_FIELDS if name not in carried)
            raise ValueError(f"{missing}: missing required field (format {self.format})")
        if self.format == DIGEST_FORMAT and carried:
            raise ValueError(f"{carried[0]}: not a field of format {DIGEST_FORMAT} (it came with "
                             f"{RUNNING_CLOCK_FORMAT})")
        clock_said = self.gait is not None and "standing_clock" in self.gait
        if self.format == FORMAT and not clock_said:
            raise ValueError(f"gait.standing_clock: missing required field (format {FORMAT})")
        if self.format != FORMAT and clock_said:
            raise ValueError(f"gait.standing_clock: not a field of format {self.format} (it came with {FORMAT})")
        return self

    @property
    def carries_evaluation_fields(self) -> bool:
        """Whether the record says how it was trained (gait joints, randomisation), or evaluation must guess."""
        return self.format != DIGEST_FORMAT

    @property
    def standing_clock(self) -> Literal["holds", "runs"]:
        """What the gait clock does under a standing command (`advance_gait_phase`)."""
        return "runs" if self.gait is None else self.gait.get("standing_clock", "runs")

    def to_json(self) -> str:
        record = dataclasses.asdict(self)
        for name in EVALUATION_FIELDS:  # a DIGEST_FORMAT record is written as it was, without them
            if record[name] is None:
                del record[name]
        if record["init_policy_sha256"] is None:  # a policy trained from scratch: the record as before
            del record["init_policy_sha256"]
        return json.dumps(record, sort_keys=True)


_METADATA = TypeAdapter(PolicyMetadata)


def parse_metadata(text: str, where: str | Path) -> PolicyMetadata:
    """The record, or PolicyFileError `where: bad policy metadata: field: what was expected`."""
    if len(text) > MAX_RECORD_CHARS:
        raise PolicyFileError(f"{where}: bad policy metadata: {len(text)} characters, expected at most "
                              f"{MAX_RECORD_CHARS}")
    try:
        return _METADATA.validate_json(text)
    except ValidationError as exc:
        found = _format_of(text)
        if found in OLD_FORMATS:
            raise PolicyFileError(f"{where}: policy metadata in the old format {found!r}, which has no network "
                                  f"digest; if you trust this file, re-stamp it: hiwalk-export --restamp "
                                  f"{where}") from None
        problem = describe_validation_error(exc, _parsed(text))
        raise PolicyFileError(f"{where}: bad policy metadata: {problem}") from None


def _parsed(text: str) -> Any:
    """The record as JSON data, for naming fields; None where it is not JSON (pydantic says why)."""
    try:
        return json.loads(text)
    except (ValueError, RecursionError):
        return None


def _format_of(text: str) -> Any:
    try:
        data = json.loads(text)
    except (ValueError, RecursionError):
        return None
    return data.get("format") if isinstance(data, dict) else None


def network_digest(model: onnx.ModelProto) -> str:
    """SHA-256 of the model serialised without its hiwalk record: graph, weights, opsets, everything else."""
    import onnx

    bare = onnx.ModelProto()
    bare.CopyFrom(model)
    kept = [entry for entry in bare.metadata_props if entry.key != METADATA_KEY]
    del bare.metadata_props[:]
    bare.metadata_props.extend(kept)
    return hashlib.sha256(bare.SerializeToString(deterministic=True)).hexdigest()


@dataclasses.dataclass(frozen=True)
class PolicyFile:
    """A policy file read once: its bytes (what onnxruntime loads), its record, its verified digest."""

    path: Path
    data: bytes
    metadata: PolicyMetadata


def read_policy_file(path: str | Path) -> PolicyFile:
    """Read, parse and verify: the record is valid and the network is the one it was stamped for."""
    path = Path(path)
    model, data = _read_model(path)
    metadata = parse_metadata(_record_of(model, path), path)
    digest = network_digest(model)
    if digest != metadata.network_sha256:
        raise PolicyFileError(f"{path}: the network's digest {digest[:16]}... differs from the one its "
                              f"metadata was stamped with ({metadata.network_sha256[:16]}...): the file was "
                              "changed or corrupted after export")
    return PolicyFile(path, data, metadata)


def _read_model(path: Path) -> tuple[onnx.ModelProto, bytes]:
    import onnx

    if not path.is_file():
        raise PolicyFileError(f"{path}: no such file (expected an ONNX policy exported by hiwalk)")
    if path.stat().st_size > MAX_POLICY_BYTES:
        raise PolicyFileError(f"{path}: {path.stat().st_size} bytes, expected an ONNX policy of at most "
                              f"{MAX_POLICY_BYTES} bytes")
    data = path.read_bytes()
    try:
        return onnx.load_model_from_string(data), data
    except DecodeError as exc:
        raise PolicyFileError(f"{path}: not a loadable ONNX model ({exc})") from None


def _record_of(model: onnx.ModelProto, path: Path) -> str:
    records = [entry.value for entry in model.metadata_props if entry.key == METADATA_KEY]
    if not records:
        raise PolicyFileError(f"{path}: an ONNX model without {METADATA_KEY!r} metadata, not a hiwalk policy "
                              "(export it with hiwalk-export)")
    if len(records) > 1:
        raise PolicyFileError(f"{path}: {len(records)} {METADATA_KEY!r} metadata records, expected one")
    return records[0]


def stamp(model: onnx.ModelProto, record: dict[str, Any], where: str | Path) -> PolicyMetadata:
    """Put the record, with this model's digest, in `model` (replacing any hiwalk record it has)."""

    kept = [entry for entry in model.metadata_props if entry.key != METADATA_KEY]
    del model.metadata_props[:]
    model.metadata_props.extend(kept)
    text = json.dumps({"format": FORMAT, **record, "network_sha256": network_digest(model)})
    metadata = parse_metadata(text, where)
    entry = model.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, metadata.to_json()
    return metadata


def restamp(source: str | Path, target: str | Path) -> PolicyMetadata:
    """An old-format policy with its network digest (DIGEST_FORMAT: the old record carries no gait joints or
    randomisation), the network untouched; a file in a readable format is verified and kept in its format.
    Written to `target` atomically (it may be `source`). Stamping vouches for the network: only for files you
    trust."""
    source, target = Path(source), Path(target)
    model, _ = _read_model(source)
    text = _record_of(model, source)
    found = _format_of(text)
    if found in FORMATS:
        read_policy_file(source)  # a current file is only ever copied as it is, and only if it verifies
    elif found not in OLD_FORMATS:
        raise PolicyFileError(f"{source}: policy metadata format {found!r}, expected one of "
                              f"{', '.join((*OLD_FORMATS, *FORMATS))}")
    record = json.loads(text)
    record.pop("network_sha256", None)
    if found in OLD_FORMATS:
        record["format"] = DIGEST_FORMAT
    metadata = stamp(model, record, source)
    partial = target.with_name(f".{target.name}.partial")
    try:
        import onnx

        onnx.save(model, str(partial))
        partial.replace(target)
    finally:
        partial.unlink(missing_ok=True)
    return metadata
