"""The policy's side of a walking cycle: robot state -> observation -> ONNX policy -> joint targets."""

from __future__ import annotations

import numpy as np

from hiwalk.hal.bus import JointState
from hiwalk.hal.imu_frames import ImuSample
from hiwalk.observation import FrameStack, ObservationSpec, actor_frame, advance_gait_phase
from hiwalk.policy import OnnxPolicy, command_bounds, command_deadband, zero_within_deadband
from hiwalk.robot import Robot


class PolicyDriver:
    """State -> observation -> policy -> joint targets, with the observation code training uses.

    The default pose the actions offset comes from the robot description (the policy's record was checked to
    agree with it); the velocity command is bounded to what the policy was trained on and robot.yaml allows.
    """

    def __init__(self, robot: Robot, policy: OnnxPolicy, spec: ObservationSpec) -> None:
        metadata = policy.metadata
        self.policy, self.spec = policy, spec
        self.index = robot.policy_to_model
        self.default = robot.array("default_position", robot.policy_joints)
        self.command_low, self.command_high = command_bounds(metadata, robot)
        self.command_deadband = command_deadband(metadata)
        self.action_scale, self.action_clip = metadata.action_scale, metadata.action_clip
        self.cycle_time, self.standing_clock = metadata.cycle_time, metadata.standing_clock
        self.phase = 0.0  # the gait clock, advanced by each observation as training's environment does
        self._phase_at: float | None = None
        self.stack = FrameStack(np, 1, self.spec.actor_frames, self.spec.actor_frame_dim,
                                like=np.zeros(1, np.float32))
        self.last_action = np.zeros(metadata.action_dim)
        self._fresh = True

    def reset(self) -> None:
        """A new episode: zero recurrent state, empty history, no last action."""
        self.policy.reset()
        self.last_action = np.zeros_like(self.last_action)
        self.phase, self._phase_at = 0.0, None
        self._fresh = True

    def observe(self, now: float, command: np.ndarray, state: JointState, imu: ImuSample) -> np.ndarray:
        """The actor's input at `now` (s, session clock): the gait clock advances by the time since the last
        observation (a missed period included), under `command`."""
        if self._phase_at is not None:
            cycles = (now - self._phase_at) / self.cycle_time
            self.phase = float(advance_gait_phase(np, self.phase, cycles, not command.any(), self.standing_clock))
        self._phase_at = now
        frame = actor_frame(
            np, self.spec, phase=self.phase, command=command,
            joint_pos_rel=state.position[self.index] - self.default, joint_vel=state.velocity[self.index],
            last_action=self.last_action, base_ang_vel=np.asarray(imu.gyro),
            base_quat=np.asarray(imu.quaternion),
        ).astype(np.float32)[None]
        if self._fresh:
            # As training does at a reset: the history starts filled with the first frame.
            self.stack.reset(np.array([0]), frame[0])
            self._fresh = False
        return self.stack.push(frame)[0]

    def bound_command(self, wanted: np.ndarray) -> np.ndarray:
        """The velocity command clamped into the trained ranges and robot.yaml's command_limits, each axis
        within the trained deadband zero: the policy never met a command there, only standing."""
        return zero_within_deadband(np.clip(wanted, self.command_low, self.command_high), self.command_deadband)

    def warm(self) -> None:
        """Bring the network into the caches before a call that must be fast; changes no state."""
        self.policy.warm()

    def act(self, observation: np.ndarray) -> np.ndarray:
        return np.asarray(self.policy(observation), dtype=float)

    def targets(self, action: np.ndarray) -> np.ndarray:
        """Policy-joint targets (action order): default + scale * clip(action); keeps the clipped action."""
        self.last_action = np.clip(action, -self.action_clip, self.action_clip)
        return self.default + self.action_scale * self.last_action
