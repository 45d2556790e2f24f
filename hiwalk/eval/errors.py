"""The error of an evaluation that cannot run as asked."""


class EvalError(ValueError):
    """An evaluation that cannot run as asked; the message is one line naming the file or field."""
