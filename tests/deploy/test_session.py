"""Hardware in the loop on the mock (virtual bus, lockstep): a whole session, every fault's reaction within
two cycles with its record in the logs, refusals before anything moves, and the command line's exit codes."""

from __future__ import annotations

import gc
import json
import math
import os
import re
import signal

import mujoco
import numpy as np
import pytest

from hiwalk.deploy.cli import main
from hiwalk.deploy.cycle_record import STATES, TRIP_CAUSES
from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.run_plots import plot_run
from hiwalk.deploy.safety import SafetyConfig, TripCause
from hiwalk.deploy.session import EXIT_CODES, Session, SessionError
from hiwalk.deploy.state_machine import EndReason, Event, State
from hiwalk.deploy.telemetry import read_cycles, read_events, read_meta
from hiwalk.hal.protocol import Fault, Mode
from hiwalk.mock import MockFaults

from .conftest import (
    ROBOT,
    all_braking,
    doctored_policy,
    pelvis_height,
    private_channels,
    quick_options,
    step_until,
    trips,
)

SOFT_MARGIN = SafetyConfig().soft_margin_rad


class ScriptedPolicy:
    """Stands in for OnnxPolicy: returns `action`, or what `fault` says from call number `from_call` on."""

    def __init__(self, action: np.ndarray, fault=None, from_call: int = 0) -> None:
        self.action, self.fault, self.from_call, self.calls, self.resets = action, fault, from_call, 0, 0
        self.warm_calls: list[int] = []  # how many calls had been made at each warm-up

    def reset(self) -> None:
        self.resets += 1

    def warm(self) -> None:
        self.warm_calls.append(self.calls)

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        self.calls += 1
        if self.fault is not None and self.calls > self.from_call:
            return self.fault(observation)
        return self.action


def test_a_full_session_ramps_stands_walks_and_stops(open_session):
    loop_config = LoopConfig(duration_s=0.02 + 2.0 + 2.0 + 10.0)  # passive, ramp, stand, then 10 s walking
    with open_session(passive_time=0.02, stand_time=2.0, loop=loop_config) as session:
        loop = session.loop
        heights, tilts, states = [], [], []
        while loop.step():
            heights.append(pelvis_height(session))
            tilts.append(loop.safety.tilt)
            states.append(loop.machine.state)
        targets = [t.target for t in loop.machine.history]
        assert targets[:4] == [State.PASSIVE, State.RAMP, State.STAND, State.WALK] and targets[-1] is State.DAMP
        entered = {t.target: t.time for t in loop.machine.history}
        assert entered[State.STAND] - entered[State.RAMP] >= 2.0
        held = np.isin(states, [State.RAMP, State.STAND])  # standing: pelvis at 0.46 m, fallen: under 0.3
        assert min(np.array(heights)[held]) > 0.43 and max(np.array(tilts)[held]) < 0.2
        standing_end = states.index(State.WALK) - 1
        # Upright when the policy starts (the model stands leaning back about 4 degrees under PD).
        assert heights[standing_end] > 0.44 and tilts[standing_end] < 0.12
        if loop.machine.end_reason is EndReason.SAFETY:  # an untrained policy may fall: then the tilt trips
            [trip] = trips(session)
            assert trip["cause"] == "tilt" and trip["state"] in ("walk", "stop", "sit")
        else:
            assert loop.machine.end_reason is EndReason.FINISHED
            assert targets[4:] == [State.STOP, State.SIT, State.REST, State.DAMP]
            assert entered[State.DAMP] - entered[State.WALK] >= 10.0
        loop.step()
        assert all_braking(session)
        assert session.policy.metadata.obs_dim == 53
        folder = session.folder
    cycles = read_cycles(folder)
    assert len(cycles["time"]) == loop.cycle_index
    assert {STATES[i] for i in np.unique(cycles["state"])} == set(targets)
    walking = np.isin(cycles["state"], [STATES.index(State.WALK), STATES.index(State.STOP)])
    assert np.isfinite(cycles["action"][walking]).all() and np.isnan(cycles["action"][~walking]).all()
    log = (folder / "can.log").read_text().splitlines()
    for channel in session.channels.values():
        directions = {line.rsplit(" ", 1)[1] for line in log if f" {channel} " in line}
        assert directions == {"T", "R"}, channel
    meta = read_meta(folder)
    assert meta["exit"] == "finished" and meta["timing"]["cycles"] == loop.cycle_index
    assert {p.name for p in plot_run(folder)} == {"joints.png", "torques.png", "orientation.png",
                                                  "arm_leg_phase.png", "timing.png"}


