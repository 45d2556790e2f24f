"""The policy the repository ships: it fits this robot description, and through the whole deploy stack on the
mock (virtual bus, lockstep) it walks the demo command sequence forward without a fall or a safety trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.state_machine import EndReason, State
from hiwalk.policy import OnnxPolicy, check_compatible
from hiwalk.shipped import DEFAULT_POLICY

from .conftest import ROBOT, pelvis_height, quick_options, trips

DEMO_COMMANDS = Path(__file__).resolve().parents[2] / "policies" / "demo_commands.yaml"


def test_the_shipped_policy_fits_the_robot_description() -> None:
    policy = OnnxPolicy(DEFAULT_POLICY)
    check_compatible(policy.metadata, ROBOT, where=policy.path)
    assert policy.is_recurrent and policy.metadata.arch == "lstm"


def test_the_shipped_policy_walks_forward_on_the_mock_without_a_trip(tmp_path) -> None:
    from hiwalk.deploy.session import Session

    walk_s = 12.0   # the demo's first segment: forward at 0.4 m/s
    options = quick_options(DEFAULT_POLICY, tmp_path / "runs", command=str(DEMO_COMMANDS),
                            loop=LoopConfig(ramp_min_s=2.0, duration_s=0.02 + 2.0 + 0.3 + walk_s))
    session = Session(options)
    try:
        session.open()
        session.connect()
        loop = session.loop
        heights, xs = [], []
        while loop.step():
            if loop.machine.state is State.WALK:
                heights.append(pelvis_height(session))
                xs.append(float(session.mock.data.qpos[0]))
        assert loop.machine.end_reason is EndReason.FINISHED, trips(session)
        assert min(heights) > 0.38
        # commanded 0.4 m/s: well over half of it, in the heading the robot started with (+x)
        assert xs[-1] - xs[0] > 0.5 * 0.4 * (walk_s - 2.0)
        assert np.isfinite(xs).all()
    finally:
        session.close("finished", None)
