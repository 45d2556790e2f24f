"""What the mock can be made to do wrong (MockFaults: a bad wire or a bad motor), and what it counted (MockStats)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class MockFaults:
    """Fault knobs; change them at any time, they act from the next physics step."""

    drop_rate: float = 0.0  # fraction of replies lost on the wire
    command_drop_rate: float = 0.0  # fraction of the host's frames lost before a motor hears them
    reply_delay_s: float = 0.0  # simulated time between a command and its reply
    replay_after_s: float = 0.0  # > 0: every reply goes out a second time, this long after the first
    silent_motors: tuple[str, ...] = ()  # joint names whose motors neither hear nor answer (cable off)
    fault_codes: dict[str, int] = field(default_factory=dict)  # joint name -> fault byte the motor latches
    # joint name -> (shaft position rad, speed rad/s) its motor reports instead of the truth (a glitch)
    glitch: dict[str, tuple[float, float]] = field(default_factory=dict)
    temperature_ramp_c_per_s: float = 0.0  # every motor heats at this rate
    imu_dropout: bool = False  # no IMU frames while set
    imu_frozen: bool = False  # the IMU repeats its last frame (same sequence number and values)


@dataclass
class MockStats:
    frames_in: int = 0  # frames read from the bus (all ports)
    replies: int = 0  # replies put on the bus
    dropped: int = 0  # replies lost to MockFaults.drop_rate
    commands_dropped: int = 0  # host frames lost to MockFaults.command_drop_rate
    refused: int = 0  # commands the firmware refused (unsupported mode, latched timeout)
    bad_frames: int = 0  # frames no decoder accepted
    encode_errors: int = 0  # replies whose values did not fit the wire
    overflows: int = 0  # frames python-can could not deliver (a reader's queue full)
    imu_frames: int = 0
    behind_max_s: float = 0.0  # hiwalk-mock: the furthest the simulation fell behind the wall clock
    behind_dropped_s: float = 0.0  # hiwalk-mock: wall time the simulation gave up instead of catching up
