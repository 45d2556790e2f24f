"""The README reads top to bottom for someone who copies each line: every command is called one way."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"
# how a copied line may start: the venv's own executables, making the venv, the repository's own tools
STARTS = (".venv/bin/", "python3 -m venv .venv", "tools/")


def shell_lines(text: str) -> list[str]:
    """Every command line of the README's bash blocks, comments and continuation lines left out."""
    lines = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.DOTALL):
        lines += [line for line in block.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    return lines


def test_every_readme_command_is_called_through_the_venv():
    lines = shell_lines(README.read_text())
    assert len(lines) >= 10  # the two commands, the tour, the GPU and robot sections
    for line in lines:
        for command in line.split("#", 1)[0].split("&&"):
            assert command.strip().startswith(STARTS), f"README: {command.strip()!r} is not called as {STARTS}"


def test_every_readme_install_of_the_checkout_reads_the_lock():
    installs = [found for found in re.findall(r"pip install[^`\n]*", README.read_text()) if " -e " in found]
    assert len(installs) >= 2  # the main job's, the GPU box's
    for install in installs:
        assert "-c lock.txt" in install, f"README: {install!r} does not read lock.txt"
