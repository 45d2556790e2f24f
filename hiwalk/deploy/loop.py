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
the replies), the tick's lateness (jitter), the policy's warm-up and its inference: the moments of
cycle_times.CYCLE_MARKS on the loop's stopwatch; `CycleTimes.summary()` gives the figures the benchmark prints,
cycle_record.COLUMNS the row.
"""

from __future__ import annotations

import math
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hiwalk.deploy.balance import AnkleBalance
from hiwalk.deploy.clock import ControlClock, Tick
from hiwalk.deploy.console import CommandSource
from hiwalk.deploy.cycle_record import NO_REPORT, Cycle, Decision, cycle_row
from hiwalk.deploy.cycle_times import CycleStopwatch, CycleTimes
from hiwalk.deploy.policy_driver import PolicyDriver
from hiwalk.deploy.safety import FilterReport, LimitOnsets, SafeBus, SafetyLayer, Trip
from hiwalk.deploy.state_machine import EndReason, Event, Schedule, State, StateMachine, Transition
from hiwalk.deploy.telemetry import RunLog
from hiwalk.deploy.trajectories import Ramp, SitDown
from hiwalk.hal.bus import JointState
from hiwalk.hal.imu import ImuSource
from hiwalk.hal.imu_frames import ImuSample
from hiwalk.hal.protocol import Mode
from hiwalk.robot import Robot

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


class DeployLoop:
    """The controller of one session: its cycles from PASSIVE to the end in DAMP, each recorded (module doc)."""

    def __init__(self, robot: Robot, driver: PolicyDriver, bus: SafeBus, imu: ImuSource, safety: SafetyLayer,
                 clock: ControlClock, commands: CommandSource, log: RunLog, schedule: Schedule,
                 config: LoopConfig) -> None:
        self.robot, self.driver, self.bus, self.imu, self.safety = robot, driver, bus, imu, safety
        self.clock, self.commands, self.log, self.config = clock, commands, log, config
        self.machine = StateMachine(schedule, clock.now())
        self.times = CycleTimes()
        self.watch = CycleStopwatch()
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
        self._limits = LimitOnsets(len(robot.joints))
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
        watch = self.watch
        tick = self.clock.wait_next_tick()
        watch.mark("ticked")
        self.bus.request_state()
        watch.mark("requested")
        self.clock.wait_for_replies()
        watch.mark("waited")
        if self.config.warm_policy and self.machine.state in POLICY_STATES:
            self.driver.warm()
            watch.mark("warmed")
        else:
            watch.skip("warmed")
        state = self.bus.receive(self.clock.reply_timeout_s)
        watch.mark("received")
        now = self.clock.now()
        imu = self.imu.latest()
        trip = self.safety.assess(state, imu, self.imu.age_s())
        if trip is not None:
            self._trip(trip, now)
        self._take_requests(now)
        ramp_done = self._ramp is not None and self._ramp.done(now)
        self._take(self.machine.automatic(now, ramp_done=ramp_done, stopped=self._stopped(now)), now)
        decision = self._compute(now, state, imu)
        watch.mark("decided")
        self.bus.send(decision.command)
        watch.mark("sent")
        self._record(now, tick, state, imu, decision, trip)
        watch.mark("recorded")
        self.log.flush()  # slack time: the command is out
        watch.mark("flushed")
        self.times.add_cycle(watch, tick.lateness, tick.missed, decision.inference)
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
            self._ramp = SitDown(self._targets, self.default, self.rest, now, back_speed_rad_s=config.ramp_speed_rad_s,
                                 stand_s=config.sit_stand_s, min_s=config.sit_min_s, speed_rad_s=config.sit_speed_rad_s)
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
                trip: Trip | None) -> None:
        command = decision.command.command
        if command.mode is Mode.MIT:
            self._targets = command.position
        elapsed = now - self.started_at
        report = decision.report
        self.log.cycle(cycle_row(Cycle(elapsed, self.machine.state, trip, tick, state, imu, decision,
                                       NO_REPORT if report is None else report, command, self.watch.spans(),
                                       self.safety.tilt, self.bus.stats)))
        if report is not None:
            self._log_limit_onsets(elapsed, report)

    def _log_limit_onsets(self, elapsed: float, report: FilterReport) -> None:
        """An event when a joint starts being clamped or pulled back (the cycle rows have every cycle)."""
        for kind, joints in self._limits.onsets(report):
            self.log.event(elapsed, kind, joints=[self.robot.joint_names[i] for i in joints], state=self.machine.state)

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
