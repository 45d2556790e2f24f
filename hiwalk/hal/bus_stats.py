"""What the motor bus counted: frames sent and received, and every kind of frame it did not take as state."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class BusStats:
    sent: int = 0  # frames written
    received: int = 0  # state replies decoded
    late: int = 0  # replies after their request's window or the next request, or to an older request
    duplicates: int = 0  # second answers to one request (a replay)
    lost: int = 0  # motors that had not answered fresh when the next command or state request went out
    implausible: int = 0  # fresh replies with a reading no joint or motor can have
    rejected: int = 0  # not 29-bit FD, a layout never requested, an unknown motor, the IMU on a wrong port
    error_frames: int = 0  # CAN error frames (SocketCAN reports bus-off only this way)
    bus_off: int = 0  # error frames with the bus-off flag
    decode_errors: int = 0  # frames no decoder accepted
    send_errors: int = 0  # frames python-can could not queue (TX buffer or a reader's queue full)
