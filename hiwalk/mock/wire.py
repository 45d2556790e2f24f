"""The mock's sending side of the CAN wire: its frames lost, delayed and replayed as MockFaults say, then put
on the bus with the stamp the host expects (simulated time, or wall time under run_realtime)."""

from __future__ import annotations

import heapq
import itertools
import time

import can
import numpy as np

from hiwalk.hal.imu_frames import IMU_FRAME_ID
from hiwalk.mock.faults import MockFaults, MockStats

MAX_DELAYED_FRAMES = 4096
TIME_EPS = 1e-9  # data.time sums physics_dt steps: compare due times with this slack


class MockWire:
    """The frames the mock sends, on `buses` (port -> python-can bus)."""

    def __init__(self, buses: dict[str, can.BusABC], fd: bool, faults: MockFaults, stats: MockStats,
                 rng: np.random.Generator) -> None:
        self._buses, self._fd, self._faults, self._stats, self._rng = buses, fd, faults, stats, rng
        # (due, order, port, id, data): a heap, as delayed replies and replays come due out of order
        self._delayed: list[tuple[float, int, str, int, bytes]] = []
        self._order = itertools.count()
        self.wall_stamps = False  # run_realtime: the host lives on the wall clock, not on simulated time

    def queue(self, port: str, arbitration_id: int, data: bytes, now: float) -> None:
        """A reply as the faulty wire carries it: lost, late, or sent now (and maybe once more later)."""
        faults = self._faults
        if faults.drop_rate > 0 and self._rng.random() < faults.drop_rate:
            self._stats.dropped += 1
            return
        if faults.reply_delay_s > 0:
            self._later(now + faults.reply_delay_s, port, arbitration_id, data)
        else:
            self.send(port, arbitration_id, data, now)
        if faults.replay_after_s > 0:
            self._later(now + faults.reply_delay_s + faults.replay_after_s, port, arbitration_id, data)

    def _later(self, due: float, port: str, arbitration_id: int, data: bytes) -> None:
        if len(self._delayed) >= MAX_DELAYED_FRAMES:
            self._stats.overflows += 1
            return
        heapq.heappush(self._delayed, (due, next(self._order), port, arbitration_id, data))

    def send_due(self, now: float) -> None:
        """The delayed and replayed frames whose time has come."""
        while self._delayed and self._delayed[0][0] <= now + TIME_EPS:
            _, _, port, arbitration_id, data = heapq.heappop(self._delayed)
            self.send(port, arbitration_id, data, now)

    def send(self, port: str, arbitration_id: int, data: bytes, now: float) -> None:
        """Stamped with simulated time for a host that steps the mock (it ages replies by it: MotorBus
        stamp), with wall time under run_realtime."""
        fd = self._fd
        message = can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=True, is_fd=fd,
                              bitrate_switch=fd, timestamp=time.time() if self.wall_stamps else now)
        try:
            self._buses[port].send(message, timeout=0)
        except can.CanOperationError:
            self._stats.overflows += 1
            return
        if arbitration_id == IMU_FRAME_ID:
            self._stats.imu_frames += 1
        else:
            self._stats.replies += 1
