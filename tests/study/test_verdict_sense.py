"""A verdict's ``sense`` (how its value compares with its bound when it holds) agrees with its ``holds``.

The tables print ``value``, ``sense bound`` and ``holds`` side by side: a row reading ``0.3 ≥ 0.1 NO`` would be a
lie. Checked on the verdicts `taskfn check` computes for the shipped system file (each kind of verdict it has) and
on hand-made designs that fail some (an unsafe gain, too little damping).
"""

import operator

import numpy as np
import pytest

from toolkit.analysis.sampled import RHO_TOL
from toolkit.spec.design_file import VERDICT_SENSES, load_design
from toolkit.spec.system_file import default_system_path
from toolkit.study.check import check

OPS = {"<": operator.lt, "≤": operator.le, ">": operator.gt, "≥": operator.ge}


def _agrees(name: str, v: dict) -> bool:
    cmp = OPS[v["sense"]](v["value"], v["bound"])
    if name.startswith("sampled_"):         # ρ < 1 − RHO_TOL: the same relation a rounding away from the edge
        return v["holds"] == cmp or abs(v["value"] - v["bound"]) <= RHO_TOL
    return v["holds"] == cmp


@pytest.fixture(scope="module")
def verdict_sets():
    base = load_design(default_system_path())
    sets = {"system file": check(base)["verdicts"]}
    sets["gain 25"] = check(base.replace(gain=25.0))["verdicts"]                   # far above λ_max
    damp = {n: np.r_[np.full(3, 20.0), b[3:]] for n, b in base.damping.items()}   # below b_safe at λ = 0.1
    sets["damping 20"] = check(base.replace(damping=damp))["verdicts"]
    return sets


@pytest.mark.slow
def test_every_sense_agrees_with_holds(verdict_sets):
    seen = set()
    for label, verdicts in verdict_sets.items():
        for name, v in verdicts.items():
            if "sense" not in v:
                continue
            assert v["sense"] in VERDICT_SENSES
            assert _agrees(name, v), (label, name, v["value"], v["sense"], v["bound"], v["holds"])
            seen.add((name.split("_")[0], v["holds"]))
    # the cases that matter were there: gains and damping that hold and that fail, a contact force that fails
    assert {("gain", True), ("gain", False), ("damping", True), ("damping", False), ("contact", False)} <= seen
