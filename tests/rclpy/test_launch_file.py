"""launch_scripts/continuum_all.launch.py (for `ros2 launch`): it cannot run here (no `launch`/`launch_ros` in our
environment), so it is imported with recording stand-ins of the launch modules and its description is checked:
every executable is one of our binaries (a src/bin target), every parameter file exists, and its node set
(name, executable, parameter file) equals config/launch/all.yaml's."""

import ast
import importlib.util
import os
import re
import sys
import types
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
LAUNCH_FILE = REPO / "launch_scripts" / "continuum_all.launch.py"


class _Subst:
    """Stand-in substitution; `resolve(args)` gives its text with launch arguments `args`."""


class LaunchConfiguration(_Subst):
    def __init__(self, name, default=None):
        self.name, self.default = name, default

    def resolve(self, args):
        return args[self.name]


class PathJoinSubstitution(_Subst):
    def __init__(self, parts):
        self.parts = list(parts)

    def resolve(self, args):
        return os.path.join(*(_text(p, args) for p in self.parts))


def _text(v, args):
    if isinstance(v, _Subst):
        return v.resolve(args)
    if isinstance(v, (list, tuple)):
        return "".join(_text(x, args) for x in v)
    return str(v)


class _Action:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class DeclareLaunchArgument(_Action):
    pass


class Node(_Action):
    pass


class LaunchDescription:
    def __init__(self, actions=()):
        self.actions = list(actions)


def _stub_modules():
    mods = {
        "launch": types.ModuleType("launch"),
        "launch.actions": types.ModuleType("launch.actions"),
        "launch.substitutions": types.ModuleType("launch.substitutions"),
        "launch_ros": types.ModuleType("launch_ros"),
        "launch_ros.actions": types.ModuleType("launch_ros.actions"),
    }
    mods["launch"].LaunchDescription = LaunchDescription
    mods["launch.actions"].DeclareLaunchArgument = DeclareLaunchArgument
    mods["launch.substitutions"].LaunchConfiguration = LaunchConfiguration
    mods["launch.substitutions"].PathJoinSubstitution = PathJoinSubstitution
    mods["launch_ros.actions"].Node = Node
    return mods


@pytest.fixture
def description(monkeypatch):
    for name, mod in _stub_modules().items():
        monkeypatch.setitem(sys.modules, name, mod)
    monkeypatch.delenv("CARGO_TARGET_DIR", raising=False)
    spec = importlib.util.spec_from_file_location("continuum_all_launch", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.generate_launch_description()


def _bin_targets():
    """Our executables: src/bin/*.rs plus any [[bin]] name in Cargo.toml."""
    names = {p.stem for p in (REPO / "src" / "bin").glob("*.rs")}
    names |= set(re.findall(r'\[\[bin\]\]\s*name\s*=\s*"([^"]+)"', (REPO / "Cargo.toml").read_text()))
    return names


def _nodes(desc):
    declared = {a.args[0]: a.kwargs["default_value"] for a in desc.actions if isinstance(a, DeclareLaunchArgument)}
    out = []
    for a in desc.actions:
        if isinstance(a, Node):
            kw = a.kwargs
            assert "package" not in kw, "executables are given by path, not by ROS package"
            (params,) = kw["parameters"]
            out.append((kw["name"], _text(kw["executable"], declared), _text(params, declared)))
    return declared, out


def test_launch_file_is_valid_python_with_the_entry_point():
    tree = ast.parse(LAUNCH_FILE.read_text(), filename=str(LAUNCH_FILE))
    funcs = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert "generate_launch_description" in funcs


def test_launch_file_names_existing_executables_and_config_files(description):
    declared, nodes = _nodes(description)
    assert declared["bin_dir"] == str(REPO / "target" / "release")
    assert declared["config_dir"] == str(REPO / "config")
    bins = _bin_targets()
    for name, exe, params in nodes:
        assert Path(exe).parent == REPO / "target" / "release", exe
        assert Path(exe).name in bins, f"{name}: {exe} is not one of our binaries {sorted(bins)}"
        assert Path(params).is_file(), f"{name}: {params} does not exist"
        # The node's section exists in its parameter file (else it would run on defaults only).
        assert name in yaml.safe_load(Path(params).read_text()), f"{name} has no section in {params}"


def test_launch_file_node_set_equals_launch_all(description):
    _, nodes = _nodes(description)
    all_yaml = yaml.safe_load((REPO / "config" / "launch" / "all.yaml").read_text())
    want = []
    for n in all_yaml["nodes"]:
        args = n["args"]
        params = args[args.index("--params-file") + 1].replace("{config}", str(REPO / "config"))
        assert f"__node:={n['name']}" in args
        want.append((n["name"], n["executable"], params))
    got = [(name, Path(exe).name, params) for name, exe, params in nodes]
    assert got == want
