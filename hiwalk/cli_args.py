"""What every hiwalk command line shares: a parser whose usage errors are one line, and checked argument types.

A bad option is refused before anything opens or moves, as `prog: error: argument --flag: expected ..., got ...`
(exit code 2), never a traceback and never a value silently taken: numbers must be finite and in their range.
"""

from __future__ import annotations

import argparse
import logging
import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn, TypeVar

from hiwalk.extras import missing_extra
from hiwalk.logs import set_level
from hiwalk.shipped import DEFAULT_ROBOT_DIR

if TYPE_CHECKING:
    from hiwalk.robot import Robot

_log = logging.getLogger("hiwalk.cli")
T = TypeVar("T", int, float)
P = TypeVar("P", bound=argparse.ArgumentParser)


class OneLineParser(argparse.ArgumentParser):
    """argparse whose usage errors are the one line `prog: error: ...` and exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def checked(convert: Callable[[str], T], accept: Callable[[T], bool], expected: str) -> Callable[[str], T]:
    """An argparse type: `convert(text)`, refused with 'expected <expected>, got ...' when it cannot be read or
    `accept` refuses the value."""
    def parse(text: str) -> T:
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        if not accept(value):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value
    return parse


def in_range(low: float, high: float, unit: str, *, low_open: bool = True) -> Callable[[str], float]:
    """A finite number in (low, high] (or [low, high] with low_open=False), e.g. seconds or radians."""
    bracket = "(" if low_open else "["
    return checked(float, lambda v: math.isfinite(v) and (v > low if low_open else v >= low) and v <= high,
                   f"{unit} in {bracket}{low:g}, {high:g}]")


positive_int = checked(int, lambda v: v >= 1, "an integer >= 1")
non_negative_int = checked(int, lambda v: v >= 0, "an integer >= 0")
positive_seconds = checked(float, lambda v: math.isfinite(v) and v > 0, "a number of seconds > 0")
finite_speed = checked(float, math.isfinite, "a finite speed in m/s")


def add_verbosity(parser: P) -> P:
    """-v / -q: the standard library's logging at DEBUG or WARNING instead of INFO (configure_logging); the
    parser, completed."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-v", "--verbose", action="store_const", const=logging.DEBUG, dest="log_level",
                       help="say more: debug messages too")
    group.add_argument("-q", "--quiet", action="store_const", const=logging.WARNING, dest="log_level",
                       help="say less: warnings and errors only")
    parser.set_defaults(log_level=logging.INFO)
    return parser


def configure_logging(level: int) -> None:
    """The level -v / -q chose for hiwalk's log lines (hiwalk.logs: results on stdout, errors on stderr)."""
    set_level(level)


def add_robot_option(parser: argparse.ArgumentParser) -> None:
    """--robot: the robot description directory, the shipped one by default."""
    parser.add_argument("--robot", type=Path, default=DEFAULT_ROBOT_DIR, help="robot description directory")


def parse_command_line(parser: argparse.ArgumentParser, argv: list[str] | None) -> argparse.Namespace:
    """A command's arguments, with hiwalk's log lines set to their -v / -q."""
    args = parser.parse_args(argv)
    configure_logging(args.log_level)
    return args


def has_extra(parser: argparse.ArgumentParser, extra: str) -> bool:
    """Whether the optional dependencies `extra` names are installed; if not, the one line `prog: error: ...` is
    logged, and the command exits with code 2."""
    missing = missing_extra(extra)
    if missing:
        _log.error(f"{parser.prog}: error: {missing}")
    return not missing


def load_command_robot(parser: argparse.ArgumentParser, directory: Path) -> Robot | None:
    """The robot description in `directory`; None once the one line `prog: <what is wrong>` is logged (the
    command exits with code 2)."""
    from hiwalk.robot import RobotConfigError, load_robot  # the description loads after the arguments

    try:
        return load_robot(directory)
    except RobotConfigError as error:
        _log.error(f"{parser.prog}: {error}")
        return None
