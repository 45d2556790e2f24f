"""One controller per bus: command frames this host did not send are another controller's.

A motor obeys every command that reaches it, from whoever sends it; two controllers on one bus each see the
other's replies as duplicates and late ones, and the motors follow whichever spoke last. The bus reads only
what others send (python-can's buses do not hand a socket its own frames back; the CAN log listens on its own
sockets), so any host-to-motor frame it reads is foreign: `ForeignCommands` keeps count of them by port and
motor id. python-can's UDP multicast bus is the exception: the group loops every frame back to its sender, so
there (`echoes`) a frame equal to one this bus sent lately is its own echo (a foreign frame identical to one of
ours, byte for byte, goes unseen there). Before the probe claims the bus it listens (`LISTEN_BEFORE_CLAIM_S`)
and refuses to start when it heard one; during the session the safety layer trips on the first (safety.py,
TripCause.FOREIGN_CONTROLLER).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from hiwalk.hal.protocol import ProtocolError, parse_id

_ECHOES = 256  # frames a port sends before their echoes are back: a few cycles of 23 motors
# Longer than one period of any controller at 50 Hz or faster (the Hi's own loop sends every 10 ms: 3 frames a
# motor in this time); short, because a robot standing at zero torque sags meanwhile.
LISTEN_BEFORE_CLAIM_S = 0.03


@dataclass
class ForeignCommands:
    """Host-to-motor frames read from the bus (none of them ours), by port: the motor ids they addressed."""

    echoes: bool = False  # the bus hands its own frames back (UDP multicast)
    heard: dict[str, set[int]] = field(default_factory=dict)
    frames: int = 0
    _sent: dict[str, deque[tuple[int, bytes]]] = field(default_factory=dict)

    def sent(self, port: str, arbitration_id: int, data: bytes) -> None:
        """A frame this bus sent (remembered only where it comes back)."""
        if self.echoes:
            self._sent.setdefault(port, deque(maxlen=_ECHOES)).append((arbitration_id, data))

    def feed(self, port: str, arbitration_id: int, data: bytes) -> bool:
        """Count the frame when it is a command (to any motor, one-to-many included) and not our own echo; True
        when it is a command (ours or not: not a reply either way)."""
        try:
            frame = parse_id(arbitration_id)
        except ProtocolError:  # not a motor frame (the IMU's)
            return False
        if not frame.is_command:
            return False
        echoes = self._sent.get(port)
        if echoes and (arbitration_id, data) in echoes:
            echoes.remove((arbitration_id, data))
            return True
        self.heard.setdefault(port, set()).add(frame.target if not frame.one_to_many else 0)
        self.frames += 1
        return True

    def describe(self, channels: dict[str, str]) -> str:
        """Which port (and its channel) carried them, and the ids they addressed (0: one-to-many)."""
        return "; ".join(f"{port} ({channels.get(port, port)}): ids {', '.join(str(i) for i in sorted(ids))}"
                         for port, ids in sorted(self.heard.items()))
