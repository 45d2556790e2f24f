"""The mock's motor model (hiwalk.mock.actuators): read from a file over robot.yaml's values, refused in one line
naming the file and field, and acting as its terms say through the real bus."""

from __future__ import annotations

import numpy as np
import pytest

from hiwalk.mock import MockRobot
from hiwalk.mock.actuators import MOTOR_TERMS, ActuatorFileError, ActuatorModel
from hiwalk.robot import load_robot

ROBOT = load_robot()
INDEX = {name: i for i, name in enumerate(ROBOT.joint_names)}


def _write(tmp_path, text: str):
    path = tmp_path / "actuators.yaml"
    path.write_text(text)
    return path


def test_a_file_overrides_robot_yaml_by_motor_model_then_by_joint(tmp_path):
    path = _write(tmp_path, 'motors:\n  "5047_36": {armature: 0.02, delay_s: 0.004}\n'
                            "joints:\n  l_knee: {armature: 0.03}\n")
    model = ActuatorModel.from_file(path, ROBOT)
    defaults = ActuatorModel.defaults(ROBOT)
    big = [i for i, j in enumerate(ROBOT.joints) if j.motor.model.name == "5047_36"]
    expected = defaults["armature"].copy()
    expected[big] = 0.02
    expected[INDEX["l_knee"]] = 0.03
    np.testing.assert_array_equal(model["armature"], expected)
    assert set(np.flatnonzero(model["delay_s"])) == set(big)
    np.testing.assert_array_equal(model["damping"], defaults["damping"])
    assert {term.name for term in MOTOR_TERMS} == set(model.values)


@pytest.mark.parametrize(("text", "says"), [
    ('motors:\n  "5047_36": {armature: -0.1}\n', "motors.5047_36.armature: "),
    ('motors:\n  "5047_36": {armatur: 0.1}\n', "motors.5047_36.armatur: unknown field"),
    ('motors:\n  "9999": {armature: 0.1}\n', "motors.9999: unknown motor model"),
    ("joints:\n  l_kne: {damping: 0.1}\n", "joints.l_kne: unknown joint"),
    ('motors:\n  "5047_36": {torque_limit: 0}\n', "motors.5047_36.torque_limit: "),
    ("motors: [1, 2]\n", "motors: "),
    ("motors: {a: 1\n", "not valid YAML"),
])
def test_a_malformed_file_gets_one_line_naming_the_file_and_field(tmp_path, text, says):
    path = _write(tmp_path, text)
    with pytest.raises(ActuatorFileError) as caught:
        ActuatorModel.from_file(path, ROBOT)
    message = str(caught.value)
    assert message.startswith(str(path)) and says in message and "\n" not in message


def test_the_joint_terms_reach_the_simulated_model(tmp_path):
    path = _write(tmp_path, 'motors:\n  "4538": {armature: 0.05, damping: 0.3, frictionloss: 0.2}\n')
    mock = MockRobot(ROBOT, initial="hanging", actuators=ActuatorModel.from_file(path, ROBOT))
    dof = mock.model.joint("l_elbow").dofadr[0]
    assert (mock.model.dof_armature[dof], mock.model.dof_damping[dof], mock.model.dof_frictionloss[dof]) == (
        0.05, 0.3, 0.2)
    knee = mock.model.joint("l_knee").dofadr[0]
    assert mock.model.dof_armature[knee] == ROBOT.motor_models["5047_36"].armature


def _step_response(make_rig, tmp_path, text: str | None, joint: str, seconds: float = 0.3) -> np.ndarray:
    """The joint's position every physics step after a step in its target (the hung robot, gravity fed
    forward by holding the default pose first)."""
    actuators = ActuatorModel.from_file(_write(tmp_path, text), ROBOT) if text else None
    with make_rig("hanging", actuators=actuators) as rig:
        target = ROBOT.array("default_position")
        rig.hold(rig.mit(target), 1.0)
        moved = target.copy()
        moved[INDEX[joint]] += 0.1
        rig.bus.send(rig.mit(moved))
        trace = []
        for _ in range(round(seconds / rig.mock.physics_dt)):
            rig.mock.advance(rig.mock.physics_dt)
            trace.append(rig.mock.joint_positions()[INDEX[joint]])
        return np.array(trace) - trace[0]


def test_the_delay_holds_a_command_back_by_its_time(make_rig, tmp_path):
    plain = _step_response(make_rig, tmp_path, None, "l_knee")
    late = _step_response(make_rig, tmp_path, 'motors:\n  "5047_36": {delay_s: 0.006}\n', "l_knee")
    crossing = [int(np.argmax(trace > 0.02)) for trace in (plain, late)]
    assert crossing[1] - crossing[0] == 6  # physics steps of 1 ms
    assert np.abs(late[:6]).max() < 1e-4 < 1e-3 < plain[5]


def test_a_gain_error_changes_the_stiffness(make_rig, tmp_path):
    plain = _step_response(make_rig, tmp_path, None, "l_shoulder_pitch", 1.0)
    soft = _step_response(make_rig, tmp_path, 'motors:\n  "4538": {kp_scale: 0.5, kd_scale: 0.5}\n',
                          "l_shoulder_pitch", 1.0)
    assert np.argmax(soft > 0.05) > 1.2 * np.argmax(plain > 0.05) > 0


def test_the_speed_envelope_takes_torque_away_at_speed():
    from hiwalk.mock.firmware import MotorFirmware

    firmware = MotorFirmware(np.array([10.0, 10.0]), np.array([50.0, 50.0]), 1.0)
    firmware.set_motor_model(np.ones(2), np.ones(2), np.array([20.0, 20.0]))
    from hiwalk.hal.protocol import Mode, MotorCommand

    for i in range(2):
        firmware.command(i, MotorCommand(Mode.MIT, position=0.0, velocity=0.0, torque=100.0, kp=0.0, kd=0.0), 0.0)
    torque = firmware.step(np.zeros(2), np.array([10.0, -10.0]), 0.0)
    np.testing.assert_allclose(torque, [5.0, 10.0])  # driving along its motion at half the no-load speed: half


def test_the_commands_refuse_a_bad_actuator_file_in_one_line(tmp_path, caplog):
    from hiwalk.deploy.cli import main as deploy
    from hiwalk.mock.cli import main as mock

    path = _write(tmp_path, 'motors:\n  "5047_36": {damping: fast}\n')
    assert mock(["--can", "vcan0", "--actuators", str(path)]) == 2
    assert deploy(["--mock", "--lockstep", "--actuators", str(path), "--runs", str(tmp_path / "runs")]) == 2
    assert deploy(["--actuators", str(path), "--runs", str(tmp_path / "runs")]) == 2  # not the mock
    lines = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    assert len(lines) == 3 and all("\n" not in line for line in lines)
    assert f"{path}: motors.5047_36.damping" in lines[0] and f"{path}: motors.5047_36.damping" in lines[1]
    assert "--actuators needs --mock" in lines[2]
