"""Data flows one way: core knows nothing of the web or the database, storage nothing
of the web, and all viser calls live in the scene adapter (server/scene/)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def imported_modules(path: Path) -> set[str]:
    """Top-level names of every module a file imports (absolute imports only)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


FORBIDDEN = {
    "core": {
        "fastapi",
        "starlette",
        "uvicorn",
        "viser",
        "sqlalchemy",
        "alembic",
        "server",
        "storage",
    },
    "storage": {"fastapi", "starlette", "uvicorn", "viser", "server"},
}


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_package_imports_stay_in_their_layer(package):
    files = sorted((ROOT / package).rglob("*.py"))
    assert files, f"no Python files under {package}/"
    offenders = {
        str(path.relative_to(ROOT)): sorted(imported_modules(path) & FORBIDDEN[package])
        for path in files
    }
    offenders = {k: v for k, v in offenders.items() if v}
    assert offenders == {}


def test_viser_only_in_the_scene_adapter():
    users = [
        str(path.relative_to(ROOT))
        for package in ("core", "storage", "server")
        for path in sorted((ROOT / package).rglob("*.py"))
        if "viser" in imported_modules(path)
    ]
    assert all(p.startswith("server/scene/") for p in users), users


def test_the_layering_check_sees_a_forbidden_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import numpy\nfrom sqlalchemy.orm import Session\nfrom . import sibling\n")
    assert imported_modules(bad) == {"numpy", "sqlalchemy"}


def test_only_the_cli_imports_the_experiments():
    """The live app takes what it shares with the experiments from core.views, so that an
    experiment's module can change without changing the app."""
    users = []
    for path in sorted((ROOT / "server").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        names += [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module]
        if any(m == "core.experiments" or m.startswith("core.experiments.") for m in names):
            users.append(str(path.relative_to(ROOT)))
    assert users == ["server/cli.py"]
