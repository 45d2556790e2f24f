"""The motor bus: every motor of the robot over python-can; a transaction = one frame out to every motor (a
command or a state request), one reply back from each.

One python-can bus per robot port (`robot.can.ports`): SocketCAN on the robot, python-can's `virtual` bus for a
mock in the same process, or its `udp_multicast` bus for a mock in another process on this host (a machine
without SocketCAN: macOS, a container). `send` writes a command frame to every motor (or one-to-many frames),
`request_state` a state request; `receive` polls the ports until every motor has answered or the deadline
passes. There is no reader thread (nothing can die unnoticed) and no unbounded queue: the kernel socket
(SocketCAN, UDP) or a bounded rx queue (virtual) holds frames until `receive` reads them, and only the latest
good state per motor is kept. Commands go joint -> motor and states motor -> joint through the Transmission.

Nothing from the wire is trusted (docs/safety.md). The protocol has no sequence numbers, so a reply is matched
to a request by its layout and its arrival time (the frame's timestamp, on the bus clock): the state request
asks for `query` (temperature included), commands for COMMAND_QUERY, so consecutive transactions differ in
layout. A reply answers the latest request of its layout sent before it arrived; it is fresh when it arrived
within `reply_window_s` of that request, before the next request, and is the motor's first answer to it. Its
age runs from that request. A reply that is not fresh is late (counted, never state); a second answer to one
request is a duplicate (a replay). Frames that are not 29-bit FD frames, replies in a layout or data type the
bus never asked for, replies from motors robot.yaml does not list and IMU frames on another port than the
IMU's are rejected and counted. A fresh reply whose position is outside the joint's range plus
PLAUSIBLE_MARGIN_RAD, whose speed is over the motor's velocity limit, or whose temperature is outside
PLAUSIBLE_TEMPERATURE_C is implausible: counted, and the motor keeps its last good reading (the safety layer
trips on a run of them and on the age of the good one).

Cycle accounting: a motor that has not answered the current request fresh when the next goes out is lost.
The receiving side (reading the ports, sorting frames, matching and recording replies) is bus_receiver.py's.
"""

from __future__ import annotations

import errno
import re
import socket
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Self

import can

from hiwalk.hal.bus_guard import LISTEN_BEFORE_CLAIM_S
from hiwalk.hal.bus_receiver import COMMAND_QUERY, VIRTUAL_RX_QUEUE, BusReceiver
from hiwalk.hal.bus_stats import BusStats
from hiwalk.hal.command_frames import CommandFrames, JointCommand
from hiwalk.hal.errors import HalError
from hiwalk.hal.identify import Identification
from hiwalk.hal.imu import CanImu
from hiwalk.hal.interfaces import check_interface
from hiwalk.hal.motor_readings import JointState
from hiwalk.hal.protocol import (
    CommandTimeout,
    DataType,
    Mode,
    ProtocolError,
    Query,
    StateRequest,
    Version,
    VersionItem,
    VersionQuery,
    describe_fault,
    encode_older_version_query,
    encode_system_command,
    firmware_table,
)
from hiwalk.hal.transmission import Transmission
from hiwalk.robot import Robot

UDP_GROUP = "239.74.163.2"  # python-can's IPv4 default group; each robot port is a UDP port in it
UDP_PORTS = range(1024, 65536)
# python-can's UDP bus costs about 30 us a frame in each process, its own frames looped back included: a cycle's
# replies from hiwalk-mock take 3-7 ms to arrive where CAN's take about 1.
UDP_REPLY_TIMEOUT_S = 0.012
# A motor answers within about 1 ms on the robot and the mock; a reply later than this answers an older request.
REPLY_WINDOW_S = 0.004


