"""The fixed-rate controller: one cycle per policy period; the state machine decides what each cycle commands.

One cycle (see clock.py for what waiting means in real time and in lockstep):

    tick -> ask every motor for its state -> (walking: warm the policy) -> receive every reply -> read the IMU
         -> safety.assess (trips -> DAMP) -> operator requests, schedule -> compute the next command
         -> safety filter -> send it -> record

The command goes out as soon as it is ready, a millisecond or two after the state it answers, rather than at
the next tick: two bus transactions per cycle (a state request, then the command, whose replies the next
request drains) buy the policy a period less of latency. The state request repeats the last command
(SafeBus.request_state), so both transactions feed the motors' watchdog. A trip or any other entry into DAMP
therefore sends the brake in the cycle that decided it. Timed every cycle: the loop's own work (from the
replies being in to the command being ready, plus recording the row: the controller, everything but the bus),
the response (from the replies being in to the command being on the bus: the controller's share of the robot's
latency), the state request, the command's send (encoding the frames), the receive (waiting for and decoding
the replies), the tick's lateness (jitter), the policy's warm-up and its inference; `CycleTimes.summary()`
gives the figures the benchmark prints.
"""

from __future__ import annotations

import math
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hiwalk.deploy.balance import AnkleBalance
from hiwalk.deploy.clock import ControlClock, Tick
from hiwalk.deploy.console import CommandSource
from hiwalk.deploy.safety import FilterReport, SafeBus, SafeCommand, SafetyLayer, Trip, TripCause
from hiwalk.deploy.state_machine import EndReason, Event, Schedule, State, StateMachine, Transition
from hiwalk.deploy.telemetry import RunLog
from hiwalk.hal.bus import JointState
from hiwalk.hal.command_frames import COMMAND_MODES
from hiwalk.hal.imu import ImuSource
from hiwalk.hal.imu_frames import ImuSample
from hiwalk.hal.protocol import Mode
from hiwalk.observation import FrameStack, ObservationSpec, actor_frame, advance_gait_phase
from hiwalk.policy import OnnxPolicy, command_bounds, command_deadband, zero_within_deadband
from hiwalk.robot import Robot

STATES = tuple(State)
MODES = COMMAND_MODES  # a telemetry row records its command's mode by index here
TRIP_CAUSES = (None, *TripCause)  # index 0: no trip
SIT_BACK_MIN_S = 0.5  # the first part of the sit-down: in double support the policy's targets are near default
POLICY_STATES = (State.WALK, State.STOP)  # the states the policy drives


@dataclass(frozen=True)
class LoopConfig:
    ramp_min_s: float = 2.0  # the ramp to the default pose never takes less
    ramp_speed_rad_s: float = 0.5  # peak joint speed of the ramp: a long way takes longer than ramp_min_s
    # Ending while walking: the policy with a zero command at least this long (the robot stops travelling; the
    # policy steps in place), then it hands over in a double support (|sin(2 pi phase)| under `double_support`),
    # both feet on the floor as training's gait reference has it. A clock that holds under a standing command
    # has stopped in one by then (phase 0 or 0.5). A clock that runs (hiwalk-policy/3 and before): only in the
    # one that closes the cycle (cos > 0), since a hand-over at phase 0.5 falls backwards (on the mock).
    stop_settle_s: float = 1.0
    double_support: float = 0.2
    # Sitting down: back to the default pose (a policy's last target is not a pose to hold), stand there until
    # the sway of the last steps has died out, then a slow move to the rest pose. Without the stand the robot
    # fell sitting down straight from the policy's last target (docs/deploy.md, "Ending a session").
    sit_stand_s: float = 1.0
    sit_min_s: float = 3.0  # the move to the rest pose never takes less
    sit_speed_rad_s: float = 0.25  # and no joint moves faster than this on the way
    damp_hold_s: float = 0.2  # brake commands keep going out this long before the loop returns
    duration_s: float | None = None  # the session ends by itself (comes to rest) this long after it started
    # While walking, run the network once on scratch buffers before the replies are read: after a period's wait
    # its weights are out of the cache, and on the robot the replies' time on the wire hides the warm-up.
    warm_policy: bool = True
    # The ankles lean into the base's tilt whenever PD holds the robot on its feet (balance.py, with robot.yaml's
    # stance_balance gains; a robot without them has none); False: PD alone, as a comparison.
    balance: bool = True


