"""sims/ uses the toolkit only through its public API.

Allowed: ``toolkit`` (its ``__all__``), ``toolkit.errors``, ``toolkit.io``,
and the package-level names (``__all__``) of ``toolkit.models``,
``toolkit.paper`` and ``toolkit.spec`` — never a deeper module such as
``toolkit.paper.law`` or ``toolkit.models.geometry``.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SIMS_FILES = sorted((ROOT / "sims").rglob("*.py"))
#: modules whose every name may be imported
OPEN_MODULES = {"toolkit.errors", "toolkit.io"}
#: packages whose ``__all__`` names may be imported
PUBLIC_PACKAGES = {"toolkit", "toolkit.models", "toolkit.paper", "toolkit.spec"}


def _public_names(package: str) -> set[str]:
    return set(importlib.import_module(package).__all__)


def _violations(source: str, where: str) -> list[str]:
    """``where:line: import`` for every toolkit import of ``source`` outside the allowed set."""
    bad = []
    tree = ast.parse(source, where)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                mod = alias.name
                if mod.split(".")[0] == "toolkit" and mod not in OPEN_MODULES | PUBLIC_PACKAGES:
                    bad.append(f"{where}:{node.lineno}: import {mod}")
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            mod = node.module
            if mod.split(".")[0] != "toolkit" or mod in OPEN_MODULES:
                continue
            if mod not in PUBLIC_PACKAGES:
                bad.append(f"{where}:{node.lineno}: from {mod} import ...")
                continue
            allowed = _public_names(mod)
            if mod == "toolkit":  # the open sub-modules and the public packages themselves
                allowed |= {m.split(".")[1] for m in OPEN_MODULES | PUBLIC_PACKAGES if "." in m}
            for alias in node.names:
                if alias.name not in allowed:
                    bad.append(f"{where}:{node.lineno}: from {mod} import {alias.name} (not in {mod}.__all__)")
    return bad


def test_the_checker_sees_deep_and_private_imports():
    """The check itself: deep modules and names outside ``__all__`` are caught,
    public names, the open modules and sims' own relative imports pass."""
    src = ("import toolkit.paper.law\nfrom toolkit.models.geometry import pose\n"
           "from toolkit.paper import not_a_public_name\nfrom toolkit.models import pose\n"
           "from toolkit.errors import SimulationError\nfrom toolkit import simulate, errors\n"
           "import toolkit.io\nfrom .loop import run_episode\n")
    assert _violations(src, "probe.py") == [
        "probe.py:1: import toolkit.paper.law",
        "probe.py:2: from toolkit.models.geometry import ...",
        "probe.py:3: from toolkit.paper import not_a_public_name (not in toolkit.paper.__all__)",
    ]


@pytest.mark.parametrize("path", SIMS_FILES, ids=[str(p.relative_to(ROOT)) for p in SIMS_FILES])
def test_sims_imports_toolkit_only_through_its_public_api(path):
    bad = _violations(path.read_text(encoding="utf-8"), str(path.relative_to(ROOT)))
    assert not bad, "sims/ imports toolkit outside its public API:\n" + "\n".join(bad)
