"""The policy file: its metadata record is a schema (one line per bad record, never a RecursionError), its
network digest refuses a changed network, and an old-format file is re-stamped with its network untouched."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hiwalk.policy import OnnxPolicy
from hiwalk.policy_file import (
    DIGEST_FORMAT,
    FORMAT,
    FORMATS,
    METADATA_KEY,
    RUNNING_CLOCK_FORMAT,
    PolicyFileError,
    PolicyMetadata,
    network_digest,
    parse_metadata,
    read_policy_file,
    restamp,
)
from hiwalk.shipped import DEFAULT_POLICY
from hiwalk.train.cli import export_main

from .deploy.conftest import as_digest_format, doctored_policy


@pytest.fixture(scope="module")
def shipped_record() -> dict:
    """The shipped policy's record, as JSON data."""
    model = onnx.load(str(DEFAULT_POLICY))
    return json.loads(next(p.value for p in model.metadata_props if p.key == METADATA_KEY))


@pytest.fixture(scope="module")
def record(shipped_record) -> dict:
    """The shipped policy's record in the older format, hiwalk-policy/2, which still deploys."""
    return as_digest_format(dict(shipped_record))


def _refused(text: str, match: str) -> str:
    with pytest.raises(PolicyFileError, match=match) as caught:
        parse_metadata(text, "p.onnx")
    message = str(caught.value)
    assert message.startswith("p.onnx: ") and "\n" not in message
    return message


def test_the_shipped_record_parses_and_round_trips(shipped_record):
    metadata = parse_metadata(json.dumps(shipped_record), "p.onnx")
    assert metadata.format in FORMATS and metadata.joint_names[0] == "l_hip_pitch"
    assert metadata.carries_evaluation_fields == (metadata.format != DIGEST_FORMAT)
    assert parse_metadata(metadata.to_json(), "p.onnx") == metadata


def test_an_older_record_round_trips_without_the_newer_fields(record):
    metadata = parse_metadata(json.dumps(record), "p.onnx")
    assert metadata.format == DIGEST_FORMAT and metadata.joint_names[0] == "l_hip_pitch"
    assert parse_metadata(metadata.to_json(), "p.onnx") == metadata
    assert json.loads(metadata.to_json()) == record  # written back as it was: no fields of the newer format
    assert (metadata.gait, metadata.randomization, metadata.carries_evaluation_fields) == (None, None, False)


RUNNING_GAIT = {"left_leg": ["l_hip_pitch", "l_knee", "l_ankle_pitch"],
                "right_leg": ["r_hip_pitch", "r_knee", "r_ankle_pitch"],
                "arms": ["l_shoulder_pitch", "r_shoulder_pitch"]}
GAIT = {**RUNNING_GAIT, "standing_clock": "holds"}
RANDOMIZATION = {"enabled": True, "friction": [0.3, 1.5], "action_latency_physics_steps": [0, 4], "push_lin_vel": 1.0}


def test_the_newer_record_carries_what_evaluation_needs_and_round_trips(record):
    newer = {**record, "format": FORMAT, "gait": GAIT, "randomization": RANDOMIZATION}
    metadata = parse_metadata(json.dumps(newer), "p.onnx")
    assert metadata.carries_evaluation_fields and metadata.randomization == RANDOMIZATION
    assert metadata.gait["arms"] == tuple(GAIT["arms"])
    assert parse_metadata(metadata.to_json(), "p.onnx") == metadata
    assert type(metadata.randomization["action_latency_physics_steps"][0]) is int  # integer steps stay integers
    assert metadata.standing_clock == "holds"


def test_a_record_before_the_standing_clock_runs_its_clock_while_standing(record):
    older = {**record, "format": RUNNING_CLOCK_FORMAT, "gait": RUNNING_GAIT, "randomization": RANDOMIZATION}
    metadata = parse_metadata(json.dumps(older), "p.onnx")
    assert metadata.carries_evaluation_fields and metadata.standing_clock == "runs"
    assert json.loads(metadata.to_json()) == older
    assert parse_metadata(json.dumps(record), "p.onnx").standing_clock == "runs"  # hiwalk-policy/2


