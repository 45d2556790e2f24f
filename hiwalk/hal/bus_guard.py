"""One controller per bus: command frames this host did not send are another controller's.

A motor obeys every command that reaches it, from whoever sends it; two controllers on one bus each see the
other's replies as duplicates and late ones, and the motors follow whichever spoke last. The bus reads only
what others send (python-can's buses do not hand a socket its own frames back; the CAN log listens on its own
sockets), so any host-to-motor frame it reads is foreign: `ForeignCommands` keeps count of them by port and
motor id. Before the probe claims the bus it listens (`LISTEN_BEFORE_CLAIM_S`) and refuses to start when
it heard one; during the session the safety layer trips on the first (safety.py, TripCause.FOREIGN_CONTROLLER).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hiwalk.hal.protocol import ProtocolError, parse_id

# Longer than two periods of any controller's cycle at 50 Hz or faster (the Hi's own loop sends every 10 ms).
LISTEN_BEFORE_CLAIM_S = 0.05


@dataclass
class ForeignCommands:
    """Host-to-motor frames read from the bus (none of them ours), by port: the motor ids they addressed."""

    heard: dict[str, set[int]] = field(default_factory=dict)
    frames: int = 0

    def feed(self, port: str, arbitration_id: int) -> bool:
        """Count the frame when it is a command (to any motor, one-to-many included); True when it was."""
        try:
            frame = parse_id(arbitration_id)
        except ProtocolError:  # not a motor frame (the IMU's)
            return False
        if not frame.is_command:
            return False
        self.heard.setdefault(port, set()).add(frame.target if not frame.one_to_many else 0)
        self.frames += 1
        return True

    def describe(self, channels: dict[str, str]) -> str:
        """Which port (and its channel) carried them, and the ids they addressed (0: one-to-many)."""
        return "; ".join(f"{port} ({channels.get(port, port)}): ids {', '.join(str(i) for i in sorted(ids))}"
                         for port, ids in sorted(self.heard.items()))
