"""The run folder's writers: whole chunks in order, events as JSON lines, a candump log of both directions."""

from __future__ import annotations

import can
import numpy as np

from hiwalk.deploy.telemetry import CanTrafficLog, CycleLog, RunLog, read_cycles, read_events
from hiwalk.hal.protocol import DataType, reply_id, send_id

FIELDS = {"time": ((), np.float64), "position": ((3,), np.float32), "state": ((), np.int8)}


def test_cycles_come_back_in_order_across_whole_chunks(tmp_path):
    log = CycleLog(tmp_path, FIELDS, chunk_cycles=50)
    for i in range(120):
        log.record({"time": i * 0.02, "position": [i, -i, 0.5], "state": i % 3})
    log.flush()
    files = sorted((tmp_path / "cycles").iterdir())
    assert [f.name for f in files] == ["000000.npz", "000001.npz", "000002.npz"]  # no temporary files left
    cycles = read_cycles(tmp_path)
    assert np.allclose(cycles["time"], np.arange(120) * 0.02)
    assert np.array_equal(cycles["position"][:, 1], -np.arange(120))
    assert cycles["state"].dtype == np.int8


def test_closing_a_run_log_keeps_the_partial_chunk_and_the_events(tmp_path):
    log = RunLog(tmp_path, FIELDS, chunk_cycles=50)
    for i in range(7):
        log.cycle({"time": float(i)})
        log.flush()
    log.event(0.14, "trip", cause="tilt", joints=("l_knee",))
    log.close()
    assert len(read_cycles(tmp_path)["time"]) == 7
    assert read_events(tmp_path)[0] | {"wall": 0} == {"t": 0.14, "wall": 0, "kind": "trip", "cause": "tilt",
                                                       "joints": ["l_knee"]}


def test_the_can_log_records_commands_as_sent_and_replies_as_received(tmp_path):
    channel = "telemetry-test-can0"
    host = can.Bus(interface="virtual", channel=channel, protocol=can.CanProtocol.CAN_FD)
    motor = can.Bus(interface="virtual", channel=channel, protocol=can.CanProtocol.CAN_FD)
    traffic = CanTrafficLog(tmp_path / "can.log", "virtual", [channel], fd=True)
    try:
        command = can.Message(arbitration_id=send_id(3, DataType.INT16), data=bytes(12), is_fd=True,
                              bitrate_switch=True)
        reply = can.Message(arbitration_id=reply_id(3, DataType.INT16), data=bytes(range(8)), is_fd=True,
                            bitrate_switch=True)
        host.send(command)
        motor.send(reply)
        traffic.drain()
    finally:
        traffic.close()
        host.shutdown()
        motor.shutdown()
    lines = (tmp_path / "can.log").read_text().splitlines()
    assert [line.rsplit(" ", 1)[1] for line in lines] == ["T", "R"]
    messages = list(can.CanutilsLogReader(tmp_path / "can.log"))
    assert [m.arbitration_id for m in messages] == [command.arbitration_id, reply.arbitration_id]
    assert all(m.is_fd for m in messages) and bytes(messages[1].data) == bytes(range(8))
