"""The code's shape: lint, the layers' import contract, function length.

These run the project's own checks, so that the README's test command (and CI)
fails when a change breaks them:

* ``ruff check`` with the rules of ``[tool.ruff]`` in pyproject.toml;
* ``lint-imports``: the layers contract of ``[tool.importlinter]`` (cli >
  present > study > analysis > native > spec > paper > models);
* no function longer than :data:`MAX_LINES` lines (docstring excluded) in ``toolkit/`` and
  ``sims/`` unless a ``# long: <reason>`` comment on its ``def`` line or the
  line above says why (complexity is ruff's C901, max 15).
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: longest function allowed without a stated reason [lines from def to the end, docstring excluded]
MAX_LINES = 80


def _tool(name: str) -> str:
    exe = shutil.which(name) or str(Path(sys.executable).parent / name)
    if not Path(exe).exists():
        pytest.fail(f"{name} is not installed (it is in the [test] extra of pyproject.toml)")
    return exe


def test_ruff_check_passes():
    p = subprocess.run([_tool("ruff"), "check", "--no-cache", "."], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stdout[-4000:] + p.stderr[-2000:]


def test_import_contract_layers_kept():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run([_tool("lint-imports"), "--no-cache"], cwd=ROOT, capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stdout[-4000:] + p.stderr[-2000:]
    assert "0 broken" in p.stdout


def _long_functions() -> list[str]:
    out = []
    for base in ("toolkit", "sims"):
        for path in sorted((ROOT / base).rglob("*.py")):
            lines = path.read_text(encoding="utf-8").splitlines()
            for node in ast.walk(ast.parse("\n".join(lines), str(path))):
                if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    continue
                n = node.end_lineno - node.lineno + 1
                doc = node.body[0] if node.body and isinstance(node.body[0], ast.Expr) and isinstance(getattr(node.body[0], "value", None), ast.Constant) and isinstance(node.body[0].value.value, str) else None
                if doc is not None:
                    n -= doc.end_lineno - doc.lineno + 1
                if n <= MAX_LINES:
                    continue
                first = node.decorator_list[0].lineno if node.decorator_list else node.lineno
                context = " ".join(lines[max(first - 2, 0):node.lineno])
                if "# long:" not in context:
                    out.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    return out


def test_no_function_longer_than_80_lines_without_a_reason():
    long = _long_functions()
    assert not long, "functions over 80 lines without a '# long: <reason>' comment:\n" + "\n".join(long)
