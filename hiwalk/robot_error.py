"""The error of an unusable robot description, apart from its reader so that the model check raises it too
without the two importing each other."""


class RobotConfigError(ValueError):
    """A robot description that cannot be used; the message names the file and the field."""
