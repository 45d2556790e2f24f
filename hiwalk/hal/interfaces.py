"""The python-can interfaces the motor bus opens, declared apart from the bus so that a command line can offer
them without loading python-can."""

from __future__ import annotations

from hiwalk.hal.errors import HalError

INTERFACES = ("socketcan", "virtual", "udp_multicast")


def check_interface(interface: str) -> None:
    """HalError unless `interface` is one of INTERFACES, the python-can interfaces the bus opens."""
    if interface not in INTERFACES:
        raise HalError(f"CAN interface {interface!r}: expected one of {', '.join(INTERFACES)}")
