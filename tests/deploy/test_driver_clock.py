"""The deploy's gait clock: it advances with the session's time, under the command the policy sees, as
training's environment advances it; a hiwalk-policy/4 clock holds at the end of the step while standing."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hiwalk.deploy.policy_driver import PolicyDriver
from hiwalk.hal.bus import JointState
from hiwalk.hal.imu_frames import ImuSample
from hiwalk.observation import ObservationSpec
from hiwalk.policy import OnnxPolicy
from hiwalk.policy_file import FORMAT, RUNNING_CLOCK_FORMAT

from .conftest import ROBOT, doctored_policy

WALK, STAND = np.array([0.3, 0.0, 0.0]), np.zeros(3)


def driver_with_clock(policy_path: Path, tmp_path: Path, standing_clock: str) -> PolicyDriver:
    def change(record: dict) -> None:
        record["gait"].pop("standing_clock", None)
        if standing_clock == "holds":
            record["format"], record["gait"]["standing_clock"] = FORMAT, "holds"
        else:
            record["format"] = RUNNING_CLOCK_FORMAT

    policy = OnnxPolicy(doctored_policy(policy_path, tmp_path / f"{standing_clock}.onnx", change))
    assert policy.metadata.standing_clock == standing_clock
    return PolicyDriver(ROBOT, policy, ObservationSpec.from_dict(policy.metadata.observation))


def phase_seen(driver: PolicyDriver, now: float, command: np.ndarray) -> float:
    n = len(ROBOT.joint_names)
    state = JointState(ROBOT.array("default_position"), *(np.zeros(n) for _ in range(4)), np.zeros(n),
                       [None] * n, now)
    imu = ImuSample((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 9.81), 0, 0)
    frame = driver.observe(now, command, state, imu)[-driver.spec.actor_frame_dim:]
    angle = 2 * math.pi * driver.phase
    assert frame[:2] == pytest.approx([math.sin(angle), math.cos(angle)], abs=1e-6)  # what the policy sees
    return driver.phase


@pytest.mark.parametrize("standing_clock", ["holds", "runs"])
def test_the_clock_advances_with_time_and_holds_only_when_the_policy_says_so(policy_path, tmp_path,
                                                                              standing_clock):
    driver = driver_with_clock(policy_path, tmp_path, standing_clock)
    cycle = driver.cycle_time
    assert phase_seen(driver, 10.0, WALK) == 0.0  # a new episode starts its clock at 0
    assert phase_seen(driver, 10.0 + 0.6 * cycle, WALK) == pytest.approx(0.6)
    assert phase_seen(driver, 10.0 + 0.8 * cycle, STAND) == pytest.approx(0.8)  # mid-step: it runs on
    stopped = phase_seen(driver, 10.0 + 1.1 * cycle, STAND)
    later = phase_seen(driver, 10.0 + 2.9 * cycle, STAND)
    restarted = phase_seen(driver, 10.0 + 3.2 * cycle, WALK)
    if standing_clock == "holds":
        assert (stopped, later, restarted) == (0.0, 0.0, pytest.approx(0.3))
    else:
        assert (stopped, later, restarted) == (pytest.approx(0.1), pytest.approx(0.9), pytest.approx(0.2))
    assert phase_seen(driver, 10.0 + 3.6 * cycle, STAND) == pytest.approx(0.5 if standing_clock == "holds" else 0.6)
    driver.reset()
    assert phase_seen(driver, 99.0, WALK) == 0.0
