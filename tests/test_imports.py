"""Imports that flow one way: no cycles inside hiwalk, the robot's side without torch or MuJoCo, and every command's
--help without the heavy libraries (each checked in a fresh interpreter where they cannot be imported)."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from importlib.metadata import distribution
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "tensordict", "rsl_rl", "mujoco")
ROBOT_SIDE = (
    "hiwalk.robot", "hiwalk.robot_file", "hiwalk.model_check", "hiwalk.observation", "hiwalk.policy",
    "hiwalk.hal.bus", "hiwalk.hal.imu", "hiwalk.hal.protocol", "hiwalk.hal.transmission", "hiwalk.hal.yesense",
    "hiwalk.deploy.cli", "hiwalk.deploy.session", "hiwalk.deploy.loop", "hiwalk.deploy.safety",
    "hiwalk.deploy.telemetry", "hiwalk.deploy.commands", "hiwalk.deploy.clock", "hiwalk.deploy.state_machine",
    "hiwalk.deploy.plot", "hiwalk.deploy.run_plots", "hiwalk.deploy.signals", "hiwalk.deploy.realtime",
    "hiwalk.hal.bus_guard",
)


def run_without(blocked: tuple[str, ...], code: str) -> subprocess.CompletedProcess:
    """`code` in a fresh interpreter in which importing any of `blocked` fails as if it were not installed."""
    prelude = f"import sys\nsys.modules.update(dict.fromkeys({blocked!r}))\n"
    return subprocess.run([sys.executable, "-c", prelude + code], capture_output=True, text=True, cwd=REPO,
                          timeout=120)


def module_imports(root: Path = REPO, package: str = "hiwalk") -> dict[str, set[str]]:
    """Each module of `package` -> the modules of it that it imports anywhere: at the top, in functions and in
    TYPE_CHECKING blocks (a type-only import still ties the two modules together)."""
    files = {".".join(path.relative_to(root).with_suffix("").parts).removesuffix(".__init__"): path
             for path in (root / package).rglob("*.py")}
    graph = {}
    for name, path in files.items():
        imported = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                imported.add(node.module)
                imported.update(f"{node.module}.{alias.name}" for alias in node.names)
            elif isinstance(node, ast.Import):
                imported.update(alias.name for alias in node.names)
        graph[name] = {module for module in imported if module in files and module != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    done: set[str] = set()

    def visit(module: str, path: list[str]) -> list[str] | None:
        if module in path:
            return [*path[path.index(module):], module]
        if module in done:
            return None
        for dependency in sorted(graph[module]):
            if cycle := visit(dependency, [*path, module]):
                return cycle
        done.add(module)
        return None

    return next((cycle for module in sorted(graph) if (cycle := visit(module, []))), None)


def test_hiwalk_imports_have_no_cycle():
    graph = module_imports()
    assert graph["hiwalk.deploy.session"] >= {"hiwalk.robot", "hiwalk.policy"}  # the scan sees imports at all
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph))


def test_no_module_calls_a_command_line_and_export_lives_with_training():
    """A command line (a `cli` module) is an entry point only: what another part needs from it is a function
    elsewhere (playback exports a checkpoint through hiwalk.train.checkpoint_export, not hiwalk-export)."""
    graph = module_imports()
    callers = {module: sorted(d for d in dependencies if d.rsplit(".", 1)[-1] == "cli")
               for module, dependencies in graph.items()}
    assert {module: clis for module, clis in callers.items() if clis} == {}
    assert "hiwalk.train.export" in graph["hiwalk.train.runner"] and "hiwalk.export" not in graph
    assert not {d for d in graph["hiwalk.train.export"] if not d.startswith("hiwalk.train.")} - {
        "hiwalk.policy", "hiwalk.policy_file", "hiwalk.robot"}


def test_the_cycle_finder_finds_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]


def test_the_scan_sees_a_cycle_through_a_function_and_a_type_checking_block(tmp_path):
    """The circle robot.py once had: a loader importing the model check inside a function, the model check
    importing the loader's Robot under TYPE_CHECKING."""
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "robot.py").write_text("def load():\n    from pkg.check import check\n    check()\n")
    (package / "check.py").write_text("from typing import TYPE_CHECKING\n\nif TYPE_CHECKING:\n"
                                      "    from pkg.robot import Robot\n")
    assert find_cycle(module_imports(tmp_path, "pkg")) == ["pkg.check", "pkg.robot", "pkg.check"]


