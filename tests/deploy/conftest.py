"""Fixtures for the deploy tests: an untrained exported policy (and doctored copies), and sessions on the
in-process mock over private virtual channels in lockstep."""

from __future__ import annotations

import itertools
import json
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import numpy as np
import onnx
import pytest

from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.session import Session, SessionOptions
from hiwalk.deploy.state_machine import State
from hiwalk.policy_file import DIGEST_FORMAT, EVALUATION_FIELDS, METADATA_KEY
from hiwalk.robot import load_robot
from hiwalk.train.export import export_untrained_lstm

ROBOT = load_robot()
_runs = itertools.count()


@pytest.fixture(scope="session")
def policy_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained LSTM actor exported as training exports it: enough to wire and test the deploy."""
    return export_untrained_lstm(ROBOT, tmp_path_factory.mktemp("policy") / "untrained.onnx")


def doctored_policy(source: Path, target: Path, change: Callable[[dict], None]) -> Path:
    """A copy of `source` whose metadata record `change` edited (the network stays the same)."""
    model = onnx.load(str(source))
    entry = next(p for p in model.metadata_props if p.key == METADATA_KEY)
    data = json.loads(entry.value)
    change(data)
    entry.value = json.dumps(data)
    onnx.save(model, str(target))
    return target


def as_digest_format(record: dict) -> dict:
    """`record` made what a hiwalk-policy/2 file holds, in place: without the fields evaluation reads."""
    for field in EVALUATION_FIELDS:
        record.pop(field, None)
    record["format"] = DIGEST_FORMAT
    return record


def private_channels() -> str:
    """Virtual channels are process-wide: each session gets its own names (one per robot port)."""
    run = next(_runs)
    return ",".join(f"deploy-test-{run}-{port}" for port in ROBOT.can.ports)


def quick_options(policy_path: Path, runs: Path, **changes) -> SessionOptions:
    """A quick lockstep session on the mock: short passive phase and ramp, walking after 0.3 s standing, no
    hold at rest after a normal end."""
    options = SessionOptions(policy=policy_path, can=private_channels(), mock=True, lockstep=True,
                             passive_time=0.02, stand_time=0.3, rest_time=0.0, runs=runs,
                             loop=LoopConfig(ramp_min_s=0.6, damp_hold_s=0.06))
    return replace(options, **changes)


@pytest.fixture
def open_session(policy_path: Path, tmp_path: Path) -> Callable[..., contextmanager]:
    """`with open_session(**option_changes) as session:` a connected session, its loop in PASSIVE."""

    @contextmanager
    def opened(**changes) -> Iterator[Session]:
        session = Session(quick_options(policy_path, tmp_path / "runs", **changes))
        try:
            session.open()
            session.connect()
            yield session
        finally:
            session.close("finished", None)

    return opened


def step_until(session: Session, state: State, limit_s: float = 10.0) -> None:
    """Cycle the loop until it is in `state` (fails after `limit_s` simulated seconds)."""
    loop = session.loop
    for _ in range(round(limit_s * ROBOT.policy_rate_hz)):
        if loop.machine.state is state:
            return
        assert loop.step(), f"the session ended in {loop.machine.state} before reaching {state}"
    raise AssertionError(f"still {loop.machine.state} after {limit_s} s, expected {state}")


def trips(session: Session) -> list[dict]:
    from hiwalk.deploy.telemetry import read_events

    return [e for e in read_events(session.folder) if e["kind"] == "trip"]


def all_braking(session: Session, except_joints: tuple[str, ...] = ()) -> bool:
    """Every motor (but the ones named) runs the firmware's BRAKE mode."""
    from hiwalk.hal.protocol import Mode

    modes = session.mock.firmware.mode
    return all(mode is Mode.BRAKE for name, mode in zip(ROBOT.joint_names, modes, strict=True)
               if name not in except_joints)


def pelvis_height(session: Session) -> float:
    return float(session.mock.data.qpos[2])


def policy_rows(values: np.ndarray) -> np.ndarray:
    return values[:, ROBOT.policy_to_model]
