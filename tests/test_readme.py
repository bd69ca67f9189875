"""The README's Usage block runs: every command in it, in a scratch folder, with small sizes.

Each line of the block is taken as written (alternatives ``a | b``, if a line has them, expanded; placeholders
such as ``SYSTEM`` and ``my_system.toml`` bound to the shipped system); only size options are added or replaced
(:data:`SMALL`) so the whole block runs in minutes. A command may exit 0 or 1 (a verdict); it must not
exit 2 (bad input: the README names a flag or file that does not exist) or raise.
"""

from __future__ import annotations

import re
import shlex
import shutil
from pathlib import Path

from toolkit.cli import main
from toolkit.spec.system_file import default_system_path

README = Path(__file__).resolve().parents[1] / "README.md"

#: per command: options appended, or replacing the README's value of the same option (sizes only)
SMALL = {
    "report": ["--samples", "64"],
    "worst-case": ["--samples", "64", "--starts", "1"],
    "radius": ["--max-scale", "4", "--weakest", "1"],
    "certify": ["--max-cells", "8"],
    "domain": ["--grid", "9", "--nominal-only"],
    "sweep": ["--grid", "9,9"],
    "bench": ["--points", "2000", "--repeats", "1"],
    "tune": ["--samples", "8", "--worst-cases", "1", "--lyapunov-samples", "0"],
    "check": [],
    "contact": ["--grid", "3,2,2"],
    "simulate": ["--short", "--seeds", "1"],
    "document": ["--samples", "64"],
}


def usage_block() -> list[str]:
    """The command lines of the README's ``## Usage`` code block, comments removed."""
    text = README.read_text()
    block = re.search(r"## Usage\n.*?```bash\n(.*?)```", text, re.S)
    assert block, "README.md has no ```bash block under ## Usage"
    return [ln.split("#", 1)[0].strip() for ln in block.group(1).splitlines() if ln.strip().startswith("taskfn")]


def expand(line: str) -> list[list[str]]:
    """One README line → the argument lists it stands for.

    ``taskfn a | b [ARGS]`` is one line per command ``a``, ``b``; a value written ``x|y|z`` (a choice, e.g.
    ``--scenario cover|insertion``) is run with its first choice.
    """
    words = shlex.split(line)[1:]
    cmds = [words[0]]
    k = 1
    while k + 1 < len(words) and words[k] == "|":
        cmds.append(words[k + 1])
        k += 2
    rest = [w.split("|")[0] for w in words[k:]]
    return [[c, *rest] for c in cmds]


def bind(args: list[str], scratch: Path) -> list[str]:
    """Placeholders → files of the scratch folder; optional ``[SYSTEM]`` → the shipped system."""
    system = str(scratch / "my_system.toml")
    out = []
    for a in args:
        if a in ("[SYSTEM]", "SYSTEM", "my_system.toml"):
            out.append(system)
        elif a.startswith("[") and a.endswith("]"):
            continue
        else:
            out.append(a)
    return out


def small(args: list[str]) -> list[str]:
    """Add or replace the size options of :data:`SMALL` (only sizes; everything else as the README says)."""
    extra = SMALL.get(args[0], [])
    args = list(args)
    for i in range(0, len(extra), 1):
        opt = extra[i]
        if not opt.startswith("--"):
            continue
        val = extra[i + 1] if i + 1 < len(extra) and not extra[i + 1].startswith("--") else None
        if opt in args:
            j = args.index(opt)
            if val is not None:
                args[j + 1] = val
        else:
            args += [opt] + ([val] if val is not None else [])
    return args


def test_every_readme_usage_command_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    shutil.copy(default_system_path(), tmp_path / "my_system.toml")
    lines = usage_block()
    assert len(lines) >= 10
    ran = []
    for line in lines:
        for args in expand(line):
            args = small(bind(args, tmp_path))
            rc = main(args)
            err = capsys.readouterr().err
            assert rc in (0, 1), f"README: `taskfn {' '.join(args)}` exited {rc}: {err.strip()[-400:]}"
            ran.append(args[0])
    # the block covers the main flows, in an order that works (tune before the design's users)
    assert {"report", "tune", "check", "contact", "simulate", "document", "sweep"} <= set(ran)
    assert (tmp_path / "out" / "design.toml").exists() and (tmp_path / "doc" / "design-document.html").exists()


def test_alternatives_expand():
    assert expand("taskfn worst-case | radius [SYSTEM]") == [["worst-case", "[SYSTEM]"], ["radius", "[SYSTEM]"]]
    assert expand("taskfn simulate d.toml --scenario cover|refute") == [["simulate", "d.toml", "--scenario", "cover"]]
