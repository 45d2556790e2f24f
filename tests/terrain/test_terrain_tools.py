"""`--terrain` in the tools: a bad value is one line naming the option, and the mock stands on the ground it
was given."""

import mujoco
import numpy as np
import pytest

from hiwalk.deploy import cli as deploy_cli
from hiwalk.deploy.cli import run_session
from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.session import EXIT_CODES
from hiwalk.eval import cli as eval_cli
from hiwalk.eval import play
from hiwalk.mock import cli as mock_cli
from hiwalk.mock.robot import MockRobot
from hiwalk.robot import load_robot
from hiwalk.terrain.config import parse_terrain

from ..deploy.conftest import policy_path, quick_options  # noqa: F401 (a fixture)

ROBOT = load_robot()
BAD = "steps:0.5"
EXPECTED = "argument --terrain: expected steps:SIZE with SIZE in (0, 0.3] m, got 'steps:0.5'"


@pytest.mark.parametrize("main, args", [
    (eval_cli.main, ["policies/hi_lstm.onnx"]),
    (play.main, ["policies/hi_lstm.onnx"]),
    (mock_cli.main, ["--can", "vcan0"]),
])
def test_the_tools_refuse_a_bad_terrain_in_one_line(main, args, capsys):
    with pytest.raises(SystemExit) as caught:
        main([*args, "--terrain", BAD])
    err = capsys.readouterr().err
    assert caught.value.code == 2 and EXPECTED in err and err.count("\n") == 1


def test_the_deploy_refuses_a_bad_terrain_and_a_terrain_without_the_mock(capsys, tmp_path):
    assert deploy_cli.main(["--mock", "--terrain", BAD]) == EXIT_CODES["usage"]
    assert EXPECTED in capsys.readouterr().err
    assert deploy_cli.main(["--terrain", "rough:0.05", "--runs", str(tmp_path)]) == EXIT_CODES["usage"]
    assert "--terrain needs --mock" in capsys.readouterr().err


def test_the_mock_stands_on_its_terrain_at_the_origin():
    mock = MockRobot(ROBOT, terrain=parse_terrain("steps:0.06"))
    floor = mock.model.geom("floor")
    assert floor.type[0] == mujoco.mjtGeom.mjGEOM_BOX and mock.model.nhfield == 0   # stairs are boxes alone
    only_floor, hit = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8), np.zeros(1, dtype=np.int32)
    away = 5.0 - mujoco.mj_ray(mock.model, mock.data, np.array([3.0, 0.0, 5.0]), np.array([0.0, 0.0, -1.0]),
                               only_floor, 1, -1, hit)
    assert away == pytest.approx(0.06 * 8, abs=1e-6)  # tile (0, 0) is a pit of 6 cm steps: 3 m out, 8 steps up
    sole = mock.data.site_xpos[[s for s in range(mock.model.nsite) if "sole" in mock.model.site(s).name]]
    np.testing.assert_allclose(sole[:, 2], 0.0, atol=0.005)   # the keyframe's soles on the ground at the origin


def test_a_lockstep_deploy_walks_on_the_mock_terrain(policy_path, tmp_path):  # noqa: F811
    options = quick_options(policy_path, tmp_path, command="0.2,0,0", mock_terrain=parse_terrain("rough:0.02"),
                            loop=LoopConfig(ramp_min_s=0.6, damp_hold_s=0.06, duration_s=2.5))
    assert run_session(options) == EXIT_CODES["finished"]