def tilt_the_base(session, angle: float = 0.8) -> None:
    data = session.mock.data
    quaternion = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quaternion, np.array([1.0, 0.0, 0.0]), angle)
    data.qpos[3:7] = quaternion
    mujoco.mj_forward(session.mock.model, data)


FAULTS = {
    "silent motor": (lambda s: setattr(s.mock.faults, "silent_motors", ("l_knee",)), TripCause.STALE_MOTOR),
    "fault code": (lambda s: s.mock.faults.fault_codes.update(r_ankle_pitch=int(Fault.DRIVER)),
                   TripCause.MOTOR_FAULT),
    "over temperature": (lambda s: setattr(s.mock.faults, "temperature_ramp_c_per_s", 3000.0),
                         TripCause.OVER_TEMPERATURE),
    "IMU dropout": (lambda s: setattr(s.mock.faults, "imu_dropout", True), TripCause.STALE_IMU),
    "tilt": (tilt_the_base, TripCause.TILT),
}


@pytest.mark.parametrize("fault", list(FAULTS))
def test_a_fault_brakes_the_motors_within_two_cycles_and_is_logged(open_session, fault):
    inject, cause = FAULTS[fault]
    # A silent motor is held at its last reading until its command timeout nears (80 ms of 100: 5 cycles).
    cycles = 5 if cause is TripCause.STALE_MOTOR else 2
    with open_session(stand_time=None) as session:
        loop = session.loop
        step_until(session, State.STAND)
        for _ in range(5):
            loop.step()
        inject(session)
        for _ in range(cycles):
            loop.step()
            if loop.machine.state is State.DAMP:
                break
        assert loop.machine.state is State.DAMP, f"{fault}: no DAMP after {cycles} cycles"
        assert loop.machine.end_reason is EndReason.SAFETY
        loop.step()
        assert all_braking(session, except_joints=session.mock.faults.silent_motors)
        [trip] = trips(session)
        assert trip["cause"] == cause.value and trip["state"] == "stand"
        folder = session.folder
    cycles = read_cycles(folder)
    row = np.flatnonzero(cycles["trip"])[0]  # the first: a lasting fault shows in every cycle after
    assert TRIP_CAUSES[cycles["trip"][row]] is cause
    assert STATES[cycles["state"][row]] is State.DAMP and STATES[cycles["state"][row - 1]] is State.STAND
    assert read_meta(folder)["exit"] == "finished"  # the fixture's close; the CLI maps SAFETY to exit 5


def test_a_nan_action_brakes_within_the_cycle(open_session):
    with open_session() as session:
        loop = session.loop
        loop.driver.policy = ScriptedPolicy(np.zeros(14), fault=lambda obs: np.full(14, np.nan), from_call=3)
        step_until(session, State.WALK)
        for _ in range(4):
            loop.step()
        assert loop.machine.state is State.DAMP and loop.driver.policy.calls == 4
        [trip] = trips(session)
        assert trip["cause"] == "non_finite" and "action" in trip["detail"] and trip["state"] == "walk"
        loop.step()
        assert all_braking(session)


