"""A normal end brings the mock robot to rest standing (lockstep): it has not fallen 3 s after the end, from
walking with the shipped policy or from standing, and the motors brake only when the rest hold is released."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.session import Session
from hiwalk.deploy.state_machine import Event, State
from hiwalk.shipped import DEFAULT_POLICY

from .conftest import ROBOT, all_braking, quick_options

AFTER_END_S = 3.0


def tilt(session: Session) -> float:
    """The pelvis z axis against the world's, from the simulation itself."""
    x, y = session.mock.data.qpos[4:6]  # the quaternion's x and y (w, x, y, z from qpos[3])
    return math.acos(min(1.0, 1.0 - 2.0 * (x * x + y * y)))


def stay(loop, state: State, seconds: float) -> None:
    """Cycle the loop until it has been in `state` for `seconds`."""
    while not (loop.machine.state is state and loop.machine.time_in_state(loop.clock.now()) >= seconds):
        assert loop.step()


@pytest.mark.parametrize("walk_s", [2.0, None], ids=["walking", "standing"])
def test_a_normal_end_leaves_the_mock_robot_up(tmp_path, walk_s):
    options = quick_options(DEFAULT_POLICY, tmp_path / "runs", command="0.4,0,0",
                            stand_time=0.3 if walk_s is not None else None, rest_time=None,
                            loop=LoopConfig(ramp_min_s=1.0, duration_s=6.0))  # over while coming to rest
    session = Session(options)
    try:
        session.open()
        session.connect()
        loop = session.loop
        waiting_in = State.WALK if walk_s is not None else State.STAND
        stay(loop, waiting_in, walk_s or 1)
        loop.request(Event.END, "operator")
        ended_at = loop.clock.now()
        heights, tilts, states = [], [], []
        while loop.clock.now() - ended_at < AFTER_END_S:
            assert loop.step(), loop.machine.history[-1].cause
            heights.append(float(session.mock.data.qpos[2]))
            tilts.append(tilt(session))
            states.append(loop.machine.state)
        assert max(tilts) < 0.3 and min(heights) > 0.35  # standing: pelvis 0.46 m; fallen: under 0.15 m
        assert State.SIT in states and State.DAMP not in states
        # rest_time None: held at the rest pose under PD until released, however long that takes; the duration
        # that ran out meanwhile is not a second end (which would release the robot)
        while loop.machine.state is not State.REST:
            assert loop.step()
        for _ in range(25):
            assert loop.step()
        assert loop.machine.state is State.REST
        np.testing.assert_allclose(loop.safety.measured_position(), ROBOT.rest_position(), atol=0.2)
        loop.request(Event.END, "operator: released")
        while loop.step():
            pass
        assert all_braking(session)
    finally:
        session.close("finished", None)


def test_the_end_of_the_command_script_starts_the_rest(open_session, tmp_path):
    script = tmp_path / "short.yaml"
    script.write_text("- {time: 0, vx: 0.0, vy: 0, wz: 0}\n- {time: 0.2}\n")
    with open_session(command=str(script)) as session:
        loop = session.loop
        while loop.machine.state is not State.STOP:
            assert loop.step()
        end = loop.machine.history[-1]
        assert end.source is State.WALK and end.cause == "the command script ended"
        walked = next(t.time for t in loop.machine.history if t.target is State.WALK)
        assert 0.2 <= end.time - walked < 0.2 + 0.021  # the cycle that reached the end row


def test_leaving_walk_for_standing_stops_stepping_first_and_stays_up(tmp_path):
    """Key h at 0.4 m/s: cut off mid-stride and ramped straight to the default pose, the mock's Hi fell forward
    (tilt trip); after the policy's stop it stands."""
    options = quick_options(DEFAULT_POLICY, tmp_path / "runs", command="0.4,0,0", stand_time=0.3, rest_time=None)
    session = Session(options)
    try:
        session.open()
        session.connect()
        loop = session.loop
        stay(loop, State.WALK, 3.0)
        loop.request(Event.STAND, "operator")
        asked_at, tilts = loop.clock.now(), []
        while loop.clock.now() - asked_at < 5.0:
            assert loop.step(), loop.machine.history[-1].cause
            tilts.append(tilt(session))
        assert loop.machine.state is State.STAND and max(tilts) < 0.2
        after_walk = [t.target for t in loop.machine.history][-3:]
        assert after_walk == [State.STOP, State.RAMP, State.STAND]
    finally:
        session.close("finished", None)