def test_the_wire_protocol_sits_below_the_robot_description():
    """The description validates can.firmware against the protocol's tables, and the rest of the HAL is built
    from the description: so the protocol imports nothing of hiwalk outside itself, and the description nothing
    of the HAL but the protocol's tables."""
    graph = module_imports()
    protocol = {name for name in graph if name.startswith("hiwalk.hal.protocol")}
    assert protocol >= {"hiwalk.hal.protocol", "hiwalk.hal.protocol.tables"}
    assert {d for name in protocol for d in graph[name]} <= protocol
    description = ("hiwalk.robot_file", "hiwalk.schema", "hiwalk.shipped")
    assert {d for name in description for d in graph[name] if d.startswith("hiwalk.hal")} == {
        "hiwalk.hal.protocol.tables"}


def test_the_robot_side_imports_neither_torch_nor_mujoco():
    """The deploy stack as the robot runs it: its modules, and a session loaded (description, model check,
    shipped policy, safety layer) without --mock."""
    result = run_without(HEAVY, f"""
import importlib
for name in {ROBOT_SIDE!r}:
    importlib.import_module(name)
from hiwalk.deploy.session import Session, SessionOptions
session = Session(SessionOptions())
print(session.robot.name, session.policy.metadata.arch)
""")
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["hi", "lstm"]


def test_every_console_script_prints_its_help_without_the_heavy_libraries():
    scripts = {ep.name: ep.value for ep in distribution("hiwalk").entry_points if ep.group == "console_scripts"}
    assert "hiwalk-deploy" in scripts
    result = run_without((*HEAVY, "matplotlib", "pinocchio", "onnxruntime", "onnx", "can"), f"""
import contextlib, importlib, io, json
codes = {{}}
for name, target in {scripts!r}.items():
    module, function = target.split(":")
    with contextlib.redirect_stdout(io.StringIO()) as out:
        try:
            codes[name] = getattr(importlib.import_module(module), function)(["--help"])
        except SystemExit as exc:
            codes[name] = exc.code
    codes[name] = (codes[name] or 0, "usage:" in out.getvalue())
print(json.dumps(codes))
""")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout) == {name: [0, True] for name in scripts}


def test_a_command_without_its_extra_says_what_to_install():
    result = run_without(HEAVY, """
import contextlib, io, json
from hiwalk.deploy.cli import main as deploy
from hiwalk.mock.cli import main as mock
from hiwalk.train.cli import export_main, main as train
said = {}
for name, command, argv in (("train", train, ["--run-name", "x"]), ("export", export_main, ["runs/x"]),
                            ("mock", mock, ["--can", "vcan0"]), ("deploy", deploy, ["--mock", "--lockstep"])):
    with contextlib.redirect_stderr(io.StringIO()) as err:
        try:
            code = command(argv)
        except SystemExit as exc:
            code = exc.code
    said[name] = [code, err.getvalue()]
print(json.dumps(said))
""")
    assert result.returncode == 0, result.stderr
    said = json.loads(result.stdout)
    for name, extra in (("train", "train"), ("export", "train"), ("mock", "mock"), ("deploy", "mock")):
        code, line = said[name]
        assert code == 2, (name, line)
        assert line.count("\n") == 1 and f"not installed here: pip install 'hiwalk[{extra}]'" in line, line
    assert said["deploy"][1] == ("hiwalk-deploy: --mock needs mujoco, not installed here: "
                                 "pip install 'hiwalk[mock]'\n")


def test_training_on_warp_without_mujoco_warp_says_to_install_the_gpu_extra():
    result = run_without(("warp", "mujoco_warp"), """
from hiwalk.train.cli import main
main(["--backend", "warp", "--run-name", "x"])
""")
    assert result.returncode == 2
    assert result.stderr == ("hiwalk-train: error: needs warp, mujoco_warp, not installed here: "
                             "pip install 'hiwalk[gpu]'\n")


def test_a_deploy_run_folder_is_scored_without_torch_or_mujoco(tmp_path):
    from .eval.test_suite import synthetic_run

    folder = synthetic_run(tmp_path / "run")
    result = run_without(HEAVY, f"""
import sys
from hiwalk.eval.cli import main
sys.exit(main(["--run", {str(folder)!r}]))
""")
    assert result.returncode == 0, result.stderr
    assert "arm_leg_correlation_left" in result.stdout and (folder / "eval" / "eval.json").is_file()