def socketcan_missing(where: str) -> str | None:
    """The sentence to show when this machine cannot open AF_CAN sockets, else None."""
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except (AttributeError, OSError) as error:
        if isinstance(error, AttributeError) or error.errno == errno.EAFNOSUPPORT:
            return (f"{where}: this machine has no SocketCAN support (AF_CAN sockets fail); "
                    "run against the simulated robot instead: hiwalk-deploy --mock")
    return None


def open_can_channel(interface: str, channel: str, *, fd: bool) -> can.BusABC:
    """A python-can bus with every setting explicit (python-can's env vars and config files stay out)."""
    check_interface(interface)
    try:
        if interface == "virtual":
            # Timestamps preserved: the mock stamps its frames with simulated time, which its host ages by.
            return can.Bus(interface="virtual", channel=channel, rx_queue_size=VIRTUAL_RX_QUEUE,
                           receive_own_messages=False, preserve_timestamps=True,
                           protocol=can.CanProtocol.CAN_FD if fd else can.CanProtocol.CAN_20)
        if interface == "udp_multicast":
            # The channel names the UDP port: python-can binds every socket of a group to its port on all
            # addresses, so two groups on one port would hear each other. Time to live 0: this host only.
            return can.Bus(interface="udp_multicast", channel=UDP_GROUP, port=_udp_port(channel), hop_limit=0,
                           fd=fd)
        return can.Bus(interface="socketcan", channel=channel, fd=fd, receive_own_messages=False)
    except (OSError, can.CanError) as error:
        code = getattr(error, "errno", None) or getattr(error, "error_code", None)
        if code == errno.EAFNOSUPPORT:
            raise HalError(socketcan_missing(f"CAN channel {channel}") or str(error)) from None
        if code == errno.ENODEV:
            raise HalError(f"CAN channel {channel}: no such network interface (see `ip link`; a virtual one: "
                           f"ip link add {channel} type vcan && ip link set {channel} up)") from None
        hint = ("; this host needs a multicast route, e.g. `ip route add 224.0.0.0/4 dev lo`"
                if interface == "udp_multicast" else "")
        raise HalError(f"CAN channel {channel}: python-can {interface} cannot open it ({error}){hint}") from None


def _udp_port(channel: str) -> int:
    if not (channel.isdigit() and int(channel) in UDP_PORTS):
        raise HalError(f"CAN channel {channel!r}: a udp_multicast channel is a UDP port number "
                       f"({UDP_PORTS.start}-{UDP_PORTS.stop - 1}), e.g. --can 43113 for ports 43113..43116")
    return int(channel)


class CanChannels:
    """One python-can bus per robot port, opened and closed together (the motor bus's and the mock's)."""

    def __init__(self, interface: str, channels: Mapping[str, str], ports: Sequence[str], *, fd: bool) -> None:
        self.interface, self.channels, self.ports, self.fd = interface, channels, ports, fd
        self.buses: dict[str, can.BusABC] = {}

    def open(self) -> None:
        """Every port's channel; none stays open when one fails."""
        try:
            for port in self.ports:
                self.buses[port] = open_can_channel(self.interface, self.channels[port], fd=self.fd)
        except Exception:
            self.close()
            raise

    def close(self) -> None:
        for bus in self.buses.values():
            bus.shutdown()
        self.buses.clear()


class OwnsChannels:
    """`open`, `close` and `with` for a class whose ports are the CanChannels at `self._channels` (the motor
    bus's and the mock's)."""

    _channels: CanChannels

    def open(self) -> None:
        self._channels.open()

    def close(self) -> None:
        self._channels.close()

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def parse_channels(robot: Robot, text: str) -> dict[str, str]:
    """`--can` text to {port: channel}: one channel per port in robot.yaml order, or port=channel pairs."""
    ports = robot.can.ports
    items = [item.strip() for item in text.split(",") if item.strip()]
    if items and all("=" in item for item in items):
        channels = dict(item.split("=", 1) for item in items)
        unknown = sorted(set(channels) - set(ports))
        if unknown:
            raise HalError(f"--can {text}: unknown port {unknown[0]!r} (robot.yaml lists {', '.join(ports)})")
        missing = [port for port in ports if port not in channels]
        if missing:
            raise HalError(f"--can {text}: no channel for port {missing[0]} "
                           f"(robot.yaml lists {', '.join(ports)})")
        return channels
    if len(items) != len(ports) or any("=" in item for item in items):
        raise HalError(f"--can {text}: expected {len(ports)} channels, one per port of robot.yaml "
                       f"({', '.join(ports)}), e.g. --can {','.join(f'v{p}' for p in ports)}")
    return dict(zip(ports, items, strict=True))


