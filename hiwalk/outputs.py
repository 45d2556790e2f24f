"""Where a command writes when the user does not say: with the training run a policy came from, else under
`runs/` in the working directory; never beside a file the user only reads (a shipped policy lies in the
checkout's tracked `policies/`, or inside a wheel)."""

from __future__ import annotations

from pathlib import Path

RUNS_DIR = Path("runs")
DEPLOY_RUNS_DIR = RUNS_DIR / "deploy"  # hiwalk-deploy makes one folder a session here
RUN_CONFIG_FILE = "config.yaml"  # hiwalk-train writes it first into every run folder


def default_output(policy: Path, kind: str) -> Path:
    """The folder `kind` ("eval", "play") writes its results about `policy` to: `<stem>_<kind>/` beside a policy
    in a training run's folder, `runs/<kind>/<stem>/` for any other."""
    if (policy.parent / RUN_CONFIG_FILE).is_file():
        return policy.with_name(f"{policy.stem}_{kind}")
    return RUNS_DIR / kind / policy.stem
