"""Robustness analyses: worst case, robustness radius, certified cells, 2-D convergence domain.

* :mod:`.worstcase` — the smallest margin over the error box by seeded
  multistart NLP (IPOPT), re-verified in numpy.
* :mod:`.radius` — the largest scaling of the box (and of each parameter
  alone) for which the condition holds, in physical units.
* :mod:`.certify` — interval/mean-value proofs that ``λ_min(sym M) ≥ margin``
  over whole cells, with adaptive refinement.
* :mod:`.domain` — the region of *current* poses where ``λ_min(sym M(pose)) ≥ margin``
  and the largest level set of ``‖ê‖`` inside it (§4.1.1).

Everything returns frozen dataclasses with ``as_dict()`` (JSON with units).
"""

from .worstcase import WorstCase, WorstCaseProblem, worst_case, worst_cases

__all__ = ["WorstCase", "WorstCaseProblem", "worst_case", "worst_cases"]
