"""hiwalk: train, export and deploy a walking policy for the HighTorque Hi."""

from hiwalk.logs import install as _install_logging

_install_logging()
