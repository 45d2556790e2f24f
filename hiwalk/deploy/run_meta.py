"""What a deploy run's meta.json says when it starts: the robot, the policy and its record, the options and the
safety values in force, and the names the cycle rows' indices point into."""

from __future__ import annotations

import time
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

from hiwalk.deploy.cycle_record import MODES, STATES, TRIP_CAUSES
from hiwalk.deploy.session_options import SessionOptions
from hiwalk.policy import OnnxPolicy
from hiwalk.robot import Robot

if TYPE_CHECKING:  # the mock loads MuJoCo: imported with --mock only, never on the robot
    from hiwalk.mock.actuators import ActuatorModel


def run_meta(options: SessionOptions, robot: Robot, policy: OnnxPolicy, interface: str, channels: dict[str, str],
             safety_in_force: dict[str, Any], actuators: ActuatorModel | None) -> dict[str, Any]:
    """meta.json at the start of a run; the session adds its ending."""
    return {
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "robot": robot.name,
        "robot_dir": robot.directory, "description_hash": robot.description_hash,
        "policy": options.policy, "policy_sha256": policy.metadata.network_sha256,
        "policy_metadata": asdict(policy.metadata),
        "options": {"can": options.can, "interface": interface, "channels": channels,
                    "command": options.command, "mock": options.mock, "lockstep": options.lockstep,
                    "one_to_many": options.one_to_many,
                    "accept_unidentified_motors": options.accept_unidentified_motors},
        "safety": asdict(options.safety), "safety_in_force": safety_in_force, "loop": asdict(options.loop),
        "joint_names": robot.joint_names, "policy_joint_names": robot.policy_joint_names,
        "states": [s.value for s in STATES], "modes": [m.value for m in MODES],
        "trip_causes": [None if c is None else c.value for c in TRIP_CAUSES],
        "excitation": None if options.excite is None else asdict(options.excite),
        "action_joint_names": None if options.excite is None else robot.joint_names,
        "mock_actuators": None if actuators is None else {
            "file": actuators.source, **{k: v.tolist() for k, v in actuators.values.items()}},
        "mock_initial": options.mock_initial if options.mock else None,
    }
