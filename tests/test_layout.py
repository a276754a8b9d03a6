"""The layout of the code (docs/architecture.md, "Where things live"): the layers' import
contracts (import-linter, configured in pyproject.toml), the extension as the only name taken
from the package itself, the table of where things live against the tree, and modules of one
job (under about 600 lines)."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "python" / "avservo"

#: A module of one job stays under about 600 lines; this is where a split is overdue.
MAX_MODULE_LINES = 650


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def test_the_import_contracts_hold():
    """Every layer imports only the layers below it, nothing imports in a cycle, and nothing below
    the figures and the command line imports matplotlib."""
    try:
        import importlinter  # noqa: F401
    except ImportError:
        pytest.fail("the contracts need import-linter: pip install -r requirements/test.txt")
    cmd = [sys.executable, "-c", "from importlinter.cli import lint_imports_command as c; c()"]
    cmd += ["--config", str(ROOT / "pyproject.toml"), "--no-cache"]
    env = {"PYTHONPATH": str(ROOT / "python"), "PATH": "/usr/bin:/bin"}
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    assert "3 kept, 0 broken" in out.stdout, out.stdout[-2000:]


def _root_imports(path: Path) -> list[tuple[int, str]]:
    """The names ``path`` imports from the package ``avservo`` itself (``from .. import X``)."""
    rel = path.relative_to(PACKAGE.parent).with_suffix("").parts
    pkg = rel if path.name == "__init__.py" else rel[:-1]
    pkg = pkg[:-1] if pkg[-1] == "__init__" else pkg
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = pkg[: len(pkg) - node.level + 1] if node.level else ()
            target = (*base, *node.module.split(".")) if node.module else base
            if target == ("avservo",):
                found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            found += [(node.lineno, "avservo") for a in node.names if a.name == "avservo"]
    return found


def test_the_extension_is_the_only_name_taken_from_the_package_itself():
    """Below the command line, a module takes from the package only its modules (``from .. import
    _convert``): a name of the package's own (``avservo.simulate``) would import every layer, a
    cycle the contracts cannot see (grimp reads ``from .. import _core``, the extension, as an
    import of the package, and the contracts ignore those)."""
    modules = {"_core"} | {
        p.stem for p in PACKAGE.iterdir() if p.suffix == ".py" or (p / "__init__.py").exists()
    }
    bad = []
    for path in _modules():
        rel = path.relative_to(PACKAGE)
        if rel.parts[0] in ("cli", "__init__.py", "__main__.py"):
            continue
        bad += [f"{rel}:{line} imports {name!r}" for line, name in _root_imports(path) if name not in modules]
    assert not bad, bad


def test_modules_stay_small():
    long = {
        str(p.relative_to(PACKAGE)): n
        for p in _modules()
        if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES
    }
    assert not long, long


def _table() -> dict[str, str]:
    """The "Where things live" table of docs/architecture.md: folder -> its files' cell."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    section = text.split("## Where things live", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        m = re.match(r"\|\s*`((?:python/avservo|rust)/[^`]*)`\s*\|[^|]*\|([^|]*)\|", line)
        if m:
            rows[m.group(1)] = m.group(2)
    return rows


def _tree() -> dict[str, set[str]]:
    """Every folder of python/avservo/ and rust/ that holds code -> its code files."""
    tree: dict[str, set[str]] = {}
    for top, ext in (("python/avservo", ".py"), ("rust", ".rs")):
        for p in sorted((ROOT / top).rglob(f"*{ext}")):
            if "__pycache__" in p.parts:
                continue
            folder = p.parent.relative_to(ROOT).as_posix() + "/"
            tree.setdefault(folder, set()).add(p.name)
    return tree


def test_where_things_live_matches_the_tree():
    """Each folder of the tree is one row of the table, and its row names every file in it."""
    table, tree = _table(), _tree()
    assert sorted(table) == sorted(tree), (sorted(set(tree) - set(table)), sorted(set(table) - set(tree)))
    for folder, files in tree.items():
        named = set(re.findall(r"`([\w.]+\.(?:py|rs))`", table[folder]))
        assert named == files, (folder, sorted(files - named), sorted(named - files))
