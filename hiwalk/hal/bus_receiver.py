"""The motor bus's receiving side: it reads every port and sorts each frame (error frames, the IMU's, another
controller's commands, the probe's identification replies, state replies) into where it belongs; a state
reply that answers the latest request fresh, and is plausible, becomes the motor's reading."""

from __future__ import annotations

import time
from collections.abc import Callable

import can
import numpy as np

from hiwalk.hal.bus_guard import ForeignCommands
from hiwalk.hal.bus_stats import BusStats
from hiwalk.hal.errors import HalError
from hiwalk.hal.identify import Identification
from hiwalk.hal.imu import CanImu
from hiwalk.hal.imu_frames import IMU_FRAME_ID
from hiwalk.hal.motor_readings import MotorReadings
from hiwalk.hal.protocol import (
    DataType,
    FirmwareTable,
    FrameKind,
    MotorState,
    ProtocolError,
    Query,
    decode_reply,
    frame_kind,
    parse_id,
)
from hiwalk.hal.reply_matcher import ReplyMatcher
from hiwalk.hal.transmission import Transmission
from hiwalk.robot import Robot

CAN_ERR_BUSOFF = 0x40  # linux/can/error.h: the error class bit SocketCAN sets when a controller goes bus-off
VIRTUAL_RX_QUEUE = 1024  # frames a virtual channel buffers per reader: several cycles of 23 replies + IMU
_POLL_SLICE_S = 0.0002  # wait per port while several ports still owe replies
COMMAND_QUERY = Query.STATE  # what commands ask back: not the state request's layout, so the two are told apart


class BusReceiver:
    """Frames from `buses` (port -> python-can bus, filled when the bus opens), sorted; `awaiting` marks the
    motors that still owe the latest request a fresh reply. `clock`, `wait` and `stamp` as MotorBus has them."""

    def __init__(self, robot: Robot, transmission: Transmission, table: FirmwareTable, query: Query,
                 reply_dtype: DataType, buses: dict[str, can.BusABC], stats: BusStats, *, imu: CanImu | None,
                 clock: Callable[[], float], wait: Callable[[float], None] | None,
                 stamp: Callable[[float], float] | None, echoes: bool) -> None:
        self.robot, self.table, self.query, self.stats, self.imu = robot, table, query, stats, imu
        self.imu_port = robot.can.ports[0]
        self.buses = buses
        self.foreign = ForeignCommands(echoes=echoes)  # command frames another controller sent (bus_guard.py)
        self.readings = MotorReadings(robot, transmission)
        self.matcher = ReplyMatcher(len(robot.joints))
        self.awaiting = np.zeros(len(robot.joints), dtype=bool)
        self.identification: Identification | None = None  # set while the probe listens
        self._fd = robot.can.fd
        self._reply_dtype = reply_dtype
        self._clock, self._wait = clock, wait
        self._stamp = stamp or self._wall_stamp
        self._index = {(j.motor.port, j.motor.id): i for i, j in enumerate(robot.joints)}
        self._on_port = {port: [i for i, j in enumerate(robot.joints) if j.motor.port == port]
                         for port in robot.can.ports}

    def bus(self, port: str) -> can.BusABC:
        try:
            return self.buses[port]
        except KeyError:
            raise HalError("MotorBus is not open: call open() first") from None

    def collect(self, done: Callable[[], bool], timeout_s: float, owing: np.ndarray | None) -> None:
        """Frames until `done()` or `timeout_s`; while waiting, the ports that still `owe` replies first."""
        # Without a wait hook the deadline is wall time: a clock nobody advances must not stall the loop.
        clock = time.monotonic if self._wait is None else self._clock
        deadline = clock() + timeout_s
        while True:
            self.drain()
            remaining = deadline - clock()
            if done() or remaining <= 0:
                return
            if self._wait is not None:
                self._wait(remaining)
                continue
            waiting = [p for p in self.robot.can.ports if owing is None or owing[self._on_port[p]].any()]
            port = waiting[0] if waiting else self.robot.can.ports[0]
            # One port owing: block on it; several: short slices so no port's replies wait on another's.
            message = self.bus(port).recv(remaining if len(waiting) == 1 else min(remaining, _POLL_SLICE_S))
            if message is not None:
                self._handle(port, message)

    def drain(self) -> None:
        """Every frame already waiting, without blocking."""
        for port in self.robot.can.ports:
            bus = self.bus(port)
            for _ in range(VIRTUAL_RX_QUEUE):
                message = bus.recv(0)
                if message is None:
                    break
                self._handle(port, message)

    def _handle(self, port: str, message: can.Message) -> None:
        if message.is_error_frame:
            self.stats.error_frames += 1
            self.stats.bus_off += bool(message.arbitration_id & CAN_ERR_BUSOFF)
            return
        if not message.is_extended_id or message.is_fd != self._fd:
            self.stats.rejected += 1  # an 11-bit or classic frame can look like a reply; no motor sends one
            return
        if message.arbitration_id == IMU_FRAME_ID:
            if port != self.imu_port:
                self.stats.rejected += 1
            elif self.imu is not None:
                self.imu.feed(message.data)
            return
        data = bytes(message.data)
        if self.foreign.feed(port, message.arbitration_id, data):
            return  # a command: another controller's, or (UDP) our own echo (bus_guard.py)
        if self.identification is not None:
            self.identification.feed(port, message.arbitration_id, data)
        try:
            kind = frame_kind(message.arbitration_id, data)
            if kind is FrameKind.STATE_REPLY:
                reply = decode_reply(message.arbitration_id, data, table=self.table)
                if self._expected(port, message.arbitration_id, reply):
                    self._on_state(port, reply, self._arrival(message.timestamp))
            # Identification replies are the probe's (fed above); commands from another host are none of
            # our business.
        except ProtocolError:
            self.stats.decode_errors += 1
        except KeyError:  # a version or model reply from a motor robot.yaml does not list
            self.stats.rejected += 1

    def _expected(self, port: str, arbitration_id: int, reply: MotorState) -> bool:
        """A reply from a motor robot.yaml lists, in a layout and data type this bus asks for."""
        layouts = (self.query, COMMAND_QUERY)
        expected = ((port, reply.motor_id) in self._index and reply.query in layouts
                    and parse_id(arbitration_id).dtype is self._reply_dtype)
        self.stats.rejected += not expected
        return expected

    def _arrival(self, timestamp: float) -> float:
        return self._stamp(timestamp) if timestamp > 0 else self._clock()  # 0: the interface did not stamp

    def _wall_stamp(self, timestamp: float) -> float:
        return self._clock() - (time.time() - timestamp)

    def _on_state(self, port: str, reply: MotorState, arrival: float) -> None:
        i = self._index[port, reply.motor_id]
        self.stats.received += 1
        request = self.matcher.fresh(i, reply.query, arrival, self.stats)
        if request is None:
            return
        if request is self.matcher.latest:
            self.awaiting[i] = False
        if not self.readings.record(i, reply, request.sent_at):
            self.stats.implausible += 1
