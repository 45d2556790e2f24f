"""The one error the hardware layer raises for things a user can fix: a missing interface, a silent motor."""


class HalError(RuntimeError):
    """One sentence naming the channel, device or motor and what to do about it."""
