"""Bad input on the command line: one clear error naming the option or file, exit 2, nothing written.

Exit 1 means "a condition fails" and is never the answer to bad input; a traceback never is.
"""

from __future__ import annotations

import pytest

from toolkit.cli import main


def _usage_error(capsys, argv, option: str) -> str:
    """``argv`` is refused by the option parser (exit 2) with an error line naming ``option``, no traceback."""
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert "Traceback" not in err and out == ""
    line = err.strip().splitlines()[-1]
    assert line.startswith("Error: Invalid value for") and f"'{option}'" in line, err
    return line


# ---------------------------------------------------------------------------
# 1. a negative --seed
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("argv", [
    ["report", "--seed", "-1", "--no-robust"],
    ["worst-case", "--of", "left", "--seed", "-1"],
    ["sweep", "--samples", "100", "--seed", "-1", "-o", "{tmp}/y.nc"],
    ["document", "--seed", "-1", "-o", "{tmp}/doc"],
    ["tune", "--seed", "-1", "-o", "{tmp}/d.toml"],
], ids=lambda a: a[0])
def test_negative_seed_is_a_usage_error(argv, tmp_path, capsys):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    line = _usage_error(capsys, argv, "--seed")
    assert "0" in line
    assert list(tmp_path.iterdir()) == []      # nothing written (the sweep's checkpoints included)