def test_an_out_of_limit_target_is_clamped_at_once_not_damped(open_session):
    knee = ROBOT.joint_names.index("l_knee")
    action = np.zeros(14)
    action[list(ROBOT.policy_joint_names).index("l_knee")] = -10.0  # default 0.5 - 2.5 rad: past the 0 limit
    with open_session() as session:
        loop = session.loop
        loop.driver.policy = ScriptedPolicy(action)
        step_until(session, State.WALK)
        for _ in range(10):
            loop.step()
        assert loop.machine.state is State.WALK
        folder = session.folder
    cycles = read_cycles(folder)
    walking = np.flatnonzero(cycles["state"] == STATES.index(State.WALK))
    assert cycles["position_clamped"][walking, knee].all()  # from the first walking cycle on
    assert cycles["target"][walking, knee].min() >= SOFT_MARGIN - 1e-6
    assert cycles["target"][walking[-1], knee] == pytest.approx(SOFT_MARGIN, abs=0.02)
    clamps = [e for e in read_events(folder) if e["kind"] == "position_clamped"]
    assert clamps and clamps[0]["joints"] == ["l_knee"] and clamps[0]["state"] == "walk"


def test_an_exception_in_the_loop_ends_in_damp_with_the_motors_braking(open_session):
    def explode(observation):
        raise RuntimeError("the policy crashed")

    with open_session() as session:
        loop = session.loop
        loop.driver.policy = ScriptedPolicy(np.zeros(14), fault=explode, from_call=2)
        assert loop.run() is EndReason.ERROR
        assert all_braking(session)
        [event] = [e for e in read_events(session.folder) if e["kind"] == "exception"]
        assert "the policy crashed" in event["detail"] and event["state"] == "walk"


def test_a_session_keeps_the_collector_off_the_heap_it_opened_with_and_gives_it_back(open_session):
    """A full collection of a big heap takes longer than the motors' command timeout (docs/reliability.md)."""
    def end_the_session(observation):
        raise RuntimeError("the end")

    frozen_while_running: list[int] = []
    with open_session() as session:
        session.loop.driver.policy = ScriptedPolicy(np.zeros(14), fault=end_the_session, from_call=3)
        assert session.loop.run(after_cycle=lambda: frozen_while_running.append(gc.get_freeze_count())) \
            is EndReason.ERROR
    assert frozen_while_running and min(frozen_while_running) > 0
    assert gc.get_freeze_count() == 0


@pytest.mark.parametrize(("change", "message"), [
    (lambda m: m.update(description_hash="0123456789abcdef"), "description hash"),
    (lambda m: m["joint_names"].reverse(), "joint order differs at action 0"),
    (lambda m: m["observation"]["actor_terms"].reverse(), "observation"),
])
def test_a_policy_for_another_description_is_refused_before_anything_opens(policy_path, tmp_path, capsys,
                                                                           change, message):
    policy = doctored_policy(policy_path, tmp_path / "other.onnx", change)
    runs = tmp_path / "runs"
    code = main(["--policy", str(policy), "--mock", "--lockstep", "--can", private_channels(), "--runs",
                 str(runs), "--duration", "1"])
    assert code == EXIT_CODES["refused"] == 3
    assert message in capsys.readouterr().err
    assert not runs.exists()  # refused before the run folder, the mock or the bus existed


def test_can_vcan0_without_socketcan_says_so_and_runs_with_the_mock(policy_path, tmp_path, capsys):
    common = ["--can", "vcan0", "--policy", str(policy_path), "--runs", str(tmp_path)]
    assert main(common) == EXIT_CODES["hardware"]
    err = capsys.readouterr().err
    assert "no SocketCAN support" in err and "hiwalk-deploy --mock" in err and "Traceback" not in err
    assert main([*common, "--mock", "--lockstep", "--duration", "1"]) == EXIT_CODES["finished"]
    assert "vcan3" in capsys.readouterr().out  # one numbered name stands for the robot's four ports


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, "terminate"), (signal.SIGINT, "interrupt")])
def test_a_signal_while_connecting_is_one_line_and_a_run_folder_with_its_ending(policy_path, tmp_path, capsys,
                                                                               monkeypatch, signum, code):
    probe = Session.connect

    def connect_interrupted(session):
        os.kill(os.getpid(), signum)  # the handler runs here, inside the probe's caller
        probe(session)

    monkeypatch.setattr(Session, "connect", connect_interrupted)
    before = signal.getsignal(signum)
    assert main(["--policy", str(policy_path), "--mock", "--lockstep", "--can", private_channels(),
                 "--runs", str(tmp_path), "--duration", "1"]) == EXIT_CODES[code]
    err = capsys.readouterr().err.strip()
    assert err == f"hiwalk-deploy: {signal.Signals(signum).name} before the motors were driven: nothing moved"
    [folder] = tmp_path.iterdir()
    meta = read_meta(folder)
    assert meta["exit"] == code and meta["exit_code"] == EXIT_CODES[code] and meta["ended"]
    assert signal.getsignal(signum) is before  # the handler is given back