@pytest.mark.parametrize(("change", "message"), [
    ({"format": FORMAT, "gait": GAIT}, r"p\.onnx: bad policy metadata: randomization: missing required field"),
    ({"format": FORMAT, "randomization": RANDOMIZATION}, r"gait: missing required field"),
    ({"gait": GAIT, "randomization": RANDOMIZATION}, r"gait: not a field of format hiwalk-policy/2"),
    ({"format": FORMAT, "gait": {**GAIT, "arms": ["l_shoulder_pitch"]}, "randomization": RANDOMIZATION},
     r"gait\.arms"),
    ({"format": FORMAT, "gait": GAIT, "randomization": {"friction": [0.3, float("nan")]}},
     r"randomization\.friction"),
    ({"format": FORMAT, "gait": GAIT, "randomization": {"friction": "wide"}}, r"randomization\.friction"),
    ({"format": FORMAT, "gait": RUNNING_GAIT, "randomization": RANDOMIZATION},
     r"gait\.standing_clock: missing required field \(format hiwalk-policy/4\)"),
    ({"format": RUNNING_CLOCK_FORMAT, "gait": GAIT, "randomization": RANDOMIZATION},
     r"gait\.standing_clock: not a field of format hiwalk-policy/3"),
    ({"format": FORMAT, "gait": {**GAIT, "standing_clock": "stops"}, "randomization": RANDOMIZATION},
     r"gait\.standing_clock: expected 'holds' or 'runs', got 'stops'"),
])
def test_the_newer_fields_come_together_with_their_format_and_are_checked(record, change, message):
    message_text = _refused(json.dumps({**record, **change}), message)
    assert message_text.count(":") >= 2  # file: field: what was expected


def _set(path: str, value):
    def change(record: dict) -> None:
        *parents, last = path.split(".")
        node = record
        for key in parents:
            node = node[key]
        node[int(last) if isinstance(node, list) else last] = value
    return change


@pytest.mark.parametrize(("change", "message"), [
    (_set("kd", [0.0] * 14), r"kd\[0\]: expected greater than 0, got 0\.0"),
    (_set("kp.3", -60.0), r"kp\[3\]: expected greater than 0, got -60\.0"),
    (_set("cycle_time", 1e-9), r"cycle_time: expected a gait cycle of 0\.04 s \(two policy steps\) to 10 s"),
    (_set("action_scale", 7.0), r"action_scale: expected less than or equal to 6\.28"),
    (_set("commands.lin_vel_x", [0.6, -0.3]),
     r"commands\.lin_vel_x: expected \[low, high\] with low < high, got \[0\.6, -0\.3\]"),
    (_set("commands.ang_vel_z", [-0.6, 0.6, 1.0]), r"commands\.ang_vel_z: expected at most 2 items, got 3"),
    (_set("commands.lin_vel_y", ["a", 0.3]), r"commands\.lin_vel_y\[0\]: expected a valid number, got 'a'"),
    (_set("policy_rate_hz", True), r"policy_rate_hz: expected a valid number, got True"),
    (_set("obs_dim", "53"), r"obs_dim: expected a valid integer, got '53'"),
    (_set("kp", [60.0] * 13), r"kp: expected 14 values \(action_dim\), got 13"),
    (_set("joint_names.1", "l_hip_pitch"), r"joint_names: expected distinct names"),
    (_set("network_sha256", "abc"), r"network_sha256: expected a string matching \^\[0-9a-f\]\{64\}\$, got .abc."),
    (_set("observation.scales.joint_pos", {"deep": 1}), r"observation\.scales\.joint_pos: expected"),
    (_set("observation.extra", 1), r"observation\.extra: unknown field"),
    (_set("surprise", 1), r"surprise: unknown field"),
    (lambda r: r.pop("kd"), r"kd: missing required field"),
    (_set("format", "hiwalk-policy/9"),
     r"format: expected 'hiwalk-policy/2', 'hiwalk-policy/3' or 'hiwalk-policy/4', got 'hiwalk-policy/9'"),
])
def test_a_bad_record_is_one_line_naming_the_field(record, change, message):
    bad = json.loads(json.dumps(record))
    change(bad)
    _refused(json.dumps(bad), message)