def cycle_fields(joints: int, actions: int) -> dict[str, tuple[tuple[int, ...], Any]]:
    """What the loop records each cycle (telemetry rows); indices into STATES, MODES, TRIP_CAUSES."""
    per_joint = ("position", "velocity", "torque", "temperature", "age", "target", "torque_estimate")
    flags = ("position_clamped", "rate_limited", "effort_limited")
    return {
        "time": ((), np.float64), "state": ((), np.int8), "mode": ((), np.int8), "trip": ((), np.int8),
        "lateness": ((), np.float32), "missed": ((), np.bool_), "work": ((), np.float32),
        "request": ((), np.float32), "send": ((), np.float32), "receive": ((), np.float32),
        "warm": ((), np.float32), "inference": ((), np.float32),
        **{name: ((joints,), np.float32) for name in per_joint},
        "fault": ((joints,), np.int16), **{name: ((joints,), np.bool_) for name in flags},
        "action": ((actions,), np.float32), "command": ((3,), np.float32),
        "imu_quaternion": ((4,), np.float32), "imu_gyro": ((3,), np.float32), "tilt": ((), np.float32),
        "lost": ((), np.int32), "late": ((), np.int32), "rejected": ((), np.int32),
        "implausible": ((), np.int32),
    }


class DurationStats:
    """Count, maximum and percentiles of durations (s) in a fixed amount of memory, however long a session runs.

    A log-binned histogram (HdrHistogram's idea): 240 bins a decade from 0.1 us to 100 s, so a percentile is
    within 1 % of the exact one. Durations under 0.1 us count as 0; over 100 s, as the maximum. `samples`
    keeps every value too, for a benchmark that needs them cycle by cycle (memory then grows with the session).
    """

    LOW_S, HIGH_S, BINS_PER_DECADE = 1e-7, 100.0, 240

    def __init__(self, keep_samples: bool = False) -> None:
        decades = math.log10(self.HIGH_S / self.LOW_S)
        self._bins = round(decades * self.BINS_PER_DECADE)
        self._counts = np.zeros(self._bins + 2, dtype=np.int64)  # [under LOW_S, bins..., over HIGH_S]
        self.count = 0
        self.max = -math.inf
        self.samples: list[float] | None = [] if keep_samples else None

    def add(self, seconds: float) -> None:
        if seconds < self.LOW_S:
            index = 0
        else:
            index = min(int(math.log10(seconds / self.LOW_S) * self.BINS_PER_DECADE) + 1, self._bins + 1)
        self._counts[index] += 1
        self.count += 1
        self.max = max(self.max, seconds)
        if self.samples is not None:
            self.samples.append(seconds)

    def quantile(self, q: float) -> float:
        """The q-quantile (0..1) of the durations added: the geometric middle of its bin, at most the maximum."""
        if self.count == 0:
            return math.nan
        index = int(np.searchsorted(np.cumsum(self._counts), max(1, math.ceil(q * self.count))))
        if index == 0:
            return 0.0
        if index > self._bins:
            return self.max
        middle = self.LOW_S * 10.0 ** ((index - 0.5) / self.BINS_PER_DECADE)
        return min(middle, self.max)


_TIMED = ("work", "response", "request", "send", "receive", "flush", "lateness", "warm", "inference")


class CycleTimes:
    """Per-cycle timings (s), summarised as they come: own work (recording the row included), response
    (replies in -> command on the bus), request, send, receive, flush (telemetry written after the command is
    out), lateness; warm-up and inference on walking cycles only."""

    def __init__(self, keep_samples: bool = False) -> None:
        self.work, self.response, self.request, self.send, self.receive, self.flush, self.lateness, self.warm, \
            self.inference = (DurationStats(keep_samples) for _ in _TIMED)
        self.missed = 0

    def summary(self) -> dict[str, float]:
        def stats(name: str, values: DurationStats) -> dict[str, float]:
            if not values.count:
                return {}
            return {f"{name}_p50_ms": values.quantile(0.5) * 1e3, f"{name}_p99_ms": values.quantile(0.99) * 1e3,
                    f"{name}_max_ms": values.max * 1e3}

        names = {"lateness": "jitter"}
        return {"cycles": self.work.count, "deadline_misses": self.missed,
                **{k: v for name in _TIMED for k, v in stats(names.get(name, name), getattr(self, name)).items()}}