def test_the_default_mock_session_runs_in_real_time(policy_path, tmp_path):
    code = main(["--policy", str(policy_path), "--mock", "--can", private_channels(), "--runs", str(tmp_path),
                 "--duration", "0.6", "--rest-time", "0"])
    assert code == EXIT_CODES["finished"]
    [folder] = tmp_path.iterdir()
    meta = read_meta(folder)
    cycles = read_cycles(folder)
    assert not meta["options"]["lockstep"] and meta["timing"]["cycles"] == len(cycles["time"])
    wall = [e["wall"] for e in read_events(folder) if e["kind"] == "transition"]
    assert wall[-1] - wall[0] >= 0.6 * 0.95  # the simulated time took (at least) as long on the wall clock
    assert math.isfinite(meta["timing"]["jitter_p99_ms"])
    json.dumps(meta)


@pytest.mark.parametrize(("faults", "message"), [
    (MockFaults(fault_codes={"l_hip_roll": int(Fault.UNDER_VOLTAGE)}), "l_hip_roll: bus under-voltage"),
    (MockFaults(silent_motors=("r_elbow",)), "r_elbow (can3 id 4)"),
])
def test_connect_refuses_a_faulted_or_silent_motor_before_anything_moves(policy_path, tmp_path, faults,
                                                                         message):
    session = Session(quick_options(policy_path, tmp_path, mock_faults=faults))
    try:
        session.open()
        with pytest.raises(SessionError, match=re.escape(message)) as refusal:
            session.connect()
        assert refusal.value.code == "hardware"
        assert session.loop.machine.state is State.CONNECT and session.loop.cycle_index == 0
        assert all(mode is Mode.STOP for mode in session.mock.firmware.mode)  # no command ever reached them
    finally:
        session.close("hardware", "refused")


def test_every_start_of_the_policy_resets_its_memory(open_session):
    with open_session(stand_time=None) as session:
        loop = session.loop
        policy = ScriptedPolicy(np.zeros(14))
        loop.driver.policy = policy
        step_until(session, State.STAND)
        loop.request(Event.WALK, "operator")
        step_until(session, State.WALK)  # the cycle that enters WALK runs the policy once
        for _ in range(5):
            loop.step()
        loop.request(Event.STAND, "operator")
        step_until(session, State.RAMP)  # the policy stops stepping first (STOP), with the memory it walked with
        calls = policy.calls
        assert policy.resets == 1 and calls > 6
        step_until(session, State.STAND)
        loop.request(Event.WALK, "operator")
        loop.step()
        assert policy.resets == 2 and policy.calls == calls + 1


@pytest.mark.parametrize(("extra", "message"), [
    (["--mock", "--lockstep", "--command", "missing.yaml"], "no such command script"),
    (["--lockstep"], "--lockstep needs --mock"),
    (["--mock", "--lockstep", "--can", "a,b"], "expected 4 channels"),
])
def test_bad_usage_is_one_line_and_exit_2(policy_path, tmp_path, capsys, extra, message):
    assert main(["--policy", str(policy_path), "--runs", str(tmp_path), *extra]) == EXIT_CODES["usage"]
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


