"""A MuJoCo Hi that speaks the motors' CAN protocol, for rehearsing the deploy stack without the robot."""

from hiwalk.mock.robot import MockFaults, MockRobot, MockStats

__all__ = ["MockFaults", "MockRobot", "MockStats"]