def test_nan_and_infinity_are_not_numbers(record):
    _refused(json.dumps({**record, "action_clip": float("inf")}), r"action_clip: expected a finite number")
    _refused(json.dumps({**record, "kp": [float("nan")] * 14}), r"kp\[0\]: expected a finite number")


def test_deep_nesting_is_one_line_not_a_recursion_error(record):
    deep = json.dumps(record)[:-1] + ', "observation_extra": ' + "[" * 100_000 + "]" * 100_000 + "}"
    _refused(deep, r"bad policy metadata: (\d+ characters, expected at most|not valid JSON)")
    nested = json.dumps({**record, "commands": {**record["commands"], "lin_vel_x": "X"}}).replace(
        '"X"', "[" * 5_000 + "]" * 5_000)
    _refused(nested, r"bad policy metadata: not valid JSON \(recursion limit exceeded")


JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
                    max_leaves=12)


def _paths(node, prefix=()):
    yield prefix
    children = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, child in children:
        yield from _paths(child, (*prefix, key))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data(), value=JSON)
def test_any_value_anywhere_in_the_record_is_accepted_or_one_line(record, data, value):
    path = data.draw(st.sampled_from([p for p in _paths(record) if p]))
    bad = json.loads(json.dumps(record))
    node = bad
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    try:
        parse_metadata(json.dumps(bad), "p.onnx")
    except PolicyFileError as exc:
        assert str(exc).startswith("p.onnx: ") and "\n" not in str(exc)


def test_the_record_is_validated_when_made_in_code_too(record):
    metadata = parse_metadata(json.dumps(record), "p.onnx")
    with pytest.raises(ValueError, match="kd"):
        PolicyMetadata(**{**json.loads(metadata.to_json()), "kd": (0.0,) * 14})


def _flip_middle(source: Path, target: Path, count: int = 16) -> Path:
    data = bytearray(source.read_bytes())
    middle = len(data) // 2
    data[middle:middle + count] = bytes(b ^ 0xFF for b in data[middle:middle + count])
    target.write_bytes(bytes(data))
    return target


def test_flipped_bytes_in_the_middle_of_the_shipped_policy_are_refused(tmp_path):
    corrupted = _flip_middle(DEFAULT_POLICY, tmp_path / "corrupted.onnx")
    ort.InferenceSession(str(corrupted), providers=["CPUExecutionProvider"])  # onnxruntime alone takes it
    with pytest.raises(PolicyFileError, match=r"corrupted\.onnx: the network's digest .* differs from the one "
                                              r"its metadata was stamped with") as caught:
        OnnxPolicy(corrupted)
    assert "\n" not in str(caught.value)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_a_changed_byte_anywhere_never_loads_a_changed_network(tmp_path, data):
    """Header, record and tail of the file (where structure lives), or anywhere: refused in one line, or the
    network that loads is the one stamped (a change inside the record that keeps it valid, e.g. iteration)."""
    original = DEFAULT_POLICY.read_bytes()
    stamped = read_policy_file(DEFAULT_POLICY).metadata.network_sha256
    key = original.find(METADATA_KEY.encode())
    region = data.draw(st.sampled_from([(0, 3000), (key - 50, key + 2500), (len(original) - 3000, len(original)),
                                        (0, len(original))]))
    changed = bytearray(original)
    changed[data.draw(st.integers(*region).filter(lambda i: 0 <= i < len(original)))] = data.draw(
        st.integers(0, 255))
    (tmp_path / "p.onnx").write_bytes(bytes(changed))
    try:
        assert OnnxPolicy(tmp_path / "p.onnx").metadata.network_sha256 == stamped
    except PolicyFileError as exc:
        assert "\n" not in str(exc)


