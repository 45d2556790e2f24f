"""IMU sources: the mock's IMU frames on the CAN bus, or the real robot's Yesense unit on USB serial.

Both keep only the latest sample (no queue to overflow) and its age, so a stalled source shows as a growing
age_s(); the serial reader's thread records why it died and latest() raises it.
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable

from serial import SerialException

from hiwalk.hal.errors import HalError
from hiwalk.hal.imu_frames import IMU_FRAME_ID, ImuSample, decode_imu_frame
from hiwalk.hal.protocol import ProtocolError
from hiwalk.hal.yesense import YesenseSerial
from hiwalk.robot import Robot


class ImuSource(ABC):
    def __init__(self, clock: Callable[[], float]) -> None:
        self._clock = clock
        self._latest: ImuSample | None = None
        self._received_at = -float("inf")
        self.samples = 0

    @abstractmethod
    def open(self) -> None: ...

    @abstractmethod
    def close(self) -> None: ...

    def latest(self) -> ImuSample | None:
        """The newest sample, None before the first."""
        return self._latest

    def age_s(self) -> float:
        """Seconds since the newest sample arrived (clock time); inf before the first."""
        return self._clock() - self._received_at

    def _store(self, sample: ImuSample) -> None:
        self._latest, self._received_at = sample, self._clock()
        self.samples += 1

    def __enter__(self) -> ImuSource:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_SEQUENCE_SPAN = 1 << 32  # the frame's sequence number is a wrapping uint32


class CanImu(ImuSource):
    """Fed by MotorBus (`MotorBus(..., imu=CanImu())`), which reads every frame on its ports."""

    def __init__(self, *, clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(clock)
        self.decode_errors = 0
        self.missed = 0  # samples skipped, from gaps in the frame sequence numbers
        self.repeated = 0  # frames whose sequence number is not newer than the last: a replay or a frozen unit

    def open(self) -> None:
        """Nothing to open: the MotorBus owns the CAN channel."""

    def close(self) -> None:
        """Nothing to close: the MotorBus owns the CAN channel."""

    def feed(self, data: bytes) -> None:
        try:
            sample = decode_imu_frame(IMU_FRAME_ID, bytes(data))
        except ProtocolError:
            self.decode_errors += 1
            return
        if self._latest is not None:
            step = (sample.sequence - self._latest.sequence) % _SEQUENCE_SPAN
            if step == 0 or step >= _SEQUENCE_SPAN // 2:
                # Not a new sample: keeping the old one lets its age grow, so a frozen IMU trips as stale.
                self.repeated += 1
                return
            self.missed += step - 1
        self._store(sample)


class YesenseImu(ImuSource):
    """A reader thread drains the serial port into YesenseParser and keeps the newest sample."""

    def __init__(self, device: str, *, baud: int = 460800, clock: Callable[[], float] = time.monotonic,
                 read_timeout_s: float = 0.01) -> None:
        super().__init__(clock)
        self.device, self.baud, self.read_timeout_s = device, baud, read_timeout_s
        self._serial: YesenseSerial | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._failure: BaseException | None = None
        self._lock = threading.Lock()

    def open(self) -> None:
        try:
            serial = YesenseSerial(self.device, baudrate=self.baud, timeout_s=self.read_timeout_s)
        except (SerialException, OSError, ValueError) as error:
            raise HalError(f"IMU {self.device}: cannot open the serial port ({error}); check imu.device in "
                           "robot.yaml and the USB cable") from None
        self._serial = serial
        self._stop.clear()
        self._failure = None
        self._thread = threading.Thread(target=self._read, args=(serial,), name=f"yesense {self.device}",
                                        daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        if self._serial is not None:
            self._serial.close()
            self._serial = None

    def latest(self) -> ImuSample | None:
        if self._failure is not None:
            raise HalError(f"IMU {self.device}: the serial reader stopped: {self._failure!r}")
        if self._thread is None:
            raise HalError(f"IMU {self.device}: not open (call open() first)")
        with self._lock:
            return self._latest

    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive() and self._failure is None

    def _read(self, serial: YesenseSerial) -> None:
        try:
            while not self._stop.is_set():
                samples = serial.read()
                if samples:
                    with self._lock:
                        self._store(samples[-1])
                        self.samples += len(samples) - 1
        except BaseException as error:  # kept for latest() to raise in the caller's thread
            self._failure = error


def imu_source(robot: Robot, *, clock: Callable[[], float] = time.monotonic) -> ImuSource:
    """The IMU robot.yaml names: `can` (the mock's frames; hand it to MotorBus) or `yesense` (serial)."""
    if robot.imu.source == "can":
        return CanImu(clock=clock)
    return YesenseImu(robot.imu.device, baud=robot.imu.baud, clock=clock)
