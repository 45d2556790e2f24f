"""The motor firmware as the mock runs it: each motor's mode law at the physics rate, its command timeout and
its faults. Vectorised over the motors (index i = motor i = joint i); all quantities are in motor space.

- STOP: no torque (phases open).
- BRAKE: phases shorted, tau = -BRAKE_DAMPING * velocity.
- MIT: tau = kp (p* - p) + kd (v* - v) + tau_ff, saturated at the motor model's torque limit.
- Command timeout: when no motor command (any mode) arrives for the timeout, the motor brakes and reports
  COMMUNICATION_TIMEOUT. The state latches, as moteus' watchdog does: MIT commands are refused until a STOP
  or BRAKE command acknowledges it. State requests and version queries do not feed the watchdog.
- An injected fault code disables the output (no torque) and the motor reports Mode.FAULT with the code.
- Identification (`FirmwareIdentity`): the versions and model each motor reports, in which layout, or none.

Every mode is one PD law, tau = kp (p* - p) + kd (v* - v) + tau_ff, with the mode in its coefficients (BRAKE:
kd = BRAKE_DAMPING, the rest 0; STOP and a fault: all 0). The coefficients change only when a command, a
timeout or a fault does, so the physics step evaluates the law and nothing else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hiwalk.hal.protocol import Fault, Mode, MotorCommand, MotorState, Version, VersionLayout

# Output torque per q-axis ampere of a 36:1 5047, an estimate (not measured): it gives the CURRENTS reply.
TORQUE_CONSTANT = 1.5  # Nm/A
# Shorted-phase damping at the output shaft. Estimated as TORQUE_CONSTANT^2 / phase resistance (about 1 ohm):
# order 2 Nm·s/rad; not measured on a motor.
BRAKE_DAMPING = 2.0  # Nm·s/rad
AMBIENT_TEMPERATURE = 30.0  # °C, a motor's temperature before any ramp
SUPPORTED_MODES = (Mode.STOP, Mode.BRAKE, Mode.MIT)
_COUNTER = 1 << 16  # the firmware's command counter wraps like a uint16
HARDWARE_VERSION = Version(1, 0, 0)


@dataclass(frozen=True)
class FirmwareIdentity:
    """What one motor's firmware says about itself, and in which of the layouts HighTorque's sources show.

    None for `firmware`, `hardware` or `model` means the motor does not answer that query at all.
    `older_protocol`: the motor runs HighTorque's older protocol, deaf to every frame of this table; it
    answers only that protocol's firmware version query (the start-up probe's last resort).
    """

    firmware: Version | None
    model: str | None
    hardware: Version | None = HARDWARE_VERSION
    version_layout: VersionLayout = VersionLayout.BYTES
    model_nibbles: bool = False  # the model as the low nibbles of its ASCII bytes (older firmware)
    acknowledges: bool = True  # answers `03 ..` system commands with `03 00`
    older_protocol: bool = False


class MotorFirmware:
    def __init__(
        self, torque_limits: np.ndarray, velocity_limits: np.ndarray, command_timeout_s: float
    ) -> None:
        n = len(torque_limits)
        self.torque_limits = np.asarray(torque_limits, dtype=float)
        self.velocity_limits = np.asarray(velocity_limits, dtype=float)
        self.mode: list[Mode] = [Mode.STOP] * n
        self._mit = np.zeros(n, dtype=bool)
        self._brake = np.zeros(n, dtype=bool)
        self._target = np.zeros((5, n))  # position, velocity, feed-forward torque, kp, kd
        self.timeout_s = np.full(n, float(command_timeout_s))
        self.last_command_s = np.full(n, np.nan)  # nan: no command yet, the watchdog is not armed
        self.timed_out = np.zeros(n, dtype=bool)
        self.injected_fault = np.zeros(n, dtype=int)
        self.zero = np.zeros(n)  # what SetZero subtracted from the encoder
        self.count = np.zeros(n, dtype=int)
        self.torque = np.zeros(n)  # what the last step applied
        self.temperature = np.full(n, AMBIENT_TEMPERATURE)
        self._law = np.zeros((5, n))  # the coefficients the modes give, laid out like _target
        # The motor model (hiwalk.mock.actuators): the gains the motor really applies, its speed envelope.
        self.kp_scale, self.kd_scale = np.ones(n), np.ones(n)
        self.no_load_speed = np.full(n, math.inf)
        self._watchdog_s = math.inf  # no motor can time out before this
        self._stale = True  # _law and _watchdog_s need recomputing

    def command(self, i: int, command: MotorCommand, now: float) -> bool:
        """Apply one motor command; False when the firmware refuses it (unsupported mode, latched timeout)."""
        self.count[i] = (self.count[i] + 1) % _COUNTER
        self.last_command_s[i] = now
        self._stale = True
        if command.mode not in SUPPORTED_MODES:
            return False
        if command.mode is Mode.MIT and self.timed_out[i]:
            return False
        self.timed_out[i] = False
        self.mode[i] = command.mode
        self._mit[i] = command.mode is Mode.MIT
        self._brake[i] = command.mode is Mode.BRAKE
        self._target[:, i] = (command.position, command.velocity, command.torque, command.kp, command.kd)
        return True

    def reboot(self, i: int) -> None:
        self.mode[i] = Mode.STOP
        self._mit[i] = self._brake[i] = self.timed_out[i] = False
        self.last_command_s[i] = np.nan
        self._stale = True

    def set_timeout(self, i: int, seconds: float) -> None:
        self.timeout_s[i] = seconds
        self._stale = True

    def inject_faults(self, codes: np.ndarray) -> None:
        """The fault byte each motor latches (0: none) from now on."""
        if not np.array_equal(codes, self.injected_fault):
            self.injected_fault[:] = codes
            self._stale = True

    def set_zero(self, i: int, encoder_position: float) -> None:
        self.zero[i] = encoder_position

    def set_motor_model(self, kp_scale: np.ndarray, kd_scale: np.ndarray, no_load_speed: np.ndarray) -> None:
        """Gain errors (each mode's kp and kd scaled) and the torque-speed envelope: driving along its motion a
        motor gives at most torque_limit (1 - |v| / no_load_speed), braking it the whole limit (as training)."""
        self.kp_scale, self.kd_scale = np.asarray(kp_scale, float), np.asarray(kd_scale, float)
        self.no_load_speed = np.asarray(no_load_speed, float)
        self._stale = True

    def step(self, encoder_position: np.ndarray, velocity: np.ndarray, now: float) -> np.ndarray:
        """The torque every motor applies for the next physics step."""
        if self._stale:
            self._refresh()
        if now >= self._watchdog_s:
            timed_out = self.timed_out | (now - self.last_command_s > self.timeout_s)  # nan compares False
            if (timed_out != self.timed_out).any():
                self.timed_out = timed_out
                self._refresh()
        p, v, tff, kp, kd = self._law
        torque = kp * (p - (encoder_position - self.zero)) + kd * (v - velocity) + tff
        limit = self.torque_limits
        if np.isfinite(self.no_load_speed).any():
            driving = np.minimum(limit, limit * np.maximum(1.0 - np.abs(velocity) / self.no_load_speed, 0.0))
            self.torque = np.clip(torque, -np.where(velocity < 0, driving, limit),
                                  np.where(velocity > 0, driving, limit))
        else:
            self.torque = np.minimum(np.maximum(torque, -limit), limit)
        return self.torque

    def _refresh(self) -> None:
        """The law's coefficients for every motor's mode, and the earliest time a motor may time out."""
        braking = (self._brake | self.timed_out) & (self.injected_fault == 0)
        driving = self._mit & ~self.timed_out & (self.injected_fault == 0)
        self._law = np.where(driving, self._target, 0.0)
        self._law[4, braking] = BRAKE_DAMPING
        self._law[3] *= self.kp_scale
        self._law[4] *= self.kd_scale
        deadlines = (self.last_command_s + self.timeout_s)[~self.timed_out]
        deadlines = deadlines[~np.isnan(deadlines)]
        # A little early: step() decides with the exact test, as now - last > timeout.
        self._watchdog_s = float(deadlines.min()) - 1e-9 if deadlines.size else math.inf
        self._stale = False

    def reported_mode(self, i: int) -> Mode:
        if self.injected_fault[i]:
            return Mode.FAULT
        return Mode.BRAKE if self.timed_out[i] else self.mode[i]

    def reported_fault(self, i: int) -> int:
        if self.injected_fault[i]:
            return int(self.injected_fault[i])
        return Fault.COMMUNICATION_TIMEOUT if self.timed_out[i] else Fault.NONE

    def state(self, i: int, motor_id: int, encoder_position: float, velocity: float) -> MotorState:
        """Everything a reply may carry; the encoder reads what it can (velocity within the motor's limit)."""
        limit = self.velocity_limits[i]
        return MotorState(
            motor_id=motor_id, mode=self.reported_mode(i), fault=self.reported_fault(i),
            position=float(encoder_position - self.zero[i]), velocity=float(np.clip(velocity, -limit, limit)),
            torque=float(self.torque[i]), temperature=float(self.temperature[i]), count=int(self.count[i]),
            current_d=0.0, current_q=float(self.torque[i]) / TORQUE_CONSTANT,
        )