@dataclass(frozen=True)
class CycleSplit:
    """Where one cycle's time went (s): the parts the row records."""

    work: float  # replies in -> command ready
    request: float
    send: float
    receive: float
    warm: float  # nan: not warmed


@dataclass(frozen=True)
class Decision:
    """What one cycle decided: the command, what the filter did, and the policy's part when walking."""

    command: SafeCommand
    report: FilterReport | None = None
    action: np.ndarray | None = None
    velocity: np.ndarray | None = None  # the velocity command the policy saw
    inference: float | None = None  # s


def _or_nan(value: Any) -> Any:
    return math.nan if value is None else value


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


class Ramp:
    """Minimum-jerk move from `start` to `goal` (model order): at least `min_s`, and long enough that no
    joint moves faster than `speed_rad_s`."""

    def __init__(self, start: np.ndarray, goal: np.ndarray, began: float, min_s: float, speed_rad_s: float
                 ) -> None:
        self.start, self.goal, self.began = start, goal, began
        distance = float(np.max(np.abs(goal - start)))
        # Minimum jerk peaks at 1.875 x the mean speed.
        self.duration = max(min_s, 1.875 * distance / speed_rad_s)

    def at(self, now: float) -> np.ndarray:
        s = min(max((now - self.began) / self.duration, 0.0), 1.0)
        blend = s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
        return self.start + (self.goal - self.start) * blend

    def done(self, now: float) -> bool:
        return now - self.began >= self.duration


class SitDown:
    """From `start` back to the default pose (as fast as a ramp may), a stand there, then the slow move to the
    rest pose; one path in time, like Ramp."""

    def __init__(self, start: np.ndarray, default: np.ndarray, rest: np.ndarray, began: float,
                 config: LoopConfig) -> None:
        self.back = Ramp(start, default, began, SIT_BACK_MIN_S, config.ramp_speed_rad_s)
        self.down = Ramp(default, rest, began + self.back.duration + config.sit_stand_s, config.sit_min_s,
                         config.sit_speed_rad_s)

    def at(self, now: float) -> np.ndarray:
        return self.back.at(now) if now < self.down.began else self.down.at(now)

    def done(self, now: float) -> bool:
        return self.down.done(now)


