"""hiwalk's log lines: how the package's logger prints what its modules log.

Every module logs to its own `hiwalk.*` logger, and the package's logger prints them as the commands always
printed them, with no level or module prefix: progress and results on stdout, warnings and
errors on stderr. The commands' `-v` / `-q` set its level (hiwalk.cli_args); a program that embeds hiwalk can
give the `hiwalk` logger handlers of its own instead.
"""

from __future__ import annotations

import logging
import sys

PACKAGE_LOGGER = "hiwalk"


class _CurrentStream(logging.StreamHandler):
    """A stream handler on whatever sys.stdout or sys.stderr is when a record comes: a redirect or a test's
    capture made after the handler was, too."""

    def __init__(self, name: str) -> None:
        self._stream_name = name
        super().__init__()

    @property
    def stream(self):  # type: ignore[override]
        return getattr(sys, self._stream_name)

    @stream.setter
    def stream(self, _value: object) -> None:
        pass


def install() -> None:
    """The package logger's two handlers, at INFO; once, however often it is called."""
    logger = logging.getLogger(PACKAGE_LOGGER)
    if any(isinstance(handler, _CurrentStream) for handler in logger.handlers):
        return
    results = _CurrentStream("stdout")
    results.addFilter(lambda record: record.levelno < logging.WARNING)
    problems = _CurrentStream("stderr")
    problems.setLevel(logging.WARNING)
    for handler in (results, problems):
        handler.setFormatter(logging.Formatter("%(message)s"))
        logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    logger.propagate = False


def set_level(level: int) -> None:
    """Messages from `level` up are printed; warnings and errors always are."""
    install()
    logging.getLogger(PACKAGE_LOGGER).setLevel(min(level, logging.WARNING))
