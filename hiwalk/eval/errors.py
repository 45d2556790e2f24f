"""What evaluation reports as bad input: its own error, and every error its commands end with in one line."""

from hiwalk.deploy.telemetry import RunFolderError
from hiwalk.policy import PolicyFileError, PolicyMismatchError
from hiwalk.robot import RobotConfigError


class EvalError(ValueError):
    """An evaluation that cannot run as asked; the message is one line naming the file or field."""


# hiwalk-eval and hiwalk-play end with one of these as one line and exit 2 (a bad file, option or description)
USER_ERRORS = (EvalError, PolicyFileError, PolicyMismatchError, RobotConfigError, RunFolderError)
