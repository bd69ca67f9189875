"""The wording of verdicts, shared by ``taskfn check``, ``taskfn tune``, ``taskfn document`` and ``taskfn report``.

A verdict is a dict with ``condition``, ``holds`` and optionally ``value``, ``bound``, ``unit``, ``kind``
(``required``, ``information``, ``claim``, ``certificate``) and ``sense`` (how ``value`` compares with
``bound`` when it holds: ``<``, ``≤``, ``>``, ``≥``; computed, never stored in a design file). One line per
command says PASS or FAIL: :func:`summary_line`.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["bound_text", "not_certified", "summary_line", "value_text"]


def value_text(x) -> str:
    """A verdict's value in its tables: ``yes``/``NO`` for a bool, 4 significant digits, ``""`` for None."""
    if isinstance(x, bool):
        return "yes" if x else "NO"
    if isinstance(x, float):
        return f"{x:.4g}"
    return "" if x is None else str(x)


def bound_text(v: dict) -> str:
    """The bound of a verdict as a user reads it: ``"< 0.5457"``, ``"≥ 1e-09"``; ``"est. 54.4"`` for an
    information row whose bound is an estimate to compare with (no margin); the bare number otherwise;
    ``""`` without a bound."""
    b = value_text(v.get("bound"))
    if not b:
        return ""
    if v.get("sense"):
        return f"{v['sense']} {b}"
    if v.get("kind") == "information" and "margin" not in v:
        return f"est. {b}"
    return b


def not_certified(verdicts: dict) -> list[str]:
    """The claims and certificates that do not hold (reported, never failing a design)."""
    return [k for k, v in verdicts.items() if v.get("kind") in ("claim", "certificate") and not v["holds"]]


def summary_line(what: str, failed: Sequence[str], n_required: int, open_claims: Sequence[str] = ()) -> str:
    """The one verdict line: ``PASS  every required condition of WHAT holds (n of n)`` or ``FAIL  k of n
    required conditions of WHAT fail: a, b``, then the claims not certified."""
    tail = f"; not certified (claims, reported only): {', '.join(open_claims)}" if open_claims else ""
    if not failed:
        return f"PASS  every required condition of {what} holds ({n_required} of {n_required}){tail}"
    k = len(failed)
    return (f"FAIL  {k} of {n_required} required condition{'s' if n_required != 1 else ''} of {what} "
            f"fail{'s' if k == 1 else ''}: {', '.join(failed)}{tail}")
