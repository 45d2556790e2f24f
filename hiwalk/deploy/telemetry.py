"""The run folder a deploy session writes, so a run that ends by a fault keeps its logs whole.

    runs/deploy/<YYYYmmdd-HHMMSS>/
        meta.json          what ran: robot, policy metadata, options, cycle fields; how and why it ended
        events.jsonl       one JSON object a line (transitions, trips, clamps, checks), flushed as written
        cycles/NNNNNN.npz  per-cycle arrays, `chunk_cycles` rows a file, each written whole (tmp + rename)
        can.log            every frame on every port, both directions, candump format (CanutilsLogWriter)

No thread: a writer thread would compete with the control loop for the interpreter exactly when the loop
runs (frames arrive while it sends and receives). The loop records a row into preallocated arrays during
its cycle and calls `flush()` after the next command is ready, in the period's slack: that writes the cycle's
events, drains the CAN sniffer into can.log and writes a full chunk. A crash loses at most one chunk (a second
by default); any exception that reaches `close()` still saves it.

Control never waits on telemetry: nothing is written before the cycle's command is on the bus (a trip's event
follows its brake), and a write that fails (a full disk, a read-only or removed folder) is one line on the log:
the run folder's writing stops there, the session goes on. meta.json is written at the start with room to spare
(META_RESERVE), so that its ending can still be written over it in place when nothing new fits on the disk.
"""

from __future__ import annotations

import contextlib
import errno
import json
import logging
import os
import time
import zipfile
from collections.abc import Mapping, Sequence
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hiwalk.hal.protocol import ProtocolError, parse_id
from hiwalk.outputs import DEPLOY_RUNS_DIR

if TYPE_CHECKING:
    import can

CYCLES_DIR = "cycles"
EVENTS_FILE = "events.jsonl"
META_FILE = "meta.json"
CAN_LOG_FILE = "can.log"
_MAX_DRAIN = 4096  # frames read per port and flush: more than a second of traffic
META_RESERVE = 64 * 1024  # bytes of padding after meta.json's text: room for the ending on a full disk
log = logging.getLogger(__name__)


class RunFolderError(ValueError):
    """A run folder file that cannot be read back; the message is one line naming the file (and line)."""


_warned: set[str] = set()


def _warn_once(message: str) -> None:
    """A cut record is reported once however often its run is read (eval reads a run twice)."""
    if message not in _warned:
        _warned.add(message)
        log.warning(message)


class CutRecordError(RunFolderError):
    """A record that ends before its end: what a crash leaves as a file's last."""


def new_run_folder(root: str | Path = DEPLOY_RUNS_DIR) -> Path:
    """A fresh folder named by the local start time (a suffix keeps two runs in one second apart)."""
    root = Path(root)
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    for suffix in ("", *(f"-{i}" for i in range(1, 1000))):
        folder = root / f"{stamp}{suffix}"
        try:
            folder.mkdir(parents=True)
        except FileExistsError:
            continue
        return folder
    raise FileExistsError(f"{root}: could not create a run folder for {stamp}")


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "value") and hasattr(value, "name"):  # enums
        return value.value
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


def write_meta(folder: Path, meta: Mapping[str, Any], reserve: int = META_RESERVE) -> None:
    """(Re)write meta.json whole (a reader never sees half a file), followed by `reserve` bytes of white space.
    When the new file cannot be written (a full disk), the text goes over the old file in place, within the
    room it has; OSError when that fails too."""
    text = json.dumps(meta, indent=2, default=_jsonable) + "\n"
    tmp, path = folder / f".{META_FILE}.tmp", folder / META_FILE
    try:
        tmp.write_text(text + " " * reserve)
        os.replace(tmp, path)
    except OSError as exc:
        if not path.exists():  # nothing written before: no room held either
            raise
        with path.open("r+b") as file:  # the disk blocks it already holds: no new space needed
            room = file.seek(0, os.SEEK_END)
            data = text.encode()
            if len(data) > room:
                raise OSError(exc.errno, f"{exc.strerror}; and the ending does not fit in {path}'s "
                                         f"{room} bytes") from None
            file.seek(0)
            file.write(data + b" " * (room - len(data)))
            file.flush()
            os.fsync(file.fileno())


