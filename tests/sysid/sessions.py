"""What the sysid tests share: a lockstep mock session run to its end, its run folder kept."""

from __future__ import annotations

from pathlib import Path

from hiwalk.deploy.session import Session, SessionOptions, run_to_end


def recorded_run(options: SessionOptions) -> Path:
    """Run the session to its planned end (asserted) and return its run folder."""
    session = Session(options)
    assert run_to_end(session) == "finished"
    return session.folder
