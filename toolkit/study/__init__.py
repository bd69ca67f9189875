"""The gain-tuning study: a design derived from a system, and its
re-verification.

* :mod:`.tune` — κ by SDP, λ from the sampled-data limits, the damping ``B``
  (eq. 26) and the dead-zones (eq. 28), written as a design file.
* :mod:`.check` — every condition of a design recomputed on a set of
  calibration errors θ_j and compared with the recorded verdicts.
* :mod:`.samples` — those sets: the nominal point, samples of the error box
  and worst cases.
* :mod:`.options` — the study's settings, typed and validated.

May import: :mod:`toolkit.analysis`, :mod:`toolkit.native`,
:mod:`toolkit.spec`, :mod:`toolkit.paper`, :mod:`toolkit.models` and the base
modules :mod:`toolkit.errors`, :mod:`toolkit.io`, :mod:`toolkit._version`;
numpy, scipy. Never :mod:`toolkit.present` or :mod:`toolkit.cli`.
"""

from .options import TuneOptions

# only the options here: the functions ``tune`` and ``check`` are reached as ``toolkit.tune`` /
# ``toolkit.check``; re-exporting them would shadow the modules of the same name
__all__ = ["TuneOptions"]
