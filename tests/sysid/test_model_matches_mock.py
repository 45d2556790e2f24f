"""The fit's model is the mock's own dynamics: the hung mock driven by wire-encoded MIT commands and hiwalk-sysid's
rollout of the same targets at the same motor model move the joints alike (to 1e-5 rad), a changed armature
included (the mock refreshes MuJoCo's derived constants; without that, friction behaved differently)."""

from __future__ import annotations

import mujoco
import numpy as np
import yaml
from mujoco import sysid

from hiwalk.deploy.excitation import Excitation, ExcitationConfig
from hiwalk.hal.protocol import Mode, MotorCommand, decode_command, encode_command, firmware_table
from hiwalk.hal.transmission import Transmission
from hiwalk.mock.actuators import ActuatorModel
from hiwalk.mock.robot import MockRobot
from hiwalk.robot import load_robot
from hiwalk.sysid.parameters import fit_parameters, motor_groups
from hiwalk.sysid.rollouts import HangingRollout, initial_state
from hiwalk.sysid.runs import Segment
from hiwalk.sysid.wire import wire_targets

ROBOT = load_robot()
MOTORS = {"5047_36": {"armature": 0.02, "damping": 0.15, "frictionloss": 0.2, "kp_scale": 0.9, "kd_scale": 0.9},
          "4438_32": {"armature": 0.006, "damping": 0.05, "frictionloss": 0.1, "kp_scale": 1.1, "kd_scale": 1.1},
          "4538": {"armature": 0.015, "damping": 0.18, "frictionloss": 0.15, "kp_scale": 0.95, "kd_scale": 0.95}}


def test_the_hung_mock_and_the_fits_rollout_agree(tmp_path):
    path = tmp_path / "motors.yaml"
    path.write_text(yaml.safe_dump({"motors": MOTORS}))
    mock = MockRobot(ROBOT, initial="hanging", actuators=ActuatorModel.from_file(path, ROBOT))
    dt, period, seconds = mock.physics_dt, 0.02, 1.5
    excitation = Excitation(ROBOT, ExcitationConfig(duration_s=seconds, fade_s=0.2, amplitude_rad=0.1))
    times = np.arange(0.0, seconds, period)
    targets = ROBOT.array("default_position") + np.stack([excitation.offsets(t) for t in times])
    transmission, table = Transmission(ROBOT), firmware_table(ROBOT.can.firmware)
    kp, kd = transmission.joint_to_motor_gains(ROBOT.array("kp"), ROBOT.array("kd"))
    start = mock.joint_positions()
    trace = []
    for row in targets:
        for i, position in enumerate(transmission.joint_to_motor_position(row)):
            frame = encode_command(1, MotorCommand(Mode.MIT, float(position), kp=float(kp[i]), kd=float(kd[i])),
                                   table=table)
            mock.firmware.command(i, decode_command(*frame, table=table)[1], mock.sim_time)
        for _ in range(round(period / dt)):
            mock.advance(dt)
            trace.append(mock.joint_positions())
    trace = np.array(trace)

    params = fit_parameters(ROBOT)
    vector = []
    for model, joints in motor_groups(ROBOT).items():
        motor, truth = joints[0].motor.model, MOTORS[model]
        vector += [truth["armature"] / motor.armature, truth["damping"] / motor.damping,
                   truth["frictionloss"] / 0.1, truth["kp_scale"], 0.0]
    params.update_from_vector(np.array(vector))
    from hiwalk.sysid.model import hanging_spec

    spec = hanging_spec(ROBOT, dt)
    for parameter in params.values():
        parameter.apply_modifier(spec)
    model = spec.compile()
    segment = Segment("test", times, targets, np.tile(start, (len(times), 1)), np.zeros_like(targets), "")
    control = sysid.TimeSeries(times, wire_targets(ROBOT, targets), sysid.TimeSeries.compute_all_control_mapping(model))
    rollout = HangingRollout(ROBOT, dt)
    ctrl = rollout.controls(control, np.zeros(len(ROBOT.joints)))
    (result,) = sysid.sysid_rollout(models=[model], datas=[mujoco.MjData(model)], control_signal=[ctrl],
                                    initial_states=[initial_state(model, ROBOT, segment)])
    columns = 1 + np.array([model.joint(name).qposadr[0] for name in ROBOT.joint_names])
    simulated = result.state.data[:, columns]  # up to the last target's time
    trace = trace[: len(simulated)]
    assert np.ptp(trace, axis=0).min() > 1e-3  # every joint moved (the light wrists against friction least)
    np.testing.assert_allclose(simulated, trace, atol=1e-5)
