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
import re
import shutil
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "ros_pkg" / "brake_squeal"
MODULES = sorted(PKG.rglob("*.py"))
SHIM = PKG / "node.py"
ROS_ALLOWED = (PKG / "ros",)
ROS_ALLOWED_FILES = {PKG / "cli" / "ros.py", SHIM}


def _rel(path):
    return path.relative_to(PKG).as_posix()


def imports(path, pkg=PKG):
    """Absolute names of every module ``path`` imports (any nesting level); ``pkg`` is the
    package directory ``path`` lies in (relative imports resolve against it)."""
    tree = ast.parse(path.read_text(), str(path))
    parts = list(path.relative_to(pkg.parent).with_suffix("").parts)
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


def test_the_rules_catch_a_violation(tmp_path):
    """The walk resolves relative and function-level imports (a violation is found), and a
    "May import" line that lies fails the docstring check. The probe is written into a
    temporary copy of the package, never into the source tree."""
    pkg = tmp_path / "brake_squeal"
    shutil.copytree(PKG, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    f = pkg / "sim" / "_probe_violation.py"
    f.write_text('"""probe.\n\nOwns: nothing.\nMay import: ``sim.topics``; no ROS.\n"""\n\n'
                 'def f():\n    from ..ros import node\n    from brake_squeal.sim import engine\n'
                 '    import rclpy\n')
    names = imports(f, pkg)
    assert "brake_squeal.ros" in names and "rclpy" in names
    assert any(_is_ros(n) for n in names)
    assert set(undeclared_imports(f, pkg)) == {"ros.node", "sim.engine"}


# ------------------------------------------------------------------ docstrings that are checked
def _modules_of(pkg=PKG):
    """Package-relative dotted names of every module and subpackage (``sim.engine``, ``sim``)."""
    out = set()
    for p in pkg.rglob("*.py"):
        parts = p.relative_to(pkg).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if parts and parts[-1] != "__main__":
            out.add(".".join(parts))
    return out


def _may_import_text(doc):
    """The text of a docstring's "May import:" paragraph (one line of words)."""
    i = doc.find("May import:")
    if i < 0:
        return None
    return " ".join(doc[i + len("May import:"):].split("\n\n")[0].split())


def declared(doc, modules):
    """What a "May import:" line allows of the package: (names, core).

    Parsed from its positive clauses (split at ";"; a clause starting with "no", "never"
    or "nothing" allows nothing): every ``name`` or :mod:`brake_squeal.name` that is a
    module or subpackage of the package (a subpackage, or ``sub.*``, allows all of it),
    and "the core" (every top-level module, or only those it lists in parentheses).
    """
    text = _may_import_text(doc) or ""
    names, core = set(), False
    for clause in text.split(";"):
        c = clause.strip()
        if not c or c.lower().startswith(("no ", "never", "nothing")):
            continue
        for tok in re.findall(r"``([\w.*]+)``|:mod:`(?:~)?brake_squeal\.([\w.]+)`", c):
            name = (tok[0] or tok[1]).rstrip(".")
            if name.endswith(".*"):
                name = name[:-2]
            if name in modules:
                names.add(name)
        m = re.search(r"the core\b(?: errors\b)?(\s*\(([^)]*)\))?", c)
        if m:
            if "the core errors" in c:
                names.add("errors")
            elif m.group(2):
                listed = {w for w in re.findall(r"[a-z_]+", m.group(2)) if w in modules}
                names |= listed
                core = core or not listed
            else:
                core = True
    return names, core


def undeclared_imports(path, pkg=PKG):
    """The package modules ``path`` imports that its "May import:" line does not allow."""
    modules = _modules_of(pkg)
    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    names, core = declared(doc, modules)
    own = ".".join(path.relative_to(pkg).with_suffix("").parts).removesuffix(".__init__")
    packages = {".".join(p.parent.relative_to(pkg).parts) for p in pkg.rglob("__init__.py")}
    bad = set()
    for n in imports(path, pkg):
        if not n or not n.startswith("brake_squeal."):
            continue
        rel = n[len("brake_squeal."):]
        while rel and rel not in modules:          # from brake_squeal.x import name
            rel = rel.rpartition(".")[0]
        if not rel or rel == own or own.startswith(rel + ".") or rel in packages:
            continue            # itself, its own package, a package's (empty) __init__
        top = rel.split(".")[0]
        ok = (rel in names or any(rel.startswith(d + ".") for d in names)
              or (core and "." not in rel and top in modules))
        if not ok:
            bad.add(rel)
    return sorted(bad)


@pytest.mark.parametrize("path", MODULES, ids=_rel)
def test_the_may_import_line_is_true(path):
    """Every package module a module imports (module level or inside a function) is one its
    docstring's "May import:" line allows."""
    if path == SHIM or path.name == "__main__.py":
        return
    bad = undeclared_imports(path)
    assert not bad, f"{_rel(path)} imports {', '.join(bad)} but its docstring does not say so"


@pytest.mark.parametrize("init", sorted(PKG.rglob("__init__.py")), ids=_rel)
def test_package_docstrings_list_their_modules(init):
    """A package's docstring names each of its modules and subpackages as ``name``."""
    doc = ast.get_docstring(ast.parse(init.read_text())) or ""
    here = init.parent
    if here == PKG:
        return                     # the core's list is the README Layout row (checked below)
    names = {p.stem for p in here.glob("*.py") if p.stem not in ("__init__", "__main__")}
    names |= {p.name for p in here.iterdir() if (p / "__init__.py").exists()}
    missing = sorted(n for n in names if f"``{n}``" not in doc)
    assert not missing, f"{_rel(init)} does not list {', '.join(missing)}"


def _layout_rows():
    readme = (PKG.parents[1] / "README.md").read_text()
    rows = {}
    for line in readme.splitlines():
        m = re.match(r"\| `ros_pkg/brake_squeal/(\w*/?)` \| (.*) \|$", line)
        if m:
            rows[m.group(1).rstrip("/")] = m.group(2)
    return rows


def test_the_readme_layout_matches_the_tree():
    """Each directory row of the README Layout table names exactly that directory's
    modules and subpackages (as `name` or `name/`, the only lowercase names in backticks)."""
    rows = _layout_rows()
    dirs = {"": PKG} | {p.name: p for p in PKG.iterdir() if (p / "__init__.py").exists()}
    assert set(rows) == set(dirs), (sorted(rows), sorted(dirs))
    for key, d in dirs.items():
        want = {p.stem for p in d.glob("*.py") if p.stem != "__init__"}
        want |= {p.name for p in d.iterdir() if (p / "__init__.py").exists() and key != ""}
        got = {n.rstrip("/") for n in re.findall(r"`([a-z_][a-z0-9_]*/?)`", rows[key])}
        assert got == want, (key or "core", sorted(want - got), sorted(got - want))