class DeployLoop:
    def __init__(self, robot: Robot, driver: PolicyDriver, bus: SafeBus, imu: ImuSource, safety: SafetyLayer,
                 clock: ControlClock, commands: CommandSource, log: RunLog, schedule: Schedule,
                 config: LoopConfig) -> None:
        self.robot, self.driver, self.bus, self.imu, self.safety = robot, driver, bus, imu, safety
        self.clock, self.commands, self.log, self.config = clock, commands, log, config
        self.machine = StateMachine(schedule, clock.now())
        self.times = CycleTimes()
        self.default = robot.array("default_position")
        self.rest = robot.rest_position()
        self.kp, self.kd = robot.array("kp"), robot.array("kd")
        self._pending: list[tuple[Event, str, EndReason]] = []
        self._ramp: Ramp | SitDown | None = None
        gains = robot.stance_balance if config.balance else None
        self._balance = AnkleBalance(robot, gains) if gains is not None else None
        self.started_at = math.nan
        self._walk_started_at = math.nan
        self._targets = self.default.copy()  # the last PD target sent: where a ramp back from WALK starts
        self._flags = np.zeros((2, len(robot.joints)), dtype=bool)
        self._command_clipped = False
        self.cycle_index = 0

    # ----------------------------------------------------------------------------------------------------
    # Requests from outside the loop (operator keys, signals): taken at the next cycle

    def request(self, event: Event, cause: str, end_reason: EndReason = EndReason.FINISHED) -> None:
        self._pending.append((event, cause, end_reason))

    def begin(self) -> None:
        """The connect checks passed: CONNECT -> PASSIVE; the session clock starts."""
        now = self.clock.now()
        self.started_at = now
        self._take(self.machine.request(Event.CONNECTED, now, "motors and IMU answer, no faults"), now)
        self.clock.start()

    # ----------------------------------------------------------------------------------------------------
    def run(self, after_cycle: Callable[[], None] | None = None) -> EndReason:
        """Cycles until DAMP has held `damp_hold_s`; any exception ends in DAMP with the motors braking.
        `after_cycle` runs after each cycle (the fault campaign injects faults and watches the robot there)."""
        try:
            while self.step():
                if after_cycle is not None:
                    after_cycle()
        except (Exception, KeyboardInterrupt) as exc:
            self._fail(exc)
        assert self.machine.end_reason is not None
        return self.machine.end_reason

    def step(self) -> bool:
        """One control cycle; False once the session is over."""
        tick = self.clock.wait_next_tick()
        t0 = time.perf_counter()
        self.bus.request_state()
        t1 = time.perf_counter()
        self.clock.wait_for_replies()
        warm = math.nan
        if self.config.warm_policy and self.machine.state in POLICY_STATES:
            started = time.perf_counter()
            self.driver.warm()
            warm = time.perf_counter() - started
        t2 = time.perf_counter()
        state = self.bus.receive(self.clock.reply_timeout_s)
        t3 = time.perf_counter()
        now = self.clock.now()
        imu = self.imu.latest()
        trip = self.safety.assess(state, imu, self.imu.age_s())
        if trip is not None:
            self._trip(trip, now)
        self._take_requests(now)
        ramp_done = self._ramp is not None and self._ramp.done(now)
        self._take(self.machine.automatic(now, ramp_done=ramp_done, stopped=self._stopped(now)), now)
        decision = self._compute(now, state, imu)
        t4 = time.perf_counter()
        self.bus.send(decision.command)
        t5 = time.perf_counter()
        self._record(now, tick, state, imu, decision, trip, CycleSplit(t4 - t3, t1 - t0, t5 - t4, t3 - t2, warm))
        t6 = time.perf_counter()
        self.log.flush()  # slack time: the command is out
        # The summary's work includes recording the row; the row itself holds the part before the send.
        self.times.work.add(t4 - t3 + t6 - t5)
        self.times.response.add(t5 - t3)
        self.times.flush.add(time.perf_counter() - t6)
        self.cycle_index += 1
        return not (self.machine.state is State.DAMP
                    and self.machine.time_in_state(now) >= self.config.damp_hold_s)

    # ----------------------------------------------------------------------------------------------------
    def _trip(self, trip: Trip, now: float) -> None:
        if self.machine.state is State.DAMP:
            return
        self.log.event(now - self.started_at, "trip", cause=trip.cause, detail=trip.detail,
                       joints=trip.joints, state=self.machine.state)
        transition = self.machine.request(Event.DAMP, now, f"safety: {trip.detail}", EndReason.SAFETY)
        self._take(transition, now)

    def _take_requests(self, now: float) -> None:
        for request in self.commands.operator_requests(self.machine, now):
            self._pending.append((request.event, request.cause, request.end_reason))
        elapsed = now - self.started_at
        # Once ending (by the operator, or a signal) the duration or the script's end must not count as a
        # second END: that releases the robot.
        asked = any(event is Event.END for event, *_ in self._pending)
        if self.machine.ending is None and self.machine.state is not State.DAMP and not asked:
            end = self._normal_end(now)
            if end is not None:
                self._pending.append((Event.END, end, EndReason.FINISHED))
        pending, self._pending = self._pending, []
        for event, cause, end_reason in pending:
            transition = self.machine.request(event, now, cause, end_reason)
            if transition is None:
                self.log.event(elapsed, "request_ignored", event=event, state=self.machine.state, cause=cause)
            self._take(transition, now)

    def _normal_end(self, now: float) -> str | None:
        """Why the session ends by itself now (the duration, the command script), or None."""
        duration = self.config.duration_s
        if duration is not None and now - self.started_at >= duration:
            return f"duration {duration:g} s over"
        if self.machine.state is State.WALK and self.commands.finished(now - self._walk_started_at):
            return "the command script ended"
        return None

    def _stopped(self, now: float) -> bool:
        """STOP may hand over: zero command long enough, and both feet on the floor by the gait clock."""
        if self.machine.state is not State.STOP or self.machine.time_in_state(now) < self.config.stop_settle_s:
            return False
        angle = 2.0 * math.pi * self.driver.phase
        both_down = abs(math.sin(angle)) < self.config.double_support
        return both_down and (self.driver.standing_clock == "holds" or math.cos(angle) > 0.0)

    def _take(self, transition: Transition | None, now: float) -> None:
        """Log a transition and do what entering its target state needs."""
        if transition is None:
            return
        self.log.event(now - self.started_at, "transition", source=transition.source,
                       target=transition.target, trigger=transition.event, cause=transition.cause)
        config = self.config
        if transition.target is State.RAMP:
            # From PASSIVE: from where the robot is; from the policy (STOP): from its last target, so nothing jumps.
            start = self._targets if transition.source in POLICY_STATES else self.safety.measured_position()
            self._ramp = Ramp(start, self.default, now, config.ramp_min_s, config.ramp_speed_rad_s)
        elif transition.target is State.SIT:
            # From the last target (the policy's in double support, the ramp's, the standing pose).
            self._ramp = SitDown(self._targets, self.default, self.rest, now, config)
        elif transition.target is State.WALK:
            self.driver.reset()
            self._walk_started_at = now

    def _velocity_command(self, now: float) -> np.ndarray:
        if self.machine.state is State.STOP:
            return np.zeros(3)
        wanted = self.commands.command(now - self._walk_started_at)
        command = self.driver.bound_command(wanted)
        clipped = bool((command != wanted).any())
        if clipped and not self._command_clipped:
            self.log.event(now - self.started_at, "command_clipped", wanted=wanted, sent=command)
        self._command_clipped = clipped
        return command

    def _compute(self, now: float, state: JointState, imu: ImuSample | None) -> Decision:
        current = self.machine.state
        if current is State.PASSIVE:
            return Decision(self.safety.passive())
        if current is State.DAMP:
            return Decision(self.safety.brake())
        assert imu is not None  # assess() trips to DAMP without one
        if current not in POLICY_STATES:
            return Decision(*self.safety.mit(self._held_target(current, now, imu), self.kp, self.kd))
        velocity = self._velocity_command(now)
        observation = self.driver.observe(now, velocity, state, imu)
        trip = self.safety.check_finite("observation", observation)
        if trip is not None:
            self._trip(trip, now)
            return Decision(self.safety.brake(), velocity=velocity)
        started = time.perf_counter()
        action = self.driver.act(observation)
        inference = time.perf_counter() - started
        trip = self.safety.check_finite("action", action)
        if trip is not None:
            self._trip(trip, now)
            return Decision(self.safety.brake(), None, action, velocity, inference)
        target = self.default.copy()
        target[self.driver.index] = self.driver.targets(action)
        return Decision(*self.safety.mit(target, self.kp, self.kd), action, velocity, inference)

    def _held_target(self, state: State, now: float, imu: ImuSample) -> np.ndarray:
        """The PD target of RAMP, STAND, SIT and REST; balanced by the ankles once the robot stands on them."""
        if state in (State.RAMP, State.SIT):
            assert self._ramp is not None
            target = self._ramp.at(now)
        else:
            target = self.default if state is State.STAND else self.rest
        # a ramp from PASSIVE may lift a hanging robot; one back from the policy has it on its feet
        from_policy = self.machine.history[-1].source in POLICY_STATES
        if self._balance is None or (state is State.RAMP and not from_policy):
            return target
        return self._balance.apply(target, np.asarray(imu.quaternion), np.asarray(imu.gyro))

    def _record(self, now: float, tick: Tick, state: JointState, imu: ImuSample | None, decision: Decision,
                trip: Trip | None, split: CycleSplit) -> None:
        times = self.times
        times.request.add(split.request)
        times.send.add(split.send)
        times.receive.add(split.receive)
        if not math.isnan(split.warm):
            times.warm.add(split.warm)
        times.lateness.add(tick.lateness)
        times.missed += tick.missed
        if decision.inference is not None:
            times.inference.add(decision.inference)
        command = decision.command.command
        mit = command.mode is Mode.MIT
        if mit:
            self._targets = command.position
        elapsed = now - self.started_at
        row: dict[str, Any] = {
            "time": elapsed, "state": STATES.index(self.machine.state), "mode": MODES.index(command.mode),
            "trip": TRIP_CAUSES.index(trip.cause if trip is not None else None), "lateness": tick.lateness,
            "missed": tick.missed, "work": split.work, "request": split.request, "send": split.send,
            "receive": split.receive, "warm": split.warm, "inference": _or_nan(decision.inference),
            "position": state.position, "velocity": state.velocity, "torque": state.torque,
            "temperature": state.temperature, "age": state.age_s, "fault": state.fault,
            "target": command.position if mit else math.nan,
            "action": _or_nan(decision.action), "command": _or_nan(decision.velocity),
            "imu_quaternion": _or_nan(imu and imu.quaternion), "imu_gyro": _or_nan(imu and imu.gyro),
            "tilt": self.safety.tilt, "lost": self.bus.stats.lost, "late": self.bus.stats.late,
            "rejected": self.bus.stats.rejected, "implausible": self.bus.stats.implausible,
        }
        report = decision.report
        if report is not None:
            row.update(position_clamped=report.position_clamped, rate_limited=report.rate_limited,
                       effort_limited=report.effort_limited, torque_estimate=report.torque_estimate)
            self._log_limit_onsets(elapsed, report)
        else:
            row["torque_estimate"] = math.nan
        self.log.cycle(row)

    def _log_limit_onsets(self, elapsed: float, report: FilterReport) -> None:
        """An event when a joint starts being clamped or pulled back (the cycle rows have every cycle)."""
        if not (report.position_clamped.any() or report.effort_limited.any()):
            self._flags[:] = False  # nothing is limited, so nothing starts being limited: the usual cycle
            return
        flags = np.stack([report.position_clamped, report.effort_limited])
        onsets = flags & ~self._flags
        self._flags = flags
        for kind, row in zip(("position_clamped", "effort_limited"), onsets, strict=True):
            if row.any():
                self.log.event(elapsed, kind, joints=[self.robot.joint_names[i] for i in np.flatnonzero(row)],
                               state=self.machine.state)

    def _fail(self, exc: BaseException) -> None:
        """An exception ended the loop: DAMP, brake for damp_hold_s as far as the bus still works."""
        now = self.clock.now()
        interrupted = isinstance(exc, KeyboardInterrupt)
        reason = EndReason.INTERRUPT if interrupted else EndReason.ERROR
        detail = "KeyboardInterrupt" if interrupted else "".join(traceback.format_exception_only(exc)).strip()
        state = self.machine.state
        self._take(self.machine.request(Event.DAMP, now, detail, reason), now)
        brake = self.safety.brake()
        failed: Exception | None = None
        try:
            self.bus.send(brake)  # first: the brake never waits on the record (events are written at flush)
        except Exception as second:
            failed = second
        self.log.event(now - self.started_at, "exception" if not interrupted else "interrupt", detail=detail,
                       traceback=None if interrupted else traceback.format_exc(), state=state)
        try:
            for _ in range(max(1, math.ceil(self.config.damp_hold_s / self.clock.period_s)) if not failed else 0):
                self.clock.wait_next_tick()
                self.bus.send(brake)
                self.bus.receive(self.clock.reply_timeout_s)
        except Exception as second:
            failed = second
        if failed is not None:  # the motors' command timeout brakes them from here
            self.log.event(self.clock.now() - self.started_at, "brake_failed", detail=repr(failed))
        self.log.flush()  # the motors are braked (or their timeout will): now the record
