"""hiwalk-train --identified: hiwalk-sysid's values become the training model's nominal motors (the centres the
draws go around), the latency range is centred on the identified delay, and the config records them."""

from __future__ import annotations

import pytest
import yaml

from hiwalk.robot import load_robot
from hiwalk.train.config import ConfigError, preset
from hiwalk.train.identified import read_identified, with_identified
from hiwalk.train.randomization import simulation_model

ROBOT = load_robot()
MOTORS = {"5047_36": {"armature": 0.02, "damping": 0.15, "frictionloss": 0.3, "kp_scale": 0.9, "kd_scale": 0.9,
                      "delay_s": 0.012},
          "4438_32": {"armature": 0.006, "delay_s": 0.012},
          "4538": {"frictionloss": 0.1, "delay_s": 0.012}}


def _identified(tmp_path, description_hash: str = ROBOT.description_hash):
    path = tmp_path / "identified.yaml"
    path.write_text(yaml.safe_dump({"motors": MOTORS, "identification": {"description_hash": description_hash}}))
    return path


def test_the_identified_motors_are_the_training_models_nominal_ones(tmp_path):
    cfg = with_identified(preset("default"), read_identified(_identified(tmp_path), ROBOT), ROBOT)
    assert cfg.randomization.identified["5047_36.armature"] == 0.02
    assert cfg.randomization.identified["4438_32.damping"] == ROBOT.motor_models["4438_32"].damping
    # 12 ms at 5 ms steps: about 2 steps, the default range (0, 4) is centred there already; 0-4 -> 0-4
    assert cfg.randomization.action_latency_physics_steps == (0, 4)
    model = simulation_model(ROBOT, cfg.randomization, 0.005)
    knee, elbow = model.joint("l_knee").dofadr[0], model.joint("l_elbow").dofadr[0]
    assert model.dof_armature[knee] == 0.02 and model.dof_frictionloss[knee] == 0.3
    assert model.dof_frictionloss[elbow] == 0.1
    assert model.actuator("l_knee").gainprm[0] == pytest.approx(0.9 * ROBOT.joints[3].kp)
    assert model.actuator("l_knee").biasprm[2] == pytest.approx(-0.9 * ROBOT.joints[3].kd)
    plain = simulation_model(ROBOT, preset("default").randomization, 0.005)
    assert plain.dof_armature[knee] == ROBOT.motor_models["5047_36"].armature


def test_a_long_identified_delay_moves_the_latency_range(tmp_path):
    motors = {name: {"delay_s": 0.030} for name in MOTORS}
    path = tmp_path / "slow.yaml"
    path.write_text(yaml.safe_dump({"motors": motors}))
    cfg = with_identified(preset("default"), read_identified(path, ROBOT), ROBOT)
    assert cfg.randomization.action_latency_physics_steps == (4, 8)  # centred on 6 steps of 5 ms, width kept


def test_an_identification_of_another_robot_description_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="description_hash"):
        read_identified(_identified(tmp_path, "0" * 64), ROBOT)


def test_the_policy_record_carries_the_identified_centres(tmp_path):
    import dataclasses
    import json

    from pydantic import TypeAdapter

    from hiwalk.policy_file import RandomizationRecord

    cfg = with_identified(preset("default"), read_identified(_identified(tmp_path), ROBOT), ROBOT)
    table = json.loads(json.dumps(dataclasses.asdict(cfg.randomization)))  # as the export writes it
    record = TypeAdapter(RandomizationRecord).validate_python(table)
    assert record["identified"]["5047_36.frictionloss"] == 0.3