def expand_channels(robot: Robot, text: str) -> dict[str, str]:
    """`--can`: one channel per port (a,b,c,d), port=channel pairs, or for a multi-port robot one numbered
    name standing for consecutive ones (vcan0 -> vcan0, vcan1, vcan2, vcan3; udp_multicast's 43113 -> 43113..43116)."""
    ports = robot.can.ports
    single = re.fullmatch(r"([A-Za-z_.-]*)(\d+)", text.strip())
    if len(ports) > 1 and "," not in text and "=" not in text and single:
        stem, first = single.group(1), int(single.group(2))
        text = ",".join(f"{stem}{first + i}" for i in range(len(ports)))
    return parse_channels(robot, text)


@dataclass(frozen=True)
class MotorInfo:
    joint: str
    port: str
    motor_id: int
    model: str | None  # as the motor reports it, e.g. "5047_36"; None if it reported none
    firmware: Version | None
    hardware: Version | None
    mode: Mode | None
    fault: int
    fault_text: str
    temperature: float  # °C, nan if not read

    @property
    def identified(self) -> bool:
        """It reported its firmware version and model (else the operator accepted it unidentified)."""
        return self.model is not None and self.firmware is not None


class MotorBus(OwnsChannels):
    def __init__(
        self,
        robot: Robot,
        *,
        interface: str = "socketcan",
        channels: dict[str, str] | None = None,
        clock: Callable[[], float] = time.monotonic,
        imu: CanImu | None = None,
        query: Query = Query.STATE_TEMP,
        dtype: DataType = DataType.INT16,
        one_to_many: bool = False,
        wait: Callable[[float], None] | None = None,
        reply_window_s: float = REPLY_WINDOW_S,
        stamp: Callable[[float], float] | None = None,
    ) -> None:
        """`clock` times requests and ages. While replies are owed, `wait(remaining_s)` lets time pass; None
        blocks on the bus in wall time. `stamp` turns a frame's timestamp into `clock` time; None: the
        timestamp is wall time (`time.time()`: SocketCAN's kernel stamp, python-can's). With a mock in this
        process give all three: `clock=lambda: mock.sim_time, wait=lambda s: mock.advance(mock.physics_dt),
        stamp=lambda t: t` (the mock stamps its frames with simulated time), so deadlines count simulated
        time. The IMU frame is taken on robot.yaml's first port only (where the mock sends it)."""
        if query is COMMAND_QUERY:
            raise ValueError(f"MotorBus query={query.name}: the commands' layout; the state request needs "
                             "another so that their replies are told apart")
        check_interface(interface)
        if not robot.can.fd:
            raise HalError(f"{robot.directory / 'robot.yaml'}: can.fd is false; MotorBus speaks the CAN-FD "
                           "firmware only (its MIT and state frames exceed 8 bytes)")
        channels = dict(channels) if channels is not None else {port: port for port in robot.can.ports}
        missing = [port for port in robot.can.ports if port not in channels]
        if missing:
            raise HalError(f"MotorBus channels: no channel for port {missing[0]} (robot.yaml lists "
                           f"{', '.join(robot.can.ports)})")
        self.robot, self.interface, self.channels = robot, interface, channels
        self.imu, self.dtype, self.one_to_many = imu, dtype, one_to_many
        self.table = firmware_table(robot.can.firmware)
        self.transmission = Transmission(robot)
        self.stats = BusStats()
        self.reply_window_s = reply_window_s
        self._clock = clock
        self._channels = CanChannels(interface, channels, robot.can.ports, fd=robot.can.fd)
        self._fd = robot.can.fd
        self._ports = [j.motor.port for j in robot.joints]
        self._ids = [j.motor.id for j in robot.joints]
        self._frames = CommandFrames(robot, self.transmission, self.table, dtype, one_to_many=one_to_many)
        # UDP multicast loops our own frames back: not another controller's
        self._receiver = BusReceiver(robot, self.transmission, self.table, query,
                                     DataType.INT16 if dtype is DataType.ONE_TO_MANY_INT16 else dtype,
                                     self._channels.buses, self.stats, imu=imu, clock=clock, wait=wait,
                                     stamp=stamp, echoes=interface == "udp_multicast")
        self.foreign = self._receiver.foreign
        self._readings = self._receiver.readings
        self._matcher = self._receiver.matcher
        self._awaiting = self._receiver.awaiting
        self._last_command: JointCommand | None = None

    @property
    def query(self) -> Query:
        """The state request's layout (temperature included by default); never the commands' COMMAND_QUERY."""
        return self._receiver.query

    @query.setter
    def query(self, query: Query) -> None:
        self._receiver.query = query

    # ----------------------------------------------------------------------------------------------------
    def send(self, command: JointCommand) -> None:
        """One command to every motor on every port; never blocks (a full TX buffer counts a send error)."""
        self._start_cycle(self._frames.encode(command, COMMAND_QUERY), COMMAND_QUERY, self.reply_window_s, command=True)
        self._last_command = command

    def repeat_command(self) -> None:
        """The last command again, asking back the state request's layout: a state request that feeds the
        motors' watchdog (each motor already holds that target, so it changes nothing else). With it a lost
        command frame no longer starves a motor: at 20 % loss five commands in a row go missing about 3e-4 of
        motor-cycles, ten frames in a row 1e-7. A plain state request before the first command."""
        if self._last_command is None:
            self.request_state()
            return
        self._start_cycle(self._frames.encode(self._last_command, self.query), self.query, self.reply_window_s,
                          command=True)

    def request_state(self) -> None:
        """Ask every motor for its state without commanding it (the motors' command timeout keeps running);
        collect the answers with receive()."""
        request, table, dtype = StateRequest(self.query), self.table, self.dtype
        self._start_cycle([(port, *encode_system_command(motor_id, request, table=table, dtype=dtype))
                           for port, motor_id in zip(self._ports, self._ids, strict=True)],
                          self.query, self.reply_window_s, command=False)

    def _start_cycle(self, frames: list[tuple[str, int, bytes]], query: Query, window_s: float, *,
                     command: bool) -> None:
        self._receiver.drain()  # what came before this request answers the earlier ones
        self.stats.lost += int(self._awaiting.sum())
        self._awaiting[:] = True
        self._begin_request(query, window_s, command)
        for port, arbitration_id, data in frames:
            self._transmit(port, arbitration_id, data)

    def _begin_request(self, query: Query, window_s: float, command: bool) -> None:
        now = self._clock()
        if command:
            self._readings.commanded(now)
        self._matcher.begin(query, now, window_s, command)

    def receive(self, timeout_s: float) -> JointState:
        """Replies until every motor has answered or timeout_s passed; 0 only drains (never blocks)."""
        self._receiver.collect(lambda: not self._awaiting.any(), timeout_s, self._awaiting)
        return self.state()

    def cycle(self, command: JointCommand, timeout_s: float) -> JointState:
        self.send(command)
        return self.receive(timeout_s)

    def state(self) -> JointState:
        """The latest state without reading the bus."""
        state = self._readings.joint_state(self._clock())
        state.foreign_commands = self.foreign.describe(self.channels) if self.foreign.frames else None
        return state

    def probe(self, timeout_s: float = 0.1, *, accept_unidentified: bool = False) -> dict[str, MotorInfo]:
        """Ask every motor for its firmware and hardware version, model and state; HalError, one line naming
        every motor that must not move (see hiwalk.hal.identify), before any motor is enabled. Returns as soon
        as every motor has answered everything; a motor silent to all of it is then asked in the older
        protocol, so that one running it is named for what it is."""
        identification = Identification(self.robot, self.table)
        self._listen_before_claiming()
        readings = self._readings
        before = readings.replied_at.copy()
        self._begin_request(self.query, timeout_s, command=False)
        reports = identification.reports
        n = len(reports)

        def answered(i: int) -> bool:
            reports[i].answered_state = bool(readings.replied_at[i] > before[i])
            return reports[i].complete

        self._receiver.identification = identification
        try:
            for i in range(n):
                for request in (VersionQuery(VersionItem.FIRMWARE), VersionQuery(VersionItem.HARDWARE),
                                VersionQuery(VersionItem.MODEL), StateRequest(self.query)):
                    self._transmit(self._ports[i], *encode_system_command(self._ids[i], request, table=self.table))
            self._receiver.collect(lambda: all([answered(i) for i in range(n)]), timeout_s, None)
            silent = [i for i in range(n) if not reports[i].heard]
            for i in silent:
                self._transmit(self._ports[i], *encode_older_version_query(self._ids[i]))
            if silent:
                self._receiver.collect(lambda: all(reports[i].older_version is not None for i in silent), timeout_s,
                                       None)
        finally:
            self._receiver.identification = None
        for i in range(n):
            answered(i)
        refusals = identification.refusals(accept_unidentified=accept_unidentified, timeout_s=timeout_s)
        if refusals:
            raise HalError(f"{'; '.join(refusals)}; no motor was enabled")
        return {report.joint: MotorInfo(
            report.joint, report.port, report.motor_id, None if report.model is None else str(report.model),
            report.versions.get(VersionItem.FIRMWARE), report.versions.get(VersionItem.HARDWARE),
            readings.mode[i], int(readings.fault[i]), describe_fault(int(readings.fault[i])),
            float(readings.temperature[i]),
        ) for i, report in enumerate(reports)}

    def _listen_before_claiming(self) -> None:
        """Refuse to start beside another controller: listen for its command frames before sending any."""
        self._receiver.collect(lambda: False, LISTEN_BEFORE_CLAIM_S, None)
        if self.foreign.frames:
            raise HalError(f"another controller is sending motor commands on this bus ({self.foreign.frames} "
                           f"frames in {LISTEN_BEFORE_CLAIM_S * 1e3:.0f} ms on {self.foreign.describe(self.channels)}"
                           f"): one controller per bus, stop it first; no motor was enabled")

    def set_command_timeout(self, ms: int) -> None:
        """Every motor brakes when no command reaches it for `ms` milliseconds."""
        frames = []
        for motor_id in self._ids:
            try:
                frames.append(encode_system_command(motor_id, CommandTimeout(ms), table=self.table))
            except ProtocolError as error:
                raise ValueError(f"command timeout {ms!r} ms: {error}") from None
        for port, (arbitration_id, data) in zip(self._ports, frames, strict=True):
            self._transmit(port, arbitration_id, data)

    # ----------------------------------------------------------------------------------------------------
    def _transmit(self, port: str, arbitration_id: int, data: bytes) -> None:
        bus = self._receiver.bus(port)
        message = can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=True, is_fd=self._fd,
                              bitrate_switch=self._fd)
        self.foreign.sent(port, arbitration_id, data)
        try:
            bus.send(message, timeout=0)
            self.stats.sent += 1
        except can.CanOperationError:
            self.stats.send_errors += 1