def read_meta(folder: Path) -> dict[str, Any]:
    """A run folder's meta.json, or RunFolderError naming the file when it is missing, cut short or not JSON."""
    path = folder / META_FILE
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise RunFolderError(f"{path}: no such file (not a deploy run folder?)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RunFolderError(f"{path}: cannot read it ({exc})") from None
    except json.JSONDecodeError as exc:
        raise RunFolderError(f"{path}: not valid JSON at line {exc.lineno} ({exc.msg}; cut short?)") from None
    if not isinstance(meta, dict):
        raise RunFolderError(f"{path}: expected a JSON object, got {type(meta).__name__}")
    return meta


class EventLog:
    def __init__(self, folder: Path) -> None:
        self.path = folder / EVENTS_FILE
        self._file = self.path.open("a")

    def write(self, time_s: float, kind: str, **fields: Any) -> None:
        self.write_record(self.record(time_s, kind, **fields))

    @staticmethod
    def record(time_s: float, kind: str, **fields: Any) -> str:
        """One event as its line (stamped with the wall clock now)."""
        return json.dumps({"t": round(time_s, 6), "wall": time.time(), "kind": kind, **fields},
                          default=_jsonable) + "\n"

    def write_record(self, line: str) -> None:
        self._file.write(line)
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def read_jsonl(path: Path, *, skip_cut_last: bool) -> list[tuple[int, Any]]:
    """Each non-blank line of a JSON Lines file, decoded, with its line number; RunFolderError naming the file or
    the line that cannot be read. `skip_cut_last`: a last line that is not JSON is the record a crash cut,
    skipped with a warning (the lines before it are whole)."""
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise RunFolderError(f"{path}: cannot read it ({exc})") from None
    records: list[tuple[int, Any]] = []
    last = max((number for number, line in enumerate(lines, start=1) if line.strip()), default=0)
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            records.append((number, json.loads(line)))
        except json.JSONDecodeError as exc:
            if skip_cut_last and number == last:
                _warn_once(f"{path}: line {number}: cut short (the run ended while writing it): skipped, "
                           f"the {len(records)} records before it read")
                break
            raise RunFolderError(f"{path}: line {number}: not valid JSON ({exc.msg}; cut short?)") from None
    return records


def read_events(folder: Path) -> list[dict[str, Any]]:
    """A run folder's events.jsonl, one record a line (none without the file); RunFolderError naming the line that
    is not an event (cut short, not JSON)."""
    path = folder / EVENTS_FILE
    if not path.exists():
        return []
    events = []
    for number, event in read_jsonl(path, skip_cut_last=True):
        if not isinstance(event, dict) or not isinstance(event.get("kind"), str) \
                or not isinstance(event.get("t"), (int, float)):
            raise RunFolderError(f"{path}: line {number}: expected an event object with 't' and 'kind'")
        events.append(event)
    return events


class CycleLog:
    """Per-cycle rows of fixed-shape fields, saved as .npz chunks of `chunk_cycles` rows."""

    def __init__(self, folder: Path, fields: Mapping[str, tuple[tuple[int, ...], Any]],
                 chunk_cycles: int = 50) -> None:
        self.folder = folder / CYCLES_DIR
        self.folder.mkdir(parents=True, exist_ok=True)
        self.fields = dict(fields)
        self.chunk_cycles = chunk_cycles
        self._buffers = {name: np.zeros((chunk_cycles, *shape), dtype=dtype)
                         for name, (shape, dtype) in self.fields.items()}
        self._rows = 0
        self._chunk = 0

    def record(self, values: Mapping[str, Any]) -> None:
        """One cycle's row; fields not given stay zero. A full chunk must be flushed before the next row."""
        if self._rows == self.chunk_cycles:
            self.flush()
        row = self._rows
        for name, value in values.items():
            self._buffers[name][row] = value
        self._rows += 1

    @property
    def full(self) -> bool:
        return self._rows == self.chunk_cycles

    def drop(self) -> None:
        """Forget the rows held (the logging stopped)."""
        self._rows = 0

    def flush(self) -> None:
        """Write the rows held (a whole file, atomically) and start a new chunk."""
        if not self._rows:
            return
        tmp = self.folder / f".{self._chunk:06d}.tmp.npz"
        np.savez(tmp, **{name: buffer[: self._rows] for name, buffer in self._buffers.items()})
        os.replace(tmp, self.folder / f"{self._chunk:06d}.npz")
        self._chunk += 1
        self._rows = 0
        for buffer in self._buffers.values():
            buffer.fill(0)


def read_cycles(folder: Path) -> dict[str, np.ndarray]:
    """Every chunk of a run, concatenated in cycle order; every field with one row per cycle."""
    files = sorted((folder / CYCLES_DIR).glob("[0-9]*.npz"))
    if not files:
        return {}
    chunks = [_read_chunk(f) for f in files[:-1]]
    try:
        chunks.append(_read_chunk(files[-1]))
    except CutRecordError as exc:  # the chunk a crash or a full disk cut: the ones before it are whole
        _warn_once(f"{exc}: skipped, the {len(chunks)} chunks before it read")
        files = files[:-1]
        if not chunks:
            return {}
    for file, chunk in zip(files, chunks, strict=True):
        if set(chunk) != set(chunks[0]):
            raise RunFolderError(f"{file}: fields {sorted(chunk)} differ from {files[0].name}'s {sorted(chunks[0])}")
        for name, values in chunk.items():
            if values.shape[1:] != chunks[0][name].shape[1:]:
                raise RunFolderError(f"{file}: field {name} has shape {values.shape}, {files[0].name}'s has "
                                     f"{chunks[0][name].shape}")
    return {name: np.concatenate([c[name] for c in chunks]) for name in chunks[0]}


def run_notes(meta: Mapping[str, Any], cycles: Mapping[str, np.ndarray]) -> list[str]:
    """What a reader of the run must know before its figures: it has no ending (the process died: SIGKILL, a
    crash, a power cut) or it never walked."""
    notes = []
    if not meta.get("ended"):
        notes.append("the run has no ending (meta.json: no 'ended': the process died before closing it, e.g. "
                     "SIGKILL, a crash or a power cut; the motors' own timeout braked them)")
    states = meta.get("states")
    walked = isinstance(states, list) and "walk" in states and "state" in cycles \
        and bool((cycles["state"] == states.index("walk")).any())
    if not walked:
        ending = f": {meta['message']}" if meta.get("message") else ""
        notes.append(f"the run never walked (no cycle in WALK{ending})")
    return notes


def _read_chunk(file: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(file, allow_pickle=False) as archive:
            chunk = {name: archive[name] for name in archive.files}
    except (OSError, EOFError, zipfile.BadZipFile) as exc:  # a zip that ends early: what a crash leaves
        raise CutRecordError(f"{file}: not a readable cycle chunk ({exc}; cut short?)") from None
    except ValueError as exc:  # not a zip at all (np.load reads it as a pickle): not a crash's
        raise RunFolderError(f"{file}: not a readable cycle chunk ({exc})") from None
    rows = {values.shape[0] if values.ndim else None for values in chunk.values()}
    if not chunk or len(rows) != 1 or None in rows:
        raise RunFolderError(f"{file}: expected fields with one row per cycle, got shapes "
                             f"{ {name: values.shape for name, values in chunk.items()} }")
    return chunk


PER_JOINT_FIELDS = ("position", "velocity", "torque", "temperature", "age", "target", "torque_estimate", "fault",
                    "position_clamped", "rate_limited", "effort_limited")
VECTOR_FIELDS = {"command": 3, "imu_quaternion": 4, "imu_gyro": 3}
SCALAR_FIELDS = ("time", "state", "mode", "trip", "tilt", "lateness", "work", "send", "receive")


def read_run(folder: Path) -> tuple[dict[str, Any], dict[str, np.ndarray], list[dict[str, Any]]]:
    """meta.json, the cycles and the events of a run, the cycles checked against meta.json: every field one row
    per cycle and as wide as the joints (or the policy's actions) it names, states indices into its states."""
    meta, cycles, events = read_meta(folder), read_cycles(folder), read_events(folder)
    where = folder / META_FILE
    names = {}
    for key in ("states", "joint_names", "policy_joint_names"):
        value = meta.get(key)
        if not isinstance(value, list) or not value or not all(isinstance(n, str) for n in value):
            raise RunFolderError(f"{where}: {key}: expected a list of names, got {value!r:.60}")
        names[key] = value
    missing = sorted(set(names["policy_joint_names"]) - set(names["joint_names"]))
    if missing:
        raise RunFolderError(f"{where}: policy_joint_names: {missing[0]!r} is not in joint_names")
    if not cycles:
        return meta, cycles, events
    widths = {**dict.fromkeys(PER_JOINT_FIELDS, len(names["joint_names"])),
              # an excitation run (--excite) acts on every joint and names them
              "action": len(meta.get("action_joint_names") or names["policy_joint_names"]), **VECTOR_FIELDS}
    rows = len(next(iter(cycles.values())))
    for name in ("time", "state"):
        if name not in cycles:
            raise RunFolderError(f"{folder / CYCLES_DIR}: field {name}: missing")
    for name, values in cycles.items():
        # A field this table does not know (a newer loop's) is checked for its rows only.
        shape = (rows, widths[name]) if name in widths else (rows, *values.shape[1:])
        if name in SCALAR_FIELDS:
            shape = (rows,)
        if values.shape != shape:
            raise RunFolderError(f"{folder / CYCLES_DIR}: field {name}: expected shape {shape} (from {META_FILE}), "
                                 f"got {values.shape}")
    state = cycles["state"]
    if not np.issubdtype(state.dtype, np.integer) or state.min() < 0 or state.max() >= len(names["states"]):
        raise RunFolderError(f"{folder / CYCLES_DIR}: field state: expected indices into {META_FILE}'s "
                             f"{len(names['states'])} states, got {state.min()}..{state.max()}")
    return meta, cycles, events


def _listening_bus(interface: str, channel: str, fd: bool) -> can.BusABC:
    # python-can and the HAL load here, where the deploy logs a bus: reading a run folder needs neither
    import can

    from hiwalk.hal.bus import open_can_channel

    if interface == "virtual":
        # Unbounded on purpose: a full virtual queue makes the *sender* fail, so a log that fell behind would
        # cost the motors their commands. flush() drains it every cycle.
        return can.Bus(interface="virtual", channel=channel, rx_queue_size=0, receive_own_messages=False,
                       protocol=can.CanProtocol.CAN_FD if fd else can.CanProtocol.CAN_20)
    return open_can_channel(interface, channel, fd=fd)  # a full socket buffer drops for this socket alone


class CanTrafficLog:
    """A listening socket per port beside the motor bus: it sees the host's commands and the motors' replies
    (both directions) without touching the control loop's sockets; `drain()` writes what it saw."""

    def __init__(self, path: Path, interface: str, channels: Sequence[str], fd: bool) -> None:
        self.path = path
        import can

        self._buses = [_listening_bus(interface, channel, fd) for channel in channels]
        self._writer = can.CanutilsLogWriter(path)
        # python-can's virtual and UDP buses hand a listener every frame as rx; SocketCAN marks local sends itself.
        self._mark_direction = interface != "socketcan"
        self.frames = 0

    def drain(self) -> None:
        for bus in self._buses:
            for _ in range(_MAX_DRAIN):
                message = bus.recv(0)
                if message is None:
                    break
                if self._mark_direction:
                    message.is_rx = not _is_host_command(message.arbitration_id)
                self._writer.on_message_received(message)
                self.frames += 1

    def flush(self) -> None:
        """Drain, then push the file's buffer to the OS, so a crash loses no more than the frames since."""
        self.drain()
        self._writer.file.flush()

    def close(self) -> None:
        try:
            self.drain()
        finally:
            self.abandon()

    def abandon(self) -> None:
        """Stop listening and let the file go, without draining (the disk failed)."""
        for bus in self._buses:
            bus.shutdown()
        self._buses = []
        self._writer.stop()


def _is_host_command(arbitration_id: int) -> bool:
    try:
        return parse_id(arbitration_id).is_command
    except ProtocolError:  # not a motor frame: the mock's IMU, which the robot side sends
        return False


class RunLog:
    """The run folder's writers together: events, cycle rows and (when attached) the CAN traffic log.

    `event` and `cycle` only keep what they are given (no I/O); `flush` writes it, after the cycle's command.
    The first write that fails stops all writing (`failure` says which file and why, one line on the log).
    """

    def __init__(self, folder: Path, fields: Mapping[str, tuple[tuple[int, ...], Any]],
                 chunk_cycles: int = 50) -> None:
        self.folder = folder
        self.events = EventLog(folder)
        self.cycles = CycleLog(folder, fields, chunk_cycles)
        self.can_log: CanTrafficLog | None = None
        self.failure: dict[str, Any] | None = None  # the write that stopped the logging
        self._queued: list[str] = []

    def event(self, time_s: float, kind: str, **fields: Any) -> None:
        if self.failure is None:
            self._queued.append(self.events.record(time_s, kind, **fields))

    def cycle(self, values: Mapping[str, Any]) -> None:
        if self.cycles.full:  # not flushed (the logging stopped): the rows are dropped, not written now
            self.cycles.drop()
        self.cycles.record(values)

    def flush(self) -> None:
        """The slack-time part of logging: the cycle's events, the CAN frames seen so far, and the cycle chunk
        once full."""
        if self.failure is not None:
            return
        self._write(self.events.path, self._write_events)
        if self.cycles.full:
            self._write(self.cycles.folder, self.cycles.flush)
            if self.can_log is not None:
                self._write(self.can_log.path, self.can_log.flush)
        elif self.can_log is not None:
            self._write(self.can_log.path, self.can_log.drain)

    def _write_events(self) -> None:
        queued, self._queued = self._queued, []
        for line in queued:
            self.events.write_record(line)

    def _write(self, path: Path, write: Any) -> None:
        if self.failure is not None:
            return
        try:
            write()
        except OSError as exc:
            self.failure = {"file": str(path), "error": exc.strerror or str(exc),
                            "errno": errno.errorcode.get(exc.errno or 0), "wall": time.time()}
            log.error(f"hiwalk-deploy: {path}: cannot write ({self.failure['error']}): the run folder's logging "
                      f"stops here, the session goes on")
            self._stop_writers()

    def _stop_writers(self) -> None:
        """After a failed write: nothing more is written, every file is let go (errors ignored: the disk failed)."""
        self._queued.clear()
        self.cycles.drop()
        for close in ((self.can_log.abandon,) if self.can_log is not None else ()) + (self.events.close,):
            with contextlib.suppress(OSError):
                close()

    def close(self) -> None:
        """Everything to disk; each writer is closed even when another fails."""
        self.flush()
        self._write(self.cycles.folder, self.cycles.flush)
        if self.can_log is not None:
            self._write(self.can_log.path, self.can_log.close)
        self._write(self.events.path, self.events.close)
