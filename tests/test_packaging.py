"""The wheel a normal (not editable) install gets: every module, py.typed, and the shipped robot descriptions and
policies, found inside the installed package."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHIPPED = ("robot_configs/hi", "policies")  # folders whose every file ships, at hiwalk/<folder> in the wheel


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel built from a copy of what it is built from (the checkout gets no build/ folder)."""
    root = tmp_path_factory.mktemp("wheel")
    source = root / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, source)
    for name in ("hiwalk", "robot_configs", "policies"):
        shutil.copytree(REPO / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                    "--wheel-dir", str(root / "dist"), str(source)], check=True, timeout=300)
    return next((root / "dist").glob("hiwalk-*.whl"))


def test_the_wheel_holds_every_module_and_every_shipped_file(wheel):
    held = set(zipfile.ZipFile(wheel).namelist())
    modules = {f"hiwalk/{path.relative_to(REPO / 'hiwalk').as_posix()}" for path in (REPO / "hiwalk").rglob("*.py")}
    data = {f"hiwalk/{path.relative_to(REPO).as_posix()}" for folder in SHIPPED
            for path in (REPO / folder).iterdir() if path.is_file()}
    data |= {f"hiwalk/{path.relative_to(REPO / 'hiwalk').as_posix()}"
             for path in (REPO / "hiwalk/deploy/gamepads").glob("*.yaml")}
    assert {"hiwalk/robot_configs/hi/robot.yaml", "hiwalk/policies/hi_lstm.onnx",
            "hiwalk/deploy/gamepads/logitech-f710.yaml", "hiwalk/deploy/gamepads/xbox.yaml"} <= data
    assert sorted((modules | data | {"hiwalk/py.typed"}) - held) == []


def test_the_installed_package_finds_its_robot_and_policy_inside_itself(wheel, tmp_path):
    site = tmp_path / "site-packages"
    zipfile.ZipFile(wheel).extractall(site)
    result = subprocess.run(
        [sys.executable, "-c", "from hiwalk.shipped import DEFAULT_POLICY\n"
                               "from hiwalk.deploy.gamepad import load_mapping\n"
                               "from hiwalk.robot import load_robot\n"
                               "print(load_robot().directory, DEFAULT_POLICY, load_mapping('xbox').name, sep='\\n')"],
        capture_output=True, text=True, cwd=tmp_path, env={"PYTHONPATH": str(site)}, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == [str(site / "hiwalk/robot_configs/hi"),
                                          str(site / "hiwalk/policies/hi_lstm.onnx"), "Xbox One / Series (USB, xpad)"]