def test_the_digest_covers_the_graph_not_only_the_weights(tmp_path):
    model = onnx.load(str(DEFAULT_POLICY))
    before = network_digest(model)
    activation = next(node for node in model.graph.node if node.op_type in ("Elu", "Tanh", "Relu"))
    activation.op_type = "Sigmoid"  # same inputs and outputs, another function
    assert network_digest(model) != before
    onnx.save(model, str(tmp_path / "swapped.onnx"))
    with pytest.raises(PolicyFileError, match="digest"):
        read_policy_file(tmp_path / "swapped.onnx")


def test_the_shipped_policy_carries_the_digest_of_its_network():
    policy_file = read_policy_file(DEFAULT_POLICY)
    assert policy_file.metadata.network_sha256 == network_digest(onnx.load(str(DEFAULT_POLICY)))


def _old_format(source: Path, target: Path) -> Path:
    def downgrade(record: dict) -> None:
        as_digest_format(record).pop("network_sha256")
        record["format"] = "hiwalk-policy/1"
    return doctored_policy(source, target, downgrade)


def _raw_actions(path: Path, steps: int = 50) -> np.ndarray:
    """onnxruntime on the file as it is, recurrent state carried: what the network computes."""
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    obs = np.random.default_rng(0).normal(size=(steps, 1, 53)).astype(np.float32)
    state_size = session.get_inputs()[1].shape[2]
    h = c = np.zeros((1, 1, state_size), np.float32)
    actions = []
    for row in obs:
        action, h, c = session.run(["actions", "h_out", "c_out"], {"obs": row, "h_in": h, "c_in": c})
        actions.append(action)
    return np.concatenate(actions)


def test_an_old_format_file_says_how_to_restamp_it_and_restamping_keeps_its_network(tmp_path, capsys):
    old = _old_format(DEFAULT_POLICY, tmp_path / "old.onnx")
    with pytest.raises(PolicyFileError, match=r"old\.onnx: policy metadata in the old format 'hiwalk-policy/1', "
                                              r"which has no network digest; .*hiwalk-export --restamp "):
        OnnxPolicy(old)
    new = tmp_path / "new.onnx"
    assert export_main(["--restamp", str(old), "--output", str(new)]) == 0
    digest = read_policy_file(new).metadata.network_sha256
    assert f"new.onnx: {DIGEST_FORMAT}, network sha256 {digest}" in capsys.readouterr().out
    assert _raw_actions(new).tobytes() == _raw_actions(old).tobytes()  # bit-identical
    assert digest == read_policy_file(DEFAULT_POLICY).metadata.network_sha256
    OnnxPolicy(new)


def test_restamping_in_place_and_what_it_refuses(tmp_path):
    old = _old_format(DEFAULT_POLICY, tmp_path / "old.onnx")
    restamp(old, old)
    assert read_policy_file(old).metadata.format == DIGEST_FORMAT  # the old record says nothing of its gait
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.onnx"]  # no partial file left
    with pytest.raises(PolicyFileError, match="digest"):  # a stamped file that no longer verifies stays refused
        restamp(_flip_middle(DEFAULT_POLICY, tmp_path / "bad.onnx"), tmp_path / "out.onnx")
    unknown = doctored_policy(DEFAULT_POLICY, tmp_path / "unknown.onnx", _set("format", "other/7"))
    with pytest.raises(PolicyFileError, match="format 'other/7', expected one of hiwalk-policy/1"):
        restamp(unknown, tmp_path / "out.onnx")
    bad_old = doctored_policy(old, tmp_path / "bad_old.onnx", _set("kd", [0.0] * 14))
    bad_old = _old_format(bad_old, tmp_path / "bad_old.onnx")
    with pytest.raises(PolicyFileError, match=r"kd\[0\]: expected greater than 0"):
        restamp(bad_old, tmp_path / "out.onnx")
    assert not (tmp_path / "out.onnx").exists()


def test_hiwalk_export_restamp_refuses_mixed_arguments_in_one_line(tmp_path, capsys):
    shutil.copy(DEFAULT_POLICY, tmp_path / "p.onnx")
    with pytest.raises(SystemExit) as caught:
        export_main([str(tmp_path), "--restamp", str(tmp_path / "p.onnx")])
    err = capsys.readouterr().err
    assert caught.value.code == 2 and "expected a run directory, or --restamp FILE" in err and err.count("\n") == 1