class BusSpy:
    """The loop's SafeBus, with every call the loop makes recorded in order."""

    def __init__(self, bus) -> None:
        self.bus, self.calls = bus, []

    def request_state(self) -> None:
        self.calls.append("request")
        self.bus.request_state()

    def receive(self, timeout_s: float):
        self.calls.append("receive")
        return self.bus.receive(timeout_s)

    def send(self, command) -> None:
        self.calls.append(command)
        self.bus.send(command)

    @property
    def stats(self):
        return self.bus.stats


def test_each_cycle_sends_the_command_it_computed_from_the_state_it_asked_for(open_session):
    with open_session(stand_time=None) as session:
        loop = session.loop
        step_until(session, State.RAMP)
        spy = loop.bus = BusSpy(loop.bus)
        for _ in range(5):
            loop.step()
        folder = session.folder
    assert spy.calls[0::3] == ["request"] * 5 and spy.calls[1::3] == ["receive"] * 5
    sent = np.array([command.command.position for command in spy.calls[2::3]])
    targets = read_cycles(folder)["target"][-5:]
    # Each cycle's command goes out in that cycle: a loop that sent it at the next tick would lag a row behind.
    np.testing.assert_allclose(sent, targets.astype(float), atol=1e-6)
    assert not np.allclose(sent[1:], sent[:-1])  # the ramp moves, so a lag would show


@pytest.mark.parametrize("warm", [True, False])
def test_walking_cycles_warm_the_policy_before_its_call_and_only_when_asked(open_session, warm):
    loop_config = LoopConfig(ramp_min_s=0.6, damp_hold_s=0.06, warm_policy=warm)
    with open_session(stand_time=None, loop=loop_config) as session:
        loop = session.loop
        policy = ScriptedPolicy(np.zeros(14))
        loop.driver.policy = policy
        step_until(session, State.STAND)
        loop.request(Event.WALK, "operator")
        step_until(session, State.WALK)  # entering WALK: the policy runs, nothing warmed it
        for _ in range(4):
            loop.step()
        folder = session.folder
    # Each walking cycle after the first warms once, before its own call.
    assert policy.warm_calls == ([1, 2, 3, 4] if warm else [])
    assert loop.times.warm.count == len(policy.warm_calls)
    cycles = read_cycles(folder)
    walking = cycles["state"] == STATES.index(State.WALK)
    warmed = np.isfinite(cycles["warm"])
    assert list(warmed[walking]) == [False] + [warm] * 4 and not warmed[~walking].any()


def test_warming_changes_no_action(open_session):
    actions = []
    for warm in (True, False):
        loop_config = LoopConfig(ramp_min_s=0.6, damp_hold_s=0.06, warm_policy=warm, duration_s=2.0)
        with open_session(loop=loop_config) as session:
            session.run()
            folder = session.folder
        cycles = read_cycles(folder)
        actions.append(cycles["action"][cycles["state"] == STATES.index(State.WALK)])
    assert len(actions[0]) > 40
    np.testing.assert_array_equal(actions[0], actions[1])


def test_the_safety_values_in_force_are_printed_at_the_start_and_recorded(policy_path, tmp_path, capsys):
    code = main(["--policy", str(policy_path), "--mock", "--lockstep", "--can", private_channels(), "--runs",
                 str(tmp_path), "--duration", "0.1", "--max-tilt", "0.5"])
    assert code == EXIT_CODES["finished"]
    [line] = [line for line in capsys.readouterr().out.splitlines() if "safety in force" in line]
    assert "command_timeout_ms 100" in line and "max_tilt_rad 0.5" in line and "k_angle" in line
    in_force = read_meta(next(tmp_path.iterdir()))["safety_in_force"]
    assert in_force["command_timeout_ms"] == ROBOT.can.command_timeout_ms and in_force["max_tilt_rad"] == 0.5
    assert in_force["max_motor_age_ms"] == pytest.approx(ROBOT.can.command_timeout_ms - 20.0)
