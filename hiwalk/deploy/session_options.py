"""What a deploy session is asked to do: the command line's choices (hiwalk-deploy) as one dataclass, which
benchmarks and tests fill in directly."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from hiwalk.deploy.excitation import ExcitationConfig
from hiwalk.deploy.gamepad import GamepadOptions
from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.safety_config import SafetyConfig
from hiwalk.deploy.state_machine import Schedule
from hiwalk.outputs import DEPLOY_RUNS_DIR
from hiwalk.robot import DEFAULT_ROBOT_DIR
from hiwalk.shipped import DEFAULT_POLICY

if TYPE_CHECKING:  # the mock loads MuJoCo: imported with --mock only, never on the robot
    from hiwalk.mock.firmware import FirmwareIdentity
    from hiwalk.mock.robot import MockFaults
    from hiwalk.terrain.config import TerrainConfig


@dataclass
class SessionOptions:
    policy: Path = DEFAULT_POLICY
    robot: Path = DEFAULT_ROBOT_DIR
    can: str | None = None  # --can text; None: robot.yaml's port names
    interface: str | None = None  # None: virtual with the mock, else socketcan
    imu: str | None = None  # None: the mock's CAN frames with the mock or on UDP, else robot.yaml's
    command: str = "0,0,0"
    gamepad: GamepadOptions = field(default_factory=GamepadOptions)  # with command "gamepad"
    mock: bool = False
    lockstep: bool = False
    one_to_many: bool = False
    passive_time: float | None = Schedule.passive_s
    stand_time: float | None = Schedule.stand_s
    rest_time: float | None = Schedule.rest_s
    runs: Path = DEPLOY_RUNS_DIR
    policy_digest: str | None = None  # --policy-digest: the network sha256 this session may run
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    mock_faults: MockFaults | None = None  # None: none injected
    mock_initial: str = "standing"
    mock_identities: dict[str, FirmwareIdentity] = field(default_factory=dict)  # joint -> what its motor reports
    mock_terrain: TerrainConfig | None = None  # --terrain: the mock's ground; None: hi.xml's plane
    seed: int = 0
    accept_unidentified_motors: bool = False  # motors whose firmware reports no version or model may move
    realtime_priority: int | None = None  # SCHED_FIFO priority; None: robot.yaml's; 0: none (realtime.py)
    cpu: int | None = None  # pin the loop to this core
    clear_timeouts: bool = False  # STOP motors whose only fault is a latched command timeout, then probe again
    mock_actuators: Path | None = None  # --actuators: the mock's motor model file (None: robot.yaml's)
    excite: ExcitationConfig | None = None  # --excite: the excitation drives the joints instead of the policy
