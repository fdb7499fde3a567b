"""The layers and the ROS boundary, as tests (README "Layout").

Every import of every module of the package counts, at module level and inside
functions. Rules:

* ROS (``rclpy``, ``rosidl_*``, ``rcl_interfaces``, ``builtin_interfaces``,
  ``*_msgs``) and ``brake_squeal.ros`` are imported only in ``brake_squeal/ros/``
  and the ros command group ``brake_squeal/cli/ros.py`` (plus the one shim
  ``brake_squeal/node.py``, which only re-exports and says so);
* the core (top-level modules) imports neither ``mcap`` nor any subpackage;
* ``sim/``, ``batch/`` and ``bag/`` import neither ``ros/`` nor ``cli/``; ``sim/``
  and ``batch/`` import neither ``bag/`` nor ``mcap``; ``sim/`` and ``bag/`` do not
  import ``batch/`` (batch work sits on the engine, not under it); ``ros/`` does not
  import ``cli/``;
* every module opens with a docstring saying what it owns and what it may import.
"""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "ros_pkg" / "brake_squeal"
MODULES = sorted(PKG.rglob("*.py"))
SHIM = PKG / "node.py"
ROS_ALLOWED = (PKG / "ros",)
ROS_ALLOWED_FILES = {PKG / "cli" / "ros.py", SHIM}


def _rel(path):
    return path.relative_to(PKG).as_posix()


def imports(path):
    """Absolute names of every module ``path`` imports (any nesting level)."""
    tree = ast.parse(path.read_text(), str(path))
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    package = parts[:-1] if parts[-1] != "__init__" else parts[:-1]
    if parts[-1] == "__init__":
        package = parts[:-1]
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            names.append(mod)
            names += [f"{mod}.{a.name}" for a in node.names]   # from pkg import submodule
    return names


def _is_ros(name):
    top = name.split(".")[0]
    return (top in ("rclpy", "rcl_interfaces", "builtin_interfaces") or top.startswith("rosidl")
            or top.endswith("_msgs") or name == "brake_squeal.ros" or name.startswith("brake_squeal.ros."))


def _layer(path):
    rel = path.relative_to(PKG).parts
    return rel[0] if len(rel) > 1 else "core"


def test_the_walk_sees_function_level_imports(tmp_path):
    f = PKG / "cli" / "ros.py"
    assert any(n.startswith("rclpy") for n in imports(f))        # imported inside handlers
    assert len(MODULES) > 40


@pytest.mark.parametrize("path", MODULES, ids=_rel)
def test_ros_only_in_the_ros_layer(path):
    if any(path.is_relative_to(d) for d in ROS_ALLOWED) or path in ROS_ALLOWED_FILES:
        return
    bad = sorted({n for n in imports(path) if _is_ros(n)})
    assert not bad, f"{_rel(path)} imports {', '.join(bad)}"


def test_the_shim_only_re_exports():
    doc = ast.get_docstring(ast.parse(SHIM.read_text()))
    assert "shim" in doc.lower() and "re-export" in doc.lower()
    body = [n for n in ast.parse(SHIM.read_text()).body
            if not (isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant))]
    kinds = {type(n).__name__ for n in body}
    assert kinds <= {"Import", "ImportFrom", "Assign", "If"}, kinds


_FORBIDDEN = {
    "core": ("mcap", "mcap_ros2", "brake_squeal.sim", "brake_squeal.bag", "brake_squeal.batch",
             "brake_squeal.ros", "brake_squeal.cli"),
    "sim": ("mcap", "mcap_ros2", "brake_squeal.bag", "brake_squeal.batch", "brake_squeal.ros",
            "brake_squeal.cli"),
    "batch": ("mcap", "mcap_ros2", "brake_squeal.bag", "brake_squeal.ros", "brake_squeal.cli"),
    "bag": ("brake_squeal.batch", "brake_squeal.ros", "brake_squeal.cli"),
    "ros": ("brake_squeal.cli",),
    "cli": (),
}


@pytest.mark.parametrize("path", MODULES, ids=_rel)
def test_layers_import_only_what_they_may(path):
    layer = _layer(path)
    if path == SHIM:
        return
    bad = sorted({n for n in imports(path)
                  for f in _FORBIDDEN[layer] if n == f or n.startswith(f + ".")})
    assert not bad, f"{_rel(path)} ({layer}) imports {', '.join(bad)}"


@pytest.mark.parametrize("path", MODULES, ids=_rel)
def test_every_module_says_what_it_owns_and_may_import(path):
    doc = ast.get_docstring(ast.parse(path.read_text()))
    assert doc, f"{_rel(path)} has no docstring"
    if path.name == "__main__.py":
        return
    assert "may import" in doc.lower(), f"{_rel(path)}: docstring does not say what it may import"


def test_the_rules_catch_a_violation(tmp_path, monkeypatch):
    """The walk resolves relative and function-level imports (a violation is found)."""
    f = PKG / "sim" / "_probe_violation.py"
    f.write_text('"""probe. May import: nothing."""\n\ndef f():\n    from ..ros import node\n'
                 '    import rclpy\n')
    try:
        names = imports(f)
        assert "brake_squeal.ros" in names and "rclpy" in names
        assert any(_is_ros(n) for n in names)
    finally:
        f.unlink()
