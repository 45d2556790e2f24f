"""What evaluation reports as bad input: its own error, and every error its commands end with in one line."""

from __future__ import annotations


class EvalError(ValueError):
    """An evaluation that cannot run as asked; the message is one line naming the file or field."""


def user_errors() -> tuple[type[Exception], ...]:
    """What hiwalk-eval and hiwalk-play end with as one line and exit 2 (a bad file, option or description);
    loaded on first use, so that the command lines parse their arguments first."""
    from hiwalk.deploy.telemetry import RunFolderError
    from hiwalk.policy import PolicyFileError, PolicyMismatchError
    from hiwalk.robot import RobotConfigError

    return EvalError, PolicyFileError, PolicyMismatchError, RobotConfigError, RunFolderError
