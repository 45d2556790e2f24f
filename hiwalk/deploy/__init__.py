"""Deployment: `hiwalk-deploy` runs an exported policy on the Hi (SocketCAN) or on the in-process mock.

- safety.py         the Pinocchio safety layer, the only road to the motors (SafeCommand, SafeBus)
- state_machine.py  CONNECT -> PASSIVE -> RAMP -> STAND <-> WALK, anything -> DAMP
- clock.py          real time (sleep; with the mock: simulate, then sleep) or lockstep with the mock
- loop.py           the fixed-rate controller: one cycle per policy period
- commands.py       velocity commands: fixed, a script, the keyboard
- telemetry.py      the run folder: events, per-cycle arrays, the CAN traffic
- cli.py            hiwalk-deploy; plot.py: hiwalk-plot
"""
